//! The benchmark end to end, briefly: 4 s of the stack at 100 Hz (one
//! supervisor kill) and 1 s per peer transport (round trips and each
//! peer's CPU); bench.json must hold every
//! figure, each finite and positive. Judges no timing: it only checks that
//! every number was measured.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The stack's binaries in this profile, built if needed, beside the
/// benchmark's. The same build as the system tests' (tests/src/lib.rs
/// `bin_dir`, `--all-targets`): the features resolve as under `cargo test
/// --workspace`, so nothing is rebuilt or overwritten between the two.
fn bin_dir() -> PathBuf {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.current_dir(repo_root())
        .args(["build", "--workspace", "--all-targets", "--quiet"]);
    if !cfg!(debug_assertions) {
        cmd.arg("--release");
    }
    assert!(
        cmd.status().unwrap().success(),
        "building the binaries failed"
    );
    Path::new(env!("CARGO_BIN_EXE_horton-bench"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn positive(v: &Value, what: &str) -> f64 {
    let x = v
        .as_f64()
        .unwrap_or_else(|| panic!("{what}: not a number: {v}"));
    assert!(
        x.is_finite() && x > 0.0,
        "{what} = {x}: must be finite and positive"
    );
    x
}

#[test]
fn a_short_benchmark_measures_every_figure() {
    let bins = bin_dir();
    let run = std::env::temp_dir().join(format!("horton-bench-smoke-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&run);
    let out = Command::new(env!("CARGO_BIN_EXE_horton-bench"))
        .current_dir(repo_root())
        .args([
            "--seconds",
            "4",
            "--rates",
            "100",
            "--rt",
            "off",
            "--peer-seconds",
            "1",
        ])
        .arg("--run-dir")
        .arg(&run)
        .arg("--bin-dir")
        .arg(&bins)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "horton-bench failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let json: Value =
        serde_json::from_slice(&std::fs::read(run.join("bench/bench.json")).unwrap()).unwrap();
    let md = std::fs::read_to_string(run.join("bench/bench.md")).unwrap();
    assert!(
        md.contains("| 100 Hz |") && md.contains("| zenoh-tcp |"),
        "{md}"
    );
    positive(&json["machine"]["cores"], "cores");
    positive(&json["machine"]["load_start"][0], "load at the start");
    let stack = json["stack"].as_array().unwrap();
    assert_eq!(stack.len(), 1, "one stack run");
    let s = &stack[0];
    for key in [
        "p50_us_median",
        "p99_us_median",
        "p999_us_median",
        "p50_us_worst",
        "p99_us_worst",
        "p999_us_worst",
        "max_us",
    ] {
        positive(&s["inside"][key], &format!("inside.{key}"));
    }
    for key in ["p50_us", "p99_us", "p999_us", "max_us"] {
        positive(&s["outside"][key], &format!("outside.{key}"));
    }
    positive(&s["cycles"], "cycles");
    assert!(s["missed_periods"].as_u64().is_some(), "missed_periods");
    positive(&s["cpu_total_percent"], "cpu total");
    positive(&s["cpu_without_sim_percent"], "cpu without the simulator");
    // /proc counts CPU in 10-ms ticks: over 4 s the trajectory player's
    // ~0.3 % is about one tick, so a process may read 0 (a loaded CI machine
    // did); every process must be measured, and the busy ones must be seen.
    for name in [
        "sim",
        "driver",
        "supervisor",
        "controller",
        "logger",
        "trajectory",
        "launcher",
    ] {
        let v = &s["cpu_percent"][name];
        let x = v
            .as_f64()
            .unwrap_or_else(|| panic!("cpu of {name}: not a number: {v}"));
        assert!(x.is_finite() && x >= 0.0, "cpu of {name} = {x}");
    }
    for name in ["sim", "driver", "supervisor"] {
        positive(&s["cpu_percent"][name], &format!("cpu of {name}"));
    }
    // Every process of the loop blocks between events, so each is seen
    // waking; the driver at least once a period (the port, and safe_cmd).
    // CPU per wake-up only for the busy ones: /proc counts 10-ms ticks.
    for name in ["sim", "driver", "supervisor", "controller", "logger"] {
        positive(
            &s["wakeups_per_period"][name],
            &format!("wake-ups of {name}"),
        );
    }
    for name in ["sim", "driver", "supervisor"] {
        positive(
            &s["cpu_us_per_wakeup"][name],
            &format!("CPU per wake-up of {name}"),
        );
    }
    let driver_wakeups = s["wakeups_per_period"]["driver"].as_f64().unwrap();
    assert!(
        driver_wakeups >= 1.0,
        "the driver woke {driver_wakeups} times a period, less than once for each sensor frame"
    );
    positive(&s["zero_ms"]["median"], "time to zero duty");
    positive(&s["control_again_ms"]["median"], "time to control again");
    let peers = json["peers"].as_array().unwrap();
    assert_eq!(peers.len(), 4, "four transports");
    for p in peers {
        let name = p["transport"].as_str().unwrap();
        positive(&p["round_trip"]["p50_us"], &format!("{name} p50"));
        positive(&p["round_trip"]["p99_us"], &format!("{name} p99"));
        positive(&p["p50_ratio"], &format!("{name} p50 ratio"));
        // Two hops of the three: never longer than the round trip.
        for q in ["p50_us", "p99_us"] {
            let part = positive(&p["to_last_hop"][q], &format!("{name} to the last hop {q}"));
            let whole = p["round_trip"][q].as_f64().unwrap();
            assert!(
                part <= whole,
                "{name}: {q} to the last hop {part} > round trip {whole}"
            );
        }
        positive(&p["p99_ratio"], &format!("{name} p99 ratio"));
        // A few % of a core at 100 Hz: above 100 would be a unit slip.
        for role in ["driver", "controller", "supervisor"] {
            let cpu = positive(
                &p["cpu_percent"][role],
                &format!("{name} {role} peer's CPU"),
            );
            assert!(cpu < 100.0, "{name} {role} peer's CPU = {cpu} % of a core");
        }
        positive(&p["connect_ms"], &format!("{name} connect time"));
        for role in ["driver", "controller", "supervisor"] {
            let wakeups = positive(
                &p["wakeups_per_period"][role],
                &format!("{name} {role} peer's wake-ups"),
            );
            // Over iceoryx2 and sockets, one thread each: the driver sleeps
            // for its timer and for the answer, a relay for its input.
            if name == "iceoryx2" || name == "uds" {
                let (low, high) = if role == "driver" {
                    (1.5, 3.0)
                } else {
                    (0.8, 2.0)
                };
                assert!(
                    (low..=high).contains(&wakeups),
                    "{name} {role} peer woke {wakeups} times a period, not within [{low}, {high}]"
                );
            }
            positive(
                &p["cpu_us_per_wakeup"][role],
                &format!("{name} {role} peer's CPU per wake-up"),
            );
        }
    }
    // The goals: each judged on this run's own figure, each floor the bare
    // iceoryx2 chain's of this run.
    let iceoryx2 = peers
        .iter()
        .find(|p| p["transport"] == "iceoryx2")
        .expect("the iceoryx2 chain ran");
    let chain_cpu_sum: f64 = ["driver", "controller", "supervisor"]
        .iter()
        .map(|role| iceoryx2["cpu_percent"][role].as_f64().unwrap())
        .sum();
    let goals = json["goals"].as_array().unwrap();
    let expected = [
        (
            "OutsideP99",
            &s["outside"]["p99_us"],
            300.0,
            iceoryx2["to_last_hop"]["p99_us"].as_f64(),
        ),
        (
            "OutsideP999",
            &s["outside"]["p999_us"],
            1000.0,
            iceoryx2["to_last_hop"]["p999_us"].as_f64(),
        ),
        (
            "CpuWithoutSim",
            &s["cpu_without_sim_percent"],
            3.0,
            Some(chain_cpu_sum),
        ),
        // The simulator has no counterpart in the chain.
        ("CpuSim", &s["cpu_percent"]["sim"], 1.0, None),
    ];
    assert_eq!(goals.len(), expected.len(), "{goals:?}");
    for (goal, (name, measured, target, floor)) in goals.iter().zip(expected) {
        assert_eq!(goal["goal"], name);
        assert_eq!(goal["run"], "100hz");
        assert_eq!(goal["target"].as_f64(), Some(target), "{name}: target");
        assert_eq!(&goal["measured"], measured, "{name}: measured");
        let m = positive(measured, name);
        assert_eq!(goal["met"].as_bool(), Some(m <= target), "{name}: met");
        match floor {
            Some(f) => {
                let got = positive(&goal["floor"], &format!("{name} floor"));
                assert!((got - f).abs() < 1e-9, "{name}: floor {got}, chain {f}");
                assert_eq!(goal["out_of_reach"].as_bool(), Some(f > target), "{name}");
            }
            None => assert!(goal["floor"].is_null(), "{name}: floor {}", goal["floor"]),
        }
    }
    assert!(md.contains("Issue 10's goals at 100 Hz"), "{md}");
    assert!(json["failures"].as_array().unwrap().is_empty());
    let _ = std::fs::remove_dir_all(&run);
}
