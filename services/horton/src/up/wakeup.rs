//! What wakes the launcher between its ticks: a child's exit (SIGCHLD) and
//! a control request. Each writes a byte to one socket pair whose read end
//! the main loop sleeps on, so an exit or a request is handled at once,
//! not at the next tick; being level-triggered, a byte written between the
//! loop's last look and its sleep ends that sleep at once.

use std::io::{Read, Write};
use std::os::fd::AsRawFd;
use std::os::unix::net::UnixStream;

/// The read end, for the main loop.
pub struct Wakeup {
    read: UnixStream,
    write: UnixStream,
    sigchld: signal_hook::SigId,
}

/// A write end, for a thread that has news for the main loop.
pub struct Waker(UnixStream);

impl Wakeup {
    /// The socket pair, with SIGCHLD writing to it from now on.
    pub fn new() -> std::io::Result<Self> {
        let (read, write) = UnixStream::pair()?;
        read.set_nonblocking(true)?;
        // A full buffer already wakes the loop: a write that would block is dropped.
        write.set_nonblocking(true)?;
        let sigchld = signal_hook::low_level::pipe::register(libc::SIGCHLD, write.try_clone()?)?;
        Ok(Self {
            read,
            write,
            sigchld,
        })
    }

    pub fn waker(&self) -> std::io::Result<Waker> {
        self.write.try_clone().map(Waker)
    }

    /// The descriptor to sleep on (`horton_bus::WakeFd`).
    pub fn raw_fd(&self) -> i32 {
        self.read.as_raw_fd()
    }

    /// Takes every byte written so far; the loop then looks at all its inputs.
    pub fn drain(&self) {
        let mut buf = [0u8; 64];
        while matches!((&self.read).read(&mut buf), Ok(n) if n > 0) {}
    }
}

impl Drop for Wakeup {
    /// SIGCHLD stops writing here (signal-hook keeps the write end it was given until then).
    fn drop(&mut self) {
        signal_hook::low_level::unregister(self.sigchld);
    }
}

impl Waker {
    pub fn wake(&self) {
        let _ = (&self.0).write(&[1]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn readable(fd: i32) -> bool {
        let mut poll = libc::pollfd {
            fd,
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd; no wait.
        unsafe { libc::poll(&mut poll, 1, 0) == 1 }
    }

    // Other tests of this binary start children too, and SIGCHLD is the
    // process's: only that a wake-up arrives is asserted, not that none does.
    #[test]
    fn a_child_exit_and_a_waker_each_make_it_readable() {
        let wakeup = Wakeup::new().unwrap();
        let mut child = std::process::Command::new("true").spawn().unwrap();
        child.wait().unwrap();
        assert!(readable(wakeup.raw_fd()), "SIGCHLD of an exited child");
        wakeup.drain();
        let waker = wakeup.waker().unwrap();
        std::thread::spawn(move || waker.wake()).join().unwrap();
        assert!(readable(wakeup.raw_fd()), "a waker on another thread");
    }
}
