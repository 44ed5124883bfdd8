//! Writing a log: the preamble and a session record for a new file, a session
//! record for a resumed one, then one framed record per sample.

use crate::frame::{FRAME_HEADER_LEN, seal};
use crate::record::{Record, Sample, Session};
use crate::{FILE_MAGIC, FORMAT_VERSION, LogError, MAX_PAYLOAD_BYTES, codec};
use std::io::Write;

/// Writes records to `W`. Each record goes out in one `write_all`, so over a
/// `BufWriter` a record is only split when it is larger than the buffer.
pub struct LogWriter<W: Write> {
    out: W,
    frame: Vec<u8>,
    bytes_written: u64,
    records_written: u64,
}

impl<W: Write> LogWriter<W> {
    /// Starts a new log on an empty `out`: preamble, then `session`.
    pub fn create(mut out: W, session: &Session) -> Result<Self, LogError> {
        let mut preamble = [0u8; crate::PREAMBLE_LEN];
        preamble[..8].copy_from_slice(&FILE_MAGIC);
        preamble[8..].copy_from_slice(&FORMAT_VERSION.to_le_bytes());
        out.write_all(&preamble)?;
        let mut writer = Self::new(out);
        writer.bytes_written = preamble.len() as u64;
        writer.write(&Record::Session(session.clone()))?;
        Ok(writer)
    }

    /// Continues an existing log: `out` must be positioned at the end of its
    /// last whole record (see [`crate::plan_append`]). Writes `session` first
    /// so that readers see where recording stopped and started again.
    pub fn resume(out: W, session: &Session) -> Result<Self, LogError> {
        let mut writer = Self::new(out);
        writer.write(&Record::Session(session.clone()))?;
        Ok(writer)
    }

    fn new(out: W) -> Self {
        Self {
            out,
            frame: Vec::with_capacity(256),
            bytes_written: 0,
            records_written: 0,
        }
    }

    /// Records `sample`, received at `recv_ns` (CLOCK_MONOTONIC).
    pub fn write_sample(&mut self, recv_ns: u64, sample: Sample) -> Result<(), LogError> {
        self.write(&Record::Sample { recv_ns, sample })
    }

    /// Appends one record.
    pub fn write(&mut self, record: &Record) -> Result<(), LogError> {
        self.frame.clear();
        self.frame.resize(FRAME_HEADER_LEN, 0);
        codec::encode_payload(record, &mut self.frame).map_err(LogError::Encode)?;
        let payload_len = self.frame.len() - FRAME_HEADER_LEN;
        if payload_len > MAX_PAYLOAD_BYTES {
            return Err(LogError::RecordTooLarge { len: payload_len });
        }
        seal(&mut self.frame);
        self.out.write_all(&self.frame)?;
        self.bytes_written += self.frame.len() as u64;
        self.records_written += 1;
        Ok(())
    }

    pub fn flush(&mut self) -> Result<(), LogError> {
        self.out.flush()?;
        Ok(())
    }

    /// Bytes handed to `W` by this writer (the preamble included).
    pub fn bytes_written(&self) -> u64 {
        self.bytes_written
    }

    /// Records handed to `W` by this writer (its session record included).
    pub fn records_written(&self) -> u64 {
        self.records_written
    }

    pub fn get_ref(&self) -> &W {
        &self.out
    }

    pub fn into_inner(self) -> W {
        self.out
    }
}
