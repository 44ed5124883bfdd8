//! `horton-sim`: the simulated Horton robot, runnable on its own as a real
//! robot would be. It owns a pseudo-terminal (the driver opens
//! `<log-dir>/robot.pty`), speaks the serial protocol as the firmware does,
//! integrates the true plant in real time at `sim.step_s` and appends the
//! ground truth to `<log-dir>/sim_truth.csv`. It never joins the bus.

mod shell;
mod stepped;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::Parser;
use horton_config::Config;
use horton_protocol::{PROTOCOL_VERSION, PROTOCOL_VERSION_1};
use horton_sim::link::{LinkChange, LinkMonitor};
use horton_sim::report::{LinkStats, Reporter};
use horton_sim::truth::{self, AppendStart};
use horton_sim::{Outbox, Robot, RobotSettings, faults, params};

use shell::clock::{monotonic_ns, run_start_ns};
use shell::pty::{Pty, Read, Wait};
use shell::signals;
use shell::truth_file::TruthFile;

/// The symlink to the slave, in the log directory.
const PTY_LINK: &str = "robot.pty";
/// After a hang-up on the master, sleep this long before watching it again.
const HANGUP_BACKOFF_NS: u64 = 5_000_000;
/// The loop wakes at least this often to hand rows to the writer and watch
/// the link (the robot's own wake-ups, one per sensor frame, come sooner).
const HOUSEKEEPING_EVERY_NS: u64 = 50_000_000;
/// A wake-up this late means the machine did not run the simulator in time:
/// its ground truth then shows a robot that stood still for that long, which
/// a microcontroller never does (counted and printed, to explain a failure).
const LATE_WAKE_NS: u64 = 2_000_000;
/// The link-health line is printed at most this often.
const REPORT_EVERY_NS: u64 = 5_000_000_000;

#[derive(Parser, Debug)]
#[command(
    name = "horton-sim",
    about = "The simulated Horton robot: a pseudo-terminal at <log-dir>/robot.pty speaking \
             the serial protocol, and the ground truth in <log-dir>/sim_truth.csv"
)]
struct Cli {
    /// Where robot.pty and sim_truth.csv go [default: $HORTON_LOG_DIR, else .]
    #[arg(long, value_name = "DIR")]
    log_dir: Option<PathBuf>,
    /// The config file [default: $HORTON_CONFIG, else config/horton.toml]
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Stop cleanly after this many seconds
    #[arg(long, value_name = "SECS")]
    duration: Option<f64>,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err((code, why)) => {
            eprintln!("horton-sim: {why}");
            ExitCode::from(code)
        }
    }
}

type Failure = (u8, String);

fn fail(e: impl std::fmt::Display) -> Failure {
    (horton_exit::SERVICE_FAILED, e.to_string())
}

/// The config loaded but the robot cannot be built from it: a restart would refuse again.
fn refuse(e: impl std::fmt::Display) -> Failure {
    (horton_exit::REFUSED, e.to_string())
}

fn run(cli: Cli) -> Result<(), Failure> {
    let boot_ns = monotonic_ns();
    let config_path = horton_config::resolve_path(cli.config.as_deref());
    let config =
        horton_config::load(&config_path).map_err(|e| (horton_exit::BAD_CONFIG, e.to_string()))?;
    let duration_ns = match cli.duration {
        Some(s) if s.is_finite() && s > 0.0 => Some((s * 1e9) as u64),
        Some(s) => {
            return Err((
                horton_exit::BAD_CONFIG,
                format!("--duration {s}: must be a positive number of seconds"),
            ));
        }
        None => None,
    };
    let log_dir = cli
        .log_dir
        .or_else(|| {
            std::env::var_os("HORTON_LOG_DIR")
                .filter(|d| !d.is_empty())
                .map(PathBuf::from)
        })
        .unwrap_or_else(|| PathBuf::from("."));
    std::fs::create_dir_all(&log_dir).map_err(|e| {
        fail(format!(
            "cannot create the log directory {}: {e}",
            log_dir.display()
        ))
    })?;

    signals::install().map_err(|e| fail(format!("cannot install signal handlers: {e}")))?;
    let pty = Pty::open(&log_dir.join(PTY_LINK)).map_err(|e| {
        fail(format!(
            "cannot create the pseudo-terminal and {PTY_LINK}: {e}"
        ))
    })?;
    // Lockstep: the run starts (simulated time 0, the robot's boot) once the
    // stack is ready; until then nothing of the robot exists.
    let lockstep = shell::clock::lockstep();
    let boot_ns = match lockstep {
        Some(clock) => {
            if let Some(sig) = stepped::start(clock) {
                println!("horton-sim: stopped on {sig} before the lockstep run started");
                pty.remove_link();
                return Ok(());
            }
            monotonic_ns()
        }
        None => boot_ns,
    };

    let run_start = run_start_ns(boot_ns);
    let settings = RobotSettings::from_config(&config, run_start, boot_ns).map_err(refuse)?;
    let plant_params = params::plant_params(&config);

    let truth_path = log_dir.join(truth::FILE_NAME);
    let (truth_file, last_row) = TruthFile::open(&truth_path, boot_ns)
        .map_err(|e| fail(format!("cannot open {}: {e}", truth_path.display())))?;

    let start_ns = monotonic_ns();
    let mut robot =
        Robot::new(plant_params.clone(), settings.clone(), start_ns, last_row).map_err(refuse)?;
    announce(
        &config,
        &config_path,
        &settings,
        &plant_params,
        &pty,
        &log_dir,
        &truth_file,
        &robot,
    );

    let mut out = Outbox::default();
    // In lockstep the host asks for the hello (an unasked one at boot would
    // reach it after its request and read as a reboot).
    if lockstep.is_none() {
        robot.boot(&mut out);
    }
    let mut sim = Shell {
        pty,
        truth: Some(truth_file),
        tx_dropped_bytes: 0,
        need_delimiter: false,
        link: LinkMonitor::default(),
        reporter: Reporter::new(REPORT_EVERY_NS),
    };
    sim.emit(&mut out);

    let mut buf = [0u8; 4096];
    let mut watch_from_ns = 0;
    let mut lockstep_line = None;
    let (mut late_wakes, mut worst_late_ns) = (0u64, 0u64);
    let stop_reason = if let Some(clock) = lockstep {
        let (reason, stats) = stepped::run(clock, &mut robot, &mut sim, &mut out);
        lockstep_line = Some(stats);
        reason
    } else {
        loop {
            if let Some(sig) = signals::stop_requested() {
                break sig.to_string();
            }
            let now = monotonic_ns();
            if duration_ns.is_some_and(|d| now >= start_ns + d) {
                break "the end of --duration".to_string();
            }
            robot.advance_to(now, &mut out);
            sim.emit(&mut out);
            sim.housekeeping(now, &robot);

            let deadline = robot.next_wake_ns().min(now + HOUSEKEEPING_EVERY_NS);
            let timeout = deadline.saturating_sub(monotonic_ns());
            let watch = monotonic_ns() >= watch_from_ns;
            let woke = sim.pty.wait(timeout, watch);
            if let Wait::Timeout = woke {
                let late_ns = monotonic_ns().saturating_sub(deadline);
                if late_ns > LATE_WAKE_NS {
                    late_wakes += 1;
                    worst_late_ns = worst_late_ns.max(late_ns);
                }
            }
            // Bytes are read on every wake-up (at least every plant step), not
            // only when poll says so: a host that writes a frame and dies at
            // once shows the hang-up before the tty layer has passed the
            // frame on, and a real robot still receives it on time, not
            // after the backoff (the stale command would then arrive after
            // the hold had zeroed the robot).
            let hung_up = loop {
                match sim.pty.read(&mut buf) {
                    Read::Bytes(n) => {
                        robot.receive(monotonic_ns(), &buf[..n], &mut out);
                        sim.emit(&mut out);
                    }
                    Read::Empty => break false,
                    Read::HangUp => break true,
                }
            };
            if hung_up || woke == Wait::HangUp {
                watch_from_ns = monotonic_ns() + HANGUP_BACKOFF_NS;
            }
        }
    };

    // Rows up to now, then everything to disk, the symlink gone.
    let end_ns = monotonic_ns();
    robot.advance_to(end_ns, &mut out);
    sim.emit(&mut out);
    if let Some(t) = sim.truth.as_mut()
        && let Err(e) = t.finish()
    {
        eprintln!("horton-sim: writing {}: {e}", truth_path.display());
    }
    sim.pty.remove_link();
    let c = robot.counters();
    println!(
        "horton-sim: stopped on {stop_reason} after {:.1} s: {} truth rows, {} sensor frames \
         ({} skipped), {} hellos, {} commands applied, {} hold expiries, {} frames held back",
        (end_ns - start_ns) as f64 * 1e-9,
        sim.truth.as_ref().map_or(0, |t| t.rows()),
        c.sensor_frames,
        c.sensor_frames_skipped,
        c.hellos_sent,
        c.commands_applied,
        c.hold_expiries,
        c.frames_held_back
    );
    println!("horton-sim: {}", sim.stats(&robot).line());
    if late_wakes > 0 {
        println!(
            "horton-sim: woke more than {} ms late {late_wakes} times (worst {:.1} ms): \
             the machine was too loaded to run the robot in real time then",
            LATE_WAKE_NS / 1_000_000,
            worst_late_ns as f64 * 1e-6
        );
    }
    if let Some(line) = lockstep_line {
        println!("horton-sim: lockstep: {line}");
    }
    Ok(())
}

/// The shell's own state around the robot.
struct Shell {
    pub(crate) pty: Pty,
    /// `None` after a write error: the robot goes on without ground truth.
    truth: Option<TruthFile>,
    tx_dropped_bytes: u64,
    /// A write was cut short: the next one starts with a delimiter, so that
    /// the torn frame does not swallow the next one.
    need_delimiter: bool,
    link: LinkMonitor,
    reporter: Reporter,
}

impl Shell {
    /// Sends the robot's bytes and writes its rows.
    pub(crate) fn emit(&mut self, out: &mut Outbox) {
        if !out.tx.is_empty() {
            if self.need_delimiter {
                out.tx.insert(0, horton_protocol::DELIMITER);
            }
            let sent = self.pty.write(&out.tx);
            self.need_delimiter = sent < out.tx.len();
            self.tx_dropped_bytes += (out.tx.len() - sent) as u64;
        }
        if let Some(t) = self.truth.as_mut() {
            t.write_rows(&out.rows);
        }
        out.clear();
    }

    pub(crate) fn housekeeping(&mut self, now: u64, robot: &Robot) {
        if let Some(t) = self.truth.as_mut()
            && let Err(e) = t.flush_if_due(now)
        {
            eprintln!(
                "horton-sim: writing {} failed: {e}; the ground truth stops here",
                t.path().display()
            );
            self.truth = None;
        }
        match self.link.update(now, robot.decoder_stats().frames_ok) {
            Some(LinkChange::Connected) => println!("horton-sim: driver connected"),
            Some(LinkChange::Lost) => {
                println!(
                    "horton-sim: link lost (no valid frame for {} ms); holding every output at zero",
                    horton_sim::link::LINK_TIMEOUT_NS / 1_000_000
                );
                if let Err(e) = self.pty.release_exclusive() {
                    eprintln!("horton-sim: cannot clear the port's exclusive flag: {e}");
                }
            }
            None => {}
        }
        if let Some(line) = self.reporter.poll(now, &self.stats(robot)) {
            println!("horton-sim: {line}");
        }
    }

    fn stats(&self, robot: &Robot) -> LinkStats {
        let (tx_faults, rx_faults) = robot.line_fault_counts();
        LinkStats {
            rx: robot.decoder_stats(),
            tx_dropped_bytes: self.tx_dropped_bytes,
            tx_faults,
            rx_faults,
            commands_delayed: robot.delayed_commands(),
            hold_expiries: robot.counters().hold_expiries,
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn announce(
    config: &Config,
    config_path: &Path,
    s: &RobotSettings,
    plant: &horton_plant::PlantParams,
    pty: &Pty,
    log_dir: &Path,
    truth_file: &TruthFile,
    robot: &Robot,
) {
    println!(
        "horton-sim: robot on {} ({}); config {}; period {} ms, hold {} ms, plant step {} us",
        pty.slave_path().display(),
        log_dir.join(PTY_LINK).display(),
        config_path.display(),
        s.hello.period_ms,
        s.hello.hold_ms,
        s.step_ns / 1000
    );
    let how = match truth_file.start() {
        AppendStart::Header => "new",
        AppendStart::Continue => "continued",
        AppendStart::NewLine => "continued after a torn row",
    };
    println!(
        "horton-sim: ground truth {} ({how})",
        truth_file.path().display()
    );
    if let Some(gap) = robot.resumed_gap_ns() {
        println!(
            "horton-sim: resumed the plant from the last truth row, {:.3} s ago (cooled at zero duty over the gap)",
            gap as f64 * 1e-9
        );
    }
    if !(PROTOCOL_VERSION_1..=PROTOCOL_VERSION).contains(&config.robot.protocol_version) {
        println!(
            "horton-sim: warning: the config expects protocol version {}; this robot speaks {PROTOCOL_VERSION_1} or {PROTOCOL_VERSION}",
            config.robot.protocol_version
        );
    }
    for m in params::describe_mismatch(plant) {
        println!("horton-sim: {m}");
    }
    println!("horton-sim: {}", params::describe_sensors(&s.sensors));
    println!("horton-sim: {}", params::describe_link(&s.link));
    let injected = faults::describe(config);
    if injected.is_empty() {
        println!("horton-sim: no faults injected");
    } else {
        for line in injected {
            println!("horton-sim: injecting: {line}");
        }
    }
}
