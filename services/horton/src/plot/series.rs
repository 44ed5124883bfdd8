//! What Fig. 4 shows, taken from a recording (pure): per limb the angle and
//! its setpoint, per wire the reading, the intervals its bound was active,
//! the duty requested and the duty applied, on the run's timeline in seconds.

use crate::recorded_run::RecordedRun;
use horton_msgs::{LIMB_COUNT, SMA_COUNT, limited_bit};

/// Points `(t_s, value)`.
pub type Series = Vec<(f64, f64)>;

/// The figure's data.
#[derive(Debug, Clone, Default)]
pub struct Figure {
    pub angle_deg: [Series; LIMB_COUNT],
    pub setpoint_deg: [Series; LIMB_COUNT],
    pub temperature_c: [Series; SMA_COUNT],
    /// `[start_s, end_s]` per wire where its bound cut the request (`safe_cmd.limited`).
    pub limited_s: [Vec<(f64, f64)>; SMA_COUNT],
    pub requested_pct: [Series; SMA_COUNT],
    pub applied_pct: [Series; SMA_COUNT],
    pub t_max_c: f64,
    pub end_s: f64,
}

/// Limited samples less than this apart are one interval (the bound
/// chatters on and off around T_max; a shaded band per 10-ms sample would
/// be unreadable).
pub const MERGE_GAP_S: f64 = 0.05;

/// Keeps at most about `2 * buckets` points: each bucket's lowest and
/// highest, in time order, so peaks survive the thinning.
pub fn thin(series: &[(f64, f64)], buckets: usize) -> Series {
    if series.len() <= 2 * buckets || buckets == 0 {
        return series.to_vec();
    }
    let per = series.len().div_ceil(buckets);
    let mut out = Vec::with_capacity(2 * buckets + 2);
    for chunk in series.chunks(per) {
        let lo = chunk
            .iter()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("chunks are not empty");
        let hi = chunk
            .iter()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .expect("chunks are not empty");
        if lo.0 <= hi.0 {
            out.extend([*lo, *hi]);
        } else {
            out.extend([*hi, *lo]);
        }
    }
    out.dedup();
    out
}

/// Runs of `on` samples, each from its first to its last time (plus one
/// period), merged across gaps shorter than [`MERGE_GAP_S`].
pub fn intervals(times_s: &[f64], on: &[bool], period_s: f64) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::new();
    for (&t, &flag) in times_s.iter().zip(on) {
        if !flag {
            continue;
        }
        match out.last_mut() {
            Some((_, end)) if t - *end <= MERGE_GAP_S => *end = t + period_s,
            _ => out.push((t, t + period_s)),
        }
    }
    out
}

fn push_finite(series: &mut Series, t: f64, v: f32) {
    if v.is_finite() {
        series.push((t, f64::from(v)));
    }
}

/// The figure of a run, time 0 at `start_ns`; samples before it (a lockstep
/// run's pre-run setpoints) are left out.
pub fn figure(run: &RecordedRun, t_max_c: f64, period_s: f64, start_ns: u64) -> Figure {
    let t = |ns: u64| (ns as f64 - start_ns as f64) / 1e9;
    let mut fig = Figure {
        t_max_c,
        ..Figure::default()
    };
    for s in run.sensors.iter().filter(|s| s.stamp_ns >= start_ns) {
        let ts = t(s.stamp_ns);
        for j in 0..LIMB_COUNT {
            if s.angle_valid(j) {
                push_finite(&mut fig.angle_deg[j], ts, s.angle_deg[j]);
            }
        }
        for i in 0..SMA_COUNT {
            if s.temperature_valid(i) {
                push_finite(&mut fig.temperature_c[i], ts, s.temperature_c[i]);
            }
        }
        fig.end_s = fig.end_s.max(ts);
    }
    for s in run.setpoints.iter().filter(|s| s.stamp_ns >= start_ns) {
        for j in 0..LIMB_COUNT {
            push_finite(&mut fig.setpoint_deg[j], t(s.stamp_ns), s.angle_deg[j]);
        }
    }
    let safe_cmds: Vec<_> = run
        .safe_cmds
        .iter()
        .filter(|c| c.stamp_ns >= start_ns)
        .collect();
    let times: Vec<f64> = safe_cmds.iter().map(|c| t(c.stamp_ns)).collect();
    for i in 0..SMA_COUNT {
        let on: Vec<bool> = safe_cmds
            .iter()
            .map(|c| c.limited & limited_bit(i) != 0)
            .collect();
        fig.limited_s[i] = intervals(&times, &on, period_s);
    }
    for (c, &ts) in safe_cmds.iter().zip(&times) {
        for i in 0..SMA_COUNT {
            push_finite(&mut fig.requested_pct[i], ts, 100.0 * c.requested[i]);
            push_finite(&mut fig.applied_pct[i], ts, 100.0 * c.duty[i]);
        }
        fig.end_s = fig.end_s.max(ts);
    }
    fig
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thinning_keeps_the_extremes_in_time_order() {
        let series: Series = (0..1000)
            .map(|k| (k as f64, if k == 537 { 99.0 } else { (k % 7) as f64 }))
            .collect();
        let thin = thin(&series, 50);
        assert!(thin.len() <= 100);
        assert!(thin.contains(&(537.0, 99.0)), "the peak survives");
        assert!(thin.windows(2).all(|w| w[0].0 < w[1].0), "in time order");
        assert_eq!(super::thin(&series[..10], 50), series[..10].to_vec());
    }

    #[test]
    fn limited_runs_become_intervals_and_short_gaps_merge() {
        let times: Vec<f64> = (0..20).map(|k| k as f64 * 0.01).collect();
        let mut on = vec![false; 20];
        for k in [2, 3, 4, 7, 15] {
            on[k] = true;
        }
        let got = intervals(&times, &on, 0.01);
        // 2..4 and 7 are 0.02 s apart (merged); 15 is 0.10 s after 7.
        assert_eq!(got.len(), 2);
        assert!((got[0].0 - 0.02).abs() < 1e-12 && (got[0].1 - 0.08).abs() < 1e-12);
        assert!((got[1].0 - 0.15).abs() < 1e-12 && (got[1].1 - 0.16).abs() < 1e-12);
        assert!(intervals(&times, &[false; 20], 0.01).is_empty());
    }

    #[test]
    fn samples_before_time_zero_are_left_out() {
        use horton_msgs::Setpoint;
        let start_ns = 10_000_000_000_000;
        let setpoint = |stamp_ns| Setpoint {
            seq: 0,
            stamp_ns,
            angle_deg: [1.0; LIMB_COUNT],
            _pad: 0,
        };
        // A lockstep run's pre-run setpoints, ~900 s before the epoch.
        let run = RecordedRun {
            setpoints: vec![
                setpoint(start_ns - 900_000_000_000),
                setpoint(start_ns + 20_000_000),
            ],
            ..RecordedRun::default()
        };
        let fig = figure(&run, 90.0, 0.01, start_ns);
        for (j, series) in fig.setpoint_deg.iter().enumerate() {
            assert_eq!(series.len(), 1, "limb {j}: {series:?}");
            assert!((series[0].0 - 0.02).abs() < 1e-9, "limb {j}: {series:?}");
        }
    }
}
