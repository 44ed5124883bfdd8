//! The robot's clock mapped to the host's, so that a sample's age counts
//! from when the robot measured, not from when the host got round to
//! decoding it: a frame that waited in a buffer is as old as it really is.
//!
//! # Model and argument
//!
//! Host time of robot time m (both ns): `h(m) = C + m (1 + d)` with an
//! unknown offset C and drift `|d| <= r` (`driver.clock_drift_max_ppm`).
//! Frame i is measured at robot time `m_i`, reaches the host one wire time
//! `w` plus a delivery delay later, and is decoded after a further wait:
//! `dec_i = h(m_i) + w + e_i` with `e_i >= 0` (delay plus wait). Its offset
//! is `o_i = dec_i - m_i = C + d m_i + w + e_i`.
//!
//! The stamp is `s_i = m_i + L_i` with
//! `L_i = min over frames j of the last W of robot time (and always the
//! previous frame) of o_j - r (m_i - m_j)`.
//!
//! 1. `s_i <= dec_i`: frame i itself is in the minimum.
//! 2. For every frame b in the window,
//!    `s_i - h(m_i) <= o_b - r (m_i - m_b) - C - d m_i = w + e_b - (r + d)(m_i - m_b) <= w + e_b`,
//!    since `r + d >= 0`. So the stamp is never later than the measurement
//!    plus the wire time plus the delay of the least delayed frame of the
//!    window: when one frame in every W is decoded within the link's
//!    declared latency (`supervisor.uncertainty.link_latency_s`) of its
//!    wire time, age = now - stamp never understates the time since the
//!    arrival the supervisor's horizon budgets for. Decoded, not only
//!    delivered: `e` holds the driver's own wait too, so a latency that
//!    leaves that wait out (the simulator configs, horton.toml and
//!    simavr.toml, declare 0) is short by the driver's wait on a frame
//!    delivered within it.
//! 3. It overstates by at most `e_i - e_b + (r + d) W <= e_i - e_b + 2 r W`:
//!    with r = 5000 ppm and W = 0.5 s, 2.5 ms on a clock without drift.
//!
//! # Faults
//!
//! - The robot time steps back (a 32-bit step of 2^31 us or more is read
//!   as backwards: frames come milliseconds apart, never half an hour).
//! - The offset falls below `G_i - clock_jump_max_s`, where `G_i` is the
//!   least offset of all earlier frames of the connection with the drift
//!   allowance: `o_i >= G_i - e_b` holds for every earlier frame b, so this
//!   fires only when the robot's clock ran ahead of the host's by more than
//!   the jump bound beyond the drift allowance (a jump forward, or a clock
//!   running fast past the declared drift), or when every earlier frame was
//!   delayed by more than the jump bound.
//!
//! - The offset falls below `o_a - r (m_i - m_a) - clock_jump_max_s` for
//!   an anchor a: a frame kept once a second (the last 8) whose offset was
//!   within half the jump bound of `G_a` (so it was among the least delayed:
//!   `e_a <= e_best + J/2`). This catches a clock running fast past the
//!   bound, whose every frame is the least offset so far and so never falls
//!   below `G` by much. It fires falsely only if every frame was delayed by
//!   more than half the jump bound.
//!
//! Both `Ahead` checks start [`WARMUP_NS`] of robot time into a connection
//! (a robot just started may deliver its first frames late); the step-back
//! check holds from the second frame.
//!
//! A clock running slow past the bound makes ages overstated (point 3 with
//! `d > r` adds `(d - r) W`): frames go stale and are answered with zeros,
//! which is safe; it shows as stale frames, not as a clock fault.

use std::collections::VecDeque;

/// How much robot time the estimate looks back over (W above).
pub const WINDOW_NS: u64 = 500_000_000;
/// Robot time between anchors, and how many are kept.
const ANCHOR_EVERY_NS: i128 = 1_000_000_000;
const ANCHORS: usize = 8;
/// Robot time after a connection's first frame before the `Ahead` checks
/// start: the first frames may all have been delayed (a robot or host
/// just started), and a check against them would fire falsely. Meanwhile
/// a stamp is still never later than its decode time.
pub const WARMUP_NS: u64 = 1_000_000_000;

/// Why the robot's clock is not to be trusted.
#[derive(Debug, Clone, PartialEq)]
pub enum ClockFault {
    /// Its 32-bit microsecond count went back by this much.
    Backwards { by_us: u32 },
    /// It ran ahead of the host's clock by this much beyond the drift allowance.
    Ahead { by_ns: i128 },
}

impl std::fmt::Display for ClockFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ClockFault::Backwards { by_us } => {
                write!(f, "the robot's clock stepped back by {by_us} us")
            }
            ClockFault::Ahead { by_ns } => write!(
                f,
                "the robot's clock ran {:.3} ms ahead of the host's beyond the drift allowance \
                 (a jump, or drift past driver.clock_drift_max_ppm)",
                *by_ns as f64 / 1e6
            ),
        }
    }
}

/// Maps one connection's robot times to host stamps; see the module comment.
#[derive(Debug, Clone)]
pub struct ClockMap {
    drift_max: f64,
    jump_max_ns: i128,
    last_raw_us: Option<u32>,
    /// The first frame's robot time: unwrapped times count from it.
    first_raw_us: u64,
    /// Unwrapped robot time of the last frame, ns since the first frame.
    robot_ns: i128,
    /// Frames of the window as (robot ns, o + r m), keys increasing (a
    /// monotonic queue: its front is the least key).
    window: VecDeque<(i128, i128)>,
    /// Least o + r m of every frame so far (for the fault check).
    least_key_ever: Option<i128>,
    /// (robot ns, offset) of frames among the least delayed, once a second.
    anchors: VecDeque<(i128, i128)>,
}

impl ClockMap {
    /// `drift_max_ppm` as declared; `jump_max_ns` the forward step tolerated.
    pub fn new(drift_max_ppm: f64, jump_max_ns: u64) -> Self {
        Self {
            drift_max: drift_max_ppm * 1e-6,
            jump_max_ns: i128::from(jump_max_ns),
            last_raw_us: None,
            first_raw_us: 0,
            robot_ns: 0,
            window: VecDeque::new(),
            least_key_ever: None,
            anchors: VecDeque::new(),
        }
    }

    /// Forgets everything (a new connection, or the robot rebooted).
    pub fn reset(&mut self) {
        *self = Self::new(self.drift_max * 1e6, self.jump_max_ns as u64);
    }

    /// The last frame's robot time unwrapped, in us (the first frame of a
    /// connection maps to itself, as `horton_protocol::McuClock` does).
    pub fn robot_time_us(&self) -> u64 {
        self.first_raw_us + (self.robot_ns / 1000) as u64
    }

    /// `r * span`, rounded up so that the allowance is never short.
    fn allowance(&self, span_ns: i128) -> i128 {
        (span_ns as f64 * self.drift_max).ceil() as i128
    }

    /// The stamp (host ns) of a frame the robot stamped `raw_us`, decoded at
    /// `decode_ns`; never later than `decode_ns`. The unwrapped robot time
    /// in us comes with it. A fault leaves the map as it was.
    pub fn stamp(&mut self, raw_us: u32, decode_ns: u64) -> Result<(u64, u64), ClockFault> {
        let robot_ns = match self.last_raw_us {
            None => 0,
            Some(last) => {
                let step = raw_us.wrapping_sub(last);
                if step >= 1 << 31 {
                    return Err(ClockFault::Backwards {
                        by_us: last.wrapping_sub(raw_us),
                    });
                }
                self.robot_ns + i128::from(step) * 1000
            }
        };
        let offset = i128::from(decode_ns) - robot_ns;
        let drift_term = |m: i128| (m as f64 * self.drift_max).ceil() as i128;
        let key = offset + drift_term(robot_ns);
        // G_i = least - r m_i (rounded so that G is never too high).
        let g = self
            .least_key_ever
            .map(|least| least - drift_term(robot_ns));
        let anchor_bounds = self
            .anchors
            .iter()
            .map(|&(m, o)| o - self.allowance(robot_ns - m));
        let warm = robot_ns >= i128::from(WARMUP_NS);
        if let Some(bound) = g.into_iter().chain(anchor_bounds).max()
            && warm
            && offset < bound - self.jump_max_ns
        {
            return Err(ClockFault::Ahead {
                by_ns: bound - offset,
            });
        }
        let anchor_due = self
            .anchors
            .back()
            .is_none_or(|&(m, _)| robot_ns - m >= ANCHOR_EVERY_NS);
        if warm && anchor_due && g.is_none_or(|g| offset <= g + self.jump_max_ns / 2) {
            if self.anchors.len() == ANCHORS {
                self.anchors.pop_front();
            }
            self.anchors.push_back((robot_ns, offset));
        }
        if self.last_raw_us.is_none() {
            self.first_raw_us = u64::from(raw_us);
        }
        self.last_raw_us = Some(raw_us);
        self.robot_ns = robot_ns;
        self.least_key_ever = Some(self.least_key_ever.map_or(key, |k| k.min(key)));
        // Keep the previous frame whatever its age; drop older ones past W.
        while self.window.len() > 1 && self.window[0].0 < robot_ns - i128::from(WINDOW_NS) {
            self.window.pop_front();
        }
        while self.window.back().is_some_and(|&(_, k)| k >= key) {
            self.window.pop_back();
        }
        self.window.push_back((robot_ns, key));
        let least_key = self.window[0].1;
        // L_i = least key - r m_i; the allowance is rounded up: L never too high.
        let least_offset = least_key - self.allowance(robot_ns);
        let stamp = (robot_ns + least_offset).clamp(0, i128::from(decode_ns)) as u64;
        Ok((stamp, self.robot_time_us()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::{Just, prop_oneof};

    const MS: u64 = 1_000_000;
    const US: u64 = 1_000;

    /// A robot measuring every 10 ms from 1 ms, frames decoded `delay_ns(k)` later.
    fn run(
        map: &mut ClockMap,
        frames: u64,
        host_start_ns: u64,
        drift: f64,
        delay_ns: impl Fn(u64) -> u64,
    ) -> Vec<(u64, u64, u64)> {
        let measured_ns = drifting(host_start_ns, 10 * MS, drift);
        run_every(map, 10 * MS, frames, measured_ns, delay_ns)
    }

    /// Host time of frame k on a clock of constant `drift`.
    fn drifting(host_start_ns: u64, period_ns: u64, drift: f64) -> impl Fn(u64) -> u64 {
        move |k| host_start_ns + ((k * period_ns) as f64 * (1.0 + drift)).round() as u64
    }

    /// A robot measuring every `period_ns` (a whole number of us) from 1 ms,
    /// frame k at host time `measured_ns(k)` and decoded `delay_ns(k)` later.
    fn run_every(
        map: &mut ClockMap,
        period_ns: u64,
        frames: u64,
        measured_ns: impl Fn(u64) -> u64,
        delay_ns: impl Fn(u64) -> u64,
    ) -> Vec<(u64, u64, u64)> {
        (0..frames)
            .map(|k| {
                let robot_us = 1_000 + k * period_ns / US;
                let measured_ns = measured_ns(k);
                let decode_ns = measured_ns + delay_ns(k);
                let (stamp, _) = map
                    .stamp(robot_us as u32, decode_ns)
                    .unwrap_or_else(|e| panic!("frame {k}: {e}"));
                (measured_ns, decode_ns, stamp)
            })
            .collect()
    }

    #[test]
    fn a_prompt_stream_is_stamped_at_arrival_within_the_allowance() {
        let mut map = ClockMap::new(5000.0, 5 * MS);
        let wire = 4 * MS;
        let rows = run(&mut map, 500, 10_000 * MS, 0.0, |_| wire);
        for (k, (measured, decode, stamp)) in rows.into_iter().enumerate() {
            assert!(stamp <= decode, "frame {k}");
            assert!(stamp <= measured + wire, "frame {k} stamped after arrival");
            // Overstates by at most r W = 2.5 ms (plus rounding).
            assert!(
                decode - stamp <= 2_500 * US + 1,
                "frame {k}: {} ns",
                decode - stamp
            );
        }
    }

    #[test]
    fn frames_held_back_100_ms_carry_their_old_stamps() {
        let mut map = ClockMap::new(5000.0, 5 * MS);
        // Prompt for 1 s, then frames 100..110 held back until frame 110's time.
        let rows = run(&mut map, 200, 0, 0.0, |k| {
            if (100..110).contains(&k) {
                (110 - k) * 10 * MS
            } else {
                0
            }
        });
        for (k, &(measured, decode, stamp)) in rows.iter().enumerate() {
            assert!(stamp <= measured, "frame {k} stamped after its arrival");
            if (100..110).contains(&k) {
                assert!(
                    decode - stamp >= (110 - k as u64) * 10 * MS,
                    "held-back frame {k} looks fresher than it is"
                );
            }
        }
    }

    #[test]
    fn drift_within_the_bound_is_never_understated_either_way() {
        for drift in [-0.005, 0.005, -0.002, 0.0] {
            let mut map = ClockMap::new(5000.0, 5 * MS);
            // Delays 0..3 ms, the least delayed frame every 7th.
            let rows = run(&mut map, 3000, 5 * MS, drift, |k| {
                if k % 7 == 0 { 0 } else { (k % 4) * MS }
            });
            for (k, (measured, decode, stamp)) in rows.into_iter().enumerate() {
                assert!(stamp <= measured, "drift {drift}: frame {k} understated");
                assert!(
                    decode - stamp <= 3 * MS + 5_100 * US,
                    "drift {drift}: frame {k} overstated by {} ns",
                    decode - stamp
                );
            }
        }
    }

    #[test]
    fn wraps_of_the_32_bit_clock_are_not_faults() {
        let mut map = ClockMap::new(5000.0, 5 * MS);
        let start = u32::MAX - 25_000;
        for k in 0..10u64 {
            let raw = start.wrapping_add((k * 10_000) as u32);
            let (stamp, robot_us) = map.stamp(raw, 1_000 * MS + k * 10 * MS).unwrap();
            assert_eq!(robot_us, u64::from(start) + k * 10_000);
            assert!(stamp <= 1_000 * MS + k * 10 * MS);
        }
    }

    #[test]
    fn a_clock_stepping_back_is_a_fault() {
        let mut map = ClockMap::new(5000.0, 5 * MS);
        map.stamp(50_000, 100 * MS).unwrap();
        assert_eq!(
            map.stamp(40_000, 110 * MS),
            Err(ClockFault::Backwards { by_us: 10_000 })
        );
    }

    #[test]
    fn a_jump_forward_beyond_the_bound_is_a_fault_and_within_it_is_not() {
        let mut map = ClockMap::new(5000.0, 5 * MS);
        run(&mut map, 100, 0, 0.0, |_| 0);
        // The next frame 10 ms later on the host, 14 ms later on the robot:
        // 4 ms ahead, inside the 5 ms bound plus r * 1 s.
        let last_us = 1_000 + 99 * 10_000;
        assert!(map.stamp(last_us + 14_000, 1_000 * MS).is_ok());
        // 50 ms ahead: a fault.
        let e = map
            .stamp(last_us + 14_000 + 60_000, 1_010 * MS)
            .unwrap_err();
        assert!(
            matches!(e, ClockFault::Ahead { by_ns } if by_ns > 40 * MS as i128),
            "{e:?}"
        );
    }

    #[test]
    fn a_clock_running_fast_past_the_bound_is_caught() {
        let mut map = ClockMap::new(5000.0, 5 * MS);
        let mut caught = None;
        for k in 0..2000u64 {
            let robot_us = k * 10_000;
            // 1.5 % fast: the robot counts 10 ms in 9.85 ms of host time.
            let host_ns = (k as f64 * 9.85e6) as u64;
            if let Err(e) = map.stamp(robot_us as u32, host_ns) {
                caught = Some((k, e));
                break;
            }
        }
        let (k, e) = caught.expect("a 1.5 % fast clock must be caught");
        // (1.5 % - 0.5 %) of the time since the first anchor exceeds 5 ms
        // after 0.5 s; anchors come every second.
        // The checks start after the warm-up.
        assert!((100..260).contains(&k), "caught at frame {k}: {e}");
    }

    #[test]
    fn delayed_first_frames_are_no_fault() {
        let mut map = ClockMap::new(5000.0, 5 * MS);
        // A robot just started: its first three frames 10 ms late, then prompt.
        run(&mut map, 300, 0, 0.0, |k| if k < 3 { 10 * MS } else { 0 });
    }

    #[test]
    fn a_fault_leaves_the_map_usable_and_reset_forgets() {
        let mut map = ClockMap::new(5000.0, 5 * MS);
        map.stamp(50_000, 100 * MS).unwrap();
        assert!(map.stamp(10, 110 * MS).is_err());
        assert!(map.stamp(60_000, 110 * MS).is_ok());
        map.reset();
        let (stamp, robot_us) = map.stamp(7, 5 * MS).unwrap();
        assert_eq!((stamp, robot_us), (5 * MS, 7));
    }

    /// A robot clock whose rate changes within the bound, or that loses
    /// time, is never stamped late: the allowance holds at every instant,
    /// not only on average. (A drift estimated from the past, applied to
    /// the window, fails exactly here: after the robot loses 4 ms, an
    /// estimate over 2-8 s of anchors stamped frames ~0.8 ms late.)
    #[test]
    fn a_clock_whose_rate_changes_or_that_loses_time_is_never_stamped_late() {
        // Host ns of robot frame k's measurement beyond 1000 ms + k * 10 ms.
        type Extra = fn(u64) -> i64;
        let cases: [(&str, Extra); 4] = [
            ("loses 4 ms at 6 s", |k| {
                if k >= 600 { 4 * MS as i64 } else { 0 }
            }),
            ("drift 0 -> -5000 ppm at 6 s", |k| {
                -((k.saturating_sub(600) * 10 * MS) as f64 * 0.005) as i64
            }),
            ("drift +5000 -> -5000 ppm at 6 s", |k| {
                let before = (k.min(600) * 10 * MS) as f64 * 0.005;
                let after = (k.saturating_sub(600) * 10 * MS) as f64 * 0.005;
                (before - after) as i64
            }),
            ("2 % slow for 1 s at 6 s, then back", |k| {
                ((k.clamp(600, 700) - 600) * 10 * MS) as i64 / 50
            }),
        ];
        for (name, extra_ns) in cases {
            let mut map = ClockMap::new(5000.0, 5 * MS);
            let measured_ns =
                |k: u64| (1_000 * MS + k * 10 * MS).saturating_add_signed(extra_ns(k));
            // One frame in 49 prompt, the rest 3 ms late.
            let delay_ns = |k: u64| if k.is_multiple_of(49) { 0 } else { 3 * MS };
            let rows = run_every(&mut map, 10 * MS, 1400, measured_ns, delay_ns);
            for (k, (measured, _, stamp)) in rows.into_iter().enumerate() {
                assert!(
                    stamp <= measured,
                    "{name}: frame {k} stamped {} ns after its measurement",
                    stamp - measured
                );
            }
        }
    }

    proptest::proptest! {
        /// Point 2: whatever the drift within the bound and the delays,
        /// while one frame in every W is decoded within a latency, no stamp is
        /// later than the measurement plus that latency, nor later than its
        /// decode. At 100 Hz and at 1 kHz.
        #[test]
        fn no_stamp_is_later_than_the_measurement_plus_the_latency(
            period_ms in prop_oneof![Just(10u64), Just(1u64)],
            drift_ppm in -5000.0f64..5000.0,
            latency_us in prop_oneof![Just(0u64), 0u64..3000],
            prompt_every in 1u64..50,
            seed in proptest::prelude::any::<u64>(),
        ) {
            let latency_ns = latency_us * US;
            // A jump bound past the 4-ms spread of the delays: a delay is
            // not a clock fault.
            let mut map = ClockMap::new(5000.0, 50 * MS);
            // For 3 s delays of 0-4 ms, some shorter than the latency (the
            // premise not yet asserted), then of up to 4 ms beyond the
            // latency, with every prompt_every-th frame exactly at it: the
            // premise at its edge.
            let per_s = 1000 / period_ms;
            let delay = |k: u64| {
                let h = (k ^ seed).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40;
                if k < 3 * per_s {
                    h % (4 * MS)
                } else if k.is_multiple_of(prompt_every) {
                    latency_ns
                } else {
                    latency_ns + h % (4 * MS)
                }
            };
            let measured_ns = drifting(7 * MS, period_ms * MS, drift_ppm * 1e-6);
            let rows = run_every(&mut map, period_ms * MS, 5 * per_s, measured_ns, delay);
            for (k, (measured, decode, stamp)) in rows.into_iter().enumerate() {
                proptest::prop_assert!(stamp <= decode, "frame {}", k);
                // The premise holds for windows wholly after the first 3 s.
                proptest::prop_assert!(
                    (k as u64) < 7 * per_s / 2 || stamp <= measured + latency_ns,
                    "frame {}: stamp {} ns after the measurement plus the latency",
                    k,
                    stamp - measured - latency_ns
                );
            }
        }
    }
}
