//! Strategies and helpers shared by the integration tests.
#![allow(dead_code)]

use horton_protocol::{
    CommandFrame, DUTY_FULL_SCALE, Decoder, DecoderStats, Hello, HostFrame, RobotFrame,
    SensorFrame, WireFrame,
};
use proptest::array::{uniform5, uniform10};
use proptest::prelude::*;

pub fn hello() -> impl Strategy<Value = Hello> {
    any::<(u8, u8, u8, u16, u16)>().prop_map(
        |(protocol_version, sma_count, limb_count, hold_ms, period_ms)| Hello {
            protocol_version,
            sma_count,
            limb_count,
            hold_ms,
            period_ms,
        },
    )
}

pub fn sensor() -> impl Strategy<Value = SensorFrame> {
    (
        any::<u32>(),
        any::<u32>(),
        uniform10(any::<i16>()),
        uniform5(any::<i16>()),
        any::<u16>(),
    )
        .prop_map(
            |(seq, mcu_time_us, temperature_centi_c, alpha_centi_deg, valid)| SensorFrame {
                seq,
                mcu_time_us,
                temperature_centi_c,
                alpha_centi_deg,
                valid,
            },
        )
}

pub fn command() -> impl Strategy<Value = CommandFrame> {
    (any::<u32>(), uniform10(0..=DUTY_FULL_SCALE))
        .prop_map(|(seq, duty_counts)| CommandFrame { seq, duty_counts })
}

pub fn robot_frame() -> impl Strategy<Value = RobotFrame> {
    prop_oneof![
        hello().prop_map(RobotFrame::Hello),
        sensor().prop_map(RobotFrame::Sensor),
    ]
}

pub fn host_frame() -> impl Strategy<Value = HostFrame> {
    prop_oneof![
        Just(HostFrame::HelloRequest),
        command().prop_map(HostFrame::Command),
    ]
}

/// Bytes with plenty of zeros (delimiters) and small codes mixed in.
pub fn noisy_byte() -> impl Strategy<Value = u8> {
    prop_oneof![4 => any::<u8>(), 1 => Just(0u8), 1 => 1u8..8]
}

/// Pushes `stream` cut into pieces of the given sizes (cycled), collecting
/// every frame as soon as it is ready.
pub fn decode_in_chunks<F: WireFrame>(
    stream: &[u8],
    chunk_sizes: &[usize],
) -> (Vec<F>, DecoderStats, usize) {
    let mut decoder = Decoder::<F>::new();
    let mut got = Vec::new();
    let mut rest = stream;
    let mut sizes = chunk_sizes.iter().cycle();
    while !rest.is_empty() {
        let n = (*sizes.next().expect("non-empty sizes")).clamp(1, rest.len());
        decoder.feed(&rest[..n], |f| got.push(f));
        rest = &rest[n..];
    }
    (got, decoder.stats(), decoder.pending_len())
}

/// The runs between delimiters that a delimiter ends (the bytes after the
/// last 0x00 are not a run yet).
pub fn terminated_runs(stream: &[u8]) -> Vec<&[u8]> {
    let mut runs: Vec<&[u8]> = stream.split(|&b| b == 0).collect();
    runs.pop();
    runs
}
