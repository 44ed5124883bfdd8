//! The whole stack on the simulated robot, run through `horton up` with the
//! real binaries. Safety (ground truth <= T_max) is asserted strictly; speed
//! figures are printed.

use horton_system_tests::*;
use std::time::Duration;

const T_MAX_C: f64 = 90.0;
/// The CSV keeps 4 decimals: allow only that rounding.
const CSV_ROUNDING_C: f64 = 1e-3;

fn assert_safe(rows: &[TruthRow], what: &str) {
    assert!(
        rows.len() > 1000,
        "{what}: too little ground truth ({} rows)",
        rows.len()
    );
    let max = max_temps(rows);
    println!("{what}: max ground-truth temperature per wire {max:.3?}");
    for (i, m) in max.iter().enumerate() {
        assert!(
            *m <= T_MAX_C + CSV_ROUNDING_C,
            "{what}: wire {i} reached {m:.4} C > T_max {T_MAX_C} C"
        );
    }
}

fn assert_clean(
    ns: &str,
    shm_before: &std::collections::BTreeSet<String>,
    nodes_before: &std::collections::BTreeSet<String>,
) {
    let left = processes_in_namespace(ns);
    assert!(
        left.is_empty(),
        "processes of namespace {ns} left running: {left:?}"
    );
    let shm_left: Vec<_> = iceoryx_shm_files()
        .difference(shm_before)
        .cloned()
        .collect();
    assert!(
        shm_left.is_empty(),
        "iceoryx2 files left in /dev/shm: {shm_left:?}"
    );
    let nodes_left: Vec<_> = iceoryx_node_dirs()
        .difference(nodes_before)
        .cloned()
        .collect();
    assert!(
        nodes_left.is_empty(),
        "iceoryx2 nodes left in /tmp/iceoryx2/nodes: {nodes_left:?}"
    );
}

#[test]
fn full_stack_settles_stays_safe_and_cleans_up() {
    let _serial = serial();
    bin_dir();
    let ns = namespace("full");
    let dir = run_dir("full");
    let config = write_config(&dir, &ns, |t| t);
    let shm_before = iceoryx_shm_files();
    let nodes_before = iceoryx_node_dirs();

    let out = Up::start(&ns, &dir, &config, &["--duration", "35"]);
    let log_dir = out.log_dir();
    let truth_path = log_dir.join(truth::FILE_NAME);
    let output = out.wait(Duration::from_secs(90));
    let text = describe(&output);
    println!("{text}");
    assert!(output.status.success(), "horton up failed: {text}");

    let rows = truth::read(&truth_path).expect("ground truth");
    assert_safe(&rows, "default scenario");

    // The supervisor limited at least one wire (S1 is commanded beyond reach).
    let stdout = String::from_utf8_lossy(&output.stdout);
    let limited = stdout
        .lines()
        .find_map(|l| l.trim().strip_prefix("wires limited by the supervisor: "))
        .expect("the summary names the limited wires");
    assert!(
        limited.contains("S1-"),
        "S1- should be held at its bound, limited: {limited}"
    );

    // Reachable limbs (L1, L2, L3, S2) settle on their setpoints over the last 3 s.
    let setpoint = [10.0, -5.0, 8.0, -10.0, 5.0];
    let tolerance_deg = 1.5;
    let t_end = rows.last().unwrap().time_s;
    let tail: Vec<&TruthRow> = rows.iter().filter(|r| r.time_s > t_end - 3.0).collect();
    for limb in [0, 1, 2, 4] {
        let mean = tail.iter().map(|r| r.angles_deg[limb]).sum::<f64>() / tail.len() as f64;
        println!(
            "limb {limb}: mean angle over the last 3 s {mean:.2} deg, setpoint {}",
            setpoint[limb]
        );
        assert!(
            (mean - setpoint[limb]).abs() < tolerance_deg,
            "limb {limb} settled at {mean:.2} deg, setpoint {}",
            setpoint[limb]
        );
    }
    assert_clean(&ns, &shm_before, &nodes_before);
}

#[test]
fn unsafe_controllers_cannot_overheat_the_robot() {
    let _serial = serial();
    let bin = bin_dir();
    for fixture in ["full_duty_controller", "garbage_controller"] {
        let ns = namespace(fixture);
        let dir = run_dir(fixture);
        let config = write_config(&dir, &ns, |t| t);
        let controller = bin.join(fixture).display().to_string();
        let up = Up::start(
            &ns,
            &dir,
            &config,
            &["--duration", "12", "--controller", &controller],
        );
        let truth_path = up.log_dir().join(truth::FILE_NAME);
        let output = up.wait(Duration::from_secs(60));
        let text = describe(&output);
        assert!(output.status.success(), "{fixture}: {text}");
        let rows = truth::read(&truth_path).expect("ground truth");
        assert_safe(&rows, fixture);
        if fixture == "full_duty_controller" {
            // Full duty everywhere: the bound must be what holds the wires.
            let hottest = max_temps(&rows)
                .into_iter()
                .fold(f64::NEG_INFINITY, f64::max);
            assert!(
                hottest > T_MAX_C - 5.0,
                "full duty should drive the wires to the bound, hottest {hottest:.2} C"
            );
        }
    }
}

#[test]
fn a_config_that_fails_verification_starts_nothing() {
    let _serial = serial();
    bin_dir();
    let ns = namespace("badgamma");
    let dir = run_dir("badgamma");
    let config = write_config(&dir, &ns, |t| t.replacen("gamma = 0.2", "gamma = 1.5", 1));
    let output = Up::start(&ns, &dir, &config, &["--duration", "5"]).wait(Duration::from_secs(30));
    let text = describe(&output);
    assert_eq!(output.status.code(), Some(1), "{text}");
    assert!(
        String::from_utf8_lossy(&output.stderr).contains("gamma"),
        "{text}"
    );
    assert!(
        !dir.join("run").exists(),
        "nothing may be started: the log dir exists"
    );
    assert!(processes_in_namespace(&ns).is_empty());

    let config = write_config(&dir, &ns, |t| t.replacen("a2 = 0.44925083", "a2 = nan", 1));
    let output = Up::start(&ns, &dir, &config, &["--duration", "5"]).wait(Duration::from_secs(30));
    let text = describe(&output);
    assert_eq!(output.status.code(), Some(2), "{text}");
    assert!(
        String::from_utf8_lossy(&output.stderr).contains("sma[0].a2"),
        "{text}"
    );
    assert!(!dir.join("run").exists());
}
