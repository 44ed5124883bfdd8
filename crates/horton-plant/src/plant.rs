//! Integration of the true plant under the duty the robot holds.
//!
//! Each step of `dt_s` is split into fine steps of `params.step_s` (plus a
//! shorter last one if `dt_s` is not a multiple). Over each fine step:
//! - every wire's temperature moves by its thermal model rediscretized to
//!   that step, exact for the held duty;
//! - every thermocouple bead's temperature follows its wire with a
//!   first-order lag (`sensor_lag_s`), also exact over the step: the bead
//!   sees the wire's exponential approach to its equilibrium, a two-state
//!   linear system with a closed-form solution;
//! - every limb's target bend is computed from the temperatures at the
//!   start of the fine step and the pushes active at that instant,
//!   `max_bend (act(T+) - act(T-)) - gravity + push`, and the bend moves
//!   toward it by the exact first-order lag for a held target.

use horton_msgs::{LIMB_COUNT, SMA_COUNT, minus_wire, plus_wire};

use crate::params::{PlantParams, PlantParamsError};
use crate::push::push_offset_deg;
use crate::thermal::WireThermal;

/// What a MOSFET can do with a requested duty: clamp to [0, 1]; NaN is 0.
pub fn clamp_duty(duty: f32) -> f64 {
    if duty.is_nan() {
        0.0
    } else {
        f64::from(duty).clamp(0.0, 1.0)
    }
}

/// One step of a bead's lag behind its wire, for a held duty: with `y` the
/// wire's and `x` the bead's distance from the wire's equilibrium,
/// `y(h) = y0 a1` and `x(h) = decay x0 + cross y0`, where for a wire time
/// constant `tau` and a lag `tau_l`: `decay = exp(-h / tau_l)`,
/// `cross = tau / (tau - tau_l) (exp(-h / tau) - decay)`, or
/// `(h / tau_l) decay` when the two are equal.
#[derive(Debug, Clone, Copy, PartialEq)]
struct BeadStep {
    /// `None`: no lag, the bead is the wire.
    lag: Option<(f64, f64)>,
}

impl BeadStep {
    fn new(wire_fine: &WireThermal, lag_s: f64) -> Self {
        if lag_s <= 0.0 {
            return Self { lag: None };
        }
        let h = wire_fine.dt_s;
        let decay = (-h / lag_s).exp();
        let tau = if wire_fine.a1 > 0.0 {
            wire_fine.tau_s()
        } else {
            0.0
        };
        let cross = if (tau - lag_s).abs() <= 1e-9 * lag_s {
            h / lag_s * decay
        } else {
            tau / (tau - lag_s) * (wire_fine.a1 - decay)
        };
        Self {
            lag: Some((decay, cross)),
        }
    }
}

#[derive(Debug, Clone)]
pub struct Plant {
    params: PlantParams,
    /// The true thermal models at the fine step.
    fine: [WireThermal; SMA_COUNT],
    fine_beads: [BeadStep; SMA_COUNT],
    /// `exp(-step_s / tau_s)` per limb.
    fine_lag: [f64; LIMB_COUNT],
    temps_c: [f64; SMA_COUNT],
    /// Each thermocouple bead's temperature (what a perfect amplifier reads).
    sensor_temps_c: [f64; SMA_COUNT],
    angles_deg: [f64; LIMB_COUNT],
    applied: [f64; SMA_COUNT],
}

impl Plant {
    /// A plant at rest: every wire (and bead) at its true ambient, every
    /// limb at its `initial_angle_deg`.
    pub fn new(params: PlantParams) -> Result<Self, PlantParamsError> {
        params.validate()?;
        let h = params.step_s;
        let fine = params.wires.map(|w| w.true_thermal().rediscretize(h));
        let fine_beads = bead_steps(&params, &fine);
        let fine_lag = params.limbs.map(|l| (-h / l.tau_s).exp());
        let temps_c = params.wires.map(|w| w.true_thermal().ambient_c());
        let angles_deg = params.limbs.map(|l| l.initial_angle_deg);
        Ok(Self {
            params,
            fine,
            fine_beads,
            fine_lag,
            temps_c,
            sensor_temps_c: temps_c,
            angles_deg,
            applied: [0.0; SMA_COUNT],
        })
    }

    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// Hold `duty` (clamped to [0, 1], NaN as 0) for `dt_s`, starting at
    /// simulated time `t_s`. A `dt_s` that is not positive and finite does
    /// nothing.
    pub fn step(&mut self, duty: &[f32; SMA_COUNT], dt_s: f64, t_s: f64) {
        self.applied = duty.map(clamp_duty);
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return;
        }
        let h = self.params.step_s;
        let ratio = dt_s / h;
        let whole = ratio.round();
        // A dt that is a whole number of fine steps up to rounding takes
        // exactly that many; otherwise the remainder is one shorter step.
        let (n, rest_s) = if (ratio - whole).abs() <= 1e-9 * ratio.max(1.0) {
            (whole as u64, 0.0)
        } else {
            let n = ratio.floor();
            (n as u64, dt_s - n * h)
        };
        let fine = self.fine;
        let beads = self.fine_beads;
        let lag = self.fine_lag;
        for i in 0..n {
            self.advance(&fine, &beads, &lag, t_s + i as f64 * h);
        }
        if rest_s > 0.0 {
            let models = self
                .params
                .wires
                .map(|w| w.true_thermal().rediscretize(rest_s));
            let beads = bead_steps(&self.params, &models);
            let lag = self.params.limbs.map(|l| (-rest_s / l.tau_s).exp());
            self.advance(&models, &beads, &lag, t_s + n as f64 * h);
        }
    }

    fn advance(
        &mut self,
        models: &[WireThermal; SMA_COUNT],
        beads: &[BeadStep; SMA_COUNT],
        lag: &[f64; LIMB_COUNT],
        t_s: f64,
    ) {
        let target = self.target_angles_deg(t_s);
        for (w, m) in models.iter().enumerate() {
            let u = self.applied[w];
            let t0 = self.temps_c[w];
            self.temps_c[w] = m.step(t0, u);
            self.sensor_temps_c[w] = match beads[w].lag {
                None => self.temps_c[w],
                Some((decay, cross)) => {
                    let eq = m.equilibrium_c(u);
                    eq + decay * (self.sensor_temps_c[w] - eq) + cross * (t0 - eq)
                }
            };
        }
        for j in 0..LIMB_COUNT {
            self.angles_deg[j] = target[j] + (self.angles_deg[j] - target[j]) * lag[j];
        }
    }

    /// The bend each limb is heading for at `t_s`, from the present
    /// temperatures: `max_bend (act(T+) - act(T-)) - gravity + push`.
    pub fn target_angles_deg(&self, t_s: f64) -> [f64; LIMB_COUNT] {
        std::array::from_fn(|j| {
            let l = &self.params.limbs[j];
            let act = |w: usize| self.params.wires[w].activation.at(self.temps_c[w]);
            l.max_bend_deg * (act(plus_wire(j)) - act(minus_wire(j))) - l.gravity_deg
                + push_offset_deg(&self.params.pushes, j, t_s)
        })
    }

    /// True wire temperatures.
    pub fn temps_c(&self) -> [f64; SMA_COUNT] {
        self.temps_c
    }

    /// Each thermocouple bead's temperature: the wire's, lagged by its
    /// `sensor_lag_s` (the same as [`temps_c`](Self::temps_c) without lag).
    pub fn sensor_temps_c(&self) -> [f64; SMA_COUNT] {
        self.sensor_temps_c
    }

    /// The true ambient of each wire (its unpowered equilibrium).
    pub fn ambient_c(&self) -> [f64; SMA_COUNT] {
        self.params.wires.map(|w| w.true_thermal().ambient_c())
    }

    /// True bending angles theta.
    pub fn angles_deg(&self) -> [f64; LIMB_COUNT] {
        self.angles_deg
    }

    /// The bend sensor's tip angle, `alpha = 2 theta` under constant
    /// curvature (the driver converts back).
    pub fn tip_angle_deg(&self) -> [f64; LIMB_COUNT] {
        self.angles_deg.map(|a| 2.0 * a)
    }

    /// The duties held during the last step, after clamping.
    pub fn applied_duty(&self) -> [f64; SMA_COUNT] {
        self.applied
    }

    /// Overwrite the temperatures (tests, or a scenario starting warm);
    /// each bead is put at its wire's temperature, as after a long hold.
    pub fn set_temps_c(&mut self, temps_c: [f64; SMA_COUNT]) {
        self.temps_c = temps_c;
        self.sensor_temps_c = temps_c;
    }

    /// Overwrite the beads' temperatures alone.
    pub fn set_sensor_temps_c(&mut self, sensor_temps_c: [f64; SMA_COUNT]) {
        self.sensor_temps_c = sensor_temps_c;
    }

    /// Overwrite the bending angles.
    pub fn set_angles_deg(&mut self, angles_deg: [f64; LIMB_COUNT]) {
        self.angles_deg = angles_deg;
    }
}

fn bead_steps(params: &PlantParams, models: &[WireThermal; SMA_COUNT]) -> [BeadStep; SMA_COUNT] {
    std::array::from_fn(|w| BeadStep::new(&models[w], params.wires[w].sensor_lag_s))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bead with lag `tau_l` on a wire with time constant `tau`, stepped
    /// from ambient to full duty: the closed form of the two-state system,
    /// `x(t) = T_eq + (T0 - T_eq) (tau e^(-t/tau) - tau_l e^(-t/tau_l)) / (tau - tau_l)`.
    fn bead_closed_form_c(t0: f64, eq: f64, tau: f64, tau_l: f64, t: f64) -> f64 {
        eq + (t0 - eq) * (tau * (-t / tau).exp() - tau_l * (-t / tau_l).exp()) / (tau - tau_l)
    }

    #[test]
    fn lagged_sensor_step_response_matches_the_closed_form() {
        let mut p = PlantParams::horton_default();
        for (w, lag) in [(0, 0.1), (1, 0.5), (2, 0.0)] {
            p.wires[w].sensor_lag_s = lag;
        }
        // Wire 3: lag equal to the wire's own tau (the degenerate case).
        p.wires[3].sensor_lag_s = p.wires[3].true_thermal().tau_s();
        let m = p.wires[0].true_thermal();
        let (t0, eq, tau) = (m.ambient_c(), m.full_duty_c(), m.tau_s());
        let mut plant = Plant::new(p).unwrap();
        let mut odd = plant.clone();
        let full = [1.0f32; SMA_COUNT];
        let mut t = 0.0;
        let mut worst_lag_c: f64 = 0.0;
        for k in 0..2000 {
            plant.step(&full, 0.001, k as f64 * 0.001);
            t += 0.001;
            let s = plant.sensor_temps_c();
            let w = plant.temps_c();
            for (wire, lag) in [(0, 0.1), (1, 0.5)] {
                let want = bead_closed_form_c(t0, eq, tau, lag, t);
                assert!(
                    (s[wire] - want).abs() < 1e-9,
                    "wire {wire} at {t}: {} vs {want}",
                    s[wire]
                );
                // A heating bead reads below its wire, never above.
                assert!(s[wire] < w[wire]);
            }
            assert_eq!(s[2], w[2], "no lag: the bead is the wire");
            let want3 = eq + (t0 - eq) * (1.0 + t / tau) * (-t / tau).exp();
            assert!((s[3] - want3).abs() < 1e-9, "equal lags at {t}");
            worst_lag_c = worst_lag_c.max(w[0] - s[0]);
        }
        // Heating at ~45 C/s, a 0.1 s lag reads ~4.5 C behind at first.
        assert!(worst_lag_c > 3.0 && worst_lag_c < 5.0, "{worst_lag_c}");
        // Whatever the step, the same bead temperature.
        for k in 0..160 {
            odd.step(&full, 0.0125, k as f64 * 0.0125);
        }
        for w in 0..SMA_COUNT {
            assert!(
                (odd.sensor_temps_c()[w] - plant.sensor_temps_c()[w]).abs() < 1e-9,
                "wire {w}"
            );
        }
    }
}
