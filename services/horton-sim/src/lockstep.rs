//! Whether the stack has answered, for a lockstep run (docs/ARCHITECTURE.md
//! section 11): the simulator moves its clock only when it owes the host
//! nothing. It reads the bytes going each way as the other end does: a
//! sensor frame reaching the host after a hello is awaiting its command; a
//! command frame from the host answers it. Pure: bytes in, a flag out.

use horton_protocol::{Decoder, HostFrame, RobotFrame};

#[derive(Debug, Default)]
pub struct Answers {
    to_host: Decoder<RobotFrame>,
    from_host: Decoder<HostFrame>,
    /// A hello has reached the host: it answers sensor frames from now on.
    connected: bool,
    awaiting: bool,
    host_frames: u64,
}

impl Answers {
    pub fn new() -> Self {
        Self::default()
    }

    /// Bytes that reached the host.
    pub fn on_tx(&mut self, bytes: &[u8]) {
        self.to_host.push(bytes);
        while let Some(frame) = self.to_host.next_frame() {
            match frame {
                RobotFrame::Hello(_) => {
                    self.connected = true;
                    self.awaiting = false;
                }
                RobotFrame::Sensor(_) if self.connected => self.awaiting = true,
                RobotFrame::Sensor(_) => {}
            }
        }
    }

    /// Bytes the host wrote.
    pub fn on_rx(&mut self, bytes: &[u8]) {
        self.from_host.push(bytes);
        while let Some(frame) = self.from_host.next_frame() {
            self.host_frames += 1;
            if let HostFrame::Command(_) = frame {
                self.awaiting = false;
            }
        }
    }

    /// A sensor frame reached the host and no command has come since.
    pub fn awaiting(&self) -> bool {
        self.awaiting
    }

    /// Valid frames the host has written so far.
    pub fn host_frames(&self) -> u64 {
        self.host_frames
    }

    /// Stops waiting for the answer to the last sensor frame (it is late).
    pub fn give_up(&mut self) {
        self.awaiting = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use horton_protocol::{CommandFrame, Hello, SensorFrame, WireFrame};

    fn wire(frame: &impl WireFrame) -> Vec<u8> {
        let mut v = Vec::new();
        frame.write_wire(&mut v);
        v
    }
    fn sensor(seq: u32) -> Vec<u8> {
        wire(&RobotFrame::Sensor(SensorFrame::from_readings(
            seq,
            seq * 10_000,
            &[25.0; 10],
            &[0.0; 5],
        )))
    }

    #[test]
    fn a_sensor_frame_after_the_hello_awaits_a_command() {
        let mut a = Answers::new();
        a.on_tx(&sensor(0));
        assert!(!a.awaiting(), "before the hello the host answers nothing");
        a.on_rx(&wire(&HostFrame::HelloRequest));
        assert_eq!(a.host_frames(), 1);
        a.on_tx(&wire(&RobotFrame::Hello(Hello::new(20, 10))));
        assert!(!a.awaiting());
        let s = sensor(1);
        a.on_tx(&s[..5]);
        assert!(!a.awaiting(), "only a whole frame counts");
        a.on_tx(&s[5..]);
        assert!(a.awaiting());
        let c = wire(&HostFrame::Command(CommandFrame::zero(7)));
        a.on_rx(&c[..c.len() - 1]);
        assert!(a.awaiting(), "the command is not through yet");
        a.on_rx(&c[c.len() - 1..]);
        assert!(!a.awaiting());
        a.on_tx(&sensor(2));
        assert!(a.awaiting());
        a.give_up();
        assert!(!a.awaiting());
    }

    #[test]
    fn a_corrupt_frame_awaits_nothing() {
        let mut a = Answers::new();
        a.on_tx(&wire(&RobotFrame::Hello(Hello::new(20, 10))));
        let mut s = sensor(3);
        s[4] ^= 0x40;
        a.on_tx(&s);
        assert!(!a.awaiting(), "the host cannot answer a frame it drops");
    }
}
