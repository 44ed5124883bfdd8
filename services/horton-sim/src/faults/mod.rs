//! Faults the simulator injects on purpose (config `sim.faults`), all seeded
//! from `sim.seed` so that a run can be repeated.

pub mod delay;
pub mod line;
pub mod sensor;

use horton_config::{Config, SensorFaultKind};
use horton_msgs::SMA_NAMES;

pub use delay::CommandDelay;
pub use line::{LineFaultCounts, LineFaults};
pub use sensor::{SensorFault, SensorFaultEffect, SensorFaults, out_of_range_value_c};

/// Random streams under the one seed, one per purpose, so that enabling one
/// fault does not change the sequence of another.
pub const STREAM_TX: u64 = 1;
pub const STREAM_RX: u64 = 2;
pub const STREAM_DELAY: u64 = 3;
/// The USB latency of each direction (see `crate::serial`).
pub const STREAM_TX_LATENCY: u64 = 4;
pub const STREAM_RX_LATENCY: u64 = 5;

/// The scripted sensor faults of a config (names checked by its validation).
pub fn sensor_faults(config: &Config) -> Vec<SensorFault> {
    config
        .sim
        .faults
        .sensor
        .iter()
        .filter_map(|f| {
            let effect = match f.kind {
                SensorFaultKind::Nan => SensorFaultEffect::Nan,
                SensorFaultKind::OutOfRange => SensorFaultEffect::OutOfRange,
                SensorFaultKind::Frozen => SensorFaultEffect::Frozen {
                    flicker_c: f.flicker_c.unwrap_or(0.0),
                },
                SensorFaultKind::Detached => SensorFaultEffect::Detached,
                SensorFaultKind::Offset => SensorFaultEffect::Offset {
                    offset_c: f.offset_c.unwrap_or(0.0),
                },
            };
            Some(SensorFault {
                wire: Config::wire_index(&f.wire)?,
                start_s: f.start_s,
                end_s: f.end_s,
                effect,
            })
        })
        .collect()
}

/// One line per fault the config asks for, for the start-up message; empty
/// when there are none.
pub fn describe(config: &Config) -> Vec<String> {
    let f = &config.sim.faults;
    let mut out = Vec::new();
    if f.bit_flip_rate > 0.0 {
        out.push(format!(
            "bit flips: probability {} per byte, both directions",
            f.bit_flip_rate
        ));
    }
    if f.garbage_rate > 0.0 {
        out.push(format!(
            "garbage: 1-{} random bytes before a frame with probability {}, both directions",
            line::GARBAGE_MAX_BYTES,
            f.garbage_rate
        ));
    }
    if f.command_delay_max_s > 0.0 {
        out.push(format!(
            "command frames applied after a uniform random delay in [0, {} s], in order",
            f.command_delay_max_s
        ));
    }
    let oor = out_of_range_value_c(config.supervisor.temp_min_c, config.supervisor.temp_max_c);
    for s in sensor_faults(config) {
        let what = match s.effect {
            SensorFaultEffect::Nan => "reads NaN (invalid)".to_string(),
            SensorFaultEffect::OutOfRange => format!("reads {oor} C (out of range)"),
            SensorFaultEffect::Frozen { flicker_c } if flicker_c != 0.0 => {
                format!("reading frozen, flickering by {flicker_c} C every sample")
            }
            SensorFaultEffect::Frozen { .. } => "reading frozen".to_string(),
            SensorFaultEffect::Detached => "detached (reads the true ambient)".to_string(),
            SensorFaultEffect::Offset { offset_c } => format!("reads {offset_c:+} C off"),
        };
        out.push(format!(
            "thermocouple {} {what} for {} s <= t < {} s",
            SMA_NAMES[s.wire], s.start_s, s.end_s
        ));
    }
    if !out.is_empty() {
        out.push(format!("seed {}", config.sim.seed));
    }
    out
}
