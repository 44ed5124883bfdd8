//! The periodic line about the link's health: the decoder's rejects, what
//! was lost on the way out and what was injected. At most one line per
//! interval, and only when something in it changed.

use horton_protocol::DecoderStats;

use crate::faults::LineFaultCounts;

/// Everything the line reports.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    pub rx: DecoderStats,
    /// Bytes the pseudo-terminal refused (its buffer full: nobody reading).
    pub tx_dropped_bytes: u64,
    pub tx_faults: LineFaultCounts,
    pub rx_faults: LineFaultCounts,
    pub commands_delayed: u64,
    pub hold_expiries: u64,
}

impl LinkStats {
    /// The stats without the counts that grow in normal operation.
    fn trouble(&self) -> Self {
        Self {
            rx: DecoderStats {
                frames_ok: 0,
                ..self.rx
            },
            ..*self
        }
    }

    pub fn line(&self) -> String {
        let r = &self.rx;
        let mut s = format!(
            "rx frames ok {}, bad CRC {}, malformed {}, oversize {}, bad version {}, dropped bytes {}; \
             tx bytes dropped {}; hold expiries {}",
            r.frames_ok,
            r.bad_crc,
            r.malformed,
            r.oversize,
            r.bad_version,
            r.dropped_bytes,
            self.tx_dropped_bytes,
            self.hold_expiries
        );
        let injected = [self.tx_faults, self.rx_faults]
            .iter()
            .any(|c| *c != LineFaultCounts::default())
            || self.commands_delayed > 0;
        if injected {
            let (t, x) = (self.tx_faults, self.rx_faults);
            s.push_str(&format!(
                "; injected: bits flipped tx {} rx {}, garbage runs tx {} rx {}, commands delayed {}",
                t.bits_flipped, x.bits_flipped, t.garbage_runs, x.garbage_runs, self.commands_delayed
            ));
        }
        s
    }
}

#[derive(Debug, Clone)]
pub struct Reporter {
    interval_ns: u64,
    last_print_ns: Option<u64>,
    printed: LinkStats,
}

impl Reporter {
    pub fn new(interval_ns: u64) -> Self {
        Self {
            interval_ns,
            last_print_ns: None,
            printed: LinkStats::default(),
        }
    }

    /// The line to print at `now_ns`, if any.
    pub fn poll(&mut self, now_ns: u64, stats: &LinkStats) -> Option<String> {
        let quiet = self
            .last_print_ns
            .is_some_and(|t| now_ns.saturating_sub(t) < self.interval_ns);
        if quiet || stats.trouble() == self.printed.trouble() {
            return None;
        }
        self.last_print_ns = Some(now_ns);
        self.printed = *stats;
        Some(stats.line())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    #[test]
    fn prints_changes_at_most_once_per_interval() {
        let mut r = Reporter::new(5 * S);
        let mut st = LinkStats::default();
        st.rx.frames_ok = 100;
        assert_eq!(r.poll(0, &st), None, "good frames alone are not news");
        st.rx.bad_crc = 1;
        let line = r.poll(S, &st).expect("first change is printed at once");
        assert!(line.contains("bad CRC 1") && line.contains("frames ok 100"));
        assert!(!line.contains("injected"));
        st.rx.bad_crc = 2;
        assert_eq!(r.poll(2 * S, &st), None, "within the interval");
        assert!(r.poll(6 * S, &st).unwrap().contains("bad CRC 2"));
        st.rx.frames_ok = 5000;
        assert_eq!(r.poll(20 * S, &st), None, "no new trouble");
        st.rx_faults.bits_flipped = 3;
        assert!(
            r.poll(21 * S, &st)
                .unwrap()
                .contains("bits flipped tx 0 rx 3")
        );
    }
}
