//! The robot's own bound (protocol version 2): the model frame the host sends
//! in the handshake, how the host builds it from the supervisor's models and
//! limits (with crates/horton-safety's bound), and how a robot evaluates it
//! from its own fresh reading. The firmware's C twin is
//! firmware/src/onboard.c; both evaluate the same f32 expression.
//!
//! # Why coefficients, not the models
//!
//! The robust bound `robust_u_max` over a fixed horizon `H` is, on each side
//! of the box's hot ambient, an affine function of the temperature the wire
//! starts from (crates/horton-safety/src/uncertainty.rs, `upper_step`). The
//! host evaluates horton-safety's own code at the robot's horizon and sends
//! the two lines per wire; the robot does two multiply-adds in f32, no `exp`
//! and no second implementation of the box on an 8-bit MCU that could drift
//! from the supervisor's. The robot cannot check a model any better than
//! coefficients, so nothing is lost; the frame is CRC-checked like every
//! other, and a frame with a non-finite or negative-slope line is refused.

use horton_msgs::SMA_COUNT;
use horton_safety::{SupervisorLimits, ThermalModel, WireBox, f32_at_most, robust_u_max};

use crate::fixed_point::{DUTY_FULL_SCALE, FIXED_INVALID};

/// f32 numbers per wire in the model frame.
pub const WIRE_BOUND_FLOATS: usize = 5;

/// Longest horizon a model frame may state, ms.
pub const HORIZON_MS_MAX: u16 = 1000;

/// One wire's bound as two lines in the reading `T` (C, as the robot reads
/// it): `u_max = k0 - k1 T`, the `hot` line where `T >= switch_c`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WireBound {
    pub switch_c: f32,
    pub hot_k0: f32,
    pub hot_k1: f32,
    pub cold_k0: f32,
    pub cold_k1: f32,
}

/// Host -> robot (type `0x83`, version 2): the bound every duty is capped
/// with, valid for `horizon_ms` after the reading it was computed from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelFrame {
    /// The robot zeroes every output when its newest caps rest on readings
    /// older than this.
    pub horizon_ms: u16,
    pub wires: [WireBound; SMA_COUNT],
}

/// The robot's horizon for its own period: two periods, so that one period
/// the loop skips (firmware/README.md) does not zero the outputs.
pub fn horizon_ms_for_period(period_ms: u16) -> u16 {
    period_ms.saturating_mul(2).min(HORIZON_MS_MAX)
}

/// How much hotter than its reading a wire may be, as the robot's bound
/// takes it: the declared reading error `reading_c`.
///
/// Not the thermocouple's lag (`sensor_lag_s`): a memoryless bound would
/// have to assume the wire heating at the box's full-duty rate, `lag *
/// b_hi` (5 C for the default profile's 0.1 s), and would then hold every
/// wire 5 C below where the supervisor's envelope (which follows the wire
/// through its model) safely holds it. So the robot's bound is exact for a
/// thermocouple that follows its wire, and behind a lagging one a wire may
/// pass `T_max` by up to the lag times its heating rate when the host sends
/// raw full duty (PROTOCOL.md "Model", limits). The supervisor covers the
/// lag; this gate is the second line.
pub fn reading_offset_c(_wire: &WireBox, limits: &SupervisorLimits) -> f64 {
    limits.uncertainty.reading_c
}

/// The reference: horton-safety's robust bound over `horizon_s` from the
/// hottest the wire can be given reading `t_c`. Not clamped.
pub fn reference_u_max(wire: &WireBox, limits: &SupervisorLimits, horizon_s: f64, t_c: f64) -> f64 {
    robust_u_max(
        wire,
        horizon_s,
        limits.t_bound_c(),
        limits.gamma,
        t_c + reading_offset_c(wire, limits),
    )
}

/// `f32` at least `x` (the slope rounds up so the line never rises).
fn f32_at_least(x: f64) -> f32 {
    -f32_at_most(-x)
}

impl WireBound {
    /// The two lines of [`reference_u_max`] for this wire.
    pub fn new(wire: &WireBox, limits: &SupervisorLimits, horizon_s: f64) -> WireBound {
        let off = reading_offset_c(wire, limits);
        let tb = limits.t_bound_c();
        let g = limits.gamma;
        // u_max(T_hi) = (Tb - a3 - a1 (1-g) Tb)/a2 - (a1 g / a2) T_hi, T_hi = T + off.
        let line = |m: ThermalModel| {
            let k1 = m.a1 * g / m.a2;
            let k0 = (tb - m.a3 - m.a1 * (1.0 - g) * tb) / m.a2 - k1 * off;
            (f32_at_most(k0), f32_at_least(k1))
        };
        let (hot_k0, hot_k1) = line(wire.upper_step(horizon_s, wire.ambient_hi_c));
        let (cold_k0, cold_k1) = line(wire.upper_step(horizon_s, wire.ambient_hi_c - 1.0));
        WireBound {
            switch_c: (wire.ambient_hi_c - off) as f32,
            hot_k0,
            hot_k1,
            cold_k0,
            cold_k1,
        }
    }

    /// The bound at reading `t_c`, in f32 exactly as firmware/src/onboard.c.
    pub fn u_max(&self, t_c: f32) -> f32 {
        if t_c >= self.switch_c {
            self.hot_k0 - self.hot_k1 * t_c
        } else {
            self.cold_k0 - self.cold_k1 * t_c
        }
    }

    /// The cap in duty counts for a reading in 0.01 C (as the sensor frame
    /// carries it): [`WireBound::u_max`] less one count (more than the f32
    /// evaluation's error, see PROTOCOL.md), floored, in
    /// `0..=DUTY_FULL_SCALE`; 0 for an invalid reading.
    pub fn cap_counts(&self, centi_c: i16) -> u16 {
        if centi_c == FIXED_INVALID {
            return 0;
        }
        let t_c = f32::from(centi_c) / 100.0;
        let c = self.u_max(t_c) * DUTY_FULL_SCALE as f32 - 1.0;
        if c >= DUTY_FULL_SCALE as f32 {
            DUTY_FULL_SCALE
        } else if c > 0.0 {
            c as u16
        } else {
            0
        }
    }

    fn floats(&self) -> [f32; WIRE_BOUND_FLOATS] {
        [
            self.switch_c,
            self.hot_k0,
            self.hot_k1,
            self.cold_k0,
            self.cold_k1,
        ]
    }

    fn from_floats(f: [f32; WIRE_BOUND_FLOATS]) -> WireBound {
        WireBound {
            switch_c: f[0],
            hot_k0: f[1],
            hot_k1: f[2],
            cold_k0: f[3],
            cold_k1: f[4],
        }
    }
}

impl ModelFrame {
    /// The frame for a robot of period `period_ms`, from the supervisor's
    /// models (as fitted) and limits; `None` if a model has no box (the
    /// supervisor's `verify` refuses such a config first).
    pub fn from_supervisor(
        models_at_fit_dt: &[ThermalModel; SMA_COUNT],
        limits: &SupervisorLimits,
        period_ms: u16,
    ) -> Option<ModelFrame> {
        let horizon_ms = horizon_ms_for_period(period_ms);
        let horizon_s = f64::from(horizon_ms) / 1000.0;
        let mut wires = [WireBound::from_floats([0.0; WIRE_BOUND_FLOATS]); SMA_COUNT];
        for (w, m) in wires.iter_mut().zip(models_at_fit_dt) {
            *w = WireBound::new(&WireBox::new(m, &limits.uncertainty)?, limits, horizon_s);
        }
        let frame = ModelFrame { horizon_ms, wires };
        frame.is_usable().then_some(frame)
    }

    /// What a robot checks before it accepts the frame: a horizon in
    /// `1..=HORIZON_MS_MAX`, every number finite, every slope `>= 0`.
    pub fn is_usable(&self) -> bool {
        (1..=HORIZON_MS_MAX).contains(&self.horizon_ms)
            && self.wires.iter().all(|w| {
                w.floats().iter().all(|x| x.is_finite()) && w.hot_k1 >= 0.0 && w.cold_k1 >= 0.0
            })
    }

    pub(crate) fn floats(&self) -> [[f32; WIRE_BOUND_FLOATS]; SMA_COUNT] {
        self.wires.map(|w| w.floats())
    }

    pub(crate) fn from_parts(horizon_ms: u16, f: [[f32; WIRE_BOUND_FLOATS]; SMA_COUNT]) -> Self {
        ModelFrame {
            horizon_ms,
            wires: f.map(WireBound::from_floats),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use horton_safety::Uncertainty;

    fn horton() -> ThermalModel {
        ThermalModel::from_physical(3.0, 25.0, 160.0, 0.01)
    }

    fn limits() -> SupervisorLimits {
        SupervisorLimits {
            uncertainty: Uncertainty {
                a2_rel: 0.1,
                tau_rel: 0.1,
                ambient_c: 3.0,
                reading_c: 0.5,
                sensor_lag_s: 0.02,
                link_latency_s: 0.0,
                rest_spread_c: None,
            },
            ..SupervisorLimits::default()
        }
    }

    #[test]
    fn the_lines_are_horton_safetys_bound() {
        let l = limits();
        let bx = WireBox::new(&horton(), &l.uncertainty).unwrap();
        let w = WireBound::new(&bx, &l, 0.02);
        for t in [
            -10.0f32, 0.0, 20.0, 27.0, 28.0, 29.0, 50.0, 85.0, 89.0, 95.0, 200.0,
        ] {
            let want = reference_u_max(&bx, &l, 0.02, f64::from(t));
            let got = f64::from(w.u_max(t));
            assert!((got - want).abs() < 1e-4, "T {t}: {got} vs {want}");
        }
    }

    #[test]
    fn at_the_cap_the_hot_corner_stays_below_t_max() {
        let l = limits();
        let bx = WireBox::new(&horton(), &l.uncertainty).unwrap();
        let w = WireBound::new(&bx, &l, 0.02);
        for centi in [6000i16, 8000, 8800, 8840] {
            let u = f64::from(w.cap_counts(centi)) / 1e4;
            assert!(u > 0.0, "{centi}: a cap to test");
            let hot = f64::from(centi) / 100.0 + reading_offset_c(&bx, &l);
            assert!(bx.upper(0.02, hot, u) <= 90.0, "T {centi}");
        }
        assert_eq!(w.cap_counts(FIXED_INVALID), 0);
        assert_eq!(w.cap_counts(12000), 0);
        assert_eq!(w.cap_counts(-2000), DUTY_FULL_SCALE);
    }

    #[test]
    fn a_frame_for_the_config_is_usable_and_bad_numbers_are_not() {
        let l = limits();
        let f = ModelFrame::from_supervisor(&[horton(); SMA_COUNT], &l, 10).unwrap();
        assert_eq!(f.horizon_ms, 20);
        assert!(f.is_usable());
        let mut bad = f;
        bad.wires[3].hot_k0 = f32::NAN;
        assert!(!bad.is_usable());
        let mut bad = f;
        bad.wires[9].cold_k1 = -1.0;
        assert!(!bad.is_usable());
        let mut bad = f;
        bad.horizon_ms = 0;
        assert!(!bad.is_usable());
    }
}
