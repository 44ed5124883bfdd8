//! What a log holds: samples of the six recorded topics with their receive times, and
//! session markers written each time a logger (re)opens the file.

use horton_msgs::{
    DriverStats, PoseCommand, SafeCommand, SensorSample, Setpoint, SupervisorState, Topic,
};

/// How many topics are recorded.
pub const RECORDED_TOPICS: usize = 6;

/// The recorded topics, in the order used by [`PerTopic`] and the docs.
pub const TOPICS: [Topic; RECORDED_TOPICS] = [
    Topic::Sensor,
    Topic::Setpoint,
    Topic::PoseCmd,
    Topic::SafeCmd,
    Topic::DriverStats,
    Topic::SupervisorState,
];

/// The position of `topic` in [`TOPICS`]; None for a topic that is not
/// recorded (arm_state: disarm and e-stop show in safe_cmd's fault bits).
pub const fn topic_index(topic: Topic) -> Option<usize> {
    match topic {
        Topic::Sensor => Some(0),
        Topic::Setpoint => Some(1),
        Topic::PoseCmd => Some(2),
        Topic::SafeCmd => Some(3),
        Topic::DriverStats => Some(4),
        Topic::SupervisorState => Some(5),
        Topic::ArmState => None,
    }
}

/// One value per recorded topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PerTopic<T>(pub [T; RECORDED_TOPICS]);

impl<T> PerTopic<T> {
    /// The value of a recorded topic ([`TOPICS`]); None for another.
    pub fn try_get(&self, topic: Topic) -> Option<&T> {
        topic_index(topic).map(|i| &self.0[i])
    }
    /// The value of `topic`, which must be one of [`TOPICS`] (the samples
    /// of a log only ever are); see [`PerTopic::try_get`].
    pub fn get(&self, topic: Topic) -> &T {
        self.try_get(topic)
            .unwrap_or_else(|| panic!("{topic:?} is not a recorded topic"))
    }
    pub fn get_mut(&mut self, topic: Topic) -> &mut T {
        match topic_index(topic) {
            Some(i) => &mut self.0[i],
            None => panic!("{topic:?} is not a recorded topic"),
        }
    }
    /// Each topic with its value, in [`TOPICS`] order.
    pub fn iter(&self) -> impl Iterator<Item = (Topic, &T)> {
        TOPICS.iter().copied().zip(self.0.iter())
    }
}

/// A `SafeCommand` as recorded: the same fields, but a type of the log's own,
/// so that reading a log never fabricates a command that could be sent
/// (only the supervisor's gate builds `SafeCommand`s).
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct RecordedSafeCommand {
    pub seq: u64,
    pub stamp_ns: u64,
    pub sensor_seq: u64,
    pub duty: [f32; horton_msgs::SMA_COUNT],
    pub u_max: [f32; horton_msgs::SMA_COUNT],
    pub requested: [f32; horton_msgs::SMA_COUNT],
    pub limited: u32,
    pub faults: u32,
}

impl From<&SafeCommand> for RecordedSafeCommand {
    fn from(s: &SafeCommand) -> Self {
        Self {
            seq: s.seq,
            stamp_ns: s.stamp_ns,
            sensor_seq: s.sensor_seq,
            duty: s.duty,
            u_max: s.u_max,
            requested: s.requested,
            limited: s.limited,
            faults: s.faults,
        }
    }
}

/// A sample of any recorded topic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sample {
    Sensor(SensorSample),
    Setpoint(Setpoint),
    PoseCmd(PoseCommand),
    SafeCmd(RecordedSafeCommand),
    DriverStats(DriverStats),
    SupervisorState(SupervisorState),
}

impl Sample {
    pub const fn topic(&self) -> Topic {
        match self {
            Sample::Sensor(_) => Topic::Sensor,
            Sample::Setpoint(_) => Topic::Setpoint,
            Sample::PoseCmd(_) => Topic::PoseCmd,
            Sample::SafeCmd(_) => Topic::SafeCmd,
            Sample::DriverStats(_) => Topic::DriverStats,
            Sample::SupervisorState(_) => Topic::SupervisorState,
        }
    }

    /// The publisher's sequence number.
    pub const fn seq(&self) -> u64 {
        match self {
            Sample::Sensor(s) => s.seq,
            Sample::Setpoint(s) => s.seq,
            Sample::PoseCmd(s) => s.seq,
            Sample::SafeCmd(s) => s.seq,
            Sample::DriverStats(s) => s.seq,
            Sample::SupervisorState(s) => s.seq,
        }
    }
}

impl From<SensorSample> for Sample {
    fn from(s: SensorSample) -> Self {
        Sample::Sensor(s)
    }
}
impl From<Setpoint> for Sample {
    fn from(s: Setpoint) -> Self {
        Sample::Setpoint(s)
    }
}
impl From<PoseCommand> for Sample {
    fn from(s: PoseCommand) -> Self {
        Sample::PoseCmd(s)
    }
}
impl From<SafeCommand> for Sample {
    fn from(s: SafeCommand) -> Self {
        Sample::SafeCmd(RecordedSafeCommand::from(&s))
    }
}
impl From<DriverStats> for Sample {
    fn from(s: DriverStats) -> Self {
        Sample::DriverStats(s)
    }
}
impl From<SupervisorState> for Sample {
    fn from(s: SupervisorState) -> Self {
        Sample::SupervisorState(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_topic_has_an_index_or_none_and_none_panics() {
        for (i, t) in TOPICS.iter().enumerate() {
            assert_eq!(topic_index(*t), Some(i));
        }
        assert_eq!(topic_index(Topic::ArmState), None);
        let p = PerTopic([1u8, 2, 3, 4, 5, 6]);
        assert_eq!(p.try_get(Topic::ArmState), None);
        assert_eq!(p.try_get(Topic::SupervisorState), Some(&6));
    }
}

/// Who opened the log and with which config. The first record of a file is
/// one; a restarted logger appends another, so the gap between the last
/// sample before it and `start_mono_ns` is the time nothing was recorded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Session {
    /// CLOCK_MONOTONIC when the writer opened the file (same clock as `recv_ns`).
    pub start_mono_ns: u64,
    /// Wall clock (Unix epoch) at the same moment, to place the run in time.
    pub start_unix_ns: u64,
    /// The writer's process id.
    pub pid: u32,
    /// The bus namespace recorded.
    pub namespace: String,
    /// The writing program and its version, e.g. `horton-logger 0.1.0`.
    pub writer: String,
    /// The full config the stack ran with, as TOML.
    pub config_toml: String,
}

/// One record of the log.
#[derive(Debug, Clone, PartialEq)]
pub enum Record {
    /// A sample as received, at `recv_ns` (CLOCK_MONOTONIC).
    Sample { recv_ns: u64, sample: Sample },
    /// A writer opened the file here.
    Session(Session),
}
