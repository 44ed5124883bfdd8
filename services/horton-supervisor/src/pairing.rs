//! Which sensor sample a safe command answers, and when to stop waiting.
//!
//! Every sensor sample gets exactly one `SafeCommand`: gated from the pose
//! command that answers it (same `sensor_seq`, stamped after the sample), or
//! all zeros when none came within the wait, or when a newer sample
//! superseded it. Pure: times are passed in.
//!
//! The supervisor takes the sensor queue before the pose queue, so a sample
//! and its answer that both arrive between the two are seen answer first:
//! the newest such answer is kept until its sample comes. Otherwise that
//! sample would wait out `pose_cmd_wait_s` and get zeros; in lockstep, where
//! the time stands still, the run would stall (docs/ARCHITECTURE.md section 11).

use horton_msgs::{PoseCommand, SensorSample};

/// What to gate now: a sample, and the pose command answering it if any.
pub type Answer = (SensorSample, Option<PoseCommand>);

#[derive(Debug, Clone)]
pub struct Pairing {
    pending: Option<(SensorSample, u64)>,
    /// A pose command that came before the sample it answers.
    early: Option<PoseCommand>,
    wait_ns: u64,
}

impl Pairing {
    pub fn new(wait_ns: u64) -> Self {
        Self {
            pending: None,
            early: None,
            wait_ns,
        }
    }

    /// A new sample: the one still waiting (if any) is answered with zeros;
    /// the new one at once if its command came first.
    pub fn on_sensor(&mut self, sample: SensorSample, now_ns: u64) -> [Option<Answer>; 2] {
        let superseded = self.pending.take().map(|(s, _)| (s, None));
        self.pending = Some((sample, now_ns));
        let early = self.early.take().and_then(|cmd| self.on_pose_cmd(cmd));
        [superseded, early]
    }

    /// A pose command: answers the pending sample if it is the one it names;
    /// kept for a sample not seen yet.
    pub fn on_pose_cmd(&mut self, cmd: PoseCommand) -> Option<Answer> {
        match self.pending {
            Some((s, _)) if cmd.sensor_seq == s.seq && cmd.stamp_ns >= s.stamp_ns => {
                self.pending = None;
                Some((s, Some(cmd)))
            }
            Some((s, _)) if cmd.sensor_seq <= s.seq => None,
            _ => {
                self.early = Some(cmd);
                None
            }
        }
    }

    /// The wait for the pending sample is over: answer it with zeros.
    pub fn on_time(&mut self, now_ns: u64) -> Option<Answer> {
        match self.pending {
            Some((s, arrived)) if now_ns.saturating_sub(arrived) >= self.wait_ns => {
                self.pending = None;
                Some((s, None))
            }
            _ => None,
        }
    }

    /// Nanoseconds until the pending sample's wait ends (None: nothing pending).
    pub fn time_left_ns(&self, now_ns: u64) -> Option<u64> {
        self.pending
            .map(|(_, arrived)| (arrived + self.wait_ns).saturating_sub(now_ns))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(seq: u64, stamp_ns: u64) -> SensorSample {
        SensorSample {
            seq,
            stamp_ns,
            ..SensorSample::invalid()
        }
    }
    fn cmd(sensor_seq: u64, stamp_ns: u64) -> PoseCommand {
        PoseCommand {
            seq: 0,
            stamp_ns,
            sensor_seq,
            duty: [0.5; 10],
        }
    }

    #[test]
    fn a_matching_command_answers_its_sample_once() {
        let mut p = Pairing::new(5_000_000);
        assert_eq!(p.on_sensor(sample(1, 100), 100), [None, None]);
        let (s, c) = p.on_pose_cmd(cmd(1, 200)).unwrap();
        assert_eq!((s.seq, c.unwrap().sensor_seq), (1, 1));
        assert!(
            p.on_pose_cmd(cmd(1, 300)).is_none(),
            "a duplicate answer is ignored"
        );
        assert!(p.on_time(10_000_000_000).is_none());
    }

    #[test]
    fn a_command_for_another_sample_or_older_than_it_is_ignored() {
        let mut p = Pairing::new(5_000_000);
        p.on_sensor(sample(2, 1000), 1000);
        assert!(p.on_pose_cmd(cmd(1, 2000)).is_none());
        // Same seq but stamped before the sample: left over from before a driver restart.
        assert!(p.on_pose_cmd(cmd(2, 500)).is_none());
        assert!(p.on_pose_cmd(cmd(2, 1500)).is_some());
    }

    #[test]
    fn no_answer_in_time_gives_zeros_exactly_once() {
        let mut p = Pairing::new(5_000_000);
        p.on_sensor(sample(3, 0), 0);
        assert_eq!(p.time_left_ns(1_000_000), Some(4_000_000));
        assert!(p.on_time(4_999_999).is_none());
        let (s, c) = p.on_time(5_000_000).unwrap();
        assert_eq!(s.seq, 3);
        assert!(c.is_none());
        assert!(p.on_time(6_000_000).is_none());
        assert!(
            p.on_pose_cmd(cmd(3, 6_000_000)).is_none(),
            "too late: already answered with zeros"
        );
    }

    #[test]
    fn a_newer_sample_supersedes_the_pending_one() {
        let mut p = Pairing::new(5_000_000);
        p.on_sensor(sample(4, 0), 0);
        let [superseded, early] = p.on_sensor(sample(5, 10), 10);
        assert!(early.is_none());
        let (s, c) = superseded.unwrap();
        assert_eq!((s.seq, c), (4, None));
        assert!(p.on_pose_cmd(cmd(5, 20)).is_some());
    }

    #[test]
    fn a_command_seen_before_its_sample_answers_it_when_it_comes() {
        let mut p = Pairing::new(5_000_000);
        p.on_sensor(sample(6, 0), 0);
        assert!(p.on_pose_cmd(cmd(6, 10)).is_some());
        // Sample 7 and its answer both queued; the answer is taken first.
        assert!(p.on_pose_cmd(cmd(7, 30)).is_none());
        let [superseded, early] = p.on_sensor(sample(7, 20), 40);
        assert!(superseded.is_none());
        let (s, c) = early.expect("answered at once");
        assert_eq!((s.seq, c.unwrap().sensor_seq), (7, 7));
        assert_eq!(p.time_left_ns(40), None, "nothing left waiting");
        // A kept command older than the sample it names answers nothing.
        assert!(p.on_pose_cmd(cmd(8, 50)).is_none());
        let [_, early] = p.on_sensor(sample(8, 60), 60);
        assert!(early.is_none(), "stamped before the sample");
        assert!(p.on_time(60 + 5_000_000).is_some());
        // Nor does a command for a sample already answered.
        p.on_sensor(sample(9, 100), 100);
        assert!(p.on_pose_cmd(cmd(8, 110)).is_none());
        assert!(p.on_pose_cmd(cmd(9, 120)).is_some());
    }
}
