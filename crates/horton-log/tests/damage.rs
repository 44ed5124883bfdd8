//! Torn tails, flipped bytes, and appending after a writer was killed.

mod common;

use common::*;
use horton_log::{
    AppendPlan, Damage, Entry, LogError, LogReader, LogWriter, PREAMBLE_LEN, Record, Sample,
    plan_append, summarize,
};
use horton_msgs::Topic;

fn entries(bytes: &[u8]) -> Vec<Entry> {
    LogReader::new(bytes)
        .unwrap()
        .collect::<Result<Vec<_>, _>>()
        .unwrap()
}

fn mixed(n: u64) -> Vec<Sample> {
    (0..n).flat_map(one_of_each).collect()
}

#[test]
fn a_cut_anywhere_in_the_last_record_keeps_every_earlier_record() {
    // The last record is a safe_cmd (the largest sample), so every part of a
    // frame is cut through: magic, length, checksum, payload.
    let samples = mixed(3);
    let last = samples.len() - 3; // index of the last safe_cmd
    let samples = &samples[..=last];
    let (bytes, offsets) = build_log(samples);
    let last_start = *offsets.last().unwrap() as usize;
    let whole = entries(&bytes);
    assert_eq!(whole.len(), samples.len() + 1);

    for cut in last_start + 1..bytes.len() {
        for step in [1, 5, 4096] {
            let got: Vec<Entry> = LogReader::new(Trickle {
                bytes: &bytes[..cut],
                step,
            })
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
            let (tail, kept) = got.split_last().unwrap();
            assert_eq!(
                format!("{kept:?}"),
                format!("{:?}", &whole[..whole.len() - 1]),
                "cut at {cut}: earlier records differ"
            );
            assert_eq!(
                *tail,
                Entry::TruncatedTail {
                    offset: last_start as u64,
                    len: (cut - last_start) as u64
                },
                "cut at {cut}"
            );
            assert_eq!(
                tail.to_string(),
                format!(
                    "truncated tail of {} bytes at byte {last_start}",
                    cut - last_start
                )
            );
        }
        let summary = summarize(&bytes[..cut]).unwrap();
        assert_eq!(
            summary.end_of_last_record, last_start as u64,
            "cut at {cut}"
        );
        assert!(
            summary.damaged.is_empty(),
            "cut at {cut}: {:?}",
            summary.damaged
        );
        assert_eq!(summary.records(Topic::SafeCmd), 2, "cut at {cut}");
        assert_eq!(summary.records(Topic::Sensor), 3, "cut at {cut}");
    }
}

#[test]
fn a_cut_at_a_record_boundary_is_no_damage() {
    let (bytes, offsets) = build_log(&mixed(2));
    for &boundary in &offsets[1..] {
        let got = entries(&bytes[..boundary as usize]);
        assert!(
            got.iter().all(|e| matches!(e, Entry::Record { .. })),
            "cut at {boundary}: {got:?}"
        );
    }
}

#[test]
fn a_cut_inside_the_preamble_means_start_over() {
    let (bytes, _) = build_log(&mixed(1));
    for cut in 0..PREAMBLE_LEN {
        assert!(
            matches!(LogReader::new(&bytes[..cut]), Err(LogError::TruncatedPreamble { len }) if len == cut)
        );
        assert_eq!(
            plan_append(&bytes[..cut]).unwrap(),
            AppendPlan::Fresh {
                discarded_bytes: cut as u64
            }
        );
    }
    assert!(matches!(
        plan_append(&b"not a log at all"[..]),
        Err(LogError::NotAHortonLog { .. })
    ));
}

#[test]
fn a_flipped_byte_mid_file_is_reported_at_its_record() {
    let samples = mixed(4);
    let (bytes, offsets) = build_log(&samples);
    let whole = entries(&bytes);
    // A record in the middle: the third sample, a pose_cmd.
    let victim = 3;
    let start = offsets[victim] as usize;
    let end = offsets[victim + 1] as usize;
    for at in start..end {
        for mask in [0x01u8, 0x80] {
            let mut damaged = bytes.clone();
            damaged[at] ^= mask;
            let got = entries(&damaged);
            let bad: Vec<&Entry> = got
                .iter()
                .filter(|e| !matches!(e, Entry::Record { .. }))
                .collect();
            assert_eq!(bad.len(), 1, "byte {at} ^ {mask:#x}: {bad:?}");
            let Entry::Damaged {
                offset,
                len,
                damage,
            } = bad[0]
            else {
                panic!(
                    "byte {at} ^ {mask:#x}: not reported as damage: {:?}",
                    bad[0]
                );
            };
            assert_eq!(
                *offset, start as u64,
                "byte {at}: offset of the damaged record"
            );
            assert_eq!(
                *len,
                (end - start) as u64,
                "byte {at}: exactly the record is skipped"
            );
            let expected_damage = match at - start {
                0..4 => matches!(damage, Damage::BadMagic),
                4..8 => matches!(damage, Damage::BadLength(_) | Damage::BadChecksum),
                _ => matches!(damage, Damage::BadChecksum),
            };
            assert!(expected_damage, "byte {at}: {damage:?}");
            assert!(bad[0].to_string().contains(&format!("at byte {start}")));

            // Everything else reads back as before.
            let kept: Vec<&Entry> = got
                .iter()
                .filter(|e| matches!(e, Entry::Record { .. }))
                .collect();
            let expected: Vec<&Entry> = whole
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != victim)
                .map(|(_, e)| e)
                .collect();
            assert_eq!(format!("{kept:?}"), format!("{expected:?}"), "byte {at}");
        }
    }
}

#[test]
fn a_bad_last_record_is_damage_and_an_appender_drops_it() {
    let (mut bytes, offsets) = build_log(&mixed(2));
    let last = *offsets.last().unwrap();
    let n = bytes.len();
    bytes[n - 1] ^= 0xff;
    let summary = summarize(&bytes[..]).unwrap();
    assert_eq!(summary.damaged.len(), 1);
    assert_eq!(summary.damaged[0].offset, last);
    assert_eq!(summary.damaged[0].damage, Damage::BadChecksum);
    assert!(summary.truncated_tail.is_none());
    let AppendPlan::Resume {
        keep_bytes,
        discarded_bytes,
        ..
    } = plan_append(&bytes[..]).unwrap()
    else {
        panic!("expected a resume");
    };
    assert_eq!((keep_bytes, discarded_bytes), (last, n as u64 - last));
}

#[test]
fn garbage_between_records_is_skipped_as_one_span() {
    let (bytes, offsets) = build_log(&mixed(2));
    let at = offsets[3] as usize;
    let mut spliced = bytes[..at].to_vec();
    spliced.extend_from_slice(b"HRE garbage HREC\xff\xff\xff\xff more");
    let garbage = spliced.len() - at;
    spliced.extend_from_slice(&bytes[at..]);
    let got = entries(&spliced);
    let bad: Vec<&Entry> = got
        .iter()
        .filter(|e| !matches!(e, Entry::Record { .. }))
        .collect();
    assert_eq!(
        bad,
        vec![&Entry::Damaged {
            offset: at as u64,
            len: garbage as u64,
            damage: Damage::BadMagic
        }]
    );
    assert_eq!(got.len(), 1 + 12 + 1);
}

#[test]
fn appending_after_a_torn_tail_resumes_and_shows_two_sessions() {
    // First writer: sensor 0..10, killed inside its last record (seq 9).
    let first: Vec<Sample> = (0..10).map(|s| sensor(s).into()).collect();
    let (bytes, offsets) = build_log(&first);
    let last_start = *offsets.last().unwrap() as usize;
    let mut file = bytes[..last_start + 30].to_vec();

    let AppendPlan::Resume {
        keep_bytes,
        discarded_bytes,
        summary,
    } = plan_append(&file[..]).unwrap()
    else {
        panic!("expected a resume");
    };
    assert_eq!(keep_bytes, last_start as u64);
    assert_eq!(discarded_bytes, 30);
    assert_eq!(summary.truncated_tail, Some((last_start as u64, 30)));
    assert_eq!(summary.records(Topic::Sensor), 9);

    // Second writer: truncate, then resume with a new session; the
    // publisher went on meanwhile (seq 20..25), then restarted (0..3).
    file.truncate(keep_bytes as usize);
    let resumed_at = file.len() as u64;
    let mut w = LogWriter::resume(&mut file, &session(2)).unwrap();
    for seq in (20..25).chain(0..3) {
        w.write_sample(5000 + seq, sensor(seq).into()).unwrap();
    }
    w.write_sample(6000, setpoint(0).into()).unwrap();
    drop(w);

    let summary = summarize(&file[..]).unwrap();
    assert!(
        summary.damaged.is_empty() && summary.truncated_tail.is_none(),
        "{summary}"
    );
    assert_eq!(summary.sessions.len(), 2);
    assert_eq!(summary.sessions[0].session, session(1));
    assert_eq!(summary.sessions[1].session, session(2));
    assert_eq!(summary.sessions[1].offset, resumed_at);
    let s = summary.topics.get(Topic::Sensor);
    assert_eq!(s.samples, 9 + 5 + 3);
    // seq 9..20 (9 torn off, 10..19 never seen) were not recorded while the
    // logger was down; the restart to 0 is not a gap.
    assert_eq!(s.missed_while_stopped, 11);
    assert_eq!((s.gaps, s.lost, s.restarts), (0, 0, 1));
    assert_eq!(summary.records(Topic::Setpoint), 1);

    // The records themselves read back in order across the session.
    let seqs: Vec<u64> = entries(&file)
        .iter()
        .filter_map(|e| match e {
            Entry::Record {
                record: Record::Sample { sample, .. },
                ..
            } if sample.topic() == Topic::Sensor => Some(sample.seq()),
            _ => None,
        })
        .collect();
    let expected: Vec<u64> = (0..9).chain(20..25).chain(0..3).collect();
    assert_eq!(seqs, expected);
    let text = summary.to_string();
    assert!(text.contains("2 sessions"), "{text}");
    assert!(
        text.contains("11 published while the logger was down"),
        "{text}"
    );
}

#[test]
fn gaps_and_restarts_are_counted_per_topic_from_a_log() {
    let samples: Vec<Sample> = [0, 1, 2, 5, 6, 0, 1, 4]
        .iter()
        .map(|&s| sensor(s).into())
        .chain([0, 1, 2, 3].iter().map(|&s| pose(s).into()))
        .chain([7, 9].iter().map(|&s| safe(s).into()))
        .collect();
    let (bytes, _) = build_log(&samples);
    let summary = summarize(&bytes[..]).unwrap();
    let sensor = summary.topics.get(Topic::Sensor);
    assert_eq!(
        (sensor.samples, sensor.gaps, sensor.lost, sensor.restarts),
        (8, 2, 4, 1)
    );
    let pose = summary.topics.get(Topic::PoseCmd);
    assert_eq!(
        (pose.samples, pose.gaps, pose.lost, pose.restarts),
        (4, 0, 0, 0)
    );
    let safe = summary.topics.get(Topic::SafeCmd);
    assert_eq!((safe.samples, safe.gaps, safe.lost), (2, 1, 1));
    assert_eq!(summary.sessions.len(), 1);
    assert!(
        summary
            .to_string()
            .contains("sensor: 8 records, 2 gaps (4 samples lost), 1 publisher restarts")
    );
}

#[test]
fn a_record_with_a_good_checksum_but_an_unknown_topic_is_reported_and_skipped() {
    let (bytes, offsets) = build_log(&mixed(1));
    let at = offsets[2] as usize;
    // A frame as a newer writer might make it: topic id 9.
    let payload = [9u8, 0, 0, 0, 0, 0, 0, 0, 0, 42];
    let len = (payload.len() as u32).to_le_bytes();
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);
    let mut d = crc.digest();
    d.update(&len);
    d.update(&payload);
    let mut frame = b"HREC".to_vec();
    frame.extend_from_slice(&len);
    frame.extend_from_slice(&d.finalize().to_le_bytes());
    frame.extend_from_slice(&payload);
    let mut spliced = bytes[..at].to_vec();
    spliced.extend_from_slice(&frame);
    spliced.extend_from_slice(&bytes[at..]);

    let got = entries(&spliced);
    let bad: Vec<&Entry> = got
        .iter()
        .filter(|e| !matches!(e, Entry::Record { .. }))
        .collect();
    assert_eq!(bad.len(), 1, "{bad:?}");
    assert!(
        matches!(bad[0], Entry::Damaged { offset, len, damage: Damage::Undecodable(why) }
            if *offset == at as u64 && *len == frame.len() as u64 && why.contains("unknown topic id 9")),
        "{:?}",
        bad[0]
    );
    assert_eq!(got.len(), 1 + 6 + 1);
    // It is a whole record: an appender keeps it.
    assert_eq!(
        summarize(&spliced[..]).unwrap().end_of_last_record,
        spliced.len() as u64
    );
}
