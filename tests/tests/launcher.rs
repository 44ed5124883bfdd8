//! The launcher's rules on the real stack (README.md, "Operating" and
//! "Faults"; the rules themselves are unit-tested in
//! services/horton/src/up/machine.rs): an e-stop during a slow swap, Ctrl-C's
//! stop order and the driver's last zero frame on a robot whose own hold is
//! long, the `never` policy, the fatal exit 3, refusals (78) and the exit
//! codes of `horton verify` and of the services.

use horton_system_tests::launcher::*;
use horton_system_tests::*;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const MS: u64 = 1_000_000;

fn config_of(path: &Path) -> horton_config::Config {
    horton_config::load(path).unwrap_or_else(|e| panic!("{e}"))
}

fn ms(ns: u64) -> f64 {
    ns as f64 / 1e6
}

/// Waits until the ground truth reaches `t_ns` and returns it.
fn truth_until(up: &Up, t_ns: u64) -> Vec<TruthRow> {
    let log_dir = up.log_dir();
    wait_until(
        Duration::from_secs(15),
        "ground truth to reach the moment asked for",
        || last_truth(&log_dir).is_some_and(|r| r.mono_ns >= t_ns),
    );
    up.truth()
}

fn wait_driven(up: &Up, after_s: f64) {
    let log_dir = up.log_dir();
    wait_until(Duration::from_secs(40), "the robot to be driven", || {
        last_truth(&log_dir).is_some_and(|r| r.time_s > after_s && !all_zero(&r))
    });
}

fn assert_below_t_max(rows: &[TruthRow], config: &horton_config::Config) {
    let t_max = config.supervisor.t_max_c;
    for (i, m) in max_temps(rows).iter().enumerate() {
        // sim_truth.csv rounds temperatures to 0.005 C at most.
        assert!(
            *m <= t_max + 0.005,
            "wire {i} reached {m} C > T_max {t_max} C"
        );
    }
}

/// A robot whose own hold is 2 s: a missing zero frame would leave it driven that long.
fn long_hold(text: String) -> String {
    replace_once(&text, "hold_s = 0.02 ", "hold_s = 2.0 ")
}

#[test]
fn estop_during_a_swap_takes_effect_within_one_tick_while_the_old_controller_ignores_sigterm() {
    let _serial = serial();
    let bin = bin_dir();
    let ns = namespace("swap_estop");
    let dir = run_dir("swap_estop");
    let config_path = write_config(&dir, &ns, |t| t);
    let config = config_of(&config_path);
    let stubborn = bin.join("stubborn_controller").display().to_string();
    let up = Up::start(
        &ns,
        &dir,
        &config_path,
        &["--duration", "30", "--controller", &stubborn],
    );
    wait_driven(&up, 3.0);
    let arm_watch = ArmWatch::start(&ns);

    // The swap: the old controller ignores SIGTERM, so its stop takes the full 3 s.
    let t_swap_sent = monotonic_ns();
    let new_controller = bin.join("horton-controller").display().to_string();
    let swap = std::thread::spawn({
        let ns = ns.clone();
        move || {
            let out = horton_output(&["swap", "--ns", &ns, "controller", "--", &new_controller]);
            (out, monotonic_ns())
        }
    });
    wait_until(
        Duration::from_secs(2),
        "the state file to show the old controller stopping",
        || service_status(&ns, "controller").is_some_and(|(_, _, s)| s == "stopping"),
    );
    let t_estop_sent = monotonic_ns();
    let estop = horton_output(&["estop", "--ns", &ns]);
    let t_estop = monotonic_ns();
    assert!(estop.status.success(), "{}", describe(&estop));
    let (_, _, state) = service_status(&ns, "controller").unwrap();
    assert!(
        !swap.is_finished() && state == "stopping",
        "the swap must still be under way when the e-stop returns (controller {state})"
    );

    // Judged on the robot's ground truth: every wire at zero within
    // hold_s + period + one launcher tick of `horton estop` returning.
    let tick_ns = 20 * MS;
    let deadline_ns =
        (config.supervisor.hold_s * 1e9) as u64 + u64::from(config.robot.period_ms) * MS + tick_ns;
    let rows = truth_until(&up, t_estop + 500 * MS);
    assert!(
        driven_before(&rows, t_estop_sent),
        "the robot must be driven just before the e-stop, or the test proves nothing"
    );
    let zero = rows
        .iter()
        .find(|r| r.mono_ns > t_estop_sent && all_zero(r))
        .expect("never at zero after the e-stop");
    let driven_late: Vec<&TruthRow> = rows
        .iter()
        .filter(|r| r.mono_ns >= t_estop + deadline_ns && !all_zero(r))
        .collect();
    println!(
        "swap + e-stop: `horton estop` took {:.1} ms during the swap; robot at zero {:.1} ms after it returned (deadline {:.0} ms)",
        ms(t_estop - t_estop_sent),
        zero.mono_ns as f64 / 1e6 - t_estop as f64 / 1e6,
        ms(deadline_ns)
    );
    assert!(
        zero.mono_ns <= t_estop + deadline_ns,
        "the robot reached zero {:.1} ms after the e-stop returned, deadline {:.0} ms",
        zero.mono_ns as f64 / 1e6 - t_estop as f64 / 1e6,
        ms(deadline_ns)
    );
    assert!(
        driven_late.is_empty(),
        "{} rows driven after the e-stop's deadline, the first at +{:.1} ms",
        driven_late.len(),
        ms(driven_late[0].mono_ns - t_estop)
    );

    // The swap finishes after the grace, and the launcher kept ticking meanwhile.
    let (swap_out, t_swap_done) = swap.join().unwrap();
    assert!(swap_out.status.success(), "{}", describe(&swap_out));
    assert!(
        String::from_utf8_lossy(&swap_out.stdout).contains("swapped"),
        "{}",
        describe(&swap_out)
    );
    let swap_took = t_swap_done - t_swap_sent;
    assert!(
        swap_took >= 2_900 * MS,
        "the swap took {:.0} ms: the old controller should have held out for the 3-s grace",
        ms(swap_took)
    );
    let arm = arm_watch.finish();
    let gap = longest_arm_gap_ns(&arm, t_swap_sent, t_swap_done);
    let during = arm
        .iter()
        .filter(|a| a.stamp_ns >= t_swap_sent && a.stamp_ns <= t_swap_done)
        .count();
    println!(
        "swap: took {:.0} ms; {during} arm_state samples meanwhile, longest gap {:.1} ms (tick 20 ms)",
        ms(swap_took),
        ms(gap)
    );
    assert!(
        gap < 250 * MS,
        "arm_state stalled {:.0} ms during the swap",
        ms(gap)
    );
    let after: Vec<_> = arm.iter().filter(|a| a.stamp_ns >= t_estop).collect();
    assert!(!after.is_empty());
    assert!(
        after.iter().all(|a| a.estop == 1 && a.armed == 0),
        "arm_state after the e-stop returned must say e-stop"
    );
    let rows = up.truth();
    assert_below_t_max(&rows, &config);
    let output = up.wait(Duration::from_secs(60));
    assert!(output.status.success(), "{}", describe(&output));
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains("controller did not stop within 3 s: SIGKILL"),
        "{stdout}"
    );
}

#[test]
fn ctrl_c_stops_in_order_and_the_robot_is_at_zero_long_before_its_own_hold() {
    let _serial = serial();
    bin_dir();
    let ns = namespace("ctrl_c");
    let dir = run_dir("ctrl_c");
    let config_path = write_config(&dir, &ns, long_hold);
    let config = config_of(&config_path);
    let up = Up::start(&ns, &dir, &config_path, &["--duration", "60"]);
    wait_driven(&up, 6.0);
    let order = [
        "controller",
        "driver",
        "trajectory",
        "supervisor",
        "logger",
        "sim",
    ];
    let pids: Vec<u32> = order
        .iter()
        .map(|n| service_status(&ns, n).and_then(|(p, _, _)| p).unwrap())
        .collect();
    let t_int = monotonic_ns();
    // SAFETY: SIGINT to the launcher we started.
    unsafe { libc::kill(up.pid() as i32, libc::SIGINT) };
    let gone = watch_exits(&pids, Duration::from_secs(30));
    let truth_path = up.log_dir().join(truth::FILE_NAME);
    let output = up.wait(Duration::from_secs(30));
    assert!(output.status.success(), "{}", describe(&output));
    let after_int: Vec<String> = order
        .iter()
        .zip(&gone)
        .map(|(n, t)| format!("{n} +{:.1} ms", ms(t - t_int)))
        .collect();
    println!("Ctrl-C: services gone at {}", after_int.join(", "));
    for k in 1..order.len() {
        assert!(
            gone[k] > gone[k - 1],
            "{} ended before {}: {after_int:?}",
            order[k],
            order[k - 1]
        );
    }
    let t_driver_gone = gone[1];
    let rows = truth::read(&truth_path).unwrap();
    assert!(
        driven_before(&rows, t_int),
        "the robot must be driven just before Ctrl-C"
    );
    let zero = rows
        .iter()
        .find(|r| r.mono_ns > t_int && all_zero(r))
        .expect("never at zero after Ctrl-C");
    let checked_from = t_driver_gone + 5 * MS;
    let after_driver: Vec<&TruthRow> = rows.iter().filter(|r| r.mono_ns >= checked_from).collect();
    println!(
        "Ctrl-C: robot at zero {:.1} ms after SIGINT ({:.1} ms before the driver was gone); {} truth rows after the driver, hold_s {} s",
        ms(zero.mono_ns - t_int),
        (t_driver_gone as f64 - zero.mono_ns as f64) / 1e6,
        after_driver.len(),
        config.supervisor.hold_s
    );
    assert!(
        zero.mono_ns <= checked_from,
        "the robot reached zero {:.1} ms after the driver stopped",
        (zero.mono_ns as f64 - t_driver_gone as f64) / 1e6
    );
    assert!(
        !after_driver.is_empty(),
        "no ground truth after the driver stopped: nothing judged"
    );
    assert!(
        after_driver.iter().all(|r| all_zero(r)),
        "the robot was driven after the driver stopped (its hold of {} s hid nothing)",
        config.supervisor.hold_s
    );
    assert!(
        rows.iter()
            .filter(|r| r.mono_ns >= zero.mono_ns)
            .all(all_zero),
        "driven again after reaching zero"
    );
    assert_below_t_max(&rows, &config);
    assert!(
        up_log(&dir, "driver").contains("horton-driver: stopping after"),
        "the driver's clean stop (which sends the zero frame) is in its log"
    );
}

fn up_log(dir: &Path, service: &str) -> String {
    std::fs::read_to_string(dir.join("run").join(format!("{service}.log"))).unwrap_or_default()
}

#[test]
fn a_driver_stopped_with_sigterm_sends_a_zero_frame_and_restart_never_keeps_it_stopped() {
    let _serial = serial();
    bin_dir();
    let ns = namespace("driver_never");
    let dir = run_dir("driver_never");
    let config_path = write_config(&dir, &ns, |t| {
        format!("{}\n[services.driver]\nrestart = \"never\"\n", long_hold(t))
    });
    let config = config_of(&config_path);
    let up = Up::start(&ns, &dir, &config_path, &["--duration", "14"]);
    wait_driven(&up, 6.0);
    let (pid, _, _) = service_status(&ns, "driver").unwrap();
    let pid = pid.unwrap();
    let t_term = monotonic_ns();
    let kill = horton_output(&["kill", "driver", "--signal", "TERM", "--ns", &ns]);
    assert!(kill.status.success(), "{}", describe(&kill));
    let t_gone = watch_exits(&[pid], Duration::from_secs(5))[0];

    let hold_ns = (config.supervisor.hold_s * 1e9) as u64;
    let until = t_term + hold_ns + 500 * MS;
    let rows = truth_until(&up, until);
    assert!(driven_before(&rows, t_term), "driven before the SIGTERM");
    // At zero for good from the driver's last frame on: with the robot's
    // hold at 2 s, only a final zero frame gets it there this soon, and
    // nothing may drive it again before `until`.
    let zero_ns = zero_for_good_after(&rows, t_term, until)
        .expect("still driven 0.5 s past the robot's hold after the driver stopped");
    let zero_mono = t_term + zero_ns;
    println!(
        "driver SIGTERM: gone {:.1} ms after the signal, robot at zero for good {:.1} ms after it was gone (hold_s {} s)",
        ms(t_gone - t_term),
        (zero_mono as f64 - t_gone as f64) / 1e6,
        config.supervisor.hold_s
    );
    assert!(
        zero_mono <= t_gone + 10 * MS,
        "the robot reached zero for good {:.1} ms after the driver was gone: no final zero frame, \
         or driven again after it",
        (zero_mono as f64 - t_gone as f64) / 1e6
    );
    // `never`: not restarted, and not a failure.
    let (pid_now, restarts, state) = service_status(&ns, "driver").unwrap();
    assert_eq!((pid_now, restarts, state.as_str()), (None, 0, "stopped"));
    assert_below_t_max(&rows, &config);
    let output = up.wait(Duration::from_secs(60));
    assert!(output.status.success(), "{}", describe(&output));
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains("driver ended (exit code 0); policy never: not restarted"),
        "{stdout}"
    );
}

#[test]
fn a_driver_that_hits_its_restart_cap_stops_everything_and_horton_up_exits_3() {
    let _serial = serial();
    bin_dir();
    let ns = namespace("driver_cap");
    let dir = run_dir("driver_cap");
    let config_path = write_config(&dir, &ns, |t| {
        format!("{t}\n[services.driver]\nrestart = \"always\"\nmax_restarts = 1\nwindow_s = 60.0\n")
    });
    let config = config_of(&config_path);
    let up = Up::start(&ns, &dir, &config_path, &["--duration", "120"]);
    wait_driven(&up, 4.0);
    let kill_driver = || {
        let out = horton_output(&["kill", "driver", "--signal", "KILL", "--ns", &ns]);
        assert!(out.status.success(), "{}", describe(&out));
    };
    kill_driver();
    wait_until(Duration::from_secs(10), "the driver's restart", || {
        service_status(&ns, "driver")
            .is_some_and(|(p, r, s)| p.is_some() && r == 1 && s == "running")
    });
    let t_second = monotonic_ns();
    kill_driver();
    let started = Instant::now();
    let truth_path = up.log_dir().join(truth::FILE_NAME);
    let output = up.wait(Duration::from_secs(30));
    let text = describe(&output);
    println!(
        "driver cap: horton up exited {:.1} s after the second kill",
        started.elapsed().as_secs_f64()
    );
    assert_eq!(output.status.code(), Some(3), "{text}");
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stdout.contains("driver ended (killed by SIGKILL) after 1 restarts within 60 s: giving up"),
        "{text}"
    );
    assert!(
        stderr.contains("driver has failed; stopping everything safely"),
        "{text}"
    );
    assert!(processes_in_namespace(&ns).is_empty());
    let rows = truth::read(&truth_path).unwrap();
    assert!(rows.iter().any(|r| r.mono_ns > t_second));
    assert_below_t_max(&rows, &config);
}

#[test]
fn a_driver_facing_a_mismatched_robot_exits_78_is_not_restarted_and_horton_up_exits_3() {
    let _serial = serial();
    let bin = bin_dir();
    let ns = namespace("mismatch");
    let dir = run_dir("mismatch");
    let config_path = write_config(&dir, &ns, |t| t);
    // The robot on the port holds for 30 ms, the config says 20 ms.
    let robot_dir = dir.join("robot");
    std::fs::create_dir_all(&robot_dir).unwrap();
    let robot_config = robot_dir.join("robot.toml");
    let text = std::fs::read_to_string(&config_path).unwrap();
    std::fs::write(
        &robot_config,
        replace_once(&text, "hold_s = 0.02 ", "hold_s = 0.03 "),
    )
    .unwrap();
    let mut robot = Command::new(bin.join("horton-sim"))
        .args(["--log-dir"])
        .arg(&robot_dir)
        .arg("--config")
        .arg(&robot_config)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start horton-sim");
    let pty = robot_dir.join("robot.pty");
    wait_until(Duration::from_secs(10), "the robot's pty", || pty.exists());
    let up = Up::start(
        &ns,
        &dir,
        &config_path,
        &["--duration", "60", "--port", &pty.display().to_string()],
    );
    let output = up.wait(Duration::from_secs(30));
    // SAFETY: SIGTERM to the simulator we started.
    unsafe { libc::kill(robot.id() as i32, libc::SIGTERM) };
    let _ = robot.wait();
    let text = describe(&output);
    assert_eq!(output.status.code(), Some(3), "{text}");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains("driver refused to run (exit code 78); see driver.log: not restarted"),
        "{text}"
    );
    let summary = stdout
        .lines()
        .find(|l| l.trim_start().starts_with("driver "))
        .unwrap_or_else(|| panic!("no summary line for the driver: {text}"));
    assert!(
        summary.contains("refused") && summary.contains("restarts 0"),
        "{summary}"
    );
    let driver_log = up_log(&dir, "driver");
    assert!(driver_log.contains("refusing the robot"), "{driver_log}");
    assert_eq!(
        driver_log.matches("refusing the robot").count(),
        1,
        "started once: {driver_log}"
    );
}

#[test]
fn verify_exits_0_when_every_wire_passes_1_when_a_condition_fails_2_when_the_config_does_not_parse()
{
    let dir = run_dir("verify_codes");
    let ns = namespace("verify_codes");
    let good = write_config(&dir, &ns, |t| t);
    let verify = |path: &Path| horton_output(&["verify", "--config", &path.display().to_string()]);
    let out = verify(&good);
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));

    let failing = dir.join("failing.toml");
    let text = std::fs::read_to_string(&good).unwrap();
    // Wire L1+ heats with negative duty: condition 1 (a2 > 0) fails.
    std::fs::write(
        &failing,
        replace_once(&text, "a2 = 0.44925083", "a2 = -0.44925083"),
    )
    .unwrap();
    let out = verify(&failing);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{}", describe(&out));
    assert!(
        stdout
            .lines()
            .any(|l| l.starts_with("FAIL") && l.contains("L1+")),
        "{stdout}"
    );

    let broken = dir.join("broken.toml");
    std::fs::write(&broken, replace_once(&text, "gamma = 0.2 ", "")).unwrap();
    let out = verify(&broken);
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("broken.toml"),
        "{}",
        describe(&out)
    );
}

/// Runs a service binary on `config` alone, with a namespace of its own.
fn run_service(name: &str, ns: &str, config: &Path, log_dir: &Path) -> std::process::Output {
    let mut child = Command::new(bin_dir().join(name))
        .env("HORTON_NS", ns)
        .env("HORTON_CONFIG", config)
        .env("HORTON_LOG_DIR", log_dir)
        .env("IOX2_LOG_LEVEL", "Error")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
    let deadline = Instant::now() + Duration::from_secs(10);
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("{name} did not exit on a config it must refuse");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    child.wait_with_output().unwrap()
}

#[test]
fn services_exit_2_on_a_config_that_does_not_parse_and_78_on_one_they_refuse() {
    let dir = run_dir("service_codes");
    let ns = namespace("service_codes");
    let good = write_config(&dir, &ns, |t| t);
    let text = std::fs::read_to_string(&good).unwrap();
    let write = |name: &str, body: String| {
        let p = dir.join(name);
        std::fs::write(&p, body).unwrap();
        p
    };
    let unparsable = write("unparsable.toml", replace_once(&text, "gamma = 0.2 ", ""));
    // A negative gain used to pass validation and panic in the controller.
    let negative_gain = write(
        "negative_gain.toml",
        replace_once(&text, "k_p = 0.02", "k_p = -0.02"),
    );
    let fails_verify = write(
        "fails_verify.toml",
        replace_once(&text, "a2 = 0.44925083", "a2 = -0.44925083"),
    );
    // Parses and validates, but the hello carries hold_s as at most 65535 ms.
    let long_hold = write(
        "long_hold.toml",
        replace_once(&text, "hold_s = 0.02 ", "hold_s = 100.0 "),
    );

    let cases: [(&str, &Path, u8, &str); 9] = [
        ("horton-supervisor", &unparsable, 2, "gamma"),
        ("horton-driver", &unparsable, 2, "gamma"),
        ("horton-controller", &unparsable, 2, "gamma"),
        ("horton-trajectory", &unparsable, 2, "gamma"),
        ("horton-logger", &unparsable, 2, "gamma"),
        ("horton-sim", &unparsable, 2, "gamma"),
        (
            "horton-controller",
            &negative_gain,
            2,
            "controller.limb[0].k_p",
        ),
        ("horton-supervisor", &fails_verify, 78, "fails verification"),
        ("horton-sim", &long_hold, 78, "hold_s"),
    ];
    for (service, config, code, says) in cases {
        let out = run_service(service, &ns, config, &dir);
        let stderr = String::from_utf8_lossy(&out.stderr);
        println!(
            "{service} on {}: exit {:?}: {}",
            config.file_name().unwrap().to_string_lossy(),
            out.status.code(),
            stderr.trim()
        );
        assert_eq!(
            out.status.code(),
            Some(i32::from(code)),
            "{service} on {}: {}",
            config.display(),
            describe(&out)
        );
        assert!(stderr.contains(says), "{service}: {stderr}");
    }
}
