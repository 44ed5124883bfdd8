//! The supervisor's per-wire duty bound `u_max` (docs/ARCHITECTURE.md section 4), the
//! limits it works with, and the one rounding rule for handing it on as f32.

use crate::model::ThermalModel;
use crate::uncertainty::{Uncertainty, WireBox};

/// The largest duty that keeps the wire at or below `t_max_c` one step of
/// `model` after the reading `t_c`, with the paper's setpoint adjustment:
///
/// `u_max(T) = ( T_max - a3 - a1 ((1 - gamma) T_max + gamma T) ) / a2`
///
/// so that at the bound `T(k+1) - T_max = (1 - gamma) a1 (T(k) - T_max)`.
///
/// Not clamped: the value may lie above 1 (a cool wire) or below 0 (a wire
/// above its bound); the gate clamps the duty to [0, 1]. `model` must be the
/// model at the bound's horizon (see [`SupervisorLimits::bound_horizon_s`]).
pub fn u_max(model: &ThermalModel, t_max_c: f64, gamma: f64, t_c: f64) -> f64 {
    (t_max_c - model.a3 - model.a1 * ((1.0 - gamma) * t_max_c + gamma * t_c)) / model.a2
}

/// [`u_max`] robust to the declared box: the largest duty that keeps every
/// plant of `wire` at or below `t_bound_c` over `hold_s` from a temperature
/// of at most `t_arrival_c` (with the gamma contraction of [`u_max`], taken
/// on the box's hottest flow; see crates/horton-safety/src/uncertainty.rs
/// and the proof in crates/horton-safety/SAFETY_PROOF.md).
pub fn robust_u_max(
    wire: &WireBox,
    hold_s: f64,
    t_bound_c: f64,
    gamma: f64,
    t_arrival_c: f64,
) -> f64 {
    u_max(
        &wire.upper_step(hold_s, t_arrival_c),
        t_bound_c,
        gamma,
        t_arrival_c,
    )
}

/// `x` as the largest f32 that is `<= x` (rounding toward minus infinity),
/// so that a bound handed on as f32 is never looser than the f64 math.
/// NaN stays NaN.
pub fn f32_at_most(x: f64) -> f32 {
    let y = x as f32;
    if f64::from(y) > x { y.next_down() } else { y }
}

/// The numbers the supervisor works with besides the wire models.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupervisorLimits {
    /// The wire temperature that must never be exceeded.
    pub t_max_c: f64,
    /// The fraction of the one-step control the bound allows, in (0, 1).
    pub gamma: f64,
    /// Lowers the bound's `T_max` to cover thermocouple lag (>= 0).
    pub margin_c: f64,
    /// The robot zeroes every output this long after the last valid command.
    pub hold_s: f64,
    /// A sensor sample older than this is stale and every wire is zeroed.
    pub sensor_age_max_s: f64,
    /// The thermocouple's valid range: a reading outside
    /// `[temp_min_c, temp_max_c]` is invalid.
    pub temp_min_c: f64,
    pub temp_max_c: f64,
    /// A reading that stays bit-identical this long while the model says it
    /// should have moved is frozen.
    pub frozen_window_s: f64,
    /// How far the model must say the wire moved for a frozen reading to count.
    pub frozen_threshold_c: f64,
    /// The plant, sensor and link uncertainty the bound must cover.
    pub uncertainty: Uncertainty,
    /// A sensor frame's time on the wire at the robot's baud rate.
    pub sensor_wire_s: f64,
    /// A command frame's time on the wire.
    pub command_wire_s: f64,
}

impl SupervisorLimits {
    /// The longest time from a measurement to the arrival at the robot of
    /// the command computed from it: the frame's wire time and latency, the
    /// sample's age when gated (the driver re-checks it when it writes), the
    /// command's wire time and latency.
    pub fn in_flight_s(&self) -> f64 {
        self.sensor_age_max_s
            + self.sensor_wire_s
            + self.command_wire_s
            + 2.0 * self.uncertainty.link_latency_s
    }

    /// The longest time between the measurement a duty rests on and the end
    /// of that duty's application: [`SupervisorLimits::in_flight_s`], then
    /// the robot holds it up to `hold_s`.
    pub fn bound_horizon_s(&self) -> f64 {
        self.in_flight_s() + self.hold_s
    }

    /// The temperature the bound actually aims at: `t_max_c - margin_c`.
    pub fn t_bound_c(&self) -> f64 {
        self.t_max_c - self.margin_c
    }
}

impl Default for SupervisorLimits {
    /// The simulated Horton's defaults: `T_max` 90 C, gamma 0.2, no margin,
    /// 20 ms hold and sensor age, a [-20, 400] C thermocouple, frozen after
    /// 0.5 s when the model says 3 C; no uncertainty and an instant link.
    fn default() -> Self {
        SupervisorLimits {
            t_max_c: 90.0,
            gamma: 0.2,
            margin_c: 0.0,
            hold_s: 0.02,
            sensor_age_max_s: 0.02,
            temp_min_c: -20.0,
            temp_max_c: 400.0,
            frozen_window_s: 0.5,
            frozen_threshold_c: 3.0,
            uncertainty: Uncertainty::default(),
            sensor_wire_s: 0.0,
            command_wire_s: 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn u_max_matches_the_worked_formula() {
        let m = ThermalModel {
            a1: 0.9,
            a2: 2.0,
            a3: 1.0,
            dt_s: 0.04,
        };
        // (90 - 1 - 0.9 (0.8 * 90 + 0.2 * 50)) / 2 = (89 - 73.8) / 2
        assert!((u_max(&m, 90.0, 0.2, 50.0) - 7.6).abs() < 1e-12);
        // At T_max the bound holds the wire exactly at T_max.
        let at = u_max(&m, 90.0, 0.2, 90.0);
        assert!((m.step(90.0, at) - 90.0).abs() < 1e-12);
        // Above the bound it is negative (the gate clamps it to 0).
        assert!(u_max(&m, 90.0, 0.2, 200.0) < 0.0);
    }

    #[test]
    fn the_robust_bound_is_u_max_on_the_exact_model_without_uncertainty() {
        let m = ThermalModel::from_physical(3.0, 25.0, 160.0, 0.01);
        let bx = WireBox::new(&m, &Uncertainty::default()).unwrap();
        for t in [30.0, 70.0, 89.5] {
            let want = u_max(&m.rediscretize(0.02), 90.0, 0.2, t);
            assert!((robust_u_max(&bx, 0.02, 90.0, 0.2, t) - want).abs() < 1e-9);
        }
        // With uncertainty the bound is lower, and holds the hot corner.
        let u = Uncertainty {
            a2_rel: 0.1,
            tau_rel: 0.1,
            ambient_c: 3.0,
            ..Uncertainty::default()
        };
        let bx = WireBox::new(&m, &u).unwrap();
        let r = robust_u_max(&bx, 0.02, 90.0, 0.2, 89.0);
        assert!(r < u_max(&m.rediscretize(0.02), 90.0, 0.2, 89.0));
        assert!(bx.upper(0.02, 89.0, r) <= 90.0);
    }

    #[test]
    fn f32_at_most_never_rounds_up() {
        // 0.1 rounds up to the nearest f32; the rule takes the one below.
        assert!(f64::from(0.1f64 as f32) > 0.1);
        let y = f32_at_most(0.1);
        assert!(f64::from(y) <= 0.1);
        assert_eq!(y, (0.1f64 as f32).next_down());
        // Exactly representable values pass through.
        assert_eq!(f32_at_most(0.5), 0.5);
        assert_eq!(f32_at_most(-0.25), -0.25);
        // Negative values round toward minus infinity too.
        assert!(f64::from(f32_at_most(-0.1)) <= -0.1);
        // Beyond f32's range: the largest finite value, never infinity.
        assert_eq!(f32_at_most(1e300), f32::MAX);
        assert!(f32_at_most(f64::NAN).is_nan());
    }

    #[test]
    fn horizon_and_bound() {
        let l = SupervisorLimits {
            margin_c: 2.5,
            ..SupervisorLimits::default()
        };
        assert!((l.bound_horizon_s() - 0.04).abs() < 1e-15);
        assert_eq!(l.t_bound_c(), 87.5);
        let l = SupervisorLimits {
            sensor_wire_s: 0.004,
            command_wire_s: 0.003,
            uncertainty: Uncertainty {
                link_latency_s: 0.001,
                rest_spread_c: None,
                ..Uncertainty::default()
            },
            ..l
        };
        assert!((l.in_flight_s() - 0.029).abs() < 1e-15);
        assert!((l.bound_horizon_s() - 0.049).abs() < 1e-15);
    }
}
