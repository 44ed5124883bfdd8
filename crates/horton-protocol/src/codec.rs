//! The payload byte layout, and the only module that names bincode (so that
//! it can be swapped for hand-written code without touching anything else).
//!
//! bincode 2 with fixed-int little-endian encoding writes each field in
//! declaration order, integers as their little-endian bytes, arrays without a
//! length: the same bytes as a packed little-endian C struct. The field order
//! below is the wire order documented in PROTOCOL.md.

use bincode::config::{self, Configuration, Fixint, LittleEndian, NoLimit};
use bincode::{Decode, Encode};

use crate::frames::{CommandFrame, Hello, SensorFrame};

const CONFIG: Configuration<LittleEndian, Fixint, NoLimit> = config::standard()
    .with_fixed_int_encoding()
    .with_little_endian();

/// A fixed-size payload.
pub(crate) trait Payload: Sized {
    fn encode_payload(&self, out: &mut Vec<u8>);
    /// `None` unless `bytes` is exactly one payload.
    fn decode_payload(bytes: &[u8]) -> Option<Self>;
}

fn put<T: Encode>(value: T, out: &mut Vec<u8>) {
    bincode::encode_into_std_write(value, out, CONFIG)
        .expect("fixed-size integers always encode into a Vec");
}

fn get<T: Decode<()>>(bytes: &[u8]) -> Option<T> {
    let (value, used) = bincode::decode_from_slice(bytes, CONFIG).ok()?;
    (used == bytes.len()).then_some(value)
}

impl Payload for Hello {
    fn encode_payload(&self, out: &mut Vec<u8>) {
        put(
            (
                self.protocol_version,
                self.sma_count,
                self.limb_count,
                self.hold_ms,
                self.period_ms,
            ),
            out,
        );
    }
    fn decode_payload(bytes: &[u8]) -> Option<Self> {
        let (protocol_version, sma_count, limb_count, hold_ms, period_ms) = get(bytes)?;
        Some(Self {
            protocol_version,
            sma_count,
            limb_count,
            hold_ms,
            period_ms,
        })
    }
}

impl Payload for SensorFrame {
    fn encode_payload(&self, out: &mut Vec<u8>) {
        put(
            (
                self.seq,
                self.mcu_time_us,
                self.temperature_centi_c,
                self.alpha_centi_deg,
                self.valid,
            ),
            out,
        );
    }
    fn decode_payload(bytes: &[u8]) -> Option<Self> {
        let (seq, mcu_time_us, temperature_centi_c, alpha_centi_deg, valid) = get(bytes)?;
        Some(Self {
            seq,
            mcu_time_us,
            temperature_centi_c,
            alpha_centi_deg,
            valid,
        })
    }
}

impl Payload for CommandFrame {
    fn encode_payload(&self, out: &mut Vec<u8>) {
        put((self.seq, self.duty_counts), out);
    }
    fn decode_payload(bytes: &[u8]) -> Option<Self> {
        let (seq, duty_counts) = get(bytes)?;
        Some(Self { seq, duty_counts })
    }
}

impl Payload for crate::onboard::ModelFrame {
    fn encode_payload(&self, out: &mut Vec<u8>) {
        put((self.horizon_ms, self.floats()), out);
    }
    fn decode_payload(bytes: &[u8]) -> Option<Self> {
        let (horizon_ms, floats) = get(bytes)?;
        Some(Self::from_parts(horizon_ms, floats))
    }
}
