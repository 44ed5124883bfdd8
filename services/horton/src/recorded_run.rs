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
    /// A lockstep run's logger starts in the pre-run, whose clock ends just
    /// before the epoch, the run's simulated time 0 (crates/horton-lockstep):
    /// there time 0 is the epoch, not the ~1000 s of pre-run before it.
    pub fn start_ns(&self) -> u64 {
        use horton_bus::lockstep::{EPOCH_NS, PRERUN_SPAN_NS};
        let session_ns = self.sessions.first().map(|s| s.start_mono_ns);
        let first_sensor_ns = self.sensors.first().map(|s| s.stamp_ns);
        match (session_ns, first_sensor_ns) {
            (Some(s), Some(f))
                if (EPOCH_NS - PRERUN_SPAN_NS..EPOCH_NS).contains(&s) && f >= EPOCH_NS =>
            {
                EPOCH_NS
            }
            (Some(s), _) => s,
            (None, f) => f.unwrap_or(0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use horton_bus::lockstep::EPOCH_NS;

    fn session(start_mono_ns: u64) -> Session {
        Session {
            start_mono_ns,
            start_unix_ns: 0,
            pid: 1,
            namespace: "t".into(),
            writer: "test".into(),
            config_toml: String::new(),
        }
    }
    fn sensor(stamp_ns: u64) -> SensorSample {
        SensorSample {
            seq: 0,
            stamp_ns,
            mcu_time_us: 0,
            temperature_c: [25.0; horton_msgs::SMA_COUNT],
            angle_deg: [0.0; horton_msgs::LIMB_COUNT],
            valid: u32::MAX,
            mcu_seq: 0,
            _pad: 0,
        }
    }
    fn run(session_ns: u64, first_sensor_ns: u64) -> RecordedRun {
        RecordedRun {
            sessions: vec![session(session_ns)],
            sensors: vec![sensor(first_sensor_ns)],
            ..RecordedRun::default()
        }
    }

    #[test]
    fn time_zero_is_the_logger_start_or_a_lockstep_run_epoch() {
        // Real time: the logger starts a little before the first sample.
        assert_eq!(
            run(5_000_000_000_000, 5_000_300_000_000).start_ns(),
            5_000_000_000_000
        );
        // Real time on a machine up for more than the epoch's 10 000 s.
        let late = EPOCH_NS + 3_600_000_000_000;
        assert_eq!(run(late, late + 300_000_000).start_ns(), late);
        // Lockstep: the logger started in the pre-run, ~1000 s before the epoch.
        let prerun = EPOCH_NS - 999_000_000_000;
        assert_eq!(run(prerun, EPOCH_NS + 14_166_667).start_ns(), EPOCH_NS);
        // No session record: the first sample.
        let no_session = RecordedRun {
            sensors: vec![sensor(42)],
            ..RecordedRun::default()
        };
        assert_eq!(no_session.start_ns(), 42);
    }
}
