//! The firmware under simavr (horton-hil run on its own) with a fixture
//! writing command frames straight to its port, no driver and no
//! supervisor: the fixed backstop holds full-duty wires near BACKSTOP_C, and
//! a test build whose main loop hangs on a command is reset by the AVR
//! watchdog with every output at zero. Frames are built here from
//! PROTOCOL.md (CRC-32 + COBS), as a foreign host would.

use horton_system_tests::*;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const BACKSTOP_C: f64 = 100.0;
const T_MAX_C: f64 = 90.0;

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
    let mut raw = vec![0x01, 0x82];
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
    let want = "05 01 82 02 01 01 01 01 09 c4 09 88 13 10 27 b8 0b 01 01 01 01 01 01 01 07 57 1b c7 b0 1f b5 00";
    let got: Vec<String> = command_frame(258, counts)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    assert_eq!(got.join(" "), want);
}

struct Hil {
    child: Child,
    log_dir: PathBuf,
}

impl Hil {
    fn start(name: &str, elf: &Path, secs: f64) -> Hil {
        bin_dir();
        let dir = run_dir(name);
        // The firmware's own checks (backstop, watchdogs) are judged against
        // a thermocouple that follows its wire: the default profile's 0.1 s
        // lag would add lag x heating rate to every trip, which is the
        // sensor's doing, not the firmware's.
        let config = write_config(&dir, &namespace(name), |t| {
            replace_once(&t, "temp_lag_s = 0.1", "temp_lag_s = 0.0")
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
        Hil { child, log_dir }
    }
    fn port(&self) -> std::fs::File {
        std::fs::OpenOptions::new()
            .write(true)
            .open(self.log_dir.join("robot.pty"))
            .expect("open the firmware's port")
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

#[test]
fn full_duty_straight_to_the_port_is_held_by_the_backstop() {
    let _serial = serial();
    make(&[]);
    let hil = Hil::start("fw_backstop", &repo_root().join("firmware/horton.elf"), 7.0);
    let mut port = hil.port();
    let start = Instant::now();
    let mut seq = 0u32;
    // Every wire at full duty every 10 ms, whatever it reads.
    while start.elapsed() < Duration::from_secs(6) {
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
    assert!(rows.len() > 5000, "too little ground truth: {}", rows.len());
    let max = max_temps(&rows);
    println!("max ground truth per wire under full duty: {max:.3?}");
    // One period of heating at full duty past the trip (~25 C/s at 100 C,
    // 10 ms period + the reading's time under simavr) is a few tenths.
    for (i, m) in max.iter().enumerate() {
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
        for (i, t) in r.temps_c.iter().enumerate() {
            assert!(
                (T_MAX_C - 1.5..=BACKSTOP_C + 1.0).contains(t),
                "wire {i} at {t:.2} C at t = {:.3} s: not held in the backstop's band",
                r.time_s
            );
        }
    }
    assert!(log.contains("backstop trips"), "{log}");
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
    let hil = Hil::start("fw_watchdog", &elf, 3.0);
    let mut port = hil.port();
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
        .find(|l| l.contains("the firmware rebooted"))
        .unwrap_or_else(|| panic!("no reset after the hang:\n{log}"));
    assert!(
        reboot.contains("watchdog reset"),
        "not the watchdog: {reboot}"
    );
    assert!(
        log.contains("outputs zeroed by the firmware"),
        "the hold did not zero the hung firmware's outputs:\n{log}"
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
