//! The serial port: open, read what is pending, write bytes.

use serialport::{ClearBuffer, SerialPort, TTYPort};
use std::io::{ErrorKind, Read, Write};
use std::time::Duration;

/// Opens `path` (a device or the simulator's symlink) without the exclusive
/// lock: on a pseudo-terminal the lock outlives a killed driver and would
/// keep its restart out. Discards whatever was buffered before we opened.
pub fn open(path: &str, baud: u32) -> Result<TTYPort, String> {
    let port = serialport::new(path, baud)
        .timeout(Duration::ZERO)
        .exclusive(false)
        .open_native()
        .map_err(|e| format!("cannot open {path}: {e}"))?;
    port.clear(ClearBuffer::Input)
        .map_err(|e| format!("cannot flush {path}: {e}"))?;
    Ok(port)
}

/// Reads whatever is pending; `Err` when the link is gone.
///
/// A read that does not fill `buf` took everything there was, so it is the
/// last: asking again would poll an empty tty, and on a pseudo-terminal that
/// poll waits for the kernel worker still finishing the delivery that woke
/// us (`n_tty_poll` flushes the port's work), which cost the driver a sleep
/// in four periods of ten. Bytes that come later make the port readable
/// again and wake the driver's wait.
pub fn read_available(
    port: &mut TTYPort,
    buf: &mut [u8],
    mut on_bytes: impl FnMut(&[u8]),
) -> Result<(), String> {
    loop {
        match port.read(buf) {
            Ok(0) => return Err("the port was closed (end of file)".into()),
            Ok(n) => {
                on_bytes(&buf[..n]);
                if n < buf.len() {
                    return Ok(());
                }
            }
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::TimedOut | ErrorKind::WouldBlock | ErrorKind::Interrupted
                ) =>
            {
                return Ok(());
            }
            Err(e) => return Err(format!("read failed: {e}")),
        }
    }
}

pub fn write_all(port: &mut TTYPort, bytes: &[u8]) -> Result<(), String> {
    port.write_all(bytes)
        .map_err(|e| format!("write failed: {e}"))
}
