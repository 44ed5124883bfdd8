//! The four frames and their fields, as the program sees them. Their byte
//! layout is in `codec.rs` and PROTOCOL.md; their framing in `wire.rs`.

use horton_msgs::{LIMB_COUNT, SMA_COUNT, angle_valid_bit, temp_valid_bit};

use crate::fixed_point::{
    FIXED_INVALID, alpha_deg_to_fixed, counts_to_duty, duty_to_counts, fixed_to_f32,
    temp_c_to_fixed,
};

/// The version byte every frame starts with. A layout change bumps it.
/// Version 2 adds the model frame (the robot's own bound) to version 1.
pub const PROTOCOL_VERSION: u8 = 2;
/// The first version: no model frame, the robot caps nothing itself.
pub const PROTOCOL_VERSION_1: u8 = 1;

/// Frame type codes (byte 1 of every frame). The high bit is the direction:
/// clear for robot -> host, set for host -> robot.
pub mod frame_type {
    /// Robot -> host: [`Hello`](crate::Hello).
    pub const HELLO: u8 = 0x01;
    /// Robot -> host: [`SensorFrame`](crate::SensorFrame).
    pub const SENSOR: u8 = 0x02;
    /// Host -> robot: ask for a hello (empty payload).
    pub const HELLO_REQUEST: u8 = 0x81;
    /// Host -> robot: [`CommandFrame`](crate::CommandFrame).
    pub const COMMAND: u8 = 0x82;
    /// Host -> robot, version 2: [`ModelFrame`](crate::ModelFrame).
    pub const MODEL: u8 = 0x83;
}

/// Payload bytes of each frame kind (fixed; see PROTOCOL.md).
pub const HELLO_PAYLOAD_BYTES: usize = 1 + 1 + 1 + 2 + 2;
pub const SENSOR_PAYLOAD_BYTES: usize = 4 + 4 + 2 * SMA_COUNT + 2 * LIMB_COUNT + 2;
pub const HELLO_REQUEST_PAYLOAD_BYTES: usize = 0;
pub const COMMAND_PAYLOAD_BYTES: usize = 4 + 2 * SMA_COUNT;
pub const MODEL_PAYLOAD_BYTES: usize = 2 + 4 * crate::onboard::WIRE_BOUND_FLOATS * SMA_COUNT;

/// `SensorFrame::valid` bit 15 in version 2: the robot holds a valid model
/// frame (its own bound is armed). Clear: it holds every output at zero.
pub const SENSOR_MODEL_HELD_BIT: u16 = 1 << 15;

/// Robot -> host, sent when the robot boots and in answer to a hello request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Hello {
    pub protocol_version: u8,
    pub sma_count: u8,
    pub limb_count: u8,
    /// The robot zeroes every output when no valid command came for this long.
    pub hold_ms: u16,
    /// The robot sends a sensor frame every `period_ms`.
    pub period_ms: u16,
}

impl Hello {
    /// A hello for this protocol version and this robot's counts.
    pub const fn new(hold_ms: u16, period_ms: u16) -> Self {
        Self {
            protocol_version: PROTOCOL_VERSION,
            sma_count: SMA_COUNT as u8,
            limb_count: LIMB_COUNT as u8,
            hold_ms,
            period_ms,
        }
    }
}

/// `SensorFrame::valid` bit for the temperature of `wire` (bits 0..=9).
pub const fn wire_temp_valid_bit(wire: usize) -> u16 {
    1 << wire
}
/// `SensorFrame::valid` bit for the tip angle of `limb` (bits 10..=14).
pub const fn limb_alpha_valid_bit(limb: usize) -> u16 {
    1 << (SMA_COUNT + limb)
}
/// Every bit that means something in `SensorFrame::valid`; bit 15 is
/// reserved and sent as 0.
pub const SENSOR_VALID_MASK: u16 = (1 << (SMA_COUNT + LIMB_COUNT)) - 1;

/// Robot -> host, one every `period_ms`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SensorFrame {
    /// Counts frames since the robot booted; wraps.
    pub seq: u32,
    /// The robot's `micros()` when it sampled; wraps every ~71.6 min (see
    /// [`McuClock`](crate::McuClock)).
    pub mcu_time_us: u32,
    /// Centi-degrees C in wire order; `FIXED_INVALID` where unreadable.
    pub temperature_centi_c: [i16; SMA_COUNT],
    /// Bend-sensor tip angle alpha in centi-degrees, limb order.
    pub alpha_centi_deg: [i16; LIMB_COUNT],
    /// Bit i: temperature i valid; bit 10+j: alpha j valid.
    pub valid: u16,
}

impl SensorFrame {
    /// A frame from readings in C and degrees; a reading is marked valid when
    /// it is representable (not NaN; for angles, also finite and in range).
    pub fn from_readings(
        seq: u32,
        mcu_time_us: u32,
        temperature_c: &[f32; SMA_COUNT],
        alpha_deg: &[f32; LIMB_COUNT],
    ) -> Self {
        let temperature_centi_c = temperature_c.map(temp_c_to_fixed);
        let alpha_centi_deg = alpha_deg.map(alpha_deg_to_fixed);
        let mut valid = 0;
        for (i, &t) in temperature_centi_c.iter().enumerate() {
            if t != FIXED_INVALID {
                valid |= wire_temp_valid_bit(i);
            }
        }
        for (j, &a) in alpha_centi_deg.iter().enumerate() {
            if a != FIXED_INVALID {
                valid |= limb_alpha_valid_bit(j);
            }
        }
        Self {
            seq,
            mcu_time_us,
            temperature_centi_c,
            alpha_centi_deg,
            valid,
        }
    }

    /// Whether temperature `wire` is usable: its bit set and not the marker.
    pub fn temp_valid(&self, wire: usize) -> bool {
        self.valid & wire_temp_valid_bit(wire) != 0
            && self.temperature_centi_c[wire] != FIXED_INVALID
    }
    /// Whether the angle of `limb` is usable: its bit set and not the marker.
    pub fn alpha_valid(&self, limb: usize) -> bool {
        self.valid & limb_alpha_valid_bit(limb) != 0 && self.alpha_centi_deg[limb] != FIXED_INVALID
    }

    /// Temperatures in C, NaN where not [`temp_valid`](Self::temp_valid).
    pub fn temperature_c(&self) -> [f32; SMA_COUNT] {
        std::array::from_fn(|i| {
            if self.temp_valid(i) {
                fixed_to_f32(self.temperature_centi_c[i])
            } else {
                f32::NAN
            }
        })
    }
    /// Tip angles alpha in degrees, NaN where not [`alpha_valid`](Self::alpha_valid).
    pub fn alpha_deg(&self) -> [f32; LIMB_COUNT] {
        std::array::from_fn(|j| {
            if self.alpha_valid(j) {
                fixed_to_f32(self.alpha_centi_deg[j])
            } else {
                f32::NAN
            }
        })
    }

    /// The validity in `horton_msgs::SensorSample::valid`'s layout (angles at
    /// bit 16+j there, 10+j here).
    pub fn sample_valid_bits(&self) -> u32 {
        let temps = (0..SMA_COUNT).filter(|&i| self.temp_valid(i));
        let alphas = (0..LIMB_COUNT).filter(|&j| self.alpha_valid(j));
        temps.map(temp_valid_bit).sum::<u32>() | alphas.map(angle_valid_bit).sum::<u32>()
    }
}

/// Host -> robot: the duties to apply until the next command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CommandFrame {
    /// The host's own counter; the robot does not interpret it.
    pub seq: u32,
    /// Duty per wire in counts of `DUTY_FULL_SCALE`, each `<= DUTY_FULL_SCALE`
    /// (the decoders on both sides refuse a frame with a larger count).
    pub duty_counts: [u16; SMA_COUNT],
}

impl CommandFrame {
    /// Duties in [0, 1], each rounded down to counts (see [`duty_to_counts`]).
    pub fn from_duty(seq: u32, duty: &[f32; SMA_COUNT]) -> Self {
        Self {
            seq,
            duty_counts: duty.map(duty_to_counts),
        }
    }
    /// Every wire off: the keep-alive frame.
    pub const fn zero(seq: u32) -> Self {
        Self {
            seq,
            duty_counts: [0; SMA_COUNT],
        }
    }
    /// The duties the robot applies (at most what `from_duty` was given).
    pub fn duty(&self) -> [f32; SMA_COUNT] {
        self.duty_counts.map(counts_to_duty)
    }
}

/// What the robot sends; decoded on the host by `Decoder<RobotFrame>`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotFrame {
    Hello(Hello),
    Sensor(SensorFrame),
}

/// What the host sends; decoded on the robot side by `Decoder<HostFrame>`.
#[derive(Debug, Clone, PartialEq)]
pub enum HostFrame {
    HelloRequest,
    Command(CommandFrame),
    /// Version 2 only: the robot's own bound (boxed: 20x a command's size).
    Model(Box<crate::onboard::ModelFrame>),
}

#[cfg(test)]
mod tests {
    use super::*;
    use horton_msgs::{VALID_ALL_ANGLES, VALID_ALL_TEMPS};

    #[test]
    fn valid_bits_are_distinct_and_leave_bit_15() {
        let all: u16 = (0..SMA_COUNT).map(wire_temp_valid_bit).sum::<u16>()
            | (0..LIMB_COUNT).map(limb_alpha_valid_bit).sum::<u16>();
        assert_eq!(all, SENSOR_VALID_MASK);
        assert_eq!(all.count_ones() as usize, SMA_COUNT + LIMB_COUNT);
        assert_eq!(all & 0x8000, 0);
        assert_eq!(limb_alpha_valid_bit(0), 1 << 10);
    }

    #[test]
    fn readings_set_valid_bits_and_map_to_the_sample_layout() {
        let mut t = [30.0f32; SMA_COUNT];
        t[3] = f32::NAN;
        let mut a = [10.0f32; LIMB_COUNT];
        a[1] = f32::INFINITY;
        let f = SensorFrame::from_readings(7, 123, &t, &a);
        assert_eq!(
            f.valid,
            SENSOR_VALID_MASK & !wire_temp_valid_bit(3) & !limb_alpha_valid_bit(1)
        );
        assert_eq!(
            f.sample_valid_bits(),
            (VALID_ALL_TEMPS | VALID_ALL_ANGLES) & !temp_valid_bit(3) & !angle_valid_bit(1)
        );
        let tc = f.temperature_c();
        assert!(tc[3].is_nan());
        assert_eq!(tc[0], 30.0);
        assert!(f.alpha_deg()[1].is_nan());
        assert_eq!(f.alpha_deg()[4], 10.0);
    }

    #[test]
    fn a_clear_bit_or_the_marker_alone_makes_a_reading_invalid() {
        let mut f = SensorFrame::from_readings(0, 0, &[20.0; SMA_COUNT], &[5.0; LIMB_COUNT]);
        f.valid &= !wire_temp_valid_bit(2); // value fine, bit clear
        f.alpha_centi_deg[4] = FIXED_INVALID; // bit set, value the marker
        assert!(!f.temp_valid(2) && f.temperature_c()[2].is_nan());
        assert!(!f.alpha_valid(4) && f.alpha_deg()[4].is_nan());
        assert!(f.temp_valid(1) && f.alpha_valid(3));
        assert_eq!(f.sample_valid_bits() & temp_valid_bit(2), 0);
        assert_eq!(f.sample_valid_bits() & angle_valid_bit(4), 0);
    }

    #[test]
    fn command_duty_never_exceeds_the_request() {
        let duty = [0.0, 0.1, 0.25, 0.3, 0.333, 0.5, 0.7, 0.99999, 1.0, 2.0];
        let c = CommandFrame::from_duty(1, &duty);
        for (got, want) in c.duty().iter().zip(duty) {
            assert!(*got <= want, "{got} > {want}");
        }
        assert_eq!(c.duty_counts[4], 3330);
        assert_eq!(c.duty_counts[9], crate::DUTY_FULL_SCALE);
        assert_eq!(CommandFrame::zero(3).duty(), [0.0; SMA_COUNT]);
    }
}
