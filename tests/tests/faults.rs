//! Fault injection with real signals against the real stack, judged from the
//! simulated robot's ground truth. Safety deadlines (how soon the robot is at
//! zero duty) are asserted strictly; restart and resume times generously,
//! and printed.

use horton_system_tests::*;
use std::time::Duration;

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
    let (up, ns) = start_driven(name, 25.0);
    let (old_pid, t_kill) = signal_service(&ns, service, libc::SIGKILL);
    wait_restarted(&ns, service, old_pid);
    wait_truth_past(
        &up.log_dir(),
        t_kill + 2_000_000_000,
        "ground truth past the restart",
    );
    let rows = up.truth();
    let (zero_ns, resume_ns) = zero_and_resume(&rows, t_kill);
    println!(
        "{service} SIGKILL: robot at zero after {:.1} ms, control resumed after {:?} ms",
        ms(zero_ns),
        resume_ns.map(ms)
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
    let scenario = up.scenario();
    assert!(
        zero_ns <= scenario.zero_deadline_ns(),
        "zero after {zero_ns} ns > hold_s + one period"
    );
    let resume_ns = resume_ns.expect("gated control never resumed after the supervisor restart");
    assert!(
        resume_ns <= 500_000_000,
        "control resumed only {:.0} ms after the kill",
        ms(resume_ns)
    );
    // Seen what it needs: stop as Ctrl-C does, not at --duration.
    let output = up.interrupt(Duration::from_secs(60));
    assert!(output.status.success(), "{}", describe(&output));
    assert_safe(&rows, &scenario, "supervisor SIGKILL");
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
        zero_ns <= up.scenario().zero_deadline_ns(),
        "zero after {zero_ns} ns"
    );
    assert!(
        resume_ns.is_some(),
        "control never resumed after the controller restart"
    );
    let output = up.interrupt(Duration::from_secs(60));
    assert!(output.status.success(), "{}", describe(&output));
}
