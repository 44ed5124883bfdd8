//! CSV export: one file per topic, the right headers, one row per record.

mod common;

use common::*;
use horton_log::{LogWriter, Sample, TOPICS, csv_columns, export_csv, export_csv_with};
use horton_msgs::Topic;
use std::cell::RefCell;
use std::collections::HashMap;
use std::path::PathBuf;
use std::rc::Rc;

fn out_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("horton-log-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn counts() -> [(Topic, u64); 6] {
    [
        (Topic::Sensor, 7),
        (Topic::Setpoint, 3),
        (Topic::PoseCmd, 5),
        (Topic::SafeCmd, 4),
        (Topic::DriverStats, 0),
        (Topic::SupervisorState, 2),
    ]
}

fn log_with_counts() -> Vec<u8> {
    let mut samples: Vec<Sample> = Vec::new();
    for (topic, n) in counts() {
        for seq in 0..n {
            let [a, b, c, d, e, f] = one_of_each(seq);
            samples.push(match topic {
                Topic::Sensor => a,
                Topic::Setpoint => b,
                Topic::PoseCmd => c,
                Topic::SafeCmd => d,
                Topic::DriverStats => e,
                Topic::SupervisorState => f,
                Topic::ArmState => unreachable!("not a recorded topic"),
            });
        }
    }
    // Interleave topics, as a live log is.
    samples.sort_by_key(|s| s.seq());
    build_log(&samples).0
}

#[test]
fn headers_name_every_field_and_array_element() {
    let sensor = csv_columns(Topic::Sensor);
    let mut expected = vec!["recv_ns", "seq", "stamp_ns", "mcu_time_us"]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
    expected.extend((0..10).map(|i| format!("temperature_c_{i}")));
    expected.extend((0..5).map(|i| format!("angle_deg_{i}")));
    expected.extend(["valid".to_string(), "mcu_seq".to_string()]);
    assert_eq!(sensor, expected);

    let safe = csv_columns(Topic::SafeCmd);
    assert_eq!(&safe[..4], &["recv_ns", "seq", "stamp_ns", "sensor_seq"]);
    for (k, name) in ["duty", "u_max", "requested"].iter().enumerate() {
        for i in 0..10 {
            assert_eq!(safe[4 + 10 * k + i], format!("{name}_{i}"));
        }
    }
    assert_eq!(&safe[34..], &["limited", "faults"]);

    assert_eq!(
        csv_columns(Topic::Setpoint).join(","),
        "recv_ns,seq,stamp_ns,angle_deg_0,angle_deg_1,angle_deg_2,angle_deg_3,angle_deg_4"
    );
    let pose = csv_columns(Topic::PoseCmd);
    assert_eq!(pose.len(), 4 + 10);
    assert_eq!(pose[13], "duty_9");
    let stats = csv_columns(Topic::DriverStats);
    assert_eq!(stats.len(), 1 + 15);
    assert_eq!(stats.last().unwrap(), "link_up");
    assert!(
        TOPICS
            .iter()
            .all(|t| !csv_columns(*t).iter().any(|c| c.contains("pad")))
    );
}

#[test]
fn export_writes_one_file_per_topic_with_a_row_per_record() {
    let bytes = log_with_counts();
    let dir = out_dir("export");
    let summary = export_csv(&bytes[..], &dir).unwrap();
    for (topic, n) in counts() {
        assert_eq!(*summary.rows.get(topic), n, "{topic:?}");
        assert_eq!(summary.log.records(topic), n, "{topic:?}");
        let path = dir.join(format!("{}.csv", topic.suffix()));
        let text = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("{} not written: {e}", path.display()));
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], csv_columns(topic).join(","), "{topic:?} header");
        assert_eq!(lines.len() as u64, n + 1, "{topic:?} rows");
        for line in &lines[1..] {
            assert_eq!(
                line.split(',').count(),
                csv_columns(topic).len(),
                "{topic:?}: {line}"
            );
        }
    }
    assert_eq!(summary.log.sessions.len(), 1);

    // Values land in their columns; NaN is written as NaN.
    let text = std::fs::read_to_string(dir.join("safe_cmd.csv")).unwrap();
    let cols = csv_columns(Topic::SafeCmd);
    let rows: Vec<HashMap<&str, &str>> = text
        .lines()
        .skip(1)
        .map(|l| cols.iter().map(String::as_str).zip(l.split(',')).collect())
        .collect();
    let s = safe(2);
    let row = rows
        .iter()
        .find(|r| r["seq"] == "2")
        .expect("row with seq 2");
    assert_eq!(row["sensor_seq"], s.sensor_seq.to_string());
    assert_eq!(row["requested_3"], "NaN");
    assert_eq!(row["requested_4"], "0.9");
    assert_eq!(row["u_max_1"], s.u_max[1].to_string());
    assert_eq!(row["limited"], s.limited.to_string());
    assert_eq!(row["faults"], (1u32 << 20).to_string());
    let recv: Vec<u64> = rows.iter().map(|r| r["recv_ns"].parse().unwrap()).collect();
    assert!(recv.windows(2).all(|w| w[0] < w[1]), "{recv:?}");
}

/// A writer into a buffer that the test keeps.
struct Shared(Rc<RefCell<Vec<u8>>>);
impl std::io::Write for Shared {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.borrow_mut().extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[test]
fn export_with_writers_in_memory_and_a_torn_tail() {
    let bytes = log_with_counts();
    // The last record (a sensor, seq 6: only sensor has seq 6) loses 3 bytes.
    let cut = bytes.len() - 3;
    let mut files: Vec<(Topic, Rc<RefCell<Vec<u8>>>)> = Vec::new();
    let summary = export_csv_with(&bytes[..cut], |topic| {
        let buf = Rc::new(RefCell::new(Vec::new()));
        files.push((topic, buf.clone()));
        Ok(Shared(buf))
    })
    .unwrap();
    assert_eq!(
        files.iter().map(|f| f.0).collect::<Vec<_>>(),
        TOPICS.to_vec()
    );
    assert_eq!(*summary.rows.get(Topic::Sensor), 6);
    assert_eq!(*summary.rows.get(Topic::SafeCmd), 4);
    assert!(summary.log.truncated_tail.is_some());
    for (topic, buf) in &files {
        let text = String::from_utf8(buf.borrow().clone()).unwrap();
        assert_eq!(
            text.lines().count() as u64,
            summary.rows.get(*topic) + 1,
            "{topic:?}"
        );
    }
}

#[test]
fn an_empty_topic_gets_a_header_only_file() {
    let w = LogWriter::create(Vec::new(), &session(1)).unwrap();
    let bytes = w.into_inner();
    let dir = out_dir("empty");
    let summary = export_csv(&bytes[..], &dir).unwrap();
    for topic in TOPICS {
        assert_eq!(*summary.rows.get(topic), 0);
        let text = std::fs::read_to_string(dir.join(format!("{}.csv", topic.suffix()))).unwrap();
        assert_eq!(text, format!("{}\n", csv_columns(topic).join(",")));
    }
}
