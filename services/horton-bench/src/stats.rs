//! Percentiles of a set of latencies (nearest rank, on the sorted values).

use serde::Serialize;

/// p50/p99/p99.9/max of a set of latencies, in microseconds, and how many.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Percentiles {
    pub count: usize,
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}

/// Nearest-rank percentile `q` (0..=1) of sorted values.
pub fn nearest_rank(sorted: &[u64], q: f64) -> u64 {
    assert!(!sorted.is_empty(), "a percentile of nothing");
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

impl Percentiles {
    /// Of latencies in nanoseconds; `None` if there are none.
    pub fn of_ns(values: &[u64]) -> Option<Percentiles> {
        if values.is_empty() {
            return None;
        }
        let mut sorted = values.to_vec();
        sorted.sort_unstable();
        let us = |ns: u64| ns as f64 / 1000.0;
        Some(Percentiles {
            count: sorted.len(),
            p50_us: us(nearest_rank(&sorted, 0.5)),
            p99_us: us(nearest_rank(&sorted, 0.99)),
            p999_us: us(nearest_rank(&sorted, 0.999)),
            max_us: us(*sorted.last().unwrap()),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_of_a_hundred() {
        let v: Vec<u64> = (1..=100).map(|i| i * 1000).collect();
        let p = Percentiles::of_ns(&v).unwrap();
        assert_eq!(
            (p.p50_us, p.p99_us, p.p999_us, p.max_us),
            (50.0, 99.0, 100.0, 100.0)
        );
        assert!(Percentiles::of_ns(&[]).is_none());
    }
}
