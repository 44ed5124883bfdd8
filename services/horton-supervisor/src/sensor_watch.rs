//! Whether the supervisor wakes for sensor samples, in lockstep.
//!
//! What the supervisor acts on is the pose command, and by the time it
//! comes the sample it answers is normally in the supervisor's queue: the
//! driver hands a sample to the subscribers before it wakes any. Waking for
//! the sample as well costs one wake-up per period, on the chain that sets
//! a lockstep run's speed. But a sample's wait (`pose_cmd_wait_s`) counts
//! from when the supervisor takes it, which is its arrival only for a
//! supervisor woken by it. On the lockstep clock (docs/ARCHITECTURE.md
//! section 11) the time stands still from a sensor frame reaching the host
//! until the host's next command frame (or 1 s of wall time): in a run
//! where every frame is answered, that is the sample's own answer, so the
//! time it is taken at is its arrival. With line faults or a hold-back
//! window, the driver's keep-alive can release the clock first and the wait
//! is then approximate, by up to a period. In real time it always listens.
//!
//! - **Listening** (at start, and from the first sample answered without a
//!   pose command): it wakes for every sample.
//! - **Answered** (from a pose command answering a sample): it wakes for
//!   pose commands, the arm state and one deadline, `period + min(wait,
//!   period)` after the last answer, when the next answer is overdue; then
//!   it takes what is queued and listens again. A controller that answers
//!   a sample before it has reached this queue (woken by something else) is
//!   kept as an early answer (pairing.rs) and served by that deadline at
//!   the latest.
//!
//! Pure: times are passed in.

/// How one wake-up's answers went, for [`SensorWatch::after_wake`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Answered {
    /// A pose command answered a sample.
    pub by_pose_cmd: bool,
    /// A sample was gated without one (its wait ran out, or a newer sample
    /// superseded it).
    pub without_pose_cmd: bool,
}

#[derive(Debug, Clone)]
pub struct SensorWatch {
    /// `period + min(pose_cmd_wait_s, period)`: how long after an answer
    /// the next is overdue (a sample never waits past the next one).
    overdue_ns: u64,
    /// `None`: listening. `Some(t)`: answered; the next answer is overdue at `t`.
    overdue_at_ns: Option<u64>,
}

impl SensorWatch {
    pub fn new(period_ns: u64, wait_ns: u64) -> Self {
        Self {
            overdue_ns: period_ns + wait_ns.min(period_ns),
            overdue_at_ns: None,
        }
    }

    /// Whether the supervisor is to wake for every sensor sample.
    pub fn listening(&self) -> bool {
        self.overdue_at_ns.is_none()
    }

    /// Nanoseconds until the next answer is overdue (None: listening).
    pub fn time_left_ns(&self, now_ns: u64) -> Option<u64> {
        self.overdue_at_ns.map(|t| t.saturating_sub(now_ns))
    }

    /// After a wake-up's answers (taken at `now_ns`): a sample gated without
    /// a pose command, or an overdue answer, means listening again;
    /// otherwise a pose command's answer means waking only for the next.
    pub fn after_wake(&mut self, answered: Answered, now_ns: u64) {
        let overdue = self.overdue_at_ns.is_some_and(|t| now_ns >= t);
        self.overdue_at_ns = if answered.without_pose_cmd || (overdue && !answered.by_pose_cmd) {
            None
        } else if answered.by_pose_cmd {
            Some(now_ns + self.overdue_ns)
        } else {
            self.overdue_at_ns
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PERIOD: u64 = 10_000_000;
    const WAIT: u64 = 5_000_000;
    const POSE: Answered = Answered {
        by_pose_cmd: true,
        without_pose_cmd: false,
    };
    const NO_POSE_CMD: Answered = Answered {
        by_pose_cmd: false,
        without_pose_cmd: true,
    };
    const NOTHING: Answered = Answered {
        by_pose_cmd: false,
        without_pose_cmd: false,
    };

    #[test]
    fn it_listens_until_a_pose_command_answers() {
        let mut w = SensorWatch::new(PERIOD, WAIT);
        assert!(w.listening());
        assert_eq!(w.time_left_ns(0), None);
        w.after_wake(NOTHING, 1_000);
        assert!(w.listening(), "nothing answered yet");
        w.after_wake(POSE, 2_000);
        assert!(!w.listening());
        assert_eq!(w.time_left_ns(2_000), Some(PERIOD + WAIT));
    }

    #[test]
    fn each_answer_moves_the_deadline_and_an_early_wake_keeps_it() {
        let mut w = SensorWatch::new(PERIOD, WAIT);
        w.after_wake(POSE, 0);
        w.after_wake(POSE, PERIOD);
        assert_eq!(w.time_left_ns(PERIOD), Some(PERIOD + WAIT));
        // Woken for something else (the arm state) before the deadline.
        w.after_wake(NOTHING, PERIOD + 3_000_000);
        assert!(!w.listening());
        assert_eq!(
            w.time_left_ns(PERIOD + 3_000_000),
            Some(PERIOD + WAIT - 3_000_000)
        );
    }

    #[test]
    fn an_overdue_answer_means_listening_again() {
        let mut w = SensorWatch::new(PERIOD, WAIT);
        w.after_wake(POSE, 0);
        w.after_wake(NOTHING, PERIOD + WAIT - 1);
        assert!(!w.listening(), "not overdue yet");
        w.after_wake(NOTHING, PERIOD + WAIT);
        assert!(w.listening(), "the answer is overdue");
        assert_eq!(w.time_left_ns(PERIOD + WAIT), None);
    }

    #[test]
    fn a_sample_gated_without_a_pose_command_means_listening_again_even_beside_an_answer() {
        let mut w = SensorWatch::new(PERIOD, WAIT);
        w.after_wake(POSE, 0);
        w.after_wake(NO_POSE_CMD, 1_000);
        assert!(w.listening());
        // A superseded sample's zeros and its successor's answer in one wake.
        w.after_wake(POSE, 2_000);
        w.after_wake(
            Answered {
                by_pose_cmd: true,
                without_pose_cmd: true,
            },
            3_000,
        );
        assert!(
            w.listening(),
            "a sample went unanswered: listen for the next"
        );
    }

    #[test]
    fn a_wait_longer_than_a_period_is_capped_at_a_period() {
        let mut w = SensorWatch::new(PERIOD, 30 * PERIOD);
        w.after_wake(POSE, 0);
        assert_eq!(w.time_left_ns(0), Some(2 * PERIOD));
    }

    #[test]
    fn an_answer_at_the_deadline_keeps_it_answered() {
        let mut w = SensorWatch::new(PERIOD, WAIT);
        w.after_wake(POSE, 0);
        w.after_wake(POSE, PERIOD + WAIT);
        assert!(!w.listening());
        assert_eq!(w.time_left_ns(PERIOD + WAIT), Some(PERIOD + WAIT));
    }
}
