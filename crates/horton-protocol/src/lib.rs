#![doc = include_str!("../PROTOCOL.md")]
//!
//! # This crate
//!
//! Pure: no I/O, no clocks. The driver and the simulator own the port.
//!
//! - frames: [`Hello`], [`SensorFrame`] ([`RobotFrame`], robot -> host);
//!   [`CommandFrame`] ([`HostFrame`], host -> robot);
//! - encoding: [`WireFrame::to_wire`] / [`WireFrame::write_wire`];
//! - decoding: [`Decoder`] (streaming, either direction) and [`decode_frame`];
//! - fixed point: [`duty_to_counts`], [`counts_to_duty`], [`temp_c_to_fixed`],
//!   [`alpha_deg_to_fixed`], [`fixed_to_f32`];
//! - link budget: [`SENSOR_FRAME_MAX_WIRE_BYTES`], [`min_period_s`], ...;
//! - [`McuClock`]: the robot's wrapping `micros()` made monotonic;
//! - [`cobs`] and [`crc32`]: the two framing primitives, for tools.

mod checksum;
mod clock;
pub mod cobs;
mod codec;
mod decoder;
mod fixed_point;
mod frames;
mod link;
pub mod onboard;
mod wire;

pub use checksum::{CRC_BYTES, crc32};
pub use clock::McuClock;
pub use decoder::{Decoder, DecoderStats};
pub use fixed_point::{
    CENTI_PER_UNIT, DUTY_FULL_SCALE, FIXED_INVALID, alpha_deg_to_fixed, counts_to_duty,
    duty_to_counts, fixed_to_f32, temp_c_to_fixed,
};
pub use frames::{
    COMMAND_PAYLOAD_BYTES, CommandFrame, HELLO_PAYLOAD_BYTES, HELLO_REQUEST_PAYLOAD_BYTES, Hello,
    HostFrame, MODEL_PAYLOAD_BYTES, PROTOCOL_VERSION, PROTOCOL_VERSION_1, RobotFrame,
    SENSOR_MODEL_HELD_BIT, SENSOR_PAYLOAD_BYTES, SENSOR_VALID_MASK, SensorFrame, frame_type,
    limb_alpha_valid_bit, wire_temp_valid_bit,
};
pub use link::{
    COMMAND_FRAME_MAX_WIRE_BYTES, HELLO_FRAME_MAX_WIRE_BYTES, HELLO_REQUEST_FRAME_MAX_WIRE_BYTES,
    MODEL_FRAME_MAX_WIRE_BYTES, SENSOR_FRAME_MAX_WIRE_BYTES, UART_BITS_PER_BYTE, bytes_per_period,
    bytes_per_s, command_frame_wire_s, min_period_s, round_trip_wire_s, sensor_frame_wire_s,
};
pub use onboard::{ModelFrame, WireBound};
pub use wire::{
    DELIMITER, FrameError, HEADER_BYTES, WireFrame, decode_frame, decode_frame_versioned,
    decode_frame_with, wire_bytes, write_wire_with_version,
};
