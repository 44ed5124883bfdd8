//! Whether the stack has answered, for a lockstep run (docs/ARCHITECTURE.md
//! section 11): the simulator moves its clock only when the host owes it
//! nothing. It reads the bytes going each way as the other end does: a
//! sensor frame reaching the host after a hello is awaiting its command; a
//! command frame from the host answers it. A protocol-2 hello awaits the
//! model frame the driver answers every hello with: otherwise the clock
//! would run on while the driver wakes, and the model frame (about 19 ms on
//! the wire at 115200 baud, ahead of the first commands) would start at a
//! virtual time that depends on the machine's scheduling, and so would
//! every command queued behind it. Pure: bytes in, a flag out.

use horton_protocol::{Decoder, HostFrame, PROTOCOL_VERSION_1, RobotFrame};

#[derive(Debug)]
pub struct Answers {
    to_host: Decoder<RobotFrame>,
    from_host: Decoder<HostFrame>,
    /// A hello has reached the host: it answers sensor frames from now on.
    connected: bool,
    /// A sensor frame awaits its command.
    awaiting_command: bool,
    /// Protocol-2 hellos not yet answered with a model frame (two hellos
    /// in one batch, a boot hello and the requested one, owe two).
    models_owed: u32,
    host_frames: u64,
}

/// What the host owes, for a message when it is late.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Owed {
    Nothing,
    /// The command answering the last sensor frame.
    Command,
    /// The model frame answering a protocol-2 hello.
    Model,
}

impl Owed {
    pub fn describe(self) -> &'static str {
        match self {
            Owed::Nothing => "nothing",
            Owed::Command => "command answering the last sensor frame",
            Owed::Model => "model frame answering the robot's hello",
        }
    }
}

impl Answers {
    /// For a robot speaking `protocol_version` (its frames carry it; frames
    /// of another version are dropped, as the robot and the driver drop them).
    pub fn new(protocol_version: u8) -> Self {
        Self {
            to_host: Decoder::with_version(protocol_version),
            from_host: Decoder::with_version(protocol_version),
            connected: false,
            awaiting_command: false,
            models_owed: 0,
            host_frames: 0,
        }
    }

    /// Bytes that reached the host.
    pub fn on_tx(&mut self, bytes: &[u8]) {
        self.to_host.push(bytes);
        while let Some(frame) = self.to_host.next_frame() {
            match frame {
                RobotFrame::Hello(h) => {
                    self.connected = true;
                    self.awaiting_command = false;
                    if h.protocol_version > PROTOCOL_VERSION_1 {
                        self.models_owed += 1;
                    }
                }
                RobotFrame::Sensor(_) if self.connected => self.awaiting_command = true,
                RobotFrame::Sensor(_) => {}
            }
        }
    }

    /// Bytes the host wrote.
    pub fn on_rx(&mut self, bytes: &[u8]) {
        self.from_host.push(bytes);
        while let Some(frame) = self.from_host.next_frame() {
            self.host_frames += 1;
            match frame {
                HostFrame::Command(_) => self.awaiting_command = false,
                HostFrame::Model(_) => self.models_owed = self.models_owed.saturating_sub(1),
                HostFrame::HelloRequest => {}
            }
        }
    }

    /// What the host owes now (a model first: it was asked for first).
    pub fn owed(&self) -> Owed {
        if self.models_owed > 0 {
            Owed::Model
        } else if self.awaiting_command {
            Owed::Command
        } else {
            Owed::Nothing
        }
    }

    /// A sensor frame reached the host and no command has come since, or a
    /// protocol-2 hello did and no model frame has answered it.
    pub fn awaiting(&self) -> bool {
        self.owed() != Owed::Nothing
    }

    /// Valid frames the host has written so far.
    pub fn host_frames(&self) -> u64 {
        self.host_frames
    }

    /// Stops waiting for whatever is owed (it is late).
    pub fn give_up(&mut self) {
        self.awaiting_command = false;
        self.models_owed = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use horton_protocol::{
        CommandFrame, Hello, PROTOCOL_VERSION, SensorFrame, WireFrame, write_wire_with_version,
    };

    const V1: u8 = PROTOCOL_VERSION_1;
    const V2: u8 = PROTOCOL_VERSION;

    fn wire(frame: &impl WireFrame, version: u8) -> Vec<u8> {
        let mut v = Vec::new();
        write_wire_with_version(frame, version, &mut v);
        v
    }
    fn sensor(seq: u32, version: u8) -> Vec<u8> {
        let frame = SensorFrame::from_readings(seq, seq * 10_000, &[25.0; 10], &[0.0; 5]);
        wire(&RobotFrame::Sensor(frame), version)
    }
    fn command(seq: u32, version: u8) -> Vec<u8> {
        wire(&HostFrame::Command(CommandFrame::zero(seq)), version)
    }
    fn hello(version: u8) -> Vec<u8> {
        let hello = Hello {
            protocol_version: version,
            ..Hello::new(20, 10)
        };
        wire(&RobotFrame::Hello(hello), version)
    }

    fn model() -> Vec<u8> {
        wire(
            &HostFrame::Model(Box::new(crate::onboard::tests::model())),
            V2,
        )
    }

    #[test]
    fn a_sensor_frame_after_the_hello_awaits_a_command() {
        let mut a = Answers::new(V1);
        a.on_tx(&sensor(0, V1));
        assert!(!a.awaiting(), "before the hello the host answers nothing");
        a.on_rx(&wire(&HostFrame::HelloRequest, V1));
        assert_eq!(a.host_frames(), 1);
        a.on_tx(&hello(V1));
        assert!(
            !a.awaiting(),
            "a protocol-1 host answers a hello with nothing"
        );
        let s = sensor(1, V1);
        a.on_tx(&s[..5]);
        assert!(!a.awaiting(), "only a whole frame counts");
        a.on_tx(&s[5..]);
        assert!(a.awaiting());
        let c = command(7, V1);
        a.on_rx(&c[..c.len() - 1]);
        assert!(a.awaiting(), "the command is not through yet");
        a.on_rx(&c[c.len() - 1..]);
        assert!(!a.awaiting());
        a.on_tx(&sensor(2, V1));
        assert!(a.awaiting());
        a.give_up();
        assert!(!a.awaiting());
    }

    #[test]
    fn a_protocol_2_hello_awaits_the_model_frame_and_only_that() {
        let mut a = Answers::new(V2);
        a.on_rx(&wire(&HostFrame::HelloRequest, V2));
        a.on_tx(&hello(V2));
        assert!(
            a.awaiting(),
            "the driver answers a protocol-2 hello with its model"
        );
        a.on_rx(&command(0, V2));
        assert!(a.awaiting(), "a command is not the model frame");
        a.on_rx(&model());
        assert!(!a.awaiting());
        // A model frame re-sent later answers no sensor frame.
        a.on_tx(&sensor(1, V2));
        a.on_rx(&model());
        assert!(a.awaiting(), "the sensor frame still awaits its command");
        a.on_rx(&command(1, V2));
        assert!(!a.awaiting());
        // A robot that reboots says hello again: the model is owed again.
        a.on_tx(&hello(V2));
        assert!(a.awaiting());
        a.give_up();
        assert!(!a.awaiting());
    }

    #[test]
    fn two_hellos_owe_two_model_frames_and_a_model_before_a_hello_answers_nothing() {
        let mut a = Answers::new(V2);
        a.on_rx(&model());
        let mut both = hello(V2);
        both.extend(hello(V2));
        a.on_tx(&both);
        assert_eq!(a.owed(), Owed::Model);
        a.on_rx(&model());
        assert!(a.awaiting(), "one model answers one hello");
        a.on_tx(&sensor(1, V2));
        a.on_rx(&command(0, V2));
        assert_eq!(a.owed(), Owed::Model, "a command answers no hello");
        a.on_rx(&model());
        assert_eq!(a.owed(), Owed::Nothing);
        a.on_tx(&sensor(2, V2));
        a.on_rx(&model());
        assert_eq!(a.owed(), Owed::Command, "a model answers no sensor frame");
        a.on_rx(&command(1, V2));
        assert_eq!(a.owed(), Owed::Nothing);
    }

    #[test]
    fn frames_of_another_protocol_version_count_for_nothing() {
        let mut a = Answers::new(V2);
        a.on_rx(&wire(&HostFrame::HelloRequest, V1));
        assert_eq!(a.host_frames(), 0, "a version-1 frame is dropped");
        a.on_tx(&hello(V1));
        a.on_tx(&sensor(0, V1));
        assert!(
            !a.awaiting(),
            "version-1 robot frames reach a version-2 host as nothing"
        );
        a.on_tx(&hello(V2));
        a.on_rx(&model());
        a.on_tx(&sensor(1, V2));
        a.on_rx(&command(0, V1));
        assert!(a.awaiting(), "a version-1 command answers nothing");
    }

    #[test]
    fn a_corrupt_frame_awaits_nothing() {
        let mut a = Answers::new(V1);
        a.on_tx(&hello(V1));
        let mut s = sensor(3, V1);
        s[4] ^= 0x40;
        a.on_tx(&s);
        assert!(!a.awaiting(), "the host cannot answer a frame it drops");
    }
}
