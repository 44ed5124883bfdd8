//! What the logger recorded (`horton.hlog`), read back for judging a run:
//! which command answered which sample, and when.

use horton_log::{Entry, LogReader, Record, RecordedSafeCommand, Sample, Session};
use horton_msgs::{DriverStats, SensorSample, Setpoint};
use std::path::Path;

/// What the logger recorded, in file order.
pub struct LogData {
    pub samples: Vec<(u64, Sample)>,
    /// Each session and the index in `samples` of the first sample after it.
    pub sessions: Vec<(usize, Session)>,
    pub damaged: usize,
    pub truncated_tail: bool,
}

impl LogData {
    pub fn read(path: &Path) -> LogData {
        let file = std::fs::File::open(path)
            .unwrap_or_else(|e| panic!("cannot open {}: {e}", path.display()));
        let reader = LogReader::new(std::io::BufReader::new(file))
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut log = LogData {
            samples: Vec::new(),
            sessions: Vec::new(),
            damaged: 0,
            truncated_tail: false,
        };
        for entry in reader {
            match entry.unwrap_or_else(|e| panic!("{}: {e}", path.display())) {
                Entry::Record {
                    record: Record::Sample { recv_ns, sample },
                    ..
                } => log.samples.push((recv_ns, sample)),
                Entry::Record {
                    record: Record::Session(s),
                    ..
                } => log.sessions.push((log.samples.len(), s)),
                Entry::Damaged { .. } => log.damaged += 1,
                Entry::TruncatedTail { .. } => log.truncated_tail = true,
            }
        }
        log
    }

    /// The recording in a run's log directory.
    pub fn of_run(log_dir: &Path) -> LogData {
        LogData::read(&log_dir.join(crate::LOG_FILE))
    }

    pub fn safe_cmds(&self) -> impl Iterator<Item = &RecordedSafeCommand> {
        self.samples.iter().filter_map(|(_, s)| match s {
            Sample::SafeCmd(c) => Some(c),
            _ => None,
        })
    }

    pub fn sensors(&self) -> impl Iterator<Item = &SensorSample> {
        self.samples.iter().filter_map(|(_, s)| match s {
            Sample::Sensor(c) => Some(c),
            _ => None,
        })
    }

    pub fn setpoints(&self) -> impl Iterator<Item = &Setpoint> {
        self.samples.iter().filter_map(|(_, s)| match s {
            Sample::Setpoint(p) => Some(p),
            _ => None,
        })
    }

    pub fn driver_stats(&self) -> impl Iterator<Item = (u64, &DriverStats)> {
        self.samples.iter().filter_map(|(recv, s)| match s {
            Sample::DriverStats(d) => Some((*recv, d)),
            _ => None,
        })
    }

    /// The sample `sensor_seq` names, as the command stamped `stamp_ns` saw
    /// it: the newest with that seq before the command (a restarted driver
    /// counts from 0 again).
    pub fn sample_answered(&self, sensor_seq: u64, stamp_ns: u64) -> Option<&SensorSample> {
        self.sensors()
            .filter(|s| s.seq == sensor_seq && s.stamp_ns <= stamp_ns)
            .max_by_key(|s| s.stamp_ns)
    }
}
