//! Who opens the robot's port: on an Arduino Mega, opening /dev/ttyACM0
//! asserts DTR, which pulses the board's RESET. A pseudo-terminal has no
//! DTR, but its slave's opens are visible to inotify (`IN_OPEN` on
//! /dev/pts/N); the harness's own open comes before the watch, so every
//! event is another process opening the port.

use std::ffi::CString;
use std::io;
use std::os::unix::ffi::OsStrExt;
use std::path::Path;

pub struct PortOpens {
    fd: libc::c_int,
}

impl PortOpens {
    pub fn watch(slave: &Path) -> io::Result<Self> {
        let path = CString::new(slave.as_os_str().as_bytes())
            .map_err(|_| io::Error::other("a path with a NUL byte"))?;
        // SAFETY: inotify_init1 takes flags only.
        let fd = unsafe { libc::inotify_init1(libc::IN_NONBLOCK | libc::IN_CLOEXEC) };
        if fd < 0 {
            return Err(io::Error::last_os_error());
        }
        // SAFETY: a descriptor we own and a NUL-terminated path.
        if unsafe { libc::inotify_add_watch(fd, path.as_ptr(), libc::IN_OPEN) } < 0 {
            let e = io::Error::last_os_error();
            // SAFETY: closing the descriptor we opened.
            unsafe { libc::close(fd) };
            return Err(e);
        }
        Ok(Self { fd })
    }

    /// How many opens of the port since the last call (never blocks).
    pub fn take(&self) -> usize {
        let mut opens = 0;
        let mut buf = [0u8; 1024];
        loop {
            // SAFETY: reading into a buffer we own, its length.
            let n = unsafe { libc::read(self.fd, buf.as_mut_ptr().cast(), buf.len()) };
            if n <= 0 {
                return opens;
            }
            // Each event is a 16-byte inotify_event with no name (a file's watch).
            opens += (n as usize).div_ceil(std::mem::size_of::<libc::inotify_event>());
        }
    }
}

impl Drop for PortOpens {
    fn drop(&mut self) {
        // SAFETY: closing the descriptor we own.
        unsafe { libc::close(self.fd) };
    }
}
