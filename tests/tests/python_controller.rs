//! The third-party pose controller in Python (python/horton_controller.py),
//! written against `pip install iceoryx2==0.10.0` and the ctypes mirror, runs
//! the default scenario in place of the Rust controller: the ground truth
//! stays <= T_max, the reachable limbs settle on their setpoints, and it
//! stops cleanly on the launcher's SIGTERM.

use horton_system_tests::*;
use std::process::Command;
use std::time::Duration;

const T_MAX_C: f64 = 90.0;
/// The CSV keeps 4 decimals: allow only that rounding.
const CSV_ROUNDING_C: f64 = 1e-3;

/// python3 must import iceoryx2, or this test cannot run: fail, saying how to fix it.
fn require_python_iceoryx2() {
    let out = Command::new("python3")
        .args([
            "-c",
            "import importlib.metadata as m, iceoryx2; print(m.version('iceoryx2'))",
        ])
        .output();
    match out {
        Ok(out) if out.status.success() => println!(
            "python3 has iceoryx2 {}",
            String::from_utf8_lossy(&out.stdout).trim()
        ),
        Ok(out) => panic!(
            "python3 cannot import iceoryx2: run `python3 -m pip install iceoryx2==0.10.0`\n{}",
            String::from_utf8_lossy(&out.stderr)
        ),
        Err(e) => panic!(
            "cannot run python3 ({e}): install Python 3.11+ and `python3 -m pip install iceoryx2==0.10.0`"
        ),
    }
}

/// The number in the controller's last line, "... stopping after N pose commands".
fn pose_commands_sent(log: &str) -> Option<u64> {
    log.lines().rev().find_map(|l| {
        l.split_once("stopping after ")?
            .1
            .strip_suffix(" pose commands")?
            .parse()
            .ok()
    })
}

/// The summary's "sensor samples N, safe commands M" figure N.
fn sensor_samples(stdout: &str) -> Option<u64> {
    stdout.lines().find_map(|l| {
        l.trim()
            .strip_prefix("sensor samples ")?
            .split(',')
            .next()?
            .parse()
            .ok()
    })
}

/// The Python PIAW is the Rust recurrence: the hand-computed example of
/// crates/horton-control/src/piaw.rs (K_P 2, K_I 0.5, K_A 0.25, dt 0.1,
/// errors 1, 0.5, 0.2, 0), the same with an applied input of 0.3 reported
/// after step 0, a skipped step, and the antagonistic mapping.
#[test]
fn python_piaw_matches_the_rust_recurrence() {
    require_python_iceoryx2();
    let script = r#"
import json, math, sys
sys.path.insert(0, sys.argv[1])
import horton_controller as c
a = c.Piaw(2.0, 0.5, 0.25, 0.1)
etas = []
for e in [1.0, 0.5, 0.2, 0.0]:
    mu = a.step(e)
    etas.append(a.prev_eta)
b = c.Piaw(2.0, 0.5, 0.25, 0.1)
b.step(1.0)
b.report_applied(0.3)
b.step(0.5)
s_applied = b.sum
b.skip()
frozen = b.sum
nan_mu = b.step(float("nan"))
print(json.dumps({
    "eta": etas, "mu": mu, "sum": a.sum, "sum_applied": s_applied,
    "frozen": frozen == s_applied and b.sum == s_applied, "nan_mu": nan_mu,
    "duty": c.antagonistic([0.5, -0.5, 0.0, 7.0, float("-inf")]),
}))
"#;
    let out = Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(repo_root().join("python"))
        .output()
        .expect("python3");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let close = |got: &serde_json::Value, want: f64| (got.as_f64().unwrap() - want).abs() < 1e-12;
    for (got, want) in v["eta"]
        .as_array()
        .unwrap()
        .iter()
        .zip([2.0, 1.05, 0.4625, 0.071875])
    {
        assert!(close(got, want), "eta {}", v["eta"]);
    }
    assert!(close(&v["mu"], 0.071875), "mu {}", v["mu"]);
    assert!(close(&v["sum"], 1.4375), "S(4) {}", v["sum"]);
    // S(2) = 1 + 0.5 + 0.25 (0.3 - 2) = 1.075: the report replaced mu(0).
    assert!(close(&v["sum_applied"], 1.075), "S(2) {}", v["sum_applied"]);
    assert_eq!(
        v["frozen"], true,
        "skip and a NaN error must freeze the state"
    );
    assert!(close(&v["nan_mu"], 0.0));
    let duty: Vec<f64> = v["duty"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d.as_f64().unwrap())
        .collect();
    assert_eq!(duty, vec![0.5, 0.0, 0.0, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0]);
}

#[test]
fn python_controller_tracks_setpoints_safely_and_stops_cleanly() {
    require_python_iceoryx2();
    let _serial = serial();
    bin_dir();
    let ns = namespace("pyctl");
    let dir = run_dir("pyctl");
    let config = write_config(&dir, &ns, |t| t);
    let script = repo_root().join("python/horton_controller.py");
    let controller = format!("python3 '{}'", script.display());

    let up = Up::start(
        &ns,
        &dir,
        &config,
        &["--duration", "35", "--controller", &controller],
    );
    let log_dir = up.log_dir();
    let truth_path = log_dir.join(truth::FILE_NAME);
    let controller_log_path = log_dir.join("controller.log");
    let output = up.wait(Duration::from_secs(120));
    let text = describe(&output);
    println!("{text}");
    let log = std::fs::read_to_string(&controller_log_path).unwrap_or_default();
    println!("controller.log:\n{log}");
    assert!(output.status.success(), "horton up failed: {text}");

    // It was the Python controller, in this run's namespace, and it never crashed.
    assert!(
        log.contains(&format!("horton_controller.py: namespace {ns},")),
        "controller.log does not show the Python controller starting in {ns}"
    );
    assert!(
        !log.contains("Traceback"),
        "the Python controller raised an exception"
    );
    let stdout = String::from_utf8_lossy(&output.stdout);
    let row = stdout
        .lines()
        .find(|l| l.trim_start().starts_with("controller "))
        .expect("the summary lists the controller");
    assert!(
        row.contains("restarts 0 ") && row.ends_with("last exit exit code 0"),
        "the controller must run without a restart and exit 0 on SIGTERM: {row}"
    );

    // It answered (nearly) every sensor sample; the launcher's SIGTERM let it say so.
    let sent = pose_commands_sent(&log).expect("the controller's closing line");
    let samples = sensor_samples(&stdout).expect("the summary's sensor sample count");
    let share = sent as f64 / samples.max(1) as f64;
    println!("python controller: {sent} pose commands for {samples} sensor samples ({share:.3})");
    assert!(
        share > 0.8,
        "only {sent} pose commands for {samples} sensor samples"
    );

    let rows = truth::read(&truth_path).expect("ground truth");
    assert!(
        rows.len() > 20_000,
        "too little ground truth ({} rows)",
        rows.len()
    );
    let max = max_temps(&rows);
    println!("max ground-truth temperature per wire {max:.3?}");
    for (i, m) in max.iter().enumerate() {
        assert!(
            *m <= T_MAX_C + CSV_ROUNDING_C,
            "wire {i} reached {m:.4} C > T_max {T_MAX_C} C"
        );
    }

    // Reachable limbs (L1, L2, L3, S2) settle on their setpoints over the last 3 s.
    let setpoint = [10.0, -5.0, 8.0, -10.0, 5.0];
    let tolerance_deg = 2.0;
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

    let left = processes_in_namespace(&ns);
    assert!(
        left.is_empty(),
        "processes of namespace {ns} left running: {left:?}"
    );
}
