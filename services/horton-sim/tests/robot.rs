//! The robot's behaviour with time passed in: frames, the hold, command
//! timing, faults, catch-up and resume. No clock, no pty.
//!
//! Most tests make their point on an ideal robot (exact plant, perfect
//! sensors, instant link: [`config`]) speaking protocol 1, so that its own
//! bound does not enter (frames here are version 1: [`V1`]); the realistic
//! default profile has its own tests at the end, and protocol 2's onboard
//! bound its own tests too.

use std::path::Path;

use horton_config::{Config, PerWire};
use horton_msgs::{LIMB_COUNT, SMA_COUNT};
use horton_plant::{Plant, SensorModel};
use horton_protocol::{
    CommandFrame, Decoder, FIXED_INVALID, HostFrame, ModelFrame, RobotFrame, SensorFrame,
    WireBound, write_wire_with_version,
};

/// Host frames as version 1 bytes (the robot of [`config`] speaks 1).
trait V1 {
    fn to_wire(&self) -> Vec<u8>;
}
impl V1 for HostFrame {
    fn to_wire(&self) -> Vec<u8> {
        let mut out = Vec::new();
        write_wire_with_version(self, 1, &mut out);
        out
    }
}

fn v2_wire(frame: &HostFrame) -> Vec<u8> {
    horton_protocol::WireFrame::to_wire(frame)
}
use horton_sim::faults::{SensorFault, SensorFaultEffect};
use horton_sim::truth::TruthRow;
use horton_sim::{Outbox, Robot, RobotSettings, plant_params};

const MS: u64 = 1_000_000;
/// The robot starts 1 s into the run, its clock (boot) 0.5 s before that.
const RUN_START: u64 = 100_000 * MS;
const BOOT: u64 = 100_500 * MS;
const START: u64 = 101_000 * MS;

fn default_config() -> Config {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/horton.toml");
    horton_config::load(&path).expect("the default config loads")
}

/// The default config with an ideal `[sim]`: the plant is the model, the
/// sensors are perfect, the link is instant.
fn config() -> Config {
    let mut c = default_config();
    c.robot.protocol_version = 1;
    c.sim.make_ideal();
    c.sim.serial_timing = false;
    c.sim.usb_latency_max_s = 0.0;
    c
}

fn settings() -> RobotSettings {
    RobotSettings::from_config(&config(), RUN_START, BOOT).unwrap()
}

fn robot_with(s: RobotSettings) -> Robot {
    Robot::new(plant_params(&config()), s, START, None).unwrap()
}

fn robot() -> Robot {
    robot_with(settings())
}

/// Each wire's unpowered equilibrium in the config (about, not exactly, 25 C).
fn ambient_c(wire: usize) -> f64 {
    plant_params(&config()).wires[wire]
        .true_thermal()
        .ambient_c()
}

/// As the shell drives it: one wake-up per sensor frame.
fn advance_in_periods(r: &mut Robot, until_ns: u64, out: &mut Outbox) {
    while r.next_wake_ns() <= until_ns {
        r.advance_to(r.next_wake_ns(), out);
    }
    r.advance_to(until_ns, out);
}

fn frames(tx: &[u8]) -> Vec<RobotFrame> {
    let mut d = Decoder::<RobotFrame>::with_version(1);
    let mut got = Vec::new();
    d.feed(tx, |f| got.push(f));
    got
}

fn sensors(tx: &[u8]) -> Vec<SensorFrame> {
    frames(tx)
        .into_iter()
        .filter_map(|f| match f {
            RobotFrame::Sensor(s) => Some(s),
            RobotFrame::Hello(_) => None,
        })
        .collect()
}

fn command(duty: [f32; SMA_COUNT]) -> Vec<u8> {
    HostFrame::Command(CommandFrame::from_duty(1, &duty)).to_wire()
}

fn wire0(u: f32) -> [f32; SMA_COUNT] {
    let mut d = [0.0; SMA_COUNT];
    d[0] = u;
    d
}

#[test]
fn boot_sends_a_delimiter_then_the_hello() {
    let mut r = robot();
    let mut out = Outbox::default();
    r.boot(&mut out);
    assert_eq!(out.tx[0], 0, "an idle delimiter first");
    match frames(&out.tx)[..] {
        [RobotFrame::Hello(h)] => {
            assert_eq!(h.protocol_version, 1, "the config's version");
            assert_eq!((h.sma_count, h.limb_count), (10, 5));
            assert_eq!((h.hold_ms, h.period_ms), (20, 10));
        }
        ref other => panic!("expected one hello, got {other:?}"),
    }
}

#[test]
fn a_hello_request_is_answered_at_once() {
    let mut r = robot();
    let mut out = Outbox::default();
    r.receive(START + 3 * MS, &HostFrame::HelloRequest.to_wire(), &mut out);
    let hellos = frames(&out.tx)
        .into_iter()
        .filter(|f| matches!(f, RobotFrame::Hello(_)))
        .count();
    assert_eq!(hellos, 1);
    assert_eq!(r.counters().hellos_sent, 1);
    assert_eq!(r.decoder_stats().frames_ok, 1);
}

#[test]
fn sensor_frames_every_period_on_the_robots_clock_and_rows_every_step() {
    let mut r = robot();
    let mut out = Outbox::default();
    advance_in_periods(&mut r, START + 100 * MS, &mut out);
    let s = sensors(&out.tx);
    assert_eq!(s.len(), 11, "frames at 0, 10, ..., 100 ms");
    for (k, f) in s.iter().enumerate() {
        assert_eq!(f.seq, k as u32);
        assert_eq!(
            f.mcu_time_us,
            ((START - BOOT) / 1000) as u32 + 10_000 * k as u32
        );
        assert_eq!(f.valid, horton_protocol::SENSOR_VALID_MASK);
        for t in f.temperature_c() {
            assert!((t - 25.0).abs() < 0.011, "ambient, got {t}");
        }
    }
    assert_eq!(out.rows.len(), 101);
    for (k, row) in out.rows.iter().enumerate() {
        assert_eq!(row.mono_ns, START + k as u64 * MS);
        assert!(
            (row.time_s - (1.0 + k as f64 * 1e-3)).abs() < 1e-9,
            "run time"
        );
        assert_eq!(row.duty, [0.0; SMA_COUNT], "nothing commanded yet");
    }
    // The frame carries the tip angle alpha = 2 theta of the true bend.
    let last = s.last().unwrap().alpha_deg();
    let theta = out.rows.last().unwrap().angles_deg;
    for j in 0..LIMB_COUNT {
        assert!((last[j] as f64 - 2.0 * theta[j]).abs() < 0.011, "limb {j}");
    }
    assert_eq!(r.next_wake_ns(), START + 110 * MS);
    assert_eq!(r.next_event_ns(), START + 101 * MS);
}

#[test]
fn a_command_is_applied_when_it_arrives_and_zeroed_by_the_hold() {
    let mut r = robot();
    let mut out = Outbox::default();
    let at = START + 5 * MS + 300_000;
    r.receive(at, &command(wire0(1.0)), &mut out);
    assert_eq!(r.duty()[0], 1.0);
    r.advance_to(START + 60 * MS, &mut out);
    let rows = &out.rows;
    let on: Vec<&TruthRow> = rows.iter().filter(|r| r.duty[0] > 0.0).collect();
    let first_on = on.first().unwrap().mono_ns;
    let last_on = on.last().unwrap().mono_ns;
    assert_eq!(first_on, START + 6 * MS, "the first boundary after arrival");
    // Zero at every boundary at or after arrival + hold, on at every one before
    // it but the last (the hold never outlasts hold_ms).
    for row in rows {
        let held = row.mono_ns >= first_on && row.mono_ns + MS <= at + 20 * MS;
        assert_eq!(
            row.duty[0] == 1.0,
            held,
            "row at {} ns",
            row.mono_ns - START
        );
        assert!(row.duty[1..].iter().all(|&u| u == 0.0));
    }
    assert_eq!(last_on, START + 24 * MS);
    assert_eq!(r.counters().hold_expiries, 1);
    // The wire heated while held, then cools.
    let t = |ns: u64| rows.iter().find(|r| r.mono_ns == ns).unwrap().temps_c[0];
    assert!(t(START + 25 * MS) > t(START + 5 * MS) + 0.5);
    assert!(t(START + 60 * MS) < t(START + 25 * MS));
    assert!((t(START + 60 * MS) - 25.0) > 0.1);
    assert!(
        rows.iter()
            .all(|r| (r.temps_c[1] - ambient_c(1)).abs() < 1e-9)
    );
}

#[test]
fn a_late_command_heats_only_for_the_time_it_is_really_held() {
    // The same command, on a boundary or 0.25 ms before the next one: the
    // late one's rise over that step is a quarter of the whole step's.
    let rise = |offset_ns: u64| {
        let mut r = robot();
        let mut out = Outbox::default();
        r.receive(START + 10 * MS + offset_ns, &command(wire0(1.0)), &mut out);
        r.advance_to(START + 11 * MS, &mut out);
        out.rows.last().unwrap().temps_c[0] - 25.0
    };
    let (whole, quarter) = (rise(0), rise(750_000));
    let (whole, quarter) = (whole + 25.0 - ambient_c(0), quarter + 25.0 - ambient_c(0));
    assert!(whole > 0.0);
    assert!(
        (quarter / whole - 0.25).abs() < 0.01,
        "{quarter} vs {whole}"
    );
}

#[test]
fn keep_alive_commands_hold_the_duty_without_gaps() {
    let mut r = robot();
    let mut out = Outbox::default();
    for k in 0..20 {
        r.receive(START + k * 10 * MS, &command(wire0(0.5)), &mut out);
    }
    r.advance_to(START + 190 * MS, &mut out);
    assert!(out.rows[1..].iter().all(|row| row.duty[0] == 0.5));
    assert_eq!(r.counters().commands_applied, 20);
    assert_eq!(r.counters().hold_expiries, 0);
}

#[test]
fn rejected_frames_are_not_commands() {
    let mut r = robot();
    let mut out = Outbox::default();
    // A payload bit flipped under a valid COBS framing: a CRC failure.
    let wire = command(wire0(1.0));
    let mut raw = Vec::new();
    horton_protocol::cobs::decode_into(&wire[..wire.len() - 1], &mut raw).unwrap();
    raw[4] ^= 0x01;
    let mut bad_crc = Vec::new();
    horton_protocol::cobs::encode_into(&raw, &mut bad_crc);
    bad_crc.push(0);
    r.receive(START + MS, &bad_crc, &mut out);
    // A count above full scale: refused whole.
    let mut over = CommandFrame::from_duty(2, &wire0(0.5));
    over.duty_counts[3] = 10_001;
    r.receive(
        START + 2 * MS,
        &HostFrame::Command(over).to_wire(),
        &mut out,
    );
    r.advance_to(START + 30 * MS, &mut out);
    assert!(out.rows.iter().all(|row| row.duty == [0.0; SMA_COUNT]));
    let st = r.decoder_stats();
    assert_eq!((st.frames_ok, st.bad_crc, st.malformed), (0, 1, 1));
    assert_eq!(r.counters().commands_applied, 0);
}

#[test]
fn delayed_commands_apply_late_and_in_order() {
    let mut s = settings();
    s.command_delay_max_ns = 20 * MS;
    let mut r = robot_with(s);
    let mut out = Outbox::default();
    // Duties 0.1, 0.2, ... 1.0, one every 10 ms (each refreshes the hold).
    let sent: Vec<(u64, f32)> = (1..=10)
        .map(|k| (START + k * 10 * MS, k as f32 / 10.0))
        .collect();
    for &(at, u) in &sent {
        r.receive(at, &command(wire0(u)), &mut out);
    }
    // What each command applies, after rounding down to counts.
    let sent: Vec<(u64, f32)> = sent
        .iter()
        .map(|&(at, u)| (at, CommandFrame::from_duty(0, &wire0(u)).duty()[0]))
        .collect();
    r.advance_to(START + 200 * MS, &mut out);
    assert!(r.delayed_commands() >= 5, "most draw a non-zero delay");
    // Each duty first shows at a boundary after its arrival and no later than
    // arrival + max delay + one step; the values rise in the order sent.
    let mut seen = Vec::new();
    for row in &out.rows {
        let u = row.duty[0] as f32;
        if u > 0.0 && seen.last() != Some(&u) {
            let &(at, _) = sent.iter().find(|&&(_, v)| v == u).expect("a sent duty");
            assert!(
                row.mono_ns > at && row.mono_ns <= at + 21 * MS,
                "{u} at {}",
                row.mono_ns - at
            );
            seen.push(u);
        }
    }
    assert!(seen.windows(2).all(|w| w[0] < w[1]), "{seen:?}");
    assert!(seen.len() >= 5, "{seen:?}");
}

#[test]
fn scripted_thermocouple_faults_show_in_the_frames_only() {
    let mut s = settings();
    let fault = |wire, effect| SensorFault {
        wire,
        start_s: 1.05,
        end_s: 1.15,
        effect,
    };
    s.sensor_faults = vec![
        fault(0, SensorFaultEffect::Frozen { flicker_c: 0.0 }),
        fault(1, SensorFaultEffect::Nan),
        fault(2, SensorFaultEffect::OutOfRange),
    ];
    let mut r = robot_with(s);
    let mut out = Outbox::default();
    // Heat wire 0 through the fault; run time is 1.0 s at START.
    let mut frames_seen = Vec::new();
    for k in 0..20 {
        r.receive(START + k * 10 * MS + MS, &command(wire0(1.0)), &mut out);
        r.advance_to(START + k * 10 * MS + 5 * MS, &mut out);
        frames_seen.extend(sensors(&out.tx));
        out.tx.clear();
    }
    let in_fault = |f: &&SensorFrame| {
        let t_s = 1.0 + (f.seq as f64) * 0.01;
        (1.05..1.15).contains(&t_s)
    };
    let during: Vec<&SensorFrame> = frames_seen.iter().filter(in_fault).collect();
    assert_eq!(during.len(), 10);
    for f in &during {
        assert_eq!(
            f.temperature_centi_c[0], during[0].temperature_centi_c[0],
            "frozen"
        );
        assert!(
            !f.temp_valid(1) && f.temperature_centi_c[1] == FIXED_INVALID,
            "NaN"
        );
        assert_eq!(f.temperature_c()[2], -100.0, "out of range");
        assert!(f.temp_valid(2));
    }
    let after = frames_seen.iter().find(|f| f.seq == 15).unwrap();
    assert!(after.temp_valid(1) && (after.temperature_c()[2] - 25.0).abs() < 0.011);
    assert!(
        after.temperature_c()[0] > during[0].temperature_c()[0] + 1.0,
        "thawed"
    );
    // The truth went on heating through the freeze.
    let truth = |ns: u64| out.rows.iter().find(|r| r.mono_ns == ns).unwrap().temps_c[0];
    assert!(truth(START + 145 * MS) > truth(START + 55 * MS) + 1.0);
}

#[test]
fn a_stall_is_caught_up_on_the_grid_with_one_frame_not_a_burst() {
    let mut r = robot();
    let mut out = Outbox::default();
    r.receive(START, &command(wire0(1.0)), &mut out);
    r.advance_to(START + 1000 * MS + 500_000, &mut out);
    assert_eq!(out.rows.len(), 1001);
    assert!(
        out.rows
            .windows(2)
            .all(|w| w[1].mono_ns - w[0].mono_ns == MS)
    );
    // The hold expired on time inside the stall.
    let last_on = out.rows.iter().rev().find(|r| r.duty[0] > 0.0).unwrap();
    assert_eq!(last_on.mono_ns, START + 19 * MS);
    // The frame sent at START, then only the one due last.
    assert_eq!(sensors(&out.tx).len(), 2, "no burst of stale frames");
    assert_eq!(r.counters().sensor_frames_skipped, 99);
}

#[test]
fn a_restarted_robot_resumes_the_plant_cooled_over_the_gap() {
    let hot = TruthRow {
        mono_ns: START - 1000 * MS,
        time_s: 0.0,
        temps_c: [80.0; SMA_COUNT],
        duty: [1.0; SMA_COUNT],
        angles_deg: [5.0; LIMB_COUNT],
    };
    let r = Robot::new(plant_params(&config()), settings(), START, Some(hot)).unwrap();
    assert_eq!(r.resumed_gap_ns(), Some(1000 * MS));
    let mut expect = Plant::new(plant_params(&config())).unwrap();
    expect.set_temps_c([80.0; SMA_COUNT]);
    expect.set_angles_deg([5.0; LIMB_COUNT]);
    expect.step(&[0.0; SMA_COUNT], 1.0, 0.0);
    for i in 0..SMA_COUNT {
        let t = r.plant().temps_c()[i];
        assert!(t < 80.0 && t > 60.0, "wire {i}: {t}");
        assert!((t - expect.temps_c()[i]).abs() < 1e-9);
    }
    assert_eq!(r.duty(), [0.0; SMA_COUNT], "outputs off after a reboot");

    // A row from the future (another boot) or too long ago is not resumed.
    for mono_ns in [START + MS, START - 61_000 * MS] {
        let row = TruthRow { mono_ns, ..hot };
        let r = Robot::new(plant_params(&config()), settings(), START, Some(row)).unwrap();
        assert_eq!(r.resumed_gap_ns(), None);
        assert!((r.plant().temps_c()[0] - ambient_c(0)).abs() < 1e-9);
    }
}

#[test]
fn bit_flips_at_rate_one_leave_no_frame_whole_in_either_direction() {
    let mut s = settings();
    s.bit_flip_rate = 1.0;
    let mut r = robot_with(s);
    let mut out = Outbox::default();
    for k in 0..10 {
        r.receive(START + k * MS, &command(wire0(1.0)), &mut out);
    }
    r.advance_to(START + 50 * MS, &mut out);
    assert_eq!(r.counters().commands_applied, 0);
    assert_eq!(r.decoder_stats().frames_ok, 0);
    assert!(r.decoder_stats().rejected() > 0);
    assert!(sensors(&out.tx).is_empty());
    let (tx, rx) = r.line_fault_counts();
    assert_eq!(tx.bits_flipped as usize, out.tx.len());
    assert_eq!(rx.bits_flipped, 10 * command(wire0(1.0)).len() as u64);
}

#[test]
fn garbage_between_frames_costs_at_most_the_frame_it_touches() {
    let mut s = settings();
    s.garbage_rate = 0.3;
    let mut r = robot_with(s);
    let mut out = Outbox::default();
    for k in 0..100 {
        r.receive(START + k * 10 * MS, &command(wire0(0.5)), &mut out);
    }
    r.advance_to(START + 1000 * MS, &mut out);
    let (tx, rx) = r.line_fault_counts();
    let got = sensors(&out.tx).len() as u64;
    let applied = r.counters().commands_applied;
    assert!(tx.garbage_runs > 10 && rx.garbage_runs > 10);
    assert!(
        got + tx.garbage_runs >= 101 && got < 101,
        "{got} frames, {tx:?}"
    );
    assert!(
        applied + rx.garbage_runs >= 100 && applied < 100,
        "{applied}, {rx:?}"
    );
}

#[test]
fn noise_is_seeded_and_stays_off_the_truth() {
    let run = |seed: u64| {
        let mut s = settings();
        s.sensors = SensorModel::with_temp_noise(0.5, seed);
        let mut r = robot_with(s);
        let mut out = Outbox::default();
        advance_in_periods(&mut r, START + 500 * MS, &mut out);
        assert!(
            out.rows
                .iter()
                .all(|row| (row.temps_c[0] - ambient_c(0)).abs() < 1e-9)
        );
        sensors(&out.tx)
            .iter()
            .map(|f| f.temperature_centi_c[0])
            .collect::<Vec<_>>()
    };
    let a = run(1);
    assert_eq!(a, run(1));
    assert_ne!(a, run(2));
    let mean = a.iter().map(|&c| c as f64 / 100.0).sum::<f64>() / a.len() as f64;
    assert!((mean - 25.0).abs() < 0.25, "{mean}");
    assert!(a.iter().any(|&c| c != 2500));
}

// ---- Serial timing, USB latency, the new sensor faults, the realistic profile.

use horton_protocol::{COMMAND_FRAME_MAX_WIRE_BYTES, SENSOR_FRAME_MAX_WIRE_BYTES};
use horton_sim::serial::LinkTiming;

fn timed(latency_max_ns: u64) -> RobotSettings {
    let mut s = settings();
    s.link = LinkTiming {
        baud: Some(115_200),
        latency_max_ns,
    };
    s
}

/// 10 bits per byte at 115200 baud, rounded up.
fn wire_ns(bytes: usize) -> u64 {
    (bytes as u64 * 10 * 1_000_000_000).div_ceil(115_200)
}

/// Wakes as the shell does (at `next_wake_ns`) until `until_ns`; returns
/// each sensor frame with the instant it reached the host.
fn timed_frames(r: &mut Robot, until_ns: u64) -> Vec<(SensorFrame, u64)> {
    let mut got = Vec::new();
    let mut d = Decoder::<RobotFrame>::with_version(1);
    let mut out = Outbox::default();
    while r.next_wake_ns() <= until_ns {
        let t = r.next_wake_ns();
        r.advance_to(t, &mut out);
        d.feed(&out.tx, |f| {
            if let RobotFrame::Sensor(s) = f {
                got.push((s, t));
            }
        });
        out.clear();
    }
    got
}

/// The run-time instant a frame was stamped at, from its robot clock.
fn stamp_ns(f: &SensorFrame) -> u64 {
    BOOT + u64::from(f.mcu_time_us) * 1000
}

#[test]
fn with_serial_timing_a_sensor_frame_reaches_the_host_one_wire_time_after_its_stamp() {
    assert_eq!(SENSOR_FRAME_MAX_WIRE_BYTES, 48);
    let mut r = robot_with(timed(0));
    let got = timed_frames(&mut r, START + 200 * MS);
    assert_eq!(
        got.len(),
        20,
        "frames stamped at 0..190 ms, each 4.17 ms later at the host"
    );
    for (k, (f, at)) in got.iter().enumerate() {
        assert_eq!(f.seq, k as u32);
        assert_eq!(
            stamp_ns(f),
            START + k as u64 * 10 * MS,
            "stamped when measured"
        );
        assert_eq!(*at, stamp_ns(f) + wire_ns(48), "frame {k}");
    }
    // The shell's next wake-up is the next frame's arrival, not its stamp.
    assert_eq!(r.next_wake_ns(), START + 200 * MS + wire_ns(48));
}

#[test]
fn with_serial_timing_a_command_counts_from_the_arrival_of_its_last_byte() {
    let mut r = robot_with(timed(0));
    let mut out = Outbox::default();
    let at = START + 5 * MS + 300_000;
    let bytes = command(wire0(1.0));
    assert_eq!(bytes.len(), COMMAND_FRAME_MAX_WIRE_BYTES);
    r.receive(at, &bytes, &mut out);
    let arrival = at + wire_ns(32);
    assert_eq!(r.duty()[0], 0.0, "not yet through the UART");
    r.advance_to(arrival - 1, &mut out);
    assert_eq!(r.duty()[0], 0.0, "1 ns before the last byte");
    r.advance_to(arrival, &mut out);
    assert_eq!(r.duty()[0], 1.0, "applied at the last byte");
    r.advance_to(START + 60 * MS, &mut out);
    // The hold runs from the arrival: on from the boundary after it, off at
    // the last boundary before arrival + hold.
    let on: Vec<u64> = out
        .rows
        .iter()
        .filter(|r| r.duty[0] > 0.0)
        .map(|r| r.mono_ns)
        .collect();
    assert_eq!(*on.first().unwrap(), START + 9 * MS, "arrival at 8.08 ms");
    assert_eq!(
        *on.last().unwrap(),
        START + 27 * MS,
        "hold lapses at 28.08 ms"
    );
    assert!(
        out.rows
            .iter()
            .filter(|r| r.mono_ns >= arrival + 20 * MS)
            .all(|r| r.duty[0] == 0.0)
    );
}

#[test]
fn with_serial_timing_commands_queue_behind_each_other() {
    let mut r = robot_with(timed(0));
    let mut out = Outbox::default();
    let at = START + 2 * MS;
    let mut bytes = HostFrame::Command(CommandFrame::from_duty(1, &wire0(0.25))).to_wire();
    bytes.extend(HostFrame::Command(CommandFrame::from_duty(2, &wire0(0.5))).to_wire());
    bytes.extend(HostFrame::Command(CommandFrame::from_duty(3, &wire0(0.75))).to_wire());
    r.receive(at, &bytes, &mut out);
    for (k, u) in [(1u64, 0.25f32), (2, 0.5), (3, 0.75)] {
        let arrival = at + k * wire_ns(32);
        r.advance_to(arrival - 2, &mut out);
        assert_ne!(r.duty()[0], u, "command {k} before its last byte");
        r.advance_to(arrival + 1, &mut out);
        assert_eq!(r.duty()[0], u, "command {k} at {} ns", arrival - at);
    }
    // A second read while the UART is still busy queues behind the first.
    r.receive(at + 3 * MS, &command(wire0(1.0)), &mut out);
    r.advance_to(at + 4 * wire_ns(32) - 2, &mut out);
    assert_eq!(r.duty()[0], 0.75);
    r.advance_to(at + 4 * wire_ns(32) + 1, &mut out);
    assert_eq!(r.duty()[0], 1.0);
    assert_eq!(r.counters().commands_applied, 4);
}

#[test]
fn with_serial_timing_a_hello_request_is_answered_after_both_wire_times() {
    let mut r = robot_with(timed(0));
    let mut out = Outbox::default();
    r.boot(&mut out);
    assert!(out.tx.is_empty(), "the boot hello is still on the wire");
    let boot_hello = START + wire_ns(1) + wire_ns(horton_protocol::HELLO_FRAME_MAX_WIRE_BYTES);
    assert_eq!(
        r.next_wake_ns(),
        START + wire_ns(1),
        "the idle delimiter first"
    );
    r.advance_to(boot_hello, &mut out);
    assert_eq!(frames(&out.tx).len(), 1);
    out.clear();
    let at = START + 50 * MS + 123;
    let req = HostFrame::HelloRequest.to_wire();
    r.receive(at, &req, &mut out);
    let arrived = at + wire_ns(req.len());
    assert_eq!(r.next_wake_ns(), arrived, "wakes to answer it");
    r.advance_to(arrived, &mut out);
    // The sensor frame stamped at 50 ms is on the wire first: the hello
    // queues behind it.
    let hello_at = (START + 50 * MS + wire_ns(48)).max(arrived)
        + wire_ns(horton_protocol::HELLO_FRAME_MAX_WIRE_BYTES);
    r.advance_to(hello_at - 1, &mut out);
    assert!(
        !frames(&out.tx)
            .iter()
            .any(|f| matches!(f, RobotFrame::Hello(_)))
    );
    r.advance_to(hello_at, &mut out);
    assert!(
        frames(&out.tx)
            .iter()
            .any(|f| matches!(f, RobotFrame::Hello(_)))
    );
}

#[test]
fn usb_latency_is_bounded_and_keeps_the_order_both_ways() {
    let max = 5 * MS;
    let mut r = robot_with(timed(max));
    let got = timed_frames(&mut r, START + 2000 * MS);
    assert!(got.len() >= 199, "{}", got.len());
    let mut extra = Vec::new();
    for w in got.windows(2) {
        assert_eq!(w[1].0.seq, w[0].0.seq + 1, "in order, none lost");
        assert!(w[1].1 >= w[0].1);
    }
    for (f, at) in &got {
        let e = at - stamp_ns(f) - wire_ns(48);
        assert!(e <= max, "{e} ns of latency");
        extra.push(e);
    }
    assert!(extra.iter().any(|&e| e > 4 * MS) && extra.iter().any(|&e| e < MS));
    assert!(r.latency_delayed().0 > 150);
    // Commands: duties 0.1 .. 1.0 sent back to back every 3 ms arrive in
    // order, each no later than its wire time plus the maximum latency.
    let mut r = robot_with(timed(max));
    let mut out = Outbox::default();
    let mut seen = Vec::new();
    for k in 1..=10u64 {
        let at = START + k * 3 * MS;
        r.receive(at, &command(wire0(k as f32 / 10.0)), &mut out);
        for t in (at..at + 3 * MS).step_by(100_000) {
            r.advance_to(t, &mut out);
            let u = r.duty()[0];
            if u > 0.0 && seen.last() != Some(&u) {
                seen.push(u);
            }
        }
    }
    // The last one is in at its wire time plus the maximum latency at the latest.
    r.advance_to(START + 30 * MS + wire_ns(32) + max, &mut out);
    assert_eq!(r.duty()[0], 1.0);
    if seen.last() != Some(&r.duty()[0]) {
        seen.push(r.duty()[0]);
    }
    assert!(seen.windows(2).all(|w| w[0] < w[1]), "reordered: {seen:?}");
    assert_eq!(*seen.last().unwrap(), 1.0);
    assert!(r.latency_delayed().1 >= 9);
}

fn fault(wire: usize, effect: SensorFaultEffect) -> SensorFault {
    SensorFault {
        wire,
        start_s: 1.05,
        end_s: 1.5,
        effect,
    }
}

/// Full duty on wires 0..3 every 10 ms for 0.5 s, the frames collected.
fn heat_with_faults(s: RobotSettings) -> (Vec<SensorFrame>, Vec<TruthRow>) {
    let mut r = robot_with(s);
    let mut out = Outbox::default();
    let mut got = Vec::new();
    let mut duty = [0.0f32; SMA_COUNT];
    duty[..4].fill(1.0);
    for k in 0..50 {
        r.receive(START + k * 10 * MS + MS, &command(duty), &mut out);
        r.advance_to(START + k * 10 * MS + 5 * MS, &mut out);
        got.extend(sensors(&out.tx));
        out.tx.clear();
    }
    (got, out.rows)
}

#[test]
fn a_detached_thermocouple_reads_the_true_ambient_while_its_wire_heats() {
    let mut c = config();
    c.sim.ambient_offset_c = PerWire::All(2.0);
    let mut s = RobotSettings::from_config(&c, RUN_START, BOOT).unwrap();
    s.sensor_faults = vec![fault(1, SensorFaultEffect::Detached)];
    let mut r = Robot::new(plant_params(&c), s, START, None).unwrap();
    let ambient = r.plant().ambient_c()[1];
    assert!((ambient - 27.0).abs() < 0.01, "{ambient}");
    let mut out = Outbox::default();
    let mut got = Vec::new();
    let mut duty = [0.0f32; SMA_COUNT];
    duty[1] = 1.0;
    for k in 0..50 {
        r.receive(START + k * 10 * MS + MS, &command(duty), &mut out);
        r.advance_to(START + k * 10 * MS + 5 * MS, &mut out);
        got.extend(sensors(&out.tx));
        out.tx.clear();
    }
    let truth = |f: &SensorFrame| {
        let ns = START + f.seq as u64 * 10 * MS;
        out.rows.iter().find(|r| r.mono_ns == ns).unwrap().temps_c[1]
    };
    for f in &got {
        let t_s = 1.0 + f.seq as f64 * 0.01;
        let reading = f.temperature_c()[1] as f64;
        if (1.05..1.5).contains(&t_s) {
            assert!((reading - ambient).abs() < 0.011, "detached: {reading}");
        } else {
            assert!(
                (reading - truth(f)).abs() < 0.011,
                "attached: {reading} vs {}",
                truth(f)
            );
        }
    }
    let last = got.last().unwrap();
    assert!(truth(last) > ambient + 15.0, "the wire heated meanwhile");
}

#[test]
fn an_offset_adds_to_the_reading_and_a_flicker_toggles_a_stuck_one() {
    let mut s = settings();
    s.sensor_faults = vec![
        fault(2, SensorFaultEffect::Offset { offset_c: -1.5 }),
        fault(3, SensorFaultEffect::Frozen { flicker_c: 0.75 }),
    ];
    let (with, rows) = heat_with_faults(s);
    let (without, _) = heat_with_faults(settings());
    let mut stuck = None;
    for (f, g) in with.iter().zip(&without) {
        let t_s = 1.0 + f.seq as f64 * 0.01;
        let (a, b) = (f.temperature_centi_c, g.temperature_centi_c);
        if !(1.05..1.5).contains(&t_s) {
            assert_eq!(a, b, "seq {}", f.seq);
            continue;
        }
        assert_eq!(a[2], b[2] - 150, "offset -1.5 C at seq {}", f.seq);
        let s0 = *stuck.get_or_insert(a[3]);
        let k = f.seq - 5;
        assert_eq!(
            a[3],
            if k % 2 == 1 { s0 + 75 } else { s0 },
            "flicker at seq {}",
            f.seq
        );
        assert_eq!(a[0], b[0]);
    }
    // The stuck wire kept heating underneath.
    assert!(rows.last().unwrap().temps_c[3] > stuck.unwrap() as f64 / 100.0 + 10.0);
}

#[test]
fn the_default_profile_reads_on_a_quarter_degree_grid_behind_the_lagged_bead() {
    let mut c = default_config();
    c.robot.protocol_version = 1; // full duty uncapped, as the test wants

    let s = RobotSettings::from_config(&c, RUN_START, BOOT).unwrap();
    let mut r = Robot::new(plant_params(&c), s, START, None).unwrap();
    let mut out = Outbox::default();
    let mut d = Decoder::<RobotFrame>::with_version(1);
    let mut worst_below_truth: f64 = 0.0;
    for k in 0..100u64 {
        let stamp = START + k * 10 * MS;
        r.receive(
            stamp.saturating_sub(7 * MS).max(START),
            &command([1.0; SMA_COUNT]),
            &mut out,
        );
        r.advance_to(stamp, &mut out);
        // The frame stamped now reads the bead as it is now.
        let bead = r.plant().sensor_temps_c();
        let wire = r.plant().temps_c();
        r.advance_to(stamp + 5 * MS, &mut out);
        let mut frames = Vec::new();
        d.feed(&out.tx, |f| {
            if let RobotFrame::Sensor(s) = f {
                frames.push(s);
            }
        });
        out.tx.clear();
        let f = frames
            .iter()
            .find(|f| stamp_ns(f) == stamp)
            .expect("this stamp's frame");
        for w in 0..SMA_COUNT {
            let reading = f.temperature_centi_c[w];
            assert_eq!(reading % 25, 0, "wire {w}: {reading} off the 0.25 C grid");
            let e = reading as f64 / 100.0 - bead[w];
            // 3 sigma of 0.1 C above at most; 3 sigma plus a step below.
            assert!(
                (-0.55 - 1e-9..=0.3 + 1e-9).contains(&e),
                "wire {w} at {k}: {e}"
            );
            worst_below_truth = worst_below_truth.max(wire[w] - reading as f64 / 100.0);
        }
    }
    // Heating at full duty, the 0.1 s lag reads several degrees behind.
    assert!(worst_below_truth > 3.0, "{worst_below_truth}");
}

#[test]
fn held_back_frames_arrive_together_at_the_window_end_with_their_own_clock() {
    let mut s = settings();
    // Run time 1.0 s is START; hold back 1.1 s to 1.2 s.
    s.hold_back_ns = vec![(1_100 * MS, 1_200 * MS)];
    let mut r = robot_with(s);
    let mut out = Outbox::default();
    let mut arrivals: Vec<(u64, SensorFrame)> = Vec::new();
    let mut t = START;
    while t < START + 300 * MS {
        t += MS;
        r.advance_to(t, &mut out);
        arrivals.extend(sensors(&out.tx).into_iter().map(|f| (t, f)));
        out.tx.clear();
    }
    let window_end = START + 200 * MS;
    let burst: Vec<&(u64, SensorFrame)> = arrivals
        .iter()
        .filter(|(at, _)| *at == window_end)
        .collect();
    // Ten frames measured in the 100-ms window, delivered in one go.
    assert!(
        (9..=11).contains(&burst.len()),
        "{} frames at the window's end",
        burst.len()
    );
    // Nothing reaches the host inside the window.
    assert!(
        !arrivals
            .iter()
            .any(|(at, _)| *at > START + 100 * MS && *at < window_end),
        "a frame got through the hold-back"
    );
    // Each carries its measurement time: the oldest ~100 ms before it arrived.
    let oldest = burst.iter().map(|(_, f)| f.mcu_time_us).min().unwrap();
    let newest = burst.iter().map(|(_, f)| f.mcu_time_us).max().unwrap();
    assert!(newest - oldest >= 80_000, "{oldest} .. {newest} us");
    // Order kept: robot sequence numbers rise along the arrivals.
    assert!(arrivals.windows(2).all(|w| w[0].1.seq < w[1].1.seq));
    assert!(r.counters().frames_held_back >= 9);
}

/// Protocol 2: the robot's own bound (services/horton-sim/src/onboard.rs)
/// on the ideal robot: nothing is driven before the model frame, then full
/// duty is cut to the bound from each reading, bit 15 says the model is held.
#[test]
fn protocol_2_drives_nothing_without_the_model_and_caps_full_duty_with_it() {
    let mut c = config();
    c.robot.protocol_version = 2;
    let s = RobotSettings::from_config(&c, RUN_START, BOOT).unwrap();
    let mut r = Robot::new(plant_params(&c), s, START, None).unwrap();
    let mut out = Outbox::default();
    let full = v2_wire(&HostFrame::Command(CommandFrame::from_duty(
        1,
        &[1.0; SMA_COUNT],
    )));
    r.receive(START + 5 * MS, &full, &mut out);
    assert_eq!(r.duty(), [0.0; SMA_COUNT], "driven without a model frame");
    // u_max = 0.5 - 0.0 T: half duty at any reading.
    let half = WireBound {
        switch_c: 0.0,
        hot_k0: 0.5,
        hot_k1: 0.0,
        cold_k0: 0.5,
        cold_k1: 0.0,
    };
    let model = ModelFrame {
        horizon_ms: 20,
        wires: [half; SMA_COUNT],
    };
    r.receive(
        START + 6 * MS,
        &v2_wire(&HostFrame::Model(Box::new(model))),
        &mut out,
    );
    r.receive(START + 7 * MS, &full, &mut out);
    // The caps come from the reading at START (the latest), one count less.
    assert_eq!(r.duty(), [0.4999; SMA_COUNT]);
    out.clear();
    r.advance_to(START + 15 * MS, &mut out);
    let mut d = Decoder::<RobotFrame>::new();
    let mut held = Vec::new();
    d.feed(&out.tx, |f| {
        if let RobotFrame::Sensor(s) = f {
            held.push(s.valid & horton_protocol::SENSOR_MODEL_HELD_BIT != 0);
        }
    });
    assert_eq!(held, [true], "one sensor frame, saying the model is held");
    let ((models, cuts, _), holds) = r.onboard_counts();
    assert!(holds && models == 1 && cuts == SMA_COUNT as u64);
    // Commands stop: the hold zeroes every output (the caps do not keep it).
    r.advance_to(START + 40 * MS, &mut out);
    assert_eq!(r.duty(), [0.0; SMA_COUNT]);
}
