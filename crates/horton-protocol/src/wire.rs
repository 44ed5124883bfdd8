//! Framing: `COBS([version][type][payload][CRC-32 LE]) 0x00`, and the trait
//! that lets one decoder serve both directions.

use std::fmt;

use crate::checksum::{CRC_BYTES, crc32};
use crate::cobs;
use crate::codec::Payload;
use crate::fixed_point::DUTY_FULL_SCALE;
use crate::frames::{
    COMMAND_PAYLOAD_BYTES, CommandFrame, HELLO_PAYLOAD_BYTES, HELLO_REQUEST_PAYLOAD_BYTES, Hello,
    HostFrame, MODEL_PAYLOAD_BYTES, PROTOCOL_VERSION, RobotFrame, SENSOR_PAYLOAD_BYTES,
    SensorFrame, frame_type,
};

/// Ends every frame on the wire; COBS guarantees it appears nowhere else.
pub const DELIMITER: u8 = 0x00;
/// Version byte plus type byte.
pub const HEADER_BYTES: usize = 2;

/// Bytes a frame with `payload_bytes` of payload takes on the wire, COBS
/// overhead (worst case) and delimiter included.
pub const fn wire_bytes(payload_bytes: usize) -> usize {
    cobs::max_encoded_len(HEADER_BYTES + payload_bytes + CRC_BYTES) + 1
}

/// One direction's set of frames.
pub trait WireFrame: Sized {
    /// Longest COBS-encoded frame of this direction, without the delimiter.
    /// The decoder drops (as oversize) anything longer between delimiters.
    const MAX_ENCODED_BYTES: usize;

    /// This frame's type code (see [`frame_type`]).
    fn frame_type(&self) -> u8;
    /// Appends the payload bytes.
    fn encode_payload(&self, out: &mut Vec<u8>);
    /// Parses a payload of type `frame_type`; `None` for a type this direction
    /// does not have, a wrong length or an out-of-range field.
    fn decode_payload(frame_type: u8, payload: &[u8]) -> Option<Self>;

    /// Appends the whole frame as it goes on the wire, delimiter included.
    fn write_wire(&self, out: &mut Vec<u8>) {
        write_wire_with_version(self, PROTOCOL_VERSION, out);
    }
    /// The whole frame as it goes on the wire, delimiter included.
    fn to_wire(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(Self::MAX_ENCODED_BYTES + 1);
        self.write_wire(&mut out);
        out
    }
}

/// Like [`WireFrame::write_wire`] but with any version byte: for tests of
/// version handling and for tools that speak to old robots.
pub fn write_wire_with_version<F: WireFrame>(frame: &F, version: u8, out: &mut Vec<u8>) {
    let mut raw = Vec::with_capacity(F::MAX_ENCODED_BYTES);
    raw.push(version);
    raw.push(frame.frame_type());
    frame.encode_payload(&mut raw);
    let crc = crc32(&raw);
    raw.extend_from_slice(&crc.to_le_bytes());
    cobs::encode_into(&raw, out);
    out.push(DELIMITER);
}

/// Why the bytes between two delimiters are not a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameError {
    /// Longer than any frame of this direction.
    Oversize,
    /// Bad COBS, shorter than header plus CRC, an unknown type for this
    /// direction, a payload of the wrong length or an out-of-range field.
    Malformed,
    /// The CRC does not match.
    BadCrc,
    /// The CRC matches but the version byte is not the expected one.
    BadVersion(u8),
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FrameError::Oversize => write!(f, "frame longer than any valid frame"),
            FrameError::Malformed => write!(f, "malformed frame"),
            FrameError::BadCrc => write!(f, "CRC mismatch"),
            FrameError::BadVersion(v) => {
                write!(f, "protocol version {v}, not the one expected")
            }
        }
    }
}

impl std::error::Error for FrameError {}

/// Decodes one frame from its COBS bytes (no delimiter). `scratch` is reused
/// for the unstuffed bytes so that a decoder loop does not allocate.
pub fn decode_frame_with<F: WireFrame>(
    encoded: &[u8],
    scratch: &mut Vec<u8>,
) -> Result<F, FrameError> {
    decode_frame_versioned(encoded, PROTOCOL_VERSION, scratch)
}

/// [`decode_frame_with`] for frames of protocol `version`.
pub fn decode_frame_versioned<F: WireFrame>(
    encoded: &[u8],
    version: u8,
    scratch: &mut Vec<u8>,
) -> Result<F, FrameError> {
    if encoded.len() > F::MAX_ENCODED_BYTES {
        return Err(FrameError::Oversize);
    }
    scratch.clear();
    cobs::decode_into(encoded, scratch).map_err(|_| FrameError::Malformed)?;
    if scratch.len() < HEADER_BYTES + CRC_BYTES {
        return Err(FrameError::Malformed);
    }
    // CRC before version: a corrupted version byte is a transmission error.
    let (body, crc) = scratch.split_at(scratch.len() - CRC_BYTES);
    let crc = u32::from_le_bytes(crc.try_into().expect("CRC_BYTES long"));
    if crc32(body) != crc {
        return Err(FrameError::BadCrc);
    }
    if body[0] != version {
        return Err(FrameError::BadVersion(body[0]));
    }
    F::decode_payload(body[1], &body[HEADER_BYTES..]).ok_or(FrameError::Malformed)
}

/// Decodes one frame from its COBS bytes (no delimiter).
pub fn decode_frame<F: WireFrame>(encoded: &[u8]) -> Result<F, FrameError> {
    decode_frame_with(encoded, &mut Vec::new())
}

const fn max(a: usize, b: usize) -> usize {
    if a > b { a } else { b }
}

impl WireFrame for RobotFrame {
    const MAX_ENCODED_BYTES: usize = wire_bytes(max(HELLO_PAYLOAD_BYTES, SENSOR_PAYLOAD_BYTES)) - 1;

    fn frame_type(&self) -> u8 {
        match self {
            RobotFrame::Hello(_) => frame_type::HELLO,
            RobotFrame::Sensor(_) => frame_type::SENSOR,
        }
    }
    fn encode_payload(&self, out: &mut Vec<u8>) {
        match self {
            RobotFrame::Hello(h) => h.encode_payload(out),
            RobotFrame::Sensor(s) => s.encode_payload(out),
        }
    }
    fn decode_payload(ty: u8, payload: &[u8]) -> Option<Self> {
        match ty {
            frame_type::HELLO => Hello::decode_payload(payload).map(RobotFrame::Hello),
            frame_type::SENSOR => SensorFrame::decode_payload(payload).map(RobotFrame::Sensor),
            _ => None,
        }
    }
}

impl WireFrame for HostFrame {
    const MAX_ENCODED_BYTES: usize = wire_bytes(max(
        HELLO_REQUEST_PAYLOAD_BYTES,
        max(COMMAND_PAYLOAD_BYTES, MODEL_PAYLOAD_BYTES),
    )) - 1;

    fn frame_type(&self) -> u8 {
        match self {
            HostFrame::HelloRequest => frame_type::HELLO_REQUEST,
            HostFrame::Command(_) => frame_type::COMMAND,
            HostFrame::Model(_) => frame_type::MODEL,
        }
    }
    fn encode_payload(&self, out: &mut Vec<u8>) {
        match self {
            HostFrame::HelloRequest => {}
            HostFrame::Command(c) => c.encode_payload(out),
            HostFrame::Model(m) => m.encode_payload(out),
        }
    }
    fn decode_payload(ty: u8, payload: &[u8]) -> Option<Self> {
        match ty {
            frame_type::HELLO_REQUEST => payload.is_empty().then_some(HostFrame::HelloRequest),
            frame_type::COMMAND => CommandFrame::decode_payload(payload)
                // A count above full scale means the sender is broken: refuse
                // the frame rather than guess a duty.
                .filter(|c| c.duty_counts.iter().all(|&n| n <= DUTY_FULL_SCALE))
                .map(HostFrame::Command),
            frame_type::MODEL => crate::onboard::ModelFrame::decode_payload(payload)
                .filter(|m| m.is_usable())
                .map(|m| HostFrame::Model(Box::new(m))),
            _ => None,
        }
    }
}

impl From<Hello> for RobotFrame {
    fn from(h: Hello) -> Self {
        RobotFrame::Hello(h)
    }
}
impl From<SensorFrame> for RobotFrame {
    fn from(s: SensorFrame) -> Self {
        RobotFrame::Sensor(s)
    }
}
impl From<CommandFrame> for HostFrame {
    fn from(c: CommandFrame) -> Self {
        HostFrame::Command(c)
    }
}
