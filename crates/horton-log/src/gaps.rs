//! Sequence-gap accounting per topic: how many samples a subscriber missed.
//!
//! `seq` restarts at 0 whenever its publisher restarts (docs/ARCHITECTURE.md section 3),
//! so a drop to 0 is a restart, not a gap. A drop to some other value is a
//! restart whose first samples were missed: it counts as a restart and as a
//! gap of `seq` samples. Samples missed while the logger itself was down
//! (across a session record) are counted apart, as `missed_while_stopped`.

use crate::record::{PerTopic, TOPICS};
use horton_msgs::Topic;

/// What one sequence number says about the stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeqEvent {
    /// The first sample seen.
    First,
    /// The one after the previous.
    InOrder,
    /// `lost` samples are missing before this one.
    Gap { lost: u64 },
    /// The publisher restarted; `lost` of its first samples are missing.
    Restart { lost: u64 },
    /// The first sample after the logger restarted; `missed` were published
    /// meanwhile (0 if the publisher restarted too: unknown).
    Resumed { missed: u64 },
}

/// Counts for one topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SeqStats {
    /// Samples seen.
    pub samples: u64,
    /// Places where samples are missing while the logger ran.
    pub gaps: u64,
    /// Samples missing at those places.
    pub lost: u64,
    /// Publisher restarts (seq went back).
    pub restarts: u64,
    /// Samples published while the logger was down (between sessions).
    pub missed_while_stopped: u64,
}

/// One topic's sequence tracker.
#[derive(Debug, Clone, Copy, Default)]
pub struct SeqTracker {
    last: Option<u64>,
    resumed: bool,
    stats: SeqStats,
}

impl SeqTracker {
    pub fn observe(&mut self, seq: u64) -> SeqEvent {
        self.stats.samples += 1;
        let resumed = std::mem::take(&mut self.resumed);
        let previous = self.last.replace(seq);
        let Some(previous) = previous else {
            return SeqEvent::First;
        };
        if resumed {
            let missed = seq.saturating_sub(previous.saturating_add(1));
            self.stats.missed_while_stopped += missed;
            return SeqEvent::Resumed { missed };
        }
        if seq == previous.wrapping_add(1) {
            SeqEvent::InOrder
        } else if seq > previous {
            let lost = seq - previous - 1;
            self.stats.gaps += 1;
            self.stats.lost += lost;
            SeqEvent::Gap { lost }
        } else {
            self.stats.restarts += 1;
            if seq > 0 {
                self.stats.gaps += 1;
                self.stats.lost += seq;
            }
            SeqEvent::Restart { lost: seq }
        }
    }

    /// The logger stopped and started again: the next jump is not a loss of
    /// the running logger.
    pub fn session_break(&mut self) {
        self.resumed = true;
    }

    pub fn stats(&self) -> SeqStats {
        self.stats
    }
}

/// Trackers for all five topics.
#[derive(Debug, Clone, Default)]
pub struct GapCounter {
    trackers: PerTopic<SeqTracker>,
}

impl GapCounter {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn observe(&mut self, topic: Topic, seq: u64) -> SeqEvent {
        self.trackers.get_mut(topic).observe(seq)
    }

    /// A new session begins (see [`SeqTracker::session_break`]).
    pub fn session_break(&mut self) {
        for topic in TOPICS {
            self.trackers.get_mut(topic).session_break();
        }
    }

    pub fn stats(&self, topic: Topic) -> SeqStats {
        self.trackers.get(topic).stats()
    }

    /// Samples lost by the running logger, per topic.
    pub fn lost(&self) -> PerTopic<u64> {
        PerTopic(TOPICS.map(|t| self.stats(t).lost))
    }

    pub fn all(&self) -> PerTopic<SeqStats> {
        PerTopic(TOPICS.map(|t| self.stats(t)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(seqs: &[u64]) -> (Vec<SeqEvent>, SeqStats) {
        let mut t = SeqTracker::default();
        let events = seqs.iter().map(|&s| t.observe(s)).collect();
        (events, t.stats())
    }

    #[test]
    fn contiguous_stream_has_no_gaps() {
        let (events, stats) = run(&[5, 6, 7, 8]);
        assert_eq!(events[0], SeqEvent::First);
        assert!(events[1..].iter().all(|e| *e == SeqEvent::InOrder));
        assert_eq!(
            (stats.samples, stats.gaps, stats.lost, stats.restarts),
            (4, 0, 0, 0)
        );
    }

    #[test]
    fn a_jump_is_a_gap_of_the_missing_samples() {
        let (events, stats) = run(&[0, 1, 4, 5, 9]);
        assert_eq!(events[2], SeqEvent::Gap { lost: 2 });
        assert_eq!(events[4], SeqEvent::Gap { lost: 3 });
        assert_eq!((stats.gaps, stats.lost, stats.restarts), (2, 5, 0));
    }

    #[test]
    fn back_to_zero_is_a_restart_not_a_gap() {
        let (events, stats) = run(&[10, 11, 12, 0, 1, 2]);
        assert_eq!(events[3], SeqEvent::Restart { lost: 0 });
        assert_eq!(events[4], SeqEvent::InOrder);
        assert_eq!((stats.gaps, stats.lost, stats.restarts), (0, 0, 1));
    }

    #[test]
    fn back_to_nonzero_is_a_restart_with_its_first_samples_lost() {
        let (events, stats) = run(&[10, 11, 3, 4]);
        assert_eq!(events[2], SeqEvent::Restart { lost: 3 });
        assert_eq!((stats.gaps, stats.lost, stats.restarts), (1, 3, 1));
    }

    #[test]
    fn a_session_break_counts_the_jump_apart() {
        let mut t = SeqTracker::default();
        t.observe(0);
        t.observe(1);
        t.session_break();
        assert_eq!(t.observe(50), SeqEvent::Resumed { missed: 48 });
        assert_eq!(t.observe(52), SeqEvent::Gap { lost: 1 });
        let s = t.stats();
        assert_eq!(
            (s.missed_while_stopped, s.gaps, s.lost, s.restarts),
            (48, 1, 1, 0)
        );
    }

    #[test]
    fn topics_are_counted_separately() {
        let mut g = GapCounter::new();
        for seq in [0, 1, 2] {
            g.observe(Topic::Sensor, seq);
        }
        for seq in [0, 5] {
            g.observe(Topic::SafeCmd, seq);
        }
        assert_eq!(g.stats(Topic::Sensor).lost, 0);
        assert_eq!(g.stats(Topic::SafeCmd).lost, 4);
        assert_eq!(g.lost().0, [0, 0, 0, 4, 0, 0]);
    }
}
