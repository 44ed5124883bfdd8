//! `horton calibrate` on the simulator (issue 9, item 1), in lockstep: a
//! robot whose wires are up to 25 % off their models in heating rate and
//! time constant (the spines' wires, 25 % longer, heat slower and cool
//! slower) and up to 3 C off in ambient, with the realistic thermocouple.
//! The prior box is wide enough to cover that (otherwise the supervisor
//! would rightly distrust the wires). All ten wires are calibrated: the
//! recovered parameters are checked against the simulator's true ones, the
//! written config must pass `horton verify`, the calibration run must stay
//! at or below T_max, and the default scenario on that robot with the
//! calibrated config must stay at or below T_max on the ground truth and be
//! less conservative (a higher bound over the ten wires and on every wire the
//! uncalibrated supervisor limited, less time limited) than with the
//! uncalibrated one. Not a higher bound on every wire: the box is one for all
//! ten, and a wire whose true plant sat at the edge of the prior box may get a
//! worst corner a little hotter than before.

use horton_msgs::{SMA_COUNT, SMA_NAMES};
use horton_system_tests::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The true plant against the prior, per wire (a2, tau, ambient).
const A2_MISMATCH: &str = "[0.25, -0.25, 0.25, -0.25, 0.10, 0.0, -0.25, -0.25, -0.2, -0.25]";
const TAU_MISMATCH: &str = "[-0.25, 0.25, 0.25, -0.25, -0.05, 0.0, 0.25, 0.25, 0.25, 0.2]";
const AMBIENT_OFFSET_C: &str = "[3.0, -3.0, 1.5, -1.5, 2.0, 0.0, 2.5, -2.5, 3.0, -3.0]";
/// Simulated seconds of the default scenario on each config: the first
/// setpoints and S1- held at its bound for several seconds.
const SCENARIO_S: &str = "20";

fn set_line(text: &str, key: &str, value: &str) -> String {
    let mut hits = 0;
    let out: Vec<String> = text
        .lines()
        .map(|l| {
            if l.strip_prefix(key)
                .is_some_and(|r| r.trim_start().starts_with('='))
            {
                hits += 1;
                format!("{key} = {value}")
            } else {
                l.to_string()
            }
        })
        .collect();
    assert_eq!(hits, 1, "the config sets `{key}` {hits} times");
    out.join("\n") + "\n"
}

/// The mismatched robot, with a prior box that covers it.
fn mismatched(text: String) -> String {
    let text = set_line(&text, "a2_mismatch", A2_MISMATCH);
    let text = set_line(&text, "tau_mismatch", TAU_MISMATCH);
    let text = set_line(&text, "ambient_offset_c", AMBIENT_OFFSET_C);
    let text = set_line(&text, "a2_rel", "0.3");
    let text = set_line(&text, "tau_rel", "0.3");
    // The wires' ambients, each against its own model, span 6 C here (not
    // one room within 0.5 C): the rest check must allow that.
    let text = set_line(&text, "rest_spread_c", "6.5");
    set_line(&text, "ambient_c", "4.0")
}

fn run_with_deadline(mut cmd: Command, timeout: Duration, what: &str) -> std::process::Output {
    let mut child = cmd
        .env("IOX2_LOG_LEVEL", "Error")
        .env_remove("CARGO")
        .env_remove("CARGO_PKG_NAME")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {what}: {e}"));
    let deadline = Instant::now() + timeout;
    while child.try_wait().unwrap().is_none() {
        if Instant::now() >= deadline {
            unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
            let out = child.wait_with_output().unwrap();
            panic!(
                "{what} did not finish within {timeout:?}:\n{}",
                describe(&out)
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    child.wait_with_output().unwrap()
}

/// `horton calibrate` on `config` writing `out` (logs under `dir/cal`),
/// within 240 s; its output, also printed.
fn calibrate(
    bin: &Path,
    config: &Path,
    out: &Path,
    dir: &Path,
    extra: &[&str],
) -> (std::process::Output, String) {
    let mut cmd = Command::new(bin.join("horton"));
    cmd.arg("calibrate")
        .arg("--config")
        .arg(config)
        .arg("--out")
        .arg(out)
        .arg("--log-dir")
        .arg(dir.join("cal"))
        .args(extra);
    let output = run_with_deadline(cmd, Duration::from_secs(240), "horton calibrate");
    let text = describe(&output);
    println!("{text}");
    (output, text)
}

/// Per wire over a whole run: the mean bound the supervisor gave, and the
/// fraction of commands it limited.
fn bound_and_limited(log_dir: &Path) -> Vec<(f64, f64)> {
    let log = LogData::of_run(log_dir);
    let cmds: Vec<_> = log.safe_cmds().collect();
    assert!(cmds.len() > 1000, "{} safe_cmds", cmds.len());
    let n = cmds.len() as f64;
    (0..SMA_COUNT)
        .map(|w| {
            let u_max = cmds.iter().map(|c| f64::from(c.u_max[w])).sum::<f64>() / n;
            let limited = cmds.iter().filter(|c| c.limited & (1 << w) != 0).count() as f64 / n;
            (u_max, limited)
        })
        .collect()
}

#[test]
fn calibrate_recovers_the_true_wires_and_makes_the_bound_less_conservative() {
    let _untimed = untimed();
    let bin = bin_dir();
    let ns = namespace("calibrate");
    let dir = run_dir("calibrate");
    let config_path = write_config(&dir, &ns, mismatched);
    let config = horton_config::load(&config_path).unwrap();
    let out_path = dir.join("calibrated.toml");
    let scenario = Scenario::load(&config_path);

    // Calibrate every wire (lockstep: horton calibrate uses it on the simulator).
    let t0 = Instant::now();
    let (out, text) = calibrate(&bin, &config_path, &out_path, &dir, &[]);
    println!("horton calibrate: {:.1} s wall", t0.elapsed().as_secs_f64());
    assert!(out.status.success(), "horton calibrate failed: {text}");
    assert!(text.contains("lockstep"), "calibrates in lockstep: {text}");
    for name in SMA_NAMES {
        assert!(text.contains(name), "no table for {name}");
    }

    // The recovered models against the simulator's true ones.
    let calibrated = horton_config::load(&out_path).expect("the written config loads");
    let truth_params = horton_sim::plant_params(&config);
    for (w, name) in SMA_NAMES.iter().enumerate() {
        let fitted = calibrated.thermal_models()[w];
        let t = truth_params.wires[w]
            .true_thermal()
            .rediscretize(fitted.dt_s);
        let a2_err = fitted.a2 / t.a2 - 1.0;
        let tau_err = fitted.time_constant_s().unwrap() / t.tau_s() - 1.0;
        let amb_err = fitted.ambient_c().unwrap() - t.ambient_c();
        println!(
            "{name}: a2 {:+.2} %, tau {:+.2} %, ambient {amb_err:+.3} C",
            100.0 * a2_err,
            100.0 * tau_err
        );
        assert!(
            a2_err.abs() <= 0.03,
            "{name}: a2 off by {:.2} %",
            100.0 * a2_err
        );
        assert!(
            tau_err.abs() <= 0.05,
            "{name}: tau off by {:.2} %",
            100.0 * tau_err
        );
        assert!(
            amb_err.abs() <= 1.0,
            "{name}: ambient off by {amb_err:.3} C"
        );
    }
    // Every wire has its own model now: the box shrinks.
    let (old_u, new_u) = (
        config.supervisor.uncertainty,
        calibrated.supervisor.uncertainty,
    );
    println!("box: {old_u:?} -> {new_u:?}");
    assert!(
        new_u.a2_rel < old_u.a2_rel && new_u.tau_rel < old_u.tau_rel,
        "{old_u:?} -> {new_u:?}"
    );
    // Everything but the models, the box and the simulated robot's mismatch
    // is the input's, comments too.
    let mut sim_but_mismatch = calibrated.sim.clone();
    sim_but_mismatch.a2_mismatch = config.sim.a2_mismatch.clone();
    sim_but_mismatch.tau_mismatch = config.sim.tau_mismatch.clone();
    sim_but_mismatch.ambient_offset_c = config.sim.ambient_offset_c.clone();
    assert_eq!(sim_but_mismatch, config.sim);
    let input_text = std::fs::read_to_string(&config_path).unwrap();
    let output_text = std::fs::read_to_string(&out_path).unwrap();
    for line in input_text
        .lines()
        .filter(|l| l.trim_start().starts_with('#'))
    {
        assert!(output_text.contains(line), "comment lost: {line}");
    }

    // The simulated robot is the same one: its [sim] mismatch is restated
    // against the new models (else the written config would simulate a
    // robot off them by what calibration removed).
    let again = horton_sim::plant_params(&calibrated);
    for (w, name) in SMA_NAMES.iter().enumerate() {
        let (a, b) = (
            truth_params.wires[w]
                .true_thermal()
                .rediscretize(calibrated.sma[w].dt_s),
            again.wires[w].true_thermal(),
        );
        // The mismatch is written to 6 decimals, the ambient to 4.
        assert!(
            (a.a1 - b.a1).abs() < 1e-8
                && (a.a2 / b.a2 - 1.0).abs() < 1e-5
                && (a.a3 / b.a3 - 1.0).abs() < 1e-5,
            "{name}: the calibrated config simulates another robot: {a:?} vs {b:?}"
        );
    }
    assert!(
        text.contains("[sim]: the simulated robot restated"),
        "calibrate says it restated [sim]: {text}"
    );

    // The written config passes verify, and its simulated robot is inside
    // the new box: the guarantee covers it.
    let verify = launcher::horton_output(&["verify", "--config", out_path.to_str().unwrap()]);
    assert!(verify.status.success(), "verify: {}", describe(&verify));
    let verify_text = String::from_utf8_lossy(&verify.stdout);
    assert!(
        verify_text.contains("the simulated robot against the declared box")
            && !verify_text.contains("OUTSIDE"),
        "the calibrated config's simulated robot is outside its box: {verify_text}"
    );

    // The calibration run itself: safe, every wire excited, and below its
    // ceiling (70 C) but for a wire running ahead of its lagged thermocouple.
    let cal_rows = truth::read(&dir.join("cal").join(truth::FILE_NAME)).expect("truth");
    let max = assert_safe(&cal_rows, &scenario, "calibration run");
    for (w, name) in SMA_NAMES.iter().enumerate() {
        assert!(max[w] < 75.0, "{name}: {:.2} C", max[w]);
        // L2- heats 25 % slower and cools 25 % faster than its prior says:
        // 1.5 times the prior's ceiling duty settles near 57 C.
        assert!(max[w] > 50.0, "{name}: premise: excited ({:.2} C)", max[w]);
    }

    // The default scenario on the same robot, uncalibrated then calibrated
    // (the written config as it is).
    let mut figures = Vec::new();
    for (what, config) in [("uncalibrated", &config_path), ("calibrated", &out_path)] {
        let run = dir.join(what);
        std::fs::create_dir_all(&run).unwrap();
        let t0 = Instant::now();
        let up = Up::start(&ns, &run, config, &["--lockstep", "--duration", SCENARIO_S]);
        let log_dir = up.log_dir();
        let out = up.wait(Duration::from_secs(120));
        assert!(out.status.success(), "{what}: {}", describe(&out));
        println!("{what} scenario: {:.1} s wall", t0.elapsed().as_secs_f64());
        let rows = truth::read(&log_dir.join(truth::FILE_NAME)).expect("truth");
        assert_safe(&rows, &scenario, what);
        figures.push(bound_and_limited(&log_dir));
    }
    let (before, after) = (&figures[0], &figures[1]);
    let (mut limited_before, mut limited_after) = (0.0, 0.0);
    let (mut bound_before, mut bound_after) = (0.0, 0.0);
    for (w, name) in SMA_NAMES.iter().enumerate() {
        let ((u0, l0), (u1, l1)) = (before[w], after[w]);
        println!(
            "{name}: mean u_max {u0:.4} -> {u1:.4}, limited {:.1} % -> {:.1} % of the commands",
            100.0 * l0,
            100.0 * l1
        );
        if l0 > 0.0 {
            assert!(
                u1 > u0,
                "{name}: limited uncalibrated, yet the calibrated bound is not higher \
                 ({u0:.4} -> {u1:.4})"
            );
        }
        limited_before += l0;
        limited_after += l1;
        bound_before += u0;
        bound_after += u1;
    }
    assert!(
        bound_after > bound_before,
        "calibrated, the bound summed over the wires is not higher ({bound_before:.4} -> {bound_after:.4})"
    );
    assert!(
        limited_before > 0.0,
        "premise: the uncalibrated supervisor limits some wire"
    );
    assert!(
        limited_after < limited_before,
        "calibrated, the supervisor limits as much or more ({limited_before:.3} -> {limited_after:.3})"
    );
}

#[test]
fn bad_arguments_are_refused_before_anything_moves() {
    let _untimed = untimed();
    let dir = run_dir("calibrate_bad");
    let ns = namespace("calibrate_bad");
    let config_path = write_config(&dir, &ns, |t| t);
    let out_path = dir.join("never.toml");
    let path = |p: &PathBuf| p.display().to_string();
    for (extra, expect) in [
        (vec!["--wires", "L9+"], "unknown wire \"L9+\""),
        (vec!["--ceiling-c", "95"], "ceiling_c = 95"),
    ] {
        let (config_s, out_s, log_s) =
            (path(&config_path), path(&out_path), path(&dir.join("run")));
        let mut args = vec![
            "calibrate",
            "--config",
            &config_s,
            "--out",
            &out_s,
            "--log-dir",
            &log_s,
        ];
        args.extend(extra.iter().copied());
        let out = launcher::horton_output(&args);
        let text = describe(&out);
        assert_eq!(out.status.code(), Some(2), "{text}");
        assert!(text.contains(expect), "{text}");
        assert!(!out_path.exists());
        assert!(!dir.join("run").exists(), "nothing was started");
    }
}

#[test]
fn a_wire_the_rest_check_distrusts_fails_its_fit_with_the_key_to_widen_named() {
    let _untimed = untimed();
    let bin = bin_dir();
    let ns = namespace("calibrate_rest");
    let dir = run_dir("calibrate_rest");
    // The same robot, its ambients 6 C apart, but the rest check left at
    // "one room within 0.5 C": L1+ (+3 C) and L1- (-3 C) read as implausible.
    let config_path = write_config(&dir, &ns, |t| {
        set_line(&mismatched(t), "rest_spread_c", "0.5")
    });
    let out_path = dir.join("never.toml");
    let (out, text) = calibrate(&bin, &config_path, &out_path, &dir, &["--wires", "L1+,L1-"]);
    assert!(
        !out.status.success(),
        "a zeroed wire cannot be fitted: {text}"
    );
    assert!(
        text.contains("the supervisor distrusted its thermocouple")
            && text.contains("rest_spread_c (now 0.5 C)"),
        "the failure names the rest check and the key: {text}"
    );
    assert!(text.contains("nothing written"), "{text}");
    assert!(!out_path.exists(), "no config is written");
}
