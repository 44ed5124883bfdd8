//! The per-wire thermal model `T(k+1) = a1 T(k) + a2 u(k) + a3` (docs/ARCHITECTURE.md
//! section 4) and its exact rediscretization to another step.

/// One SMA wire's first-order thermal model at step `dt_s`, with the duty
/// `u` in [0, 1] held over the step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThermalModel {
    pub a1: f64,
    pub a2: f64,
    pub a3: f64,
    /// The step the parameters describe, in seconds.
    pub dt_s: f64,
}

/// How close to an integer `h / dt` must be for a negative `a1` to be
/// rediscretized by composing whole steps.
const INTEGER_RATIO_TOL: f64 = 1e-9;

impl ThermalModel {
    /// The temperature one step after `t_c` under the duty `u` held for the step.
    pub fn step(&self, t_c: f64, u: f64) -> f64 {
        self.a1 * t_c + self.a2 * u + self.a3
    }

    /// The same wire described at step `h_s`, exact for a first-order system
    /// under a held input:
    /// `a1' = a1^(h/dt)`, `a2' = a2 (1 - a1')/(1 - a1)`, `a3' = a3 (1 - a1')/(1 - a1)`.
    ///
    /// Edge cases:
    /// - `h_s == dt_s`: the model itself, unchanged (bit for bit).
    /// - `a1 == 1` (an integrator): `(1 - a1')/(1 - a1)` tends to `h/dt`, used as is.
    /// - `a1 > 1` (unstable) and `a1 == 0` (dead-beat): the formula holds as written.
    /// - `a1 < 0` has no continuous-time first-order equivalent. When `h/dt` is an
    ///   integer `n` the result is exactly `n` composed steps; otherwise there is
    ///   no exact answer and every parameter is NaN, which `verify` rejects.
    /// - `h_s` or `dt_s` not finite and positive: every parameter is NaN.
    pub fn rediscretize(&self, h_s: f64) -> ThermalModel {
        if h_s == self.dt_s {
            return *self;
        }
        let nan = ThermalModel {
            a1: f64::NAN,
            a2: f64::NAN,
            a3: f64::NAN,
            dt_s: h_s,
        };
        if !(h_s.is_finite() && h_s > 0.0 && self.dt_s.is_finite() && self.dt_s > 0.0) {
            return nan;
        }
        let ratio = h_s / self.dt_s;
        let (a1_h, gain) = if self.a1 > 0.0 {
            // expm1 keeps (1 - a1^r)/(1 - a1) accurate for a1 near 1, where
            // both differences are tiny; a1 - 1 is exact there (Sterbenz).
            let ln_a1 = (self.a1 - 1.0).ln_1p();
            let gain = if ln_a1 == 0.0 {
                ratio
            } else {
                (ratio * ln_a1).exp_m1() / ln_a1.exp_m1()
            };
            ((ratio * ln_a1).exp(), gain)
        } else if self.a1 == 0.0 {
            (0.0, 1.0)
        } else if (ratio - ratio.round()).abs() <= INTEGER_RATIO_TOL && ratio.round() >= 1.0 {
            let a1_h = self.a1.powi(ratio.round() as i32);
            (a1_h, (1.0 - a1_h) / (1.0 - self.a1))
        } else {
            // A negative a1 at a fractional ratio, or a NaN a1.
            return nan;
        };
        ThermalModel {
            a1: a1_h,
            a2: self.a2 * gain,
            a3: self.a3 * gain,
            dt_s: h_s,
        }
    }

    /// Whether `0 <= a1 < 1` (condition 2: monotone in T and stable).
    pub fn is_monotone_stable(&self) -> bool {
        (0.0..1.0).contains(&self.a1)
    }

    /// The continuous time constant `-dt / ln a1`, for `0 < a1 < 1`.
    pub fn time_constant_s(&self) -> Option<f64> {
        (self.a1 > 0.0 && self.a1 < 1.0).then(|| -self.dt_s / self.a1.ln())
    }

    /// The unpowered equilibrium `a3 / (1 - a1)`, when condition 2 holds.
    pub fn ambient_c(&self) -> Option<f64> {
        self.is_monotone_stable().then(|| self.a3 / (1.0 - self.a1))
    }

    /// The full-duty equilibrium `(a2 + a3) / (1 - a1)`, when condition 2 holds.
    pub fn full_duty_c(&self) -> Option<f64> {
        self.is_monotone_stable()
            .then(|| (self.a2 + self.a3) / (1.0 - self.a1))
    }

    /// The model with time constant `tau_s`, ambient `ambient_c` and
    /// full-duty equilibrium `full_duty_c` at step `dt_s` (the inverse of the
    /// three accessors above; handy for configs and tests).
    pub fn from_physical(tau_s: f64, ambient_c: f64, full_duty_c: f64, dt_s: f64) -> ThermalModel {
        let a1 = (-dt_s / tau_s).exp();
        let one_minus_a1 = -(-dt_s / tau_s).exp_m1();
        ThermalModel {
            a1,
            a2: (full_duty_c - ambient_c) * one_minus_a1,
            a3: ambient_c * one_minus_a1,
            dt_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn horton() -> ThermalModel {
        ThermalModel::from_physical(3.0, 25.0, 160.0, 0.01)
    }

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * a.abs().max(b.abs()).max(1e-300)
    }

    #[test]
    fn physical_round_trip() {
        let m = horton();
        assert!(close(m.time_constant_s().unwrap(), 3.0, 1e-12));
        assert!(close(m.ambient_c().unwrap(), 25.0, 1e-12));
        assert!(close(m.full_duty_c().unwrap(), 160.0, 1e-12));
        assert!(close(m.a1, (-0.01f64 / 3.0).exp(), 1e-15));
    }

    #[test]
    fn same_step_is_unchanged() {
        let m = horton();
        assert_eq!(m.rediscretize(0.01), m);
        let weird = ThermalModel {
            a1: -0.5,
            a2: 1.0,
            a3: 2.0,
            dt_s: 0.01,
        };
        assert_eq!(weird.rediscretize(0.01), weird);
    }

    #[test]
    fn equilibria_need_condition_2() {
        for a1 in [1.0, 1.2, -0.1, f64::NAN] {
            let m = ThermalModel {
                a1,
                a2: 1.0,
                a3: 0.1,
                dt_s: 0.01,
            };
            assert_eq!(m.ambient_c(), None, "a1 = {a1}");
            assert_eq!(m.full_duty_c(), None, "a1 = {a1}");
            assert_eq!(m.time_constant_s(), None, "a1 = {a1}");
        }
        let deadbeat = ThermalModel {
            a1: 0.0,
            a2: 100.0,
            a3: 25.0,
            dt_s: 0.01,
        };
        assert_eq!(deadbeat.ambient_c(), Some(25.0));
        assert_eq!(deadbeat.full_duty_c(), Some(125.0));
        assert_eq!(deadbeat.time_constant_s(), None);
    }

    /// Stepping `n` times under a held input, the reference for rediscretization.
    fn step_n(m: &ThermalModel, mut t: f64, u: f64, n: usize) -> f64 {
        for _ in 0..n {
            t = m.step(t, u);
        }
        t
    }

    #[test]
    fn integrator_and_unstable_and_negative_models_compose_exactly() {
        for a1 in [1.0, 1.03, 0.0, -0.5, -1.7] {
            let m = ThermalModel {
                a1,
                a2: 0.7,
                a3: 0.2,
                dt_s: 0.01,
            };
            let h = m.rediscretize(0.04);
            assert_eq!(h.dt_s, 0.04);
            for (t, u) in [(25.0, 0.0), (80.0, 1.0), (-3.0, 0.4)] {
                let want = step_n(&m, t, u, 4);
                let got = h.step(t, u);
                assert!(
                    (want - got).abs() <= 1e-9 * want.abs().max(1.0),
                    "a1 {a1}: {got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn negative_a1_at_a_fractional_ratio_and_bad_steps_are_nan() {
        let neg = ThermalModel {
            a1: -0.5,
            a2: 1.0,
            a3: 1.0,
            dt_s: 0.01,
        };
        let h = neg.rediscretize(0.025);
        assert!(h.a1.is_nan() && h.a2.is_nan() && h.a3.is_nan());
        for bad_h in [0.0, -0.01, f64::NAN, f64::INFINITY] {
            let h = horton().rediscretize(bad_h);
            assert!(
                h.a1.is_nan() && h.a2.is_nan() && h.a3.is_nan(),
                "h = {bad_h}"
            );
        }
    }

    proptest! {
        /// Rediscretizing to h and back to dt returns the model, and one h step
        /// equals h/dt steps of the dt model under the same held input.
        #[test]
        fn rediscretize_round_trip_and_composition(
            tau_s in 0.2f64..30.0,
            ambient_c in -10.0f64..60.0,
            full_c in 30.0f64..400.0,
            n in 1usize..60,
            t_c in -20.0f64..200.0,
            u in 0.0f64..1.0,
        ) {
            let dt = 0.01;
            let m = ThermalModel::from_physical(tau_s, ambient_c, full_c, dt);
            let h_s = n as f64 * dt;
            let h = m.rediscretize(h_s);
            let back = h.rediscretize(dt);
            prop_assert!(close(back.a1, m.a1, 1e-12), "{:?} vs {:?}", back, m);
            prop_assert!(close(back.a2, m.a2, 1e-9), "{:?} vs {:?}", back, m);
            prop_assert!(close(back.a3, m.a3, 1e-9), "{:?} vs {:?}", back, m);
            prop_assert_eq!(back.dt_s, dt);

            let want = step_n(&m, t_c, u, n);
            let got = h.step(t_c, u);
            prop_assert!((want - got).abs() <= 1e-9 * want.abs().max(1.0), "{} vs {}", got, want);
            // Equilibria and the time constant do not depend on the step.
            prop_assert!(close(h.ambient_c().unwrap(), ambient_c, 1e-9));
            prop_assert!(close(h.full_duty_c().unwrap(), full_c, 1e-9));
            prop_assert!(close(h.time_constant_s().unwrap(), tau_s, 1e-9));
        }
    }
}
