//! Opening the serial port and the hello handshake.

use horton_protocol::{Decoder, HostFrame, RobotFrame, WireFrame};
use serialport::{ClearBuffer, SerialPort, TTYPort};
use std::io::{ErrorKind, Read, Write};
use std::time::{Duration, Instant};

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
pub fn read_available(
    port: &mut TTYPort,
    buf: &mut [u8],
    mut on_bytes: impl FnMut(&[u8]),
) -> Result<(), String> {
    loop {
        match port.read(buf) {
            Ok(0) => return Err("the port was closed (end of file)".into()),
            Ok(n) => on_bytes(&buf[..n]),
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

pub fn write_frame(
    port: &mut TTYPort,
    frame: &HostFrame,
    scratch: &mut Vec<u8>,
) -> Result<(), String> {
    scratch.clear();
    frame.write_wire(scratch);
    port.write_all(scratch)
        .map_err(|e| format!("write failed: {e}"))
}

/// What the robot said about itself, checked against the config.
#[derive(Debug)]
pub struct RobotInfo {
    pub hold_ms: u16,
    pub period_ms: u16,
}

/// Asks for a hello and waits for it (sensor frames meanwhile are dropped).
/// Refuses a robot whose version, counts or hold time differ from the config:
/// `Err((true, why))` for a mismatch, `Err((false, why))` for no answer.
pub fn handshake(
    port: &mut TTYPort,
    decoder: &mut Decoder<RobotFrame>,
    expect_version: u8,
    expect_hold_ms: u16,
    timeout: Duration,
) -> Result<RobotInfo, (bool, String)> {
    let mut scratch = Vec::new();
    let mut buf = [0u8; 512];
    let deadline = Instant::now() + timeout;
    let mut next_request = Instant::now();
    loop {
        let now = Instant::now();
        if now >= deadline {
            let bad = decoder.stats().last_bad_version;
            let why = match bad {
                Some(v) => format!(
                    "the robot speaks protocol version {v}, the config expects {expect_version}"
                ),
                None => format!(
                    "no hello from the robot within {:.1} s",
                    timeout.as_secs_f64()
                ),
            };
            return Err((bad.is_some(), why));
        }
        if now >= next_request {
            write_frame(port, &HostFrame::HelloRequest, &mut scratch).map_err(|e| (false, e))?;
            next_request = now + Duration::from_millis(200);
        }
        // Short blocking read: the port's timeout is zero, so poll briefly.
        std::thread::sleep(Duration::from_millis(2));
        let mut hello = None;
        read_available(port, &mut buf, |bytes| {
            decoder.feed(bytes, |f| {
                if let RobotFrame::Hello(h) = f {
                    hello = Some(h);
                }
            })
        })
        .map_err(|e| (false, e))?;
        if let Some(h) = hello {
            if h.protocol_version != expect_version {
                return Err((
                    true,
                    format!(
                        "the robot speaks protocol version {}, the config expects {expect_version}",
                        h.protocol_version
                    ),
                ));
            }
            if usize::from(h.sma_count) != horton_msgs::SMA_COUNT
                || usize::from(h.limb_count) != horton_msgs::LIMB_COUNT
            {
                return Err((
                    true,
                    format!(
                        "the robot has {} wires and {} limbs; this stack drives {} and {}",
                        h.sma_count,
                        h.limb_count,
                        horton_msgs::SMA_COUNT,
                        horton_msgs::LIMB_COUNT
                    ),
                ));
            }
            if h.hold_ms != expect_hold_ms {
                return Err((
                    true,
                    format!(
                        "the robot holds a command for {} ms but the config's supervisor.hold_s says {} ms; \
                     the safety bound assumes the config's value, so fix one of them",
                        h.hold_ms, expect_hold_ms
                    ),
                ));
            }
            return Ok(RobotInfo {
                hold_ms: h.hold_ms,
                period_ms: h.period_ms,
            });
        }
    }
}
