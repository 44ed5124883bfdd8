//! The rest check: a thermocouple that disagrees with the others at rest.
//!
//! A constant offset is invisible to the envelope (crates/horton-safety/src/envelope.rs):
//! a wire that reads 2 C cold heats and cools exactly like a wire whose
//! ambient is 2 C lower, and the box allows that ambient. What tells them
//! apart is that the ten wires share one room. When the declared uncertainty
//! says so (`rest_spread_c`: at rest the wires' true ambients, each taken
//! against its own model's `T_a`, lie within this span of each other), the
//! supervisor compares them whenever the robot is at rest:
//!
//! 1. At rest: no wire may have been powered for [`REST_UNPOWERED_S`] (from
//!    the duties the supervisor issued), and over the last [`REST_WINDOW_S`]
//!    every wire's mean reading in the second half differs from the first
//!    half's by at most [`REST_FLAT_C`]. A wire still cooling at that rate
//!    is at most `settle_c = REST_FLAT_C / (REST_WINDOW_S / 2) * tau_hi` above
//!    its ambient.
//! 2. Each wire's excess `x_i` = its mean reading over the window minus its
//!    model's `T_a`. The room is the median `m` of the excesses; at least
//!    [`REST_MIN_WIRES`] wires with enough valid readings take part.
//! 3. Wire `i` disagrees when `|x_i - m| > rest_spread_c + reading_c +
//!    settle_c_i`: no true ambient in the span, no sensor within `reading_c`
//!    and no wire still settling explains it. Its reading is then distrusted
//!    (`FAULT_TEMP_IMPLAUSIBLE`, zero duty) until a later check at rest finds
//!    it agreeing.
//!
//! The check needs the robot at rest, so it runs while the supervisor is
//! disarmed at start (config/hardware.toml starts disarmed) and at every
//! later pause; before the first one an offset beyond `reading_c` is not
//! caught. A smaller offset, `reading_c < |offset| <= rest_spread_c +
//! settle_c`, is not caught either: the README states what it may cost.

use std::collections::VecDeque;

use horton_msgs::SMA_COUNT;

/// No duty on any wire for this long before a check.
pub const REST_UNPOWERED_S: f64 = 2.0;
/// The readings a check averages.
pub const REST_WINDOW_S: f64 = 1.0;
/// The largest change between the window's two half-means of a wire at rest.
pub const REST_FLAT_C: f64 = 0.05;
/// Fewer wires than this with readings: no check (a median of few says little).
pub const REST_MIN_WIRES: usize = 6;
/// A wire takes part when at least this share of each half-window's samples
/// carried a valid reading.
const MIN_VALID_SHARE: f64 = 0.6;

/// The rest check's state: the window of readings and the verdict per wire.
#[derive(Debug, Clone)]
pub(crate) struct RestCheck {
    spread_c: f64,
    reading_c: f64,
    /// Each wire's model ambient, C.
    ambient_model_c: [f64; SMA_COUNT],
    /// Each wire's settling allowance (rule 1), C.
    settle_c: [f64; SMA_COUNT],
    /// Measurement time and readings (None: missing), oldest first.
    window: VecDeque<(u64, [Option<f32>; SMA_COUNT])>,
    disagrees: [bool; SMA_COUNT],
    checks: u64,
}

/// What the last check found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct RestVerdict {
    /// The room's excess over the models' ambients (the median), C.
    pub room_excess_c: f64,
    /// Each wire's excess over its model's ambient; NaN when it took no part.
    pub excess_c: [f64; SMA_COUNT],
}

impl RestCheck {
    /// A check for wires with these model ambients and slowest time
    /// constants; `spread_c` from the declared uncertainty.
    pub(crate) fn new(
        spread_c: f64,
        reading_c: f64,
        ambient_model_c: [f64; SMA_COUNT],
        tau_hi_s: [f64; SMA_COUNT],
    ) -> Self {
        let rate = REST_FLAT_C / (REST_WINDOW_S / 2.0);
        RestCheck {
            spread_c,
            reading_c,
            ambient_model_c,
            settle_c: tau_hi_s.map(|tau| rate * tau),
            window: VecDeque::with_capacity(256),
            disagrees: [false; SMA_COUNT],
            checks: 0,
        }
    }

    /// Wire `i` disagreed with the others at the last check at rest.
    pub(crate) fn disagrees(&self, i: usize) -> bool {
        self.disagrees[i]
    }

    /// How many checks at rest have run.
    #[cfg(test)]
    pub(crate) fn checks(&self) -> u64 {
        self.checks
    }

    /// Takes one sample's readings, measured at `measured_ns`; `unpowered`
    /// says no wire can have been powered for [`REST_UNPOWERED_S`]. Runs the
    /// check when the robot is at rest and returns what it found.
    pub(crate) fn observe(
        &mut self,
        measured_ns: u64,
        readings: [Option<f32>; SMA_COUNT],
        unpowered: bool,
    ) -> Option<RestVerdict> {
        if self.window.back().is_some_and(|(t, _)| *t >= measured_ns) {
            return None; // out of order: carries no news
        }
        self.window.push_back((measured_ns, readings));
        let window_ns = (REST_WINDOW_S * 1e9) as u64;
        let from_ns = measured_ns.saturating_sub(window_ns);
        while self.window.front().is_some_and(|(t, _)| *t < from_ns) {
            self.window.pop_front();
        }
        if !unpowered {
            return None;
        }
        let first_ns = self.window.front()?.0;
        // The window must be (nearly) full: a gap in the samples is no rest.
        if measured_ns - first_ns < window_ns * 9 / 10 {
            return None;
        }
        let mid_ns = first_ns + (measured_ns - first_ns) / 2;
        let (n_first, n_second) = self.window.iter().fold((0usize, 0usize), |(a, b), (t, _)| {
            if *t < mid_ns { (a + 1, b) } else { (a, b + 1) }
        });
        let mut excess_c = [f64::NAN; SMA_COUNT];
        for (i, excess) in excess_c.iter_mut().enumerate() {
            let (mut sum1, mut k1, mut sum2, mut k2) = (0.0, 0usize, 0.0, 0usize);
            for (t, r) in &self.window {
                let Some(v) = r[i].filter(|v| v.is_finite()) else {
                    continue;
                };
                if *t < mid_ns {
                    sum1 += f64::from(v);
                    k1 += 1;
                } else {
                    sum2 += f64::from(v);
                    k2 += 1;
                }
            }
            let enough = |k: usize, n: usize| k > 0 && k as f64 >= MIN_VALID_SHARE * n as f64;
            if !(enough(k1, n_first) && enough(k2, n_second)) {
                continue;
            }
            let (m1, m2) = (sum1 / k1 as f64, sum2 / k2 as f64);
            if (m2 - m1).abs() > REST_FLAT_C {
                return None; // still cooling (or heating): not at rest
            }
            *excess = (sum1 + sum2) / (k1 + k2) as f64 - self.ambient_model_c[i];
        }
        let mut taking_part: Vec<f64> = excess_c.iter().copied().filter(|x| !x.is_nan()).collect();
        if taking_part.len() < REST_MIN_WIRES {
            return None;
        }
        taking_part.sort_by(f64::total_cmp);
        let n = taking_part.len();
        let room_excess_c = if n % 2 == 1 {
            taking_part[n / 2]
        } else {
            0.5 * (taking_part[n / 2 - 1] + taking_part[n / 2])
        };
        for (i, excess) in excess_c.iter().enumerate() {
            if excess.is_nan() {
                continue; // no verdict on a wire without readings: others zero it
            }
            let allowed_c = self.spread_c + self.reading_c + self.settle_c[i];
            self.disagrees[i] = (excess - room_excess_c).abs() > allowed_c;
        }
        self.checks += 1;
        Some(RestVerdict {
            room_excess_c,
            excess_c,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn check() -> RestCheck {
        RestCheck::new(0.5, 0.6, [25.0; SMA_COUNT], [3.3; SMA_COUNT])
    }

    /// Readings at `room + offsets[i]` with a small deterministic dither.
    fn feed(
        c: &mut RestCheck,
        from_ms: u64,
        to_ms: u64,
        offsets: [f64; SMA_COUNT],
        unpowered: bool,
    ) -> Option<RestVerdict> {
        let mut last = None;
        for k in (from_ms..to_ms).step_by(10) {
            let dither = [0.0, 0.1, -0.1, 0.05, -0.05][(k / 10 % 5) as usize];
            let r = offsets.map(|o| Some((27.5 + o + dither) as f32));
            if let Some(v) = c.observe(k * MS, r, unpowered) {
                last = Some(v);
            }
        }
        last
    }

    #[test]
    fn a_cold_thermocouple_at_rest_disagrees_and_the_others_do_not() {
        let mut c = check();
        let mut offsets = [0.2, -0.2, 0.1, 0.0, 0.25, -0.25, 0.0, 0.1, -0.1, 0.0];
        offsets[3] = -2.0;
        let v = feed(&mut c, 0, 1_500, offsets, true).expect("a check ran");
        assert!((v.room_excess_c - 2.5).abs() < 0.2, "{v:?}");
        for i in 0..SMA_COUNT {
            assert_eq!(c.disagrees(i), i == 3, "wire {i}: {v:?}");
        }
        // It agrees again once its offset is gone, at the next rest.
        offsets[3] = 0.0;
        feed(&mut c, 1_500, 3_000, offsets, true);
        assert!(!c.disagrees(3));
    }

    #[test]
    fn no_check_while_powered_cooling_or_with_too_few_wires() {
        let mut c = check();
        assert!(feed(&mut c, 0, 1_500, [0.0; SMA_COUNT], false).is_none());
        assert_eq!(c.checks(), 0);
        // Cooling at 0.3 C/s: not at rest.
        let mut c = check();
        for k in (0..1_500u64).step_by(10) {
            let r = [Some((30.0 - 0.3 * k as f64 / 1000.0) as f32); SMA_COUNT];
            assert!(c.observe(k * MS, r, true).is_none(), "at {k} ms");
        }
        // Five wires without readings: too few take part.
        let mut c = check();
        for k in (0..1_500u64).step_by(10) {
            let r = core::array::from_fn(|i| (i < 5).then_some(27.0f32));
            assert!(c.observe(k * MS, r, true).is_none());
        }
    }

    #[test]
    fn an_offset_inside_the_allowance_is_not_flagged() {
        let mut c = check();
        let mut offsets = [0.0; SMA_COUNT];
        // spread 0.5 + reading 0.6 + settle 0.1/s * 3.3 s = 1.43 C.
        offsets[0] = -1.3;
        offsets[9] = 1.3;
        feed(&mut c, 0, 1_500, offsets, true).expect("a check ran");
        assert!((0..SMA_COUNT).all(|i| !c.disagrees(i)));
    }
}
