//! `horton log export --mcap OUT.mcap LOG.hlog`: the recording as an MCAP
//! file that Foxglove and any MCAP reader open.
//!
//! One channel per recorded topic (named as the bus topic's last segment,
//! `sensor`, `safe_cmd`, ...), message encoding `json`, schema encoding
//! `jsonschema` with crates/horton-json's schema of the topic's type (so the
//! JSON is the same as the Foxglove and Zenoh bridges'). A message's log time
//! and publish time are the sample's `stamp_ns` (CLOCK_MONOTONIC, as in the
//! log); its sequence is the sample's `seq` (low 32 bits). Each logger
//! session becomes a metadata record `horton.session` (namespace, writer,
//! pid, start times) and the config it ran with a `horton.config` record.

use horton_json::ToJson;
use horton_log::{Entry, LogReader, PerTopic, Record, RecordedSafeCommand, Sample, TOPICS};
use horton_msgs::type_names;
use std::collections::BTreeMap;
use std::io::{Read, Seek, Write};

/// What an export wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct McapSummary {
    /// Messages written per topic.
    pub messages: PerTopic<u64>,
    /// Logger sessions (one metadata record each).
    pub sessions: u64,
    /// Damaged spans and a truncated tail skipped in the log.
    pub skipped: u64,
}

/// The JSON of a recorded sample, as horton-json writes its topic's type.
pub fn sample_json(sample: &Sample) -> serde_json::Value {
    match sample {
        Sample::Sensor(s) => s.to_json(),
        Sample::Setpoint(s) => s.to_json(),
        Sample::PoseCmd(s) => s.to_json(),
        // The log's own type (only the gate builds SafeCommands): through its
        // contract bytes, which it shares with SafeCommand.
        Sample::SafeCmd(s) => horton_json::sample_json(type_names::SAFE_COMMAND, &safe_bytes(s))
            .expect("a RecordedSafeCommand has SafeCommand's size"),
        Sample::DriverStats(s) => s.to_json(),
        Sample::SupervisorState(s) => s.to_json(),
    }
}

/// `horton.SafeCommand.v1`'s `#[repr(C)]` bytes of a recorded command
/// (RecordedSafeCommand has SafeCommand's fields in its order).
fn safe_bytes(s: &RecordedSafeCommand) -> Vec<u8> {
    let mut out = Vec::with_capacity(152);
    for v in [s.seq, s.stamp_ns, s.sensor_seq] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    for array in [&s.duty, &s.u_max, &s.requested] {
        for v in array {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out.extend_from_slice(&s.limited.to_le_bytes());
    out.extend_from_slice(&s.faults.to_le_bytes());
    out
}

fn stamp_ns(sample: &Sample) -> u64 {
    match sample {
        Sample::Sensor(s) => s.stamp_ns,
        Sample::Setpoint(s) => s.stamp_ns,
        Sample::PoseCmd(s) => s.stamp_ns,
        Sample::SafeCmd(s) => s.stamp_ns,
        Sample::DriverStats(s) => s.stamp_ns,
        Sample::SupervisorState(s) => s.stamp_ns,
    }
}

/// Writes the log read from `log` as MCAP to `out`.
pub fn export_mcap<W: Write + Seek>(log: impl Read, out: W) -> Result<McapSummary, String> {
    let reader = LogReader::new(log).map_err(|e| e.to_string())?;
    let options = mcap::WriteOptions::new()
        .compression(None)
        .profile("")
        .library(format!("horton {}", env!("CARGO_PKG_VERSION")));
    let mut writer = options.create(out).map_err(|e| e.to_string())?;
    let mcap_err = |e: mcap::McapError| e.to_string();

    let mut channels = [0u16; horton_log::RECORDED_TOPICS];
    for (slot, topic) in channels.iter_mut().zip(TOPICS) {
        let json = horton_json::TOPICS
            .iter()
            .find(|t| t.topic == topic.suffix())
            .expect("horton-json lists every recorded topic");
        let schema = horton_json::schema(json.type_name).expect("every topic has a schema");
        let schema_id = writer
            .add_schema(json.type_name, "jsonschema", schema.to_string().as_bytes())
            .map_err(mcap_err)?;
        let metadata = BTreeMap::from([("type_name".to_string(), json.type_name.to_string())]);
        *slot = writer
            .add_channel(schema_id, json.topic, "json", &metadata)
            .map_err(mcap_err)?;
    }

    let mut summary = McapSummary {
        messages: PerTopic::default(),
        sessions: 0,
        skipped: 0,
    };
    for entry in reader {
        match entry.map_err(|e| e.to_string())? {
            Entry::Record {
                record: Record::Session(session),
                ..
            } => {
                summary.sessions += 1;
                let index = summary.sessions.to_string();
                let fields = BTreeMap::from([
                    ("session".to_string(), index.clone()),
                    ("namespace".to_string(), session.namespace.clone()),
                    ("writer".to_string(), session.writer.clone()),
                    ("pid".to_string(), session.pid.to_string()),
                    (
                        "start_mono_ns".to_string(),
                        session.start_mono_ns.to_string(),
                    ),
                    (
                        "start_unix_ns".to_string(),
                        session.start_unix_ns.to_string(),
                    ),
                ]);
                writer
                    .write_metadata(&mcap::records::Metadata {
                        name: "horton.session".to_string(),
                        metadata: fields,
                    })
                    .map_err(mcap_err)?;
                writer
                    .write_metadata(&mcap::records::Metadata {
                        name: "horton.config".to_string(),
                        metadata: BTreeMap::from([
                            ("session".to_string(), index),
                            ("config_toml".to_string(), session.config_toml),
                        ]),
                    })
                    .map_err(mcap_err)?;
            }
            Entry::Record {
                record: Record::Sample { sample, .. },
                ..
            } => {
                let topic = sample.topic();
                let index = horton_log::topic_index(topic).expect("a recorded topic");
                let stamp = stamp_ns(&sample);
                let header = mcap::records::MessageHeader {
                    channel_id: channels[index],
                    sequence: sample.seq() as u32,
                    log_time: stamp,
                    publish_time: stamp,
                };
                let data = sample_json(&sample).to_string();
                writer
                    .write_to_known_channel(&header, data.as_bytes())
                    .map_err(mcap_err)?;
                *summary.messages.get_mut(topic) += 1;
            }
            Entry::Damaged { .. } | Entry::TruncatedTail { .. } => summary.skipped += 1,
        }
    }
    writer.finish().map_err(mcap_err)?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use horton_log::{LogWriter, Session};
    use horton_msgs::{SafeCommand, SensorSample};

    fn session() -> Session {
        Session {
            start_mono_ns: 5,
            start_unix_ns: 6,
            pid: 7,
            namespace: "t".into(),
            writer: "test".into(),
            config_toml: "[bus]\nnamespace = \"t\"\n".into(),
        }
    }

    #[test]
    fn recorded_safe_command_bytes_are_the_contract_layout() {
        let cmd = SafeCommand {
            seq: 1,
            stamp_ns: 2,
            sensor_seq: 3,
            duty: [0.25; 10],
            u_max: [0.5; 10],
            requested: [f32::NAN; 10],
            limited: 0b101,
            faults: 1 << 16,
        };
        let recorded = RecordedSafeCommand::from(&cmd);
        assert_eq!(
            safe_bytes(&recorded).len(),
            core::mem::size_of::<SafeCommand>()
        );
        let json = sample_json(&Sample::SafeCmd(recorded));
        assert_eq!(json, cmd.to_json());
    }

    #[test]
    fn every_sample_becomes_one_message_on_its_topic() {
        let mut log = LogWriter::create(Vec::new(), &session()).unwrap();
        for seq in 0..3 {
            let sensor = SensorSample {
                seq,
                stamp_ns: 100 + seq,
                ..SensorSample::invalid()
            };
            log.write_sample(1000 + seq, sensor.into()).unwrap();
        }
        let bytes = log.into_inner();
        let mut out = std::io::Cursor::new(Vec::new());
        let summary = export_mcap(&bytes[..], &mut out).unwrap();
        assert_eq!(*summary.messages.get(horton_msgs::Topic::Sensor), 3);
        assert_eq!(summary.sessions, 1);
        let mcap_bytes = out.into_inner();
        let messages: Vec<_> = mcap::MessageStream::new(&mcap_bytes)
            .unwrap()
            .map(|m| m.unwrap())
            .collect();
        assert_eq!(messages.len(), 3);
        for (seq, m) in messages.iter().enumerate() {
            assert_eq!(m.channel.topic, "sensor");
            assert_eq!(m.log_time, 100 + seq as u64);
            let json: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            assert_eq!(json["seq"], seq as u64);
            let schema = m.channel.schema.as_ref().unwrap();
            assert_eq!(schema.name, "horton.SensorSample.v1");
            assert_eq!(schema.encoding, "jsonschema");
        }
    }
}
