//! PROTOCOL.md is the firmware author's only source: its test vectors, byte
//! offsets, size and period tables are checked here against the encoder.

mod common;

use horton_protocol::{
    COMMAND_FRAME_MAX_WIRE_BYTES, COMMAND_PAYLOAD_BYTES, CommandFrame, HELLO_FRAME_MAX_WIRE_BYTES,
    HELLO_PAYLOAD_BYTES, HELLO_REQUEST_FRAME_MAX_WIRE_BYTES, HELLO_REQUEST_PAYLOAD_BYTES, Hello,
    HostFrame, MODEL_FRAME_MAX_WIRE_BYTES, MODEL_PAYLOAD_BYTES, ModelFrame, PROTOCOL_VERSION,
    RobotFrame, SENSOR_FRAME_MAX_WIRE_BYTES, SENSOR_PAYLOAD_BYTES, SensorFrame, WireBound,
    WireFrame, bytes_per_period, bytes_per_s, cobs, command_frame_wire_s, crc32, frame_type,
    min_period_s, round_trip_wire_s, sensor_frame_wire_s,
};
use proptest::prelude::*;

const DOC: &str = include_str!("../PROTOCOL.md");

/// The `name : hex` lines of the n-th ```text block.
fn vectors(block: usize) -> Vec<(String, Vec<u8>)> {
    let body = DOC.split("```text\n").nth(block + 1).expect("block");
    let body = body.split("```").next().unwrap();
    body.lines()
        .map(|l| {
            let (name, hex) = l.split_once(':').expect("name : hex");
            let bytes = hex
                .split_whitespace()
                .map(|b| u8::from_str_radix(b, 16).expect("hex byte"))
                .collect();
            (name.trim().to_string(), bytes)
        })
        .collect()
}

/// The model vector: horizon 20 ms, wire i with `switch_c` 25 + i, hot
/// line 20 - 0.25 T, cold line 30 - 0.5 T.
fn documented_model() -> ModelFrame {
    ModelFrame {
        horizon_ms: 20,
        wires: std::array::from_fn(|i| WireBound {
            switch_c: 25.0 + i as f32,
            hot_k0: 20.0,
            hot_k1: 0.25,
            cold_k0: 30.0,
            cold_k1: 0.5,
        }),
    }
}

fn documented_frames() -> Vec<(&'static str, Vec<u8>)> {
    let t = [
        25.0,
        25.5,
        30.25,
        -1.0,
        0.0,
        100.0,
        f32::NAN,
        42.42,
        20.0,
        21.0,
    ];
    let a = [0.0, 12.5, -12.5, 90.0, f32::NAN];
    let sensor = SensorFrame::from_readings(1, 123_456, &t, &a);
    assert_eq!(sensor.valid, 0x3FBF);
    let duty = [0.0, 0.25, 0.5, 1.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.7];
    let cmd = CommandFrame::from_duty(258, &duty);
    assert_eq!(
        cmd.duty_counts,
        [0, 2500, 5000, 10000, 3000, 0, 0, 0, 0, 6999]
    );
    vec![
        ("hello", RobotFrame::Hello(Hello::new(20, 10)).to_wire()),
        ("sensor", RobotFrame::Sensor(sensor).to_wire()),
        ("hello_request", HostFrame::HelloRequest.to_wire()),
        ("command", HostFrame::Command(cmd).to_wire()),
        (
            "model",
            HostFrame::Model(Box::new(documented_model())).to_wire(),
        ),
    ]
}

#[test]
fn wire_vectors_match_the_encoder() {
    let doc = vectors(0);
    let ours = documented_frames();
    assert_eq!(doc.len(), ours.len());
    for ((doc_name, doc_bytes), (name, bytes)) in doc.iter().zip(&ours) {
        assert_eq!(doc_name, name);
        assert_eq!(doc_bytes, bytes, "{name}");
    }
}

#[test]
fn raw_vectors_are_the_unstuffed_wire_vectors_with_a_good_crc() {
    for ((name, raw), (_, wire)) in vectors(1).iter().zip(vectors(0)) {
        let mut stuffed = Vec::new();
        cobs::encode_into(raw, &mut stuffed);
        stuffed.push(0);
        assert_eq!(stuffed, wire, "{name}");
        let (body, crc) = raw.split_at(raw.len() - 4);
        assert_eq!(crc32(body).to_le_bytes(), crc, "{name}");
        assert_eq!(body[0], PROTOCOL_VERSION);
    }
}

fn le16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}
fn le32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap())
}

/// The raw frame (version, type, payload, CRC) of an encoded frame.
fn raw_of(f: &impl WireFrame) -> Vec<u8> {
    let wire = f.to_wire();
    let mut raw = Vec::new();
    cobs::decode_into(&wire[..wire.len() - 1], &mut raw).unwrap();
    raw
}

proptest! {
    /// The offsets of the tables in PROTOCOL.md, read by hand (not bincode).
    #[test]
    fn sensor_layout_matches_the_table(s in common::sensor()) {
        let raw = raw_of(&RobotFrame::Sensor(s));
        prop_assert_eq!(raw.len(), 2 + SENSOR_PAYLOAD_BYTES + 4);
        prop_assert_eq!(raw[0], PROTOCOL_VERSION);
        prop_assert_eq!(raw[1], 0x02);
        let p = &raw[2..];
        prop_assert_eq!(le32(p, 0), s.seq);
        prop_assert_eq!(le32(p, 4), s.mcu_time_us);
        for i in 0..10 {
            prop_assert_eq!(le16(p, 8 + 2 * i) as i16, s.temperature_centi_c[i]);
        }
        for j in 0..5 {
            prop_assert_eq!(le16(p, 28 + 2 * j) as i16, s.alpha_centi_deg[j]);
        }
        prop_assert_eq!(le16(p, 38), s.valid);
        prop_assert_eq!(le32(&raw, 42), crc32(&raw[..42]));
    }

    #[test]
    fn hello_layout_matches_the_table(h in common::hello()) {
        let raw = raw_of(&RobotFrame::Hello(h));
        prop_assert_eq!(raw.len(), 2 + HELLO_PAYLOAD_BYTES + 4);
        prop_assert_eq!(raw[1], 0x01);
        let p = &raw[2..];
        prop_assert_eq!((p[0], p[1], p[2]), (h.protocol_version, h.sma_count, h.limb_count));
        prop_assert_eq!(le16(p, 3), h.hold_ms);
        prop_assert_eq!(le16(p, 5), h.period_ms);
        prop_assert_eq!(le32(&raw, 9), crc32(&raw[..9]));
    }

    #[test]
    fn command_layout_matches_the_table(c in common::command()) {
        let raw = raw_of(&HostFrame::Command(c));
        prop_assert_eq!(raw.len(), 2 + COMMAND_PAYLOAD_BYTES + 4);
        prop_assert_eq!(raw[1], 0x82);
        let p = &raw[2..];
        prop_assert_eq!(le32(p, 0), c.seq);
        for i in 0..10 {
            prop_assert_eq!(le16(p, 4 + 2 * i), c.duty_counts[i]);
        }
        prop_assert_eq!(le32(&raw, 26), crc32(&raw[..26]));
    }

    /// The size constants are what the encoder really puts on the wire, for
    /// any field values.
    #[test]
    fn encoded_sizes_equal_the_constants(r in common::robot_frame(), h in common::host_frame()) {
        let want_r = match r {
            RobotFrame::Hello(_) => HELLO_FRAME_MAX_WIRE_BYTES,
            RobotFrame::Sensor(_) => SENSOR_FRAME_MAX_WIRE_BYTES,
        };
        let want_h = match h {
            HostFrame::HelloRequest => HELLO_REQUEST_FRAME_MAX_WIRE_BYTES,
            HostFrame::Command(_) => COMMAND_FRAME_MAX_WIRE_BYTES,
            HostFrame::Model(_) => MODEL_FRAME_MAX_WIRE_BYTES,
        };
        prop_assert_eq!(r.to_wire().len(), want_r);
        prop_assert_eq!(h.to_wire().len(), want_h);
        prop_assert_eq!(<RobotFrame as WireFrame>::MAX_ENCODED_BYTES + 1, SENSOR_FRAME_MAX_WIRE_BYTES);
        prop_assert_eq!(<HostFrame as WireFrame>::MAX_ENCODED_BYTES + 1, MODEL_FRAME_MAX_WIRE_BYTES);
    }
}

#[test]
fn model_layout_matches_the_table() {
    let m = documented_model();
    let raw = raw_of(&HostFrame::Model(Box::new(m)));
    assert_eq!(raw.len(), 2 + MODEL_PAYLOAD_BYTES + 4);
    assert_eq!(raw[1], 0x83);
    let p = &raw[2..];
    assert_eq!(le16(p, 0), 20);
    let f = |at: usize| f32::from_le_bytes(p[at..at + 4].try_into().unwrap());
    for i in 0..10 {
        let w = 2 + 20 * i;
        assert_eq!(f(w), m.wires[i].switch_c);
        assert_eq!(f(w + 4), m.wires[i].hot_k0);
        assert_eq!(f(w + 8), m.wires[i].hot_k1);
        assert_eq!(f(w + 12), m.wires[i].cold_k0);
        assert_eq!(f(w + 16), m.wires[i].cold_k1);
    }
}

#[test]
fn hello_request_layout() {
    let raw = raw_of(&HostFrame::HelloRequest);
    assert_eq!(raw.len(), 2 + HELLO_REQUEST_PAYLOAD_BYTES + 4);
    assert_eq!(&raw[..2], &[PROTOCOL_VERSION, 0x81]);
}

/// The `| a | b | ... |` rows of the table whose header starts with `head`.
fn table(head: &str) -> Vec<Vec<String>> {
    let start = DOC.find(head).expect("table header");
    DOC[start..]
        .lines()
        .skip(2)
        .take_while(|l| l.starts_with('|'))
        .map(|l| {
            l.trim_matches('|')
                .split('|')
                .map(|c| c.trim().trim_matches('`').to_string())
                .collect()
        })
        .collect()
}

#[test]
fn frame_type_table_matches() {
    let rows = table("| code | name |");
    let want = [
        (
            frame_type::HELLO,
            "Hello",
            HELLO_PAYLOAD_BYTES,
            HELLO_FRAME_MAX_WIRE_BYTES,
        ),
        (
            frame_type::SENSOR,
            "Sensor",
            SENSOR_PAYLOAD_BYTES,
            SENSOR_FRAME_MAX_WIRE_BYTES,
        ),
        (
            frame_type::HELLO_REQUEST,
            "HelloRequest",
            HELLO_REQUEST_PAYLOAD_BYTES,
            HELLO_REQUEST_FRAME_MAX_WIRE_BYTES,
        ),
        (
            frame_type::COMMAND,
            "Command",
            COMMAND_PAYLOAD_BYTES,
            COMMAND_FRAME_MAX_WIRE_BYTES,
        ),
        (
            frame_type::MODEL,
            "Model",
            MODEL_PAYLOAD_BYTES,
            MODEL_FRAME_MAX_WIRE_BYTES,
        ),
    ];
    assert_eq!(rows.len(), want.len());
    for (row, (code, name, payload, wire)) in rows.iter().zip(want) {
        assert_eq!(row[0], format!("0x{code:02X}"));
        assert_eq!(row[1], name);
        assert_eq!(row[3], payload.to_string());
        assert_eq!(row[4], wire.to_string());
    }
}

#[test]
fn sizes_are_the_documented_numbers() {
    assert_eq!(HELLO_FRAME_MAX_WIRE_BYTES, 15);
    assert_eq!(SENSOR_FRAME_MAX_WIRE_BYTES, 48);
    assert_eq!(HELLO_REQUEST_FRAME_MAX_WIRE_BYTES, 8);
    assert_eq!(COMMAND_FRAME_MAX_WIRE_BYTES, 32);
    assert_eq!(MODEL_FRAME_MAX_WIRE_BYTES, 210);
    assert_eq!(bytes_per_s(115_200), 11_520.0);
    assert!((min_period_s(115_200) - 48.0 / 11_520.0).abs() < 1e-15);
    assert!((round_trip_wire_s(115_200) - 80.0 / 11_520.0).abs() < 1e-15);
    assert!((bytes_per_period(115_200, 0.010) - 115.2).abs() < 1e-9);
}

#[test]
fn period_table_matches_the_functions() {
    let ms = |s: f64| format!("{:.3} ms", s * 1e3);
    let rows = table("| baud | bytes/s |");
    let bauds = [115_200, 230_400, 500_000, 1_000_000];
    assert_eq!(rows.len(), bauds.len());
    for (row, baud) in rows.iter().zip(bauds) {
        assert_eq!(row[0], baud.to_string());
        assert_eq!(row[1], format!("{}", bytes_per_s(baud)));
        assert_eq!(row[2], ms(sensor_frame_wire_s(baud)));
        assert_eq!(row[3], ms(command_frame_wire_s(baud)));
        let rate = format!("{:.0} Hz", 1.0 / min_period_s(baud));
        assert_eq!(row[4], format!("{} ({rate})", ms(min_period_s(baud))));
        assert_eq!(row[5], ms(round_trip_wire_s(baud)));
        // The sensor frame is the larger one, so it limits the loop.
        assert_eq!(min_period_s(baud), sensor_frame_wire_s(baud));
    }
}

#[test]
#[ignore = "prints the vectors for PROTOCOL.md"]
fn print_vectors() {
    for (name, wire) in documented_frames() {
        let hex: Vec<String> = wire.iter().map(|b| format!("{b:02x}")).collect();
        let mut raw = Vec::new();
        cobs::decode_into(&wire[..wire.len() - 1], &mut raw).unwrap();
        let rhex: Vec<String> = raw.iter().map(|b| format!("{b:02x}")).collect();
        println!("W {name:<14}: {}", hex.join(" "));
        println!("R {name:<14}: {}", rhex.join(" "));
    }
}
