//! Every frame type survives encode -> decode unchanged, as a single frame
//! and through the streaming decoder.

mod common;

use std::fmt::Debug;

use horton_protocol::{
    COMMAND_FRAME_MAX_WIRE_BYTES, CommandFrame, Decoder, DecoderStats, HELLO_FRAME_MAX_WIRE_BYTES,
    HELLO_REQUEST_FRAME_MAX_WIRE_BYTES, Hello, HostFrame, RobotFrame, SENSOR_FRAME_MAX_WIRE_BYTES,
    SensorFrame, WireFrame, decode_frame, frame_type,
};
use proptest::prelude::*;

fn round_trip<F: WireFrame + PartialEq + Debug>(frame: F, wire_bytes: usize) {
    let wire = frame.to_wire();
    assert_eq!(wire.len(), wire_bytes);
    assert_eq!(wire.last(), Some(&0));
    assert!(!wire[..wire.len() - 1].contains(&0), "COBS left a zero");
    assert_eq!(decode_frame::<F>(&wire[..wire.len() - 1]).unwrap(), frame);

    let mut decoder = Decoder::<F>::new();
    decoder.push(&wire);
    assert_eq!(decoder.next_frame().as_ref(), Some(&frame));
    assert_eq!(decoder.next_frame(), None);
    assert_eq!(
        decoder.stats(),
        DecoderStats {
            frames_ok: 1,
            ..Default::default()
        }
    );
    assert_eq!(decoder.pending_len(), 0);
}

#[test]
fn each_kind_with_fixed_values() {
    round_trip(
        RobotFrame::Hello(Hello::new(20, 10)),
        HELLO_FRAME_MAX_WIRE_BYTES,
    );
    let t = [25.0, -3.5, f32::NAN, 500.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0];
    let sensor = SensorFrame::from_readings(9, u32::MAX, &t, &[1.0, -1.0, 0.0, 90.0, f32::NAN]);
    round_trip(RobotFrame::Sensor(sensor), SENSOR_FRAME_MAX_WIRE_BYTES);
    round_trip(HostFrame::HelloRequest, HELLO_REQUEST_FRAME_MAX_WIRE_BYTES);
    let cmd = CommandFrame::from_duty(77, &[0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 1.0]);
    round_trip(HostFrame::Command(cmd), COMMAND_FRAME_MAX_WIRE_BYTES);
    round_trip(
        HostFrame::Command(CommandFrame::zero(0)),
        COMMAND_FRAME_MAX_WIRE_BYTES,
    );
}

#[test]
fn the_decoded_sensor_frame_keeps_readings_and_validity() {
    let t = [25.0, -3.5, f32::NAN, 500.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0];
    let sent = SensorFrame::from_readings(9, 1, &t, &[1.5, -1.0, 0.0, 90.0, f32::NAN]);
    let wire = RobotFrame::Sensor(sent).to_wire();
    let Ok(RobotFrame::Sensor(got)) = decode_frame::<RobotFrame>(&wire[..wire.len() - 1]) else {
        panic!("not a sensor frame");
    };
    let tc = got.temperature_c();
    assert_eq!(tc[0], 25.0);
    assert_eq!(tc[1], -3.5);
    assert!(tc[2].is_nan() && !got.temp_valid(2));
    assert_eq!(
        tc[3], 327.67,
        "saturated, still valid, out of any sensor range"
    );
    assert_eq!(got.alpha_deg()[0], 1.5);
    assert!(got.alpha_deg()[4].is_nan());
}

#[test]
fn type_bytes_are_distinct_and_on_the_wire() {
    let codes = [
        frame_type::HELLO,
        frame_type::SENSOR,
        frame_type::HELLO_REQUEST,
        frame_type::COMMAND,
    ];
    for (i, a) in codes.iter().enumerate() {
        for b in &codes[i + 1..] {
            assert_ne!(a, b);
        }
    }
    let s = SensorFrame::from_readings(0, 0, &[0.0; 10], &[0.0; 5]);
    assert_eq!(RobotFrame::Sensor(s).frame_type(), frame_type::SENSOR);
    assert_eq!(
        RobotFrame::Hello(Hello::new(1, 1)).frame_type(),
        frame_type::HELLO
    );
    assert_eq!(
        HostFrame::HelloRequest.frame_type(),
        frame_type::HELLO_REQUEST
    );
    assert_eq!(
        HostFrame::Command(CommandFrame::zero(0)).frame_type(),
        frame_type::COMMAND
    );
}

proptest! {
    #[test]
    fn any_hello(h in common::hello()) {
        round_trip(RobotFrame::Hello(h), HELLO_FRAME_MAX_WIRE_BYTES);
    }

    #[test]
    fn any_sensor(s in common::sensor()) {
        round_trip(RobotFrame::Sensor(s), SENSOR_FRAME_MAX_WIRE_BYTES);
    }

    #[test]
    fn any_command(c in common::command()) {
        round_trip(HostFrame::Command(c), COMMAND_FRAME_MAX_WIRE_BYTES);
    }

    #[test]
    fn any_sensor_from_float_readings(
        seq in any::<u32>(),
        time in any::<u32>(),
        t in proptest::array::uniform10(proptest::num::f32::ANY),
        a in proptest::array::uniform5(proptest::num::f32::ANY),
    ) {
        let s = SensorFrame::from_readings(seq, time, &t, &a);
        let wire = RobotFrame::Sensor(s).to_wire();
        let got = decode_frame::<RobotFrame>(&wire[..wire.len() - 1]).unwrap();
        prop_assert_eq!(got, RobotFrame::Sensor(s));
        let tc = s.temperature_c();
        for i in 0..10 {
            // NaN stays NaN; anything else is within half a step, or saturated.
            if t[i].is_nan() {
                prop_assert!(tc[i].is_nan());
            } else if t[i].abs() <= 327.67 {
                prop_assert!((tc[i] as f64 - t[i] as f64).abs() <= 0.005 + 1e-4);
            } else {
                prop_assert_eq!(tc[i].abs(), 327.67);
            }
        }
        let ad = s.alpha_deg();
        for j in 0..5 {
            if a[j].is_finite() && a[j].abs() <= 327.67 {
                prop_assert!((ad[j] as f64 - a[j] as f64).abs() <= 0.005 + 1e-4);
            } else if !(a[j].is_finite() && a[j].abs() < 327.68) {
                prop_assert!(ad[j].is_nan());
            }
        }
    }
}
