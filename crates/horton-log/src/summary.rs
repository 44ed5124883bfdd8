//! What a whole log holds: records, gaps and sessions per topic, the damage
//! found, and where the last whole record ends (where an appender resumes).

use crate::frame::Damage;
use crate::gaps::{GapCounter, SeqStats};
use crate::reader::{Entry, LogReader};
use crate::record::{PerTopic, Record, Session};
use crate::{LogError, PREAMBLE_LEN};
use std::io::Read;

/// A session record and where it is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SessionMark {
    pub offset: u64,
    pub session: Session,
}

/// A damaged span of the log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DamagedSpan {
    pub offset: u64,
    pub len: u64,
    pub damage: Damage,
}

/// Everything a reader learns from a log.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Summary {
    /// Sessions in file order; the first is the one that created the file.
    pub sessions: Vec<SessionMark>,
    /// Sequence statistics per topic; `samples` is the record count.
    pub topics: PerTopic<SeqStats>,
    pub damaged: Vec<DamagedSpan>,
    /// `(offset, len)` of an unfinished last record.
    pub truncated_tail: Option<(u64, u64)>,
    /// End of the last whole record: the preamble's end if there is none.
    pub end_of_last_record: u64,
    /// Bytes read.
    pub total_bytes: u64,
}

impl Summary {
    /// Records of `topic`.
    pub fn records(&self, topic: horton_msgs::Topic) -> u64 {
        self.topics.get(topic).samples
    }
}

/// Folds entries into a [`Summary`]; used by [`summarize`] and the exporter.
#[derive(Debug, Default)]
pub(crate) struct Summarizer {
    summary: Summary,
    gaps: GapCounter,
}

impl Summarizer {
    pub(crate) fn new() -> Self {
        Self {
            summary: Summary {
                end_of_last_record: PREAMBLE_LEN as u64,
                total_bytes: PREAMBLE_LEN as u64,
                ..Summary::default()
            },
            gaps: GapCounter::new(),
        }
    }

    pub(crate) fn observe(&mut self, entry: &Entry) {
        let s = &mut self.summary;
        match entry {
            Entry::Record {
                offset,
                len,
                record,
            } => {
                match record {
                    Record::Session(session) => {
                        if !s.sessions.is_empty() {
                            self.gaps.session_break();
                        }
                        s.sessions.push(SessionMark {
                            offset: *offset,
                            session: session.clone(),
                        });
                    }
                    Record::Sample { sample, .. } => {
                        self.gaps.observe(sample.topic(), sample.seq());
                    }
                }
                s.end_of_last_record = offset + len;
                s.total_bytes = s.total_bytes.max(s.end_of_last_record);
            }
            Entry::Damaged {
                offset,
                len,
                damage,
            } => {
                // A checksum-good but undecodable record is still whole.
                if matches!(damage, Damage::Undecodable(_)) {
                    s.end_of_last_record = offset + len;
                }
                s.damaged.push(DamagedSpan {
                    offset: *offset,
                    len: *len,
                    damage: damage.clone(),
                });
                s.total_bytes = s.total_bytes.max(offset + len);
            }
            Entry::TruncatedTail { offset, len } => {
                s.truncated_tail = Some((*offset, *len));
                s.total_bytes = s.total_bytes.max(offset + len);
            }
        }
    }

    pub(crate) fn finish(mut self) -> Summary {
        self.summary.topics = self.gaps.all();
        self.summary
    }
}

/// Reads a whole log and summarises it.
pub fn summarize(log: impl Read) -> Result<Summary, LogError> {
    let mut summarizer = Summarizer::new();
    for entry in LogReader::new(log)? {
        summarizer.observe(&entry?);
    }
    Ok(summarizer.finish())
}

/// How a writer continues an existing file.
#[derive(Debug, Clone, PartialEq)]
pub enum AppendPlan {
    /// Empty, or cut inside the preamble: start over at byte 0 with
    /// [`crate::LogWriter::create`]. `discarded_bytes` were there.
    Fresh { discarded_bytes: u64 },
    /// Truncate the file to `keep_bytes` (the end of its last whole record),
    /// seek there and continue with [`crate::LogWriter::resume`];
    /// `discarded_bytes` (a torn or damaged tail) go.
    Resume {
        keep_bytes: u64,
        discarded_bytes: u64,
        summary: Box<Summary>,
    },
}

/// Decides how to append to the log read from `existing`. A file that is not
/// a Horton log, or another format version, is an error: the caller must not
/// write into it (move it aside instead).
pub fn plan_append(existing: impl Read) -> Result<AppendPlan, LogError> {
    match summarize(existing) {
        Ok(summary) => Ok(AppendPlan::Resume {
            keep_bytes: summary.end_of_last_record,
            discarded_bytes: summary.total_bytes - summary.end_of_last_record,
            summary: Box::new(summary),
        }),
        Err(LogError::TruncatedPreamble { len }) => Ok(AppendPlan::Fresh {
            discarded_bytes: len as u64,
        }),
        Err(e) => Err(e),
    }
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} bytes, {} session{}",
            self.total_bytes,
            self.sessions.len(),
            if self.sessions.len() == 1 { "" } else { "s" },
        )?;
        for (i, mark) in self.sessions.iter().enumerate() {
            let s = &mark.session;
            writeln!(
                f,
                "  session {} at byte {}: {} (pid {}), namespace {}, started at monotonic {} ns, unix {} ns",
                i + 1,
                mark.offset,
                s.writer,
                s.pid,
                s.namespace,
                s.start_mono_ns,
                s.start_unix_ns
            )?;
        }
        for (topic, t) in self.topics.iter() {
            write!(
                f,
                "  {}: {} records, {} gaps ({} samples lost), {} publisher restarts",
                topic.suffix(),
                t.samples,
                t.gaps,
                t.lost,
                t.restarts
            )?;
            if t.missed_while_stopped > 0 {
                write!(
                    f,
                    ", {} published while the logger was down",
                    t.missed_while_stopped
                )?;
            }
            writeln!(f)?;
        }
        for d in &self.damaged {
            writeln!(
                f,
                "  damaged record at byte {} ({}), {} bytes skipped",
                d.offset, d.damage, d.len
            )?;
        }
        if let Some((offset, len)) = self.truncated_tail {
            writeln!(f, "  truncated tail of {len} bytes at byte {offset}")?;
        }
        Ok(())
    }
}
