//! Frame sizes on the wire and the loop periods they allow.

use crate::frames::{
    COMMAND_PAYLOAD_BYTES, HELLO_PAYLOAD_BYTES, HELLO_REQUEST_PAYLOAD_BYTES, MODEL_PAYLOAD_BYTES,
    SENSOR_PAYLOAD_BYTES,
};
use crate::wire::wire_bytes;

/// Wire bytes of each frame, COBS and delimiter included. All frames are
/// shorter than 254 bytes, so COBS adds exactly one byte: these are exact,
/// not only worst cases.
pub const HELLO_FRAME_MAX_WIRE_BYTES: usize = wire_bytes(HELLO_PAYLOAD_BYTES);
pub const SENSOR_FRAME_MAX_WIRE_BYTES: usize = wire_bytes(SENSOR_PAYLOAD_BYTES);
pub const HELLO_REQUEST_FRAME_MAX_WIRE_BYTES: usize = wire_bytes(HELLO_REQUEST_PAYLOAD_BYTES);
pub const COMMAND_FRAME_MAX_WIRE_BYTES: usize = wire_bytes(COMMAND_PAYLOAD_BYTES);
/// Version 2's model frame, sent once per connection.
pub const MODEL_FRAME_MAX_WIRE_BYTES: usize = wire_bytes(MODEL_PAYLOAD_BYTES);

/// UART bits per byte at 8N1: start, 8 data, stop.
pub const UART_BITS_PER_BYTE: u32 = 10;

/// Bytes per second each direction carries at `baud` (8N1).
pub fn bytes_per_s(baud: u32) -> f64 {
    baud as f64 / UART_BITS_PER_BYTE as f64
}

/// Time a sensor frame takes on the wire.
pub fn sensor_frame_wire_s(baud: u32) -> f64 {
    SENSOR_FRAME_MAX_WIRE_BYTES as f64 / bytes_per_s(baud)
}

/// Time a command frame takes on the wire.
pub fn command_frame_wire_s(baud: u32) -> f64 {
    COMMAND_FRAME_MAX_WIRE_BYTES as f64 / bytes_per_s(baud)
}

/// The shortest loop period `baud` sustains: one sensor frame up and one
/// command frame down per period. The link is full duplex, so the larger
/// frame (the sensor frame) sets it.
pub fn min_period_s(baud: u32) -> f64 {
    sensor_frame_wire_s(baud).max(command_frame_wire_s(baud))
}

/// Wire time from the robot starting a sensor frame to it holding the whole
/// command that answers it (host compute not included). This adds to the age
/// of the temperatures a command was bounded by; a loop that wants each
/// answer applied before the next sample needs a period above it plus the
/// host's compute time.
pub fn round_trip_wire_s(baud: u32) -> f64 {
    sensor_frame_wire_s(baud) + command_frame_wire_s(baud)
}

/// Bytes a direction can carry in one period of `period_s` at `baud`.
pub fn bytes_per_period(baud: u32, period_s: f64) -> f64 {
    bytes_per_s(baud) * period_s
}
