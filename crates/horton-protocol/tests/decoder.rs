//! Each rejection kind, idle delimiters, resync and the buffer bound.

use horton_protocol::{
    CommandFrame, DUTY_FULL_SCALE, Decoder, DecoderStats, Hello, HostFrame, PROTOCOL_VERSION,
    RobotFrame, SensorFrame, WireFrame, cobs, crc32, frame_type, write_wire_with_version,
};

fn hello() -> RobotFrame {
    RobotFrame::Hello(Hello::new(20, 10))
}
fn sensor(seq: u32) -> RobotFrame {
    RobotFrame::Sensor(SensorFrame::from_readings(
        seq,
        seq * 10_000,
        &[30.0; 10],
        &[5.0; 5],
    ))
}

/// A frame with any raw content, correctly checksummed and stuffed.
fn raw_frame(version: u8, ty: u8, payload: &[u8]) -> Vec<u8> {
    let mut raw = vec![version, ty];
    raw.extend_from_slice(payload);
    let crc = crc32(&raw);
    raw.extend_from_slice(&crc.to_le_bytes());
    let mut wire = Vec::new();
    cobs::encode_into(&raw, &mut wire);
    wire.push(0);
    wire
}

fn decode<F: WireFrame>(bytes: &[u8]) -> (Vec<F>, DecoderStats) {
    let mut d = Decoder::<F>::new();
    let mut got = Vec::new();
    d.feed(bytes, |f| got.push(f));
    (got, d.stats())
}

#[test]
fn the_raw_helper_matches_the_encoder() {
    // So that the hand-made frames below differ from real ones only where
    // each test says.
    let wire = hello().to_wire();
    let payload = [PROTOCOL_VERSION, 10, 5, 20, 0, 10, 0];
    assert_eq!(
        raw_frame(PROTOCOL_VERSION, frame_type::HELLO, &payload),
        wire
    );
}

#[test]
fn another_version_is_counted_apart_and_named() {
    let mut stream = Vec::new();
    write_wire_with_version(&sensor(1), 1, &mut stream);
    let bad_len = stream.len() - 1;
    stream.extend(sensor(2).to_wire());
    let (got, stats) = decode::<RobotFrame>(&stream);
    assert_eq!(got, [sensor(2)]);
    assert_eq!(stats.bad_version, 1);
    assert_eq!(stats.last_bad_version, Some(1));
    assert_eq!(stats.bad_crc + stats.malformed + stats.oversize, 0);
    assert_eq!(stats.dropped_bytes, bad_len as u64);
}

#[test]
fn a_version_1_decoder_takes_version_1_frames_only() {
    let mut stream = Vec::new();
    write_wire_with_version(&sensor(1), 1, &mut stream);
    stream.extend(sensor(2).to_wire());
    let mut d = Decoder::<RobotFrame>::with_version(1);
    let mut got = Vec::new();
    d.feed(&stream, |f| got.push(f));
    assert_eq!(got, [sensor(1)]);
    assert_eq!(d.stats().last_bad_version, Some(PROTOCOL_VERSION));
}

#[test]
fn a_flipped_byte_is_a_bad_crc() {
    let mut wire = sensor(1).to_wire();
    wire[12] ^= 0x40; // a payload byte, not a COBS code, stays non-zero
    assert_ne!(wire[12], 0);
    let (got, stats) = decode::<RobotFrame>(&wire);
    assert!(got.is_empty());
    assert_eq!(stats.bad_crc, 1);
    assert_eq!(stats.rejected(), 1);
    assert_eq!(stats.dropped_bytes, (wire.len() - 1) as u64);
}

#[test]
fn malformed_kinds() {
    let v = PROTOCOL_VERSION;
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("unknown type", raw_frame(v, 0x55, &[1, 2, 3])),
        (
            "host type on the host side",
            HostFrame::HelloRequest.to_wire(),
        ),
        (
            "hello one byte short",
            raw_frame(v, frame_type::HELLO, &[1, 10, 5, 20, 0, 10]),
        ),
        (
            "sensor one byte short",
            raw_frame(v, frame_type::SENSOR, &[1; 39]),
        ),
        (
            "hello one byte long",
            raw_frame(v, frame_type::HELLO, &[1; 8]),
        ),
        ("shorter than header and CRC", vec![0x03, 0x01, 0x02, 0x00]),
        ("empty after COBS", vec![0x01, 0x00]),
        ("COBS code past the end", vec![0x09, 0x01, 0x02, 0x00]),
    ];
    for (what, wire) in cases {
        let (got, stats) = decode::<RobotFrame>(&wire);
        assert!(got.is_empty(), "{what}");
        assert_eq!(stats.malformed, 1, "{what}: {stats:?}");
        assert_eq!(stats.rejected(), 1, "{what}");
    }
}

#[test]
fn the_robot_side_refuses_robot_frames_and_duties_above_full_scale() {
    let (got, stats) = decode::<HostFrame>(&hello().to_wire());
    assert!(got.is_empty());
    assert_eq!(stats.malformed, 1);

    let mut over = CommandFrame::zero(5);
    over.duty_counts[3] = DUTY_FULL_SCALE + 1;
    let mut full = CommandFrame::zero(6);
    full.duty_counts = [DUTY_FULL_SCALE; 10];
    let mut stream = HostFrame::Command(over).to_wire();
    stream.extend(HostFrame::Command(full).to_wire());
    stream.extend(HostFrame::HelloRequest.to_wire());
    let (got, stats) = decode::<HostFrame>(&stream);
    assert_eq!(got, [HostFrame::Command(full), HostFrame::HelloRequest]);
    assert_eq!(stats.malformed, 1);
    assert_eq!(stats.frames_ok, 2);
}

#[test]
fn a_hello_request_with_a_payload_is_malformed() {
    let wire = raw_frame(PROTOCOL_VERSION, frame_type::HELLO_REQUEST, &[0]);
    let (got, stats) = decode::<HostFrame>(&wire);
    assert!(got.is_empty());
    assert_eq!(stats.malformed, 1);
}

#[test]
fn oversize_runs_are_dropped_whole_and_the_next_frame_survives() {
    let max = <RobotFrame as WireFrame>::MAX_ENCODED_BYTES;
    assert_eq!(max, 47);
    let mut d = Decoder::<RobotFrame>::new();
    d.push(&[0x55; 40]);
    d.push(&[0x55; 1000]);
    assert_eq!(d.pending_len(), 1040);
    assert_eq!(
        d.stats(),
        DecoderStats::default(),
        "counted at the delimiter"
    );
    d.push(&[0]);
    assert_eq!(d.pending_len(), 0);
    d.push(&sensor(3).to_wire());
    assert_eq!(d.next_frame(), Some(sensor(3)));
    let s = d.stats();
    assert_eq!((s.oversize, s.rejected(), s.frames_ok), (1, 1, 1));
    assert_eq!(s.dropped_bytes, 1040);

    // At the bound exactly the run is still parsed (and here malformed).
    let (_, at_bound) = decode::<RobotFrame>(&[&[0x55u8; 47][..], &[0]].concat());
    assert_eq!((at_bound.oversize, at_bound.rejected()), (0, 1));
    let (_, over) = decode::<RobotFrame>(&[&[0x55u8; 48][..], &[0]].concat());
    assert_eq!((over.oversize, over.rejected()), (1, 1));
    // The host -> robot bound is the model frame's.
    assert_eq!(<HostFrame as WireFrame>::MAX_ENCODED_BYTES, 209);
    let (_, host_over) = decode::<HostFrame>(&[&[0x55u8; 210][..], &[0]].concat());
    assert_eq!(host_over.oversize, 1);
}

#[test]
fn idle_delimiters_count_nowhere() {
    let mut stream = vec![0, 0, 0];
    stream.extend(hello().to_wire());
    stream.extend([0, 0]);
    stream.extend(sensor(1).to_wire());
    let (got, stats) = decode::<RobotFrame>(&stream);
    assert_eq!(got, [hello(), sensor(1)]);
    assert_eq!(
        stats,
        DecoderStats {
            frames_ok: 2,
            ..Default::default()
        }
    );
}

#[test]
fn resync_drops_a_frame_tail_without_an_error() {
    let first = sensor(1).to_wire();
    let mut stream = first[20..].to_vec(); // opened mid-frame
    stream.extend(sensor(2).to_wire());
    let mut d = Decoder::<RobotFrame>::new();
    d.resync();
    d.push(&stream);
    assert_eq!(d.next_frame(), Some(sensor(2)));
    let s = d.stats();
    assert_eq!(s.rejected(), 0);
    assert_eq!(s.dropped_bytes, (first.len() - 1 - 20) as u64);

    // Without resync the tail is an ordinary rejected run.
    let (got, stats) = decode::<RobotFrame>(&stream);
    assert_eq!(got, [sensor(2)]);
    assert_eq!(stats.rejected(), 1);
}

#[test]
fn byte_by_byte_equals_all_at_once() {
    let mut stream = Vec::new();
    for k in 0..5 {
        stream.extend(sensor(k).to_wire());
        stream.extend([0x11, 0x22]); // joins the next frame: both lost
    }
    stream.extend([0]);
    stream.extend(hello().to_wire());
    let (all, all_stats) = decode::<RobotFrame>(&stream);
    let mut d = Decoder::<RobotFrame>::new();
    let mut one = Vec::new();
    for b in &stream {
        d.push(std::slice::from_ref(b));
        while let Some(f) = d.next_frame() {
            one.push(f);
        }
    }
    assert_eq!(all, [sensor(0), hello()]);
    assert_eq!(one, all);
    assert_eq!(d.stats(), all_stats);
    assert_eq!(all_stats.rejected(), 5);
}
