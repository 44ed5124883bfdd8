//! Integration of the true plant under the duty the robot holds.
//!
//! Each step of `dt_s` is split into fine steps of `params.step_s` (plus a
//! shorter last one if `dt_s` is not a multiple). Over each fine step:
//! - every wire's temperature moves by its thermal model rediscretized to
//!   that step, exact for the held duty;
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

#[derive(Debug, Clone)]
pub struct Plant {
    params: PlantParams,
    /// The true thermal models at the fine step.
    fine: [WireThermal; SMA_COUNT],
    /// `exp(-step_s / tau_s)` per limb.
    fine_lag: [f64; LIMB_COUNT],
    temps_c: [f64; SMA_COUNT],
    angles_deg: [f64; LIMB_COUNT],
    applied: [f64; SMA_COUNT],
}

impl Plant {
    /// A plant at rest: every wire at its ambient, every limb at its
    /// `initial_angle_deg`.
    pub fn new(params: PlantParams) -> Result<Self, PlantParamsError> {
        params.validate()?;
        let h = params.step_s;
        let fine = params.wires.map(|w| w.true_thermal().rediscretize(h));
        let fine_lag = params.limbs.map(|l| (-h / l.tau_s).exp());
        let temps_c = params.wires.map(|w| w.true_thermal().ambient_c());
        let angles_deg = params.limbs.map(|l| l.initial_angle_deg);
        Ok(Self {
            params,
            fine,
            fine_lag,
            temps_c,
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
        let lag = self.fine_lag;
        for i in 0..n {
            self.advance(&fine, &lag, t_s + i as f64 * h);
        }
        if rest_s > 0.0 {
            let models = self
                .params
                .wires
                .map(|w| w.true_thermal().rediscretize(rest_s));
            let lag = self.params.limbs.map(|l| (-rest_s / l.tau_s).exp());
            self.advance(&models, &lag, t_s + n as f64 * h);
        }
    }

    fn advance(&mut self, models: &[WireThermal; SMA_COUNT], lag: &[f64; LIMB_COUNT], t_s: f64) {
        let target = self.target_angles_deg(t_s);
        for (w, m) in models.iter().enumerate() {
            self.temps_c[w] = m.step(self.temps_c[w], self.applied[w]);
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

    /// Overwrite the temperatures (tests, or a scenario starting warm).
    pub fn set_temps_c(&mut self, temps_c: [f64; SMA_COUNT]) {
        self.temps_c = temps_c;
    }

    /// Overwrite the bending angles.
    pub fn set_angles_deg(&mut self, angles_deg: [f64; LIMB_COUNT]) {
        self.angles_deg = angles_deg;
    }
}
