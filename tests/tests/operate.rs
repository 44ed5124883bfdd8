//! Operating a running stack from a second terminal: e-stop (latched, also
//! across a supervisor restart), arm, disarm and a live controller swap,
//! judged from the robot's ground truth.

use horton_system_tests::*;
use std::process::Command;
use std::time::Duration;

/// Runs `horton SUBCOMMAND --ns NS REST...` and asserts it succeeds; returns its stdout.
fn horton(ns: &str, args: &[&str]) -> String {
    let out = Command::new(bin_dir().join("horton"))
        .arg(args[0])
        .args(["--ns", ns])
        .args(&args[1..])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "horton {args:?} failed: {}",
        describe(&out)
    );
    String::from_utf8_lossy(&out.stdout).to_string()
}

fn truth_until(up: &Up, t_ns: u64) -> Vec<TruthRow> {
    let log_dir = up.log_dir();
    wait_until(
        Duration::from_secs(10),
        "ground truth to reach the moment asked for",
        || last_truth(&log_dir).is_some_and(|r| r.mono_ns >= t_ns),
    );
    up.truth()
}

/// The first all-zero truth row after `t_ns`, in ns after it.
fn zero_after(rows: &[TruthRow], t_ns: u64, what: &str) -> u64 {
    rows.iter()
        .find(|r| r.mono_ns > t_ns && all_zero(r))
        .unwrap_or_else(|| panic!("never at zero after {what}"))
        .mono_ns
        - t_ns
}

/// The first driven truth row after `t_ns`, in ns after it.
fn driven_after(rows: &[TruthRow], t_ns: u64, what: &str) -> u64 {
    rows.iter()
        .find(|r| r.mono_ns > t_ns && !all_zero(r))
        .unwrap_or_else(|| panic!("control never resumed after {what}"))
        .mono_ns
        - t_ns
}

#[test]
fn estop_latches_across_a_supervisor_restart_and_disarm_arm_and_swap_work() {
    let _serial = serial();
    let bin = bin_dir();
    let (up, ns) = start_driven("operate", 45.0);
    let scenario = up.scenario();
    let deadline_ns = scenario.zero_deadline_ns();

    // E-stop: zero at once.
    horton(&ns, &["estop"]);
    let t_estop = monotonic_ns();
    let rows = truth_until(&up, t_estop + 500_000_000);
    let zero_ns = zero_after(&rows, t_estop, "the e-stop");
    println!(
        "e-stop: robot at zero {:.1} ms after the command returned",
        ms(zero_ns)
    );
    assert!(
        zero_ns <= deadline_ns,
        "e-stop: zero after {:.1} ms",
        ms(zero_ns)
    );

    // The e-stop survives a supervisor restart: nothing moves until `horton arm`.
    let (pid, _) = signal_service(&ns, "supervisor", libc::SIGKILL);
    wait_restarted(&ns, "supervisor", pid);
    let t_restarted = monotonic_ns();
    let rows = truth_until(&up, t_restarted + 1_000_000_000);
    assert_zero_between(
        &rows,
        &scenario,
        (t_estop + deadline_ns, t_restarted + 1_000_000_000),
        t_estop,
        "e-stopped (across a supervisor restart)",
    );

    // Arm resumes control.
    horton(&ns, &["arm"]);
    let t_arm = monotonic_ns();
    let rows = truth_until(&up, t_arm + 1_500_000_000);
    let resumed_ns = driven_after(&rows, t_arm, "arm");
    println!(
        "arm: control resumed {:.1} ms after the command",
        ms(resumed_ns)
    );

    // Disarm zeroes the robot as soon as an e-stop does, and keeps it there.
    let rows = truth_until(&up, t_arm + resumed_ns + 500_000_000);
    // The truth file is written in chunks: judge at its newest row, not at
    // now, which may be past it by a chunk.
    let newest_ns = rows.last().map_or(0, |r| r.mono_ns);
    assert!(
        driven_before(&rows, newest_ns),
        "premise: the robot is driven before the disarm"
    );
    horton(&ns, &["disarm"]);
    let t_disarm = monotonic_ns();
    let rows = truth_until(&up, t_disarm + 1_000_000_000);
    let zero_ns = zero_after(&rows, t_disarm, "the disarm");
    println!(
        "disarm: robot at zero {:.1} ms after the command returned",
        ms(zero_ns)
    );
    assert!(
        zero_ns <= deadline_ns,
        "disarm: zero after {:.1} ms",
        ms(zero_ns)
    );
    assert_zero_between(
        &rows,
        &scenario,
        (t_disarm + deadline_ns, t_disarm + 1_000_000_000),
        t_disarm,
        "disarmed",
    );
    horton(&ns, &["arm"]);
    let t_arm = monotonic_ns();
    let rows = truth_until(&up, t_arm + 1_500_000_000);
    let resumed_ns = driven_after(&rows, t_arm, "arm after the disarm");
    println!(
        "arm after disarm: control resumed {:.1} ms after the command",
        ms(resumed_ns)
    );

    // Swap in a fresh controller process: tracking resumes.
    let (old_pid, _, _) = service_status(&ns, "controller").unwrap();
    let controller = bin.join("horton-controller").display().to_string();
    let said = horton(&ns, &["swap", "controller", "--", &controller]);
    assert!(said.contains("swapped"), "{said}");
    let t_swap = monotonic_ns();
    wait_until(
        Duration::from_secs(5),
        "the state file to show the new controller",
        || {
            service_status(&ns, "controller")
                .is_some_and(|(pid, _, s)| pid.is_some() && pid != old_pid && s == "running")
        },
    );
    let rows = truth_until(&up, t_swap + 8_000_000_000);
    let resumed_ns = driven_after(&rows, t_swap, "the swap");
    println!(
        "swap: control resumed {:.1} ms after the swap returned",
        ms(resumed_ns)
    );
    // Tracking resumes: the reachable limbs' total error shrinks after the swap
    // (the new controller starts from a cold integrator).
    let error = |r: &TruthRow| {
        REACHABLE_LIMBS
            .iter()
            .map(|&j| (r.angles_deg[j] - scenario.setpoint_deg[j]).abs())
            .sum::<f64>()
    };
    let at_swap = error(rows.iter().rev().find(|r| r.mono_ns <= t_swap).unwrap());
    let end = rows.last().unwrap().mono_ns;
    let tail: Vec<&TruthRow> = rows
        .iter()
        .filter(|r| r.mono_ns > end - 1_000_000_000)
        .collect();
    let at_end = tail.iter().map(|r| error(r)).sum::<f64>() / tail.len() as f64;
    println!("swap: total limb error {at_swap:.2} deg at the swap, {at_end:.2} deg 7-8 s later");
    assert!(
        at_end < 0.7 * at_swap,
        "tracking did not resume after the swap: error {at_swap:.2} -> {at_end:.2} deg"
    );
    assert_safe(&rows, &scenario, "operate");

    let output = up.interrupt(Duration::from_secs(60));
    assert!(output.status.success(), "{}", describe(&output));
}

#[test]
fn a_stack_that_starts_disarmed_drives_nothing_until_armed() {
    let _untimed = untimed();
    bin_dir();
    let ns = namespace("disarmed");
    let dir = run_dir("disarmed");
    let config = write_config(&dir, &ns, |t| {
        replace_once(&t, "start_armed = true", "start_armed = false")
    });
    let up = Up::start(&ns, &dir, &config, &["--duration", "15"]);
    let log_dir = up.log_dir();
    wait_until(
        Duration::from_secs(30),
        "five seconds of ground truth",
        || last_truth(&log_dir).is_some_and(|r| r.time_s > 5.0),
    );
    let rows = up.truth();
    assert!(
        rows.iter().all(all_zero),
        "a disarmed stack drove the robot"
    );
    horton(&ns, &["arm"]);
    let t_arm = monotonic_ns();
    let rows = truth_until(&up, t_arm + 1_500_000_000);
    assert!(
        rows.iter().any(|r| r.mono_ns > t_arm && !all_zero(r)),
        "arming did not let the controller drive the robot"
    );
    let output = up.interrupt(Duration::from_secs(60));
    assert!(output.status.success(), "{}", describe(&output));
}
