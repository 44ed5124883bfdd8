//! Appending the ground truth to `<log-dir>/sim_truth.csv`: the header once,
//! a newline first after a torn row, then rows in chunks of ~200 ms.
//!
//! A writer thread formats and writes: on this kind of machine a write of a
//! few KiB to the page cache now and then blocks for tens of milliseconds,
//! which the robot's 1 ms loop cannot afford, and formatting the numbers was
//! a tenth of the simulator's time in a lockstep run, on the path every
//! step waits for. Each chunk holds whole rows, so the
//! file only ends inside a row after a crash (the reader skips that row); a
//! SIGKILL loses at most the last chunk.

use std::fs::OpenOptions;
use std::io::{self, Write};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, Sender};
use std::thread::JoinHandle;

use horton_sim::truth::{self, AppendStart, TruthRow};

/// Each chunk wakes the writer thread once: every 50 ms was 0.2 of the
/// simulator's 2.2 wake-ups a period at 100 Hz. A reader of the live file
/// (a test waiting for the truth past an instant) sees rows this much later.
const CHUNK_EVERY_NS: u64 = 200_000_000;
/// Rows a chunk usually holds (200 ms at 1 kHz), to size its buffers.
const CHUNK_ROWS: usize = 256;

pub struct TruthFile {
    path: PathBuf,
    chunk: Vec<TruthRow>,
    last_send_ns: u64,
    rows: u64,
    start: AppendStart,
    to_writer: Option<Sender<Vec<TruthRow>>>,
    writer: Option<JoinHandle<io::Result<()>>>,
}

impl TruthFile {
    /// Opens (or creates) the file for appending; also returns the last whole
    /// row already there (for a restarted simulator to resume from).
    pub fn open(path: &Path, now_ns: u64) -> io::Result<(Self, Option<TruthRow>)> {
        let last_row = truth::read_last_row(path)?;
        let mut file = OpenOptions::new()
            .create(true)
            .append(true)
            .read(true)
            .open(path)?;
        let len = file.metadata()?.len();
        let last_byte = if len == 0 {
            None
        } else {
            let mut b = [0u8; 1];
            file.read_exact_at(&mut b, len - 1)?;
            Some(b[0])
        };
        let start = truth::append_start(last_byte);
        match start {
            AppendStart::Header => writeln!(file, "{}", truth::header())?,
            AppendStart::NewLine => writeln!(file)?,
            AppendStart::Continue => {}
        }
        let (to_writer, chunks) = mpsc::channel::<Vec<TruthRow>>();
        let writer = std::thread::Builder::new()
            .name("truth-writer".into())
            .spawn(move || {
                let mut text = String::with_capacity(CHUNK_ROWS * 256);
                for chunk in chunks {
                    text.clear();
                    for row in &chunk {
                        truth::format_row(row, &mut text);
                    }
                    file.write_all(text.as_bytes())?;
                }
                Ok(())
            })?;
        let me = Self {
            path: path.to_path_buf(),
            chunk: Vec::with_capacity(CHUNK_ROWS),
            last_send_ns: now_ns,
            rows: 0,
            start,
            to_writer: Some(to_writer),
            writer: Some(writer),
        };
        Ok((me, last_row))
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
    pub fn start(&self) -> AppendStart {
        self.start
    }
    pub fn rows(&self) -> u64 {
        self.rows
    }

    pub fn write_rows(&mut self, rows: &[TruthRow]) {
        self.chunk.extend_from_slice(rows);
        self.rows += rows.len() as u64;
    }

    /// Hands the rows so far to the writer every ~200 ms. `Err` when the
    /// writer has failed (the error it failed with).
    pub fn flush_if_due(&mut self, now_ns: u64) -> io::Result<()> {
        if now_ns.saturating_sub(self.last_send_ns) < CHUNK_EVERY_NS {
            return Ok(());
        }
        self.last_send_ns = now_ns;
        self.send()
    }

    /// Sends what is left and waits until the writer has written it all.
    pub fn finish(&mut self) -> io::Result<()> {
        let sent = self.send();
        self.to_writer = None;
        let written = match self.writer.take() {
            Some(w) => w
                .join()
                .unwrap_or_else(|_| Err(io::Error::other("the writer thread panicked"))),
            None => Ok(()),
        };
        written.and(sent)
    }

    fn send(&mut self) -> io::Result<()> {
        if self.chunk.is_empty() {
            return Ok(());
        }
        let chunk = std::mem::replace(&mut self.chunk, Vec::with_capacity(CHUNK_ROWS));
        match &self.to_writer {
            Some(tx) if tx.send(chunk).is_ok() => Ok(()),
            // The writer stopped: its result says why.
            _ => {
                self.to_writer = None;
                match self.writer.take().map(|w| w.join()) {
                    Some(Ok(Err(e))) => Err(e),
                    _ => Err(io::Error::other("the truth writer has stopped")),
                }
            }
        }
    }
}
