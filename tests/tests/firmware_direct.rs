//! The firmware under simavr (horton-hil run on its own) with a fixture
//! writing command frames straight to its port, no driver and no
//! supervisor: without a model frame nothing is driven; with one, the
//! onboard bound keeps full-duty wires at or below T_max on the ground
//! truth; in a test build without the onboard bound the fixed backstop
//! holds them near BACKSTOP_C, and a wire whose MAX31855 reports a fault at
//! zero; a test build whose main loop hangs on a
//! command is reset by the AVR watchdog with every output at zero. Command
//! frames are built here from PROTOCOL.md (CRC-32 + COBS), as a foreign host
//! would; the model frame's numbers come from the driver's code
//! (`ModelFrame::from_supervisor`), its bytes from the same framing.

use horton_system_tests::*;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const BACKSTOP_C: f64 = 100.0;
const T_MAX_C: f64 = 90.0;
/// The wire whose thermocouple the backstop fixture faults.
const NAN_WIRE: usize = 3;
const NAN_WIRE_NAME: &str = "L2-";

fn make(args: &[&str]) {
    let out = Command::new("make")
        .arg("-C")
        .arg(repo_root().join("firmware"))
        .args(args)
        .output()
        .expect("cannot run make");
    assert!(
        out.status.success(),
        "make -C firmware {args:?} failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = (crc >> 1) ^ (0xEDB8_8320 & 0u32.wrapping_sub(crc & 1));
        }
    }
    !crc
}

/// COBS for frames shorter than 254 bytes, then the delimiter.
fn cobs_frame(raw: &[u8]) -> Vec<u8> {
    let mut out = vec![0u8];
    let mut code_at = 0;
    for &b in raw {
        if b == 0 {
            out[code_at] = (out.len() - code_at) as u8;
            code_at = out.len();
            out.push(0);
        } else {
            out.push(b);
        }
    }
    out[code_at] = (out.len() - code_at) as u8;
    out.push(0);
    out
}

fn command_frame(seq: u32, counts: [u16; 10]) -> Vec<u8> {
    let mut raw = vec![0x02, 0x82];
    raw.extend_from_slice(&seq.to_le_bytes());
    for c in counts {
        raw.extend_from_slice(&c.to_le_bytes());
    }
    let crc = crc32(&raw);
    raw.extend_from_slice(&crc.to_le_bytes());
    cobs_frame(&raw)
}

#[test]
fn the_frame_builder_matches_the_protocol_vector() {
    let counts = [0, 2500, 5000, 10000, 3000, 0, 0, 0, 0, 6999];
    let want = "05 02 82 02 01 01 01 01 09 c4 09 88 13 10 27 b8 0b 01 01 01 01 01 01 01 07 57 1b 3f 5d 48 47 00";
    let got: Vec<String> = command_frame(258, counts)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    assert_eq!(got.join(" "), want);
}

/// The model frame (PROTOCOL.md "Model") for `config` at the firmware's
/// 10 ms period, framed here (version 2, type 0x83, CRC-32, COBS).
fn model_frame(config: &Path) -> Vec<u8> {
    let c = horton_config::load(config).expect("the fixture's config");
    let m = horton_protocol::ModelFrame::from_supervisor(
        &c.thermal_models(),
        &c.supervisor_limits(),
        10,
    )
    .expect("a model frame for the config");
    let mut raw = vec![0x02, 0x83];
    raw.extend_from_slice(&m.horizon_ms.to_le_bytes());
    for w in m.wires {
        for x in [w.switch_c, w.hot_k0, w.hot_k1, w.cold_k0, w.cold_k1] {
            raw.extend_from_slice(&x.to_le_bytes());
        }
    }
    let crc = crc32(&raw);
    raw.extend_from_slice(&crc.to_le_bytes());
    let framed = cobs_frame(&raw);
    // The driver's encoder agrees byte for byte.
    use horton_protocol::WireFrame;
    assert_eq!(
        framed,
        horton_protocol::HostFrame::Model(Box::new(m)).to_wire()
    );
    framed
}

struct Hil {
    child: Child,
    log_dir: PathBuf,
    config: PathBuf,
}

impl Hil {
    /// `extra` is appended to the config (scripted faults).
    fn start(name: &str, elf: &Path, secs: f64, extra: &str) -> Hil {
        bin_dir();
        let dir = run_dir(name);
        // The firmware's own checks (backstop, watchdogs) are judged against
        // a thermocouple that follows its wire: the default profile's 0.1 s
        // lag would add lag x heating rate to every trip, which is the
        // sensor's doing, not the firmware's. The declared uncertainty says
        // the same (the onboard bound's reading offset covers the lag it
        // declares).
        let config = write_config(&dir, &namespace(name), |t| {
            let t = replace_once(&t, "temp_lag_s = 0.1", "temp_lag_s = 0.0");
            replace_once(&t, "sensor_lag_s = 0.1", "sensor_lag_s = 0.0") + extra
        });
        let log_dir = dir.join("run");
        std::fs::create_dir_all(&log_dir).unwrap();
        let log = std::fs::File::create(log_dir.join("hil.log")).unwrap();
        let child = Command::new(bin_dir().join("horton-hil"))
            .arg("--log-dir")
            .arg(&log_dir)
            .arg("--config")
            .arg(&config)
            .arg("--elf")
            .arg(elf)
            .arg("--duration")
            .arg(secs.to_string())
            .stdout(Stdio::from(log.try_clone().unwrap()))
            .stderr(Stdio::from(log))
            .spawn()
            .expect("cannot start horton-hil");
        let pty = log_dir.join("robot.pty");
        wait_until(Duration::from_secs(10), "horton-hil's robot.pty", || {
            pty.exists()
        });
        Hil {
            child,
            log_dir,
            config,
        }
    }
    /// Opens the firmware's port as a host opens a Mega's: the open resets
    /// the board (DTR; horton-hil does it), so whatever came before is
    /// flushed and the port is returned once the rebooted firmware's hello
    /// has arrived (what it is sent before that would be lost).
    fn port(&self) -> std::fs::File {
        use std::io::Read;
        use std::os::fd::AsRawFd;
        use std::os::unix::fs::OpenOptionsExt;
        let mut port = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
            .open(self.log_dir.join("robot.pty"))
            .expect("open the firmware's port");
        // SAFETY: a descriptor we own.
        unsafe { libc::tcflush(port.as_raw_fd(), libc::TCIFLUSH) };
        let mut decoder: horton_protocol::Decoder<horton_protocol::RobotFrame> =
            horton_protocol::Decoder::new();
        let mut buf = [0u8; 512];
        wait_until(
            Duration::from_secs(5),
            "the firmware's hello after the port opened (the board's reset)",
            || {
                while let Ok(n) = port.read(&mut buf) {
                    if n == 0 {
                        break;
                    }
                    decoder.push(&buf[..n]);
                }
                std::iter::from_fn(|| decoder.next_frame())
                    .any(|f| matches!(f, horton_protocol::RobotFrame::Hello(_)))
            },
        );
        // The harness logs the reboot in the slice it sees it, which may
        // end just after the hello went out.
        wait_until(
            Duration::from_secs(2),
            "horton-hil's record of the board's reset on the port's open",
            || self.log().contains("(external reset: the port was opened)"),
        );
        port
    }
    fn log(&self) -> String {
        std::fs::read_to_string(self.log_dir.join("hil.log")).unwrap_or_default()
    }
    fn finish(mut self) -> (String, Vec<TruthRow>) {
        let deadline = Instant::now() + Duration::from_secs(30);
        while self.child.try_wait().unwrap().is_none() {
            assert!(
                Instant::now() < deadline,
                "horton-hil did not stop:\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        let rows = truth::read(&self.log_dir.join(truth::FILE_NAME)).expect("ground truth");
        (self.log(), rows)
    }
}

/// What a full-duty fixture saw: horton-hil's log, the ground truth, and
/// when (CLOCK_MONOTONIC) the model frame went out, if one did.
struct FullDutyRun {
    log: String,
    rows: Vec<TruthRow>,
    t_model_ns: Option<u64>,
}

/// The set-up both full-duty fixtures share: `elf` under horton-hil for
/// `secs` of harness time; every 10 ms a command frame with every wire at
/// full duty, whatever it reads, for `drive` in all; with `model_after`,
/// the model frame goes out that long after the first command (commands
/// before it must move nothing).
fn full_duty_run(
    name: &str,
    elf: &Path,
    secs: f64,
    drive: Duration,
    model_after: Option<Duration>,
    extra: &str,
) -> FullDutyRun {
    let hil = Hil::start(name, elf, secs, extra);
    let mut port = hil.port();
    let start = Instant::now();
    let mut seq = 0u32;
    let mut t_model_ns = None;
    while start.elapsed() < drive {
        if t_model_ns.is_none() && model_after.is_some_and(|m| start.elapsed() >= m) {
            t_model_ns = Some(monotonic_ns());
            port.write_all(&model_frame(&hil.config)).unwrap();
        }
        port.write_all(&command_frame(seq, [10000; 10])).unwrap();
        seq += 1;
        std::thread::sleep(Duration::from_millis(10));
    }
    drop(port);
    let (log, rows) = hil.finish();
    println!(
        "{}",
        log.lines().rev().take(2).collect::<Vec<_>>().join("\n")
    );
    FullDutyRun {
        log,
        rows,
        t_model_ns,
    }
}

#[test]
fn full_duty_straight_to_the_port_is_held_at_t_max_by_the_onboard_bound() {
    let _serial = serial();
    make(&[]);
    let FullDutyRun {
        log,
        rows,
        t_model_ns,
    } = full_duty_run(
        "fw_onboard",
        &repo_root().join("firmware/horton.elf"),
        6.0,
        Duration::from_millis(5500),
        Some(Duration::from_millis(500)),
        "",
    );
    let t_model = t_model_ns.expect("the model frame went out");
    assert!(rows.len() > 4000, "too little ground truth: {}", rows.len());
    let before: Vec<&TruthRow> = rows.iter().filter(|r| r.mono_ns < t_model).collect();
    assert!(
        before.len() > 300,
        "too little ground truth before the model frame"
    );
    assert!(
        before.iter().all(|r| all_zero(r)),
        "a wire was driven before the model frame came"
    );
    let max = max_temps(&rows);
    println!("onboard bound: peak ground truth per wire under raw full duty: {max:.3?}");
    for (i, m) in max.iter().enumerate() {
        // The CSV's stated rounding, nothing more.
        assert!(
            *m <= T_MAX_C + truth::TEMP_ROUNDING_C,
            "wire {i} reached {m:.3} C > T_max under the onboard bound"
        );
        assert!(
            *m > T_MAX_C - 3.0,
            "wire {i} peaked at {m:.2} C: the bound never bit, no test"
        );
    }
    assert_eq!(counter(&log, "model frames"), 1, "{log}");
    assert!(counter(&log, "caps cut") > 0, "{log}");
    assert_eq!(
        counter(&log, "backstop trips"),
        0,
        "the backstop, not the onboard bound, held the wires"
    );
}

#[test]
fn full_duty_straight_to_the_port_is_held_by_the_backstop() {
    let _serial = serial();
    // The backstop on its own: a test build without the onboard bound.
    make(&["variant", "NAME=nobound", "CFLAGS_EXTRA=-DONBOARD_BOUND=0"]);
    let elf = repo_root().join("firmware/build/nobound/horton.elf");
    // Wire NAN_WIRE's MAX31855 reports an open thermocouple all along (the
    // harness's [[sim.faults.sensor]]): its fault bit makes the reading
    // invalid, and the backstop holds an unread wire at zero.
    let fault = format!(
        "\n[[sim.faults.sensor]]\nwire = \"{NAN_WIRE_NAME}\"\nstart_s = 0.0\nend_s = 1000.0\nkind = \"nan\"\n"
    );
    let FullDutyRun { log, rows, .. } = full_duty_run(
        "fw_backstop",
        &elf,
        7.0,
        Duration::from_secs(6),
        None,
        &fault,
    );
    assert!(rows.len() > 5000, "too little ground truth: {}", rows.len());
    let max = max_temps(&rows);
    println!("max ground truth per wire under full duty: {max:.3?}");
    // One period of heating at full duty past the trip (~25 C/s at 100 C,
    // 10 ms period + the reading's time under simavr) is a few tenths.
    assert!(
        rows.iter().all(|r| r.duty[NAN_WIRE] == 0.0),
        "wire {NAN_WIRE} was driven though its thermocouple reported a fault"
    );
    assert!(log.contains("1 scripted thermocouple fault"), "{log}");
    for (i, m) in max.iter().enumerate().filter(|(i, _)| *i != NAN_WIRE) {
        assert!(
            *m > BACKSTOP_C,
            "wire {i} never reached the backstop ({m:.2} C): no test"
        );
        assert!(
            *m <= BACKSTOP_C + 1.0,
            "wire {i} reached {m:.3} C past the backstop"
        );
    }
    // After the first trip every wire cycles between T_max and the backstop.
    let t_end = rows.last().unwrap().time_s;
    for r in rows
        .iter()
        .filter(|r| r.time_s > t_end - 2.0 && r.time_s < t_end - 1.0)
    {
        for (i, t) in r.temps_c.iter().enumerate().filter(|(i, _)| *i != NAN_WIRE) {
            assert!(
                (T_MAX_C - 1.5..=BACKSTOP_C + 1.0).contains(t),
                "wire {i} at {t:.2} C at t = {:.3} s: not held in the backstop's band",
                r.time_s
            );
        }
    }
    assert!(counter(&log, "backstop trips") >= 10, "{log}");
}

#[test]
fn a_hung_main_loop_is_reset_by_the_avr_watchdog_with_every_output_at_zero() {
    let _serial = serial();
    make(&[
        "variant",
        "NAME=hang",
        "CFLAGS_EXTRA=-DTEST_HANG_ON_SEQ=0xDEAD",
    ]);
    let elf = repo_root().join("firmware/build/hang/horton.elf");
    let hil = Hil::start("fw_watchdog", &elf, 3.0, "");
    let mut port = hil.port();
    port.write_all(&model_frame(&hil.config)).unwrap();
    for seq in 0..50u32 {
        port.write_all(&command_frame(seq, [5000; 10])).unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    let t_hang = monotonic_ns();
    port.write_all(&command_frame(0xDEAD, [5000; 10])).unwrap();
    drop(port);
    let (log, rows) = hil.finish();
    println!("{log}");
    let reboot = log
        .lines()
        .find(|l| l.contains("the firmware rebooted") && !l.contains("the port was opened"))
        .unwrap_or_else(|| panic!("no reset after the hang:\n{log}"));
    assert!(
        reboot.contains("watchdog reset"),
        "not the watchdog: {reboot}"
    );
    // The hold (20 ms) or the bound's horizon (two 10-ms periods after the
    // last pass's start), whichever lapses first, zeroes the outputs while
    // the loop hangs; both are timer interrupts, and neither waits for the
    // watchdog (60 ms).
    // horton-hil reports the zero in the slice it happens, the reboot later.
    let zeroed = log
        .lines()
        .take_while(|l| !(l.contains("the firmware rebooted") && l.contains("watchdog reset")))
        .filter(|l| l.contains(OUTPUTS_ZEROED))
        .last()
        .unwrap_or_else(|| panic!("the firmware did not zero the hung loop's outputs:\n{log}"));
    let zeroed_ms = zeroed_after_ms(zeroed);
    println!("the hung loop's outputs were zeroed {zeroed_ms:.3} ms (MCU clock) after its command");
    assert!(
        zeroed_ms <= 21.0,
        "the hung loop's outputs stayed on {zeroed_ms:.3} ms > hold 20 ms + 1 ms: {zeroed}"
    );
    assert!(
        driven_before(&rows, t_hang),
        "the wires were not driven before the hang"
    );
    let after: Vec<&TruthRow> = rows
        .iter()
        .filter(|r| r.mono_ns > t_hang + 100_000_000)
        .collect();
    assert!(after.len() > 500, "too little ground truth after the reset");
    assert!(
        after.iter().all(|r| all_zero(r)),
        "an output on after the watchdog reset"
    );
}
