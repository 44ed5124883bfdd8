//! The four fixed-size samples that Horton's processes exchange, their bit
//! meanings, and the service names built from a namespace.
//!
//! These layouts are a public contract (docs/ARCHITECTURE.md section 3): programs in
//! other languages map them byte for byte (see `python/horton_msgs.py`). A
//! layout change is a new type name (`.v2`), never a silent edit.
//!
//! The iceoryx2 derive is behind the `iceoryx2` feature so that the pure
//! crates (safety, control, plant) can use these types without depending on
//! the bus.

#[cfg(feature = "iceoryx2")]
use iceoryx2::prelude::ZeroCopySend;

mod bits;
mod names;

pub use bits::*;
pub use names::*;

/// Number of SMA wires: two antagonistic wires per limb.
pub const SMA_COUNT: usize = 10;
/// Number of limbs, in order L1, L2, L3, S1, S2.
pub const LIMB_COUNT: usize = 5;
/// Limb names in limb order.
pub const LIMB_NAMES: [&str; LIMB_COUNT] = ["L1", "L2", "L3", "S1", "S2"];
/// Wire names in wire order: wire `2j` is limb j's `+` wire, `2j+1` its `-` wire.
pub const SMA_NAMES: [&str; SMA_COUNT] = [
    "L1+", "L1-", "L2+", "L2-", "L3+", "L3-", "S1+", "S1-", "S2+", "S2-",
];

/// Index of limb `limb`'s `+` wire (bends toward +angle).
pub const fn plus_wire(limb: usize) -> usize {
    2 * limb
}
/// Index of limb `limb`'s `-` wire.
pub const fn minus_wire(limb: usize) -> usize {
    2 * limb + 1
}

/// One decoded sensor frame, published by the driver on `<ns>/sensor`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("horton.SensorSample.v1")
)]
#[repr(C)]
pub struct SensorSample {
    pub seq: u64,
    /// CLOCK_MONOTONIC: the driver's conservative estimate of when the frame
    /// arrived, derived from the robot's clock (the robot's time mapped to
    /// the host's by the least offset seen, with a drift allowance; see
    /// `crates/horton-driver-core/src/clock_map.rs`). Never later than the
    /// decode time, so a frame that waited in a buffer carries its true,
    /// older stamp and is stale. Age = now - stamp_ns.
    pub stamp_ns: u64,
    /// The robot's own clock (us, unwrapped; the first frame of a connection
    /// maps to itself).
    pub mcu_time_us: u64,
    /// NaN where the reading is invalid.
    pub temperature_c: [f32; SMA_COUNT],
    pub angle_deg: [f32; LIMB_COUNT],
    /// Bit i: temperature i valid; bit 16+j: angle j valid.
    pub valid: u32,
    pub mcu_seq: u32,
    pub _pad: u32,
}

/// A setpoint for every limb's bending angle, on `<ns>/setpoint`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("horton.Setpoint.v1")
)]
#[repr(C)]
pub struct Setpoint {
    pub seq: u64,
    /// The trajectory instant it holds (the player's publish grid,
    /// `crates/horton-control/src/publish_grid.rs`), at or a little before
    /// its publication.
    pub stamp_ns: u64,
    pub angle_deg: [f32; LIMB_COUNT],
    pub _pad: u32,
}

/// What a pose controller wants, on `<ns>/pose_cmd`. Never sent to hardware.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("horton.PoseCommand.v1")
)]
#[repr(C)]
pub struct PoseCommand {
    pub seq: u64,
    pub stamp_ns: u64,
    /// The `SensorSample::seq` this command answers.
    pub sensor_seq: u64,
    pub duty: [f32; SMA_COUNT],
}

/// What the hardware may get, with its reasons, on `<ns>/safe_cmd`.
///
/// Only the supervisor's gating function (`horton_safety::gate`) builds one;
/// the fields are public so that readers (driver, logger, other languages)
/// can inspect it.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("horton.SafeCommand.v1")
)]
#[repr(C)]
pub struct SafeCommand {
    pub seq: u64,
    pub stamp_ns: u64,
    /// The `SensorSample` whose temperatures bounded it.
    pub sensor_seq: u64,
    /// The gated duty, each in [0, 1].
    pub duty: [f32; SMA_COUNT],
    /// The supervisor's bound for each wire.
    pub u_max: [f32; SMA_COUNT],
    /// What the pose controller asked (NaN if nothing fresh).
    pub requested: [f32; SMA_COUNT],
    /// Bit i: wire i was cut down to its bound.
    pub limited: u32,
    /// Why the supervisor zeroed wires; see the `FAULT_*` constants.
    pub faults: u32,
}

/// The driver's loop statistics over the last window (about one second),
/// on `<ns>/driver_stats`. Internal to the stack: `horton up` prints them.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("horton.DriverStats.v1")
)]
#[repr(C)]
pub struct DriverStats {
    pub seq: u64,
    pub stamp_ns: u64,
    /// Sensor frames answered in this window.
    pub window_cycles: u64,
    /// Decode of a sensor frame to the write of its command frame, this window.
    pub latency_p50_ns: u64,
    pub latency_p99_ns: u64,
    pub latency_p999_ns: u64,
    pub latency_max_ns: u64,
    /// Since start: sensor frames decoded, and those whose command was not
    /// written within one period (late or never).
    pub cycles_total: u64,
    pub missed_total: u64,
    /// Since start: serial frames decoded, and what the decoder dropped.
    pub frames_ok_total: u64,
    pub bad_crc_total: u64,
    pub malformed_total: u64,
    pub dropped_bytes_total: u64,
    /// Since start: all-zero keep-alive frames sent for want of a fresh safe_cmd.
    pub keepalive_total: u64,
    /// 1 while the serial link is up and the robot said hello.
    pub link_up: u32,
    pub _pad: u32,
}

/// Whether the supervisor may let duties through, published by the launcher
/// on `<ns>/arm_state` every tick and on every change (`horton arm`,
/// `horton disarm`, `horton estop`). Internal to the stack.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("horton.ArmState.v1")
)]
#[repr(C)]
pub struct ArmState {
    pub seq: u64,
    pub stamp_ns: u64,
    /// 1: armed, duties pass through the gate; 0: disarmed, all zeros.
    pub armed: u32,
    /// 1: emergency stop latched (implies disarmed until armed again).
    pub estop: u32,
}

/// The supervisor's view of each wire, published once per gated sample on
/// `<ns>/supervisor_state` (internal to the stack): the sensor-trust
/// monitor's envelope of the true temperature, the residual of the reading
/// against it, the temperature the bound was computed at and the bound in
/// force. See crates/horton-safety/src/envelope.rs.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("horton.SupervisorState.v1")
)]
#[repr(C)]
pub struct SupervisorState {
    pub seq: u64,
    /// When the supervisor gated the sample (CLOCK_MONOTONIC).
    pub stamp_ns: u64,
    /// The `SensorSample::seq` gated; the `SafeCommand` of the same
    /// `sensor_seq` carries the duties.
    pub sensor_seq: u64,
    /// Reading minus the envelope's midpoint before this reading; NaN when
    /// there was no usable reading. Large values name a wire whose model
    /// needs calibrating (or a failing thermocouple).
    pub residual_c: [f32; SMA_COUNT],
    /// The envelope of the true temperature at the measurement: every plant
    /// inside the declared uncertainty, under the duties issued, agrees with
    /// the readings only between these.
    pub envelope_lo_c: [f32; SMA_COUNT],
    pub envelope_hi_c: [f32; SMA_COUNT],
    /// The highest temperature the wire may have when this command arrives:
    /// the temperature `u_max` was computed at.
    pub bound_temp_c: [f32; SMA_COUNT],
    /// The bound in force (as in `SafeCommand::u_max`).
    pub u_max: [f32; SMA_COUNT],
    /// Bit i: wire i's reading disagrees with its envelope right now.
    pub suspect: u32,
    /// Bit i: wire i is distrusted (zeroed, `FAULT_TEMP_IMPLAUSIBLE`) until
    /// its reading agrees again for a while.
    pub distrusted: u32,
}

impl SupervisorState {
    /// All NaN, nothing suspect: the shape of a sample.
    pub const fn empty() -> Self {
        Self {
            seq: 0,
            stamp_ns: 0,
            sensor_seq: 0,
            residual_c: [f32::NAN; SMA_COUNT],
            envelope_lo_c: [f32::NAN; SMA_COUNT],
            envelope_hi_c: [f32::NAN; SMA_COUNT],
            bound_temp_c: [f32::NAN; SMA_COUNT],
            u_max: [f32::NAN; SMA_COUNT],
            suspect: 0,
            distrusted: 0,
        }
    }
}

/// The type names of the four samples, as iceoryx2 sees them. Kept beside the
/// attributes above; a test checks that they agree.
pub mod type_names {
    pub const SENSOR_SAMPLE: &str = "horton.SensorSample.v1";
    pub const SETPOINT: &str = "horton.Setpoint.v1";
    pub const POSE_COMMAND: &str = "horton.PoseCommand.v1";
    pub const SAFE_COMMAND: &str = "horton.SafeCommand.v1";
    pub const DRIVER_STATS: &str = "horton.DriverStats.v1";
    pub const ARM_STATE: &str = "horton.ArmState.v1";
    pub const SUPERVISOR_STATE: &str = "horton.SupervisorState.v1";
}

const _: () = {
    use core::mem::{align_of, size_of};
    assert!(size_of::<SensorSample>() == 96 && align_of::<SensorSample>() == 8);
    assert!(size_of::<Setpoint>() == 40 && align_of::<Setpoint>() == 8);
    assert!(size_of::<PoseCommand>() == 64 && align_of::<PoseCommand>() == 8);
    assert!(size_of::<SafeCommand>() == 152 && align_of::<SafeCommand>() == 8);
    assert!(size_of::<SupervisorState>() == 232 && align_of::<SupervisorState>() == 8);
};

impl SensorSample {
    /// A sample with every reading invalid (NaN) and no valid bits.
    pub const fn invalid() -> Self {
        Self {
            seq: 0,
            stamp_ns: 0,
            mcu_time_us: 0,
            temperature_c: [f32::NAN; SMA_COUNT],
            angle_deg: [f32::NAN; LIMB_COUNT],
            valid: 0,
            mcu_seq: 0,
            _pad: 0,
        }
    }
    pub fn temperature_valid(&self, wire: usize) -> bool {
        self.valid & temp_valid_bit(wire) != 0
    }
    pub fn angle_valid(&self, limb: usize) -> bool {
        self.valid & angle_valid_bit(limb) != 0
    }
}

impl Default for Setpoint {
    fn default() -> Self {
        Self {
            seq: 0,
            stamp_ns: 0,
            angle_deg: [0.0; LIMB_COUNT],
            _pad: 0,
        }
    }
}

impl PoseCommand {
    pub const fn zero() -> Self {
        Self {
            seq: 0,
            stamp_ns: 0,
            sensor_seq: 0,
            duty: [0.0; SMA_COUNT],
        }
    }
}

/// Byte offsets of every field, for the cross-language layout test.
pub mod layout {
    use super::*;
    use core::mem::{offset_of, size_of};

    /// One type's layout: its type name, its size, and each field with its offset.
    pub type TypeLayout = (&'static str, usize, Vec<(&'static str, usize)>);

    /// The layout of each of the four samples and `SupervisorState`.
    pub fn describe() -> Vec<TypeLayout> {
        vec![
            (
                type_names::SENSOR_SAMPLE,
                size_of::<SensorSample>(),
                vec![
                    ("seq", offset_of!(SensorSample, seq)),
                    ("stamp_ns", offset_of!(SensorSample, stamp_ns)),
                    ("mcu_time_us", offset_of!(SensorSample, mcu_time_us)),
                    ("temperature_c", offset_of!(SensorSample, temperature_c)),
                    ("angle_deg", offset_of!(SensorSample, angle_deg)),
                    ("valid", offset_of!(SensorSample, valid)),
                    ("mcu_seq", offset_of!(SensorSample, mcu_seq)),
                    ("_pad", offset_of!(SensorSample, _pad)),
                ],
            ),
            (
                type_names::SETPOINT,
                size_of::<Setpoint>(),
                vec![
                    ("seq", offset_of!(Setpoint, seq)),
                    ("stamp_ns", offset_of!(Setpoint, stamp_ns)),
                    ("angle_deg", offset_of!(Setpoint, angle_deg)),
                    ("_pad", offset_of!(Setpoint, _pad)),
                ],
            ),
            (
                type_names::POSE_COMMAND,
                size_of::<PoseCommand>(),
                vec![
                    ("seq", offset_of!(PoseCommand, seq)),
                    ("stamp_ns", offset_of!(PoseCommand, stamp_ns)),
                    ("sensor_seq", offset_of!(PoseCommand, sensor_seq)),
                    ("duty", offset_of!(PoseCommand, duty)),
                ],
            ),
            (
                type_names::SAFE_COMMAND,
                size_of::<SafeCommand>(),
                vec![
                    ("seq", offset_of!(SafeCommand, seq)),
                    ("stamp_ns", offset_of!(SafeCommand, stamp_ns)),
                    ("sensor_seq", offset_of!(SafeCommand, sensor_seq)),
                    ("duty", offset_of!(SafeCommand, duty)),
                    ("u_max", offset_of!(SafeCommand, u_max)),
                    ("requested", offset_of!(SafeCommand, requested)),
                    ("limited", offset_of!(SafeCommand, limited)),
                    ("faults", offset_of!(SafeCommand, faults)),
                ],
            ),
            (
                type_names::SUPERVISOR_STATE,
                size_of::<SupervisorState>(),
                vec![
                    ("seq", offset_of!(SupervisorState, seq)),
                    ("stamp_ns", offset_of!(SupervisorState, stamp_ns)),
                    ("sensor_seq", offset_of!(SupervisorState, sensor_seq)),
                    ("residual_c", offset_of!(SupervisorState, residual_c)),
                    ("envelope_lo_c", offset_of!(SupervisorState, envelope_lo_c)),
                    ("envelope_hi_c", offset_of!(SupervisorState, envelope_hi_c)),
                    ("bound_temp_c", offset_of!(SupervisorState, bound_temp_c)),
                    ("u_max", offset_of!(SupervisorState, u_max)),
                    ("suspect", offset_of!(SupervisorState, suspect)),
                    ("distrusted", offset_of!(SupervisorState, distrusted)),
                ],
            ),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_indices_follow_limb_order() {
        for limb in 0..LIMB_COUNT {
            assert_eq!(SMA_NAMES[plus_wire(limb)], format!("{}+", LIMB_NAMES[limb]));
            assert_eq!(
                SMA_NAMES[minus_wire(limb)],
                format!("{}-", LIMB_NAMES[limb])
            );
        }
    }

    #[test]
    fn invalid_sample_has_no_valid_bits() {
        let s = SensorSample::invalid();
        assert!((0..SMA_COUNT).all(|i| !s.temperature_valid(i)));
        assert!((0..LIMB_COUNT).all(|j| !s.angle_valid(j)));
    }

    #[cfg(feature = "iceoryx2")]
    #[test]
    fn type_name_attributes_match_the_constants() {
        unsafe {
            assert_eq!(SensorSample::type_name(), type_names::SENSOR_SAMPLE);
            assert_eq!(Setpoint::type_name(), type_names::SETPOINT);
            assert_eq!(PoseCommand::type_name(), type_names::POSE_COMMAND);
            assert_eq!(SafeCommand::type_name(), type_names::SAFE_COMMAND);
            assert_eq!(DriverStats::type_name(), type_names::DRIVER_STATS);
            assert_eq!(ArmState::type_name(), type_names::ARM_STATE);
            assert_eq!(SupervisorState::type_name(), type_names::SUPERVISOR_STATE);
        }
    }
}
