//! The driver's side of the serial link, shared by the simulator's binary
//! tests and their `driver_child` fixture (examples/driver_child.rs).
// Each includer uses a part of it.
#![allow(dead_code)]

use std::io::{ErrorKind, Read, Write};
use std::path::Path;
use std::time::{Duration, Instant};

use horton_protocol::{Decoder, Hello, HostFrame, RobotFrame, WireFrame};
use serialport::{ClearBuffer, SerialPort, TTYPort};

pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// The driver's side of the link.
pub struct Link {
    pub port: TTYPort,
    pub decoder: Decoder<RobotFrame>,
}

impl Link {
    pub fn open(path: &Path) -> Self {
        Self::try_open(path, false).unwrap_or_else(|e| panic!("opening {}: {e}", path.display()))
    }

    /// As the driver opens it (`exclusive(false)`), or with serialport's
    /// default exclusive lock.
    pub fn try_open(path: &Path, exclusive: bool) -> serialport::Result<Self> {
        let port = serialport::new(path.to_str().unwrap(), 115_200)
            .timeout(Duration::from_millis(10))
            .exclusive(exclusive)
            .open_native()?;
        port.clear(ClearBuffer::Input)?;
        let mut decoder = Decoder::new();
        // Opened mid-stream: the first run is a frame's tail.
        decoder.resync();
        Ok(Self { port, decoder })
    }

    /// Writes a frame; returns CLOCK_MONOTONIC just before and just after.
    pub fn send(&mut self, frame: &HostFrame) -> (u64, u64) {
        let bytes = frame.to_wire();
        let before = monotonic_ns();
        self.port.write_all(&bytes).unwrap();
        (before, monotonic_ns())
    }

    /// Reads frames until `f` returns a value or the timeout passes.
    pub fn read_until<T>(
        &mut self,
        timeout: Duration,
        what: &str,
        mut f: impl FnMut(RobotFrame, Instant) -> Option<T>,
    ) -> T {
        let deadline = Instant::now() + timeout;
        let mut buf = [0u8; 1024];
        loop {
            match self.port.read(&mut buf) {
                Ok(n) => {
                    let now = Instant::now();
                    self.decoder.push(&buf[..n]);
                    while let Some(frame) = self.decoder.next_frame() {
                        if let Some(v) = f(frame, now) {
                            return v;
                        }
                    }
                }
                Err(e) if e.kind() == ErrorKind::TimedOut => {}
                Err(e) => panic!("reading the port: {e}"),
            }
            assert!(
                Instant::now() < deadline,
                "timed out after {timeout:?} waiting for {what}"
            );
        }
    }

    /// Protocol 2's model frame, as a fixture that caps nothing (u_max = 1e6
    /// at every reading, a 1 s horizon): these tests are about the robot's
    /// timing and hold, not its own bound (services/horton-sim/src/onboard.rs
    /// and its tests are).
    pub fn send_permissive_model(&mut self) {
        let wire = horton_protocol::WireBound {
            switch_c: 0.0,
            hot_k0: 1e6,
            hot_k1: 0.0,
            cold_k0: 1e6,
            cold_k1: 0.0,
        };
        self.send(&HostFrame::Model(Box::new(horton_protocol::ModelFrame {
            horizon_ms: 1000,
            wires: [wire; 10],
        })));
    }

    /// Asks for a hello every 200 ms, as the driver does (the first answer
    /// can be the run that the resync after opening drops); then, as the
    /// driver does in protocol 2, sends the (permissive) model frame.
    pub fn hello(&mut self) -> Hello {
        let h = self.hello_only();
        if h.protocol_version >= 2 {
            self.send_permissive_model();
        }
        h
    }

    fn hello_only(&mut self) -> Hello {
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            self.send(&HostFrame::HelloRequest);
            let asked = Instant::now();
            let mut hello = None;
            self.read_until(deadline - Instant::now(), "a hello", |f, at| match f {
                RobotFrame::Hello(h) => {
                    hello = Some(h);
                    Some(())
                }
                RobotFrame::Sensor(_) => (at > asked + Duration::from_millis(200)).then_some(()),
            });
            if let Some(h) = hello {
                return h;
            }
        }
    }
}
