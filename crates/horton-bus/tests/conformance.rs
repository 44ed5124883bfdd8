//! Conformance of every topic, generic over the sample type: a sample sent is
//! received whole, the waiter wakes on it, and the publisher limits hold.

use horton_bus::{Bus, TopicSample, Waiter, Wake};
use horton_msgs::{PoseCommand, SafeCommand, SensorSample, Setpoint};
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

#[test]
fn every_topic_round_trips_and_wakes() {
    // Finite values throughout: NaN != NaN would make the comparison meaningless.
    let mut sensor = SensorSample::invalid();
    sensor.seq = 7;
    sensor.temperature_c = [42.5; 10];
    sensor.angle_deg = [-3.0; 5];
    round_trip("sensor", sensor);
    round_trip(
        "setpoint",
        Setpoint {
            seq: 3,
            stamp_ns: 9,
            angle_deg: [1.0, 2.0, 3.0, 4.0, 5.0],
            _pad: 0,
        },
    );
    round_trip(
        "pose",
        PoseCommand {
            seq: 1,
            stamp_ns: 2,
            sensor_seq: 3,
            duty: [0.5; 10],
        },
    );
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
