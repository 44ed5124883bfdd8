//! Round trips, and the byte layout the crate docs promise.

mod common;

use common::*;
use horton_log::{
    Entry, FILE_MAGIC, FORMAT_VERSION, LogError, LogReader, LogWriter, PREAMBLE_LEN, Record,
    Sample, summarize,
};
use horton_msgs::Topic;
use proptest::prelude::*;

fn records(bytes: &[u8]) -> Vec<Entry> {
    LogReader::new(bytes)
        .unwrap()
        .collect::<Result<Vec<_>, _>>()
        .unwrap()
}

#[test]
fn every_record_type_round_trips_bit_exactly() {
    let samples = one_of_each(3);
    let (bytes, offsets) = build_log(&samples);
    let entries = records(&bytes);
    assert_eq!(entries.len(), 7, "{entries:?}");

    let Entry::Record {
        offset,
        record: Record::Session(s),
        ..
    } = &entries[0]
    else {
        panic!("first entry is not the session: {:?}", entries[0]);
    };
    assert_eq!(*offset, PREAMBLE_LEN as u64);
    assert_eq!(*s, session(1));

    for (i, sample) in samples.iter().enumerate() {
        let expected = Record::Sample {
            recv_ns: 1000 + i as u64,
            sample: *sample,
        };
        match &entries[i + 1] {
            Entry::Record {
                offset,
                len,
                record,
            } => {
                assert_eq!(*offset, offsets[i + 1]);
                let next = offsets.get(i + 2).copied().unwrap_or(bytes.len() as u64);
                assert_eq!(offset + len, next, "records are back to back");
                assert!(same_record(record, &expected), "{record:?} != {expected:?}");
            }
            other => panic!("entry {} is {other:?}", i + 1),
        }
    }
}

#[test]
fn a_resumed_session_round_trips() {
    let mut w = LogWriter::resume(Vec::new(), &session(2)).unwrap();
    w.write_sample(5, setpoint(0).into()).unwrap();
    let mut bytes = Vec::new();
    bytes.extend_from_slice(&FILE_MAGIC);
    bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    bytes.extend_from_slice(&w.into_inner());
    let entries = records(&bytes);
    assert!(
        matches!(&entries[0], Entry::Record { record: Record::Session(s), .. } if *s == session(2))
    );
    assert_eq!(entries.len(), 2);
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().unwrap())
}
fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap())
}
fn f32s_at(b: &[u8], at: usize, n: usize) -> Vec<u32> {
    (0..n).map(|i| u32_at(b, at + 4 * i)).collect()
}
fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// The payload of the one record `sample` encodes to, after checking its frame.
fn payload_of(sample: Sample, recv_ns: u64) -> Vec<u8> {
    let mut w = LogWriter::resume(Vec::new(), &session(1)).unwrap();
    let start = w.bytes_written() as usize;
    w.write_sample(recv_ns, sample).unwrap();
    let bytes = w.into_inner();
    let frame = &bytes[start..];
    assert_eq!(&frame[0..4], b"HREC");
    let len = u32_at(frame, 4) as usize;
    assert_eq!(frame.len(), 12 + len);
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);
    let mut d = crc.digest();
    d.update(&frame[4..8]);
    d.update(&frame[12..]);
    assert_eq!(
        u32_at(frame, 8),
        d.finalize(),
        "CRC over length and payload"
    );
    frame[12..].to_vec()
}

#[test]
fn the_documented_byte_offsets_hold() {
    let mut preamble = Vec::new();
    LogWriter::create(&mut preamble, &session(1)).unwrap();
    assert_eq!(&preamble[0..8], b"HORTNLOG");
    assert_eq!(u32_at(&preamble, 8), 1);

    let s = sensor(9);
    let p = payload_of(s.into(), 0xABCD);
    assert_eq!((p.len(), p[0], u64_at(&p, 1)), (101, 1, 0xABCD));
    assert_eq!(
        (u64_at(&p, 9), u64_at(&p, 17), u64_at(&p, 25)),
        (s.seq, s.stamp_ns, s.mcu_time_us)
    );
    assert_eq!(f32s_at(&p, 33, 10), bits(&s.temperature_c));
    assert_eq!(f32s_at(&p, 73, 5), bits(&s.angle_deg));
    assert_eq!((u32_at(&p, 93), u32_at(&p, 97)), (s.valid, s.mcu_seq));

    let s = setpoint(4);
    let p = payload_of(s.into(), 1);
    assert_eq!((p.len(), p[0]), (45, 2));
    assert_eq!((u64_at(&p, 9), u64_at(&p, 17)), (s.seq, s.stamp_ns));
    assert_eq!(f32s_at(&p, 25, 5), bits(&s.angle_deg));

    let s = pose(5);
    let p = payload_of(s.into(), 1);
    assert_eq!((p.len(), p[0]), (73, 3));
    assert_eq!(
        (u64_at(&p, 9), u64_at(&p, 17), u64_at(&p, 25)),
        (s.seq, s.stamp_ns, s.sensor_seq)
    );
    assert_eq!(f32s_at(&p, 33, 10), bits(&s.duty));

    let s = safe(6);
    let p = payload_of(s.into(), 1);
    assert_eq!((p.len(), p[0]), (161, 4));
    assert_eq!(
        (u64_at(&p, 9), u64_at(&p, 17), u64_at(&p, 25)),
        (s.seq, s.stamp_ns, s.sensor_seq)
    );
    assert_eq!(f32s_at(&p, 33, 10), bits(&s.duty));
    assert_eq!(f32s_at(&p, 73, 10), bits(&s.u_max));
    assert_eq!(f32s_at(&p, 113, 10), bits(&s.requested));
    assert_eq!((u32_at(&p, 153), u32_at(&p, 157)), (s.limited, s.faults));

    let s = stats(7);
    let p = payload_of(s.into(), 1);
    assert_eq!((p.len(), p[0]), (125, 5));
    let u64s: Vec<u64> = (0..14).map(|i| u64_at(&p, 9 + 8 * i)).collect();
    assert_eq!(
        u64s,
        vec![
            s.seq,
            s.stamp_ns,
            s.window_cycles,
            s.latency_p50_ns,
            s.latency_p99_ns,
            s.latency_p999_ns,
            s.latency_max_ns,
            s.cycles_total,
            s.missed_total,
            s.frames_ok_total,
            s.bad_crc_total,
            s.malformed_total,
            s.dropped_bytes_total,
            s.keepalive_total,
        ]
    );
    assert_eq!(u32_at(&p, 121), s.link_up);

    let s = supervisor_state(8);
    let p = payload_of(s.into(), 1);
    assert_eq!((p.len(), p[0]), (241, 6));
    assert_eq!(
        (u64_at(&p, 9), u64_at(&p, 17), u64_at(&p, 25)),
        (s.seq, s.stamp_ns, s.sensor_seq)
    );
    assert_eq!(f32s_at(&p, 33, 10), bits(&s.residual_c));
    assert_eq!(f32s_at(&p, 73, 10), bits(&s.envelope_lo_c));
    assert_eq!(f32s_at(&p, 113, 10), bits(&s.envelope_hi_c));
    assert_eq!(f32s_at(&p, 153, 10), bits(&s.bound_temp_c));
    assert_eq!(f32s_at(&p, 193, 10), bits(&s.u_max));
    assert_eq!(
        (u32_at(&p, 233), u32_at(&p, 237)),
        (s.suspect, s.distrusted)
    );

    // The session: strings are a u64 length and UTF-8.
    let frame = &preamble[PREAMBLE_LEN..];
    let p = &frame[12..];
    let ses = session(1);
    assert_eq!((p[0], u64_at(p, 1)), (0, ses.start_mono_ns));
    assert_eq!((u64_at(p, 9), u32_at(p, 17)), (ses.start_unix_ns, ses.pid));
    let mut at = 21;
    for text in [&ses.namespace, &ses.writer, &ses.config_toml] {
        let n = u64_at(p, at) as usize;
        assert_eq!(&p[at + 8..at + 8 + n], text.as_bytes());
        at += 8 + n;
    }
    assert_eq!(at, p.len());
}

#[test]
fn a_foreign_file_and_another_version_are_refused() {
    assert!(matches!(
        LogReader::new(&b"time,value\n1,2\n"[..]),
        Err(LogError::NotAHortonLog { .. })
    ));
    let (mut bytes, _) = build_log(&[]);
    bytes[8] = 2;
    assert!(matches!(
        LogReader::new(&bytes[..]),
        Err(LogError::UnsupportedVersion { found: 2 })
    ));
    assert!(matches!(
        LogReader::new(&b"HORTN"[..]),
        Err(LogError::TruncatedPreamble { len: 5 })
    ));
    assert!(matches!(
        LogReader::new(&b""[..]),
        Err(LogError::TruncatedPreamble { len: 0 })
    ));
}

#[test]
fn reading_in_tiny_pieces_gives_the_same_entries() {
    let samples: Vec<Sample> = (0..20).flat_map(one_of_each).collect();
    let (bytes, _) = build_log(&samples);
    let whole = records(&bytes);
    for step in [1, 2, 3, 7, 64] {
        let pieces: Vec<Entry> = LogReader::new(Trickle {
            bytes: &bytes,
            step,
        })
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
        assert_eq!(format!("{pieces:?}"), format!("{whole:?}"), "step {step}");
    }
    let summary = summarize(&bytes[..]).unwrap();
    for topic in horton_log::TOPICS {
        assert_eq!(summary.records(topic), 20, "{topic:?}");
    }
    assert_eq!(summary.end_of_last_record, bytes.len() as u64);
    assert!(summary.damaged.is_empty() && summary.truncated_tail.is_none());
    assert_eq!(summary.records(Topic::Sensor), 20);
}

fn any_f32() -> impl Strategy<Value = f32> {
    any::<u32>().prop_map(f32::from_bits)
}

proptest! {
    #[test]
    fn arbitrary_samples_round_trip(
        seq in any::<u64>(),
        recv in any::<u64>(),
        t in prop::array::uniform10(any_f32()),
        a in prop::array::uniform5(any_f32()),
        words in prop::array::uniform4(any::<u32>()),
    ) {
        let mut s = sensor(seq);
        s.temperature_c = t;
        s.angle_deg = a;
        s.valid = words[0];
        s.mcu_seq = words[1];
        let mut c = safe(seq);
        c.duty = t;
        c.u_max = t.map(|x| -x);
        c.requested = t;
        c.limited = words[2];
        c.faults = words[3];
        let samples: [Sample; 2] = [s.into(), c.into()];
        let mut w = LogWriter::create(Vec::new(), &session(1)).unwrap();
        for x in samples {
            w.write_sample(recv, x).unwrap();
        }
        let bytes = w.into_inner();
        let got: Vec<Entry> = LogReader::new(&bytes[..]).unwrap().collect::<Result<_, _>>().unwrap();
        prop_assert_eq!(got.len(), 3);
        for (entry, x) in got[1..].iter().zip(samples) {
            let Entry::Record { record, .. } = entry else { panic!("{entry:?}") };
            let expected = Record::Sample { recv_ns: recv, sample: x };
            prop_assert!(same_record(record, &expected), "{:?} != {:?}", record, expected);
        }
    }
}
