//! The robot's clock, unwrapped.

/// Extends the robot's wrapping 32-bit `micros()` (it wraps every
/// 2^32 us = 71.6 min) into a monotonic 64-bit count.
///
/// Each reading is taken to be at most one wrap after the previous one, which
/// holds for any stream of frames closer than 71 minutes apart. A reading
/// "before" the previous one is therefore a wrap, never a step back: after a
/// robot reboot (its clock restarts near 0) call [`reset`](Self::reset),
/// e.g. when a hello arrives, or the reboot reads as a jump forward.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct McuClock {
    last_raw_us: Option<u32>,
    extended_us: u64,
}

impl McuClock {
    pub const fn new() -> Self {
        Self {
            last_raw_us: None,
            extended_us: 0,
        }
    }

    /// The extended time of `raw_us`. The first reading maps to itself.
    pub fn extend(&mut self, raw_us: u32) -> u64 {
        self.extended_us = match self.last_raw_us {
            None => raw_us as u64,
            Some(last) => self.extended_us + raw_us.wrapping_sub(last) as u64,
        };
        self.last_raw_us = Some(raw_us);
        self.extended_us
    }

    /// The last extended time, if any reading came.
    pub fn last_us(&self) -> Option<u64> {
        self.last_raw_us.map(|_| self.extended_us)
    }

    /// Forgets the history: the next reading maps to itself again.
    pub fn reset(&mut self) {
        *self = Self::new();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_through_wraps() {
        let mut c = McuClock::new();
        assert_eq!(c.last_us(), None);
        assert_eq!(c.extend(u32::MAX - 9), u32::MAX as u64 - 9);
        assert_eq!(c.extend(u32::MAX), u32::MAX as u64);
        assert_eq!(c.extend(5), (1u64 << 32) + 5);
        assert_eq!(c.extend(5), (1u64 << 32) + 5, "a repeat does not advance");
        assert_eq!(c.extend(1 << 31), (1u64 << 32) + (1 << 31));
        assert_eq!(c.extend(3), (2u64 << 32) + 3);
        assert_eq!(c.last_us(), Some((2u64 << 32) + 3));
    }

    #[test]
    fn ten_ms_steps_over_two_wraps_are_monotonic_and_exact() {
        let mut c = McuClock::new();
        let start = u32::MAX as u64 - 25_000;
        let mut prev = 0;
        for k in 0..900_000u64 {
            let true_us = start + k * 10_000;
            let got = c.extend(true_us as u32);
            assert_eq!(got, true_us);
            assert!(got >= prev);
            prev = got;
        }
        assert!(prev > 2 << 32);
    }

    #[test]
    fn reset_forgets() {
        let mut c = McuClock::new();
        c.extend(4_000_000_000);
        c.reset();
        assert_eq!(c.extend(100), 100);
    }
}
