//! `horton up --lockstep` (docs/ARCHITECTURE.md section 11): the launcher's
//! side of the lockstep clock. It creates the clock file in the log
//! directory (every child gets its path in `$HORTON_LOCKSTEP_CLOCK`), sets
//! where the simulator stops the time (`--duration`, simulated seconds) and
//! which processes must be ready before the run starts, and watches the
//! clock for the status line and the end. Its own restarts and stop grace
//! stay on the wall clock, so they work while the simulated time stands still.

use horton_bus::lockstep::{self, Clock, EPOCH_NS, NO_LIMIT, Slot};
use horton_config::Config;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Lockstep needs a simulated robot to move the clock: horton-sim
/// (`robot.port = "sim"`) or horton-hil, the firmware under simavr
/// (`"simavr"`), whose MCU clock is then the run's.
pub fn check(config: &Config, config_path: &Path, port: Option<&str>) -> Result<(), String> {
    if let Some(port) = port {
        return Err(format!(
            "--lockstep runs only against a simulated robot (robot.port = \"sim\" or \"simavr\"); --port {port} names a real robot"
        ));
    }
    if !matches!(config.robot.port.as_str(), "sim" | "simavr") {
        return Err(format!(
            "--lockstep runs only against a simulated robot: {} has robot.port = \"{}\", not \"sim\" or \"simavr\"",
            config_path.display(),
            config.robot.port
        ));
    }
    Ok(())
}

/// The run's clock, installed as the launcher's own.
pub struct Lockstep {
    pub path: PathBuf,
}

/// Creates `<log_dir>/lockstep.clock` and makes it this process's clock.
pub fn create(
    log_dir: &Path,
    duration_s: Option<f64>,
    controller_reports: bool,
) -> Result<Lockstep, String> {
    let path = log_dir.join(lockstep::FILE_NAME);
    let until = duration_s.map_or(NO_LIMIT, |d| EPOCH_NS + (d * 1e9).round() as u64);
    // A controller given with --controller is not ours (but for calibrate's
    // excitation): it is not asked to report, and the simulator's answer
    // wait covers it.
    let mut expected = Slot::Trajectory.bit() | Slot::Supervisor.bit() | Slot::Logger.bit();
    if controller_reports {
        expected |= Slot::Controller.bit();
    }
    let clock = Clock::create(&path, until, expected)
        .map_err(|e| format!("cannot create the lockstep clock {}: {e}", path.display()))?;
    lockstep::install(clock)?;
    Ok(Lockstep { path })
}

/// What the launcher's tick learns from the clock.
pub struct Seen {
    /// A status line is due.
    pub status_due: Option<StatusDue>,
    /// The simulated time reached the end of `--duration`.
    pub ended: bool,
}

/// A status line on the simulated clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StatusDue {
    /// Simulated seconds since the run started, to print.
    pub elapsed_s: f64,
    /// Simulated time since the previous line: the launcher's 20-ms tick
    /// may see more or less than a second go by, and the line's rate is
    /// over what did.
    pub window: Duration,
}

/// When the status lines are due on the simulated clock: one per simulated
/// second at most, none for the seconds a tick skipped.
#[derive(Debug)]
struct LineSchedule {
    next_line_ns: u64,
    last_line_ns: u64,
}

impl Default for LineSchedule {
    fn default() -> Self {
        LineSchedule {
            next_line_ns: EPOCH_NS + 1_000_000_000,
            last_line_ns: EPOCH_NS,
        }
    }
}

impl LineSchedule {
    fn due(&mut self, now_ns: u64) -> Option<StatusDue> {
        if now_ns < self.next_line_ns {
            return None;
        }
        let due = StatusDue {
            elapsed_s: (now_ns - EPOCH_NS) as f64 * 1e-9,
            window: Duration::from_nanos(now_ns - self.last_line_ns),
        };
        self.last_line_ns = now_ns;
        self.next_line_ns = now_ns - (now_ns - EPOCH_NS) % 1_000_000_000 + 1_000_000_000;
        Some(due)
    }
}

/// Follows the simulated time from the launcher's tick.
#[derive(Default)]
pub struct Watch {
    lines: LineSchedule,
    started_after: Option<Duration>,
    ended_after: Option<Duration>,
    wall_start: Option<std::time::Instant>,
    simulated_ns: u64,
}

impl Watch {
    pub fn observe(&mut self) -> Seen {
        let clock = lockstep::global().expect("the lockstep clock is installed");
        let wall_start = *self.wall_start.get_or_insert_with(std::time::Instant::now);
        let mut seen = Seen {
            status_due: None,
            ended: false,
        };
        if !clock.started() {
            return seen;
        }
        self.started_after
            .get_or_insert_with(|| wall_start.elapsed());
        let now = clock.now_ns();
        self.simulated_ns = now - EPOCH_NS;
        seen.status_due = self.lines.due(now);
        if now >= clock.until_ns() {
            seen.ended = true;
            self.ended_after.get_or_insert_with(|| wall_start.elapsed());
        }
        seen
    }

    /// The benchmark's line: simulated seconds against wall seconds.
    pub fn summary(&self, total: Duration) -> String {
        let sim_s = self.simulated_ns as f64 * 1e-9;
        match (self.started_after, self.ended_after) {
            (Some(start), Some(end)) => format!(
                "horton: lockstep: simulated {sim_s:.1} s in {:.2} s wall (start-up {:.2} s, run {:.2} s, shutdown {:.2} s)",
                (end - start).as_secs_f64(),
                start.as_secs_f64(),
                (end - start).as_secs_f64(),
                (total.saturating_sub(end)).as_secs_f64()
            ),
            (Some(start), None) => format!(
                "horton: lockstep: simulated {sim_s:.1} s in {:.2} s wall (start-up {:.2} s; stopped before the end)",
                (total.saturating_sub(start)).as_secs_f64(),
                start.as_secs_f64()
            ),
            _ => "horton: lockstep: the run never started (the simulator did not start the clock)"
                .to_string(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    #[test]
    fn a_line_is_due_each_simulated_second_over_the_time_that_went_by() {
        let mut lines = LineSchedule::default();
        assert_eq!(lines.due(EPOCH_NS + S - 1), None);
        let first = lines.due(EPOCH_NS + S + S / 5).expect("due after 1.2 s");
        assert_eq!(first.window, Duration::from_millis(1200));
        assert!((first.elapsed_s - 1.2).abs() < 1e-9, "{first:?}");
        // The next is due at 2 s, over the 0.8 s since the first.
        assert_eq!(lines.due(EPOCH_NS + 2 * S - 1), None);
        let second = lines.due(EPOCH_NS + 2 * S).expect("due at 2 s");
        assert_eq!(second.window, Duration::from_millis(800));
    }

    #[test]
    fn skipped_seconds_make_one_line_over_all_of_them() {
        let mut lines = LineSchedule::default();
        let due = lines.due(EPOCH_NS + 3 * S + S / 2).expect("due at 3.5 s");
        assert_eq!(due.window, Duration::from_millis(3500));
        assert_eq!(lines.due(EPOCH_NS + 4 * S - 1), None);
        assert_eq!(
            lines.due(EPOCH_NS + 4 * S).map(|d| d.window),
            Some(Duration::from_millis(500))
        );
    }
}
