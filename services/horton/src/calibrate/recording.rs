//! Each calibrated wire's series from the run's recording (`horton.hlog`):
//! its readings on the robot's clock and the duty the supervisor applied in
//! answer to each sample (as it travels to the robot: counts of 1e-4
//! rounded down, crates/horton-protocol/src/fixed_point.rs), within the
//! span the excitation spent on that wire.

use horton_calib::WireSeries;
use horton_log::{Entry, LogReader, Record, Sample};
use horton_msgs::SMA_COUNT;
use horton_protocol::{counts_to_duty, duty_to_counts};
use std::collections::HashMap;
use std::path::Path;

/// One wire's span, in the sensor stamps' clock (ns).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Span {
    pub wire: usize,
    pub start_ns: u64,
    pub end_ns: u64,
}

/// Reads the spans file the excitation wrote (`wire start_ns end_ns` lines).
pub fn read_spans(path: &Path) -> Result<Vec<Span>, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    text.lines()
        .enumerate()
        .map(|(i, line)| {
            let f: Vec<u64> = line
                .split_whitespace()
                .map(|x| {
                    x.parse()
                        .map_err(|_| format!("{}: line {}: {line:?}", path.display(), i + 1))
                })
                .collect::<Result<_, _>>()?;
            match f[..] {
                [wire, start_ns, end_ns] if (wire as usize) < SMA_COUNT => Ok(Span {
                    wire: wire as usize,
                    start_ns,
                    end_ns,
                }),
                _ => Err(format!("{}: line {}: {line:?}", path.display(), i + 1)),
            }
        })
        .collect()
}

struct Row {
    stamp_ns: u64,
    t_s: f64,
    temps: [f64; SMA_COUNT],
    /// Bit i: the supervisor distrusted wire i's thermocouple when it gated
    /// this sample (its duty was zero whatever the excitation asked).
    distrusted: u32,
}

/// One span's wire, its series, and on how many of its samples the
/// supervisor distrusted that wire's thermocouple (`FAULT_TEMP_IMPLAUSIBLE`).
pub struct WireRecording {
    pub wire: usize,
    pub series: WireSeries,
    pub distrusted_samples: usize,
}

/// The series of each span's wire, from the log at `path`.
pub fn series(path: &Path, spans: &[Span]) -> Result<Vec<WireRecording>, String> {
    let file =
        std::fs::File::open(path).map_err(|e| format!("cannot open {}: {e}", path.display()))?;
    let mut reader = LogReader::new(std::io::BufReader::new(file))
        .map_err(|e| format!("{}: {e}", path.display()))?;
    // Sensor samples in order; a driver restart starts its seq again, so
    // the answer to a sample is looked up within the current epoch.
    let mut rows: Vec<Row> = Vec::new();
    let mut duty: Vec<[f64; SMA_COUNT]> = Vec::new();
    let mut index_of: HashMap<u64, usize> = HashMap::new();
    // The logger drains its topics one after another, so an answer can come
    // before its sample in the log (a sample that arrived between the
    // drains): such answers wait here for their sample.
    let mut early_duty: HashMap<u64, [f64; SMA_COUNT]> = HashMap::new();
    let mut early_distrusted: HashMap<u64, u32> = HashMap::new();
    let mut last_seq: Option<u64> = None;
    while let Some(entry) = reader
        .next_entry()
        .map_err(|e| format!("{}: {e}", path.display()))?
    {
        let Entry::Record {
            record: Record::Sample { sample, .. },
            ..
        } = entry
        else {
            continue;
        };
        match sample {
            Sample::Sensor(s) => {
                if last_seq.is_some_and(|l| s.seq <= l) {
                    index_of.clear();
                    early_duty.clear();
                    early_distrusted.clear();
                }
                last_seq = Some(s.seq);
                index_of.insert(s.seq, rows.len());
                rows.push(Row {
                    stamp_ns: s.stamp_ns,
                    t_s: s.mcu_time_us as f64 * 1e-6,
                    temps: std::array::from_fn(|w| {
                        if s.temperature_valid(w) {
                            f64::from(s.temperature_c[w])
                        } else {
                            f64::NAN
                        }
                    }),
                    distrusted: early_distrusted.remove(&s.seq).unwrap_or(0),
                });
                duty.push(early_duty.remove(&s.seq).unwrap_or([f64::NAN; SMA_COUNT]));
            }
            Sample::SafeCmd(c) => {
                let applied = c.duty.map(|u| f64::from(counts_to_duty(duty_to_counts(u))));
                match index_of.get(&c.sensor_seq) {
                    Some(&i) => duty[i] = applied,
                    None => {
                        early_duty.insert(c.sensor_seq, applied);
                    }
                }
            }
            Sample::SupervisorState(st) => match index_of.get(&st.sensor_seq) {
                Some(&i) => rows[i].distrusted = st.distrusted,
                None => {
                    early_distrusted.insert(st.sensor_seq, st.distrusted);
                }
            },
            _ => {}
        }
    }
    Ok(spans
        .iter()
        .map(|span| {
            let mut series = WireSeries::default();
            let mut distrusted_samples = 0;
            for (row, d) in rows.iter().zip(&duty) {
                if (span.start_ns..=span.end_ns).contains(&row.stamp_ns) {
                    series.push(row.t_s, row.temps[span.wire], d[span.wire]);
                    distrusted_samples += usize::from(row.distrusted & (1 << span.wire) != 0);
                }
            }
            WireRecording {
                wire: span.wire,
                series,
                distrusted_samples,
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use horton_log::{LogWriter, RecordedSafeCommand, Session};
    use horton_msgs::{LIMB_COUNT, SensorSample};

    fn sensor(seq: u64) -> Sample {
        Sample::Sensor(SensorSample {
            seq,
            stamp_ns: 1_000 + seq * 10,
            mcu_time_us: seq * 10_000,
            temperature_c: [30.0 + seq as f32; SMA_COUNT],
            angle_deg: [0.0; LIMB_COUNT],
            valid: u32::MAX,
            mcu_seq: seq as u32,
            _pad: 0,
        })
    }
    fn answer(sensor_seq: u64, duty: f32) -> Sample {
        Sample::SafeCmd(RecordedSafeCommand {
            seq: sensor_seq,
            stamp_ns: 1_000 + sensor_seq * 10 + 5,
            sensor_seq,
            duty: [duty; SMA_COUNT],
            u_max: [1.0; SMA_COUNT],
            requested: [duty; SMA_COUNT],
            limited: 0,
            faults: 0,
        })
    }

    #[test]
    fn an_answer_logged_before_its_sample_still_counts() {
        let session = Session {
            start_mono_ns: 0,
            start_unix_ns: 0,
            pid: 1,
            namespace: "t".into(),
            writer: "test".into(),
            config_toml: String::new(),
        };
        let mut log = LogWriter::create(Vec::new(), &session).unwrap();
        // In order, then an answer drained before its sample, then in order.
        for (i, sample) in [
            sensor(0),
            answer(0, 0.25),
            answer(1, 0.5),
            sensor(1),
            sensor(2),
            answer(2, 0.75),
        ]
        .into_iter()
        .enumerate()
        {
            log.write_sample(i as u64, sample).unwrap();
        }
        let path =
            std::env::temp_dir().join(format!("horton-recording-{}.hlog", std::process::id()));
        std::fs::write(&path, log.into_inner()).unwrap();
        let spans = [Span {
            wire: 3,
            start_ns: 0,
            end_ns: u64::MAX,
        }];
        let got = series(&path, &spans).unwrap();
        let _ = std::fs::remove_file(&path);
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].series.reading_c, vec![30.0, 31.0, 32.0]);
        assert_eq!(got[0].series.duty, vec![0.25, 0.5, 0.75]);
    }
}
