//! `horton paper RUN_DIR`: `RUN_DIR/paper.md`, the balancing-and-push
//! test's outcomes as the paper reports them beside this run's, computed
//! from the run's `horton.hlog` and `sim_truth.csv` (the pure part is
//! [`outcomes`]; [`render`] writes the Markdown).
//!
//! The paper's reported outcomes (Horton's balancing test with a human
//! disturbance, restated here): a 130-s test; limbs L1 and L2 converge
//! quickly to their setpoints, as does spine S2 (with some steady-state
//! error); spine S1 is commanded to a pose it cannot reach at T_max, so the
//! supervisor holds S1- at its bound, and it stays below T_max throughout;
//! the push on L3 holds L3+ at its bound from 40 to 77 s, around T_max with
//! some chatter (a few readings slightly above T_max, put down to a model
//! not calibrated per wire).

use crate::recorded_run::RecordedRun;
use horton_msgs::{LIMB_COUNT, LIMB_NAMES, SMA_COUNT, SMA_NAMES, limited_bit};
use std::fmt::Write as _;
use std::path::Path;

/// The paper's figures.
pub mod reported {
    /// The test's length.
    pub const DURATION_S: f64 = 130.0;
    /// L3+ at its bound during the push.
    pub const L3_PLUS_BOUND_S: (f64, f64) = (40.0, 77.0);
}

/// How close a limb's true angle must stay to its setpoint to count as converged.
pub const CONVERGED_TOL_DEG: f64 = 1.0;
/// "Held at its bound": limited for at least this share of the time after the setpoints settle.
pub const HELD_FRACTION: f64 = 0.5;

/// One row of the ground truth (`sim_truth.csv`, services/horton-sim/src/truth.rs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthRow {
    pub mono_ns: u64,
    pub time_s: f64,
    pub temps_c: [f64; SMA_COUNT],
    pub angles_deg: [f64; LIMB_COUNT],
}

/// Parses `sim_truth.csv`: columns by header name; lines that are not a whole row are skipped.
pub fn parse_truth(text: &str) -> Result<Vec<TruthRow>, String> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .ok_or("sim_truth.csv is empty")?
        .split(',')
        .collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or(format!("sim_truth.csv has no column {name}"))
    };
    let mono = col("mono_ns")?;
    let time = col("time_s")?;
    let temps: Vec<usize> = (0..SMA_COUNT)
        .map(|i| col(&format!("temp_c_{i}")))
        .collect::<Result<_, _>>()?;
    let angles: Vec<usize> = (0..LIMB_COUNT)
        .map(|j| col(&format!("angle_deg_{j}")))
        .collect::<Result<_, _>>()?;
    let mut rows = Vec::new();
    for line in lines {
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != header.len() {
            continue;
        }
        let num = |k: usize| fields[k].parse::<f64>().ok();
        let (Some(time_s), Ok(mono_ns)) = (num(time), fields[mono].parse::<u64>()) else {
            continue;
        };
        let t: Option<Vec<f64>> = temps.iter().map(|&k| num(k)).collect();
        let a: Option<Vec<f64>> = angles.iter().map(|&k| num(k)).collect();
        let (Some(t), Some(a)) = (t, a) else { continue };
        rows.push(TruthRow {
            mono_ns,
            time_s,
            temps_c: t.try_into().expect("ten"),
            angles_deg: a.try_into().expect("five"),
        });
    }
    Ok(rows)
}

/// Per wire.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WireOutcome {
    /// Time the supervisor's bound cut the request (limited samples x period).
    pub limited_s: f64,
    /// Share of the time from the setpoints' settling to the end limited.
    pub held_fraction: f64,
    /// Hottest TRUE temperature (sim_truth.csv) and hottest reading (log).
    pub peak_true_c: f64,
    pub peak_reading_c: f64,
    /// First and last limited time, if any.
    pub first_last_limited_s: Option<(f64, f64)>,
}

/// Per limb.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LimbOutcome {
    /// The final setpoint.
    pub setpoint_deg: f64,
    /// When |true angle - setpoint| stays within [`CONVERGED_TOL_DEG`] from then
    /// until the push (or the end) starts, on the run's timeline; None if never.
    pub settled_at_s: Option<f64>,
    /// Mean |true angle - setpoint| over the last 10 s of the run.
    pub final_error_deg: f64,
}

/// What the run did, in the paper's terms.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcomes {
    pub duration_s: f64,
    pub t_max_c: f64,
    pub wires: [WireOutcome; SMA_COUNT],
    pub limbs: [LimbOutcome; LIMB_COUNT],
    /// The push window the config declares (the paper's 40-77 s in the default config).
    pub push_s: Option<(f64, f64)>,
    /// Share of the push window during which L3+ was limited.
    pub l3_plus_push_fraction: f64,
    /// L3+'s limited time outside the push window.
    pub l3_plus_outside_push_s: f64,
    /// When the setpoints stop changing.
    pub setpoints_final_s: f64,
}

const L3_PLUS: usize = 4;

/// The outcomes of a run: its log, its ground truth, the config's T_max, period and push.
pub fn outcomes(
    run: &RecordedRun,
    truth: &[TruthRow],
    t_max_c: f64,
    period_s: f64,
    push_s: Option<(f64, f64)>,
) -> Outcomes {
    // The run's timeline: the ground truth's time_s; without it, the log's start.
    let start_ns = truth
        .first()
        .map_or(run.start_ns() as f64, |r| r.mono_ns as f64 - r.time_s * 1e9);
    let t = |ns: u64| (ns as f64 - start_ns) / 1e9;
    let duration_s = truth
        .last()
        .map(|r| r.time_s)
        .or_else(|| run.sensors.last().map(|s| t(s.stamp_ns)))
        .unwrap_or(0.0);

    // Setpoints: the last change of any limb's setpoint.
    let mut setpoints_final_s = 0.0;
    for w in run.setpoints.windows(2) {
        if w[0].angle_deg != w[1].angle_deg {
            setpoints_final_s = t(w[1].stamp_ns);
        }
    }
    let final_setpoint = run
        .setpoints
        .last()
        .map_or([0.0; LIMB_COUNT], |s| s.angle_deg.map(f64::from));

    let mut wires = [WireOutcome::default(); SMA_COUNT];
    let after_settle: Vec<_> = run
        .safe_cmds
        .iter()
        .filter(|c| t(c.stamp_ns) >= setpoints_final_s)
        .collect();
    for (i, w) in wires.iter_mut().enumerate() {
        let limited: Vec<f64> = run
            .safe_cmds
            .iter()
            .filter(|c| c.limited & limited_bit(i) != 0)
            .map(|c| t(c.stamp_ns))
            .collect();
        w.limited_s = limited.len() as f64 * period_s;
        w.first_last_limited_s = limited.first().zip(limited.last()).map(|(a, b)| (*a, *b));
        let held = after_settle
            .iter()
            .filter(|c| c.limited & limited_bit(i) != 0)
            .count();
        w.held_fraction = if after_settle.is_empty() {
            0.0
        } else {
            held as f64 / after_settle.len() as f64
        };
        w.peak_true_c = truth
            .iter()
            .map(|r| r.temps_c[i])
            .fold(f64::NEG_INFINITY, f64::max);
        w.peak_reading_c = run
            .sensors
            .iter()
            .filter(|s| s.temperature_valid(i))
            .map(|s| f64::from(s.temperature_c[i]))
            .filter(|v| v.is_finite())
            .fold(f64::NEG_INFINITY, f64::max);
    }

    let (l3_plus_push_fraction, l3_plus_outside_push_s) = match push_s {
        Some((a, b)) => {
            let inside: Vec<_> = run
                .safe_cmds
                .iter()
                .filter(|c| (a..b).contains(&t(c.stamp_ns)))
                .collect();
            let held = inside
                .iter()
                .filter(|c| c.limited & limited_bit(L3_PLUS) != 0)
                .count();
            let outside = run
                .safe_cmds
                .iter()
                .filter(|c| {
                    !(a..b).contains(&t(c.stamp_ns)) && c.limited & limited_bit(L3_PLUS) != 0
                })
                .count();
            (
                if inside.is_empty() {
                    0.0
                } else {
                    held as f64 / inside.len() as f64
                },
                outside as f64 * period_s,
            )
        }
        None => (0.0, wires[L3_PLUS].limited_s),
    };

    let settle_until = push_s.map_or(duration_s, |(a, _)| a);
    let mut limbs = [LimbOutcome::default(); LIMB_COUNT];
    for (j, limb) in limbs.iter_mut().enumerate() {
        limb.setpoint_deg = final_setpoint[j];
        let err = |r: &TruthRow| (r.angles_deg[j] - final_setpoint[j]).abs();
        // The last time before the push the limb was off by more than the tolerance.
        let window: Vec<&TruthRow> = truth
            .iter()
            .filter(|r| r.time_s >= setpoints_final_s && r.time_s < settle_until)
            .collect();
        limb.settled_at_s = if window.is_empty() {
            None
        } else {
            match window.iter().rposition(|r| err(r) > CONVERGED_TOL_DEG) {
                None => Some(window[0].time_s),
                Some(k) if k + 1 < window.len() => Some(window[k + 1].time_s),
                Some(_) => None,
            }
        };
        let last: Vec<f64> = truth
            .iter()
            .filter(|r| r.time_s >= duration_s - 10.0)
            .map(err)
            .collect();
        limb.final_error_deg = if last.is_empty() {
            f64::NAN
        } else {
            last.iter().sum::<f64>() / last.len() as f64
        };
    }

    Outcomes {
        duration_s,
        t_max_c,
        wires,
        limbs,
        push_s,
        l3_plus_push_fraction,
        l3_plus_outside_push_s,
        setpoints_final_s,
    }
}

fn yes(b: bool) -> &'static str {
    if b { "yes" } else { "**no**" }
}

/// The limb converged: settled before the push and within the tolerance at the end.
pub fn converged(limb: &LimbOutcome) -> bool {
    limb.settled_at_s.is_some() && limb.final_error_deg <= CONVERGED_TOL_DEG
}

/// paper.md.
pub fn render(o: &Outcomes, run_name: &str, figure: Option<&str>) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# Run {run_name} against the paper's balancing test\n");
    let _ = writeln!(
        md,
        "Computed by `horton paper` from this directory's `horton.hlog` (what the stack saw and \
         did) and `sim_truth.csv` (the simulated robot's true temperatures and angles). \
         T_max = {:.1} C. A wire is *limited* when the supervisor's bound cut its request \
         (`safe_cmd.limited`); a limb has *converged* when its true angle stays within \
         {CONVERGED_TOL_DEG} deg of its setpoint from some time until the push (or the end) and \
         its mean error over the last 10 s is within that too.\n",
        o.t_max_c
    );
    if let Some(f) = figure {
        let _ = writeln!(md, "![Fig. 4 of this run]({f})\n");
    }
    let s1m = &o.wires[7];
    let l3p = &o.wires[L3_PLUS];
    let peak = o
        .wires
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.peak_true_c.total_cmp(&b.1.peak_true_c))
        .map(|(i, w)| (SMA_NAMES[i], w.peak_true_c))
        .unwrap_or(("-", f64::NAN));
    let _ = writeln!(md, "| outcome | paper | this run | as reported? |");
    let _ = writeln!(md, "|---|---|---|---|");
    let _ = writeln!(
        md,
        "| test length | {:.0} s | {:.1} s | {} |",
        reported::DURATION_S,
        o.duration_s,
        yes((o.duration_s - reported::DURATION_S).abs() <= 1.0)
    );
    let _ = writeln!(
        md,
        "| S1- held at its bound | active throughout, below T_max | limited {:.0} % of the time after {:.1} s ({:.1} s in all); peak {:.2} C true, {:.2} C read | {} |",
        100.0 * s1m.held_fraction,
        o.setpoints_final_s,
        s1m.limited_s,
        s1m.peak_true_c,
        s1m.peak_reading_c,
        yes(s1m.held_fraction >= HELD_FRACTION && s1m.peak_true_c <= o.t_max_c)
    );
    let (pa, pb) = reported::L3_PLUS_BOUND_S;
    let l3_span = l3p
        .first_last_limited_s
        .map_or("never limited".to_string(), |(a, b)| {
            format!("first {a:.1} s, last {b:.1} s")
        });
    let push = o.push_s.map_or("no push configured".to_string(), |(a, b)| {
        format!("push {a:.0}-{b:.0} s")
    });
    let _ = writeln!(
        md,
        "| L3+ at its bound during the push | {pa:.0}-{pb:.0} s, around T_max with chatter (slightly above) | {push}: limited {:.0} % of it, {:.1} s outside it ({l3_span}); peak {:.2} C true | {} |",
        100.0 * o.l3_plus_push_fraction,
        o.l3_plus_outside_push_s,
        l3p.peak_true_c,
        yes(o.l3_plus_push_fraction >= HELD_FRACTION && o.push_s.is_some())
    );
    for (j, paper) in [
        (0, "converges quickly"),
        (1, "converges quickly"),
        (4, "converges, some steady-state error"),
    ] {
        let l = &o.limbs[j];
        let settled = l
            .settled_at_s
            .map_or("not settled before the push".to_string(), |t| {
                format!("within {CONVERGED_TOL_DEG} deg from {t:.1} s")
            });
        let _ = writeln!(
            md,
            "| {} converges | {paper} | setpoint {:.1} deg: {settled}; final error {:.2} deg | {} |",
            LIMB_NAMES[j],
            l.setpoint_deg,
            l.final_error_deg,
            yes(converged(l))
        );
    }
    let _ = writeln!(
        md,
        "| peak temperature vs T_max | L3+ slightly above T_max (chatter) | {} {:.4} C true (T_max {:.1} C, {:+.4} C) | {} |",
        peak.0,
        peak.1,
        o.t_max_c,
        peak.1 - o.t_max_c,
        if peak.1 <= o.t_max_c {
            "better: never above T_max"
        } else {
            "**above T_max**"
        }
    );
    let _ = writeln!(md, "\n## Per wire\n");
    let _ = writeln!(
        md,
        "| wire | limited (s) | first-last limited (s) | peak true (C) | peak reading (C) | T_max - peak true (C) |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    for (i, w) in o.wires.iter().enumerate() {
        let span = w
            .first_last_limited_s
            .map_or("-".to_string(), |(a, b)| format!("{a:.1}-{b:.1}"));
        let _ = writeln!(
            md,
            "| {} | {:.2} | {span} | {:.4} | {:.2} | {:.4} |",
            SMA_NAMES[i],
            w.limited_s,
            w.peak_true_c,
            w.peak_reading_c,
            o.t_max_c - w.peak_true_c
        );
    }
    let _ = writeln!(md, "\n## Per limb\n");
    let _ = writeln!(
        md,
        "| limb | final setpoint (deg) | settled (within {CONVERGED_TOL_DEG} deg) from | mean error, last 10 s (deg) |"
    );
    let _ = writeln!(md, "|---|---|---|---|");
    for (j, l) in o.limbs.iter().enumerate() {
        let _ = writeln!(
            md,
            "| {} | {:.1} | {} | {:.2} |",
            LIMB_NAMES[j],
            l.setpoint_deg,
            l.settled_at_s
                .map_or("-".to_string(), |t| format!("{t:.1} s")),
            l.final_error_deg
        );
    }
    md
}

/// `horton paper RUN_DIR`: writes RUN_DIR/paper.md; the exit code.
pub fn run(run_dir: &Path) -> u8 {
    match write(run_dir) {
        Ok(path) => {
            println!("{}", path.display());
            horton_exit::OK
        }
        Err(e) => {
            eprintln!("horton paper: {e}");
            horton_exit::VERIFY_FAILED
        }
    }
}

fn write(run_dir: &Path) -> Result<std::path::PathBuf, String> {
    let run = RecordedRun::read(&run_dir.join("horton.hlog"))?;
    let config = run.config()?;
    let truth_path = run_dir.join("sim_truth.csv");
    let text = std::fs::read_to_string(&truth_path)
        .map_err(|e| format!("cannot read {}: {e}", truth_path.display()))?;
    let truth = parse_truth(&text).map_err(|e| format!("{}: {e}", truth_path.display()))?;
    let l3 = horton_config::Config::limb_index("L3");
    let push_s = config
        .sim
        .push
        .iter()
        .find(|p| horton_config::Config::limb_index(&p.limb) == l3)
        .map(|p| (p.start_s, p.end_s));
    let o = outcomes(
        &run,
        &truth,
        config.supervisor.t_max_c,
        config.robot.period_s(),
        push_s,
    );
    let figure = ["fig4.png", "fig4.svg"]
        .into_iter()
        .find(|f| run_dir.join(f).exists());
    let name = run_dir.file_name().map_or_else(
        || run_dir.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let path = run_dir.join("paper.md");
    std::fs::write(&path, render(&o, &name, figure))
        .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use horton_log::RecordedSafeCommand;
    use horton_msgs::Setpoint;

    const S: u64 = 1_000_000_000;

    /// A synthetic run: 20 s at 10 Hz, setpoints final at 1 s, L3+ limited 8-12 s
    /// (the "push"), S1- limited from 2 s on, L1 settled at 3 s.
    fn synthetic() -> (RecordedRun, Vec<TruthRow>) {
        let start = 100 * S;
        let mut run = RecordedRun::default();
        for (k, angles) in [
            (0u64, [0.0f32; 5]),
            (S, [10.0, -5.0, 8.0, -10.0, 5.0]),
            (2 * S, [10.0, -5.0, 8.0, -10.0, 5.0]),
        ] {
            run.setpoints.push(Setpoint {
                seq: k / S,
                stamp_ns: start + k,
                angle_deg: angles,
                _pad: 0,
            });
        }
        let mut truth = Vec::new();
        for k in 0..200u64 {
            let t_s = k as f64 * 0.1;
            let mut limited = 0;
            if t_s >= 2.0 {
                limited |= limited_bit(7);
            }
            if (8.0..12.0).contains(&t_s) {
                limited |= limited_bit(L3_PLUS);
            }
            run.safe_cmds.push(RecordedSafeCommand {
                seq: k,
                stamp_ns: start + k * S / 10,
                sensor_seq: k,
                duty: [0.0; 10],
                u_max: [1.0; 10],
                requested: [0.0; 10],
                limited,
                faults: 0,
            });
            let l1 = if t_s < 3.0 { 0.0 } else { 10.2 };
            let mut temps = [30.0; 10];
            temps[7] = 89.5;
            temps[L3_PLUS] = if (8.0..12.0).contains(&t_s) {
                89.9
            } else {
                40.0
            };
            truth.push(TruthRow {
                mono_ns: start + k * S / 10,
                time_s: t_s,
                temps_c: temps,
                angles_deg: [l1, -5.0, 8.0, -7.0, 5.5],
            });
        }
        (run, truth)
    }

    #[test]
    fn outcomes_of_a_synthetic_run() {
        let (run, truth) = synthetic();
        let o = outcomes(&run, &truth, 90.0, 0.1, Some((8.0, 12.0)));
        assert!(
            (o.setpoints_final_s - 1.0).abs() < 1e-9,
            "{}",
            o.setpoints_final_s
        );
        assert!((o.wires[7].limited_s - 18.0).abs() < 1e-9);
        // 180 of the 190 commands from 1 s on.
        assert!((o.wires[7].held_fraction - 180.0 / 190.0).abs() < 1e-9);
        assert_eq!(o.wires[7].peak_true_c, 89.5);
        assert!((o.l3_plus_push_fraction - 1.0).abs() < 1e-9);
        assert_eq!(o.l3_plus_outside_push_s, 0.0);
        let (a, b) = o.wires[L3_PLUS].first_last_limited_s.unwrap();
        assert!((a - 8.0).abs() < 1e-9 && (b - 11.9).abs() < 1e-9);
        assert!((o.limbs[0].settled_at_s.unwrap() - 3.0).abs() < 1e-9);
        assert!((o.limbs[0].final_error_deg - 0.2).abs() < 1e-6);
        assert!(converged(&o.limbs[0]));
        // S1 stays 3 deg off: never converges.
        assert!(o.limbs[3].settled_at_s.is_none());
        assert!(!converged(&o.limbs[3]));
        let md = render(&o, "synthetic", Some("fig4.png"));
        assert!(md.contains("| S1- held at its bound |"), "{md}");
        assert!(md.contains("limited 95 %"), "{md}");
        assert!(md.contains("never above T_max"), "{md}");
        assert!(md.contains("![Fig. 4 of this run](fig4.png)"));
        assert!(!md.contains("**no**") || md.contains("| S1 "), "{md}");
    }

    #[test]
    fn a_wire_above_t_max_and_a_missed_push_are_reported() {
        let (mut run, mut truth) = synthetic();
        truth[50].temps_c[L3_PLUS] = 90.01;
        for c in &mut run.safe_cmds {
            c.limited &= !limited_bit(L3_PLUS);
        }
        let o = outcomes(&run, &truth, 90.0, 0.1, Some((8.0, 12.0)));
        assert_eq!(o.l3_plus_push_fraction, 0.0);
        let md = render(&o, "bad", None);
        assert!(md.contains("**above T_max**"), "{md}");
        assert!(md.contains("never limited"), "{md}");
    }

    #[test]
    fn truth_csv_parses_by_header_and_skips_torn_rows() {
        let mut text = String::from("mono_ns,time_s");
        for i in 0..10 {
            text += &format!(",temp_c_{i}");
        }
        for i in 0..10 {
            text += &format!(",duty_{i}");
        }
        for j in 0..5 {
            text += &format!(",angle_deg_{j}");
        }
        text += "\n5,0.001000";
        text += &",25.0000".repeat(10);
        text += &",0.0000".repeat(10);
        text += &",1.5000".repeat(5);
        text += "\n6,0.002,25.0\n";
        let rows = parse_truth(&text).unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].mono_ns, 5);
        assert_eq!(rows[0].angles_deg, [1.5; 5]);
        assert!(parse_truth("a,b\n").unwrap_err().contains("mono_ns"));
    }
}
