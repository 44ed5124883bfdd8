//! The declared uncertainty (`[supervisor.uncertainty]`) and, per wire, the
//! box of true plants it allows, with the worst-case flows the robust bound
//! and the sensor-trust envelope are built from.
//!
//! A wire model `(a1, a2, a3)` at `dt` is read in continuous time as
//! `dT/dt = b u - (T - T_a) / tau` with `tau = -dt / ln a1`,
//! `T_a = a3 / (1 - a1)`, `b = a2 / ((1 - a1) tau)`. The true wire has
//! `b' = b (1 + d_b)`, `tau' = tau (1 + d_tau)`, `T_a' = T_a + d_a` with
//! `|d_b| <= a2_rel`, `|d_tau| <= tau_rel`, `|d_a| <= ambient_c`.
//!
//! # The extreme plants (why the corners are exact)
//!
//! Under a duty `u >= 0` held for `s` seconds from `T0` the true wire is at
//!
//! `T(s) = T_a' (1 - e) + T0 e + b' u tau' (1 - e^(-s/tau'))`, `e = e^(-s/tau')`.
//!
//! It increases with `T0`, `T_a'` and `b'` (non-negative coefficients), and
//! `tau' (1 - e^(-s/tau'))` increases with `tau'`. The only term that is not
//! monotone in `tau'` is `(T0 - T_a') e`: it increases with `tau'` when the
//! wire is above ambient (a slower wire keeps its heat) and decreases when it
//! is below (a slower wire warms up later). So the largest temperature of any
//! plant in the box is bounded by taking, term by term, `T_a_hi`, `b_hi`,
//! `tau_hi` in the duty term and `tau_hi` (T0 >= T_a_hi) or `tau_lo`
//! (T0 < T_a_hi) in the free term: [`WireBox::upper`]. Above ambient, the
//! only case that matters near `T_max`, this is the hot corner's trajectory
//! itself, so the bound is exact there. [`WireBox::lower`] is the mirror
//! image (`T_a_lo`, `b_lo`, `tau_lo`, and `tau_lo`/`tau_hi` in the free term).
//!
//! Both flows are monotone in `T0` and `u`, and along a held duty they move
//! monotonically in `s`, so the extremes over a window are at its ends.

use crate::model::ThermalModel;

/// The uncertainty the supervisor's guarantee covers (all default 0: the
/// model is the plant, the thermocouple is exact, the link is instant).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Uncertainty {
    /// Relative error of the heating rate `b` (the model's `a2` at a fixed tau).
    pub a2_rel: f64,
    /// Relative error of the time constant.
    pub tau_rel: f64,
    /// Error of the ambient temperature, C.
    pub ambient_c: f64,
    /// Bound on `|reading - s|`, `s` the (lagged) sensor temperature: noise,
    /// quantisation and any constant offset.
    pub reading_c: f64,
    /// Longest first-order lag of the thermocouple behind the wire.
    pub sensor_lag_s: f64,
    /// Longest delivery delay beyond a frame's wire time, each direction.
    pub link_latency_s: f64,
    /// At rest, the wires' true ambients (each against its model's `T_a`)
    /// lie within this span of each other: one room. Enables the rest
    /// check (crates/horton-safety/src/rest.rs); None: no such claim.
    pub rest_spread_c: Option<f64>,
}

impl Uncertainty {
    /// Problems with the values (not finite, negative, relative errors >= 1).
    pub fn problems(&self) -> Vec<String> {
        let mut out = Vec::new();
        for (name, v, below_one) in [
            ("a2_rel", self.a2_rel, true),
            ("tau_rel", self.tau_rel, true),
            ("ambient_c", self.ambient_c, false),
            ("reading_c", self.reading_c, false),
            ("sensor_lag_s", self.sensor_lag_s, false),
            ("link_latency_s", self.link_latency_s, false),
        ] {
            if !(v.is_finite() && v >= 0.0 && (!below_one || v < 1.0)) {
                out.push(format!(
                    "uncertainty: {name} = {v} must be finite, >= 0{}",
                    if below_one { " and < 1" } else { "" }
                ));
            }
        }
        if let Some(spread_c) = self.rest_spread_c
            && !(spread_c.is_finite() && spread_c >= 0.0)
        {
            out.push(format!(
                "uncertainty: rest_spread_c = {spread_c} must be finite and >= 0"
            ));
        }
        out
    }
}

/// One wire's box of true plants, in continuous time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WireBox {
    /// Heating rate at full duty, C/s.
    pub b_lo: f64,
    pub b_hi: f64,
    pub tau_lo_s: f64,
    pub tau_hi_s: f64,
    pub ambient_lo_c: f64,
    pub ambient_hi_c: f64,
}

/// `tau (1 - e^(-s/tau))`, accurate for small `s / tau`.
fn charge_s(s: f64, tau_s: f64) -> f64 {
    -tau_s * (-s / tau_s).exp_m1()
}

impl WireBox {
    /// The box around `model` (any step), or None when the model has no
    /// continuous first-order reading (`a1` not in (0, 1)) or `u` is invalid.
    pub fn new(model: &ThermalModel, u: &Uncertainty) -> Option<WireBox> {
        let tau_s = model.time_constant_s()?;
        let ambient_c = model.ambient_c()?;
        let b = model.a2 / ((1.0 - model.a1) * tau_s);
        if !(b.is_finite() && tau_s.is_finite() && ambient_c.is_finite() && u.problems().is_empty())
        {
            return None;
        }
        Some(WireBox {
            b_lo: b * (1.0 - u.a2_rel),
            b_hi: b * (1.0 + u.a2_rel),
            tau_lo_s: tau_s * (1.0 - u.tau_rel),
            tau_hi_s: tau_s * (1.0 + u.tau_rel),
            ambient_lo_c: ambient_c - u.ambient_c,
            ambient_hi_c: ambient_c + u.ambient_c,
        })
    }

    /// The hottest any plant of the box can be `s` seconds after `t0_c`
    /// under a duty `u` in [0, 1] held throughout.
    pub fn upper(&self, s: f64, t0_c: f64, u: f64) -> f64 {
        let m = self.upper_step(s, t0_c);
        m.step(t0_c, u)
    }

    /// The coolest any plant of the box can be, likewise.
    pub fn lower(&self, s: f64, t0_c: f64, u: f64) -> f64 {
        let free_tau = if t0_c >= self.ambient_lo_c {
            self.tau_lo_s
        } else {
            self.tau_hi_s
        };
        let decay = (-s / free_tau).exp();
        self.ambient_lo_c
            + (t0_c - self.ambient_lo_c) * decay
            + self.b_lo * u * charge_s(s, self.tau_lo_s)
    }

    /// [`WireBox::upper`] from `t0_c` over `s` as a one-step model
    /// `A1 T + A2 u + A3` (valid at `T = t0_c`; the corner depends on which
    /// side of the hot ambient `t0_c` lies).
    pub fn upper_step(&self, s: f64, t0_c: f64) -> ThermalModel {
        let free_tau = if t0_c >= self.ambient_hi_c {
            self.tau_hi_s
        } else {
            self.tau_lo_s
        };
        let a1 = (-s / free_tau).exp();
        ThermalModel {
            a1,
            a2: self.b_hi * charge_s(s, self.tau_hi_s),
            a3: self.ambient_hi_c * -(-s / free_tau).exp_m1(),
            dt_s: s,
        }
    }

    /// Upper bound on `dT/dt` of any plant of the box at a temperature of
    /// at least `t_lo_c` under a duty of at most `u`.
    pub fn heating_rate_max(&self, t_lo_c: f64, u: f64) -> f64 {
        let above = t_lo_c - self.ambient_hi_c;
        let tau = if above >= 0.0 {
            self.tau_hi_s
        } else {
            self.tau_lo_s
        };
        self.b_hi * u - above / tau
    }

    /// Upper bound on `-dT/dt` of any plant of the box at a temperature of
    /// at most `t_hi_c` under a duty of at least `u`.
    pub fn cooling_rate_max(&self, t_hi_c: f64, u: f64) -> f64 {
        let above = t_hi_c - self.ambient_lo_c;
        let tau = if above >= 0.0 {
            self.tau_lo_s
        } else {
            self.tau_hi_s
        };
        above / tau - self.b_lo * u
    }

    /// The full-duty heating rate of the fastest plant from the coolest
    /// ambient: no wire of the box ever heats faster.
    pub fn fastest_rate(&self) -> f64 {
        self.b_hi + (self.ambient_hi_c - self.ambient_lo_c) / self.tau_lo_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn horton() -> ThermalModel {
        ThermalModel::from_physical(3.0, 25.0, 160.0, 0.01)
    }

    fn declared() -> Uncertainty {
        Uncertainty {
            a2_rel: 0.1,
            tau_rel: 0.1,
            ambient_c: 3.0,
            ..Uncertainty::default()
        }
    }

    /// A true plant of the box, exactly.
    fn truth(bx: &WireBox, fb: f64, ft: f64, fa: f64, s: f64, t0: f64, u: f64) -> f64 {
        let b = bx.b_lo + fb * (bx.b_hi - bx.b_lo);
        let tau = bx.tau_lo_s + ft * (bx.tau_hi_s - bx.tau_lo_s);
        let ta = bx.ambient_lo_c + fa * (bx.ambient_hi_c - bx.ambient_lo_c);
        let e = (-s / tau).exp();
        ta + (t0 - ta) * e + b * u * tau * (1.0 - e)
    }

    #[test]
    fn the_box_of_an_exact_model_is_the_model() {
        let m = horton();
        let bx = WireBox::new(&m, &Uncertainty::default()).unwrap();
        assert!((bx.b_hi - 45.0).abs() < 1e-9, "{bx:?}");
        for (t0, u) in [(25.0, 0.0), (60.0, 1.0), (89.0, 0.4), (10.0, 0.3)] {
            let h = m.rediscretize(0.04);
            assert!((bx.upper(0.04, t0, u) - h.step(t0, u)).abs() < 1e-9);
            assert!((bx.lower(0.04, t0, u) - h.step(t0, u)).abs() < 1e-9);
        }
    }

    #[test]
    fn upper_and_lower_enclose_every_plant_and_the_hot_corner_is_attained() {
        let bx = WireBox::new(&horton(), &declared()).unwrap();
        let grid = [0.0, 0.3, 0.5, 1.0];
        for t0 in [0.0, 20.0, 25.0, 40.0, 89.0, 150.0] {
            for u in [0.0, 0.2, 1.0] {
                for s in [0.005, 0.05, 1.0, 30.0] {
                    let up = bx.upper(s, t0, u);
                    let lo = bx.lower(s, t0, u);
                    for fb in grid {
                        for ft in grid {
                            for fa in grid {
                                let t = truth(&bx, fb, ft, fa, s, t0, u);
                                assert!(t <= up + 1e-9, "{t0} {u} {s}: {t} > {up}");
                                assert!(t >= lo - 1e-9, "{t0} {u} {s}: {t} < {lo}");
                            }
                        }
                    }
                    if t0 >= bx.ambient_hi_c {
                        let hot = truth(&bx, 1.0, 1.0, 1.0, s, t0, u);
                        assert!((hot - up).abs() < 1e-9, "the hot corner is the bound");
                    }
                }
            }
        }
    }

    #[test]
    fn rates_bound_every_plant() {
        let bx = WireBox::new(&horton(), &declared()).unwrap();
        for t in [10.0, 25.0, 60.0, 90.0] {
            for u in [0.0, 0.5, 1.0] {
                let up = bx.heating_rate_max(t, u);
                let down = bx.cooling_rate_max(t, u);
                for fb in [0.0, 1.0] {
                    for ft in [0.0, 1.0] {
                        for fa in [0.0, 1.0] {
                            let b = bx.b_lo + fb * (bx.b_hi - bx.b_lo);
                            let tau = bx.tau_lo_s + ft * (bx.tau_hi_s - bx.tau_lo_s);
                            let ta = bx.ambient_lo_c + fa * (bx.ambient_hi_c - bx.ambient_lo_c);
                            let rate = b * u - (t - ta) / tau;
                            assert!(rate <= up + 1e-12 && -rate <= down + 1e-12);
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn problems_name_the_key() {
        let u = Uncertainty {
            a2_rel: 1.0,
            reading_c: -0.1,
            sensor_lag_s: f64::NAN,
            ..Uncertainty::default()
        };
        let p = u.problems();
        assert_eq!(p.len(), 3, "{p:?}");
        assert!(p[0].contains("a2_rel = 1") && p[0].contains("< 1"));
        assert!(p[1].contains("reading_c"));
        assert!(p[2].contains("sensor_lag_s"));
        assert!(WireBox::new(&horton(), &u).is_none());
    }
}
