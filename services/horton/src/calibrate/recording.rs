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
                    distrusted: 0,
                });
                duty.push([f64::NAN; SMA_COUNT]);
            }
            Sample::SafeCmd(c) => {
                if let Some(&i) = index_of.get(&c.sensor_seq) {
                    duty[i] = c.duty.map(|u| f64::from(counts_to_duty(duty_to_counts(u))));
                }
            }
            Sample::SupervisorState(st) => {
                if let Some(&i) = index_of.get(&st.sensor_seq) {
                    rows[i].distrusted = st.distrusted;
                }
            }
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
