//! Conformance of every topic, generic over the sample type: a sample sent is
//! received whole, the waiter wakes on it, and the publisher limits hold.

use horton_bus::{Bus, TopicSample, Waiter, Wake, WakeFd};
use horton_msgs::{
    ArmState, DriverStats, FAULT_NO_POSE_CMD, PoseCommand, SafeCommand, SensorSample, Setpoint,
    SupervisorState, Topic, VALID_ALL_ANGLES, VALID_ALL_TEMPS,
};
use std::time::{Duration, Instant};

fn unique_ns(tag: &str) -> String {
    format!("bus_test_{tag}_{}", std::process::id())
}

fn round_trip<T: TopicSample + PartialEq>(tag: &str, sample: T) {
    let ns = unique_ns(tag);
    let bus = Bus::join("conformance", &ns).unwrap();
    let publisher = bus.publisher::<T>().unwrap();
    let subscriber = bus.subscriber::<T>(8).unwrap();
    let waiter = Waiter::new().unwrap();
    let _attached = waiter.attach(&subscriber).unwrap();

    publisher.send(sample).unwrap();
    let start = Instant::now();
    assert_eq!(waiter.wait(Duration::from_secs(2)).unwrap(), Wake::Ready);
    assert!(
        start.elapsed() < Duration::from_secs(1),
        "the waiter must wake on the notification, not the timeout"
    );
    let mut got = Vec::new();
    subscriber.drain(|s| got.push(s)).unwrap();
    assert_eq!(got, vec![sample]);

    // Nothing queued: a wait ends by its timeout and drains nothing.
    let start = Instant::now();
    waiter.wait(Duration::from_millis(50)).unwrap();
    assert!(start.elapsed() >= Duration::from_millis(40));
    assert_eq!(subscriber.drain(|_| ()).unwrap(), 0);
}

/// A sample of every field set to a distinct finite value (NaN != NaN
/// would make the comparison meaningless), built from its topic.
fn round_trip_topic(topic: Topic) {
    let tag = topic.suffix();
    // Exhaustive: a new topic does not compile until it is round-tripped here.
    match topic {
        Topic::Sensor => round_trip(
            tag,
            SensorSample {
                seq: 7,
                stamp_ns: 8,
                mcu_time_us: 9,
                temperature_c: std::array::from_fn(|i| 20.0 + i as f32),
                angle_deg: std::array::from_fn(|j| -3.0 + j as f32),
                valid: VALID_ALL_TEMPS | VALID_ALL_ANGLES,
                mcu_seq: 10,
                _pad: 11,
            },
        ),
        Topic::Setpoint => round_trip(
            tag,
            Setpoint {
                seq: 3,
                stamp_ns: 9,
                angle_deg: [1.0, 2.0, 3.0, 4.0, 5.0],
                _pad: 6,
            },
        ),
        Topic::PoseCmd => round_trip(
            tag,
            PoseCommand {
                seq: 1,
                stamp_ns: 2,
                sensor_seq: 3,
                duty: std::array::from_fn(|i| i as f32 / 10.0),
            },
        ),
        Topic::SafeCmd => round_trip(
            tag,
            SafeCommand {
                seq: 4,
                stamp_ns: 5,
                sensor_seq: 6,
                duty: std::array::from_fn(|i| i as f32 / 20.0),
                u_max: std::array::from_fn(|i| 1.0 - i as f32 / 40.0),
                requested: std::array::from_fn(|i| i as f32 / 10.0),
                limited: 0b10_0000_0001,
                faults: FAULT_NO_POSE_CMD | 1,
            },
        ),
        Topic::DriverStats => round_trip(
            tag,
            DriverStats {
                seq: 1,
                stamp_ns: 2,
                window_cycles: 3,
                latency_p50_ns: 4,
                latency_p99_ns: 5,
                latency_p999_ns: 6,
                latency_max_ns: 7,
                cycles_total: 8,
                missed_total: 9,
                frames_ok_total: 10,
                bad_crc_total: 11,
                malformed_total: 12,
                dropped_bytes_total: 13,
                keepalive_total: 14,
                link_up: 1,
                _pad: 15,
            },
        ),
        Topic::ArmState => round_trip(
            tag,
            ArmState {
                seq: 1,
                stamp_ns: 2,
                armed: 1,
                estop: 1,
            },
        ),
        Topic::SupervisorState => round_trip(
            tag,
            SupervisorState {
                seq: 1,
                stamp_ns: 2,
                sensor_seq: 3,
                residual_c: std::array::from_fn(|i| i as f32 / 8.0 - 0.5),
                envelope_lo_c: std::array::from_fn(|i| 30.0 + i as f32),
                envelope_hi_c: std::array::from_fn(|i| 31.0 + i as f32),
                bound_temp_c: std::array::from_fn(|i| 31.5 + i as f32),
                u_max: std::array::from_fn(|i| 1.0 - i as f32 / 16.0),
                suspect: 0b100,
                distrusted: 0b10,
            },
        ),
    }
}

/// Every topic of the stack, public and internal.
const EVERY_TOPIC: [Topic; 7] = [
    Topic::Sensor,
    Topic::Setpoint,
    Topic::PoseCmd,
    Topic::SafeCmd,
    Topic::DriverStats,
    Topic::ArmState,
    Topic::SupervisorState,
];

#[test]
fn every_topic_round_trips_and_wakes() {
    for topic in EVERY_TOPIC {
        round_trip_topic(topic);
    }
}

#[test]
fn safe_cmd_refuses_a_second_publisher() {
    let ns = unique_ns("single");
    let bus = Bus::join("conformance", &ns).unwrap();
    let topics = bus.create_all().unwrap();
    assert_eq!(topics.safe_cmd.max_publishers(), 1);
    let _first = bus.publisher::<SafeCommand>().unwrap();
    let second = bus.publisher::<SafeCommand>();
    let err = second
        .err()
        .expect("a second safe_cmd publisher must be refused")
        .to_string();
    assert!(
        err.contains("safe_cmd") && err.contains("another supervisor"),
        "{err}"
    );
    // pose_cmd leaves room for a controller swap.
    let _a = bus.publisher::<PoseCommand>().unwrap();
    let _b = bus.publisher::<PoseCommand>().unwrap();
}

#[test]
fn a_slow_subscriber_loses_oldest_samples_and_never_blocks_the_publisher() {
    let ns = unique_ns("overflow");
    let bus = Bus::join("conformance", &ns).unwrap();
    let publisher = bus.publisher::<Setpoint>().unwrap();
    let subscriber = bus.subscriber::<Setpoint>(4).unwrap();
    for seq in 0..100 {
        publisher
            .send(Setpoint {
                seq,
                ..Default::default()
            })
            .unwrap();
    }
    let mut seqs = Vec::new();
    subscriber.drain(|s| seqs.push(s.seq)).unwrap();
    assert_eq!(seqs, vec![96, 97, 98, 99]);
}

/// Waits up to `timeout`; whether `watched` was among what woke it.
fn woke(waiter: &Waiter, timeout: Duration, watched: &horton_bus::Attachment<'_, '_>) -> bool {
    waiter.wait_watching(timeout, Some(watched)).unwrap().1
}

#[test]
fn a_quiet_send_is_received_without_waking_and_a_wait_names_what_woke_it() {
    let ns = unique_ns("quiet");
    let bus = Bus::join("conformance", &ns).unwrap();
    let arm_pub = bus.publisher::<ArmState>().unwrap();
    let arm_sub = bus.subscriber::<ArmState>(8).unwrap();
    let stats_pub = bus.publisher::<DriverStats>().unwrap();
    let stats_sub = bus.subscriber::<DriverStats>(8).unwrap();
    let waiter = Waiter::new().unwrap();
    let arm_attached = waiter.attach(&arm_sub).unwrap();
    let stats_attached = waiter.attach(&stats_sub).unwrap();

    // A quiet sample wakes nobody, and is there at the next drain.
    arm_pub.send_quietly(ArmState::default()).unwrap();
    let start = Instant::now();
    let (wake, arm_woke) = waiter
        .wait_watching(Duration::from_millis(100), Some(&arm_attached))
        .unwrap();
    assert_eq!(wake, Wake::Ready);
    assert!(!arm_woke, "a quiet send must not wake the listener");
    assert!(
        start.elapsed() >= Duration::from_millis(80),
        "the wait ended after {:?}, before its timeout",
        start.elapsed()
    );
    assert_eq!(
        arm_sub.drain(|_| ()).unwrap(),
        1,
        "the quiet sample was lost"
    );

    // A notified sample of another topic wakes the wait, which says the
    // watched attachment was not the one; then the watched one is named.
    stats_pub.send(DriverStats::default()).unwrap();
    let start = Instant::now();
    let arm_woke = woke(&waiter, Duration::from_secs(2), &arm_attached);
    // Woken by the notification, not by the 2-s timeout.
    assert!(
        start.elapsed() < Duration::from_secs(1),
        "the driver stats' notification did not wake the wait ({:?})",
        start.elapsed()
    );
    assert!(!arm_woke, "only the driver stats were notified");
    assert_eq!(stats_sub.drain(|_| ()).unwrap(), 1);
    arm_pub.send(ArmState::default()).unwrap();
    let start = Instant::now();
    let stats_woke = woke(&waiter, Duration::from_secs(2), &stats_attached);
    let arm_woke = woke(&waiter, Duration::from_secs(2), &arm_attached);
    assert!(
        !stats_woke,
        "the arm state was notified, not the driver stats"
    );
    assert!(arm_woke, "the arm state's notification was not reported");
    assert!(start.elapsed() < Duration::from_secs(1));
}

#[test]
fn a_wait_names_a_ready_file_descriptor_beside_a_notification_and_its_hang_up() {
    let ns = unique_ns("watch_fd");
    let bus = Bus::join("conformance", &ns).unwrap();
    let stats_pub = bus.publisher::<DriverStats>().unwrap();
    let stats_sub = bus.subscriber::<DriverStats>(8).unwrap();
    let mut fds = [0i32; 2];
    // SAFETY: a valid two-element array for pipe(2).
    assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0, "pipe failed");
    let (read_end, write_end) = (fds[0], fds[1]);
    let fd = WakeFd::new(read_end).unwrap();
    let waiter = Waiter::new().unwrap();
    let fd_attached = waiter.attach_fd(&fd).unwrap();
    let stats_attached = waiter.attach(&stats_sub).unwrap();
    let write_byte = || {
        // SAFETY: one byte from a valid buffer to an open pipe.
        assert_eq!(
            unsafe { libc::write(write_end, [7u8].as_ptr().cast(), 1) },
            1
        );
    };
    let read_byte = || {
        let mut b = [0u8; 1];
        // SAFETY: one byte into a valid buffer from an open pipe.
        unsafe { libc::read(read_end, b.as_mut_ptr().cast(), 1) }
    };

    // Both ready at once: each is named when watched.
    stats_pub.send(DriverStats::default()).unwrap();
    write_byte();
    let fd_woke = woke(&waiter, Duration::from_secs(2), &fd_attached);
    let stats_woke = woke(&waiter, Duration::from_secs(2), &stats_attached);
    assert!(
        fd_woke,
        "the readable pipe was not reported beside the notification"
    );
    assert!(
        stats_woke,
        "the notification was not reported beside the readable pipe"
    );

    // Read and drained: nothing is ready, and the pipe is not named.
    assert_eq!(read_byte(), 1);
    assert_eq!(stats_sub.drain(|_| ()).unwrap(), 1);
    let fd_woke = woke(&waiter, Duration::from_millis(50), &fd_attached);
    assert!(!fd_woke, "an empty pipe was reported ready");

    // The other end closed: the hang-up wakes the wait and names the pipe.
    // SAFETY: closing the write end we opened.
    unsafe { libc::close(write_end) };
    let start = Instant::now();
    let fd_woke = woke(&waiter, Duration::from_secs(2), &fd_attached);
    assert!(fd_woke, "the hang-up was not reported");
    assert!(start.elapsed() < Duration::from_secs(1));
    assert_eq!(read_byte(), 0, "a hung-up pipe reads end of file");
    drop(fd_attached);
    // SAFETY: closing the read end we opened, after its attachment is gone.
    unsafe { libc::close(read_end) };
}
