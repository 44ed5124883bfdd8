//! The true plant's parameters, and the default simulated Horton.

use std::fmt;

use horton_msgs::{LIMB_COUNT, LIMB_NAMES, SMA_COUNT, SMA_NAMES, minus_wire, plus_wire};

use crate::activation::Activation;
use crate::push::Push;
use crate::thermal::WireThermal;

/// One wire of the true plant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WireParams {
    /// The nominal model (what the supervisor's config says).
    pub thermal: WireThermal,
    /// Relative mismatch of the true `a2` from the nominal one: the real
    /// wire heats with `a2 (1 + a2_mismatch)` (0.1 = 10% faster than the
    /// supervisor thinks). Must be > -1.
    pub a2_mismatch: f64,
    pub activation: Activation,
}

impl WireParams {
    /// The model the plant really integrates.
    pub fn true_thermal(&self) -> WireThermal {
        WireThermal {
            a2: self.thermal.a2 * (1.0 + self.a2_mismatch),
            ..self.thermal
        }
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
    /// No mismatch, no pushes, 1 ms step.
    pub fn horton_default() -> Self {
        let thermal = WireThermal::from_physical(TAU_S, AMBIENT_C, FULL_DUTY_C, FIT_DT_S);
        let wire = WireParams {
            thermal,
            a2_mismatch: 0.0,
            activation: ACTIVATION,
        };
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
            if !(p.a2_mismatch.is_finite() && p.a2_mismatch > -1.0) {
                return err(format!(
                    "wire {name}: a2_mismatch = {} must be > -1",
                    p.a2_mismatch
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
