//! A whole recording in memory, by topic, for `horton replay`, `horton plot`
//! and `horton paper` (a 130-s run is about 80 000 samples, a few MB).

use horton_log::{Entry, LogReader, Record, RecordedSafeCommand, Sample, Session};
use horton_msgs::{PoseCommand, SensorSample, Setpoint, SupervisorState};
use std::path::Path;

/// Every sample of a log, per topic in log order, and its sessions.
#[derive(Debug, Clone, Default)]
pub struct RecordedRun {
    pub sessions: Vec<Session>,
    pub sensors: Vec<SensorSample>,
    pub setpoints: Vec<Setpoint>,
    pub pose_cmds: Vec<PoseCommand>,
    pub safe_cmds: Vec<RecordedSafeCommand>,
    pub states: Vec<SupervisorState>,
    /// Damaged spans and a truncated tail that were skipped.
    pub skipped: u64,
}

impl RecordedRun {
    /// Reads `path`; the error names the file.
    pub fn read(path: &Path) -> Result<RecordedRun, String> {
        let file = std::fs::File::open(path)
            .map_err(|e| format!("cannot open {}: {e}", path.display()))?;
        Self::from_reader(std::io::BufReader::new(file))
            .map_err(|e| format!("{}: {e}", path.display()))
    }

    pub fn from_reader(log: impl std::io::Read) -> Result<RecordedRun, String> {
        let mut run = RecordedRun::default();
        for entry in LogReader::new(log).map_err(|e| e.to_string())? {
            match entry.map_err(|e| e.to_string())? {
                Entry::Record { record, .. } => match record {
                    Record::Session(s) => run.sessions.push(s),
                    Record::Sample { sample, .. } => match sample {
                        Sample::Sensor(s) => run.sensors.push(s),
                        Sample::Setpoint(s) => run.setpoints.push(s),
                        Sample::PoseCmd(s) => run.pose_cmds.push(s),
                        Sample::SafeCmd(s) => run.safe_cmds.push(s),
                        Sample::SupervisorState(s) => run.states.push(s),
                        Sample::DriverStats(_) => {}
                    },
                },
                Entry::Damaged { .. } | Entry::TruncatedTail { .. } => run.skipped += 1,
            }
        }
        Ok(run)
    }

    /// The config the run was recorded with (the first session's).
    pub fn config(&self) -> Result<horton_config::Config, String> {
        let session = self
            .sessions
            .first()
            .ok_or("the log has no session record (no config)")?;
        horton_config::parse(
            &session.config_toml,
            Path::new("<the log's session record>"),
        )
        .map_err(|e| e.to_string())
    }

    /// The run's time 0 on CLOCK_MONOTONIC as far as the log knows it: the
    /// first logger session's start (the logger is the first service started).
    pub fn start_ns(&self) -> u64 {
        self.sessions.first().map_or_else(
            || self.sensors.first().map_or(0, |s| s.stamp_ns),
            |s| s.start_mono_ns,
        )
    }
}
