//! One wire's fit from what the robot really did: its readings and the
//! duties the supervisor applied, one entry per sensor sample.
//!
//! The windowed least squares of `crates/horton-safety/src/fit.rs`
//! (`T(k+s) = A T(k) + B u + C` over windows of `s` samples with one held
//! duty, then rediscretized to the robot's period), with what a live
//! recording needs on top:
//! - a window must lie in one held run of *applied* duties with no sample
//!   missing (a lost frame or a missing command leaves the duty the robot
//!   held unknown), and start `settle_s` after the run began, so that the
//!   thermocouple's lag transient after a duty change has died out (past
//!   it, a lagged reading follows the wire's own exponential, with the
//!   wire's time constant and equilibrium: the lag biases nothing);
//! - the command computed from sample k reaches the robot during the period
//!   after it, so the duty over `[t_k, t_k+1]` is partly the command of
//!   k - 1: the run must include sample k - 1 (the settle time does);
//! - a confidence for each physical parameter (heating rate, time constant,
//!   ambient) from the residuals, and how much each moves when any one run
//!   is left out (the data's own test of the first-order model).

use horton_safety::ThermalModel;
use nalgebra::{Matrix3, Vector3};

/// One wire's recording, one entry per sensor sample, in order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WireSeries {
    /// The robot's time of each sample (s): gaps show lost samples.
    pub t_s: Vec<f64>,
    /// The wire's reading (C); NaN when invalid.
    pub reading_c: Vec<f64>,
    /// The duty the supervisor applied in answer to the sample; NaN when
    /// none is known.
    pub duty: Vec<f64>,
}

impl WireSeries {
    pub fn push(&mut self, t_s: f64, reading_c: f64, duty: f64) {
        self.t_s.push(t_s);
        self.reading_c.push(reading_c);
        self.duty.push(duty);
    }

    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }
}

/// How the fit reads a series.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// The robot's sample period (s): the model is returned at it.
    pub period_s: f64,
    /// Window length in samples (`fit_step * period_s` = the fit's step).
    pub fit_step: usize,
    /// Windows start at least this long after their duty run began (s).
    pub settle_s: f64,
}

impl FitOptions {
    /// 0.5 s windows (see `crates/horton-safety/src/fit.rs` on why long
    /// steps), windows starting ten of the declared sensor lags (at least
    /// three periods) after a duty change: the lag transient is then below
    /// e^-10 of its start.
    pub fn for_robot(period_s: f64, sensor_lag_s: f64) -> Self {
        Self {
            period_s,
            fit_step: ((0.5 / period_s).round() as usize).max(1),
            settle_s: (10.0 * sensor_lag_s).max(3.0 * period_s),
        }
    }
}

/// How far apart (in window lengths) residuals are still taken as correlated.
pub const HAC_BANDWIDTH_STEPS: usize = 4;

/// The fewest windows a fit accepts.
pub const MIN_WINDOWS: usize = 50;

/// The fitted parameters read in continuous time (docs/ARCHITECTURE.md section 4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Physical {
    /// Heating rate at full duty, C/s (`b`).
    pub heat_rate_c_per_s: f64,
    pub tau_s: f64,
    pub ambient_c: f64,
}

impl Physical {
    /// The continuous reading of a model with `0 < a1 < 1`.
    pub fn of(model: &ThermalModel) -> Option<Physical> {
        let tau_s = model.time_constant_s()?;
        let ambient_c = model.ambient_c()?;
        Some(Physical {
            heat_rate_c_per_s: model.a2 / ((1.0 - model.a1) * tau_s),
            tau_s,
            ambient_c,
        })
    }
}

/// One wire's fit.
#[derive(Debug, Clone, PartialEq)]
pub struct WireFit {
    /// At the robot's period.
    pub model: ThermalModel,
    pub physical: Physical,
    /// Windows used, and held duty runs they came from.
    pub windows: usize,
    pub runs: usize,
    /// RMS of the window residuals `T(k+s) - prediction`, C.
    pub residual_rms_c: f64,
    /// One standard deviation of each parameter from the residuals, with
    /// a covariance that allows for residuals correlated over time
    /// (Newey-West, Bartlett weights out to [`HAC_BANDWIDTH_STEPS`] window
    /// lengths: windows `s` apart share a sample, and a quantised reading's
    /// error drifts slowly): relative for the rate and tau, C for the ambient.
    pub sigma_rate_rel: f64,
    pub sigma_tau_rel: f64,
    pub sigma_ambient_c: f64,
    /// The largest change of each parameter when any one run is left out
    /// (same units as the sigmas); 0 when no run could be left out.
    pub leave_one_out_rate_rel: f64,
    pub leave_one_out_tau_rel: f64,
    pub leave_one_out_ambient_c: f64,
}

/// Why a wire could not be fitted, in words for the operator.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("bad options: period_s {period_s}, fit_step {fit_step}, settle_s {settle_s}")]
    BadOptions {
        period_s: f64,
        fit_step: usize,
        settle_s: f64,
    },
    #[error("series lengths differ: {t} times, {readings} readings, {duties} duties")]
    LengthMismatch {
        t: usize,
        readings: usize,
        duties: usize,
    },
    #[error(
        "too few usable windows: {windows} of {fit_step} samples with a held applied duty \
         (need {MIN_WINDOWS}); was the wire zeroed by the supervisor, or the excitation too short?"
    )]
    TooFewWindows { windows: usize, fit_step: usize },
    #[error(
        "every usable window has applied duty {duty}: the heating rate cannot be told from \
         the ambient (did the supervisor zero the wire?)"
    )]
    ConstantInput { duty: f64 },
    #[error("the data is rank-deficient (the temperature and duty do not vary independently)")]
    Singular,
    #[error("fitted A = {a} over {step_s} s is not in (0, 1): not a first-order thermal response")]
    NotFirstOrder { a: f64, step_s: f64 },
    #[error("fitted heating rate {rate} C/s is not positive: more duty must heat more")]
    NotHeating { rate: f64 },
}

/// A usable window: its start index and the run it lies in.
#[derive(Debug, Clone, Copy)]
struct Window {
    k: usize,
    run: usize,
}

fn windows(series: &WireSeries, o: &FitOptions) -> Vec<Window> {
    let n = series.len();
    let s = o.fit_step;
    let gap = |j: usize| {
        let dt = series.t_s[j] - series.t_s[j - 1];
        !(dt > 0.5 * o.period_s && dt < 1.5 * o.period_s)
    };
    // run[j]: the held run sample j's duty belongs to; run_start[r]: its first sample.
    let mut run = Vec::with_capacity(n);
    let mut run_start = Vec::new();
    for (j, duty) in series.duty.iter().enumerate() {
        let same = j > 0 && duty.is_finite() && *duty == series.duty[j - 1] && !gap(j);
        if j == 0 || !same {
            run_start.push(j);
        }
        run.push(run_start.len() - 1);
    }
    (1..n.saturating_sub(s))
        .filter(|&k| {
            let r = run[k];
            series.duty[k].is_finite()
                && run[k - 1] == r
                && run[k + s - 1] == r
                && !gap(k + s)
                && series.t_s[k] - series.t_s[run_start[r]] >= o.settle_s
                && series.reading_c[k].is_finite()
                && series.reading_c[k + s].is_finite()
        })
        .map(|k| Window { k, run: run[k] })
        .collect()
}

/// The least-squares solution over `ws` and its residuals' sum of squares.
fn solve(
    series: &WireSeries,
    ws: &[&Window],
    s: usize,
) -> Option<(Vector3<f64>, Matrix3<f64>, f64)> {
    let mut xtx = Matrix3::zeros();
    let mut xty = Vector3::zeros();
    for w in ws {
        let x = Vector3::new(series.reading_c[w.k], series.duty[w.k], 1.0);
        xtx += x * x.transpose();
        xty += x * series.reading_c[w.k + s];
    }
    // Scale to unit diagonal so the inverse is well conditioned whatever the units.
    let d = Vector3::from_fn(|i, _| 1.0 / xtx[(i, i)].sqrt());
    let scaled = Matrix3::from_fn(|i, j| xtx[(i, j)] * d[i] * d[j]);
    let svd = scaled.svd(false, false);
    let (max, min) = (svd.singular_values.max(), svd.singular_values.min());
    if !(min > 0.0 && max / min < 1e12) {
        return None;
    }
    let inv_scaled = scaled.try_inverse()?;
    let inv = Matrix3::from_fn(|i, j| inv_scaled[(i, j)] * d[i] * d[j]);
    let theta = inv * xty;
    let rss = ws
        .iter()
        .map(|w| {
            let x = Vector3::new(series.reading_c[w.k], series.duty[w.k], 1.0);
            let e = series.reading_c[w.k + s] - theta.dot(&x);
            e * e
        })
        .sum();
    Some((theta, inv, rss))
}

/// The parameters' covariance, robust to residuals correlated over up to
/// `HAC_BANDWIDTH_STEPS * s` samples: `inv S inv` with
/// `S = sum_ij w(|k_i - k_j|) g_i g_j^T`, `g = x e`, Bartlett weights.
fn hac_covariance(
    series: &WireSeries,
    ws: &[Window],
    s: usize,
    theta: &Vector3<f64>,
    inv: &Matrix3<f64>,
) -> Matrix3<f64> {
    let bandwidth = (HAC_BANDWIDTH_STEPS * s) as f64;
    let g: Vec<Vector3<f64>> = ws
        .iter()
        .map(|w| {
            let x = Vector3::new(series.reading_c[w.k], series.duty[w.k], 1.0);
            x * (series.reading_c[w.k + s] - theta.dot(&x))
        })
        .collect();
    let mut meat = Matrix3::zeros();
    for i in 0..ws.len() {
        meat += g[i] * g[i].transpose();
        // Windows are in index order: stop at the bandwidth.
        for j in i + 1..ws.len() {
            let lag = (ws[j].k - ws[i].k) as f64;
            if lag > bandwidth {
                break;
            }
            let w = 1.0 - lag / (bandwidth + 1.0);
            meat += (g[i] * g[j].transpose() + g[j] * g[i].transpose()) * w;
        }
    }
    let n = ws.len() as f64;
    inv * meat * inv * (n / (n - 3.0))
}

/// (rate, tau, ambient) of `(A, B, C)` over `h_s`, and their gradients.
fn physical_of(theta: &Vector3<f64>, h_s: f64) -> (Vector3<f64>, [Vector3<f64>; 3]) {
    let (a, b, c) = (theta[0], theta[1], theta[2]);
    let ln_a = a.ln();
    let one_minus = 1.0 - a;
    let tau = -h_s / ln_a;
    let ambient = c / one_minus;
    let rate = -b * ln_a / (one_minus * h_s);
    let d_rate = Vector3::new(
        -b / h_s * ((one_minus / a) + ln_a) / (one_minus * one_minus),
        -ln_a / (one_minus * h_s),
        0.0,
    );
    let d_tau = Vector3::new(h_s / (a * ln_a * ln_a), 0.0, 0.0);
    let d_ambient = Vector3::new(c / (one_minus * one_minus), 0.0, 1.0 / one_minus);
    (Vector3::new(rate, tau, ambient), [d_rate, d_tau, d_ambient])
}

/// Fits one wire. See the module comment.
pub fn fit_wire(series: &WireSeries, o: &FitOptions) -> Result<WireFit, FitError> {
    if !(o.period_s.is_finite() && o.period_s > 0.0 && o.fit_step >= 1 && o.settle_s >= 0.0) {
        return Err(FitError::BadOptions {
            period_s: o.period_s,
            fit_step: o.fit_step,
            settle_s: o.settle_s,
        });
    }
    let n = series.len();
    if series.reading_c.len() != n || series.duty.len() != n {
        return Err(FitError::LengthMismatch {
            t: n,
            readings: series.reading_c.len(),
            duties: series.duty.len(),
        });
    }
    let s = o.fit_step;
    let ws = windows(series, o);
    if ws.len() < MIN_WINDOWS {
        return Err(FitError::TooFewWindows {
            windows: ws.len(),
            fit_step: s,
        });
    }
    let first = series.duty[ws[0].k];
    if ws.iter().all(|w| series.duty[w.k] == first) {
        return Err(FitError::ConstantInput { duty: first });
    }
    let all: Vec<&Window> = ws.iter().collect();
    let (theta, inv, rss) = solve(series, &all, s).ok_or(FitError::Singular)?;
    let h_s = o.period_s * s as f64;
    if !(theta[0] > 0.0 && theta[0] < 1.0) {
        return Err(FitError::NotFirstOrder {
            a: theta[0],
            step_s: h_s,
        });
    }
    let (p, grads) = physical_of(&theta, h_s);
    if p[0].is_nan() || p[0] <= 0.0 {
        return Err(FitError::NotHeating { rate: p[0] });
    }
    let cov = hac_covariance(series, &ws, s, &theta, &inv);
    let sd = |g: &Vector3<f64>| (g.transpose() * cov * g)[(0, 0)].max(0.0).sqrt();

    // Leave each run out in turn (where the rest still fits).
    let runs: std::collections::BTreeSet<usize> = ws.iter().map(|w| w.run).collect();
    let mut shift = Vector3::<f64>::zeros();
    for r in &runs {
        let rest: Vec<&Window> = ws.iter().filter(|w| w.run != *r).collect();
        if rest.len() < MIN_WINDOWS || rest.iter().all(|w| series.duty[w.k] == first) {
            continue;
        }
        let Some((t, _, _)) = solve(series, &rest, s) else {
            continue;
        };
        if !(t[0] > 0.0 && t[0] < 1.0) {
            continue;
        }
        let (q, _) = physical_of(&t, h_s);
        for i in 0..3 {
            shift[i] = shift[i].max((q[i] - p[i]).abs());
        }
    }

    let at_step = ThermalModel {
        a1: theta[0],
        a2: theta[1],
        a3: theta[2],
        dt_s: h_s,
    };
    let model = at_step.rediscretize(o.period_s);
    Ok(WireFit {
        model,
        physical: Physical {
            heat_rate_c_per_s: p[0],
            tau_s: p[1],
            ambient_c: p[2],
        },
        windows: ws.len(),
        runs: runs.len(),
        residual_rms_c: (rss / ws.len() as f64).sqrt(),
        sigma_rate_rel: sd(&grads[0]) / p[0],
        sigma_tau_rel: sd(&grads[1]) / p[1],
        sigma_ambient_c: sd(&grads[2]),
        leave_one_out_rate_rel: shift[0] / p[0],
        leave_one_out_tau_rel: shift[1] / p[1],
        leave_one_out_ambient_c: shift[2],
    })
}
