//! Saying so when the logger loses samples: one line when the count grows,
//! at most once per second, however often it grows.

use horton_log::{PerTopic, TOPICS};

const REPORT_INTERVAL_NS: u64 = 1_000_000_000;

/// Remembers what was last reported and when.
#[derive(Debug, Default)]
pub struct LossReport {
    reported: PerTopic<u64>,
    last_report_ns: Option<u64>,
}

impl LossReport {
    /// A line to print, if the totals in `lost` grew since the last line and
    /// the last line is at least a second old.
    pub fn check(&mut self, now_ns: u64, lost: &PerTopic<u64>) -> Option<String> {
        if *lost == self.reported {
            return None;
        }
        if let Some(last) = self.last_report_ns
            && now_ns.saturating_sub(last) < REPORT_INTERVAL_NS
        {
            return None;
        }
        let grown: Vec<String> = TOPICS
            .iter()
            .filter_map(|&t| {
                let new = lost.get(t).saturating_sub(*self.reported.get(t));
                (new > 0).then(|| format!("{new} {} samples", t.suffix()))
            })
            .collect();
        let total: u64 = lost.0.iter().sum();
        self.reported = *lost;
        self.last_report_ns = Some(now_ns);
        Some(format!(
            "logger: lost {} (seq gap; {total} lost since start; the logger fell behind, \
             a larger [logger] buffer_samples helps)",
            grown.join(", ")
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    fn lost(sensor: u64, safe: u64) -> PerTopic<u64> {
        PerTopic([sensor, 0, 0, safe, 0, 0])
    }

    #[test]
    fn nothing_lost_nothing_said() {
        let mut r = LossReport::default();
        assert_eq!(r.check(5 * S, &lost(0, 0)), None);
    }

    #[test]
    fn growth_is_reported_with_the_increase_per_topic() {
        let mut r = LossReport::default();
        let line = r.check(10 * S, &lost(12, 0)).expect("a line");
        assert!(
            line.starts_with("logger: lost 12 sensor samples (seq gap"),
            "{line}"
        );
        assert_eq!(r.check(12 * S, &lost(12, 0)), None, "no growth, no line");
        let line = r.check(13 * S, &lost(15, 2)).expect("a line");
        assert!(
            line.contains("lost 3 sensor samples, 2 safe_cmd samples")
                && line.contains("17 lost since start"),
            "{line}"
        );
    }

    #[test]
    fn at_most_one_line_per_second() {
        let mut r = LossReport::default();
        assert!(r.check(10 * S, &lost(1, 0)).is_some());
        assert_eq!(r.check(10 * S + S / 2, &lost(2, 0)), None);
        assert_eq!(r.check(11 * S - 1, &lost(3, 0)), None);
        // What grew meanwhile is reported together once the second is over.
        let line = r.check(11 * S, &lost(4, 0)).expect("a line");
        assert!(line.contains("lost 3 sensor samples"), "{line}");
    }
}
