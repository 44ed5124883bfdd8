//! The supervisor's per-wire duty bound `u_max` (docs/ARCHITECTURE.md section 4), the
//! limits it works with, and the one rounding rule for handing it on as f32.

use crate::model::ThermalModel;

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
}

impl SupervisorLimits {
    /// The longest time between the measurement a duty rests on and the end
    /// of that duty's application: the sample may be `sensor_age_max_s` old
    /// when the duty is computed, and the robot holds it up to `hold_s`.
    pub fn bound_horizon_s(&self) -> f64 {
        self.sensor_age_max_s + self.hold_s
    }

    /// The temperature the bound actually aims at: `t_max_c - margin_c`.
    pub fn t_bound_c(&self) -> f64 {
        self.t_max_c - self.margin_c
    }
}

impl Default for SupervisorLimits {
    /// The simulated Horton's defaults: `T_max` 90 C, gamma 0.2, no margin,
    /// 20 ms hold and sensor age, a [-20, 400] C thermocouple, frozen after
    /// 0.5 s when the model says 3 C.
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
    }
}
