//! A record's payload: topic id, time, and the body encoded with bincode 2.
//!
//! The only module that names bincode, so the encoding can be swapped (with a
//! format version bump). The bodies are this crate's own structs: the sample
//! types in `horton-msgs` stay free of any serialisation dependency.

use crate::record::{Record, RecordedSafeCommand, Sample, Session};
use bincode::{Decode, Encode};
use horton_msgs::{
    DriverStats, LIMB_COUNT, PoseCommand, SMA_COUNT, SensorSample, Setpoint, SupervisorState,
};

/// Fixed-width little-endian integers, so that every field has a fixed offset.
/// The limit keeps a crafted length field from asking for a huge allocation.
const CONFIG: bincode::config::Configuration<
    bincode::config::LittleEndian,
    bincode::config::Fixint,
    bincode::config::Limit<{ crate::MAX_PAYLOAD_BYTES }>,
> = bincode::config::standard()
    .with_little_endian()
    .with_fixed_int_encoding()
    .with_limit::<{ crate::MAX_PAYLOAD_BYTES }>();

/// Topic ids, the payload's first byte.
pub(crate) const ID_SESSION: u8 = 0;
pub(crate) const ID_SENSOR: u8 = 1;
pub(crate) const ID_SETPOINT: u8 = 2;
pub(crate) const ID_POSE_CMD: u8 = 3;
pub(crate) const ID_SAFE_CMD: u8 = 4;
pub(crate) const ID_DRIVER_STATS: u8 = 5;
pub(crate) const ID_SUPERVISOR_STATE: u8 = 6;

/// Bytes before the body: topic id (u8) and time (u64).
pub(crate) const PREFIX_LEN: usize = 9;

#[derive(Encode, Decode)]
struct SensorRec {
    seq: u64,
    stamp_ns: u64,
    mcu_time_us: u64,
    temperature_c: [f32; SMA_COUNT],
    angle_deg: [f32; LIMB_COUNT],
    valid: u32,
    mcu_seq: u32,
}

#[derive(Encode, Decode)]
struct SetpointRec {
    seq: u64,
    stamp_ns: u64,
    angle_deg: [f32; LIMB_COUNT],
}

#[derive(Encode, Decode)]
struct PoseCmdRec {
    seq: u64,
    stamp_ns: u64,
    sensor_seq: u64,
    duty: [f32; SMA_COUNT],
}

#[derive(Encode, Decode)]
struct SafeCmdRec {
    seq: u64,
    stamp_ns: u64,
    sensor_seq: u64,
    duty: [f32; SMA_COUNT],
    u_max: [f32; SMA_COUNT],
    requested: [f32; SMA_COUNT],
    limited: u32,
    faults: u32,
}

#[derive(Encode, Decode)]
struct DriverStatsRec {
    seq: u64,
    stamp_ns: u64,
    window_cycles: u64,
    latency_p50_ns: u64,
    latency_p99_ns: u64,
    latency_p999_ns: u64,
    latency_max_ns: u64,
    cycles_total: u64,
    missed_total: u64,
    frames_ok_total: u64,
    bad_crc_total: u64,
    malformed_total: u64,
    dropped_bytes_total: u64,
    keepalive_total: u64,
    link_up: u32,
}

#[derive(Encode, Decode)]
struct SupervisorStateRec {
    seq: u64,
    stamp_ns: u64,
    sensor_seq: u64,
    residual_c: [f32; SMA_COUNT],
    envelope_lo_c: [f32; SMA_COUNT],
    envelope_hi_c: [f32; SMA_COUNT],
    bound_temp_c: [f32; SMA_COUNT],
    u_max: [f32; SMA_COUNT],
    suspect: u32,
    distrusted: u32,
}

impl From<&SupervisorState> for SupervisorStateRec {
    fn from(s: &SupervisorState) -> Self {
        Self {
            seq: s.seq,
            stamp_ns: s.stamp_ns,
            sensor_seq: s.sensor_seq,
            residual_c: s.residual_c,
            envelope_lo_c: s.envelope_lo_c,
            envelope_hi_c: s.envelope_hi_c,
            bound_temp_c: s.bound_temp_c,
            u_max: s.u_max,
            suspect: s.suspect,
            distrusted: s.distrusted,
        }
    }
}
impl From<SupervisorStateRec> for SupervisorState {
    fn from(r: SupervisorStateRec) -> Self {
        Self {
            seq: r.seq,
            stamp_ns: r.stamp_ns,
            sensor_seq: r.sensor_seq,
            residual_c: r.residual_c,
            envelope_lo_c: r.envelope_lo_c,
            envelope_hi_c: r.envelope_hi_c,
            bound_temp_c: r.bound_temp_c,
            u_max: r.u_max,
            suspect: r.suspect,
            distrusted: r.distrusted,
        }
    }
}

#[derive(Encode, Decode)]
struct SessionRec {
    start_unix_ns: u64,
    pid: u32,
    namespace: String,
    writer: String,
    config_toml: String,
}

impl From<&SensorSample> for SensorRec {
    fn from(s: &SensorSample) -> Self {
        Self {
            seq: s.seq,
            stamp_ns: s.stamp_ns,
            mcu_time_us: s.mcu_time_us,
            temperature_c: s.temperature_c,
            angle_deg: s.angle_deg,
            valid: s.valid,
            mcu_seq: s.mcu_seq,
        }
    }
}
impl From<SensorRec> for SensorSample {
    fn from(r: SensorRec) -> Self {
        Self {
            seq: r.seq,
            stamp_ns: r.stamp_ns,
            mcu_time_us: r.mcu_time_us,
            temperature_c: r.temperature_c,
            angle_deg: r.angle_deg,
            valid: r.valid,
            mcu_seq: r.mcu_seq,
            _pad: 0,
        }
    }
}

impl From<&Setpoint> for SetpointRec {
    fn from(s: &Setpoint) -> Self {
        Self {
            seq: s.seq,
            stamp_ns: s.stamp_ns,
            angle_deg: s.angle_deg,
        }
    }
}
impl From<SetpointRec> for Setpoint {
    fn from(r: SetpointRec) -> Self {
        Self {
            seq: r.seq,
            stamp_ns: r.stamp_ns,
            angle_deg: r.angle_deg,
            _pad: 0,
        }
    }
}

impl From<&PoseCommand> for PoseCmdRec {
    fn from(s: &PoseCommand) -> Self {
        Self {
            seq: s.seq,
            stamp_ns: s.stamp_ns,
            sensor_seq: s.sensor_seq,
            duty: s.duty,
        }
    }
}
impl From<PoseCmdRec> for PoseCommand {
    fn from(r: PoseCmdRec) -> Self {
        Self {
            seq: r.seq,
            stamp_ns: r.stamp_ns,
            sensor_seq: r.sensor_seq,
            duty: r.duty,
        }
    }
}

impl From<&RecordedSafeCommand> for SafeCmdRec {
    fn from(s: &RecordedSafeCommand) -> Self {
        Self {
            seq: s.seq,
            stamp_ns: s.stamp_ns,
            sensor_seq: s.sensor_seq,
            duty: s.duty,
            u_max: s.u_max,
            requested: s.requested,
            limited: s.limited,
            faults: s.faults,
        }
    }
}
impl From<SafeCmdRec> for RecordedSafeCommand {
    fn from(r: SafeCmdRec) -> Self {
        Self {
            seq: r.seq,
            stamp_ns: r.stamp_ns,
            sensor_seq: r.sensor_seq,
            duty: r.duty,
            u_max: r.u_max,
            requested: r.requested,
            limited: r.limited,
            faults: r.faults,
        }
    }
}

impl From<&DriverStats> for DriverStatsRec {
    fn from(s: &DriverStats) -> Self {
        Self {
            seq: s.seq,
            stamp_ns: s.stamp_ns,
            window_cycles: s.window_cycles,
            latency_p50_ns: s.latency_p50_ns,
            latency_p99_ns: s.latency_p99_ns,
            latency_p999_ns: s.latency_p999_ns,
            latency_max_ns: s.latency_max_ns,
            cycles_total: s.cycles_total,
            missed_total: s.missed_total,
            frames_ok_total: s.frames_ok_total,
            bad_crc_total: s.bad_crc_total,
            malformed_total: s.malformed_total,
            dropped_bytes_total: s.dropped_bytes_total,
            keepalive_total: s.keepalive_total,
            link_up: s.link_up,
        }
    }
}
impl From<DriverStatsRec> for DriverStats {
    fn from(r: DriverStatsRec) -> Self {
        Self {
            seq: r.seq,
            stamp_ns: r.stamp_ns,
            window_cycles: r.window_cycles,
            latency_p50_ns: r.latency_p50_ns,
            latency_p99_ns: r.latency_p99_ns,
            latency_p999_ns: r.latency_p999_ns,
            latency_max_ns: r.latency_max_ns,
            cycles_total: r.cycles_total,
            missed_total: r.missed_total,
            frames_ok_total: r.frames_ok_total,
            bad_crc_total: r.bad_crc_total,
            malformed_total: r.malformed_total,
            dropped_bytes_total: r.dropped_bytes_total,
            keepalive_total: r.keepalive_total,
            link_up: r.link_up,
            _pad: 0,
        }
    }
}

/// Appends `record`'s payload to `out`.
pub(crate) fn encode_payload(record: &Record, out: &mut Vec<u8>) -> Result<(), String> {
    let (id, time_ns) = match record {
        Record::Session(s) => (ID_SESSION, s.start_mono_ns),
        Record::Sample { recv_ns, sample } => (
            match sample {
                Sample::Sensor(_) => ID_SENSOR,
                Sample::Setpoint(_) => ID_SETPOINT,
                Sample::PoseCmd(_) => ID_POSE_CMD,
                Sample::SafeCmd(_) => ID_SAFE_CMD,
                Sample::DriverStats(_) => ID_DRIVER_STATS,
                Sample::SupervisorState(_) => ID_SUPERVISOR_STATE,
            },
            *recv_ns,
        ),
    };
    out.push(id);
    out.extend_from_slice(&time_ns.to_le_bytes());
    let result = match record {
        Record::Session(s) => bincode::encode_into_std_write(
            SessionRec {
                start_unix_ns: s.start_unix_ns,
                pid: s.pid,
                namespace: s.namespace.clone(),
                writer: s.writer.clone(),
                config_toml: s.config_toml.clone(),
            },
            out,
            CONFIG,
        ),
        Record::Sample { sample, .. } => match sample {
            Sample::Sensor(s) => bincode::encode_into_std_write(SensorRec::from(s), out, CONFIG),
            Sample::Setpoint(s) => {
                bincode::encode_into_std_write(SetpointRec::from(s), out, CONFIG)
            }
            Sample::PoseCmd(s) => bincode::encode_into_std_write(PoseCmdRec::from(s), out, CONFIG),
            Sample::SafeCmd(s) => bincode::encode_into_std_write(SafeCmdRec::from(s), out, CONFIG),
            Sample::DriverStats(s) => {
                bincode::encode_into_std_write(DriverStatsRec::from(s), out, CONFIG)
            }
            Sample::SupervisorState(s) => {
                bincode::encode_into_std_write(SupervisorStateRec::from(s), out, CONFIG)
            }
        },
    };
    result.map(|_| ()).map_err(|e| e.to_string())
}

/// Decodes a whole payload; trailing bytes are an error (a body must fill it).
pub(crate) fn decode_payload(payload: &[u8]) -> Result<Record, String> {
    if payload.len() < PREFIX_LEN {
        return Err(format!("payload of {} bytes is too short", payload.len()));
    }
    let id = payload[0];
    let time_ns = u64::from_le_bytes(payload[1..PREFIX_LEN].try_into().expect("8 bytes"));
    let body = &payload[PREFIX_LEN..];
    let sample = |s: Sample| Record::Sample {
        recv_ns: time_ns,
        sample: s,
    };
    Ok(match id {
        ID_SESSION => {
            let r: SessionRec = decode_body(body)?;
            Record::Session(Session {
                start_mono_ns: time_ns,
                start_unix_ns: r.start_unix_ns,
                pid: r.pid,
                namespace: r.namespace,
                writer: r.writer,
                config_toml: r.config_toml,
            })
        }
        ID_SENSOR => sample(Sample::Sensor(decode_body::<SensorRec>(body)?.into())),
        ID_SETPOINT => sample(Sample::Setpoint(decode_body::<SetpointRec>(body)?.into())),
        ID_POSE_CMD => sample(Sample::PoseCmd(decode_body::<PoseCmdRec>(body)?.into())),
        ID_SAFE_CMD => sample(Sample::SafeCmd(decode_body::<SafeCmdRec>(body)?.into())),
        ID_DRIVER_STATS => sample(Sample::DriverStats(
            decode_body::<DriverStatsRec>(body)?.into(),
        )),
        ID_SUPERVISOR_STATE => sample(Sample::SupervisorState(
            decode_body::<SupervisorStateRec>(body)?.into(),
        )),
        other => return Err(format!("unknown topic id {other}")),
    })
}

fn decode_body<T: Decode<()>>(body: &[u8]) -> Result<T, String> {
    let (value, used) = bincode::decode_from_slice(body, CONFIG).map_err(|e| e.to_string())?;
    if used != body.len() {
        return Err(format!(
            "body has {} bytes but the record needs {used}",
            body.len()
        ));
    }
    Ok(value)
}
