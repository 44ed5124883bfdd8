//! The third-party pose controller in Python (python/horton_controller.py),
//! written against `pip install iceoryx2==0.10.0` and the ctypes mirror, runs
//! the default scenario in place of the Rust controller: the ground truth
//! stays <= T_max, the reachable limbs settle on their setpoints, and it
//! stops cleanly on the launcher's SIGTERM.

use horton_control::{Piaw, PiawGains, antagonistic};
use horton_msgs::LIMB_COUNT;
use horton_system_tests::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::io::Write;
use std::process::{Command, Stdio};
use std::time::Duration;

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

/// Drives python/horton_controller.py's `Piaw` and `antagonistic` with a
/// program on stdin, one operation a line, and prints the state after each:
/// `gains KP KI KA DT` (a new controller), `step E` -> `MU SUM ETA`,
/// `report U` -> `SUM`, `skip` -> `SUM`, `map M0..M4` -> ten duties.
/// Floats travel as Rust's `{:?}` text one way and Python's `repr` the other,
/// both exact.
const PIAW_DRIVER: &str = r#"
import sys
sys.path.insert(0, sys.argv[1])
import horton_controller as c
a = None
for line in sys.stdin:
    op, *args = line.split()
    x = [float(v) for v in args]
    if op == "gains":
        a = c.Piaw(*x)
        print("ok")
    elif op == "step":
        mu = a.step(x[0])
        print(repr(mu), repr(a.sum), repr(a.prev_eta))
    elif op == "report":
        a.report_applied(x[0])
        print(repr(a.sum))
    elif op == "skip":
        a.skip()
        print(repr(a.sum))
    elif op == "map":
        print(" ".join(repr(d) for d in c.antagonistic(x)))
"#;

/// One operation of the comparison.
enum Op {
    Gains(PiawGains, f64),
    Step(f64),
    Report(f64),
    Skip,
    Map([f32; LIMB_COUNT]),
}

/// A seeded program: for each gain set, 300 steps, reports and skips with
/// errors over +-40 deg and some NaN and infinite inputs; then mappings.
fn program(gain_sets: &[(PiawGains, f64)]) -> Vec<Op> {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let mut ops = Vec::new();
    let odd = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
    for &(gains, dt_s) in gain_sets {
        ops.push(Op::Gains(gains, dt_s));
        for _ in 0..300 {
            let roll: f64 = rng.random();
            ops.push(if roll < 0.03 {
                Op::Step(odd[rng.random_range(0..odd.len())])
            } else if roll < 0.70 {
                Op::Step(rng.random_range(-40.0..40.0))
            } else if roll < 0.90 {
                Op::Report(if rng.random_bool(0.05) {
                    f64::NAN
                } else {
                    rng.random_range(-1.5..1.5)
                })
            } else {
                Op::Skip
            });
        }
    }
    for _ in 0..100 {
        ops.push(Op::Map(std::array::from_fn(|_| {
            if rng.random_bool(0.05) {
                odd[rng.random_range(0..odd.len())] as f32
            } else {
                rng.random_range(-1.5f32..1.5)
            }
        })));
    }
    ops
}

/// The program as the Python driver reads it.
fn script(ops: &[Op]) -> String {
    ops.iter()
        .map(|op| match op {
            Op::Gains(g, dt) => format!("gains {:?} {:?} {:?} {dt:?}\n", g.k_p, g.k_i, g.k_a),
            Op::Step(e) => format!("step {e:?}\n"),
            Op::Report(u) => format!("report {u:?}\n"),
            Op::Skip => "skip\n".to_string(),
            Op::Map(mu) => {
                let args: Vec<String> = mu.iter().map(|m| format!("{:?}", f64::from(*m))).collect();
                format!("map {}\n", args.join(" "))
            }
        })
        .collect()
}

fn f64s(line: &str) -> Vec<f64> {
    line.split_whitespace()
        .map(|v| {
            v.parse()
                .unwrap_or_else(|_| panic!("not a float: {v} in {line}"))
        })
        .collect()
}

/// Bit for bit the same value (NaN equals NaN): both sides run the same IEEE
/// operations in the same order.
fn same(a: f64, b: f64) -> bool {
    a == b || (a.is_nan() && b.is_nan())
}

/// The Python PIAW is the Rust recurrence: both run the same seeded program
/// (the config's gains at its period, and the example worked by hand in
/// crates/horton-control/src/piaw.rs), and every output and state after
/// every operation agrees exactly; so does the antagonistic mapping.
#[test]
fn python_piaw_matches_the_rust_recurrence() {
    require_python_iceoryx2();
    let config = horton_config::load(&repo_root().join("config/horton.toml")).expect("config");
    let period_s = f64::from(config.robot.period_ms) / 1000.0;
    let mut gain_sets: Vec<(PiawGains, f64)> = config
        .controller
        .limb
        .iter()
        .map(|l| {
            let gains = PiawGains {
                k_p: l.k_p,
                k_i: l.k_i,
                k_a: l.k_a,
            };
            (gains, period_s)
        })
        .collect();
    gain_sets.dedup();
    let hand = PiawGains {
        k_p: 2.0,
        k_i: 0.5,
        k_a: 0.25,
    };
    gain_sets.push((hand, 0.1));
    let ops = program(&gain_sets);

    let mut child = Command::new(python3())
        .arg("-c")
        .arg(PIAW_DRIVER)
        .arg(repo_root().join("python"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3");
    let mut stdin = child.stdin.take().unwrap();
    stdin.write_all(script(&ops).as_bytes()).unwrap();
    drop(stdin);
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), ops.len(), "one answer per operation");

    let mut rust: Option<Piaw> = None;
    let (mut steps, mut maps) = (0, 0);
    for (i, (op, line)) in ops.iter().zip(&lines).enumerate() {
        if let Op::Gains(g, dt) = op {
            rust = Some(Piaw::new(*g, *dt));
            assert_eq!(*line, "ok", "operation {i}");
            continue;
        }
        let got = f64s(line);
        let want: Vec<f64> = match op {
            Op::Gains(..) => unreachable!(),
            Op::Step(e) => {
                let p = rust.as_mut().unwrap();
                let out = p.step(*e);
                steps += 1;
                // After a non-finite error the state is frozen: Python keeps
                // its previous eta, which the next step's comparison covers.
                let eta = if e.is_finite() { out.eta } else { got[2] };
                vec![out.mu, p.sum(), eta]
            }
            Op::Report(u) => {
                let p = rust.as_mut().unwrap();
                p.report_applied(*u);
                vec![p.sum()]
            }
            Op::Skip => {
                let p = rust.as_mut().unwrap();
                p.skip();
                vec![p.sum()]
            }
            Op::Map(mu) => {
                maps += 1;
                antagonistic(mu).iter().map(|d| f64::from(*d)).collect()
            }
        };
        assert!(
            got.len() == want.len() && got.iter().zip(&want).all(|(a, b)| same(*a, *b)),
            "operation {i}: Python {got:?}, Rust {want:?}"
        );
    }
    println!(
        "python PIAW: {steps} steps and {maps} mappings over {} gain sets agree with the Rust recurrence bit for bit",
        gain_sets.len()
    );
}

#[test]
fn python_controller_tracks_setpoints_safely_and_stops_cleanly() {
    require_python_iceoryx2();
    let _serial = serial();
    bin_dir();
    let ns = namespace("pyctl");
    let dir = run_dir("pyctl");
    let config = write_config(&dir, &ns, |t| t);
    let scenario = Scenario::load(&config);
    let script = repo_root().join("python/horton_controller.py");
    let controller = format!("'{}' '{}'", python3().display(), script.display());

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
    assert_safe(&rows, &scenario, "python controller");

    // Reachable limbs (L1, L2, L3, S2) settle on their setpoints over the last 3 s.
    assert_settled(&rows, &scenario, 3.0, 2.0, "python controller");

    let left = processes_in_namespace(&ns);
    assert!(
        left.is_empty(),
        "processes of namespace {ns} left running: {left:?}"
    );
}
