//! Least-squares calibration of one wire's `a1, a2, a3` from a logged
//! sequence of temperatures and held duties (docs/ARCHITECTURE.md section 4).

use core::fmt;

use nalgebra::{DMatrix, DVector};

use crate::model::ThermalModel;

/// The fewest usable windows a fit accepts: three unknowns need many more
/// than three equations for the noise to average out.
pub const MIN_WINDOWS: usize = 10;

/// Above this condition number (of the column-scaled regressor matrix) the
/// data cannot separate the three parameters.
pub const MAX_CONDITION_NUMBER: f64 = 1e8;

/// Why a sequence could not be fitted.
#[derive(Debug, Clone, PartialEq)]
pub enum FitError {
    LengthMismatch {
        temps: usize,
        duties: usize,
    },
    NonFinite {
        series: &'static str,
        index: usize,
    },
    BadStep {
        dt_s: f64,
        fit_step: usize,
    },
    TooFewSamples {
        samples: usize,
        windows: usize,
        fit_step: usize,
    },
    /// Every usable window has the same duty: `a2` cannot be told from `a3`.
    ConstantInput {
        duty: f64,
    },
    /// The regressors are (nearly) collinear, e.g. a temperature that never moves.
    IllConditioned {
        condition_number: f64,
    },
    /// The fitted `a1` at the long step is not in (0, 1]: the data does not
    /// look like a first-order thermal response at that step.
    NotFirstOrder {
        a1: f64,
        step_s: f64,
    },
}

impl fmt::Display for FitError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            FitError::LengthMismatch { temps, duties } => write!(
                f,
                "mismatched lengths: {temps} temperatures but {duties} duties"
            ),
            FitError::NonFinite { series, index } => {
                write!(f, "non-finite value in {series} at sample {index}")
            }
            FitError::BadStep { dt_s, fit_step } => write!(
                f,
                "bad step: dt_s = {dt_s} must be finite and > 0, fit_step = {fit_step} must be >= 1"
            ),
            FitError::TooFewSamples {
                samples,
                windows,
                fit_step,
            } => write!(
                f,
                "too few samples: {samples} samples give {windows} windows of {fit_step} steps \
                 with a held duty, need at least {MIN_WINDOWS}"
            ),
            FitError::ConstantInput { duty } => write!(
                f,
                "constant input: every window has duty {duty}, so a2 cannot be identified; \
                 log a sequence with several duty levels"
            ),
            FitError::IllConditioned { condition_number } => write!(
                f,
                "rank-deficient data (condition number {condition_number:.3e} > \
                 {MAX_CONDITION_NUMBER:.0e}): the temperature and duty do not vary independently enough"
            ),
            FitError::NotFirstOrder { a1, step_s } => write!(
                f,
                "fitted a1 = {a1} at step {step_s} s is not in (0, 1]: not a first-order thermal response"
            ),
        }
    }
}

impl std::error::Error for FitError {}

/// Fits `T(k+s) = a1s T(k) + a2s u + a3s` by least squares (SVD) over every
/// window of `s = fit_step` steps during which the duty is held constant
/// (`duties[k] == ... == duties[k+s-1] == u`; with a held input the s-step
/// model is exact, whereas averaging a varying duty would not be), then
/// converts the result back to the step `dt_s` by exact rediscretization.
///
/// `duties[k]` is the duty applied from sample k to sample k+1; the last
/// duty is unused.
///
/// Why a long step: the measured `T(k)` is a regressor, and its noise
/// (variance `sigma^2`) attenuates the fitted `a1s` by roughly
/// `sigma^2 / var(T)` (errors-in-variables). That absolute error does not
/// depend on `s`, but the signal it corrupts does: `1 - a1s ~ s dt / tau`
/// grows with the step. At `s = 1` (`1 - a1 ~ 0.003` for tau 3 s at 10 ms) a
/// small bias in `a1` is a large error in tau, always toward a shorter time
/// constant (the unsafe direction: the wire looks quicker to cool); at
/// `s dt = 0.5 s` (`1 - a1s ~ 0.15`) the same bias is ~50 times smaller
/// relative to the signal.
pub fn fit(
    temps_c: &[f64],
    duties: &[f64],
    dt_s: f64,
    fit_step: usize,
) -> Result<ThermalModel, FitError> {
    if temps_c.len() != duties.len() {
        return Err(FitError::LengthMismatch {
            temps: temps_c.len(),
            duties: duties.len(),
        });
    }
    if !(dt_s.is_finite() && dt_s > 0.0) || fit_step == 0 {
        return Err(FitError::BadStep { dt_s, fit_step });
    }
    for (series, data) in [("temps_c", temps_c), ("duties", duties)] {
        if let Some(index) = data.iter().position(|v| !v.is_finite()) {
            return Err(FitError::NonFinite { series, index });
        }
    }

    let windows = held_windows(duties, fit_step, temps_c.len());
    if windows.len() < MIN_WINDOWS {
        return Err(FitError::TooFewSamples {
            samples: temps_c.len(),
            windows: windows.len(),
            fit_step,
        });
    }
    let first_duty = duties[windows[0]];
    if windows.iter().all(|&k| duties[k] == first_duty) {
        return Err(FitError::ConstantInput { duty: first_duty });
    }

    let rows = windows.len();
    let mut a = DMatrix::from_fn(rows, 3, |r, c| match c {
        0 => temps_c[windows[r]],
        1 => duties[windows[r]],
        _ => 1.0,
    });
    let b = DVector::from_iterator(rows, windows.iter().map(|&k| temps_c[k + fit_step]));
    // Scale the columns to unit norm so the condition number measures
    // collinearity, not units.
    let scale: Vec<f64> = (0..3).map(|c| a.column(c).norm()).collect();
    if scale.contains(&0.0) {
        return Err(FitError::IllConditioned {
            condition_number: f64::INFINITY,
        });
    }
    for (c, s) in scale.iter().enumerate() {
        a.column_mut(c).unscale_mut(*s);
    }
    let svd = a.svd(true, true);
    let sv = &svd.singular_values;
    let condition_number = sv.max() / sv.min();
    if condition_number.is_nan() || condition_number > MAX_CONDITION_NUMBER {
        return Err(FitError::IllConditioned { condition_number });
    }
    let x = svd
        .solve(&b, 0.0)
        .map_err(|_| FitError::IllConditioned { condition_number })?;

    let step_s = dt_s * fit_step as f64;
    let at_step = ThermalModel {
        a1: x[0] / scale[0],
        a2: x[1] / scale[1],
        a3: x[2] / scale[2],
        dt_s: step_s,
    };
    if fit_step == 1 {
        return Ok(ThermalModel { dt_s, ..at_step });
    }
    if !(at_step.a1 > 0.0 && at_step.a1 <= 1.0) {
        return Err(FitError::NotFirstOrder {
            a1: at_step.a1,
            step_s,
        });
    }
    Ok(at_step.rediscretize(dt_s))
}

/// The start indices k of the windows `k..k+s` with one held duty whose end
/// sample `k+s` exists.
fn held_windows(duties: &[f64], s: usize, samples: usize) -> Vec<usize> {
    // run_end[k]: the first index after k whose duty differs from duties[k].
    let mut run_end = vec![0; duties.len()];
    for k in (0..duties.len()).rev() {
        run_end[k] = if k + 1 < duties.len() && duties[k + 1] == duties[k] {
            run_end[k + 1]
        } else {
            k + 1
        };
    }
    (0..samples.saturating_sub(s))
        .filter(|&k| run_end[k] >= k + s)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const DT_S: f64 = 0.01;
    const NOISE_C: f64 = 0.25;

    /// A standard normal sample (Box-Muller).
    fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
        let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]: ln stays finite
        let u2: f64 = rng.random();
        (-2.0 * u1.ln()).sqrt() * (2.0 * core::f64::consts::PI * u2).cos()
    }

    /// `samples` steps of `truth` under a random piecewise-constant duty
    /// (segments of 1-4 s), measured with Gaussian noise of `noise_c`.
    fn synthetic(
        truth: &ThermalModel,
        samples: usize,
        noise_c: f64,
        seed: u64,
    ) -> (Vec<f64>, Vec<f64>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut duties = Vec::with_capacity(samples);
        while duties.len() < samples {
            let level: f64 = rng.random();
            let len = rng.random_range(100..400);
            duties.extend(std::iter::repeat_n(level, len));
        }
        duties.truncate(samples);
        let mut t = truth.ambient_c().unwrap();
        let mut temps = Vec::with_capacity(samples);
        for &u in &duties {
            temps.push(t + noise_c * gaussian(&mut rng));
            t = truth.step(t, u);
        }
        (temps, duties)
    }

    fn truth() -> ThermalModel {
        ThermalModel::from_physical(3.0, 25.0, 150.0, DT_S)
    }

    #[test]
    fn noiseless_data_is_fitted_exactly_at_any_step() {
        let (temps, duties) = synthetic(&truth(), 5_000, 0.0, 1);
        for s in [1, 7, 50] {
            let m = fit(&temps, &duties, DT_S, s).unwrap();
            assert!((m.a1 - truth().a1).abs() < 1e-10, "s {s}: {m:?}");
            assert!((m.a2 - truth().a2).abs() < 1e-8, "s {s}: {m:?}");
            assert!((m.a3 - truth().a3).abs() < 1e-8, "s {s}: {m:?}");
            assert_eq!(m.dt_s, DT_S);
        }
    }

    /// Tolerances: time constant within 5 %, both equilibria within 2 C.
    /// The long-step fit (0.5 s) meets them under 0.25 C noise; the one-step
    /// fit is biased toward a shorter time constant and is measurably worse.
    #[test]
    fn long_step_fit_recovers_the_model_under_noise() {
        let truth = truth();
        let (temps, duties) = synthetic(&truth, 60_000, NOISE_C, 2024);
        let long = fit(&temps, &duties, DT_S, 50).unwrap();
        let short = fit(&temps, &duties, DT_S, 1).unwrap();
        let tau_long = long.time_constant_s().unwrap();
        let tau_short = short.time_constant_s().unwrap();
        eprintln!(
            "tau long {tau_long:.3} s, short {tau_short:.3} s; ambient {:.2} C, full {:.2} C",
            long.ambient_c().unwrap(),
            long.full_duty_c().unwrap()
        );
        assert!((tau_long - 3.0).abs() <= 0.05 * 3.0, "tau {tau_long}");
        assert!((long.ambient_c().unwrap() - 25.0).abs() <= 2.0, "{long:?}");
        assert!(
            (long.full_duty_c().unwrap() - 150.0).abs() <= 2.0,
            "{long:?}"
        );
        // The one-step fit is worse on tau, and too short.
        assert!((tau_short - 3.0).abs() > (tau_long - 3.0).abs());
        assert!(tau_short < tau_long);
        let amb_err = |m: &ThermalModel| (m.ambient_c().unwrap() - 25.0).abs();
        assert!(amb_err(&short) > amb_err(&long));
    }

    #[test]
    fn constant_input_is_refused_by_name() {
        let (temps, _) = synthetic(&truth(), 2_000, NOISE_C, 3);
        let duties = vec![0.4; temps.len()];
        let err = fit(&temps, &duties, DT_S, 10).unwrap_err();
        assert_eq!(err, FitError::ConstantInput { duty: 0.4 });
        assert!(err.to_string().contains("constant input"), "{err}");
        assert!(err.to_string().contains("a2"), "{err}");
    }

    #[test]
    fn nearly_constant_input_is_rank_deficient() {
        let temps: Vec<f64> = (0..500).map(|k| 25.0 + (k as f64 * 0.01).sin()).collect();
        let duties: Vec<f64> = (0..500).map(|k| 0.5 + 1e-13 * (k % 2) as f64).collect();
        let err = fit(&temps, &duties, DT_S, 1).unwrap_err();
        assert!(matches!(err, FitError::IllConditioned { .. }), "{err:?}");
        assert!(err.to_string().contains("condition number"), "{err}");
    }

    #[test]
    fn bad_inputs_are_named() {
        let err = fit(&[1.0, 2.0], &[0.0], DT_S, 1).unwrap_err();
        assert_eq!(
            err,
            FitError::LengthMismatch {
                temps: 2,
                duties: 1
            }
        );
        assert!(err.to_string().contains("mismatched lengths"));

        let mut temps = vec![25.0; 100];
        temps[17] = f64::NAN;
        let err = fit(&temps, &[0.5; 100], DT_S, 1).unwrap_err();
        assert_eq!(
            err,
            FitError::NonFinite {
                series: "temps_c",
                index: 17
            }
        );
        assert!(err.to_string().contains("temps_c at sample 17"), "{err}");

        let (temps, duties) = synthetic(&truth(), 2_000, NOISE_C, 4);
        let err = fit(&temps[..8], &duties[..8], DT_S, 1).unwrap_err();
        assert!(
            matches!(err, FitError::TooFewSamples { windows: 7, .. }),
            "{err:?}"
        );
        assert!(err.to_string().contains("too few samples"), "{err}");
        // Duty segments of 1-4 s hold no window of 5 s.
        let err = fit(&temps, &duties, DT_S, 500).unwrap_err();
        assert!(
            matches!(err, FitError::TooFewSamples { windows: 0, .. }),
            "{err:?}"
        );

        assert!(matches!(
            fit(&temps, &duties, 0.0, 1),
            Err(FitError::BadStep { .. })
        ));
        assert!(matches!(
            fit(&temps, &duties, DT_S, 0),
            Err(FitError::BadStep { .. })
        ));
    }

    #[test]
    fn windows_need_a_held_duty() {
        let duties = [0.1, 0.1, 0.1, 0.2, 0.2, 0.3, 0.3, 0.3, 0.3];
        assert_eq!(held_windows(&duties, 2, duties.len()), vec![0, 1, 3, 5, 6]);
        assert_eq!(
            held_windows(&duties, 1, duties.len()),
            (0..8).collect::<Vec<_>>()
        );
    }
}
