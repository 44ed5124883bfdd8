//! What the declared uncertainty costs: the gate in closed loop with the
//! NOMINAL plant (the model itself, an exact thermocouple reading in
//! centi-degrees as the protocol carries it, frames taking their wire time),
//! every wire asked for full duty from ambient. The hottest steady true
//! temperature is how close to `T_max` the robust bound lets a wire work;
//! `T_max` minus it is the margin the uncertainty (and gamma) costs.

use horton_msgs::{
    PoseCommand, SMA_COUNT, SMA_NAMES, SensorSample, VALID_ALL_ANGLES, VALID_ALL_TEMPS,
};

use crate::bound::SupervisorLimits;
use crate::gate::Supervisor;
use crate::model::ThermalModel;

/// How long the closed loop runs, and the tail over which it is steady
/// (the default wires' time constants are about 3 s).
pub const RUN_S: f64 = 40.0;
pub const STEADY_TAIL_S: f64 = 10.0;
/// The plant's integration step.
const PLANT_STEP_S: f64 = 0.0005;

/// One wire's row.
#[derive(Debug, Clone, PartialEq)]
pub struct WireConservatism {
    pub index: usize,
    pub name: &'static str,
    /// The nominal wire's ambient (its temperature at zero duty).
    pub ambient_c: f64,
    /// The hottest true temperature over the last [`STEADY_TAIL_S`].
    pub steady_c: f64,
    /// The hottest true temperature over the whole run.
    pub peak_c: f64,
    /// `T_max - steady_c`.
    pub margin_c: f64,
}

impl WireConservatism {
    /// The bound leaves the wire practically no duty: a full request heats
    /// it by less than 1 C.
    pub fn unusable(&self) -> bool {
        // NaN counts as unusable.
        self.steady_c.partial_cmp(&(self.ambient_c + 1.0)) != Some(core::cmp::Ordering::Greater)
    }
}

/// Runs the closed loop for every wire at the sensor period `period_s`;
/// None when the configuration fails verification.
pub fn conservatism(
    models_at_fit_dt: &[ThermalModel; SMA_COUNT],
    limits: &SupervisorLimits,
    period_s: f64,
) -> Option<Vec<WireConservatism>> {
    let mut sup = Supervisor::new(*models_at_fit_dt, *limits, true).ok()?;
    let plant = models_at_fit_dt.map(|m| m.rediscretize(PLANT_STEP_S));
    let ambient: [f64; SMA_COUNT] =
        core::array::from_fn(|i| models_at_fit_dt[i].ambient_c().unwrap_or(f64::NAN));
    let mut temps = ambient;
    let mut peak = ambient;
    let mut steady = [f64::NEG_INFINITY; SMA_COUNT];
    // (arrival time, duties) of commands not yet at the robot, in order.
    let mut pending: Vec<(f64, [f32; SMA_COUNT])> = Vec::new();
    let mut applied = [0.0f32; SMA_COUNT];
    let delay_s = limits.sensor_wire_s + limits.command_wire_s;
    let request = PoseCommand {
        duty: [1.0; SMA_COUNT],
        ..PoseCommand::zero()
    };
    let steps = (RUN_S / PLANT_STEP_S).round() as u64;
    let per_sample = ((period_s / PLANT_STEP_S).round() as u64).max(1);
    for step in 0..steps {
        let t_s = step as f64 * PLANT_STEP_S;
        if step.is_multiple_of(per_sample) {
            let k = step / per_sample;
            let stamp_ns = ((t_s + limits.sensor_wire_s) * 1e9) as u64;
            let sample = SensorSample {
                seq: k,
                stamp_ns,
                mcu_time_us: (t_s * 1e6) as u64,
                temperature_c: temps.map(|t| ((t * 100.0).round() / 100.0) as f32),
                valid: VALID_ALL_TEMPS | VALID_ALL_ANGLES,
                ..SensorSample::invalid()
            };
            let cmd = sup.gate(
                &sample,
                Some(&PoseCommand {
                    sensor_seq: k,
                    ..request
                }),
                stamp_ns,
            );
            pending.push((t_s + delay_s, cmd.duty));
        }
        while pending.first().is_some_and(|(at, _)| *at <= t_s + 1e-12) {
            applied = pending.remove(0).1;
        }
        for i in 0..SMA_COUNT {
            temps[i] = plant[i].step(temps[i], f64::from(applied[i]));
            peak[i] = peak[i].max(temps[i]);
            if t_s >= RUN_S - STEADY_TAIL_S {
                steady[i] = steady[i].max(temps[i]);
            }
        }
    }
    Some(
        (0..SMA_COUNT)
            .map(|i| WireConservatism {
                index: i,
                name: SMA_NAMES[i],
                ambient_c: ambient[i],
                steady_c: steady[i],
                peak_c: peak[i],
                margin_c: limits.t_max_c - steady[i],
            })
            .collect(),
    )
}
