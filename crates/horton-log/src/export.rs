//! Exporting a log to one CSV per topic.

use crate::LogError;
use crate::csv::{csv_file_name, write_csv_header, write_csv_row};
use crate::reader::{Entry, LogReader};
use crate::record::{PerTopic, Record, TOPICS};
use crate::summary::{Summarizer, Summary};
use horton_msgs::Topic;
use std::io::{BufWriter, Read, Write};
use std::path::Path;

/// What an export wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportSummary {
    /// Data rows written per topic (header not counted).
    pub rows: PerTopic<u64>,
    /// The log's summary: sessions, gaps, damage, truncated tail.
    pub log: Summary,
}

/// Writes `sensor.csv`, `setpoint.csv`, `pose_cmd.csv`, `safe_cmd.csv`,
/// `driver_stats.csv` and `supervisor_state.csv` (one per recorded topic) into `out_dir` (created if missing), each with a
/// header row, even when a topic has no records. Damage in the log is
/// skipped and reported in the returned summary, not an error.
pub fn export_csv(log: impl Read, out_dir: &Path) -> Result<ExportSummary, LogError> {
    std::fs::create_dir_all(out_dir)?;
    export_csv_with(log, |topic| {
        std::fs::File::create(out_dir.join(csv_file_name(topic))).map(BufWriter::new)
    })
}

/// [`export_csv`] with the writers supplied by `open` (called once per topic,
/// before any record is read), so the export itself touches no files.
pub fn export_csv_with<W: Write>(
    log: impl Read,
    mut open: impl FnMut(Topic) -> std::io::Result<W>,
) -> Result<ExportSummary, LogError> {
    let reader = LogReader::new(log)?;
    let mut outs = Vec::with_capacity(TOPICS.len());
    for topic in TOPICS {
        let mut out = open(topic)?;
        write_csv_header(&mut out, topic)?;
        outs.push(out);
    }
    let mut rows = PerTopic::<u64>::default();
    let mut summarizer = Summarizer::new();
    for entry in reader {
        let entry = entry?;
        if let Entry::Record {
            record: Record::Sample { recv_ns, sample },
            ..
        } = &entry
        {
            let topic = sample.topic();
            let index = crate::topic_index(topic).expect("a log sample's topic is recorded");
            write_csv_row(&mut outs[index], *recv_ns, sample)?;
            *rows.get_mut(topic) += 1;
        }
        summarizer.observe(&entry);
    }
    for out in &mut outs {
        out.flush()?;
    }
    Ok(ExportSummary {
        rows,
        log: summarizer.finish(),
    })
}
