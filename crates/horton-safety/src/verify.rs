//! `verify`: the conditions under which `T <= T_max` is invariant under the
//! gate (docs/ARCHITECTURE.md section 4), checked per wire on the model rediscretized to
//! the bound's horizon, plus the S_invariance check on the stacked
//! temperature-error map.

use core::fmt;

use horton_msgs::{SMA_COUNT, SMA_NAMES};
use nalgebra::{DMatrix, Schur};

use crate::bound::SupervisorLimits;
use crate::model::ThermalModel;
use crate::uncertainty::WireBox;

/// The outcome of one check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Check {
    Pass,
    Fail,
    /// The check has no meaning here (the equilibria when condition 2 fails).
    NotApplicable,
}

impl Check {
    fn from_bool(ok: bool) -> Check {
        if ok { Check::Pass } else { Check::Fail }
    }
    pub fn is_fail(self) -> bool {
        self == Check::Fail
    }
    /// "pass", "FAIL" or "n/a", for tables.
    pub fn as_str(self) -> &'static str {
        match self {
            Check::Pass => "pass",
            Check::Fail => "FAIL",
            Check::NotApplicable => "n/a",
        }
    }
}

/// One wire's row of the report.
#[derive(Debug, Clone, PartialEq)]
pub struct WireReport {
    pub index: usize,
    pub name: &'static str,
    /// The model as fitted (and as configured).
    pub fit_model: ThermalModel,
    /// The model rediscretized to the bound's horizon: the one checked and
    /// the one the gate uses.
    pub model: ThermalModel,
    /// `fit_model.dt_s` is finite and positive (otherwise nothing else holds).
    pub dt_valid: bool,
    /// Condition 1: `a2 > 0`.
    pub condition1: Check,
    /// Condition 2: `0 <= a1 < 1`, for the horizon model and for the fitted
    /// one (a negative `a1` turns positive over an even number of steps, which
    /// would hide a non-monotone wire).
    pub condition2: Check,
    /// Condition 4: ambient equilibrium below `T_max - margin`; n/a when
    /// condition 2 fails.
    pub condition4: Check,
    /// Condition 5, a warning: full-duty equilibrium above `T_max - margin`;
    /// n/a when condition 2 fails.
    pub condition5_warning: Check,
    /// The box of true plants the declared uncertainty allows; None when the
    /// model has no continuous reading (condition 2 fails).
    pub wire_box: Option<WireBox>,
    /// Robust condition 4: the hottest ambient of the box is below
    /// `T_max - margin`, so the bound leaves some duty; n/a without a box.
    pub robust_ambient: Check,
    /// `(1 - gamma) a1` of the horizon model: the error map at the bound.
    pub closed_loop_rate: f64,
    pub ambient_c: Option<f64>,
    pub full_duty_c: Option<f64>,
}

impl WireReport {
    fn label(&self) -> String {
        format!("wire {} ({})", self.index, self.name)
    }
}

/// The S_invariance check on a closed-loop temperature-error map.
#[derive(Debug, Clone, PartialEq)]
pub struct InvarianceCheck {
    /// Every entry is >= 0, so the map sends the negative orthant
    /// `S = {e <= 0}` into itself: this is what keeps `T <= T_max`.
    pub nonnegative: bool,
    /// The first entry (row, column, value) that is negative or NaN.
    pub negative_entry: Option<(usize, usize, f64)>,
    /// The largest eigenvalue modulus; `None` when it could not be computed
    /// (non-finite entries, or the Schur iteration did not converge).
    pub spectral_radius: Option<f64>,
    /// Spectral radius < 1: the error decays (stability, not safety).
    pub stable: bool,
}

impl InvarianceCheck {
    pub fn passes(&self) -> bool {
        self.nonnegative && self.stable
    }
}

/// The closed-loop map of the stacked temperature errors `e = T - T_max`
/// under `u = u_max`: `e(k+1) = (1 - gamma) A_T e(k)`, where `A_T` is the
/// M x M temperature-to-temperature matrix of the model (`diag(a1_i)` for
/// uncoupled wires; a model with coupling between wires fills in the
/// off-diagonal terms and goes through the same code). The affine terms
/// `a3` cancel, which is why the augmented 2M x 2M matrix is not used.
pub fn closed_loop_error_map(a_temp: &DMatrix<f64>, gamma: f64) -> DMatrix<f64> {
    a_temp * (1.0 - gamma)
}

/// Entrywise non-negativity (invariance of `S = {e <= 0}`) and spectral
/// radius < 1 (stability) of a square error map.
pub fn check_invariance(map: &DMatrix<f64>) -> InvarianceCheck {
    assert!(map.is_square(), "the error map must be square");
    let negative_entry = (0..map.ncols())
        .flat_map(|c| (0..map.nrows()).map(move |r| (r, c)))
        .map(|(r, c)| (r, c, map[(r, c)]))
        .find(|&(_, _, v)| v.is_nan() || v < 0.0);
    let spectral_radius = if map.iter().all(|v| v.is_finite()) {
        Schur::try_new(map.clone(), f64::EPSILON, 10_000).map(|s| {
            s.complex_eigenvalues()
                .iter()
                .map(|z| z.norm())
                .fold(0.0, f64::max)
        })
    } else {
        None
    };
    InvarianceCheck {
        nonnegative: negative_entry.is_none(),
        negative_entry,
        spectral_radius,
        stable: spectral_radius.is_some_and(|r| r < 1.0),
    }
}

/// Everything `verify` found.
#[derive(Debug, Clone, PartialEq)]
pub struct VerifyReport {
    /// One row per wire, in wire order.
    pub wires: Vec<WireReport>,
    pub limits: SupervisorLimits,
    /// Condition 3: `0 < gamma < 1` (global, not per wire).
    pub gamma: Check,
    /// S_invariance on `(1 - gamma) diag(a1_i)` of the horizon models.
    pub invariance: InvarianceCheck,
    /// Limits that make no sense (non-finite, negative times, an empty
    /// sensor range, ...).
    pub limit_problems: Vec<String>,
}

/// Checks the models (at their fit step) against the limits: rediscretizes
/// each to `limits.bound_horizon_s()` and checks conditions 1-5 there, then
/// S_invariance on the stacked error map.
pub fn verify(
    models_at_fit_dt: &[ThermalModel; SMA_COUNT],
    limits: &SupervisorLimits,
) -> VerifyReport {
    let horizon_s = limits.bound_horizon_s();
    let t_bound_c = limits.t_bound_c();
    let wires: Vec<WireReport> = models_at_fit_dt
        .iter()
        .enumerate()
        .map(|(index, fit_model)| {
            let model = fit_model.rediscretize(horizon_s);
            let condition2 =
                Check::from_bool(model.is_monotone_stable() && fit_model.is_monotone_stable());
            let (ambient_c, full_duty_c, condition4, condition5_warning) =
                if condition2 == Check::Pass {
                    let ambient = model.a3 / (1.0 - model.a1);
                    let full = (model.a2 + model.a3) / (1.0 - model.a1);
                    (
                        Some(ambient),
                        Some(full),
                        Check::from_bool(ambient < t_bound_c),
                        Check::from_bool(full > t_bound_c),
                    )
                } else {
                    (None, None, Check::NotApplicable, Check::NotApplicable)
                };
            let wire_box = WireBox::new(fit_model, &limits.uncertainty);
            let robust_ambient = match wire_box {
                Some(b) => Check::from_bool(b.ambient_hi_c < t_bound_c),
                None => Check::NotApplicable,
            };
            WireReport {
                index,
                name: SMA_NAMES[index],
                wire_box,
                robust_ambient,
                fit_model: *fit_model,
                model,
                dt_valid: fit_model.dt_s.is_finite() && fit_model.dt_s > 0.0,
                condition1: Check::from_bool(model.a2 > 0.0),
                condition2,
                condition4,
                condition5_warning,
                closed_loop_rate: (1.0 - limits.gamma) * model.a1,
                ambient_c,
                full_duty_c,
            }
        })
        .collect();
    let a_temp = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
        SMA_COUNT,
        wires.iter().map(|w| w.model.a1),
    ));
    VerifyReport {
        invariance: check_invariance(&closed_loop_error_map(&a_temp, limits.gamma)),
        wires,
        limits: *limits,
        gamma: Check::from_bool(limits.gamma > 0.0 && limits.gamma < 1.0),
        limit_problems: limit_problems(limits),
    }
}

fn limit_problems(l: &SupervisorLimits) -> Vec<String> {
    let mut out = Vec::new();
    let mut need = |ok: bool, what: String| {
        if !ok {
            out.push(format!("limits: {what}"));
        }
    };
    need(
        l.t_max_c.is_finite(),
        format!("t_max_c = {} must be finite", l.t_max_c),
    );
    need(
        l.margin_c.is_finite() && l.margin_c >= 0.0,
        format!("margin_c = {} must be finite and >= 0", l.margin_c),
    );
    need(
        l.hold_s.is_finite() && l.hold_s >= 0.0,
        format!("hold_s = {} must be finite and >= 0", l.hold_s),
    );
    need(
        l.sensor_age_max_s.is_finite() && l.sensor_age_max_s >= 0.0,
        format!(
            "sensor_age_max_s = {} must be finite and >= 0",
            l.sensor_age_max_s
        ),
    );
    need(
        l.bound_horizon_s() > 0.0,
        format!(
            "sensor_age_max_s + hold_s = {} must be > 0",
            l.bound_horizon_s()
        ),
    );
    need(
        l.sensor_wire_s.is_finite()
            && l.sensor_wire_s >= 0.0
            && l.command_wire_s.is_finite()
            && l.command_wire_s >= 0.0,
        format!(
            "sensor_wire_s = {} and command_wire_s = {} must be finite and >= 0",
            l.sensor_wire_s, l.command_wire_s
        ),
    );
    for p in l.uncertainty.problems() {
        need(false, p);
    }
    need(
        l.temp_min_c.is_finite() && l.temp_max_c.is_finite() && l.temp_min_c < l.temp_max_c,
        format!(
            "the sensor range [{}, {}] C must be finite and non-empty",
            l.temp_min_c, l.temp_max_c
        ),
    );
    need(
        l.frozen_window_s.is_finite() && l.frozen_window_s > 0.0,
        format!(
            "frozen_window_s = {} must be finite and > 0",
            l.frozen_window_s
        ),
    );
    need(
        l.frozen_threshold_c.is_finite() && l.frozen_threshold_c > 0.0,
        format!(
            "frozen_threshold_c = {} must be finite and > 0",
            l.frozen_threshold_c
        ),
    );
    out
}

impl VerifyReport {
    /// Every safety condition holds (warnings do not count).
    pub fn passes(&self) -> bool {
        self.failures().is_empty()
    }

    fn bound_text(&self) -> String {
        if self.limits.margin_c == 0.0 {
            format!("T_max {:.1} C", self.limits.t_max_c)
        } else {
            format!("T_max - margin {:.1} C", self.limits.t_bound_c())
        }
    }

    /// One line per failed condition, naming the wire (or "gamma",
    /// "S_invariance", "limits") and the condition.
    pub fn failures(&self) -> Vec<String> {
        let h = self.limits.bound_horizon_s();
        let mut out = Vec::new();
        for w in &self.wires {
            let label = w.label();
            if !w.dt_valid {
                out.push(format!(
                    "{label}: dt_s = {} must be finite and > 0",
                    w.fit_model.dt_s
                ));
            }
            if w.condition1.is_fail() {
                out.push(format!(
                    "{label}: condition 1 (a2 = {:.4e} at h = {h:.3} s is not > 0: more duty must heat more)",
                    w.model.a2
                ));
            }
            if w.condition2.is_fail() {
                out.push(format!(
                    "{label}: condition 2 (a1 = {:.6} at h = {h:.3} s, {:.6} at dt = {:.3} s; need 0 <= a1 < 1)",
                    w.model.a1, w.fit_model.a1, w.fit_model.dt_s
                ));
            }
            // Condition 4 already names a wire whose nominal ambient is too hot.
            if w.robust_ambient.is_fail() && !w.condition4.is_fail() {
                let b = w.wire_box.expect("a robust check has a box");
                out.push(format!(
                    "{label}: the declared uncertainty leaves no usable duty (hottest ambient of the box {:.1} C >= {})",
                    b.ambient_hi_c,
                    self.bound_text()
                ));
            }
            if w.condition4.is_fail() {
                out.push(format!(
                    "{label}: condition 4 (ambient equilibrium {:.1} C >= {})",
                    w.ambient_c.unwrap_or(f64::NAN),
                    self.bound_text()
                ));
            }
        }
        if self.gamma.is_fail() {
            out.push(format!(
                "gamma: condition 3 (gamma = {} is not in (0, 1))",
                self.limits.gamma
            ));
        }
        if let Some((r, c, v)) = self.invariance.negative_entry {
            let whose = if r == c && r < self.wires.len() {
                format!(" ({})", self.wires[r].label())
            } else {
                String::new()
            };
            out.push(format!(
                "S_invariance: error map entry ({r}, {c}) = {v:.4}{whose} is negative or NaN: S = {{e <= 0}} is not invariant"
            ));
        }
        match self.invariance.spectral_radius {
            Some(rho) if rho >= 1.0 => out.push(format!(
                "S_invariance: spectral radius {rho:.6} >= 1: the error at the bound does not decay"
            )),
            None => out.push("S_invariance: spectral radius could not be computed".to_string()),
            _ => {}
        }
        out.extend(self.limit_problems.iter().cloned());
        out
    }

    /// Condition 5 warnings: wires the supervisor can never act on.
    pub fn warnings(&self) -> Vec<String> {
        self.wires
            .iter()
            .filter(|w| w.condition5_warning.is_fail())
            .map(|w| {
                format!(
                    "{}: condition 5 warning (full-duty equilibrium {:.1} C <= {}: the supervisor never acts on this wire)",
                    w.label(),
                    w.full_duty_c.unwrap_or(f64::NAN),
                    self.bound_text()
                )
            })
            .collect()
    }
}

fn opt_c(v: Option<f64>) -> String {
    v.map_or_else(|| "n/a".to_string(), |v| format!("{v:.1}"))
}

impl fmt::Display for VerifyReport {
    /// The table `horton verify` prints, then failures and warnings.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let l = &self.limits;
        writeln!(
            f,
            "T_max {:.1} C, margin {:.1} C, gamma {} ({}), bound horizon {:.4} s (in flight + hold_s)",
            l.t_max_c,
            l.margin_c,
            l.gamma,
            self.gamma.as_str(),
            l.bound_horizon_s()
        )?;
        writeln!(
            f,
            "{:<4} {:<4} {:>4} {:>4} {:>4} {:>4} {:>9} {:>8} {:>8}  {:>10} {:>12} {:>12}",
            "wire",
            "name",
            "c1",
            "c2",
            "c4",
            "c5",
            "(1-g)a1",
            "ambient",
            "full",
            "a1@h",
            "a2@h",
            "a3@h"
        )?;
        for w in &self.wires {
            writeln!(
                f,
                "{:<4} {:<4} {:>4} {:>4} {:>4} {:>4} {:>9.6} {:>8} {:>8}  {:>10.6} {:>12.6} {:>12.6}",
                w.index,
                w.name,
                w.condition1.as_str(),
                w.condition2.as_str(),
                w.condition4.as_str(),
                w.condition5_warning.as_str(),
                w.closed_loop_rate,
                opt_c(w.ambient_c),
                opt_c(w.full_duty_c),
                w.model.a1,
                w.model.a2,
                w.model.a3
            )?;
        }
        let inv = &self.invariance;
        writeln!(
            f,
            "S_invariance on (1 - gamma) diag(a1): entrywise >= 0: {} ({}); spectral radius {}: {}",
            if inv.nonnegative { "yes" } else { "NO" },
            if inv.nonnegative {
                "S = {e <= 0} is invariant"
            } else {
                "S = {e <= 0} is NOT invariant"
            },
            inv.spectral_radius
                .map_or_else(|| "n/a".to_string(), |r| format!("{r:.6}")),
            if inv.stable {
                "< 1, stable"
            } else {
                "NOT < 1, unstable"
            },
        )?;
        for line in self.failures() {
            writeln!(f, "FAIL {line}")?;
        }
        for line in self.warnings() {
            writeln!(f, "warning {line}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn horton() -> ThermalModel {
        ThermalModel::from_physical(3.0, 25.0, 160.0, 0.01)
    }

    fn models() -> [ThermalModel; SMA_COUNT] {
        [horton(); SMA_COUNT]
    }

    /// Which conditions of which wires fail, as (wire, condition) pairs;
    /// condition 3 (gamma) is reported as wire None.
    fn failing(r: &VerifyReport) -> Vec<(Option<usize>, u8)> {
        let mut out = Vec::new();
        for w in &r.wires {
            for (n, c) in [(1, w.condition1), (2, w.condition2), (4, w.condition4)] {
                if c.is_fail() {
                    out.push((Some(w.index), n));
                }
            }
        }
        if r.gamma.is_fail() {
            out.push((None, 3));
        }
        out
    }

    #[test]
    fn the_default_model_passes() {
        let r = verify(&models(), &SupervisorLimits::default());
        assert!(r.passes(), "{r}");
        assert!(r.warnings().is_empty());
        let w = &r.wires[4];
        assert_eq!(w.name, "L3+");
        assert!((w.model.dt_s - 0.04).abs() < 1e-15);
        assert!((w.ambient_c.unwrap() - 25.0).abs() < 1e-9);
        assert!((w.full_duty_c.unwrap() - 160.0).abs() < 1e-9);
        let rate = 0.8 * (-0.04f64 / 3.0).exp();
        assert!((w.closed_loop_rate - rate).abs() < 1e-12);
        assert!((r.invariance.spectral_radius.unwrap() - rate).abs() < 1e-12);
        assert!(r.invariance.nonnegative && r.invariance.stable);
    }

    #[test]
    fn condition_1_alone() {
        let mut m = models();
        m[3].a2 = -m[3].a2;
        let r = verify(&m, &SupervisorLimits::default());
        assert_eq!(failing(&r), vec![(Some(3), 1)]);
        assert!(!r.passes());
        let f = r.failures();
        assert_eq!(f.len(), 1, "{f:?}");
        assert!(f[0].starts_with("wire 3 (L2-): condition 1"), "{f:?}");
        m[3].a2 = 0.0;
        assert_eq!(
            failing(&verify(&m, &SupervisorLimits::default())),
            vec![(Some(3), 1)]
        );
    }

    #[test]
    fn condition_2_alone_with_condition_4_not_applicable() {
        for a1 in [1.0, 1.02] {
            let mut m = models();
            m[7].a1 = a1;
            let r = verify(&m, &SupervisorLimits::default());
            assert_eq!(failing(&r), vec![(Some(7), 2)], "a1 = {a1}");
            let w = &r.wires[7];
            assert_eq!(w.condition4, Check::NotApplicable);
            assert_eq!(w.condition5_warning, Check::NotApplicable);
            assert_eq!(w.ambient_c, None);
            assert_eq!(w.full_duty_c, None);
            // (1 - gamma) a1 at h stays below 1 here, so the stacked map
            // passes: condition 2 is what catches this wire.
            assert!(r.invariance.passes(), "{r}");
            let f = r.failures();
            assert_eq!(f.len(), 1, "{f:?}");
            assert!(f[0].starts_with("wire 7 (S1-): condition 2"), "{f:?}");
        }
    }

    #[test]
    fn condition_2_catches_a_negative_a1_that_an_even_step_count_hides() {
        let mut m = models();
        m[0].a1 = -0.5;
        let r = verify(&m, &SupervisorLimits::default());
        // h / dt = 4: a1' = 0.0625 looks fine, the fitted a1 does not.
        assert!((r.wires[0].model.a1 - 0.0625).abs() < 1e-12);
        assert_eq!(failing(&r), vec![(Some(0), 2)]);
        assert_eq!(r.wires[0].condition4, Check::NotApplicable);
    }

    #[test]
    fn condition_3_alone() {
        for gamma in [0.0, 1.0] {
            let limits = SupervisorLimits {
                gamma,
                ..SupervisorLimits::default()
            };
            let r = verify(&models(), &limits);
            assert_eq!(failing(&r), vec![(None, 3)], "gamma = {gamma}");
            let f = r.failures();
            assert_eq!(f.len(), 1, "{f:?}");
            assert!(f[0].starts_with("gamma: condition 3"), "{f:?}");
        }
        // Beyond 1, gamma also flips the sign of the error map, which the
        // S_invariance check reports as well.
        let r = verify(
            &models(),
            &SupervisorLimits {
                gamma: 1.5,
                ..SupervisorLimits::default()
            },
        );
        assert_eq!(failing(&r), vec![(None, 3)]);
        assert!(!r.invariance.nonnegative);
        assert_eq!(
            r.invariance.negative_entry.map(|e| (e.0, e.1)),
            Some((0, 0))
        );
    }

    #[test]
    fn condition_4_alone() {
        let mut m = models();
        // Ambient 95.2 C: a3 large.
        m[4] = ThermalModel::from_physical(3.0, 95.2, 160.0, 0.01);
        let r = verify(&m, &SupervisorLimits::default());
        assert_eq!(failing(&r), vec![(Some(4), 4)]);
        assert_eq!(
            r.failures(),
            vec![
                "wire 4 (L3+): condition 4 (ambient equilibrium 95.2 C >= T_max 90.0 C)"
                    .to_string()
            ]
        );
    }

    #[test]
    fn condition_4_uses_the_margin() {
        let mut m = models();
        m[9] = ThermalModel::from_physical(3.0, 89.0, 160.0, 0.01);
        let mut limits = SupervisorLimits::default();
        assert!(verify(&m, &limits).passes());
        limits.margin_c = 2.0;
        let r = verify(&m, &limits);
        assert_eq!(failing(&r), vec![(Some(9), 4)]);
        assert!(
            r.failures()[0].contains("T_max - margin 88.0 C"),
            "{:?}",
            r.failures()
        );
    }

    #[test]
    fn condition_5_is_only_a_warning() {
        let mut m = models();
        m[2] = ThermalModel::from_physical(3.0, 25.0, 80.0, 0.01);
        let r = verify(&m, &SupervisorLimits::default());
        assert!(r.passes(), "{r}");
        assert_eq!(r.wires[2].condition5_warning, Check::Fail);
        let w = r.warnings();
        assert_eq!(w.len(), 1);
        assert!(
            w[0].starts_with("wire 2 (L2+): condition 5 warning"),
            "{w:?}"
        );
    }

    #[test]
    fn nonsense_limits_and_steps_fail() {
        let r = verify(
            &models(),
            &SupervisorLimits {
                hold_s: 0.0,
                sensor_age_max_s: 0.0,
                ..SupervisorLimits::default()
            },
        );
        assert!(!r.passes());
        assert!(
            r.failures()
                .iter()
                .any(|l| l.starts_with("limits: sensor_age_max_s + hold_s"))
        );
        let r = verify(
            &models(),
            &SupervisorLimits {
                temp_min_c: 10.0,
                temp_max_c: 10.0,
                ..SupervisorLimits::default()
            },
        );
        assert!(r.failures().iter().any(|l| l.contains("sensor range")));
        let mut m = models();
        m[5].dt_s = 0.0;
        let r = verify(&m, &SupervisorLimits::default());
        assert!(
            r.failures()
                .iter()
                .any(|l| l.starts_with("wire 5 (L3-): dt_s = 0"))
        );
    }

    #[test]
    fn invariance_on_a_coupled_map() {
        // Coupling between neighbours goes through the same code.
        let a = DMatrix::from_row_slice(2, 2, &[0.9, 0.05, 0.05, 0.9]);
        let c = check_invariance(&closed_loop_error_map(&a, 0.2));
        assert!(c.nonnegative);
        assert!((c.spectral_radius.unwrap() - 0.8 * 0.95).abs() < 1e-12);
        assert!(c.stable);
        // A negative coupling breaks invariance of the negative orthant even
        // though the map is stable.
        let a = DMatrix::from_row_slice(2, 2, &[0.9, -0.05, 0.0, 0.9]);
        let c = check_invariance(&closed_loop_error_map(&a, 0.2));
        assert!(!c.nonnegative && c.stable);
        assert_eq!(c.negative_entry.map(|e| (e.0, e.1)), Some((0, 1)));
        // Complex eigenvalues: a rotation scaled by 1.2 is unstable.
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.5, -1.5, 0.0]);
        let c = check_invariance(&closed_loop_error_map(&a, 0.2));
        assert!((c.spectral_radius.unwrap() - 1.2).abs() < 1e-12);
        assert!(!c.stable && !c.passes());
    }
}
