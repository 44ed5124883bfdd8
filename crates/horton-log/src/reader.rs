//! Reading a log record by record from any `Read`, with bounded memory.
//!
//! Damage is reported, not fatal: a record whose checksum fails is skipped up
//! to the next whole record (found by its magic and checksum) and reported
//! with its byte offset; bytes at the end that are the start of a record
//! (a writer killed mid-write) are reported as a truncated tail.

use crate::frame::{Damage, FRAME_HEADER_LEN, Probe, RECORD_MAGIC, probe};
use crate::record::Record;
use crate::{FILE_MAGIC, FORMAT_VERSION, LogError, PREAMBLE_LEN, codec};
use std::io::{self, Read};

const READ_CHUNK: usize = 64 * 1024;

/// One step through a log.
// Entries are handled one at a time; boxing the record would cost an
// allocation per record read.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Entry {
    /// A whole record of `len` bytes (its frame included) at byte `offset`.
    Record {
        offset: u64,
        len: u64,
        record: Record,
    },
    /// `len` bytes at `offset` that are not a whole record; reading goes on
    /// after them.
    Damaged {
        offset: u64,
        len: u64,
        damage: Damage,
    },
    /// The last `len` bytes, from `offset`, are an unfinished record: the
    /// writer stopped mid-record. Always the last entry.
    TruncatedTail { offset: u64, len: u64 },
}

impl std::fmt::Display for Entry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Entry::Record { offset, .. } => write!(f, "record at byte {offset}"),
            Entry::Damaged {
                offset,
                len,
                damage,
            } => write!(
                f,
                "damaged record at byte {offset} ({damage}), {len} bytes skipped"
            ),
            Entry::TruncatedTail { offset, len } => {
                write!(f, "truncated tail of {len} bytes at byte {offset}")
            }
        }
    }
}

/// Iterates the entries of a log. Only I/O errors and a bad preamble are errors.
pub struct LogReader<R: Read> {
    src: R,
    /// Read bytes in `buf[start..end]`; the rest is scratch space that is
    /// zeroed once when it grows, not on every read (a source that trickles
    /// one byte per read would otherwise cost a chunk's memset per byte).
    buf: Vec<u8>,
    /// Index in `buf` of the byte at file offset `offset`.
    start: usize,
    end: usize,
    offset: u64,
    eof: bool,
    done: bool,
}

impl<R: Read> LogReader<R> {
    /// Checks the preamble (magic and format version).
    pub fn new(src: R) -> Result<Self, LogError> {
        let mut reader = Self {
            src,
            buf: Vec::new(),
            start: 0,
            end: 0,
            offset: 0,
            eof: false,
            done: false,
        };
        let avail = reader.fill(PREAMBLE_LEN)?;
        let head = &reader.buf[..avail];
        let magic_part = &head[..avail.min(FILE_MAGIC.len())];
        if magic_part != &FILE_MAGIC[..magic_part.len()] {
            return Err(LogError::NotAHortonLog {
                found: magic_part.to_vec(),
            });
        }
        if avail < PREAMBLE_LEN {
            return Err(LogError::TruncatedPreamble { len: avail });
        }
        let version = u32::from_le_bytes(head[8..12].try_into().expect("4 bytes"));
        if version != FORMAT_VERSION {
            return Err(LogError::UnsupportedVersion { found: version });
        }
        reader.consume(PREAMBLE_LEN);
        Ok(reader)
    }

    /// The next entry, or `None` at the end.
    pub fn next_entry(&mut self) -> Result<Option<Entry>, LogError> {
        if self.done || self.fill(1)? == 0 {
            self.done = true;
            return Ok(None);
        }
        let offset = self.offset;
        let first = self.probe_here()?;
        if let Probe::Whole { total } = first {
            let payload = &self.buf[self.start + FRAME_HEADER_LEN..self.start + total];
            let entry = match codec::decode_payload(payload) {
                Ok(record) => Entry::Record {
                    offset,
                    len: total as u64,
                    record,
                },
                Err(why) => Entry::Damaged {
                    offset,
                    len: total as u64,
                    damage: Damage::Undecodable(why),
                },
            };
            self.consume(total);
            return Ok(Some(entry));
        }
        let found = self.resync()?;
        let len = self.offset - offset;
        let entry = match (first, found) {
            // Something whole follows: whatever stood here was damage.
            (Probe::Bad(damage), true) => Entry::Damaged {
                offset,
                len,
                damage,
            },
            (Probe::Short { len: claimed }, true) => Entry::Damaged {
                offset,
                len,
                damage: claimed.map_or(Damage::BadMagic, Damage::BadLength),
            },
            (Probe::Bad(damage), false) => {
                self.done = true;
                Entry::Damaged {
                    offset,
                    len,
                    damage,
                }
            }
            (Probe::Short { .. }, false) => {
                self.done = true;
                Entry::TruncatedTail { offset, len }
            }
            (Probe::Whole { .. }, _) => unreachable!("handled above"),
        };
        Ok(Some(entry))
    }

    /// File offset of the next byte to read.
    pub fn offset(&self) -> u64 {
        self.offset
    }

    /// What the bytes at the current position are, reading as far as needed.
    fn probe_here(&mut self) -> io::Result<Probe> {
        let avail = self.fill(FRAME_HEADER_LEN)?;
        let first = probe(&self.buf[self.start..self.start + avail]);
        if let Probe::Short { len: Some(len) } = first {
            let avail = self.fill(FRAME_HEADER_LEN + len as usize)?;
            return Ok(probe(&self.buf[self.start..self.start + avail]));
        }
        Ok(first)
    }

    /// Skips at least one byte, then up to the next whole record (true) or
    /// the end of the file (false).
    fn resync(&mut self) -> io::Result<bool> {
        self.consume(1);
        loop {
            let avail = self.fill(RECORD_MAGIC.len())?;
            if avail < RECORD_MAGIC.len() {
                // Too few bytes left for any record.
                self.consume(avail);
                return Ok(false);
            }
            let window = &self.buf[self.start..self.start + avail];
            match window.iter().position(|&b| b == RECORD_MAGIC[0]) {
                None => self.consume(avail),
                Some(i) => {
                    self.consume(i);
                    if self.fill(RECORD_MAGIC.len())? >= RECORD_MAGIC.len()
                        && self.buf[self.start..self.start + RECORD_MAGIC.len()] == RECORD_MAGIC
                        && matches!(self.probe_here()?, Probe::Whole { .. })
                    {
                        return Ok(true);
                    }
                    self.consume(1);
                }
            }
        }
    }

    fn consume(&mut self, n: usize) {
        debug_assert!(n <= self.end - self.start);
        self.start += n;
        self.offset += n as u64;
    }

    /// Reads until `need` bytes are buffered from the current position or the
    /// source ends; returns how many are buffered.
    fn fill(&mut self, need: usize) -> io::Result<usize> {
        while self.end - self.start < need && !self.eof {
            if self.start > 0 {
                self.buf.copy_within(self.start..self.end, 0);
                self.end -= self.start;
                self.start = 0;
            }
            let room = need.max(READ_CHUNK);
            if self.buf.len() < room {
                self.buf.resize(room, 0);
            }
            match self.src.read(&mut self.buf[self.end..]) {
                Ok(0) => self.eof = true,
                Ok(n) => self.end += n,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        Ok(self.end - self.start)
    }
}

impl<R: Read> Iterator for LogReader<R> {
    type Item = Result<Entry, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        match self.next_entry() {
            Ok(entry) => entry.map(Ok),
            Err(e) => {
                self.done = true;
                Some(Err(e))
            }
        }
    }
}
