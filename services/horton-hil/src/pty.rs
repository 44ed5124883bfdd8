//! The robot's end of the serial link: a pseudo-terminal pair, the same as
//! horton-sim's (services/horton-sim/src/shell/pty.rs, copied: that one is
//! private to its binary). The harness holds the master and keeps the slave
//! open; the driver opens the slave through `<log-dir>/robot.pty`.

use std::io;
use std::os::fd::{AsRawFd, RawFd};
use std::path::{Path, PathBuf};

use serialport::{SerialPort, TTYPort};

pub struct Pty {
    master: TTYPort,
    // Held so that the master never sees a hang-up; never read.
    _slave: TTYPort,
    slave_path: PathBuf,
    link: PathBuf,
}

/// What a read from the master gave.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Read {
    Bytes(usize),
    Empty,
    HangUp,
}

impl Pty {
    /// A new pair, the master non-blocking, and `link` pointing at the slave
    /// (replaced atomically: a driver never sees it missing or half-made).
    pub fn open(link: &Path) -> io::Result<Self> {
        let (master, slave) = TTYPort::pair().map_err(io::Error::other)?;
        let slave_path = PathBuf::from(
            slave
                .name()
                .ok_or_else(|| io::Error::other("the pseudo-terminal's slave has no name"))?,
        );
        set_nonblocking(master.as_raw_fd())?;
        let tmp = link.with_file_name(format!(".robot.pty.{}.tmp", std::process::id()));
        let _ = std::fs::remove_file(&tmp);
        std::os::unix::fs::symlink(&slave_path, &tmp)?;
        std::fs::rename(&tmp, link)?;
        Ok(Self {
            master,
            _slave: slave,
            slave_path,
            link: link.to_path_buf(),
        })
    }

    pub fn slave_path(&self) -> &Path {
        &self.slave_path
    }

    /// Reads what is pending, without blocking.
    pub fn read(&self, buf: &mut [u8]) -> Read {
        // SAFETY: reads into a buffer we own, at most its length.
        let n = unsafe { libc::read(self.master.as_raw_fd(), buf.as_mut_ptr().cast(), buf.len()) };
        if n > 0 {
            return Read::Bytes(n as usize);
        }
        match io::Error::last_os_error().kind() {
            _ if n == 0 => Read::HangUp,
            io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted => Read::Empty,
            _ => Read::HangUp,
        }
    }

    /// Writes as much of `bytes` as the pseudo-terminal takes now; returns
    /// how many. A full buffer (nobody reading the slave) takes none: the
    /// rest is lost, as on a UART with nobody listening.
    pub fn write(&self, bytes: &[u8]) -> usize {
        let mut done = 0;
        while done < bytes.len() {
            let rest = &bytes[done..];
            // SAFETY: writes from a slice we own, at most its length.
            let n =
                unsafe { libc::write(self.master.as_raw_fd(), rest.as_ptr().cast(), rest.len()) };
            if n > 0 {
                done += n as usize;
            } else if n < 0 && io::Error::last_os_error().kind() == io::ErrorKind::Interrupted {
                continue;
            } else {
                break;
            }
        }
        done
    }

    /// Clears the exclusive flag (TIOCEXCL) a driver may have set. On a real
    /// port the last close clears it; here the simulator keeps the tty open,
    /// so a driver that set it and was killed would keep an ordinary user's
    /// restarted driver out (EBUSY; docs/ARCHITECTURE.md section 9). Called when the
    /// link is lost, i.e. when a real port would have been closed.
    pub fn release_exclusive(&self) -> io::Result<()> {
        // SAFETY: an argument-less ioctl on a descriptor we own.
        if unsafe { libc::ioctl(self._slave.as_raw_fd(), libc::TIOCNXCL) } < 0 {
            return Err(io::Error::last_os_error());
        }
        Ok(())
    }

    /// Removes the symlink if it still points at our slave (a newer
    /// simulator may have taken it over).
    pub fn remove_link(&self) {
        if std::fs::read_link(&self.link).is_ok_and(|t| t == self.slave_path) {
            let _ = std::fs::remove_file(&self.link);
        }
    }
}

fn set_nonblocking(fd: RawFd) -> io::Result<()> {
    // SAFETY: fcntl on a descriptor we own.
    let flags = unsafe { libc::fcntl(fd, libc::F_GETFL) };
    if flags < 0 || unsafe { libc::fcntl(fd, libc::F_SETFL, flags | libc::O_NONBLOCK) } < 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}
