//! Fault injection with real signals against the real stack, judged from the
//! simulated robot's ground truth. Safety deadlines (how soon the robot is at
//! zero duty) are asserted strictly; restart and resume times generously,
//! and printed.

use horton_system_tests::*;
use std::time::Duration;

const HOLD_NS: u64 = 20_000_000;
const PERIOD_NS: u64 = 10_000_000;
/// The CSV's rows are 1 ms apart: allow one row of resolution.
const ROW_NS: u64 = 1_000_000;

/// Starts the default scenario and waits until the robot is being driven.
fn start_driven(name: &str) -> (Up, String) {
    bin_dir();
    let ns = namespace(name);
    let dir = run_dir(name);
    let config = write_config(&dir, &ns, |t| t);
    let up = Up::start(&ns, &dir, &config, &["--duration", "25"]);
    let log_dir = up.log_dir();
    wait_until(
        Duration::from_secs(30),
        "the robot to be driven (non-zero duty in the ground truth)",
        || last_truth(&log_dir).is_some_and(|r| r.time_s > 6.0 && !all_zero(&r)),
    );
    (up, ns)
}

fn kill_service(ns: &str, service: &str, sig: i32) -> u64 {
    let (pid, _, _) = service_status(ns, service).expect("the launcher's state file");
    let pid = pid.unwrap_or_else(|| panic!("{service} is not running"));
    let t = monotonic_ns();
    assert_eq!(unsafe { libc::kill(pid as i32, sig) }, 0, "kill {service}");
    t
}

/// What a SIGKILL of one service did to the robot.
struct KillOutcome {
    up: Up,
    rows: Vec<TruthRow>,
    /// From the kill to the first all-zero ground-truth row.
    zero_ns: u64,
    /// From the kill to the first non-zero row after that, if control resumed.
    resume_ns: Option<u64>,
}

/// Drives the robot, SIGKILLs `service`, waits for the launcher's first
/// restart of it and two seconds of ground truth after the kill.
fn sigkill_and_watch(name: &str, service: &str) -> KillOutcome {
    let (up, ns) = start_driven(name);
    let t_kill = kill_service(&ns, service, libc::SIGKILL);
    wait_until(
        Duration::from_secs(10),
        &format!("the launcher to restart the {service}"),
        || {
            service_status(&ns, service)
                .is_some_and(|(_, restarts, state)| restarts == 1 && state == "running")
        },
    );
    let log_dir = up.log_dir();
    wait_until(
        Duration::from_secs(10),
        "ground truth past the restart",
        || last_truth(&log_dir).is_some_and(|r| r.mono_ns > t_kill + 2_000_000_000),
    );
    let rows = up.truth();
    let (zero_ns, resume_ns) = zero_and_resume(&rows, t_kill);
    println!(
        "{service} SIGKILL: robot at zero after {:.1} ms, control resumed after {:?} ms",
        zero_ns as f64 / 1e6,
        resume_ns.map(|n| n as f64 / 1e6)
    );
    KillOutcome {
        up,
        rows,
        zero_ns,
        resume_ns,
    }
}

#[test]
fn supervisor_sigkill_zeroes_the_robot_and_restarts() {
    let _serial = serial();
    let KillOutcome {
        up,
        rows,
        zero_ns,
        resume_ns,
    } = sigkill_and_watch("sup_kill", "supervisor");
    assert!(
        zero_ns <= HOLD_NS + PERIOD_NS + ROW_NS,
        "zero after {zero_ns} ns > hold_s + one period"
    );
    let resume_ns = resume_ns.expect("gated control never resumed after the supervisor restart");
    assert!(
        resume_ns <= 500_000_000,
        "control resumed only {:.0} ms after the kill",
        resume_ns as f64 / 1e6
    );
    let output = up.wait(Duration::from_secs(60));
    assert!(output.status.success(), "{}", describe(&output));
    for (i, m) in max_temps(&rows).iter().enumerate() {
        assert!(*m <= 90.0 + 1e-3, "wire {i} reached {m} C");
    }
}

#[test]
fn controller_sigkill_zeroes_through_the_supervisor_and_restarts() {
    let _serial = serial();
    let KillOutcome {
        up,
        zero_ns,
        resume_ns,
        ..
    } = sigkill_and_watch("ctl_kill", "controller");
    // The supervisor answers the next sample with zeros after its 5 ms wait.
    assert!(
        zero_ns <= HOLD_NS + PERIOD_NS + ROW_NS,
        "zero after {zero_ns} ns"
    );
    assert!(
        resume_ns.is_some(),
        "control never resumed after the controller restart"
    );
    let output = up.wait(Duration::from_secs(60));
    assert!(output.status.success(), "{}", describe(&output));
}
