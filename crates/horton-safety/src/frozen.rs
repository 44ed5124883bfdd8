//! Frozen-thermocouple detection for one wire (docs/ARCHITECTURE.md section 5): a
//! reading that stays bit-identical while the wire's model, run from that
//! reading with the duties the supervisor really issued, says it should have
//! moved. A wire idling at ambient with zero duty does not move in the model,
//! so its constant reading is not flagged. A missing reading (NaN, out of
//! range) does not restart the watch: a stuck value that comes back after a
//! blip is still the same stuck value. Detection only: the bound's safety
//! while a reading may be stuck comes from the envelope
//! (crates/horton-safety/src/envelope.rs), which ignores repeated readings.

use crate::model::ThermalModel;

/// The reading being watched.
#[derive(Debug, Clone, Copy)]
struct Watch {
    bits: u32,
    reading_c: f64,
    /// The sensor stamp at which this exact reading first appeared.
    since_ns: u64,
    /// The model's temperature, started at the reading.
    predicted_c: f64,
    /// Once frozen, the wire stays frozen until the reading changes (else the
    /// zero duty would let the prediction relax back and re-enable the wire).
    latched: bool,
}

#[derive(Debug, Clone)]
pub(crate) struct FrozenDetector {
    model: ThermalModel,
    hold_s: f64,
    window_s: f64,
    threshold_c: f64,
    watch: Option<Watch>,
}

impl FrozenDetector {
    /// `model` at any step (it is rediscretized to each elapsed interval).
    pub(crate) fn new(model: ThermalModel, hold_s: f64, window_s: f64, threshold_c: f64) -> Self {
        FrozenDetector {
            model,
            hold_s,
            window_s,
            threshold_c,
            watch: None,
        }
    }

    /// Runs the prediction over `elapsed_s` during which the supervisor's
    /// last command `duty` stood. The robot drops a command after `hold_s`,
    /// so the duty heats for at most that long and the rest is unpowered.
    pub(crate) fn advance(&mut self, elapsed_s: f64, duty: f64) {
        let Some(w) = self.watch.as_mut() else { return };
        let powered_s = elapsed_s.min(self.hold_s);
        for (span_s, u) in [(powered_s, duty), (elapsed_s - powered_s, 0.0)] {
            if span_s > 0.0 {
                w.predicted_c = self.model.rediscretize(span_s).step(w.predicted_c, u);
            }
        }
    }

    /// Takes a valid reading stamped `stamp_ns`; true if it is frozen.
    pub(crate) fn observe(&mut self, reading_c: f32, stamp_ns: u64) -> bool {
        let bits = reading_c.to_bits();
        match self.watch.as_mut() {
            Some(w) if w.bits == bits && stamp_ns >= w.since_ns => {
                let held_s = (stamp_ns - w.since_ns) as f64 / 1e9;
                if held_s >= self.window_s && (w.predicted_c - w.reading_c).abs() > self.threshold_c
                {
                    w.latched = true;
                }
                w.latched
            }
            _ => {
                self.watch = Some(Watch {
                    bits,
                    reading_c: f64::from(reading_c),
                    since_ns: stamp_ns,
                    predicted_c: f64::from(reading_c),
                    latched: false,
                });
                false
            }
        }
    }

    #[cfg(test)]
    pub(crate) fn predicted_c(&self) -> Option<f64> {
        self.watch.map(|w| w.predicted_c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn detector() -> FrozenDetector {
        FrozenDetector::new(
            ThermalModel::from_physical(3.0, 25.0, 160.0, 0.01),
            0.02,
            0.5,
            3.0,
        )
    }

    #[test]
    fn prediction_follows_the_issued_duty_and_the_hold() {
        let mut d = detector();
        assert!(!d.observe(25.0, 0));
        // 10 ms at full duty from ambient: 135 (1 - exp(-0.01/3)) ~ 0.449 C.
        d.advance(0.01, 1.0);
        let want = 25.0 + 135.0 * (1.0 - (-0.01f64 / 3.0).exp());
        assert!((d.predicted_c().unwrap() - want).abs() < 1e-9);
        // A 1 s gap: the duty only counts for hold_s, then the wire cools.
        let before = d.predicted_c().unwrap();
        d.advance(1.0, 1.0);
        let m = ThermalModel::from_physical(3.0, 25.0, 160.0, 0.01);
        let want = m
            .rediscretize(0.98)
            .step(m.rediscretize(0.02).step(before, 1.0), 0.0);
        assert!((d.predicted_c().unwrap() - want).abs() < 1e-9);
    }

    #[test]
    fn ambient_idle_is_not_frozen_but_a_stuck_heated_wire_is() {
        let mut idle = detector();
        let mut heated = detector();
        for k in 0..200u64 {
            assert!(!idle.observe(25.0, k * 10 * MS), "idle flagged at {k}");
            idle.advance(0.01, 0.0);
            let frozen = heated.observe(25.0, k * 10 * MS);
            // Full duty from 25 C: over 3 C after ~0.07 s, but the window is 0.5 s.
            assert_eq!(frozen, k >= 50, "heated at step {k}");
            heated.advance(0.01, 1.0);
        }
    }

    #[test]
    fn frozen_latches_until_the_reading_changes() {
        let mut d = detector();
        for k in 0..=50u64 {
            d.observe(25.0, k * 10 * MS);
            d.advance(0.01, 1.0);
        }
        assert!(d.observe(25.0, 510 * MS));
        // Zero duty for a long time: the model relaxes back to ~25 C, yet the
        // reading is still the same and still untrusted.
        d.advance(100.0, 0.0);
        assert!((d.predicted_c().unwrap() - 25.0).abs() < 0.1);
        assert!(d.observe(25.0, 600 * MS));
        // A different reading clears it.
        assert!(!d.observe(25.25, 610 * MS));
    }
}
