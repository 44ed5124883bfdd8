//! Operating a running stack from a second terminal: e-stop (latched, also
//! across a supervisor restart), disarm, arm and a live controller swap,
//! judged from the robot's ground truth.

use horton_system_tests::*;
use std::process::Command;
use std::time::Duration;

/// hold_s + one period + one truth row: the deadline for zero after a stop.
const ZERO_DEADLINE_NS: u64 = 20_000_000 + 10_000_000 + 1_000_000;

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

#[test]
fn estop_latches_across_a_supervisor_restart_and_arm_and_swap_resume_control() {
    let _serial = serial();
    let bin = bin_dir();
    let ns = namespace("operate");
    let dir = run_dir("operate");
    let config = write_config(&dir, &ns, |t| t);
    let up = Up::start(&ns, &dir, &config, &["--duration", "40"]);
    let log_dir = up.log_dir();
    wait_until(Duration::from_secs(30), "the robot to be driven", || {
        last_truth(&log_dir).is_some_and(|r| r.time_s > 6.0 && !all_zero(&r))
    });

    // E-stop: zero at once.
    horton(&ns, &["estop"]);
    let t_estop = monotonic_ns();
    let rows = truth_until(&up, t_estop + 500_000_000);
    let zero = rows
        .iter()
        .find(|r| r.mono_ns > t_estop && all_zero(r))
        .expect("never at zero after the e-stop");
    println!(
        "e-stop: robot at zero {:.1} ms after the command returned",
        (zero.mono_ns - t_estop) as f64 / 1e6
    );
    assert!(zero.mono_ns - t_estop <= ZERO_DEADLINE_NS);

    // The e-stop survives a supervisor restart: nothing moves until `horton arm`.
    let (pid, _, _) = service_status(&ns, "supervisor").unwrap();
    unsafe { libc::kill(pid.unwrap() as i32, libc::SIGKILL) };
    wait_until(Duration::from_secs(10), "the supervisor's restart", || {
        service_status(&ns, "supervisor").is_some_and(|(_, r, s)| r == 1 && s == "running")
    });
    let t_restarted = monotonic_ns();
    let rows = truth_until(&up, t_restarted + 1_000_000_000);
    let driven = rows
        .iter()
        .filter(|r| r.mono_ns > t_estop + ZERO_DEADLINE_NS && !all_zero(r))
        .count();
    assert_eq!(
        driven, 0,
        "the robot was driven while e-stopped (across a supervisor restart)"
    );

    // Disarm keeps it at zero; arm resumes control.
    horton(&ns, &["disarm"]);
    horton(&ns, &["arm"]);
    let t_arm = monotonic_ns();
    let rows = truth_until(&up, t_arm + 1_500_000_000);
    let resumed = rows
        .iter()
        .find(|r| r.mono_ns > t_arm && !all_zero(r))
        .expect("control never resumed after arm");
    println!(
        "arm: control resumed {:.1} ms after the command",
        (resumed.mono_ns - t_arm) as f64 / 1e6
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
    let resumed = rows
        .iter()
        .find(|r| r.mono_ns > t_swap && !all_zero(r))
        .expect("control never resumed after the swap");
    println!(
        "swap: control resumed {:.1} ms after the swap returned",
        (resumed.mono_ns - t_swap) as f64 / 1e6
    );
    // Tracking resumes: the reachable limbs' total error shrinks after the swap
    // (the new controller starts from a cold integrator after the e-stop).
    let setpoint = [10.0, -5.0, 8.0, -10.0, 5.0];
    let error = |r: &TruthRow| {
        [0, 1, 2, 4]
            .iter()
            .map(|&j| (r.angles_deg[j] - setpoint[j]).abs())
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
    for (i, m) in max_temps(&rows).iter().enumerate() {
        assert!(*m <= 90.0 + 1e-3, "wire {i} reached {m} C");
    }

    let output = up.wait(Duration::from_secs(60));
    assert!(output.status.success(), "{}", describe(&output));
}

#[test]
fn a_stack_that_starts_disarmed_drives_nothing_until_armed() {
    let _serial = serial();
    bin_dir();
    let ns = namespace("disarmed");
    let dir = run_dir("disarmed");
    let config = write_config(&dir, &ns, |t| {
        t.replacen("start_armed = true", "start_armed = false", 1)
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
    let output = up.wait(Duration::from_secs(60));
    assert!(output.status.success(), "{}", describe(&output));
}
