//! The real `horton-sim` binary, as a driver sees it: through the
//! `<log-dir>/robot.pty` symlink, opened with serialport (`exclusive(false)`),
//! and through the ground truth it writes. Every wait has a deadline.

use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use horton_protocol::{CommandFrame, Hello, HostFrame, RobotFrame};
use horton_sim::truth::{self, TruthRow};
mod common;
use common::link::{Link, monotonic_ns};

const MS: u64 = 1_000_000;

/// The machine has 2 cores: tests that judge timing run one at a time.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}
const HOLD_NS: u64 = 20 * MS;
const STEP_NS: u64 = MS;

fn config_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/horton.toml")
}

/// The default config with some `[sim]` keys set otherwise (each replaces
/// its line in the `[sim]` table), written into `dir`.
fn sim_config(dir: &Path, overrides: &[(&str, &str)]) -> PathBuf {
    let text = std::fs::read_to_string(config_path()).unwrap();
    let sim_at = text.find("\n[sim]\n").expect("a [sim] table");
    let (head, tail) = text.split_at(sim_at);
    let mut tail = tail.to_string();
    for (key, value) in overrides {
        let at = tail
            .find(&format!("\n{key} "))
            .unwrap_or_else(|| panic!("no key {key} in [sim]"));
        let end = at + 1 + tail[at + 1..].find('\n').unwrap();
        tail.replace_range(at + 1..end, &format!("{key} = {value}"));
    }
    let path = dir.join("sim.toml");
    std::fs::write(&path, format!("{head}{tail}")).unwrap();
    path
}

/// An ideal robot: the plant is the model, the sensors are perfect and the
/// link is instant, for tests whose point is the protocol or the hold alone.
const IDEAL: &[(&str, &str)] = &[
    ("a2_mismatch", "0.0"),
    ("tau_mismatch", "0.0"),
    ("ambient_offset_c", "0.0"),
    ("temp_noise_c", "0.0"),
    ("temp_quant_c", "0.0"),
    ("temp_lag_s", "0.0"),
    ("serial_timing", "false"),
];

fn fresh_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("horton-sim-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Polls `f` every 5 ms until it gives a value or `timeout` passes.
fn wait_for<T>(timeout: Duration, what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(
            Instant::now() < deadline,
            "timed out after {timeout:?} waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// A running simulator; killed if the test panics.
struct Sim {
    child: Option<Child>,
    dir: PathBuf,
    log: PathBuf,
}

impl Sim {
    fn start(dir: &Path) -> Self {
        Self::start_as(dir, &[])
    }

    /// `wrapper`: a command to run the binary under (e.g. setpriv).
    fn start_as(dir: &Path, wrapper: &[&str]) -> Self {
        Self::spawn(dir, wrapper, &config_path(), &[])
    }

    fn spawn(dir: &Path, wrapper: &[&str], config: &Path, extra_args: &[&str]) -> Self {
        let log = dir.join("sim.log");
        let out = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log)
            .unwrap();
        let bin = env!("CARGO_BIN_EXE_horton-sim");
        let mut cmd = match wrapper {
            [] => Command::new(bin),
            [first, rest @ ..] => {
                let mut c = Command::new(first);
                c.args(rest).arg(bin);
                c
            }
        };
        let child = cmd
            .arg("--log-dir")
            .arg(dir)
            .args(extra_args)
            .env("HORTON_CONFIG", config)
            .env_remove("HORTON_LOG_DIR")
            .stdout(out.try_clone().unwrap())
            .stderr(out)
            .spawn()
            .expect("horton-sim starts");
        Self {
            child: Some(child),
            dir: dir.to_path_buf(),
            log,
        }
    }

    fn link(&self) -> PathBuf {
        self.dir.join("robot.pty")
    }

    fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Waits until the simulator announced its pty and the symlink points at
    /// an existing device; returns the device.
    fn wait_ready(&self, announcements: usize) -> PathBuf {
        wait_for(Duration::from_secs(20), "the simulator's robot.pty", || {
            if self.log().matches("horton-sim: robot on").count() < announcements {
                return None;
            }
            std::fs::read_link(self.link()).ok().filter(|t| t.exists())
        })
    }

    fn signal(&self, sig: libc::c_int) {
        let pid = self.child.as_ref().unwrap().id() as libc::pid_t;
        // SAFETY: a signal to our own child, which we have not reaped.
        assert_eq!(unsafe { libc::kill(pid, sig) }, 0);
    }

    /// Sends `sig` and waits (bounded) for the exit.
    fn stop(&mut self, sig: libc::c_int) -> ExitStatus {
        self.signal(sig);
        let mut child = self.child.take().unwrap();
        wait_for(Duration::from_secs(10), "the simulator to exit", || {
            child.try_wait().unwrap()
        })
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn rows(dir: &Path) -> Vec<TruthRow> {
    truth::read(&dir.join(truth::FILE_NAME)).unwrap_or_default()
}

/// Waits until the truth holds a row at or after `mono_ns`.
fn rows_until(dir: &Path, mono_ns: u64) -> Vec<TruthRow> {
    wait_for(Duration::from_secs(10), "truth rows", || {
        let r = rows(dir);
        r.last().is_some_and(|l| l.mono_ns >= mono_ns).then_some(r)
    })
}

#[test]
fn hello_on_request_sensor_frames_at_the_period_and_a_clean_stop() {
    let _serial = serial();
    let dir = fresh_dir("hello");
    let mut sim = Sim::start(&dir);
    let slave = sim.wait_ready(1);
    let mut link = Link::open(&sim.link());
    let hello = link.hello();
    assert_eq!(
        hello,
        Hello::new(20, 10),
        "version, counts, hold_ms and period_ms"
    );

    let mut got = Vec::new();
    link.read_until(Duration::from_secs(10), "100 sensor frames", |f, at| {
        if let RobotFrame::Sensor(s) = f {
            got.push((s, at));
        }
        (got.len() == 100).then_some(())
    });
    let span = got[99].1 - got[0].1;
    let clock_us = got[99].0.mcu_time_us.wrapping_sub(got[0].0.mcu_time_us);
    println!("100 sensor frames over {span:?}; robot clock {clock_us} us");
    for w in got.windows(2) {
        assert_eq!(w[1].0.seq, w[0].0.seq.wrapping_add(1), "seq counts frames");
        // Sampled on the 10 ms grid (a frame the robot was too late for is
        // skipped, never sent late).
        let d = w[1].0.mcu_time_us.wrapping_sub(w[0].0.mcu_time_us);
        assert!(d > 0 && d % 10_000 == 0, "mcu_time_us step {d}");
    }
    // 99 periods: generous bounds, this machine stalls now and then.
    assert!(
        span > Duration::from_millis(800) && span < Duration::from_millis(3000),
        "{span:?}"
    );
    assert!((990_000..1_500_000).contains(&clock_us), "{clock_us}");

    let status = sim.stop(libc::SIGTERM);
    assert!(
        status.success(),
        "exit on SIGTERM: {status:?}\n{}",
        sim.log()
    );
    assert!(
        std::fs::symlink_metadata(sim.link()).is_err(),
        "the symlink is removed"
    );
    assert!(sim.log().contains("driver connected"), "{}", sim.log());
    assert!(sim.log().contains("stopped on SIGTERM"), "{}", sim.log());
    assert!(slave.starts_with("/dev/pts"), "{}", slave.display());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The duty in effect at `at_ns`: a row's duty holds from its `mono_ns` on.
fn duty_at(rows: &[TruthRow], at_ns: u64) -> [f64; 10] {
    rows.iter()
        .rev()
        .find(|r| r.mono_ns <= at_ns)
        .expect("a row before")
        .duty
}

/// One heating cycle on wire 0: full duty every 10 ms for 300 ms, then
/// silence. Returns (first write, last write's (before, after), an upper
/// bound on when the robot received the last command).
fn heat_then_stop(link: &mut Link) -> (u64, (u64, u64), u64) {
    let mut full = [0.0f32; 10];
    full[0] = 1.0;
    let (first_write, _) = link.send(&HostFrame::Command(CommandFrame::from_duty(0, &full)));
    let mut last = (0, 0);
    for k in 1..30u32 {
        std::thread::sleep(Duration::from_millis(10));
        last = link.send(&HostFrame::Command(CommandFrame::from_duty(k, &full)));
    }
    // A hello request right behind the last command: the robot reads them in
    // order, so it had the command before its hello came back.
    link.send(&HostFrame::HelloRequest);
    let received_by = link.read_until(Duration::from_secs(5), "the hello", |f, _| {
        matches!(f, RobotFrame::Hello(_)).then(monotonic_ns)
    });
    (first_write, last, received_by)
}

#[test]
fn a_full_duty_command_heats_its_wire_and_the_hold_zeroes_it_in_time() {
    let _serial = serial();
    let dir = fresh_dir("hold");
    // The hold measured from the host's write: without serial timing, so
    // that receipt is the write (the timed link has its own test below).
    let sim = Sim::spawn(&dir, &[], &sim_config(&dir, IDEAL), &[]);
    sim.wait_ready(1);
    let mut link = Link::open(&sim.link());
    link.hello();

    // The pseudo-terminal on this kind of machine now and then takes
    // milliseconds to deliver (VM scheduling; measured p99 2-27 ms with no
    // simulator involved), so the host-side deadline "last write + hold + one
    // step" holds only when delivery took under a step. The robot's own
    // promise, zero by receipt + hold, is asserted on every cycle; the
    // host-side deadline on the first cycle whose delivery was prompt.
    let mut prompt_cycle_seen = false;
    for cycle in 0..3 {
        let (first_write, (last_before, last_after), received_by) = heat_then_stop(&mut link);
        let all = rows_until(&dir, last_after + HOLD_NS + 100 * MS);
        let all: Vec<TruthRow> = all
            .into_iter()
            .filter(|r| r.mono_ns + 50 * MS > first_write)
            .collect();

        let on: Vec<&TruthRow> = all.iter().filter(|r| r.duty[0] > 0.0).collect();
        assert!(!on.is_empty(), "no row with duty_0 > 0");
        for r in &on {
            assert_eq!(r.duty[0], 1.0, "full duty travels as 10000 counts");
        }
        assert!(
            all.iter().all(|r| r.duty[1..].iter().all(|&u| u == 0.0)),
            "only wire 0"
        );
        let before = all
            .iter()
            .rev()
            .find(|r| r.mono_ns < first_write)
            .expect("rows before");
        let hottest = on.iter().map(|r| r.temps_c[0]).fold(f64::MIN, f64::max);
        println!(
            "cycle {cycle}: wire 0 {:.2} C before, {hottest:.2} C after 0.3 s on",
            before.temps_c[0]
        );
        assert!(hottest > before.temps_c[0] + 5.0, "the wire heats");

        let last_on = on.last().unwrap().mono_ns;
        let first_zero = all.iter().find(|r| r.mono_ns > last_on).unwrap().mono_ns;
        let delivery_bound = received_by - last_before;
        println!(
            "cycle {cycle}: zero {:.3} ms after the last write; delivery took < {:.3} ms",
            (first_zero as f64 - last_after as f64) / 1e6,
            delivery_bound as f64 / 1e6
        );
        // The robot's promise: zero at receipt + hold at the latest, and from
        // then on (through the rest of the window).
        let robot_deadline = received_by + HOLD_NS;
        assert_eq!(
            duty_at(&all, robot_deadline),
            [0.0; 10],
            "not zero at receipt + hold"
        );
        assert!(
            all.iter()
                .filter(|r| r.mono_ns > robot_deadline)
                .all(|r| r.duty == [0.0; 10])
        );
        // And not cut short: it zeroes at the last step boundary before the
        // hold lapses, so it held at least hold_ms less one step from the write.
        assert!(
            first_zero + STEP_NS > last_before + HOLD_NS,
            "zeroed too early"
        );

        if delivery_bound <= STEP_NS {
            // The safety deadline of the brief, strictly: zero in effect at
            // the last write + hold + one step.
            let deadline = last_after + HOLD_NS + STEP_NS;
            assert_eq!(
                duty_at(&all, deadline),
                [0.0; 10],
                "not zero at write + hold + step"
            );
            prompt_cycle_seen = true;
            break;
        }
        // Cool down before the next cycle so that it heats from near ambient.
        std::thread::sleep(Duration::from_millis(300));
    }
    assert!(
        prompt_cycle_seen,
        "three cycles without a delivery under one step"
    );
    drop(sim);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn with_serial_timing_a_command_takes_its_wire_time_and_the_hold_runs_from_its_arrival() {
    let _serial = serial();
    let dir = fresh_dir("timed");
    // The default profile: serial timing on at 115200 baud.
    let sim = Sim::start(&dir);
    sim.wait_ready(1);
    // Announced after the pty's line (a loaded machine may look in between).
    wait_for(
        Duration::from_secs(5),
        "the simulator to announce serial timing at 115200 baud",
        || {
            sim.log()
                .contains("serial timing: 10 bits per byte at 115200 baud")
                .then_some(())
        },
    );
    let mut link = Link::open(&sim.link());
    link.hello();
    // 32 bytes at 10 bits each: 2.778 ms before the robot has the command.
    let wire_ns = (32u64 * 10 * 1_000_000_000).div_ceil(115_200);
    for cycle in 0..3u32 {
        let mut full = [0.0f32; 10];
        full[5] = 1.0;
        let (before, _) = link.send(&HostFrame::Command(CommandFrame::from_duty(cycle, &full)));
        let all = rows_until(&dir, before + HOLD_NS + wire_ns + 100 * MS);
        let on: Vec<&TruthRow> = all
            .iter()
            .filter(|r| r.mono_ns > before.saturating_sub(50 * MS) && r.duty[5] > 0.0)
            .collect();
        let first_on = on.first().expect("the command was applied").mono_ns;
        let last_on = on.last().unwrap().mono_ns;
        println!(
            "cycle {cycle}: on {:.3} ms after the write (wire time {:.3} ms), held {:.0} ms",
            (first_on as f64 - before as f64) / 1e6,
            wire_ns as f64 / 1e6,
            (last_on - first_on) as f64 / 1e6 + 1.0
        );
        // Never sooner than the last byte can arrive; the pty only adds delay.
        assert!(
            first_on >= before + wire_ns,
            "applied before its last byte arrived"
        );
        // Held from the arrival: the boundary after the last on-row is at or
        // after arrival + hold, so at or after write + wire + hold.
        assert!(
            last_on + 2 * STEP_NS > before + wire_ns + HOLD_NS,
            "the hold did not run from the arrival"
        );
        assert!(last_on - first_on < HOLD_NS, "held longer than hold_ms");
        std::thread::sleep(Duration::from_millis(100));
    }
    drop(sim);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_restarted_simulator_resumes_and_continues_the_truth_after_a_torn_row() {
    let _serial = serial();
    let dir = fresh_dir("restart");
    let mut first = Sim::start(&dir);
    first.wait_ready(1);
    let mut link = Link::open(&first.link());
    link.hello();
    let mut full = [0.0f32; 10];
    full[3] = 1.0;
    for k in 0..40u32 {
        link.send(&HostFrame::Command(CommandFrame::from_duty(k, &full)));
        std::thread::sleep(Duration::from_millis(10));
    }
    // The kill may land anywhere; wait until the heating is on disk first.
    let hot = wait_for(Duration::from_secs(10), "heated rows on disk", || {
        rows(&dir).iter().rev().find(|r| r.duty[3] > 0.0).copied()
    });
    first.stop(libc::SIGKILL);
    drop(link);
    let before = rows(&dir);
    let last_before = *before.last().unwrap();
    assert!(last_before.temps_c[3] > 30.0, "{:?}", last_before.temps_c);
    // A row torn by the kill, as if it had died inside a write.
    let path = dir.join(truth::FILE_NAME);
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(&path)
        .unwrap();
    write!(f, "{},1.234000,25.0", last_before.mono_ns + MS).unwrap();
    drop(f);

    let restart_ns = monotonic_ns();
    let mut second = Sim::start(&dir);
    second.wait_ready(2);
    let after = rows_until(&dir, restart_ns + 300 * MS);
    let status = second.stop(libc::SIGINT);
    assert!(status.success(), "exit on SIGINT: {status:?}");
    assert!(
        second.log().contains("continued after a torn row"),
        "{}",
        second.log()
    );
    assert!(
        second.log().contains("resumed the plant"),
        "{}",
        second.log()
    );

    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(
        text.lines().filter(|l| l.starts_with("mono_ns")).count(),
        1,
        "one header"
    );
    assert_eq!(text.lines().next().unwrap(), truth::header());
    let unparsed: Vec<&str> = text
        .lines()
        .skip(1)
        .filter(|l| truth::parse_row(l).is_none())
        .collect();
    assert_eq!(unparsed.len(), 1, "only the torn row: {unparsed:?}");
    assert!(unparsed[0].starts_with(&(last_before.mono_ns + MS).to_string()));
    let new_rows: Vec<&TruthRow> = after
        .iter()
        .filter(|r| r.mono_ns > last_before.mono_ns)
        .collect();
    assert!(!new_rows.is_empty());
    assert!(
        after.windows(2).all(|w| w[1].mono_ns > w[0].mono_ns),
        "time goes on"
    );
    assert!(after.len() > before.len());
    // The restarted robot starts from where the wire was, cooled over the
    // gap, not from ambient; and with every output off.
    let resumed = new_rows[0];
    println!(
        "wire 3: {:.2} C at the kill (last heated row {:.2} C), {:.2} C at the restart {:.0} ms later",
        last_before.temps_c[3],
        hot.temps_c[3],
        resumed.temps_c[3],
        (resumed.mono_ns - last_before.mono_ns) as f64 / 1e6
    );
    assert!(resumed.temps_c[3] < last_before.temps_c[3] && resumed.temps_c[3] > 27.0);
    assert_eq!(resumed.duty, [0.0; 10]);

    // The reader skips a torn last row too.
    let whole = truth::read(&path).unwrap().len();
    let text = std::fs::read(&path).unwrap();
    std::fs::write(&path, &text[..text.len() - 7]).unwrap();
    assert_eq!(truth::read(&path).unwrap().len(), whole - 1);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The `driver_child` fixture (examples/driver_child.rs), built once, by the
/// workspace build the suite already ran (`cargo xtask test` builds
/// `--all-targets` first): building `-p horton-sim` alone would unify
/// features for this package only and rebuild its dependencies.
fn driver_child_exe() -> PathBuf {
    static BUILT: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    BUILT
        .get_or_init(|| {
            let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
            let mut cmd = Command::new(cargo);
            cmd.current_dir(env!("CARGO_MANIFEST_DIR")).args([
                "build",
                "--quiet",
                "--workspace",
                "--all-targets",
            ]);
            if !cfg!(debug_assertions) {
                cmd.arg("--release");
            }
            let status = cmd.status().expect("cannot run cargo");
            assert!(status.success(), "building the driver_child fixture failed");
            // target/<profile>/deps/binary-HASH -> target/<profile>/examples/
            let exe = std::env::current_exe().unwrap();
            exe.parent()
                .and_then(Path::parent)
                .expect("the test runs from target/<profile>/deps")
                .join("examples/driver_child")
        })
        .clone()
}

fn spawn_driver_child(pty: &Path, wrapper: &[&str], mode: &str) -> (Child, BufReader<ChildStdout>) {
    let exe = driver_child_exe();
    let mut cmd = match wrapper {
        [] => Command::new(&exe),
        [first, rest @ ..] => {
            let mut c = Command::new(first);
            c.args(rest).arg(&exe);
            c
        }
    };
    let mut child = cmd
        .env("HORTON_SIM_TEST_OPEN", pty)
        .env("HORTON_SIM_TEST_MODE", mode)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let out = BufReader::new(child.stdout.take().unwrap());
    (child, out)
}

/// Waits (bounded) for the child's "OPENED" line; the reading thread keeps
/// the deadline even if the child hangs.
fn wait_opened(out: BufReader<ChildStdout>) -> String {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        // Read to the end so that the child never writes to a closed pipe.
        for line in out.lines().map_while(Result::ok) {
            if line.contains("OPENED") {
                let _ = tx.send(line);
            }
        }
    });
    rx.recv_timeout(Duration::from_secs(15))
        .expect("the driver child opened the port and got a hello")
}

/// Starts a driver child, waits until it has talked to the robot, SIGKILLs it.
fn driver_then_sigkill(pty: &Path, wrapper: &[&str], mode: &str) -> String {
    let (mut child, out) = spawn_driver_child(pty, wrapper, mode);
    let line = wait_opened(out);
    child.kill().unwrap();
    child.wait().unwrap();
    line
}

#[test]
fn a_driver_killed_by_sigkill_can_reopen_the_port_as_an_ordinary_user() {
    let _serial = serial();
    let dir = fresh_dir("reopen");
    // As root, run the simulator and the drivers as nobody: the exclusive
    // lock trap of docs/ARCHITECTURE.md section 9 only shows for an ordinary user.
    let root = unsafe { libc::geteuid() } == 0;
    let wrapper: &[&str] = if root {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o777)).unwrap();
        &[
            "setpriv",
            "--reuid=65534",
            "--regid=65534",
            "--clear-groups",
        ]
    } else {
        &[]
    };
    let sim = Sim::start_as(&dir, wrapper);
    sim.wait_ready(1);
    let pty = sim.link();

    // As the driver opens it: a restart reopens at once, first try.
    println!("driver: {}", driver_then_sigkill(&pty, wrapper, "shared"));
    let line = driver_then_sigkill(&pty, wrapper, "shared");
    println!("restarted driver: {line}");
    assert!(line.contains("after 1 tries"), "{line}");
    if root {
        assert!(line.contains("uid 65534"), "{line}");
    }
    // A driver that took the exclusive lock and was killed: a real port's
    // last close would drop the lock; the simulator drops it when it sees
    // the link lost, so a restarted driver gets in after its backoff.
    println!(
        "exclusive driver: {}",
        driver_then_sigkill(&pty, wrapper, "exclusive")
    );
    let line = driver_then_sigkill(&pty, wrapper, "shared retry");
    println!("restarted driver after the exclusive one: {line}");
    drop(sim);
    let mut log = String::new();
    std::fs::File::open(dir.join("sim.log"))
        .unwrap()
        .read_to_string(&mut log)
        .unwrap();
    assert!(log.contains("driver connected"), "{log}");
    assert!(log.contains("link lost"), "{log}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn injected_faults_corrupt_the_line_and_the_readings_and_the_robot_lives_on() {
    let _serial = serial();
    let dir = fresh_dir("faults");
    // The default config with faults added (the simulator's run starts at
    // its own boot here: no launcher sets HORTON_RUN_START_NS).
    let mut text = std::fs::read_to_string(config_path()).unwrap();
    text.push_str(
        "\n[sim.faults]\nbit_flip_rate = 0.002\ngarbage_rate = 0.05\ncommand_delay_max_s = 0.01\n\
         [[sim.faults.sensor]]\nwire = \"L2+\"\nstart_s = 0.0\nend_s = 100.0\nkind = \"nan\"\n\
         [[sim.faults.sensor]]\nwire = \"S1-\"\nstart_s = 0.0\nend_s = 100.0\nkind = \"out_of_range\"\n",
    );
    let config = dir.join("faults.toml");
    std::fs::write(&config, text).unwrap();
    let mut sim = Sim::spawn(&dir, &[], &config, &["--duration", "6"]);
    sim.wait_ready(1);
    // The announcements follow the pty's line; a loaded machine may run the
    // test between them.
    for what in [
        "bit flips",
        "garbage",
        "random delay",
        "thermocouple L2+ reads NaN",
        "S1- reads -100 C",
    ] {
        wait_for(
            Duration::from_secs(5),
            &format!("the simulator to announce {what}"),
            || sim.log().contains(what).then_some(()),
        );
    }
    let mut link = Link::open(&sim.link());
    let mut frames = 0;
    link.read_until(Duration::from_secs(10), "300 sensor frames", |f, _| {
        if let RobotFrame::Sensor(s) = f {
            assert!(!s.temp_valid(2), "L2+ reads NaN");
            assert_eq!(s.temperature_c()[7], -100.0, "S1- out of range");
            assert!(s.temp_valid(0) && s.temp_valid(9));
            frames += 1;
        }
        (frames == 300).then_some(())
    });
    // About 48 bytes per frame at 0.002 flips per byte and 5% garbage: some
    // of the 300 frames' worth came corrupted, and the decoder said so.
    let st = link.decoder.stats();
    println!("client decoder after 300 good frames: {st:?}");
    assert!(st.rejected() > 0, "{st:?}");
    // Commands still get through, delayed, and the robot stops by itself.
    for k in 0..100u32 {
        link.send(&HostFrame::Command(CommandFrame::from_duty(k, &[0.0; 10])));
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut child = sim.child.take().unwrap();
    let status = wait_for(Duration::from_secs(10), "the end of --duration", || {
        child.try_wait().unwrap()
    });
    assert!(status.success(), "{status:?}\n{}", sim.log());
    let log = sim.log();
    assert!(log.contains("stopped on the end of --duration"), "{log}");
    let applied: u64 = log
        .split("commands applied")
        .next()
        .and_then(|head| head.rsplit(", ").next())
        .and_then(|n| n.trim().parse().ok())
        .unwrap_or_else(|| panic!("no command count in:\n{log}"));
    println!("commands applied: {applied} of 100 sent");
    assert!(applied > 50 && applied < 100, "{applied}");
    assert!(log.contains("injected: bits flipped"), "{log}");
    let _ = std::fs::remove_dir_all(&dir);
}
