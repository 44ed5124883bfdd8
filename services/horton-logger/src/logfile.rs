//! Opening the run's log file: create it, or continue it after the last whole
//! record a killed logger left, or move aside a file this build cannot append to.

use horton_log::{AppendPlan, LogError, LogWriter, Session, plan_append};
use std::fs::{File, OpenOptions};
use std::io::{BufReader, BufWriter, Seek, SeekFrom};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};

/// The log's name in the run's log directory.
pub const LOG_FILE_NAME: &str = "horton.hlog";

/// Room for about 100 ms of the default stack's traffic (~70 kB/s), so that
/// flushes come from the timer, not from a full buffer.
const BUFFER_BYTES: usize = 64 * 1024;

pub type Log = LogWriter<BufWriter<File>>;

/// The open log and what was done to open it, for the start-up line.
pub struct Opened {
    pub log: Log,
    pub how: String,
}

pub fn open(path: &Path, session: &Session) -> Result<Opened, String> {
    let fail = |what: &str, e: &dyn std::fmt::Display| format!("{what} {}: {e}", path.display());
    let mut file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(|e| fail("cannot open", &e))?;
    lock(&file).map_err(|e| fail("cannot lock", &e))?;

    let plan = plan_append(BufReader::new(&file));
    let (keep, how) = match plan {
        Ok(AppendPlan::Fresh { discarded_bytes: 0 }) => (None, "new file".to_string()),
        Ok(AppendPlan::Fresh { discarded_bytes }) => (
            None,
            format!("started over: the file held only {discarded_bytes} bytes of a preamble"),
        ),
        Ok(AppendPlan::Resume {
            keep_bytes,
            discarded_bytes,
            summary,
        }) => {
            let records: u64 = summary.topics.0.iter().map(|t| t.samples).sum();
            let mut how = format!(
                "appending after {records} samples in {} earlier session(s)",
                summary.sessions.len()
            );
            if discarded_bytes > 0 {
                how += &format!("; cut a torn tail of {discarded_bytes} bytes");
            }
            if !summary.damaged.is_empty() {
                how += &format!(
                    "; {} damaged span(s) kept as they are",
                    summary.damaged.len()
                );
            }
            (Some(keep_bytes), how)
        }
        Err(e @ (LogError::NotAHortonLog { .. } | LogError::UnsupportedVersion { .. })) => {
            // Never write into a file this build cannot read back.
            let aside = aside_name(path);
            std::fs::rename(path, &aside).map_err(|e| fail("cannot move aside", &e))?;
            drop(file);
            let opened = open(path, session)?;
            return Ok(Opened {
                how: format!("new file; the old one ({e}) is now {}", aside.display()),
                ..opened
            });
        }
        Err(e) => return Err(fail("cannot read", &e)),
    };

    let start = keep.unwrap_or(0);
    file.set_len(start)
        .map_err(|e| fail("cannot truncate", &e))?;
    file.seek(SeekFrom::Start(start))
        .map_err(|e| fail("cannot seek in", &e))?;
    let out = BufWriter::with_capacity(BUFFER_BYTES, file);
    let log = match keep {
        None => LogWriter::create(out, session),
        Some(_) => LogWriter::resume(out, session),
    }
    .map_err(|e| fail("cannot write", &e))?;
    Ok(Opened { log, how })
}

/// One logger per file: a second one (in the same run directory) is refused
/// instead of interleaving records. The kernel drops the lock when the
/// process dies, even by SIGKILL.
fn lock(file: &File) -> std::io::Result<()> {
    // SAFETY: flock on a descriptor we own.
    if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } == 0 {
        Ok(())
    } else {
        let e = std::io::Error::last_os_error();
        if e.kind() == std::io::ErrorKind::WouldBlock {
            Err(std::io::Error::other("another logger is writing it"))
        } else {
            Err(e)
        }
    }
}

/// `horton.hlog.old-N` with the first N not taken.
fn aside_name(path: &Path) -> PathBuf {
    (1..)
        .map(|n| PathBuf::from(format!("{}.old-{n}", path.display())))
        .find(|p| !p.exists())
        .expect("some name is free")
}
