//! CSV columns and rows per topic: `recv_ns`, then every field of the sample
//! in declaration order, one column per array element (`duty_0`..`duty_9`).
//! Padding fields are left out. Floats use Rust's shortest round-trip form;
//! NaN is written `NaN`, infinities `inf` and `-inf`.
//!
//! Header and rows come from one field walk, so they cannot disagree.

use crate::record::Sample;
use horton_msgs::{DriverStats, PoseCommand, SensorSample, Setpoint, SupervisorState, Topic};
use std::io::{self, Write};

/// The file a topic is exported to, e.g. `sensor.csv`.
pub fn csv_file_name(topic: Topic) -> String {
    format!("{}.csv", topic.suffix())
}

/// Receives a sample's fields in column order.
trait Fields {
    fn int(&mut self, name: &str, value: u64);
    fn float(&mut self, name: &str, value: f32);
    fn floats(&mut self, name: &str, values: &[f32]) {
        for (i, v) in values.iter().enumerate() {
            self.float(&format!("{name}_{i}"), *v);
        }
    }
}

fn walk(sample: &Sample, f: &mut impl Fields) {
    match sample {
        Sample::Sensor(s) => {
            f.int("seq", s.seq);
            f.int("stamp_ns", s.stamp_ns);
            f.int("mcu_time_us", s.mcu_time_us);
            f.floats("temperature_c", &s.temperature_c);
            f.floats("angle_deg", &s.angle_deg);
            f.int("valid", s.valid.into());
            f.int("mcu_seq", s.mcu_seq.into());
        }
        Sample::Setpoint(s) => {
            f.int("seq", s.seq);
            f.int("stamp_ns", s.stamp_ns);
            f.floats("angle_deg", &s.angle_deg);
        }
        Sample::PoseCmd(s) => {
            f.int("seq", s.seq);
            f.int("stamp_ns", s.stamp_ns);
            f.int("sensor_seq", s.sensor_seq);
            f.floats("duty", &s.duty);
        }
        Sample::SafeCmd(s) => {
            f.int("seq", s.seq);
            f.int("stamp_ns", s.stamp_ns);
            f.int("sensor_seq", s.sensor_seq);
            f.floats("duty", &s.duty);
            f.floats("u_max", &s.u_max);
            f.floats("requested", &s.requested);
            f.int("limited", s.limited.into());
            f.int("faults", s.faults.into());
        }
        Sample::DriverStats(s) => {
            f.int("seq", s.seq);
            f.int("stamp_ns", s.stamp_ns);
            f.int("window_cycles", s.window_cycles);
            f.int("latency_p50_ns", s.latency_p50_ns);
            f.int("latency_p99_ns", s.latency_p99_ns);
            f.int("latency_p999_ns", s.latency_p999_ns);
            f.int("latency_max_ns", s.latency_max_ns);
            f.int("cycles_total", s.cycles_total);
            f.int("missed_total", s.missed_total);
            f.int("frames_ok_total", s.frames_ok_total);
            f.int("bad_crc_total", s.bad_crc_total);
            f.int("malformed_total", s.malformed_total);
            f.int("dropped_bytes_total", s.dropped_bytes_total);
            f.int("keepalive_total", s.keepalive_total);
            f.int("link_up", s.link_up.into());
        }
        Sample::SupervisorState(s) => {
            f.int("seq", s.seq);
            f.int("stamp_ns", s.stamp_ns);
            f.int("sensor_seq", s.sensor_seq);
            f.floats("residual_c", &s.residual_c);
            f.floats("envelope_lo_c", &s.envelope_lo_c);
            f.floats("envelope_hi_c", &s.envelope_hi_c);
            f.floats("bound_temp_c", &s.bound_temp_c);
            f.floats("u_max", &s.u_max);
            f.int("suspect", s.suspect.into());
            f.int("distrusted", s.distrusted.into());
        }
    }
}

/// Some sample of `topic`, only for its shape; None for an unrecorded topic.
fn shape(topic: Topic) -> Option<Sample> {
    Some(match topic {
        Topic::Sensor => Sample::Sensor(SensorSample::invalid()),
        Topic::Setpoint => Sample::Setpoint(Setpoint::default()),
        Topic::PoseCmd => Sample::PoseCmd(PoseCommand::zero()),
        Topic::SafeCmd => Sample::SafeCmd(crate::RecordedSafeCommand {
            seq: 0,
            stamp_ns: 0,
            sensor_seq: 0,
            duty: [0.0; horton_msgs::SMA_COUNT],
            u_max: [0.0; horton_msgs::SMA_COUNT],
            requested: [0.0; horton_msgs::SMA_COUNT],
            limited: 0,
            faults: 0,
        }),
        Topic::DriverStats => Sample::DriverStats(DriverStats::default()),
        Topic::SupervisorState => Sample::SupervisorState(SupervisorState::empty()),
        // Not recorded: the shape of an empty row (recv_ns only).
        Topic::ArmState => return None,
    })
}

struct Names(Vec<String>);
impl Fields for Names {
    fn int(&mut self, name: &str, _: u64) {
        self.0.push(name.to_string());
    }
    fn float(&mut self, name: &str, _: f32) {
        self.0.push(name.to_string());
    }
}

/// The column names of `topic`'s CSV, `recv_ns` first.
pub fn csv_columns(topic: Topic) -> Vec<String> {
    let mut names = Names(vec!["recv_ns".to_string()]);
    if let Some(sample) = shape(topic) {
        walk(&sample, &mut names);
    }
    names.0
}

/// Writes the header line of `topic`'s CSV.
pub fn write_csv_header(out: &mut impl Write, topic: Topic) -> io::Result<()> {
    writeln!(out, "{}", csv_columns(topic).join(","))
}

struct Values<'w, W: Write> {
    out: &'w mut W,
    result: io::Result<()>,
}
impl<W: Write> Fields for Values<'_, W> {
    fn int(&mut self, _: &str, value: u64) {
        if self.result.is_ok() {
            self.result = write!(self.out, ",{value}");
        }
    }
    fn float(&mut self, _: &str, value: f32) {
        if self.result.is_ok() {
            self.result = write!(self.out, ",{value}");
        }
    }
    // Skips building the column names.
    fn floats(&mut self, _: &str, values: &[f32]) {
        for v in values {
            self.float("", *v);
        }
    }
}

/// Writes one data line: `recv_ns`, then the sample's fields.
pub fn write_csv_row(out: &mut impl Write, recv_ns: u64, sample: &Sample) -> io::Result<()> {
    write!(out, "{recv_ns}")?;
    let mut values = Values {
        out: &mut *out,
        result: Ok(()),
    };
    walk(sample, &mut values);
    values.result?;
    writeln!(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::TOPICS;

    #[test]
    fn rows_have_as_many_fields_as_the_header() {
        for topic in TOPICS {
            let mut row = Vec::new();
            write_csv_row(&mut row, 1, &shape(topic).unwrap()).unwrap();
            let row = String::from_utf8(row).unwrap();
            assert_eq!(
                row.trim_end().split(',').count(),
                csv_columns(topic).len(),
                "{topic:?}"
            );
        }
    }

    #[test]
    fn nan_and_infinities_are_spelled_out() {
        let mut s = SensorSample::invalid();
        s.temperature_c[1] = f32::INFINITY;
        s.temperature_c[2] = 21.5;
        let mut row = Vec::new();
        write_csv_row(&mut row, 7, &Sample::Sensor(s)).unwrap();
        let row = String::from_utf8(row).unwrap();
        let cells: Vec<&str> = row.trim_end().split(',').collect();
        let col = |name: &str| {
            csv_columns(Topic::Sensor)
                .iter()
                .position(|c| c == name)
                .unwrap()
        };
        assert_eq!(cells[col("recv_ns")], "7");
        assert_eq!(cells[col("temperature_c_0")], "NaN");
        assert_eq!(cells[col("temperature_c_1")], "inf");
        assert_eq!(cells[col("temperature_c_2")], "21.5");
    }
}
