//! Driving a run: start the default scenario and wait until the robot is
//! driven, signal its services, wait for restarts and for ground truth.

use crate::{
    Up, all_zero, bin_dir, last_truth, monotonic_ns, namespace, run_dir, service_status,
    wait_until, write_config,
};
use std::path::Path;
use std::process::Output;
use std::time::Duration;

/// Starts the default scenario for at most `duration_s` and waits until the
/// robot is driven past the trajectory's last waypoint; (the run, its namespace).
pub fn start_driven(name: &str, duration_s: f64) -> (Up, String) {
    start_driven_with(name, duration_s, |t| t)
}

/// [`start_driven`] with `edit` applied to the config's text.
pub fn start_driven_with(
    name: &str,
    duration_s: f64,
    edit: impl FnOnce(String) -> String,
) -> (Up, String) {
    bin_dir();
    let ns = namespace(name);
    let dir = run_dir(name);
    let config = write_config(&dir, &ns, edit);
    let driven_after_s = up_scenario_time(&config) + 1.0;
    let up = Up::start(&ns, &dir, &config, &["--duration", &duration_s.to_string()]);
    let log_dir = up.log_dir();
    wait_until(
        Duration::from_secs(30),
        "the robot to be driven (non-zero duty in the ground truth)",
        || last_truth(&log_dir).is_some_and(|r| r.time_s > driven_after_s && !all_zero(&r)),
    );
    (up, ns)
}

fn up_scenario_time(config: &Path) -> f64 {
    crate::Scenario::load(config).setpoint_time_s
}

impl Up {
    /// The scenario of this run's config.
    pub fn scenario(&self) -> crate::Scenario {
        crate::Scenario::load(&self.config)
    }

    /// Stops the run as Ctrl-C does (SIGINT to `horton up`) and waits for
    /// it to exit within `timeout`: for tests that have seen what they need
    /// before `--duration` ends. The launcher stops in the same safe order
    /// and prints the same summary.
    pub fn interrupt(self, timeout: Duration) -> Output {
        signal(self.pid(), libc::SIGINT, "horton up");
        self.wait(timeout)
    }
}

/// Sends `sig` to `pid`; returns CLOCK_MONOTONIC just before.
pub fn signal(pid: u32, sig: i32, what: &str) -> u64 {
    let t = monotonic_ns();
    // SAFETY: kill(2) with a pid we read from the launcher or spawned.
    assert_eq!(unsafe { libc::kill(pid as i32, sig) }, 0, "kill {what}");
    t
}

/// Sends `sig` to a running service of the stack: its pid and the time of the signal.
pub fn signal_service(ns: &str, service: &str, sig: i32) -> (u32, u64) {
    let (pid, _, _) = service_status(ns, service).expect("the launcher's state file");
    let pid = pid.unwrap_or_else(|| panic!("{service} is not running"));
    (pid, signal(pid, sig, service))
}

/// How many times the launcher has restarted `service`.
pub fn restarts(ns: &str, service: &str) -> u64 {
    service_status(ns, service)
        .unwrap_or_else(|| panic!("{service} in the launcher's state file"))
        .1
}

/// Waits for the launcher's first restart of `service`; its new pid.
pub fn wait_restarted(ns: &str, service: &str, old_pid: u32) -> u32 {
    let mut pid = 0;
    wait_until(
        Duration::from_secs(10),
        &format!("the launcher to restart the {service}"),
        || match service_status(ns, service) {
            Some((Some(p), 1, state)) if state == "running" && p != old_pid => {
                pid = p;
                true
            }
            _ => false,
        },
    );
    pid
}

/// Waits (15 s at most) until the ground truth in `truth_dir` passes `mono_ns`.
pub fn wait_truth_past(truth_dir: &Path, mono_ns: u64, what: &str) {
    wait_until(Duration::from_secs(15), what, || {
        last_truth(truth_dir).is_some_and(|r| r.mono_ns > mono_ns)
    });
}

/// CLOCK_MONOTONIC at which process `pid` started, from /proc (10 ms ticks).
pub fn process_start_mono_ns(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Field 22 (starttime); the fields after the command name start at 3.
    let ticks: u64 = stat
        .rsplit_once(')')?
        .1
        .split_whitespace()
        .nth(19)?
        .parse()
        .ok()?;
    // SAFETY: sysconf and clock_gettime write only to what we pass.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as u64;
    let now = |clock| {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        unsafe { libc::clock_gettime(clock, &mut ts) };
        ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
    };
    // starttime counts from boot on CLOCK_BOOTTIME, which runs ahead of
    // CLOCK_MONOTONIC by the time the machine was suspended.
    let suspended_ns = now(libc::CLOCK_BOOTTIME).saturating_sub(now(libc::CLOCK_MONOTONIC));
    (ticks * (1_000_000_000 / hz)).checked_sub(suspended_ns)
}
