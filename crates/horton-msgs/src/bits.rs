//! Bit meanings of `SensorSample::valid`, `SafeCommand::limited` and
//! `SafeCommand::faults`.

use crate::{LIMB_COUNT, SMA_COUNT};

/// `SensorSample::valid` bit for temperature `wire`.
pub const fn temp_valid_bit(wire: usize) -> u32 {
    1 << wire
}
/// `SensorSample::valid` bit for the angle of `limb`.
pub const fn angle_valid_bit(limb: usize) -> u32 {
    1 << (16 + limb)
}
/// Every temperature valid.
pub const VALID_ALL_TEMPS: u32 = (1 << SMA_COUNT) - 1;
/// Every angle valid.
pub const VALID_ALL_ANGLES: u32 = ((1 << LIMB_COUNT) - 1) << 16;

/// `SafeCommand::limited` bit: wire `wire` was cut down to its bound.
pub const fn limited_bit(wire: usize) -> u32 {
    1 << wire
}

// `SafeCommand::faults`. Bits 0..=9 say which wires a temperature fault zeroed;
// bits 16 and up say why. A command with any of the "all wires" bits set is
// all zeros.

/// Bit `wire`: this wire was zeroed because its temperature is not trustworthy
/// (the reason is in `FAULT_TEMP_NAN`, `FAULT_TEMP_OUT_OF_RANGE`,
/// `FAULT_TEMP_FROZEN` or `FAULT_TEMP_IMPLAUSIBLE`).
pub const fn fault_wire_bit(wire: usize) -> u32 {
    1 << wire
}
/// Mask of the per-wire bits.
pub const FAULT_WIRE_MASK: u32 = (1 << SMA_COUNT) - 1;
/// All wires zeroed: no fresh `PoseCommand` answered this sensor sample in time.
pub const FAULT_NO_POSE_CMD: u32 = 1 << 16;
/// All wires zeroed: the sensor sample was older than `sensor_age_max_s`.
pub const FAULT_SENSOR_STALE: u32 = 1 << 17;
/// All wires zeroed: the stack is disarmed.
pub const FAULT_DISARMED: u32 = 1 << 18;
/// All wires zeroed: emergency stop latched (stays until armed again).
pub const FAULT_ESTOP: u32 = 1 << 19;
/// Some request was NaN or infinite and was taken as 0.
pub const FAULT_REQUEST_NON_FINITE: u32 = 1 << 20;
/// Some request was outside [0, 1] and was clamped.
pub const FAULT_REQUEST_OUT_OF_RANGE: u32 = 1 << 21;
/// A temperature reading was NaN or marked invalid by the robot.
pub const FAULT_TEMP_NAN: u32 = 1 << 22;
/// A temperature reading was outside the sensor's range.
pub const FAULT_TEMP_OUT_OF_RANGE: u32 = 1 << 23;
/// A temperature reading stayed frozen while the model said it should move.
pub const FAULT_TEMP_FROZEN: u32 = 1 << 24;

/// A temperature reading stayed outside the envelope of what the wire's
/// model allows (within the declared uncertainty) under the duties issued:
/// a detached, stuck or offset thermocouple. Latched until the reading
/// agrees again for a while (crates/horton-safety/src/envelope.rs).
pub const FAULT_TEMP_IMPLAUSIBLE: u32 = 1 << 25;

/// Bits that mean every wire was zeroed.
pub const FAULT_ALL_ZEROED: u32 =
    FAULT_NO_POSE_CMD | FAULT_SENSOR_STALE | FAULT_DISARMED | FAULT_ESTOP;

/// Names of the fault bits, for logs and tools.
pub fn fault_names(faults: u32) -> Vec<String> {
    let mut names = Vec::new();
    for wire in 0..SMA_COUNT {
        if faults & fault_wire_bit(wire) != 0 {
            names.push(format!("wire {} ({})", wire, crate::SMA_NAMES[wire]));
        }
    }
    for (bit, name) in [
        (FAULT_NO_POSE_CMD, "no_pose_cmd"),
        (FAULT_SENSOR_STALE, "sensor_stale"),
        (FAULT_DISARMED, "disarmed"),
        (FAULT_ESTOP, "estop"),
        (FAULT_REQUEST_NON_FINITE, "request_non_finite"),
        (FAULT_REQUEST_OUT_OF_RANGE, "request_out_of_range"),
        (FAULT_TEMP_NAN, "temp_nan"),
        (FAULT_TEMP_OUT_OF_RANGE, "temp_out_of_range"),
        (FAULT_TEMP_FROZEN, "temp_frozen"),
        (FAULT_TEMP_IMPLAUSIBLE, "temp_implausible"),
    ] {
        if faults & bit != 0 {
            names.push(name.to_string());
        }
    }
    names
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn valid_masks_do_not_overlap() {
        assert_eq!(VALID_ALL_TEMPS & VALID_ALL_ANGLES, 0);
        assert_eq!(VALID_ALL_TEMPS.count_ones() as usize, SMA_COUNT);
        assert_eq!(VALID_ALL_ANGLES.count_ones() as usize, LIMB_COUNT);
    }

    #[test]
    fn fault_kinds_do_not_overlap_wire_bits() {
        assert_eq!(FAULT_ALL_ZEROED & FAULT_WIRE_MASK, 0);
        let kinds = FAULT_REQUEST_NON_FINITE
            | FAULT_REQUEST_OUT_OF_RANGE
            | FAULT_TEMP_NAN
            | FAULT_TEMP_OUT_OF_RANGE
            | FAULT_TEMP_FROZEN
            | FAULT_TEMP_IMPLAUSIBLE;
        assert_eq!(kinds & (FAULT_WIRE_MASK | FAULT_ALL_ZEROED), 0);
        assert_eq!(
            fault_names(fault_wire_bit(4) | FAULT_TEMP_FROZEN),
            vec!["wire 4 (L3+)", "temp_frozen"]
        );
    }
}
