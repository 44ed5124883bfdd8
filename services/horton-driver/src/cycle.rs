//! The driver's bookkeeping, pure: which decoded sensor frames a safe command
//! may answer, when a keep-alive zero is due, and the loop latency figures.

use std::collections::VecDeque;

/// Sensor samples published on this connection, by seq, with decode times.
#[derive(Debug, Default)]
pub struct Cycles {
    recent: VecDeque<(u64, u64)>,
    answered_up_to: Option<u64>,
    latencies_ns: Vec<u64>,
    pub cycles_total: u64,
    pub missed_total: u64,
}

/// How many recent samples to remember (far more than can be fresh).
const REMEMBERED: usize = 64;

impl Cycles {
    /// A sample was decoded at `decode_ns` and published as `seq`.
    pub fn on_sample(&mut self, seq: u64, decode_ns: u64) {
        if self.recent.len() == REMEMBERED {
            self.recent.pop_front();
        }
        self.recent.push_back((seq, decode_ns));
        self.cycles_total += 1;
    }

    /// Forget everything (a new connection: old commands answer nothing).
    pub fn reset_connection(&mut self) {
        self.recent.clear();
        self.answered_up_to = None;
    }

    /// Whether a safe command answering `sensor_seq` may be written at
    /// `now_ns`: it answers a sample of this connection no older than
    /// `max_age_ns`, newer than any sample already answered. On yes, the
    /// sample counts as answered and its latency is recorded.
    pub fn accept(
        &mut self,
        sensor_seq: u64,
        now_ns: u64,
        max_age_ns: u64,
        period_ns: u64,
    ) -> bool {
        if self.answered_up_to.is_some_and(|a| sensor_seq <= a) {
            return false;
        }
        let Some(&(_, decode_ns)) = self.recent.iter().find(|(s, _)| *s == sensor_seq) else {
            return false;
        };
        let latency = now_ns.saturating_sub(decode_ns);
        if latency > max_age_ns {
            return false;
        }
        self.answered_up_to = Some(sensor_seq);
        self.latencies_ns.push(latency);
        if latency > period_ns {
            self.missed_total += 1;
        }
        true
    }

    /// Samples older than one period that were never answered count as missed.
    pub fn count_unanswered(&mut self, now_ns: u64, period_ns: u64) {
        let answered = self.answered_up_to;
        while let Some(&(seq, decode_ns)) = self.recent.front() {
            if now_ns.saturating_sub(decode_ns) <= period_ns {
                break;
            }
            if answered.is_none_or(|a| seq > a) {
                self.missed_total += 1;
                // Remember it as answered-by-nobody so it is not counted twice.
                self.answered_up_to = Some(seq);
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
        c.on_sample(1, 0);
        c.on_sample(2, 10 * MS);
        assert!(c.accept(2, 11 * MS, 20 * MS, 10 * MS));
        assert!(
            !c.accept(2, 11 * MS, 20 * MS, 10 * MS),
            "never write the same answer twice"
        );
        assert!(
            !c.accept(1, 12 * MS, 20 * MS, 10 * MS),
            "an older answer after a newer one is stale"
        );
        assert!(
            !c.accept(9, 12 * MS, 20 * MS, 10 * MS),
            "a sample we never published"
        );
    }

    #[test]
    fn refuses_answers_to_old_samples_and_counts_misses() {
        let mut c = Cycles::default();
        c.on_sample(1, 0);
        assert!(!c.accept(1, 25 * MS, 20 * MS, 10 * MS));
        c.count_unanswered(25 * MS, 10 * MS);
        assert_eq!(c.missed_total, 1);
        c.on_sample(2, 30 * MS);
        assert!(
            c.accept(2, 42 * MS, 20 * MS, 10 * MS),
            "12 ms is fresh but late"
        );
        assert_eq!(c.missed_total, 2);
    }

    #[test]
    fn a_new_connection_forgets_old_samples() {
        let mut c = Cycles::default();
        c.on_sample(5, 0);
        c.reset_connection();
        assert!(!c.accept(5, MS, 20 * MS, 10 * MS));
    }

    #[test]
    fn window_percentiles() {
        let mut c = Cycles::default();
        for i in 0..1000u64 {
            c.on_sample(i, 0);
            assert!(c.accept(i, i + 1, u64::MAX, u64::MAX));
        }
        let (n, [p50, p99, p999, max]) = c.take_window();
        assert_eq!((n, p50, p99, p999, max), (1000, 500, 990, 999, 1000));
        assert_eq!(c.take_window().0, 0);
    }
}
