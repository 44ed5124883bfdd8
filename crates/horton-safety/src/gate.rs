//! The gate: the one place in the project that builds a [`SafeCommand`].
//!
//! The rule, per wire i, for the latest sensor sample and the pose
//! controller's request v (docs/ARCHITECTURE.md sections 4 and 5; the argument is in
//! crates/horton-safety/SAFETY_PROOF.md):
//!
//! 1. A request that is missing, NaN or infinite counts as 0.
//! 2. The envelope `[lo, hi]` of the wire's TRUE temperature at the
//!    measurement runs on with the duties issued and every plant of the
//!    declared box, and takes the reading if it is fresh and agrees
//!    (crates/horton-safety/src/envelope.rs). At rest, with `rest_spread_c`
//!    declared, the ten readings are checked against each other
//!    (crates/horton-safety/src/rest.rs).
//! 3. `T_arrival` = the hottest the wire can be when this command arrives:
//!    `hi` run over `in_flight_s` with the largest duty still in force.
//! 4. `u_max_i` = the box's bound over `hold_s` from `T_arrival`, aiming at
//!    `T_max - margin_c` with the gamma contraction (`robust_u_max`).
//! 5. `duty_i = clamp(min(v, u_max_i), 0, 1)`, rounded down to f32.
//! 6. Zero for every wire if there is no request, the sample is stale, or the
//!    supervisor is disarmed or emergency-stopped (latched until `arm`).
//! 7. Zero for wire i if its reading is invalid, NaN, out of the sensor's
//!    range, frozen, distrusted by the envelope, or disagreed with the other
//!    wires at the last check at rest.

use horton_msgs::{
    FAULT_ALL_ZEROED, FAULT_DISARMED, FAULT_ESTOP, FAULT_NO_POSE_CMD, FAULT_REQUEST_NON_FINITE,
    FAULT_REQUEST_OUT_OF_RANGE, FAULT_SENSOR_STALE, FAULT_TEMP_FROZEN, FAULT_TEMP_IMPLAUSIBLE,
    FAULT_TEMP_NAN, FAULT_TEMP_OUT_OF_RANGE, PoseCommand, SMA_COUNT, SafeCommand, SensorSample,
    SupervisorState, fault_wire_bit, limited_bit,
};

use crate::bound::{SupervisorLimits, f32_at_most, robust_u_max};
use crate::envelope::{IssuedDuties, WireEnvelope};
use crate::frozen::FrozenDetector;
use crate::model::ThermalModel;
use crate::rest::{REST_UNPOWERED_S, RestCheck};
use crate::uncertainty::WireBox;
use crate::verify::{VerifyReport, verify};

/// The safety supervisor's state: the models at the bound's horizon, the
/// limits, the envelopes and frozen detectors, the duties issued, the output
/// sequence and the arm state.
#[derive(Debug, Clone)]
pub struct Supervisor {
    models: [ThermalModel; SMA_COUNT],
    limits: SupervisorLimits,
    envelopes: [WireEnvelope; SMA_COUNT],
    frozen: [FrozenDetector; SMA_COUNT],
    /// None unless the uncertainty declares `rest_spread_c`.
    rest: Option<RestCheck>,
    issued: IssuedDuties,
    /// When the last command was issued, and its duties (for the frozen detectors).
    last_issued: Option<(u64, [f32; SMA_COUNT])>,
    state: SupervisorState,
    /// Rule 3's temperature per wire at the last gate, unrounded.
    arrival_c: [f64; SMA_COUNT],
    seq: u64,
    armed: bool,
    estopped: bool,
}

impl Supervisor {
    /// A supervisor for `models_at_fit_dt` (as fitted) under `limits`, or the
    /// verification report if the configuration fails [`verify`].
    #[allow(clippy::result_large_err)] // built once at start-up; the report is the useful error
    pub fn new(
        models_at_fit_dt: [ThermalModel; SMA_COUNT],
        limits: SupervisorLimits,
        armed: bool,
    ) -> Result<Supervisor, VerifyReport> {
        let report = verify(&models_at_fit_dt, &limits);
        if !report.passes() {
            return Err(report);
        }
        // verify() passed: every wire has a box.
        let boxes = models_at_fit_dt
            .map(|m| WireBox::new(&m, &limits.uncertainty).expect("verified models have a box"));
        let rest = limits.uncertainty.rest_spread_c.map(|spread_c| {
            RestCheck::new(
                spread_c,
                limits.uncertainty.reading_c + crate::envelope::READING_RESOLUTION_C,
                models_at_fit_dt.map(|m| m.ambient_c().expect("verified models have an ambient")),
                boxes.map(|b| b.tau_hi_s),
            )
        });
        Ok(Supervisor {
            models: core::array::from_fn(|i| report.wires[i].model),
            rest,
            envelopes: boxes.map(|b| WireEnvelope::new(b, &limits)),
            issued: IssuedDuties::new(&limits),
            state: SupervisorState::empty(),
            arrival_c: [f64::NAN; SMA_COUNT],
            limits,
            frozen: models_at_fit_dt.map(|m| {
                FrozenDetector::new(
                    m,
                    limits.hold_s,
                    limits.frozen_window_s,
                    limits.frozen_threshold_c,
                )
            }),
            last_issued: None,
            seq: 0,
            armed,
            estopped: false,
        })
    }

    /// Arms the supervisor and clears a latched emergency stop.
    pub fn arm(&mut self) {
        self.armed = true;
        self.estopped = false;
    }
    pub fn disarm(&mut self) {
        self.armed = false;
    }
    /// Zeroes every wire until [`Supervisor::arm`] is called.
    pub fn estop(&mut self) {
        self.estopped = true;
        self.armed = false;
    }
    pub fn is_armed(&self) -> bool {
        self.armed && !self.estopped
    }
    pub fn is_estopped(&self) -> bool {
        self.estopped
    }
    pub fn limits(&self) -> &SupervisorLimits {
        &self.limits
    }
    /// The models at the bound's horizon, as the gate uses them.
    pub fn models(&self) -> &[ThermalModel; SMA_COUNT] {
        &self.models
    }

    /// Gates `request` (None: no fresh pose command) against `sensor`, the
    /// latest sample, at time `now_ns`. Every output duty is finite and in
    /// [0, 1]. `u_max` is reported as computed (it may lie outside [0, 1]),
    /// rounded down to f32, and is 0 for a wire whose reading is not trusted.
    /// `limited` bit i: the request was above `u_max` and the bound set the
    /// duty (never set on a wire zeroed for another reason).
    pub fn gate(
        &mut self,
        sensor: &SensorSample,
        request: Option<&PoseCommand>,
        now_ns: u64,
    ) -> SafeCommand {
        let readings = self.read_temperatures(sensor, now_ns);

        let mut faults = 0;
        if request.is_none() {
            faults |= FAULT_NO_POSE_CMD;
        }
        // A stamp in the future counts as age 0.
        let age_s = now_ns.saturating_sub(sensor.stamp_ns) as f64 / 1e9;
        if age_s > self.limits.sensor_age_max_s {
            faults |= FAULT_SENSOR_STALE;
        }
        if self.estopped {
            faults |= FAULT_ESTOP | FAULT_DISARMED;
        } else if !self.armed {
            faults |= FAULT_DISARMED;
        }
        let all_zero = faults & FAULT_ALL_ZEROED != 0;

        let requested = request.map_or([f32::NAN; SMA_COUNT], |r| r.duty);
        let mut duty = [0.0f32; SMA_COUNT];
        let mut bounds = [0.0f32; SMA_COUNT];
        let mut limited = 0;
        for i in 0..SMA_COUNT {
            // Non-finite first: f32::min and f64::min return the other operand on NaN.
            let v = if requested[i].is_finite() {
                if !(0.0..=1.0).contains(&requested[i]) {
                    faults |= FAULT_REQUEST_OUT_OF_RANGE;
                }
                f64::from(requested[i])
            } else {
                if request.is_some() {
                    faults |= FAULT_REQUEST_NON_FINITE;
                }
                0.0
            };
            let t_arrival_c = self.arrival_bound_c(i, now_ns);
            let bound = robust_u_max(
                self.envelopes[i].wire(),
                self.limits.hold_s,
                self.limits.t_bound_c(),
                self.limits.gamma,
                t_arrival_c,
            );
            self.state.bound_temp_c[i] = t_arrival_c as f32;
            self.arrival_c[i] = t_arrival_c;
            if let Err(why) = readings[i] {
                faults |= fault_wire_bit(i) | why;
                self.state.u_max[i] = 0.0;
                continue;
            }
            bounds[i] = f32_at_most(bound);
            self.state.u_max[i] = bounds[i];
            if all_zero {
                continue;
            }
            if v > bound {
                limited |= limited_bit(i);
            }
            let cut = if v <= bound { v } else { bound };
            // NaN-proof clamp to [0, 1]: a NaN bound gives 0.
            duty[i] = f32_at_most(if cut >= 0.0 { cut.min(1.0) } else { 0.0 });
        }

        self.issued.record(now_ns, duty);
        self.last_issued = Some((now_ns, duty));
        let seq = self.seq;
        self.seq = self.seq.wrapping_add(1);
        self.state.seq = seq;
        self.state.stamp_ns = now_ns;
        self.state.sensor_seq = sensor.seq;
        SafeCommand {
            seq,
            stamp_ns: now_ns,
            sensor_seq: sensor.seq,
            duty,
            u_max: bounds,
            requested,
            limited,
            faults,
        }
    }

    /// The box of true plants of wire `i`.
    pub fn wire_box(&self, i: usize) -> &WireBox {
        self.envelopes[i].wire()
    }

    /// The temperature each wire's bound was computed at by the last
    /// [`Supervisor::gate`] (rule 3), unrounded.
    pub fn arrival_c(&self) -> &[f64; SMA_COUNT] {
        &self.arrival_c
    }

    /// What the last [`Supervisor::gate`] saw and decided, per wire.
    pub fn state(&self) -> &SupervisorState {
        &self.state
    }

    /// Rule 3: the hottest wire `i` can be when a command issued at `now_ns`
    /// arrives: the envelope's `hi` run over `in_flight_s` under the largest
    /// duty that may be in force meanwhile (the path is monotone, so its
    /// ends bound it).
    fn arrival_bound_c(&self, i: usize, now_ns: u64) -> f64 {
        let env = &self.envelopes[i];
        let at_ns = env.at_ns().unwrap_or(now_ns);
        let in_flight_s = self.limits.in_flight_s() + crate::envelope::TIMING_SLACK_S;
        let u_in_flight = self.issued.max_in_force(i, at_ns, now_ns);
        let hi = env.hi_c();
        hi.max(env.wire().upper(in_flight_s, hi, u_in_flight))
    }

    /// Each wire's trusted reading, or the fault bit saying why it is not.
    /// Runs the envelopes and the frozen detectors forward over the duties
    /// issued since the last call; a missing reading resets neither.
    fn read_temperatures(
        &mut self,
        sensor: &SensorSample,
        now_ns: u64,
    ) -> [Result<f64, u32>; SMA_COUNT] {
        if let Some((then_ns, duty)) = self.last_issued {
            let elapsed_s = now_ns.saturating_sub(then_ns) as f64 / 1e9;
            for (det, &u) in self.frozen.iter_mut().zip(&duty) {
                det.advance(elapsed_s, f64::from(u));
            }
        }
        // The driver stamps a frame's (earliest) arrival: the wire measured
        // one frame time before.
        let measured_ns = sensor
            .stamp_ns
            .saturating_sub((self.limits.sensor_wire_s * 1e9) as u64);
        let l = self.limits;
        let mut suspect = 0;
        let mut distrusted = 0;
        let mut out: [Result<f64, u32>; SMA_COUNT] = core::array::from_fn(|i| {
            let env = &mut self.envelopes[i];
            let from_ns = env.at_ns().unwrap_or(measured_ns);
            let u_lo = self.issued.min_in_force(i, from_ns, measured_ns);
            let u_hi = self.issued.max_in_force(i, from_ns, measured_ns);
            env.advance(measured_ns, u_lo, u_hi);
            let t = sensor.temperature_c[i];
            let why = if !sensor.temperature_valid(i) || t.is_nan() {
                Some(FAULT_TEMP_NAN)
            } else if !(l.temp_min_c..=l.temp_max_c).contains(&f64::from(t)) {
                Some(FAULT_TEMP_OUT_OF_RANGE)
            } else {
                None
            };
            let seen = env.observe(why.is_none().then_some(t), measured_ns, u_lo, u_hi);
            self.state.residual_c[i] = seen.residual_c as f32;
            self.state.envelope_lo_c[i] = env.lo_c() as f32;
            self.state.envelope_hi_c[i] = env.hi_c() as f32;
            if seen.suspect {
                suspect |= 1 << i;
            }
            if seen.distrusted {
                distrusted |= 1 << i;
            }
            if let Some(why) = why {
                return Err(why);
            }
            if self.frozen[i].observe(t, sensor.stamp_ns) {
                Err(FAULT_TEMP_FROZEN)
            } else if seen.distrusted {
                Err(FAULT_TEMP_IMPLAUSIBLE)
            } else {
                Ok(f64::from(t))
            }
        });
        if let Some(rest) = self.rest.as_mut() {
            let rest_from_ns = measured_ns.saturating_sub((REST_UNPOWERED_S * 1e9) as u64);
            // Not from the issued duties' entries: they reach back only two
            // horizons, so a wire powered 0.2 s ago looked unpowered for 2 s.
            let unpowered = self.issued.unpowered_since(rest_from_ns);
            // Every reading that is there, whatever else the other rules say
            // of it: the check compares thermocouples, not verdicts.
            let readings = core::array::from_fn(|i| {
                let t = sensor.temperature_c[i];
                (sensor.temperature_valid(i)
                    && (l.temp_min_c..=l.temp_max_c).contains(&f64::from(t)))
                .then_some(t)
            });
            rest.observe(measured_ns, readings, unpowered);
            for (i, wire) in out.iter_mut().enumerate() {
                if rest.disagrees(i) {
                    distrusted |= 1 << i;
                    if wire.is_ok() {
                        *wire = Err(FAULT_TEMP_IMPLAUSIBLE);
                    }
                }
            }
        }
        self.state.suspect = suspect;
        self.state.distrusted = distrusted;
        out
    }
}
