//! The driver's decisions with time passed in: a scripted robot's bytes in,
//! the host frames, samples and events out.

use horton_config::AngleRule;
use horton_driver_core::{Driver, Event, Link, Outbox, Publisher, Settings};
use horton_msgs::{LIMB_COUNT, SMA_COUNT, SafeCommand};
use horton_protocol::{
    CommandFrame, Decoder, Hello, HostFrame, RobotFrame, SensorFrame, WireFrame,
};

const MS: u64 = 1_000_000;
const SUPERVISOR: Publisher = Publisher {
    id: 7,
    pid: Some(1000),
};
const ROGUE: Publisher = Publisher {
    id: 9,
    pid: Some(666),
};

fn settings() -> Settings {
    Settings {
        protocol_version: horton_protocol::PROTOCOL_VERSION,
        hold_ms: 20,
        period_ns: 10 * MS,
        keepalive_ns: 15 * MS,
        sensor_age_max_ns: 20 * MS,
        hello_timeout_ns: 1000 * MS,
        hello_retry_ns: 200 * MS,
        reconnect_backoff_ns: 200 * MS,
        clock_drift_max_ppm: 5000.0,
        clock_jump_max_ns: 5 * MS,
        angle: AngleRule::ConstantCurvature,
        onboard: None,
    }
}

/// Protocol 2 with the supervisor's models: the driver sends the model frame.
fn settings_with_model() -> Settings {
    let m = horton_safety::ThermalModel::from_physical(3.0, 25.0, 160.0, 0.01);
    Settings {
        onboard: Some((
            Box::new([m; SMA_COUNT]),
            horton_safety::SupervisorLimits::default(),
        )),
        ..settings()
    }
}

fn sensor_with_model_bit(seq: u32, mcu_time_us: u32, held: bool) -> Vec<u8> {
    let mut f =
        SensorFrame::from_readings(seq, mcu_time_us, &[30.0; SMA_COUNT], &[0.0; LIMB_COUNT]);
    if held {
        f.valid |= horton_protocol::SENSOR_MODEL_HELD_BIT;
    }
    RobotFrame::Sensor(f).to_wire()
}

fn models_in(tx: &[u8]) -> Vec<horton_protocol::ModelFrame> {
    host_frames(tx)
        .into_iter()
        .filter_map(|f| match f {
            HostFrame::Model(m) => Some(*m),
            _ => None,
        })
        .collect()
}

#[test]
fn protocol_2_sends_the_model_frame_after_the_hello_and_again_until_the_robot_holds_it() {
    let mut d = Driver::new(settings_with_model());
    let mut out = Outbox::default();
    d.on_port_opened(0, &mut out);
    out.clear();
    d.on_bytes(MS, &hello(20), &mut out);
    let sent = models_in(&out.tx);
    assert_eq!(sent.len(), 1, "one model frame right after the hello");
    // Built at the robot's period (10 ms in its hello): a 20 ms horizon.
    assert_eq!(sent[0].horizon_ms, 20);
    let want = horton_protocol::ModelFrame::from_supervisor(
        &[horton_safety::ThermalModel::from_physical(3.0, 25.0, 160.0, 0.01); SMA_COUNT],
        &horton_safety::SupervisorLimits::default(),
        10,
    )
    .unwrap();
    assert_eq!(sent[0], want);
    out.clear();
    // A sensor frame without bit 15 within the retry interval: no resend yet.
    d.on_bytes(100 * MS, &sensor_with_model_bit(0, 0, false), &mut out);
    assert!(models_in(&out.tx).is_empty());
    assert!(!d.robot_holds_model());
    // Past it (200 ms): sent again.
    d.on_bytes(
        201 * MS,
        &sensor_with_model_bit(1, 100_000, false),
        &mut out,
    );
    assert_eq!(models_in(&out.tx).len(), 1, "resent");
    out.clear();
    // The robot says it holds it: nothing more.
    d.on_bytes(500 * MS, &sensor_with_model_bit(2, 400_000, true), &mut out);
    assert!(d.robot_holds_model());
    assert!(models_in(&out.tx).is_empty());
    // A reboot loses it: sent at once.
    d.on_bytes(600 * MS, &hello(20), &mut out);
    assert!(out.events.contains(&Event::Rebooted));
    assert_eq!(models_in(&out.tx).len(), 1, "sent again after the reboot");
}

#[test]
fn a_version_1_robot_is_refused_by_a_version_2_config_with_the_way_out() {
    let mut d = Driver::new(settings_with_model());
    let mut out = Outbox::default();
    d.on_port_opened(0, &mut out);
    let mut wire = Vec::new();
    horton_protocol::write_wire_with_version(&RobotFrame::Hello(Hello::new(20, 10)), 1, &mut wire);
    d.on_bytes(MS, &wire, &mut out);
    d.advance_to(1000 * MS, &mut out);
    assert!(
        matches!(&out.events[..], [Event::Refused(why)]
            if why.contains("version 1") && why.contains("robot.protocol_version = 1")),
        "{:?}",
        out.events
    );
}

#[test]
fn a_version_1_config_drives_a_version_1_robot_without_a_model_frame() {
    let mut d = Driver::new(Settings {
        protocol_version: 1,
        ..settings()
    });
    let mut out = Outbox::default();
    d.on_port_opened(0, &mut out);
    let mut wire = Vec::new();
    let mut h = Hello::new(20, 10);
    h.protocol_version = 1;
    horton_protocol::write_wire_with_version(&RobotFrame::Hello(h), 1, &mut wire);
    d.on_bytes(MS, &wire, &mut out);
    assert_eq!(d.link(), Link::Up, "{:?}", out.events);
    // Everything it wrote carries version byte 1, and no model frame.
    let mut dec = Decoder::<HostFrame>::with_version(1);
    let mut frames = Vec::new();
    dec.feed(&out.tx, |f| frames.push(f));
    assert_eq!(frames, [HostFrame::HelloRequest]);
    assert_eq!(dec.stats().rejected(), 0);
}

fn hello(hold_ms: u16) -> Vec<u8> {
    RobotFrame::Hello(Hello::new(hold_ms, 10)).to_wire()
}

fn sensor(seq: u32, mcu_time_us: u32) -> Vec<u8> {
    RobotFrame::Sensor(SensorFrame::from_readings(
        seq,
        mcu_time_us,
        &[30.0; SMA_COUNT],
        &[10.0; LIMB_COUNT],
    ))
    .to_wire()
}

fn host_frames(tx: &[u8]) -> Vec<HostFrame> {
    let mut d = Decoder::<HostFrame>::new();
    let mut v = Vec::new();
    d.feed(tx, |f| v.push(f));
    v
}

fn cmd(sensor_seq: u64, duty: f32) -> SafeCommand {
    SafeCommand {
        seq: sensor_seq,
        stamp_ns: 0,
        sensor_seq,
        duty: [duty; SMA_COUNT],
        u_max: [1.0; SMA_COUNT],
        requested: [duty; SMA_COUNT],
        limited: 0,
        faults: 0,
    }
}

fn nonzero_commands(frames: &[HostFrame]) -> Vec<CommandFrame> {
    frames
        .iter()
        .filter_map(|f| match f {
            HostFrame::Command(c) if c.duty_counts != [0; SMA_COUNT] => Some(*c),
            _ => None,
        })
        .collect()
}

fn zero_commands(frames: &[HostFrame]) -> usize {
    frames
        .iter()
        .filter(|f| matches!(f, HostFrame::Command(c) if c.duty_counts == [0; SMA_COUNT]))
        .count()
}

/// A driver connected at t = 1 s, the launcher's supervisor known.
fn connected() -> (Driver, Outbox) {
    let mut d = Driver::new(settings());
    let mut out = Outbox::default();
    assert!(d.wants_port(0));
    d.on_port_opened(1000 * MS, &mut out);
    assert_eq!(host_frames(&out.tx), [HostFrame::HelloRequest]);
    d.on_bytes(1001 * MS, &hello(20), &mut out);
    assert_eq!(
        out.events,
        [Event::Connected {
            hold_ms: 20,
            period_ms: 10
        }]
    );
    assert_eq!(d.link(), Link::Up);
    d.set_supervisor_pid(1001 * MS, Some(1000));
    out.clear();
    (d, out)
}

#[test]
fn a_robot_with_another_version_or_hold_is_refused() {
    let mut d = Driver::new(settings());
    let mut out = Outbox::default();
    d.on_port_opened(0, &mut out);
    d.on_bytes(MS, &hello(50), &mut out);
    assert!(
        matches!(&out.events[..], [Event::Refused(why)] if why.contains("50 ms") && why.contains("hold_s")),
        "{:?}",
        out.events
    );

    let mut d = Driver::new(settings());
    let mut out = Outbox::default();
    d.on_port_opened(0, &mut out);
    let mut h = Hello::new(20, 10);
    h.protocol_version = 9;
    d.on_bytes(MS, &RobotFrame::Hello(h).to_wire(), &mut out);
    assert!(
        matches!(&out.events[..], [Event::Refused(why)] if why.contains("version 9")),
        "{:?}",
        out.events
    );
}

#[test]
fn frames_of_another_version_then_silence_are_refused_at_the_timeout() {
    let mut d = Driver::new(settings());
    let mut out = Outbox::default();
    d.on_port_opened(0, &mut out);
    let mut wire = Vec::new();
    horton_protocol::write_wire_with_version(&RobotFrame::Hello(Hello::new(20, 10)), 3, &mut wire);
    d.on_bytes(MS, &wire, &mut out);
    assert!(out.events.is_empty(), "a bad-version frame is not a hello");
    d.advance_to(1000 * MS, &mut out);
    assert!(
        matches!(&out.events[..], [Event::Refused(why)] if why.contains("version 3")),
        "{:?}",
        out.events
    );
}

#[test]
fn no_hello_retries_after_the_backoff_and_says_so_once() {
    let mut d = Driver::new(settings());
    let mut out = Outbox::default();
    d.on_port_opened(0, &mut out);
    d.advance_to(199 * MS, &mut out);
    assert_eq!(host_frames(&out.tx).len(), 1, "one hello request so far");
    d.advance_to(200 * MS, &mut out);
    assert_eq!(host_frames(&out.tx).len(), 2, "asks again after 200 ms");
    d.advance_to(1000 * MS, &mut out);
    assert!(out.close_port);
    assert!(matches!(&out.events[..], [Event::Retrying(why)] if why.contains("no hello")));
    assert!(!d.wants_port(1199 * MS));
    assert!(d.wants_port(1200 * MS), "retries after the backoff");
    out.clear();
    d.on_port_opened(1200 * MS, &mut out);
    d.advance_to(2200 * MS, &mut out);
    assert!(out.close_port && out.events.is_empty(), "said once");
    out.clear();
    d.on_open_failed(2400 * MS, "cannot open".into(), &mut out);
    assert!(out.events.is_empty() && !d.wants_port(2500 * MS) && d.wants_port(2600 * MS));
}

#[test]
fn samples_are_stamped_on_the_robots_clock_and_numbered_across_the_run() {
    let (mut d, mut out) = connected();
    for k in 0..5u32 {
        d.on_bytes(
            1010 * MS + u64::from(k) * 10 * MS,
            &sensor(k, 5_000 + k * 10_000),
            &mut out,
        );
    }
    let seqs: Vec<u64> = out.samples.iter().map(|s| s.seq).collect();
    assert_eq!(seqs, [0, 1, 2, 3, 4]);
    for (k, s) in out.samples.iter().enumerate() {
        let decode = 1010 * MS + k as u64 * 10 * MS;
        assert!(s.stamp_ns <= decode && decode - s.stamp_ns <= 3 * MS);
        assert_eq!(s.mcu_time_us, 5_000 + k as u64 * 10_000);
        assert_eq!(s.mcu_seq, k as u32);
        assert_eq!(s.angle_deg, [5.0; LIMB_COUNT], "theta = alpha / 2");
    }
}

#[test]
fn a_fresh_answer_is_written_once_then_keepalive_zeros_never_a_repeat() {
    let (mut d, mut out) = connected();
    d.on_bytes(1010 * MS, &sensor(0, 0), &mut out);
    d.on_safe_cmd(cmd(0, 0.5), SUPERVISOR, &mut out);
    d.advance_to(1012 * MS, &mut out);
    // The same command again (a duplicate delivery) changes nothing.
    d.on_safe_cmd(cmd(0, 0.5), SUPERVISOR, &mut out);
    d.advance_to(1013 * MS, &mut out);
    let frames = host_frames(&out.tx);
    assert_eq!(nonzero_commands(&frames).len(), 1);
    assert_eq!(zero_commands(&frames), 0, "no zero before keepalive_s");
    assert_eq!(d.next_wake_ns(), 1027 * MS);
    d.advance_to(1027 * MS, &mut out);
    d.advance_to(1042 * MS, &mut out);
    let frames = host_frames(&out.tx);
    assert_eq!(nonzero_commands(&frames).len(), 1, "never repeated");
    assert_eq!(zero_commands(&frames), 2, "a zero every keepalive_s");
    assert_eq!(d.keepalive_total(), 2);
}

#[test]
fn answers_to_samples_older_than_the_age_limit_are_not_written() {
    let (mut d, mut out) = connected();
    d.on_bytes(1010 * MS, &sensor(0, 0), &mut out);
    let stamp = out.samples[0].stamp_ns;
    d.on_safe_cmd(cmd(0, 1.0), SUPERVISOR, &mut out);
    d.advance_to(stamp + 20 * MS + 1, &mut out);
    assert!(nonzero_commands(&host_frames(&out.tx)).is_empty());
    assert_eq!(d.counters().stale_at_write, 1);
}

/// Issue 7: frames held back 100 ms and then delivered at once are stale on
/// the robot's clock; the supervisor's answers to them are not written.
#[test]
fn frames_held_back_100_ms_then_delivered_at_once_are_stale_and_get_zeros() {
    let (mut d, mut out) = connected();
    let t0 = 1010 * MS;
    // One second of prompt frames (4 ms on the wire), each answered.
    for k in 0..100u64 {
        let t = t0 + k * 10 * MS;
        d.on_bytes(t + 4 * MS, &sensor(k as u32, (k * 10_000) as u32), &mut out);
        let seq = out.samples.last().unwrap().seq;
        d.on_safe_cmd(cmd(seq, 0.5), SUPERVISOR, &mut out);
        d.advance_to(t + 5 * MS, &mut out);
    }
    assert_eq!(nonzero_commands(&host_frames(&out.tx)).len(), 100);
    out.clear();
    // Frames 100..=109 are measured on time but all arrive together at 110's time.
    let burst_ns = t0 + 110 * 10 * MS + 4 * MS;
    let mut burst = Vec::new();
    for k in 100..110u64 {
        burst.extend(sensor(k as u32, (k * 10_000) as u32));
    }
    d.on_bytes(burst_ns, &burst, &mut out);
    assert_eq!(out.samples.len(), 10);
    for (i, s) in out.samples.iter().enumerate() {
        let held_ns = (10 - i as u64) * 10 * MS;
        assert!(
            burst_ns - s.stamp_ns >= held_ns,
            "frame {i} of the burst is stamped {} ms old, it waited {} ms",
            (burst_ns - s.stamp_ns) / MS,
            held_ns / MS
        );
    }
    let stale: Vec<bool> = out
        .samples
        .iter()
        .map(|s| burst_ns - s.stamp_ns > 20 * MS)
        .collect();
    assert!(stale[..9].iter().all(|&s| s), "{stale:?}");
    assert_eq!(d.counters().stale_on_arrival, 9);
    // The supervisor answers every sample of the burst at once: none is written.
    let seqs: Vec<u64> = out.samples.iter().map(|s| s.seq).collect();
    for &seq in &seqs[..9] {
        d.on_safe_cmd(cmd(seq, 1.0), SUPERVISOR, &mut out);
        d.advance_to(burst_ns + MS, &mut out);
    }
    let frames = host_frames(&out.tx);
    assert!(
        nonzero_commands(&frames).is_empty(),
        "stale answers written"
    );
    assert_eq!(d.counters().stale_at_write, 9);
    // Frames held back that long carry no fresh answer: the keep-alive zeros.
    d.advance_to(burst_ns + 20 * MS, &mut out);
    assert!(zero_commands(&host_frames(&out.tx)) >= 1);
}

#[test]
fn a_robot_clock_stepping_back_is_a_fault_zeros_and_a_new_connection() {
    let (mut d, mut out) = connected();
    d.on_bytes(1010 * MS, &sensor(0, 500_000), &mut out);
    d.on_bytes(1020 * MS, &sensor(1, 510_000), &mut out);
    out.clear();
    d.on_bytes(1030 * MS, &sensor(2, 100_000), &mut out);
    assert!(out.samples.is_empty(), "the faulty frame is not published");
    assert_eq!(zero_commands(&host_frames(&out.tx)), 1, "zeros at once");
    assert!(out.close_port);
    assert!(
        matches!(&out.events[..], [Event::LinkLost(why)] if why.contains("stepped back")),
        "{:?}",
        out.events
    );
    assert_eq!(d.counters().clock_faults, 1);
    assert!(d.wants_port(1230 * MS), "reconnects after the backoff");
}

#[test]
fn a_robot_clock_jumping_ahead_is_a_fault() {
    let (mut d, mut out) = connected();
    // Past the clock map's warm-up: 1.5 s of prompt frames.
    for k in 0..150u32 {
        d.on_bytes(
            1010 * MS + u64::from(k) * 10 * MS,
            &sensor(k, k * 10_000),
            &mut out,
        );
    }
    assert!(!out.close_port);
    // 10 ms later on the host, 1 s later on the robot.
    d.on_bytes(2510 * MS, &sensor(150, 2_500_000), &mut out);
    assert!(
        matches!(out.events.last(), Some(Event::LinkLost(why)) if why.contains("ahead")),
        "{:?}",
        out.events
    );
    assert_eq!(d.counters().clock_faults, 1);
}

#[test]
fn only_the_launchers_supervisor_is_obeyed() {
    let (mut d, mut out) = connected();
    d.on_bytes(1010 * MS, &sensor(0, 0), &mut out);
    d.on_safe_cmd(cmd(0, 1.0), ROGUE, &mut out);
    d.advance_to(1011 * MS, &mut out);
    d.on_bytes(1020 * MS, &sensor(1, 10_000), &mut out);
    d.on_safe_cmd(cmd(1, 1.0), ROGUE, &mut out);
    d.advance_to(1021 * MS, &mut out);
    d.advance_to(1030 * MS, &mut out);
    let frames = host_frames(&out.tx);
    assert!(
        nonzero_commands(&frames).is_empty(),
        "the rogue's duty was written"
    );
    assert!(zero_commands(&frames) >= 1, "keep-alive zeros instead");
    let reports = out
        .events
        .iter()
        .filter(|e| matches!(e, Event::ForeignPublisher { publisher, supervisor_pid: Some(1000) } if *publisher == ROGUE))
        .count();
    assert_eq!(reports, 1, "reported once: {:?}", out.events);
    assert_eq!(d.counters().foreign_samples, 2);
    // The supervisor's answer to the same sample still counts.
    out.clear();
    d.on_bytes(1040 * MS, &sensor(2, 30_000), &mut out);
    d.on_safe_cmd(cmd(2, 0.25), SUPERVISOR, &mut out);
    d.on_safe_cmd(cmd(2, 1.0), ROGUE, &mut out);
    d.advance_to(1041 * MS, &mut out);
    let written = nonzero_commands(&host_frames(&out.tx));
    assert_eq!(written.len(), 1);
    assert_eq!(
        written[0].duty_counts, [2500; SMA_COUNT],
        "the supervisor's duty"
    );
}

#[test]
fn answers_to_samples_of_an_earlier_connection_or_before_a_reboot_are_not_written() {
    let (mut d, mut out) = connected();
    d.on_bytes(1010 * MS, &sensor(0, 0), &mut out);
    d.on_link_lost(1011 * MS, "read failed".into(), &mut out);
    assert!(out.close_port);
    d.on_port_opened(1300 * MS, &mut out);
    d.on_bytes(1301 * MS, &hello(20), &mut out);
    d.on_safe_cmd(cmd(0, 1.0), SUPERVISOR, &mut out);
    d.advance_to(1302 * MS, &mut out);
    assert!(nonzero_commands(&host_frames(&out.tx)).is_empty());

    // An unasked hello (a reboot) also forgets the samples before it.
    out.clear();
    d.on_bytes(1310 * MS, &sensor(0, 0), &mut out);
    let seq = out.samples[0].seq;
    d.on_bytes(1311 * MS, &hello(20), &mut out);
    assert_eq!(out.events, [Event::Rebooted]);
    d.on_safe_cmd(cmd(seq, 1.0), SUPERVISOR, &mut out);
    d.advance_to(1312 * MS, &mut out);
    assert!(nonzero_commands(&host_frames(&out.tx)).is_empty());
    // A reboot into another hold time ends the connection.
    d.on_bytes(1320 * MS, &hello(40), &mut out);
    assert!(out.close_port);
    assert!(matches!(out.events.last(), Some(Event::LinkLost(why)) if why.contains("rebooted")));
}

#[test]
fn stopping_sends_zero_and_stats_count_across_connections() {
    let (mut d, mut out) = connected();
    d.on_bytes(1010 * MS, &sensor(0, 0), &mut out);
    d.on_bytes(1011 * MS, &[1, 2, 3, 0], &mut out);
    d.on_link_lost(1012 * MS, "gone".into(), &mut out);
    d.on_port_opened(1300 * MS, &mut out);
    d.on_bytes(1301 * MS, &hello(20), &mut out);
    d.on_bytes(1310 * MS, &sensor(1, 0), &mut out);
    let s = d.stats(1320 * MS);
    assert_eq!(
        (s.frames_ok_total, s.malformed_total + s.bad_crc_total),
        (4, 1)
    );
    assert_eq!((s.cycles_total, s.link_up, s.stamp_ns), (2, 1, 1320 * MS));
    assert_eq!(d.stats(1330 * MS).seq, s.seq + 1);
    out.clear();
    d.on_stop(&mut out);
    assert_eq!(zero_commands(&host_frames(&out.tx)), 1);
}
