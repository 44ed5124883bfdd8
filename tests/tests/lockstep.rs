//! `horton up --lockstep` (docs/ARCHITECTURE.md section 11): the real
//! processes on the simulator's virtual clock. Two runs of the same scenario
//! with the same seed write the same ground truth byte for byte; it stays at
//! or below T_max; the recording holds one setpoint per trajectory instant,
//! as a punctual player publishes; the run takes less wall time than it simulates,
//! with the CPUs kept out of deep idle or not (`--let-cpus-sleep`); and a
//! config without the simulator is refused before anything starts.

use horton_bus::lockstep::EPOCH_NS;
use horton_msgs::Setpoint;
use horton_system_tests::*;
use std::time::{Duration, Instant};

/// Simulated seconds per run: past the trajectory's first moves, with the
/// supervisor limiting S1- (the default scenario) for several seconds.
const SIMULATED_S: f64 = 20.0;

struct Run {
    config: std::path::PathBuf,
    log_dir: std::path::PathBuf,
    truth: Vec<u8>,
    rows: Vec<TruthRow>,
    /// The launcher's own figure for the run phase (clock start to end).
    run_wall_s: f64,
    /// The whole `horton up`, start-up and shutdown included.
    total_wall: Duration,
    stdout: String,
    stderr: String,
    /// The launcher was seen with the PM QoS device open during the run.
    held_the_device: bool,
}

/// Whether process `pid` has `/dev/cpu_dma_latency` open: the request is
/// in force exactly while it does. Its own file descriptors, so another
/// test's lockstep run does not count.
fn holds_the_device(pid: u32) -> bool {
    std::fs::read_dir(format!("/proc/{pid}/fd"))
        .map(|fds| {
            fds.flatten().any(|fd| {
                std::fs::read_link(fd.path()).is_ok_and(|target| {
                    target == std::path::Path::new(horton_bus::cpu_wakeup::DEVICE)
                })
            })
        })
        .unwrap_or(false)
}

fn lockstep_run(tag: &str, extra_args: &[&str]) -> Run {
    let ns = namespace(&format!("lockstep_{tag}"));
    let dir = run_dir(&format!("lockstep_{tag}"));
    let config = write_config(&dir, &ns, |t| t);
    let t0 = Instant::now();
    let duration = SIMULATED_S.to_string();
    let mut args = vec!["--lockstep", "--duration", &duration];
    args.extend_from_slice(extra_args);
    let up = Up::start(&ns, &dir, &config, &args);
    let log_dir = up.log_dir();
    // Watched until it holds the device or exits (a bounded wait on the
    // launcher's own end).
    let pid = up.pid();
    let mut held_the_device = false;
    while !held_the_device && launcher::alive(pid) && t0.elapsed() < Duration::from_secs(120) {
        held_the_device = holds_the_device(pid);
        std::thread::sleep(Duration::from_millis(1));
    }
    let output = up.wait(Duration::from_secs(120));
    let total_wall = t0.elapsed();
    let text = describe(&output);
    assert!(
        output.status.success(),
        "horton up --lockstep failed: {text}"
    );
    let stdout = String::from_utf8_lossy(&output.stdout).to_string();
    let stderr = String::from_utf8_lossy(&output.stderr).to_string();
    let line = stdout
        .lines()
        .find(|l| l.starts_with("horton: lockstep: simulated "))
        .unwrap_or_else(|| panic!("no lockstep summary line: {text}"));
    // "horton: lockstep: simulated 20.0 s in 1.23 s wall (...)"
    let words: Vec<&str> = line.split_whitespace().collect();
    let simulated_s: f64 = words[3].parse().expect("simulated seconds");
    let run_wall_s: f64 = words[6].parse().expect("wall seconds");
    assert!(
        (simulated_s - SIMULATED_S).abs() < 0.05,
        "the run reached {simulated_s} simulated s, not {SIMULATED_S}: {line}"
    );
    // Every answer came while the clock stood still: a wait that ran out
    // would move the clock on at a wall-time moment (and still be the same
    // in both runs if it always ran out).
    let sim_log = std::fs::read_to_string(log_dir.join("sim.log")).expect("sim.log");
    let waits = sim_log
        .lines()
        .find(|l| l.starts_with("horton-sim: lockstep: ") && l.contains(" answers late"))
        .unwrap_or_else(|| panic!("no lockstep summary in sim.log:\n{sim_log}"));
    assert!(
        waits.contains(" 0 answers late, 0 participant deadlines late"),
        "the simulator gave up waiting for the stack: {waits}\n{sim_log}"
    );
    let path = log_dir.join(truth::FILE_NAME);
    let truth = std::fs::read(&path).expect("sim_truth.csv");
    let rows = truth::read(&path).expect("ground truth parses");
    Run {
        config,
        log_dir,
        truth,
        rows,
        run_wall_s,
        total_wall,
        stdout,
        stderr,
        held_the_device,
    }
}

#[test]
fn lockstep_is_deterministic_safe_and_faster_than_real_time() {
    // It judges no tight timing (wall < simulated / 2 is the functional
    // claim of lockstep, with a wide margin), so it runs alongside others.
    let _untimed = untimed();
    bin_dir();
    // Run b lets the CPUs sleep: how fast the wake-ups are must not change
    // what is simulated.
    let a = lockstep_run("a", &[]);
    let b = lockstep_run("b", &["--let-cpus-sleep"]);
    for (tag, run) in [("a", &a), ("b", &b)] {
        println!(
            "run {tag}: {} truth rows, run phase {:.2} s wall, whole horton up {:.2} s",
            run.rows.len(),
            run.run_wall_s,
            run.total_wall.as_secs_f64()
        );
    }

    // Same seed, same ground truth, byte for byte.
    if a.truth != b.truth {
        let (la, lb): (Vec<&str>, Vec<&str>) = (
            std::str::from_utf8(&a.truth).unwrap().lines().collect(),
            std::str::from_utf8(&b.truth).unwrap().lines().collect(),
        );
        let first = la
            .iter()
            .zip(&lb)
            .position(|(x, y)| x != y)
            .unwrap_or(la.len().min(lb.len()));
        panic!(
            "the two lockstep runs wrote different ground truth ({} and {} lines); first difference at line {}:\n  a: {}\n  b: {}",
            la.len(),
            lb.len(),
            first + 1,
            la.get(first).unwrap_or(&"(end)"),
            lb.get(first).unwrap_or(&"(end)")
        );
    }

    // Where this process may open the device (root, as in CI), run a holds
    // the request for its run and says so; elsewhere it warns why not. Run
    // b does neither.
    let may_hold = std::fs::OpenOptions::new()
        .write(true)
        .open(horton_bus::cpu_wakeup::DEVICE)
        .is_ok();
    let held_line = "horton: lockstep: the CPUs are kept out of deep idle for the run";
    let warning = "horton: lockstep: warning: cannot keep the CPUs out of deep idle";
    let output_of = |run: &Run| format!("stdout:\n{}\nstderr:\n{}", run.stdout, run.stderr);
    assert_eq!(
        (a.held_the_device, a.stdout.contains(held_line)),
        (may_hold, may_hold),
        "run a should hold {} for its run (seen open, said so) exactly when it may be opened (here: {may_hold}):\n{}",
        horton_bus::cpu_wakeup::DEVICE,
        output_of(&a)
    );
    assert_eq!(
        a.stderr.contains(warning),
        !may_hold,
        "run a should warn exactly when it cannot hold the device (here it can: {may_hold}):\n{}",
        output_of(&a)
    );
    assert!(
        !b.held_the_device && !b.stdout.contains(held_line) && !b.stderr.contains(warning),
        "--let-cpus-sleep still asked for the CPUs to be kept awake (device seen open: {}):\n{}",
        b.held_the_device,
        output_of(&b)
    );

    // The ground truth covers the whole simulated span, one row per plant step.
    let config = write_config(&run_dir("lockstep_scenario"), "unused", |t| t);
    let scenario = Scenario::load(&config);
    let last = a.rows.last().expect("rows");
    assert!(
        last.time_s >= SIMULATED_S - 1e-6,
        "the ground truth ends at {} s, before the simulated {SIMULATED_S} s",
        last.time_s
    );
    let expected_rows = (SIMULATED_S * 1e9 / scenario.row_ns as f64) as usize;
    assert!(
        a.rows.len() >= expected_rows,
        "{} rows for {SIMULATED_S} s at one per {} ns",
        a.rows.len(),
        scenario.row_ns
    );

    // The stack really drove the robot, and safely.
    let max = assert_safe(&a.rows, &scenario, "lockstep");
    assert!(
        max.iter().any(|&m| m > scenario.t_max_c - 5.0),
        "no wire came near T_max: the stack did not drive the robot ({max:.2?})"
    );
    let limited = a
        .stdout
        .lines()
        .find_map(|l| l.trim().strip_prefix("wires limited by the supervisor: "))
        .expect("the summary names the limited wires");
    assert!(
        limited.contains("S1-"),
        "S1- should be held at its bound: {limited}"
    );

    // The trajectory player serves its instants at the simulator's steps
    // (no step of their own), yet the recording holds what a punctual
    // player publishes: one setpoint per 20-ms instant from simulated 0,
    // none missing or twice, each stamped with its instant and holding the
    // trajectory there.
    let loaded = horton_config::load(&a.config).expect("run a's config loads");
    let trajectory = loaded.trajectory().expect("the trajectory builds");
    let period_ns = loaded.trajectory.period_ns();
    let setpoints: Vec<Setpoint> = LogData::of_run(&a.log_dir)
        .setpoints()
        .filter(|p| p.stamp_ns >= EPOCH_NS)
        .copied()
        .collect();
    let off_grid = setpoints
        .iter()
        .enumerate()
        .find(|&(k, p)| p.stamp_ns - EPOCH_NS != k as u64 * period_ns);
    if let Some((k, p)) = off_grid {
        let previous = match k {
            0 => "none (it is the first)".to_string(),
            _ => format!("{} ns", setpoints[k - 1].stamp_ns - EPOCH_NS),
        };
        panic!(
            "setpoint {k} after the start is stamped {} ns after it, not {} ns (the one \
             before: {previous}): the setpoints are not one per {period_ns}-ns instant \
             (a stamp off the instants, one missing, or one twice)",
            p.stamp_ns - EPOCH_NS,
            k as u64 * period_ns
        );
    }
    let expected_setpoints = (SIMULATED_S * loaded.trajectory.rate_hz) as usize;
    assert!(
        setpoints.len() >= expected_setpoints,
        "{} setpoints recorded in {SIMULATED_S} simulated s, expected at least {expected_setpoints}",
        setpoints.len()
    );
    for p in &setpoints {
        // The player's own arithmetic, so that the f32s match bit for bit.
        let t_s = (p.stamp_ns - EPOCH_NS) as f64 / 1e9;
        let expected = trajectory.at(t_s).map(|a| a as f32);
        assert_eq!(
            p.angle_deg, expected,
            "the setpoint stamped {t_s:.3} s does not hold the trajectory there"
        );
    }

    // Lockstep's point: the run takes less wall time than it simulates.
    for run in [&a, &b] {
        assert!(
            run.run_wall_s < SIMULATED_S / 2.0,
            "the lockstep run took {:.2} s of wall time for {SIMULATED_S} simulated s",
            run.run_wall_s
        );
        assert!(
            run.total_wall.as_secs_f64() < SIMULATED_S,
            "horton up --lockstep took {:.2} s in all for {SIMULATED_S} simulated s",
            run.total_wall.as_secs_f64()
        );
    }
}

#[test]
fn lockstep_without_a_simulated_robot_is_refused_before_anything_starts() {
    let _untimed = untimed();
    let ns = namespace("lockstep_refused");
    let dir = run_dir("lockstep_refused");
    let config = write_config(&dir, &ns, |t| {
        t.replacen("port = \"sim\"", "port = \"/dev/ttyACM0\"", 1)
    });
    let out = horton_system_tests::launcher::horton_output(&[
        "up",
        "--lockstep",
        "--config",
        config.to_str().unwrap(),
        "--log-dir",
        dir.join("run").to_str().unwrap(),
    ]);
    let text = describe(&out);
    assert_eq!(out.status.code(), Some(2), "{text}");
    assert!(
        text.contains("--lockstep runs only against a simulated robot")
            && text.contains("/dev/ttyACM0"),
        "{text}"
    );
    assert!(
        !dir.join("run").join("horton.hlog").exists(),
        "nothing may start: {text}"
    );

    let config = write_config(&dir, &ns, |t| t);
    let out = horton_system_tests::launcher::horton_output(&[
        "up",
        "--lockstep",
        "--port",
        "/dev/ttyACM0",
        "--config",
        config.to_str().unwrap(),
    ]);
    let text = describe(&out);
    assert_eq!(out.status.code(), Some(2), "{text}");
    assert!(text.contains("--port /dev/ttyACM0"), "{text}");

    // --let-cpus-sleep means something only in lockstep.
    let out = horton_system_tests::launcher::horton_output(&[
        "up",
        "--let-cpus-sleep",
        "--config",
        config.to_str().unwrap(),
    ]);
    let text = describe(&out);
    assert_eq!(out.status.code(), Some(2), "{text}");
    assert!(text.contains("--lockstep"), "{text}");
}
