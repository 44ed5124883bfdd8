//! Samples with distinctive values, logs built from them, and exact comparison.
#![allow(dead_code)]

use horton_log::{LogWriter, Record, Sample, Session};
use horton_msgs::{DriverStats, PoseCommand, SafeCommand, SensorSample, Setpoint, SupervisorState};

pub fn session(n: u32) -> Session {
    Session {
        start_mono_ns: 1_000_000 * u64::from(n),
        start_unix_ns: 1_700_000_000_000_000_000 + u64::from(n),
        pid: 4000 + n,
        namespace: format!("test_ns_{n}"),
        writer: "horton-log tests".to_string(),
        config_toml: "[bus]\nnamespace = \"horton\"\n\n[logger]\nbuffer_samples = 256\n"
            .to_string(),
    }
}

pub fn sensor(seq: u64) -> SensorSample {
    let mut s = SensorSample::invalid();
    s.seq = seq;
    s.stamp_ns = 10_000 + seq;
    s.mcu_time_us = 20_000 + seq;
    for (i, t) in s.temperature_c.iter_mut().enumerate() {
        *t = 25.0 + i as f32 + seq as f32 / 8.0;
    }
    s.temperature_c[9] = f32::NAN;
    s.angle_deg = [-10.5, -0.25, 0.0, 3.75, 12.0];
    s.valid = 0x001f_01ff;
    s.mcu_seq = seq as u32 + 7;
    s
}

pub fn setpoint(seq: u64) -> Setpoint {
    Setpoint {
        seq,
        stamp_ns: 30_000 + seq,
        angle_deg: [1.0, -2.0, 3.5, -4.25, seq as f32],
        _pad: 0,
    }
}

pub fn pose(seq: u64) -> PoseCommand {
    PoseCommand {
        seq,
        stamp_ns: 40_000 + seq,
        sensor_seq: seq + 100,
        duty: std::array::from_fn(|i| i as f32 / 10.0),
    }
}

pub fn safe(seq: u64) -> SafeCommand {
    SafeCommand {
        seq,
        stamp_ns: 50_000 + seq,
        sensor_seq: seq + 200,
        duty: std::array::from_fn(|i| i as f32 / 20.0),
        u_max: std::array::from_fn(|i| 0.5 + i as f32 / 40.0),
        requested: std::array::from_fn(|i| if i == 3 { f32::NAN } else { 0.9 }),
        limited: 0b10_0000_0001,
        faults: 1 << 20,
    }
}

pub fn stats(seq: u64) -> DriverStats {
    DriverStats {
        seq,
        stamp_ns: 60_000 + seq,
        window_cycles: 100,
        latency_p50_ns: 50_001,
        latency_p99_ns: 90_002,
        latency_p999_ns: 120_003,
        latency_max_ns: 150_004,
        cycles_total: 1000 + seq,
        missed_total: 2,
        frames_ok_total: 1003,
        bad_crc_total: 4,
        malformed_total: 5,
        dropped_bytes_total: 6,
        keepalive_total: 7,
        link_up: 1,
        _pad: 0,
    }
}

pub fn supervisor_state(seq: u64) -> SupervisorState {
    let mut s = SupervisorState {
        seq,
        stamp_ns: 70_000 + seq,
        sensor_seq: seq + 300,
        residual_c: std::array::from_fn(|i| i as f32 / 8.0 - 0.5),
        envelope_lo_c: std::array::from_fn(|i| 40.0 + i as f32),
        envelope_hi_c: std::array::from_fn(|i| 41.5 + i as f32),
        bound_temp_c: std::array::from_fn(|i| 41.75 + i as f32),
        u_max: std::array::from_fn(|i| 0.25 + i as f32 / 16.0),
        suspect: 0b100,
        distrusted: 0b1000,
    };
    s.residual_c[9] = f32::NAN;
    s
}

/// One sample of each topic with sequence number `seq`.
pub fn one_of_each(seq: u64) -> [Sample; 6] {
    [
        sensor(seq).into(),
        setpoint(seq).into(),
        pose(seq).into(),
        safe(seq).into(),
        stats(seq).into(),
        supervisor_state(seq).into(),
    ]
}

/// The bytes of a `#[repr(C)]` sample; the msgs types have no implicit
/// padding, so equal bytes mean every field is bit-identical (NaN included).
fn raw<T: Copy>(value: &T) -> Vec<u8> {
    // SAFETY: T is a plain-old-data sample without implicit padding.
    unsafe {
        std::slice::from_raw_parts(value as *const T as *const u8, std::mem::size_of::<T>())
            .to_vec()
    }
}

pub fn sample_bits(s: &Sample) -> Vec<u8> {
    match s {
        Sample::Sensor(x) => raw(x),
        Sample::Setpoint(x) => raw(x),
        Sample::PoseCmd(x) => raw(x),
        Sample::SafeCmd(x) => raw(x),
        Sample::DriverStats(x) => raw(x),
        Sample::SupervisorState(x) => raw(x),
    }
}

/// Bit-exact equality of records (`PartialEq` says NaN != NaN).
pub fn same_record(a: &Record, b: &Record) -> bool {
    match (a, b) {
        (Record::Session(x), Record::Session(y)) => x == y,
        (
            Record::Sample {
                recv_ns: ra,
                sample: sa,
            },
            Record::Sample {
                recv_ns: rb,
                sample: sb,
            },
        ) => ra == rb && sa.topic() == sb.topic() && sample_bits(sa) == sample_bits(sb),
        _ => false,
    }
}

/// A new log: session 1, then `samples` received at 1000, 1001, ...;
/// returns the bytes and the offset of every record (session first).
pub fn build_log(samples: &[Sample]) -> (Vec<u8>, Vec<u64>) {
    let mut offsets = Vec::new();
    let mut w = LogWriter::create(Vec::new(), &session(1)).unwrap();
    offsets.push(horton_log::PREAMBLE_LEN as u64);
    for (i, s) in samples.iter().enumerate() {
        offsets.push(w.bytes_written());
        w.write_sample(1000 + i as u64, *s).unwrap();
    }
    let bytes = w.into_inner();
    (bytes, offsets)
}

/// A `Read` that hands out at most `step` bytes per call, to exercise the
/// reader's buffering.
pub struct Trickle<'a> {
    pub bytes: &'a [u8],
    pub step: usize,
}

impl std::io::Read for Trickle<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.step.min(buf.len()).min(self.bytes.len());
        buf[..n].copy_from_slice(&self.bytes[..n]);
        self.bytes = &self.bytes[n..];
        Ok(n)
    }
}
