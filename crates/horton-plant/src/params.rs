//! The true plant's parameters, and the default simulated Horton.

use std::fmt;

use horton_msgs::{LIMB_COUNT, LIMB_NAMES, SMA_COUNT, SMA_NAMES, minus_wire, plus_wire};

use crate::activation::Activation;
use crate::push::Push;
use crate::thermal::WireThermal;

/// One wire of the true plant.
///
/// The nominal model `(a1, a2, a3)` at `dt` is read in continuous time as
/// `dT/dt = b u - (T - T_a) / tau` with `tau = -dt / ln a1`,
/// `T_a = a3 / (1 - a1)` and `b = a2 / ((1 - a1) tau)` (the heating rate at
/// full duty, C/s). The true wire has `b' = b (1 + a2_mismatch)`,
/// `tau' = tau (1 + tau_mismatch)` and `T_a' = T_a + ambient_offset_c`
/// (the lead's fixed interface between simulator and supervisor).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WireParams {
    /// The nominal model (what the supervisor's config says).
    pub thermal: WireThermal,
    /// Relative error of the true heating rate `b` (0.1 = 10% faster than
    /// the supervisor thinks; at an unchanged tau this scales `a2` alone).
    /// Must be > -1.
    pub a2_mismatch: f64,
    /// Relative error of the true time constant, the heating rate kept (the
    /// wire cools slower for > 0). Must be > -1.
    pub tau_mismatch: f64,
    /// True ambient minus the model's, C.
    pub ambient_offset_c: f64,
    /// First-order lag of the wire's thermocouple bead behind the wire, s
    /// (0: the bead is the wire's temperature). Must be >= 0.
    pub sensor_lag_s: f64,
    pub activation: Activation,
}

impl WireParams {
    /// The nominal wire with no mismatch and no sensor lag.
    pub const fn exact(thermal: WireThermal, activation: Activation) -> Self {
        Self {
            thermal,
            a2_mismatch: 0.0,
            tau_mismatch: 0.0,
            ambient_offset_c: 0.0,
            sensor_lag_s: 0.0,
            activation,
        }
    }

    /// The model the plant really integrates, at the nominal model's step.
    pub fn true_thermal(&self) -> WireThermal {
        let n = &self.thermal;
        let ambient_c = n.ambient_c() + self.ambient_offset_c;
        if n.a1 == 0.0 {
            // No memory over a step (tau = 0): only the gain and the
            // ambient can be off.
            return WireThermal {
                a2: n.a2 * (1.0 + self.a2_mismatch),
                a3: ambient_c,
                ..*n
            };
        }
        let tau_s = n.tau_s();
        let rate_c_per_s = n.a2 / ((1.0 - n.a1) * tau_s);
        let true_tau_s = tau_s * (1.0 + self.tau_mismatch);
        let true_rate = rate_c_per_s * (1.0 + self.a2_mismatch);
        let a1 = (-n.dt_s / true_tau_s).exp();
        WireThermal {
            a1,
            a2: true_rate * true_tau_s * (1.0 - a1),
            a3: ambient_c * (1.0 - a1),
            dt_s: n.dt_s,
        }
    }

    /// The same true wire stated against another nominal model (a
    /// calibrated one): its `true_thermal()` is this wire's, at `nominal`'s
    /// step. `None` where either model has no time constant (a1 outside
    /// (0, 1)), which the mismatch cannot carry over.
    pub fn restated_against(&self, nominal: WireThermal) -> Option<WireParams> {
        let truth = self.true_thermal().rediscretize(nominal.dt_s);
        let has_tau = |m: &WireThermal| m.a1 > 0.0 && m.a1 < 1.0;
        if !has_tau(&truth) || !has_tau(&nominal) {
            return None;
        }
        let rate_c_per_s = |m: &WireThermal| m.a2 / ((1.0 - m.a1) * m.tau_s());
        Some(WireParams {
            thermal: nominal,
            a2_mismatch: rate_c_per_s(&truth) / rate_c_per_s(&nominal) - 1.0,
            tau_mismatch: truth.tau_s() / nominal.tau_s() - 1.0,
            ambient_offset_c: truth.ambient_c() - nominal.ambient_c(),
            ..*self
        })
    }
}

/// One limb's mechanics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimbParams {
    /// Bend for a full activation difference (`act(T+) - act(T-) = 1`).
    pub max_bend_deg: f64,
    /// First-order lag of the bend toward its target.
    pub tau_s: f64,
    /// A constant load subtracted from the target: positive bends the limb
    /// toward -angle, negative toward +angle.
    pub gravity_deg: f64,
    pub initial_angle_deg: f64,
}

/// Everything the plant needs. Fields are public so that the simulator's
/// config can overwrite what it sets (models, mismatch, pushes, step).
#[derive(Debug, Clone, PartialEq)]
pub struct PlantParams {
    pub wires: [WireParams; SMA_COUNT],
    pub limbs: [LimbParams; LIMB_COUNT],
    /// The fine integration step (1 ms by default); [`crate::Plant::step`]
    /// splits longer steps into these.
    pub step_s: f64,
    pub pushes: Vec<Push>,
}

/// A parameter that the plant cannot run with, named.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantParamsError(pub String);

impl fmt::Display for PlantParamsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "invalid plant parameter: {}", self.0)
    }
}

impl std::error::Error for PlantParamsError {}

// The default plant. The thermal numbers are the brief's: tau 3 s, ambient
// 25 C, full-duty equilibrium 160 C, fitted at the 10 ms loop period.
const TAU_S: f64 = 3.0;
const AMBIENT_C: f64 = 25.0;
const FULL_DUTY_C: f64 = 160.0;
const FIT_DT_S: f64 = 0.01;
// Logistic transition at 75 C, width 5 C: 10%..90% of the stroke between
// 64 C and 86 C. 90 C Flexinol (Dynalloy's "HT" alloy) starts transforming
// in the high 80s unloaded; the simulated transition sits lower so that, as
// on the paper's robot, most of the stroke is available below
// T_max = 90 C (act(90 C) = 0.953) and a wire held at T_max still leaves
// ~5% of the stroke out of reach.
const ACTIVATION: Activation = Activation {
    t_transition_c: 75.0,
    transition_width_c: 5.0,
};

impl PlantParams {
    /// The default simulated Horton (values above and in the table):
    ///
    /// | limb | max_bend_deg | tau_s | gravity_deg | why |
    /// |---|---|---|---|---|
    /// | L1 | 30 | 0.4 | 0 | the front leg, lifted: no load |
    /// | L2 | 30 | 0.4 | 2 | a stance leg, pressed slightly toward - |
    /// | L3 | 30 | 0.4 | 2 | a stance leg |
    /// | S1 | 20 | 0.5 | -12 | carries the front leg, which bends it toward + |
    /// | S2 | 20 | 0.5 | -3 | bent a little as the weight shifts |
    ///
    /// Every limb starts at rest (`-gravity_deg`, both wires at ambient).
    /// No mismatch, no sensor lag, no pushes, 1 ms step.
    pub fn horton_default() -> Self {
        let thermal = WireThermal::from_physical(TAU_S, AMBIENT_C, FULL_DUTY_C, FIT_DT_S);
        let wire = WireParams::exact(thermal, ACTIVATION);
        let limb = |max_bend_deg: f64, tau_s: f64, gravity_deg: f64| LimbParams {
            max_bend_deg,
            tau_s,
            gravity_deg,
            initial_angle_deg: -gravity_deg,
        };
        Self {
            wires: [wire; SMA_COUNT],
            limbs: [
                limb(30.0, 0.4, 0.0),
                limb(30.0, 0.4, 2.0),
                limb(30.0, 0.4, 2.0),
                limb(20.0, 0.5, -12.0),
                limb(20.0, 0.5, -3.0),
            ],
            step_s: 0.001,
            pushes: Vec::new(),
        }
    }

    /// Checks every number the integration relies on; the error names the
    /// wire or limb.
    pub fn validate(&self) -> Result<(), PlantParamsError> {
        let err = |s: String| Err(PlantParamsError(s));
        if !(self.step_s.is_finite() && self.step_s > 0.0) {
            return err(format!("step_s = {} must be > 0", self.step_s));
        }
        for (w, p) in self.wires.iter().enumerate() {
            let name = SMA_NAMES[w];
            if !p.thermal.is_valid() {
                return err(format!(
                    "wire {name}: thermal model {:?} needs 0 <= a1 < 1, a2 > 0, dt_s > 0, all finite",
                    p.thermal
                ));
            }
            for (key, x) in [
                ("a2_mismatch", p.a2_mismatch),
                ("tau_mismatch", p.tau_mismatch),
            ] {
                if !(x.is_finite() && x > -1.0) {
                    return err(format!("wire {name}: {key} = {x} must be > -1"));
                }
            }
            if !p.ambient_offset_c.is_finite() {
                return err(format!(
                    "wire {name}: ambient_offset_c = {} must be finite",
                    p.ambient_offset_c
                ));
            }
            if !(p.sensor_lag_s.is_finite() && p.sensor_lag_s >= 0.0) {
                return err(format!(
                    "wire {name}: sensor_lag_s = {} must be >= 0",
                    p.sensor_lag_s
                ));
            }
            if !p.activation.is_valid() {
                return err(format!(
                    "wire {name}: activation {:?} needs a finite transition and width > 0",
                    p.activation
                ));
            }
        }
        for (j, l) in self.limbs.iter().enumerate() {
            let name = LIMB_NAMES[j];
            let finite = [l.max_bend_deg, l.tau_s, l.gravity_deg, l.initial_angle_deg]
                .iter()
                .all(|v| v.is_finite());
            if !finite || l.tau_s <= 0.0 || l.max_bend_deg < 0.0 {
                return err(format!(
                    "limb {name}: {l:?} needs finite values, tau_s > 0, max_bend_deg >= 0"
                ));
            }
        }
        for p in &self.pushes {
            if p.limb >= LIMB_COUNT
                || !p.start_s.is_finite()
                || !p.end_s.is_finite()
                || !p.size_deg.is_finite()
            {
                return err(format!(
                    "push {p:?}: limb must be < {LIMB_COUNT}, times and size finite"
                ));
            }
        }
        Ok(())
    }

    /// The steady bends limb `limb` can hold with neither wire above
    /// `t_max_c` and no push: `(most negative, most positive)`.
    ///
    /// Activation rises with temperature, so the extremes put one wire at
    /// the hottest it can settle at (`t_max_c`, or its full-duty
    /// equilibrium if that is lower) and the other at its ambient.
    pub fn reachable_range_deg(&self, limb: usize, t_max_c: f64) -> (f64, f64) {
        let l = &self.limbs[limb];
        let act_hot_cold = |w: usize, other: usize| {
            let hot = self.wires[w].true_thermal().full_duty_c().min(t_max_c);
            let cold = self.wires[other].true_thermal().ambient_c();
            self.wires[w].activation.at(hot) - self.wires[other].activation.at(cold)
        };
        let (p, m) = (plus_wire(limb), minus_wire(limb));
        let most_positive = l.max_bend_deg * act_hot_cold(p, m) - l.gravity_deg;
        let most_negative = -l.max_bend_deg * act_hot_cold(m, p) - l.gravity_deg;
        (most_negative, most_positive)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wire_restated_against_another_model_is_the_same_true_wire() {
        let wire = WireParams {
            a2_mismatch: 0.1,
            tau_mismatch: -0.2,
            ambient_offset_c: 2.5,
            ..PlantParams::horton_default().wires[4]
        };
        // A calibrated model at another step than the wire's own, near but
        // not at the truth: 3 % low in heating rate, 5 % short in tau.
        let truth = wire.true_thermal().rediscretize(0.02);
        assert_ne!(truth.dt_s, wire.thermal.dt_s, "premise: another step");
        let tau_s = truth.tau_s() * 0.95;
        let a1 = (-0.02 / tau_s).exp();
        let rate = |m: &WireThermal| m.a2 / ((1.0 - m.a1) * m.tau_s());
        let calibrated = WireThermal::from_parts(
            a1,
            0.97 * rate(&truth) * tau_s * (1.0 - a1),
            (truth.ambient_c() + 0.4) * (1.0 - a1),
            0.02,
        );
        let restated = wire.restated_against(calibrated).unwrap();
        assert_eq!(restated.thermal, calibrated);
        let (want, got) = (truth, restated.true_thermal());
        assert!((want.a1 - got.a1).abs() < 1e-12, "{want:?} vs {got:?}");
        assert!((want.a2 / got.a2 - 1.0).abs() < 1e-9, "{want:?} vs {got:?}");
        assert!((want.a3 / got.a3 - 1.0).abs() < 1e-9, "{want:?} vs {got:?}");
        // The truth against the calibrated model: 1/0.97 the heating rate,
        // 1/0.95 the time constant, 0.4 C cooler.
        assert!((restated.a2_mismatch - (1.0 / 0.97 - 1.0)).abs() < 1e-9);
        assert!((restated.tau_mismatch - (1.0 / 0.95 - 1.0)).abs() < 1e-9);
        assert!((restated.ambient_offset_c + 0.4).abs() < 1e-9);
        assert_eq!(restated.sensor_lag_s, wire.sensor_lag_s);
        // A model without a time constant cannot carry the mismatch.
        let memoryless = WireThermal::from_parts(0.0, 1.0, 25.0, 0.02);
        assert_eq!(wire.restated_against(memoryless), None);
    }

    #[test]
    fn default_is_valid_and_has_the_briefs_thermal_numbers() {
        let p = PlantParams::horton_default();
        p.validate().unwrap();
        for w in &p.wires {
            let t = w.true_thermal();
            assert!((t.tau_s() - 3.0).abs() < 1e-9);
            assert!((t.ambient_c() - 25.0).abs() < 1e-9);
            assert!((t.full_duty_c() - 160.0).abs() < 1e-9);
        }
    }

    #[test]
    fn validate_names_the_offender() {
        let mut p = PlantParams::horton_default();
        p.wires[4].a2_mismatch = -1.0;
        assert!(p.validate().unwrap_err().0.contains("L3+"));
        let mut p = PlantParams::horton_default();
        p.limbs[3].tau_s = 0.0;
        assert!(p.validate().unwrap_err().0.contains("S1"));
        let mut p = PlantParams::horton_default();
        p.wires[9].activation.transition_width_c = f64::NAN;
        assert!(p.validate().unwrap_err().0.contains("S2-"));
        let mut p = PlantParams::horton_default();
        p.pushes.push(Push {
            start_s: 0.0,
            end_s: 1.0,
            limb: 5,
            size_deg: 1.0,
        });
        assert!(p.validate().is_err());
        let mut p = PlantParams::horton_default();
        p.step_s = 0.0;
        assert!(p.validate().unwrap_err().0.contains("step_s"));
    }

    /// Interface 1 of this round: `tau' = tau (1 + tau_mismatch)`,
    /// `b' = b (1 + a2_mismatch)`, `T_a' = T_a + ambient_offset_c`; so the
    /// true equilibria are `T_a'` and `T_a' + b' tau'`.
    #[test]
    fn true_plant_has_the_interfaces_time_constant_rate_and_equilibria() {
        let p = PlantParams::horton_default();
        let n = p.wires[0].thermal;
        let (tau, ta) = (n.tau_s(), n.ambient_c());
        let b = n.a2 / ((1.0 - n.a1) * tau);
        for (ma, mt, off) in [
            (0.1, -0.1, 3.0),
            (-0.1, 0.1, -3.0),
            (0.0, 0.25, 0.0),
            (0.05, 0.0, 1.5),
        ] {
            let w = WireParams {
                a2_mismatch: ma,
                tau_mismatch: mt,
                ambient_offset_c: off,
                ..p.wires[0]
            };
            let t = w.true_thermal();
            assert!(t.is_valid());
            assert_eq!(t.dt_s, n.dt_s);
            let (tau2, b2) = (tau * (1.0 + mt), b * (1.0 + ma));
            assert!(
                (t.tau_s() - tau2).abs() < 1e-9,
                "{ma} {mt}: tau {}",
                t.tau_s()
            );
            assert!((t.ambient_c() - (ta + off)).abs() < 1e-9);
            assert!((t.full_duty_c() - (ta + off + b2 * tau2)).abs() < 1e-9);
            // The heating rate from ambient at full duty, from one step.
            let rate = (t.step(t.ambient_c(), 1.0) - t.ambient_c()) / n.dt_s;
            // One step of dt heats by b (1 - e^(-x))/x, x = dt / tau, ~ b (1 - x / 2).
            assert!((rate / b2 - 1.0).abs() < n.dt_s / tau2, "{rate} vs {b2}");
        }
    }

    #[test]
    fn mismatch_scales_a2_only() {
        let mut p = PlantParams::horton_default();
        p.wires[0].a2_mismatch = 0.1;
        let (n, t) = (p.wires[0].thermal, p.wires[0].true_thermal());
        assert!((t.a2 - 1.1 * n.a2).abs() < 1e-15);
        assert_eq!((t.a1, t.a3), (n.a1, n.a3));
        // Full duty heats 10% further above ambient.
        assert!((t.full_duty_c() - (25.0 + 1.1 * 135.0)).abs() < 1e-9);
    }
}
