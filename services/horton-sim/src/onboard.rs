//! The robot's own bound (protocol version 2), as the firmware applies it
//! (firmware/src/main.c, `cap_wire`; the bound itself is
//! crates/horton-protocol/src/onboard.rs, the same f32 expression as
//! firmware/src/onboard.c):
//!
//! - no model frame yet: every cap is 0, nothing is driven;
//! - a model frame: the caps from the latest reading at once (which keeps
//!   its age);
//! - each sensor reading the robot sends sets its wire's cap (in counts);
//!   a duty in force above it comes down at once, a command is cut to it;
//! - the caps are good for the frame's horizon after that reading: past it,
//!   every output is zero until the next reading (checked at step
//!   boundaries like the hold: zeroed at the last boundary before it lapses).
//!
//! Version 1 caps nothing.

use horton_msgs::SMA_COUNT;
use horton_protocol::{DUTY_FULL_SCALE, ModelFrame, PROTOCOL_VERSION_1, SensorFrame};

#[derive(Debug, Clone, PartialEq)]
pub struct OnboardGate {
    enabled: bool,
    model: Option<ModelFrame>,
    caps: [u16; SMA_COUNT],
    /// The reading the caps rest on.
    capped_at_ns: Option<u64>,
    /// The latest reading (a new model is applied to it at once).
    last: Option<(u64, SensorFrame)>,
    models_taken: u64,
    cuts: u64,
    expiries: u64,
}

impl OnboardGate {
    /// The gate of a robot speaking `protocol_version`.
    pub fn new(protocol_version: u8) -> Self {
        let enabled = protocol_version > PROTOCOL_VERSION_1;
        Self {
            enabled,
            model: None,
            caps: [if enabled { 0 } else { DUTY_FULL_SCALE }; SMA_COUNT],
            capped_at_ns: None,
            last: None,
            models_taken: 0,
            cuts: 0,
            expiries: 0,
        }
    }

    /// A valid model frame arrived: it replaces the old one, applied at
    /// once to the latest reading (caps 0 without one).
    pub fn take_model(&mut self, model: ModelFrame) {
        if !self.enabled {
            return;
        }
        self.model = Some(model);
        self.caps = [0; SMA_COUNT];
        self.capped_at_ns = None;
        self.models_taken += 1;
        if let Some((t_ns, frame)) = self.last {
            self.on_reading(t_ns, &frame);
        }
    }

    /// Whether a valid model frame is held (sensor frames say so in bit 15).
    pub fn holds_model(&self) -> bool {
        self.model.is_some()
    }

    /// The readings of a sensor frame sampled at `t_ns` set the caps.
    pub fn on_reading(&mut self, t_ns: u64, frame: &SensorFrame) {
        self.last = Some((t_ns, *frame));
        let Some(m) = &self.model else {
            return;
        };
        for (i, cap) in self.caps.iter_mut().enumerate() {
            let centi = if frame.temp_valid(i) {
                frame.temperature_centi_c[i]
            } else {
                horton_protocol::FIXED_INVALID
            };
            *cap = m.wires[i].cap_counts(centi);
        }
        self.capped_at_ns = Some(t_ns);
    }

    /// `counts` cut to the caps (all zero if the caps have lapsed at `t_ns`).
    pub fn cut(&mut self, t_ns: u64, counts: [u16; SMA_COUNT]) -> [u16; SMA_COUNT] {
        if !self.enabled {
            return counts;
        }
        if !self.fresh_at(t_ns) {
            return [0; SMA_COUNT];
        }
        std::array::from_fn(|i| {
            if counts[i] > self.caps[i] {
                self.cuts += 1;
                self.caps[i]
            } else {
                counts[i]
            }
        })
    }

    /// Whether the boundary at `boundary_ns` followed by a step of `step_ns`
    /// must zero every output because the caps lapse within it (counted
    /// once per lapse by the caller's non-zero check).
    pub fn must_zero(&self, boundary_ns: u64, step_ns: u64) -> bool {
        self.enabled && !self.fresh_at(boundary_ns + step_ns)
    }

    /// Counts a lapse that zeroed a non-zero duty.
    pub fn count_expiry(&mut self) {
        self.expiries += 1;
    }

    /// (model frames taken, duties cut, lapses that zeroed a duty).
    pub fn counts(&self) -> (u64, u64, u64) {
        (self.models_taken, self.cuts, self.expiries)
    }

    fn fresh_at(&self, t_ns: u64) -> bool {
        match (&self.model, self.capped_at_ns) {
            (Some(m), Some(at)) => t_ns < at + u64::from(m.horizon_ms) * 1_000_000,
            _ => false,
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use horton_protocol::WireBound;

    const MS: u64 = 1_000_000;

    /// A model frame for tests (also services/horton-sim/src/lockstep.rs's).
    pub(crate) fn model() -> ModelFrame {
        // u_max = 20 - 0.25 T above 25 C: 0 at 80 C, 0.25 at 79 C.
        ModelFrame {
            horizon_ms: 20,
            wires: [WireBound {
                switch_c: 25.0,
                hot_k0: 20.0,
                hot_k1: 0.25,
                cold_k0: 30.0,
                cold_k1: 0.5,
            }; SMA_COUNT],
        }
    }

    fn reading(t_c: f32) -> SensorFrame {
        SensorFrame::from_readings(0, 0, &[t_c; SMA_COUNT], &[0.0; 5])
    }

    #[test]
    fn nothing_is_driven_without_a_model_and_its_first_reading() {
        let mut g = OnboardGate::new(2);
        assert_eq!(g.cut(0, [10_000; SMA_COUNT]), [0; SMA_COUNT]);
        g.take_model(model());
        assert!(g.holds_model());
        assert_eq!(g.cut(MS, [10_000; SMA_COUNT]), [0; SMA_COUNT]);
        g.on_reading(2 * MS, &reading(79.0));
        assert_eq!(g.cut(3 * MS, [10_000; SMA_COUNT]), [2499; SMA_COUNT]);
        assert_eq!(g.cut(3 * MS, [1000; SMA_COUNT]), [1000; SMA_COUNT]);
    }

    #[test]
    fn a_model_after_a_reading_applies_to_it_with_its_age() {
        let mut g = OnboardGate::new(2);
        g.on_reading(0, &reading(79.0));
        g.take_model(model());
        assert_eq!(g.cut(5 * MS, [10_000; SMA_COUNT]), [2499; SMA_COUNT]);
        // The reading is from t = 0: the caps lapse 20 ms after it.
        assert_eq!(g.cut(20 * MS, [10_000; SMA_COUNT]), [0; SMA_COUNT]);
    }

    #[test]
    fn caps_lapse_after_the_horizon_and_version_1_caps_nothing() {
        let mut g = OnboardGate::new(2);
        g.take_model(model());
        g.on_reading(0, &reading(40.0));
        assert!(!g.must_zero(18 * MS, MS));
        assert!(g.must_zero(19 * MS, MS));
        assert_eq!(g.cut(20 * MS, [5000; SMA_COUNT]), [0; SMA_COUNT]);
        let mut v1 = OnboardGate::new(1);
        v1.take_model(model());
        assert!(!v1.holds_model());
        assert_eq!(v1.cut(0, [7000; SMA_COUNT]), [7000; SMA_COUNT]);
        assert!(!v1.must_zero(0, MS));
    }

    #[test]
    fn an_invalid_reading_caps_its_wire_at_zero() {
        let mut g = OnboardGate::new(2);
        g.take_model(model());
        let mut f = reading(40.0);
        f.valid &= !1;
        g.on_reading(0, &f);
        let out = g.cut(MS, [10_000; SMA_COUNT]);
        assert_eq!(out[0], 0);
        assert_eq!(out[1], 10_000);
    }
}
