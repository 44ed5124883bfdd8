//! Every topic's sample as JSON and its JSON Schema (pure: no bus, no OS).
//!
//! One table per message type (the `message!` invocations below) drives
//! three things, so that they cannot disagree: the typed [`ToJson`], the
//! JSON of a sample's raw `#[repr(C)]` bytes ([`sample_json`]) and the
//! schema ([`schema`]). Field names are exactly the struct's (the `_pad`
//! fields are left out), arrays are arrays in wire / limb order, bitmasks
//! and times are integers, and an f32 is a JSON number (NaN and the
//! infinities are `null`: JSON has no such numbers).
//!
//! The MCAP export (`horton log export --mcap`), the Foxglove bridge and the
//! Zenoh bridge all use these, so a reader sees one shape everywhere.

use core::mem::{offset_of, size_of};
use horton_msgs::{
    ArmState, DriverStats, PoseCommand, SafeCommand, SensorSample, Setpoint, SupervisorState,
    type_names,
};
use serde_json::{Map, Value, json};

pub use horton_msgs::{LIMB_NAMES, SMA_NAMES};

/// A topic of the contract and the type it carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicJson {
    /// The bus topic's last segment: "sensor", "safe_cmd", ...
    pub topic: &'static str,
    /// The sample's type name, e.g. "horton.SensorSample.v1".
    pub type_name: &'static str,
}

/// The contract's topics, in horton-log's topic order (crates/horton-log/src/record.rs),
/// then arm_state, which the log does not record.
pub const TOPICS: [TopicJson; 7] = [
    TopicJson {
        topic: "sensor",
        type_name: type_names::SENSOR_SAMPLE,
    },
    TopicJson {
        topic: "setpoint",
        type_name: type_names::SETPOINT,
    },
    TopicJson {
        topic: "pose_cmd",
        type_name: type_names::POSE_COMMAND,
    },
    TopicJson {
        topic: "safe_cmd",
        type_name: type_names::SAFE_COMMAND,
    },
    TopicJson {
        topic: "driver_stats",
        type_name: type_names::DRIVER_STATS,
    },
    TopicJson {
        topic: "supervisor_state",
        type_name: type_names::SUPERVISOR_STATE,
    },
    TopicJson {
        topic: "arm_state",
        type_name: type_names::ARM_STATE,
    },
];

/// The type name a topic carries ("safe_cmd" -> "horton.SafeCommand.v1").
pub fn type_name_of_topic(topic: &str) -> Option<&'static str> {
    TOPICS
        .iter()
        .find(|t| t.topic == topic)
        .map(|t| t.type_name)
}

/// Why bytes could not be read as a sample.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum JsonError {
    /// No message type of the contract has this name.
    UnknownType(String),
    /// The bytes are not exactly the type's size.
    WrongSize {
        type_name: &'static str,
        expected: usize,
        got: usize,
    },
    /// JSON for a sample lacks a field or has one of the wrong type.
    BadField {
        type_name: &'static str,
        field: &'static str,
    },
}

impl core::fmt::Display for JsonError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            JsonError::UnknownType(name) => write!(f, "unknown message type {name:?}"),
            JsonError::WrongSize {
                type_name,
                expected,
                got,
            } => write!(
                f,
                "{type_name} is {expected} bytes, got {got} (a sample's #[repr(C)] bytes exactly)"
            ),
            JsonError::BadField { type_name, field } => write!(
                f,
                "{type_name}: field {field:?} is missing or not of its schema's type"
            ),
        }
    }
}

impl std::error::Error for JsonError {}

/// A message as JSON.
pub trait ToJson {
    fn to_json(&self) -> Value;
}

/// The JSON Schema (draft 2020-12) of a message type, for MCAP and Foxglove.
pub fn schema(type_name: &str) -> Option<Value> {
    MESSAGES
        .iter()
        .find(|m| m.type_name == type_name)
        .map(|m| m.schema())
}

/// One sample's JSON from its `#[repr(C)]` bytes (little endian, exactly
/// `size_of::<T>()`), by type name.
pub fn sample_json(type_name: &str, bytes: &[u8]) -> Result<Value, JsonError> {
    let message = MESSAGES
        .iter()
        .find(|m| m.type_name == type_name)
        .ok_or_else(|| JsonError::UnknownType(type_name.to_string()))?;
    if bytes.len() != message.size {
        return Err(JsonError::WrongSize {
            type_name: message.type_name,
            expected: message.size,
            got: bytes.len(),
        });
    }
    Ok((message.from_bytes)(bytes))
}

/// The `#[repr(C)]` bytes of a sample from its JSON (the inverse of
/// [`sample_json`]: `null` reads back as NaN, `_pad` fields as 0), for a
/// bridge that takes JSON in. Names the first field that is missing or of
/// the wrong type.
pub fn sample_bytes(type_name: &str, value: &Value) -> Result<Vec<u8>, JsonError> {
    let message = MESSAGES
        .iter()
        .find(|m| m.type_name == type_name)
        .ok_or_else(|| JsonError::UnknownType(type_name.to_string()))?;
    let mut bytes = vec![0u8; message.size];
    (message.to_bytes)(value, &mut bytes).map_err(|field| JsonError::BadField {
        type_name: message.type_name,
        field,
    })?;
    Ok(bytes)
}

/// How one field is written as JSON, read from and written to bytes, and
/// described in a schema.
trait Field: Sized {
    fn to_json(&self) -> Value;
    fn from_json(value: &Value) -> Option<Self>;
    fn read(bytes: &[u8], offset: usize) -> Self;
    fn write(&self, bytes: &mut [u8], offset: usize);
    fn schema() -> Value;
}

impl Field for u64 {
    fn to_json(&self) -> Value {
        Value::from(*self)
    }
    fn from_json(value: &Value) -> Option<Self> {
        value.as_u64()
    }
    fn read(bytes: &[u8], offset: usize) -> Self {
        u64::from_le_bytes(bytes[offset..offset + 8].try_into().expect("8 bytes"))
    }
    fn write(&self, bytes: &mut [u8], offset: usize) {
        bytes[offset..offset + 8].copy_from_slice(&self.to_le_bytes());
    }
    fn schema() -> Value {
        json!({"type": "integer", "minimum": 0, "maximum": u64::MAX})
    }
}

impl Field for u32 {
    fn to_json(&self) -> Value {
        Value::from(*self)
    }
    fn from_json(value: &Value) -> Option<Self> {
        value.as_u64().and_then(|v| u32::try_from(v).ok())
    }
    fn read(bytes: &[u8], offset: usize) -> Self {
        u32::from_le_bytes(bytes[offset..offset + 4].try_into().expect("4 bytes"))
    }
    fn write(&self, bytes: &mut [u8], offset: usize) {
        bytes[offset..offset + 4].copy_from_slice(&self.to_le_bytes());
    }
    fn schema() -> Value {
        json!({"type": "integer", "minimum": 0, "maximum": u32::MAX})
    }
}

impl Field for f32 {
    fn to_json(&self) -> Value {
        // from_f64 refuses NaN and the infinities: they become null.
        serde_json::Number::from_f64(f64::from(*self))
            .map(Value::Number)
            .unwrap_or(Value::Null)
    }
    fn from_json(value: &Value) -> Option<Self> {
        match value {
            Value::Null => Some(f32::NAN),
            // An f32 written as f64 reads back as the same f32.
            other => other.as_f64().map(|v| v as f32),
        }
    }
    fn read(bytes: &[u8], offset: usize) -> Self {
        f32::from_le_bytes(bytes[offset..offset + 4].try_into().expect("4 bytes"))
    }
    fn write(&self, bytes: &mut [u8], offset: usize) {
        bytes[offset..offset + 4].copy_from_slice(&self.to_le_bytes());
    }
    fn schema() -> Value {
        json!({"type": ["number", "null"]})
    }
}

impl<const N: usize> Field for [f32; N] {
    fn to_json(&self) -> Value {
        Value::Array(self.iter().map(Field::to_json).collect())
    }
    fn from_json(value: &Value) -> Option<Self> {
        let items = value.as_array().filter(|a| a.len() == N)?;
        let mut out = [0.0f32; N];
        for (slot, item) in out.iter_mut().zip(items) {
            *slot = f32::from_json(item)?;
        }
        Some(out)
    }
    fn read(bytes: &[u8], offset: usize) -> Self {
        core::array::from_fn(|i| f32::read(bytes, offset + 4 * i))
    }
    fn write(&self, bytes: &mut [u8], offset: usize) {
        for (i, v) in self.iter().enumerate() {
            v.write(bytes, offset + 4 * i);
        }
    }
    fn schema() -> Value {
        json!({"type": "array", "items": f32::schema(), "minItems": N, "maxItems": N})
    }
}

/// One message type's table entry.
struct Message {
    type_name: &'static str,
    title: &'static str,
    size: usize,
    /// Field names in struct order with their schemas.
    fields: fn() -> Vec<(&'static str, Value)>,
    from_bytes: fn(&[u8]) -> Value,
    /// Fills the bytes from JSON; Err names the field that was wrong.
    to_bytes: fn(&Value, &mut [u8]) -> Result<(), &'static str>,
}

impl Message {
    fn schema(&self) -> Value {
        let fields = (self.fields)();
        let required: Vec<Value> = fields.iter().map(|(n, _)| Value::from(*n)).collect();
        let properties: Map<String, Value> = fields
            .into_iter()
            .map(|(n, s)| (n.to_string(), s))
            .collect();
        json!({
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "$id": self.type_name,
            "title": self.title,
            "description": format!(
                "{} (docs/ARCHITECTURE.md section 3). Arrays are in wire order {:?} or limb order {:?}; \
                 times in ns (us where named); f32 NaN is null.",
                self.type_name, SMA_NAMES, LIMB_NAMES
            ),
            "type": "object",
            "properties": properties,
            "required": required,
            "additionalProperties": false,
        })
    }
}

/// The table entry and `ToJson` of a message type, from its field list.
macro_rules! message {
    ($const_name:ident, $ty:ty, $type_name:expr, $title:expr, [$($field:ident : $kind:ty),* $(,)?]) => {
        impl ToJson for $ty {
            fn to_json(&self) -> Value {
                let mut object = Map::new();
                $( object.insert(stringify!($field).to_string(), Field::to_json(&self.$field)); )*
                Value::Object(object)
            }
        }
        const $const_name: Message = Message {
            type_name: $type_name,
            title: $title,
            size: size_of::<$ty>(),
            fields: || vec![$( (stringify!($field), <$kind as Field>::schema()) ),*],
            from_bytes: |bytes| {
                let mut object = Map::new();
                $(
                    let value = <$kind as Field>::read(bytes, offset_of!($ty, $field));
                    object.insert(stringify!($field).to_string(), Field::to_json(&value));
                )*
                Value::Object(object)
            },
            to_bytes: |value, bytes| {
                $(
                    let field = value
                        .get(stringify!($field))
                        .and_then(<$kind as Field>::from_json)
                        .ok_or(stringify!($field))?;
                    field.write(bytes, offset_of!($ty, $field));
                )*
                Ok(())
            },
        };
    };
}

message!(SENSOR, SensorSample, type_names::SENSOR_SAMPLE, "SensorSample", [
    seq: u64, stamp_ns: u64, mcu_time_us: u64, temperature_c: [f32; 10],
    angle_deg: [f32; 5], valid: u32, mcu_seq: u32,
]);
message!(SETPOINT, Setpoint, type_names::SETPOINT, "Setpoint", [
    seq: u64, stamp_ns: u64, angle_deg: [f32; 5],
]);
message!(POSE_CMD, PoseCommand, type_names::POSE_COMMAND, "PoseCommand", [
    seq: u64, stamp_ns: u64, sensor_seq: u64, duty: [f32; 10],
]);
message!(SAFE_CMD, SafeCommand, type_names::SAFE_COMMAND, "SafeCommand", [
    seq: u64, stamp_ns: u64, sensor_seq: u64, duty: [f32; 10], u_max: [f32; 10],
    requested: [f32; 10], limited: u32, faults: u32,
]);
message!(DRIVER_STATS, DriverStats, type_names::DRIVER_STATS, "DriverStats", [
    seq: u64, stamp_ns: u64, window_cycles: u64, latency_p50_ns: u64, latency_p99_ns: u64,
    latency_p999_ns: u64, latency_max_ns: u64, cycles_total: u64, missed_total: u64,
    frames_ok_total: u64, bad_crc_total: u64, malformed_total: u64, dropped_bytes_total: u64,
    keepalive_total: u64, link_up: u32,
]);
message!(SUPERVISOR_STATE, SupervisorState, type_names::SUPERVISOR_STATE, "SupervisorState", [
    seq: u64, stamp_ns: u64, sensor_seq: u64, residual_c: [f32; 10], envelope_lo_c: [f32; 10],
    envelope_hi_c: [f32; 10], bound_temp_c: [f32; 10], u_max: [f32; 10], suspect: u32,
    distrusted: u32,
]);
message!(ARM_STATE, ArmState, type_names::ARM_STATE, "ArmState", [
    seq: u64, stamp_ns: u64, armed: u32, estop: u32,
]);

/// Every message type, in [`TOPICS`] order.
const MESSAGES: [Message; 7] = [
    SENSOR,
    SETPOINT,
    POSE_CMD,
    SAFE_CMD,
    DRIVER_STATS,
    SUPERVISOR_STATE,
    ARM_STATE,
];

/// The size of a message type's `#[repr(C)]` bytes.
pub fn sample_size(type_name: &str) -> Option<usize> {
    MESSAGES
        .iter()
        .find(|m| m.type_name == type_name)
        .map(|m| m.size)
}

/// One sample of each topic with distinct, non-trivial values (NaN where a
/// field may be NaN), as (type name, JSON, `#[repr(C)]` bytes), in
/// [`TOPICS`] order: for tests here and in the bridges.
pub fn examples() -> Vec<(&'static str, Value, Vec<u8>)> {
    examples::all()
}

mod examples;
