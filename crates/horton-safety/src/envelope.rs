//! The sensor-trust monitor: per wire, an envelope `[lo, hi]` of the TRUE
//! temperature at each measurement, propagated with the box of plants
//! (crates/horton-safety/src/uncertainty.rs) and the duties the supervisor
//! actually issued, re-anchored by readings that agree with it.
//!
//! - `hi` runs the hottest plant under the largest duty that may have been in
//!   force; `lo` the coolest under the smallest (0 whenever a hold may have
//!   expired). A lost command only cools the wire: `lo` is then too high, the
//!   reading falls below it and the wire is distrusted, a false alarm on the
//!   safe side.
//! - A reading `r` says the wire is in `[r - reading_c - lag_down, r +
//!   reading_c + lag_up]`, where the lag terms bound the first-order
//!   thermocouple's distance behind the wire: with `e = T - s`,
//!   `de/dt = dT/dt - e/tau_s'` and `tau_s' <= sensor_lag_s`, so `e` stays
//!   below the solution of `dE/dt = R(t) - E/sensor_lag_s` where `R` bounds
//!   the heating rate of every plant of the box (from `lo` and the duties in
//!   force). Near the bound the wire barely heats and `lag_up` is small.
//! - The envelope is intersected with that interval only when the reading is
//!   fresh: a value equal to one of the wire's last [`REPEAT_MEMORY`] readings
//!   carries no news (a stuck or toggling thermocouple repeats itself), so
//!   `hi` keeps rising with the hot plant and the bound stays safe while such
//!   a reading has not been caught. A missing reading (NaN, out of range,
//!   invalid) never resets anything: the envelope runs on.
//! - A reading outside the envelope is suspect; above it, `hi` is raised to
//!   the reading's interval (the safe side). Suspect for [`DISTRUST_AFTER_S`]
//!   in a row (missing readings do not break the row) distrusts the wire: it
//!   is zeroed and flagged `FAULT_TEMP_IMPLAUSIBLE` until its readings agree
//!   with the envelope for [`TRUST_AGAIN_AFTER_S`] in a row. Chosen so that a
//!   noise spike does not zero a wire but a detached or stuck thermocouple is
//!   zeroed within a few samples of leaving the envelope, and a wire is not
//!   re-enabled on a reading that happens to cross the envelope once.

use std::collections::VecDeque;

use horton_msgs::SMA_COUNT;

use crate::bound::SupervisorLimits;
use crate::uncertainty::WireBox;

/// How many of a wire's last readings a new reading must differ from to
/// re-anchor the envelope (2 catches a reading toggling between two values).
pub const REPEAT_MEMORY: usize = 2;
/// A reading outside the envelope this long in a row distrusts the wire.
pub const DISTRUST_AFTER_S: f64 = 0.03;
/// A distrusted wire's readings must agree this long in a row to trust it again.
pub const TRUST_AGAIN_AFTER_S: f64 = 1.0;
/// Always part of `|reading - s|`: the wire format's centi-degree step
/// (crates/horton-protocol) and f32 rounding, so that an exact model with
/// `reading_c = 0` does not distrust its own readings.
pub const READING_RESOLUTION_C: f64 = 0.01;
/// Uncertainty of a measurement's time beyond the link latency (clock
/// mapping, rounding of stamps).
pub const TIMING_SLACK_S: f64 = 0.001;

fn secs(ns: u64) -> f64 {
    ns as f64 / 1e9
}
fn nanos(s: f64) -> u64 {
    (s.max(0.0) * 1e9).ceil() as u64
}

/// The duties the supervisor issued, oldest first, for as long as any of
/// them may still be in force.
#[derive(Debug, Clone)]
pub(crate) struct IssuedDuties {
    entries: VecDeque<(u64, [f32; SMA_COUNT])>,
    first_ns: Option<u64>,
    /// When a non-zero duty was last issued, kept however old (the entries
    /// reach back only two horizons; the rest check asks about seconds).
    last_powered_ns: Option<u64>,
    /// A command may be in force up to this long after it was issued.
    horizon_ns: u64,
    /// The robot zeroes a wire this long after the last command arrived.
    hold_ns: u64,
}

impl IssuedDuties {
    pub(crate) fn new(limits: &SupervisorLimits) -> Self {
        IssuedDuties {
            entries: VecDeque::with_capacity(512),
            first_ns: None,
            last_powered_ns: None,
            horizon_ns: nanos(limits.bound_horizon_s() + TIMING_SLACK_S),
            hold_ns: nanos(limits.hold_s),
        }
    }

    pub(crate) fn record(&mut self, now_ns: u64, duty: [f32; SMA_COUNT]) {
        self.first_ns.get_or_insert(now_ns);
        // Keep two horizons: the envelope looks back one horizon from a
        // measurement that may itself be one horizon old.
        let keep_from = now_ns.saturating_sub(2 * self.horizon_ns + 100_000_000);
        while self.entries.front().is_some_and(|(t, _)| *t < keep_from) {
            self.entries.pop_front();
        }
        self.entries.push_back((now_ns, duty));
        if duty.iter().any(|&d| d > 0.0) {
            self.last_powered_ns = Some(now_ns);
        }
    }

    /// Whether no wire can have been powered at any time since `from_ns`:
    /// nothing non-zero issued from one horizon before it (a command may be
    /// in force that long), and the record reaches back that far.
    pub(crate) fn unpowered_since(&self, from_ns: u64) -> bool {
        let start = from_ns.saturating_sub(self.horizon_ns);
        let known = self.first_ns.is_some_and(|first| first <= start);
        known && self.last_powered_ns.is_none_or(|t| t < start)
    }

    fn in_window(
        &self,
        from_ns: u64,
        to_ns: u64,
    ) -> impl Iterator<Item = &(u64, [f32; SMA_COUNT])> {
        let start = from_ns.saturating_sub(self.horizon_ns);
        self.entries
            .iter()
            .filter(move |(t, _)| *t >= start && *t < to_ns)
    }

    /// The largest duty of `wire` that may be in force at some time in
    /// `[from_ns, to_ns]`. Full duty when the record does not reach back far
    /// enough: a fresh supervisor knows nothing of what was issued before it.
    pub(crate) fn max_in_force(&self, wire: usize, from_ns: u64, to_ns: u64) -> f64 {
        let known = self
            .first_ns
            .is_some_and(|first| first <= from_ns.saturating_sub(self.horizon_ns));
        let issued = self
            .in_window(from_ns, to_ns)
            .map(|(_, d)| f64::from(d[wire]))
            .fold(0.0, f64::max);
        if known { issued } else { 1.0 }
    }

    /// The smallest duty of `wire` that may be in force at some time in
    /// `[from_ns, to_ns]`: 0 when no command or a gap longer than the hold
    /// leaves the wire unpowered for a moment.
    pub(crate) fn min_in_force(&self, wire: usize, from_ns: u64, to_ns: u64) -> f64 {
        let mut last = from_ns.saturating_sub(self.hold_ns);
        let mut least = 1.0f64;
        let mut any = false;
        for (t, d) in self.in_window(from_ns, to_ns) {
            if *t > last + self.hold_ns {
                return 0.0;
            }
            last = last.max(*t);
            least = least.min(f64::from(d[wire]));
            any = true;
        }
        if !any || to_ns > last + self.hold_ns {
            0.0
        } else {
            least.max(0.0)
        }
    }
}

/// What the monitor concluded from one sample of one wire.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Observation {
    /// Reading minus the envelope's midpoint before it; NaN without a reading.
    pub residual_c: f64,
    pub suspect: bool,
    pub distrusted: bool,
}

/// One wire's envelope and trust state.
#[derive(Debug, Clone)]
pub(crate) struct WireEnvelope {
    wire: WireBox,
    reading_c: f64,
    lag_s: f64,
    slack_s: f64,
    lo_c: f64,
    hi_c: f64,
    /// The measurement time the envelope describes.
    at_ns: Option<u64>,
    /// Bounds on `T - s` and `s - T` (thermocouple lag).
    lag_up_c: f64,
    lag_down_c: f64,
    recent: [Option<u32>; REPEAT_MEMORY],
    suspect_since_ns: Option<u64>,
    agree_since_ns: Option<u64>,
    distrusted: bool,
}

impl WireEnvelope {
    /// Before any reading: the wire is somewhere between the coolest ambient
    /// and `T_max` (the guarantee assumes it starts at or below `T_max`), and
    /// the thermocouple may lag as far as the fastest heating allows.
    pub(crate) fn new(wire: WireBox, limits: &SupervisorLimits) -> Self {
        let u = &limits.uncertainty;
        let lag_s = u.sensor_lag_s;
        let hi_c = limits.t_max_c;
        WireEnvelope {
            wire,
            reading_c: u.reading_c + READING_RESOLUTION_C,
            lag_s,
            slack_s: u.link_latency_s + TIMING_SLACK_S,
            lo_c: wire.ambient_lo_c,
            hi_c,
            at_ns: None,
            lag_up_c: lag_s * wire.fastest_rate().max(0.0),
            lag_down_c: lag_s * wire.cooling_rate_max(hi_c, 0.0).max(0.0),
            recent: [None; REPEAT_MEMORY],
            suspect_since_ns: None,
            agree_since_ns: None,
            distrusted: false,
        }
    }

    pub(crate) fn lo_c(&self) -> f64 {
        self.lo_c
    }
    pub(crate) fn hi_c(&self) -> f64 {
        self.hi_c
    }
    pub(crate) fn at_ns(&self) -> Option<u64> {
        self.at_ns
    }
    pub(crate) fn wire(&self) -> &WireBox {
        &self.wire
    }

    /// Runs the envelope forward to `to_ns` under duties in `[u_lo, u_hi]`.
    /// An earlier `to_ns` (a sample out of order) leaves it where it is.
    pub(crate) fn advance(&mut self, to_ns: u64, u_lo: f64, u_hi: f64) {
        let Some(at_ns) = self.at_ns else {
            self.at_ns = Some(to_ns);
            return;
        };
        if to_ns <= at_ns {
            return;
        }
        let dt_s = secs(to_ns - at_ns);
        let lo = self.wire.lower(dt_s, self.lo_c, u_lo);
        let hi = self.wire.upper(dt_s, self.hi_c, u_hi);
        // lo and hi move monotonically over the step: their extremes bound
        // the temperature in between, and so the rates.
        let rate_up = self.wire.heating_rate_max(self.lo_c.min(lo), u_hi).max(0.0);
        let rate_down = self.wire.cooling_rate_max(self.hi_c.max(hi), u_lo).max(0.0);
        if self.lag_s > 0.0 {
            let keep = (-dt_s / self.lag_s).exp();
            self.lag_up_c = self.lag_up_c * keep + rate_up * self.lag_s * (1.0 - keep);
            self.lag_down_c = self.lag_down_c * keep + rate_down * self.lag_s * (1.0 - keep);
        }
        self.lo_c = lo;
        self.hi_c = hi;
        self.at_ns = Some(to_ns);
    }

    /// Takes this sample's reading of the wire (None: missing) at the
    /// envelope's time `now_ns`, with the duties in force now in `[u_lo, u_hi]`.
    pub(crate) fn observe(
        &mut self,
        reading: Option<f32>,
        now_ns: u64,
        u_lo: f64,
        u_hi: f64,
    ) -> Observation {
        let mut residual_c = f64::NAN;
        if let Some(r32) = reading {
            let r = f64::from(r32);
            let rate_up = self.wire.heating_rate_max(self.lo_c, u_hi).max(0.0);
            let rate_down = self.wire.cooling_rate_max(self.hi_c, u_lo).max(0.0);
            let r_hi = r + self.reading_c + self.lag_up_c + self.slack_s * rate_up;
            let r_lo = r - self.reading_c - self.lag_down_c - self.slack_s * rate_down;
            residual_c = r - 0.5 * (self.lo_c + self.hi_c);
            let above = r_lo > self.hi_c;
            let below = r_hi < self.lo_c;
            let fresh = !self.recent.contains(&Some(r32.to_bits()));
            if above {
                // Hotter than any plant allows: believe the hotter side.
                self.hi_c = r_hi;
            } else if !below && fresh {
                self.lo_c = self.lo_c.max(r_lo);
                self.hi_c = self.hi_c.min(r_hi);
            }
            self.recent.rotate_right(1);
            self.recent[0] = Some(r32.to_bits());
            if above || below {
                self.agree_since_ns = None;
                let since = *self.suspect_since_ns.get_or_insert(now_ns);
                if secs(now_ns.saturating_sub(since)) + 1e-9 >= DISTRUST_AFTER_S {
                    self.distrusted = true;
                }
            } else {
                self.suspect_since_ns = None;
                if self.distrusted {
                    let since = *self.agree_since_ns.get_or_insert(now_ns);
                    if secs(now_ns.saturating_sub(since)) + 1e-9 >= TRUST_AGAIN_AFTER_S {
                        self.distrusted = false;
                        self.agree_since_ns = None;
                    }
                }
            }
        }
        Observation {
            residual_c,
            suspect: self.suspect_since_ns.is_some(),
            distrusted: self.distrusted,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ThermalModel;
    use crate::uncertainty::Uncertainty;

    const MS: u64 = 1_000_000;

    fn limits() -> SupervisorLimits {
        SupervisorLimits {
            uncertainty: Uncertainty {
                a2_rel: 0.1,
                tau_rel: 0.1,
                ambient_c: 3.0,
                reading_c: 0.6,
                sensor_lag_s: 0.1,
                link_latency_s: 0.0,
                rest_spread_c: None,
            },
            ..SupervisorLimits::default()
        }
    }

    fn envelope() -> WireEnvelope {
        let l = limits();
        let m = ThermalModel::from_physical(3.0, 25.0, 160.0, 0.01);
        WireEnvelope::new(WireBox::new(&m, &l.uncertainty).unwrap(), &l)
    }

    #[test]
    fn issued_duties_in_force() {
        let l = SupervisorLimits::default(); // horizon 40 ms, hold 20 ms
        let mut d = IssuedDuties::new(&l);
        // Nothing known yet: anything may be in force.
        assert_eq!(d.max_in_force(0, 100 * MS, 110 * MS), 1.0);
        assert_eq!(d.min_in_force(0, 100 * MS, 110 * MS), 0.0);
        for k in 0..20u64 {
            let mut duty = [0.5; SMA_COUNT];
            duty[0] = if k == 10 { 0.9 } else { 0.3 };
            d.record(1_000 * MS + k * 10 * MS, duty);
        }
        // The 0.9 issued at 1100 ms may be in force until 1141 ms.
        assert_eq!(d.max_in_force(0, 1_120 * MS, 1_130 * MS), 0.9f32 as f64);
        assert_eq!(d.max_in_force(0, 1_160 * MS, 1_170 * MS), 0.3f32 as f64);
        assert_eq!(d.min_in_force(0, 1_120 * MS, 1_130 * MS), 0.3f32 as f64);
        // After the last command plus the hold, the wire may be unpowered.
        assert_eq!(d.min_in_force(1, 1_200 * MS, 1_215 * MS), 0.0);
        assert_eq!(d.min_in_force(1, 1_180 * MS, 1_190 * MS), 0.5);
    }

    #[test]
    fn unpowered_since_remembers_a_duty_older_than_the_entries() {
        let l = SupervisorLimits::default(); // horizon 40 ms
        let mut d = IssuedDuties::new(&l);
        let t = |ms: u64| (10_000 + ms) * MS;
        // Zeros from 0 ms: nothing known before the first record.
        d.record(t(0), [0.0; SMA_COUNT]);
        assert!(!d.unpowered_since(t(0)));
        let mut powered = [0.0; SMA_COUNT];
        powered[3] = 0.2;
        // Wire 3 powered at 1000 ms, zeros after it for 3 s: the entries
        // forget it within 0.2 s, the check must not.
        for k in 1..=400u64 {
            let duty = if k == 100 { powered } else { [0.0; SMA_COUNT] };
            d.record(t(k * 10), duty);
        }
        assert_eq!(
            d.max_in_force(3, t(2_000), t(2_010)),
            0.0,
            "the entries forgot it"
        );
        assert!(!d.unpowered_since(t(900)), "powered at 1000 ms");
        assert!(
            !d.unpowered_since(t(1_030)),
            "within one horizon of 1000 ms"
        );
        assert!(d.unpowered_since(t(1_050)));
        assert!(d.unpowered_since(t(2_000)));
    }

    #[test]
    fn a_missing_reading_never_resets_and_a_stuck_one_is_distrusted() {
        let mut e = envelope();
        // Full duty from 25 C; the reading sticks at 25 C with NaN blips.
        let mut distrusted_at = None;
        for k in 0..60u64 {
            let t = k * 10 * MS;
            e.advance(t, 1.0, 1.0);
            let reading = if k % 10 == 3 { None } else { Some(25.0f32) };
            let o = e.observe(reading, t, 1.0, 1.0);
            if o.distrusted && distrusted_at.is_none() {
                distrusted_at = Some(k);
            }
        }
        let k = distrusted_at.expect("a stuck reading under full duty is distrusted");
        assert!((5..40).contains(&k), "distrusted at step {k}");
        // lo kept rising through the NaN samples.
        assert!(e.lo_c() > 40.0, "lo {}", e.lo_c());
    }

    #[test]
    fn readings_that_agree_are_never_suspect() {
        let mut e = envelope();
        let m = ThermalModel::from_physical(3.0, 25.0, 160.0, 0.01);
        let mut t_c = 25.0;
        for k in 0..500u64 {
            let t = k * 10 * MS;
            let u = if (k / 100) % 2 == 0 { 1.0 } else { 0.0 };
            e.advance(t, u, u);
            // A sensor without lag, exactly at the nominal plant.
            let o = e.observe(Some(t_c as f32), t, u, u);
            assert!(
                !o.suspect,
                "step {k}: {o:?} lo {} hi {}",
                e.lo_c(),
                e.hi_c()
            );
            assert!(e.lo_c() <= t_c + 1e-4 && t_c <= e.hi_c() + 1e-4);
            t_c = m.step(t_c, u);
        }
    }
}
