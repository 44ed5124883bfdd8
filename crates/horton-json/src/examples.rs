//! One sample of each topic, for tests here and in the bridges.

use crate::{TOPICS, sample_bytes};
use serde_json::{Value, json};

/// Ten distinct f32 values (exact in f32, so JSON round-trips them), one NaN.
fn wires(base: f32) -> Value {
    let values: Vec<Value> = (0..10)
        .map(|i| {
            if i == 3 {
                Value::Null
            } else {
                json!(base + 0.25 * i as f32)
            }
        })
        .collect();
    Value::Array(values)
}

fn limbs(base: f32) -> Value {
    Value::Array((0..5).map(|j| json!(base - 1.5 * j as f32)).collect())
}

/// (type name, JSON, bytes) of one sample per topic, in [`TOPICS`] order.
pub(crate) fn all() -> Vec<(&'static str, Value, Vec<u8>)> {
    // Above 2^53, so a reader that goes through f64 would show it.
    let stamp_ns: u64 = 9_007_199_254_740_993;
    let values = [
        json!({"seq": 41, "stamp_ns": stamp_ns, "mcu_time_us": 123_456_789u64,
               "temperature_c": wires(24.5), "angle_deg": limbs(3.25),
               "valid": 0x001f_03f7u32, "mcu_seq": 4_000_000_001u32}),
        json!({"seq": 7, "stamp_ns": stamp_ns + 1, "angle_deg": limbs(-10.0)}),
        json!({"seq": 40, "stamp_ns": stamp_ns + 2, "sensor_seq": 41,
               "duty": wires(0.125)}),
        json!({"seq": 39, "stamp_ns": stamp_ns + 3, "sensor_seq": 41,
               "duty": wires(0.0625), "u_max": wires(0.5), "requested": wires(0.125),
               "limited": 0b10_0100_0001u32, "faults": (1u32 << 16) | 0b11}),
        json!({"seq": 3, "stamp_ns": stamp_ns + 4, "window_cycles": 100,
               "latency_p50_ns": 250_000, "latency_p99_ns": 900_000,
               "latency_p999_ns": 1_500_000, "latency_max_ns": 2_000_000,
               "cycles_total": 300, "missed_total": 2, "frames_ok_total": 301,
               "bad_crc_total": 1, "malformed_total": 0, "dropped_bytes_total": 17,
               "keepalive_total": 5, "link_up": 1}),
        json!({"seq": 38, "stamp_ns": stamp_ns + 5, "sensor_seq": 41,
               "residual_c": wires(-0.5), "envelope_lo_c": wires(24.0),
               "envelope_hi_c": wires(26.0), "bound_temp_c": wires(27.0),
               "u_max": wires(0.75), "suspect": 0b100, "distrusted": 0b1000}),
        json!({"seq": 900, "stamp_ns": stamp_ns + 6, "armed": 1, "estop": 0}),
    ];
    TOPICS
        .iter()
        .zip(values)
        .map(|(topic, value)| {
            let bytes = sample_bytes(topic.type_name, &value)
                .unwrap_or_else(|e| panic!("example of {}: {e}", topic.topic));
            (topic.type_name, value, bytes)
        })
        .collect()
}
