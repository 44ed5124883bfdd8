//! One wire's first-order thermal model `T(k+1) = a1 T(k) + a2 u(k) + a3`,
//! fitted at step `dt_s`, and its exact rediscretization to another step.
//!
//! The plant's view of horton-safety's `ThermalModel` (docs/ARCHITECTURE.md section 4):
//! the model math (construction, step, rediscretization) is the safety
//! crate's; this type adds the plant's validity check and equilibria as plain
//! numbers for a model known to be valid.

use horton_safety::ThermalModel;

/// `T(k+1) = a1 T(k) + a2 u(k) + a3` over a held duty `u` for `dt_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WireThermal {
    pub a1: f64,
    pub a2: f64,
    pub a3: f64,
    /// The step the parameters describe.
    pub dt_s: f64,
}

impl WireThermal {
    pub const fn from_parts(a1: f64, a2: f64, a3: f64, dt_s: f64) -> Self {
        Self { a1, a2, a3, dt_s }
    }

    /// The model with time constant `tau_s`, unpowered equilibrium
    /// `ambient_c` and full-duty equilibrium `full_duty_c`, at step `dt_s`.
    pub fn from_physical(tau_s: f64, ambient_c: f64, full_duty_c: f64, dt_s: f64) -> Self {
        ThermalModel::from_physical(tau_s, ambient_c, full_duty_c, dt_s).into()
    }

    /// The safety crate's model with these parameters.
    pub const fn model(&self) -> ThermalModel {
        ThermalModel {
            a1: self.a1,
            a2: self.a2,
            a3: self.a3,
            dt_s: self.dt_s,
        }
    }

    /// Finite, `0 <= a1 < 1` (stable), `a2 > 0` (duty heats), `dt_s > 0`.
    pub fn is_valid(&self) -> bool {
        [self.a1, self.a2, self.a3, self.dt_s]
            .iter()
            .all(|v| v.is_finite())
            && (0.0..1.0).contains(&self.a1)
            && self.a2 > 0.0
            && self.dt_s > 0.0
    }

    /// The same system over a step `h_s`, exact for a held input:
    /// `a1' = a1^(h/dt)`, `a2' = a2 (1 - a1')/(1 - a1)`, `a3'` likewise.
    pub fn rediscretize(&self, h_s: f64) -> Self {
        self.model().rediscretize(h_s).into()
    }

    /// One step of `dt_s` under duty `u`.
    pub fn step(&self, t_c: f64, u: f64) -> f64 {
        self.model().step(t_c, u)
    }

    /// The temperature a held duty `u` settles at.
    pub fn equilibrium_c(&self, u: f64) -> f64 {
        (self.a2 * u + self.a3) / (1.0 - self.a1)
    }

    /// Unpowered equilibrium `a3 / (1 - a1)`.
    pub fn ambient_c(&self) -> f64 {
        self.equilibrium_c(0.0)
    }

    /// Full-duty equilibrium `(a2 + a3) / (1 - a1)`.
    pub fn full_duty_c(&self) -> f64 {
        self.equilibrium_c(1.0)
    }

    /// Time constant `-dt / ln(a1)` (0 for `a1 = 0`).
    pub fn tau_s(&self) -> f64 {
        -self.dt_s / self.a1.ln()
    }
}

impl From<ThermalModel> for WireThermal {
    fn from(m: ThermalModel) -> Self {
        Self::from_parts(m.a1, m.a2, m.a3, m.dt_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn physical_parameters_round_trip() {
        let m = WireThermal::from_physical(3.0, 25.0, 160.0, 0.01);
        assert!(m.is_valid());
        assert!((m.tau_s() - 3.0).abs() < 1e-9);
        assert!((m.ambient_c() - 25.0).abs() < 1e-9);
        assert!((m.full_duty_c() - 160.0).abs() < 1e-9);
    }

    #[test]
    fn rediscretized_step_equals_repeated_steps() {
        let m = WireThermal::from_physical(3.0, 25.0, 160.0, 0.01);
        let h = m.rediscretize(0.5);
        let mut t = 40.0;
        for _ in 0..50 {
            t = m.step(t, 0.7);
        }
        assert!((h.step(40.0, 0.7) - t).abs() < 1e-9);
        let back = h.rediscretize(0.01);
        for (a, b) in [
            (back.a1, m.a1),
            (back.a2, m.a2),
            (back.a3, m.a3),
            (back.dt_s, m.dt_s),
        ] {
            assert!((a - b).abs() < 1e-12, "{back:?} vs {m:?}");
        }
    }

    #[test]
    fn validity_rejects_unstable_or_non_heating_models() {
        let m = WireThermal::from_physical(3.0, 25.0, 160.0, 0.01);
        assert!(!WireThermal { a1: 1.0, ..m }.is_valid());
        assert!(!WireThermal { a2: 0.0, ..m }.is_valid());
        assert!(!WireThermal { dt_s: 0.0, ..m }.is_valid());
        assert!(!WireThermal { a3: f64::NAN, ..m }.is_valid());
    }
}
