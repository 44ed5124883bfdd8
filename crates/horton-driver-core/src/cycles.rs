//! Which published sensor samples a safe command may answer, and the loop
//! latency figures.

use std::collections::VecDeque;

/// A published sample: seq, decode time, stamp (the robot-clock estimate).
#[derive(Debug, Clone, Copy)]
struct Published {
    seq: u64,
    decode_ns: u64,
    stamp_ns: u64,
}

/// Why a safe command was not written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// It answers a sample already answered, or older than one answered.
    AlreadyAnswered,
    /// It answers no sample of this connection (or one long forgotten).
    Unknown,
    /// Its sample is older than `sensor_age_max_s` by the robot's clock.
    Stale,
}

/// Sensor samples published on this connection, by seq.
#[derive(Debug, Default)]
pub struct Cycles {
    recent: VecDeque<Published>,
    answered_up_to: Option<u64>,
    latencies_ns: Vec<u64>,
    pub cycles_total: u64,
    pub missed_total: u64,
}

/// How many recent samples to remember (far more than can be fresh).
const REMEMBERED: usize = 64;

impl Cycles {
    /// A sample was decoded at `decode_ns`, stamped `stamp_ns` and published as `seq`.
    pub fn on_sample(&mut self, seq: u64, decode_ns: u64, stamp_ns: u64) {
        if self.recent.len() == REMEMBERED {
            self.recent.pop_front();
        }
        self.recent.push_back(Published {
            seq,
            decode_ns,
            stamp_ns,
        });
        self.cycles_total += 1;
    }

    /// Forget everything (a new connection: old commands answer nothing).
    pub fn reset_connection(&mut self) {
        self.recent.clear();
        self.answered_up_to = None;
    }

    /// Whether a safe command answering `sensor_seq` may be written at
    /// `now_ns`: it answers a sample of this connection whose age by its
    /// stamp (the robot's clock) is at most `max_age_ns`, newer than any
    /// sample already answered. On yes, the sample counts as answered and
    /// its latency (decode to write) is recorded.
    pub fn accept(
        &mut self,
        sensor_seq: u64,
        now_ns: u64,
        max_age_ns: u64,
        period_ns: u64,
    ) -> Result<(), Refusal> {
        if self.answered_up_to.is_some_and(|a| sensor_seq <= a) {
            return Err(Refusal::AlreadyAnswered);
        }
        let Some(p) = self.recent.iter().find(|p| p.seq == sensor_seq).copied() else {
            return Err(Refusal::Unknown);
        };
        if now_ns.saturating_sub(p.stamp_ns) > max_age_ns {
            return Err(Refusal::Stale);
        }
        let latency = now_ns.saturating_sub(p.decode_ns);
        self.answered_up_to = Some(sensor_seq);
        self.latencies_ns.push(latency);
        if latency > period_ns {
            self.missed_total += 1;
        }
        Ok(())
    }

    /// Samples older than one period that were never answered count as missed.
    pub fn count_unanswered(&mut self, now_ns: u64, period_ns: u64) {
        let answered = self.answered_up_to;
        while let Some(&p) = self.recent.front() {
            if now_ns.saturating_sub(p.decode_ns) <= period_ns {
                break;
            }
            if answered.is_none_or(|a| p.seq > a) {
                self.missed_total += 1;
                // Remember it as answered-by-nobody so it is not counted twice.
                self.answered_up_to = Some(p.seq);
            }
            self.recent.pop_front();
        }
    }

    /// p50, p99, p99.9 and max of the latencies since the last call, and how many.
    pub fn take_window(&mut self) -> (usize, [u64; 4]) {
        let mut l = std::mem::take(&mut self.latencies_ns);
        if l.is_empty() {
            return (0, [0; 4]);
        }
        l.sort_unstable();
        let pick = |q: f64| l[((q * l.len() as f64).ceil() as usize).clamp(1, l.len()) - 1];
        (
            l.len(),
            [pick(0.50), pick(0.99), pick(0.999), *l.last().unwrap()],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn accepts_each_fresh_sample_once_and_in_order() {
        let mut c = Cycles::default();
        c.on_sample(1, 0, 0);
        c.on_sample(2, 10 * MS, 10 * MS);
        assert_eq!(c.accept(2, 11 * MS, 20 * MS, 10 * MS), Ok(()));
        assert_eq!(
            c.accept(2, 11 * MS, 20 * MS, 10 * MS),
            Err(Refusal::AlreadyAnswered),
            "never write the same answer twice"
        );
        assert_eq!(
            c.accept(1, 12 * MS, 20 * MS, 10 * MS),
            Err(Refusal::AlreadyAnswered),
            "an older answer after a newer one is stale"
        );
        assert_eq!(
            c.accept(9, 12 * MS, 20 * MS, 10 * MS),
            Err(Refusal::Unknown),
            "a sample we never published"
        );
    }

    #[test]
    fn refuses_answers_to_old_samples_and_counts_misses() {
        let mut c = Cycles::default();
        c.on_sample(1, 0, 0);
        assert_eq!(c.accept(1, 25 * MS, 20 * MS, 10 * MS), Err(Refusal::Stale));
        c.count_unanswered(25 * MS, 10 * MS);
        assert_eq!(c.missed_total, 1);
        c.on_sample(2, 30 * MS, 30 * MS);
        assert_eq!(
            c.accept(2, 42 * MS, 20 * MS, 10 * MS),
            Ok(()),
            "12 ms is fresh but late"
        );
        assert_eq!(c.missed_total, 2);
    }

    #[test]
    fn age_counts_from_the_stamp_not_the_decode() {
        let mut c = Cycles::default();
        // Decoded at 100 ms, but the robot's clock says it arrived at 75 ms.
        c.on_sample(1, 100 * MS, 75 * MS);
        assert_eq!(c.accept(1, 101 * MS, 20 * MS, 10 * MS), Err(Refusal::Stale));
        c.on_sample(2, 100 * MS, 95 * MS);
        assert_eq!(c.accept(2, 101 * MS, 20 * MS, 10 * MS), Ok(()));
        let (n, [p50, ..]) = c.take_window();
        assert_eq!((n, p50), (1, MS), "latency is decode to write");
    }

    #[test]
    fn a_new_connection_forgets_old_samples() {
        let mut c = Cycles::default();
        c.on_sample(5, 0, 0);
        c.reset_connection();
        assert_eq!(c.accept(5, MS, 20 * MS, 10 * MS), Err(Refusal::Unknown));
    }

    #[test]
    fn window_percentiles() {
        let mut c = Cycles::default();
        for i in 0..1000u64 {
            c.on_sample(i, 0, 0);
            assert_eq!(c.accept(i, i + 1, u64::MAX, u64::MAX), Ok(()));
        }
        let (n, [p50, p99, p999, max]) = c.take_window();
        assert_eq!((n, p50, p99, p999, max), (1000, 500, 990, 999, 1000));
        assert_eq!(c.take_window().0, 0);
    }
}
