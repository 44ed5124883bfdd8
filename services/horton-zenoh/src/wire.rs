//! What the bridge puts on Zenoh and takes from it, pure (no Zenoh, no bus):
//! the key of a topic, the encoding's schema, a sample's bytes exactly as
//! in the contract (docs/ARCHITECTURE.md section 3: `#[repr(C)]`, little
//! endian) and the checks an inbound sample must pass.

use horton_msgs::{
    ArmState, DriverStats, PoseCommand, SafeCommand, SensorSample, Setpoint, SupervisorState,
    Topic, type_names,
};

// The contract's bytes are little endian: on a big-endian host the
// in-memory layout would not be them.
#[cfg(not(target_endian = "little"))]
compile_error!(
    "horton-zenoh sends the samples' in-memory bytes, which the contract says are little endian"
);

/// The encoding every sample travels with; the schema is its type name.
pub const ENCODING: &str = "application/octet-stream";

/// `<key_prefix>/<ns>/<topic>`, topic the bus topic's last segment.
pub fn key(key_prefix: &str, ns: &str, topic: Topic) -> String {
    format!("{key_prefix}/{ns}/{}", topic.suffix())
}

/// A sample type that travels as its bytes.
///
/// # Safety
/// Implemented only for the contract's `#[repr(C)]` types, whose fields are
/// all integers and floats with explicit padding (the layouts are checked by
/// `const` asserts in crates/horton-msgs/src/lib.rs): every byte of a value
/// is initialised and every bit pattern is a valid value.
pub unsafe trait Wire: Copy + 'static {
    const TYPE_NAME: &'static str;
}

macro_rules! wire {
    ($t:ty, $name:expr) => {
        // SAFETY: see the trait: a contract type of integers and floats only.
        unsafe impl Wire for $t {
            const TYPE_NAME: &'static str = $name;
        }
    };
}
wire!(SensorSample, type_names::SENSOR_SAMPLE);
wire!(Setpoint, type_names::SETPOINT);
wire!(PoseCommand, type_names::POSE_COMMAND);
wire!(SafeCommand, type_names::SAFE_COMMAND);
wire!(DriverStats, type_names::DRIVER_STATS);
wire!(ArmState, type_names::ARM_STATE);
wire!(SupervisorState, type_names::SUPERVISOR_STATE);

/// The samples a remote publisher may put on the local bus. `safe_cmd` is
/// not one and cannot be made one here: only the local supervisor writes it.
pub trait Inbound: Wire {}
impl Inbound for Setpoint {}
impl Inbound for PoseCommand {}

/// The value's bytes, exactly `size_of::<T>()` of them.
pub fn to_bytes<T: Wire>(value: &T) -> &[u8] {
    // SAFETY: `T: Wire` has no uninitialised bytes; the slice borrows `value`.
    unsafe {
        std::slice::from_raw_parts((value as *const T).cast::<u8>(), std::mem::size_of::<T>())
    }
}

/// Why an inbound sample was dropped.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Rejected {
    /// The payload is not `size_of::<T>()` bytes.
    Size { got: usize, want: usize },
    /// The encoding is not `application/octet-stream;<type name>`.
    Encoding { got: String },
}

impl std::fmt::Display for Rejected {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Rejected::Size { got, want } => write!(f, "{got} bytes, the type has {want}"),
            Rejected::Encoding { got } => write!(f, "encoding {got:?}"),
        }
    }
}

/// The encoding string a sample of `T` carries (Zenoh's `Display` form).
pub fn encoding_of<T: Wire>() -> String {
    format!("{ENCODING};{}", T::TYPE_NAME)
}

/// An inbound sample of `T` from its payload and its encoding (as Zenoh
/// displays it): exactly the type's size, and the octet-stream encoding
/// with the type's name as its schema, else rejected.
pub fn decode<T: Inbound>(payload: &[u8], encoding: &str) -> Result<T, Rejected> {
    if encoding != encoding_of::<T>() {
        return Err(Rejected::Encoding {
            got: encoding.to_string(),
        });
    }
    from_bytes(payload)
}

/// A value of `T` from exactly `size_of::<T>()` bytes.
pub fn from_bytes<T: Wire>(payload: &[u8]) -> Result<T, Rejected> {
    let want = std::mem::size_of::<T>();
    if payload.len() != want {
        return Err(Rejected::Size {
            got: payload.len(),
            want,
        });
    }
    // SAFETY: the length is checked; every bit pattern is a valid `T`
    // (`Wire`); the read is unaligned because the payload need not be.
    Ok(unsafe { std::ptr::read_unaligned(payload.as_ptr().cast::<T>()) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_prefix_namespace_topic() {
        assert_eq!(key("horton", "lab", Topic::Sensor), "horton/lab/sensor");
        assert_eq!(key("h", "t_1", Topic::PoseCmd), "h/t_1/pose_cmd");
        assert_eq!(
            key("horton", "x", Topic::SupervisorState),
            "horton/x/supervisor_state"
        );
    }

    #[test]
    fn a_sensor_sample_is_its_contract_bytes() {
        let s = SensorSample {
            seq: 0x0102_0304_0506_0708,
            stamp_ns: 9,
            mcu_time_us: 10,
            temperature_c: [25.5; 10],
            angle_deg: [-1.0; 5],
            valid: 0x001F_03FF,
            mcu_seq: 7,
            _pad: 0,
        };
        let b = to_bytes(&s);
        assert_eq!(b.len(), 96);
        assert_eq!(&b[0..8], &0x0102_0304_0506_0708u64.to_le_bytes());
        assert_eq!(&b[24..28], &25.5f32.to_le_bytes());
        assert_eq!(&b[64..68], &(-1.0f32).to_le_bytes());
        assert_eq!(&b[84..88], &0x001F_03FFu32.to_le_bytes());
        let back: SensorSample = from_bytes(b).unwrap();
        assert_eq!(back, s);
    }

    #[test]
    fn inbound_pose_commands_round_trip_bit_for_bit_even_nan() {
        let mut c = PoseCommand::zero();
        c.seq = 3;
        c.sensor_seq = 41;
        c.duty[0] = f32::NAN;
        c.duty[9] = 0.75;
        let got: PoseCommand = decode(to_bytes(&c), &encoding_of::<PoseCommand>()).unwrap();
        assert_eq!(to_bytes(&got), to_bytes(&c));
    }

    #[test]
    fn a_wrong_size_or_encoding_is_rejected_naming_it() {
        let sp = Setpoint::default();
        let bytes = to_bytes(&sp);
        assert_eq!(
            decode::<Setpoint>(&bytes[..39], "application/octet-stream;horton.Setpoint.v1"),
            Err(Rejected::Size { got: 39, want: 40 })
        );
        let wrong = "application/octet-stream;horton.PoseCommand.v1";
        let err = decode::<Setpoint>(bytes, wrong).unwrap_err();
        assert_eq!(
            err,
            Rejected::Encoding {
                got: wrong.to_string()
            }
        );
        assert!(err.to_string().contains("horton.PoseCommand.v1"));
        assert!(decode::<Setpoint>(bytes, "zenoh/bytes").is_err());
        // A pose command's 64 bytes are not a setpoint's 40.
        let pc = PoseCommand::zero();
        assert!(matches!(
            decode::<Setpoint>(to_bytes(&pc), "application/octet-stream;horton.Setpoint.v1"),
            Err(Rejected::Size { got: 64, want: 40 })
        ));
    }

    #[test]
    fn every_type_has_its_contract_size_and_name() {
        for (name, size, _) in horton_msgs::layout::describe() {
            let (wire_size, wire_name) = match name {
                type_names::SENSOR_SAMPLE => {
                    (std::mem::size_of::<SensorSample>(), SensorSample::TYPE_NAME)
                }
                type_names::SETPOINT => (std::mem::size_of::<Setpoint>(), Setpoint::TYPE_NAME),
                type_names::POSE_COMMAND => {
                    (std::mem::size_of::<PoseCommand>(), PoseCommand::TYPE_NAME)
                }
                type_names::SAFE_COMMAND => {
                    (std::mem::size_of::<SafeCommand>(), SafeCommand::TYPE_NAME)
                }
                type_names::SUPERVISOR_STATE => (
                    std::mem::size_of::<SupervisorState>(),
                    SupervisorState::TYPE_NAME,
                ),
                other => panic!("no Wire type for {other}"),
            };
            assert_eq!((wire_size, wire_name), (size, name));
        }
    }
}
