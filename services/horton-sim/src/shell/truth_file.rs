//! Appending the ground truth to `<log-dir>/sim_truth.csv`: the header once,
//! a newline first after a torn row, then rows in chunks of ~50 ms.
//!
//! A writer thread does the writes: on this kind of machine a write of a few
//! KiB to the page cache now and then blocks for tens of milliseconds, which
//! the robot's 1 ms loop cannot afford. Each chunk holds whole rows, so the
//! file only ends inside a row after a crash (the reader skips that row); a
//! SIGKILL loses at most the last chunk.

use std::fs::OpenOptions;
use std::io::{self, Write};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, Sender};
use std::thread::JoinHandle;

use horton_sim::truth::{self, AppendStart, TruthRow};

const CHUNK_EVERY_NS: u64 = 50_000_000;

pub struct TruthFile {
    path: PathBuf,
    chunk: String,
    last_send_ns: u64,
    rows: u64,
    start: AppendStart,
    to_writer: Option<Sender<String>>,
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
        let (to_writer, chunks) = mpsc::channel::<String>();
        let writer = std::thread::Builder::new()
            .name("truth-writer".into())
            .spawn(move || {
                for chunk in chunks {
                    file.write_all(chunk.as_bytes())?;
                }
                Ok(())
            })?;
        let me = Self {
            path: path.to_path_buf(),
            chunk: String::with_capacity(64 * 1024),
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
        for r in rows {
            truth::format_row(r, &mut self.chunk);
            self.rows += 1;
        }
    }

    /// Hands the rows so far to the writer every ~50 ms. `Err` when the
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
        let chunk = std::mem::replace(&mut self.chunk, String::with_capacity(64 * 1024));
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
