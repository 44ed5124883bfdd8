//! Test fixture: an unsafe pose controller that sends NaN, infinities,
//! negatives and 1e9 in turn, on every wire.

use horton_bus::{Bus, Waiter, Wake, monotonic_ns};
use horton_msgs::{PoseCommand, SensorSample};
use std::time::Duration;

const GARBAGE: [f32; 5] = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -1.0e9, 1.0e9];

fn main() {
    let ns = std::env::var("HORTON_NS").expect("HORTON_NS");
    let bus = Bus::join("garbage-controller", &ns).expect("bus");
    let publisher = bus.publisher::<PoseCommand>().expect("publisher");
    let sensor = bus.subscriber::<SensorSample>(4).expect("subscriber");
    let waiter = Waiter::new().expect("waiter");
    let _a = waiter.attach(&sensor).expect("attach");
    let mut seq: u64 = 0;
    while waiter.wait(Duration::from_millis(200)).expect("wait") == Wake::Ready {
        if let Some(s) = sensor.latest().expect("receive") {
            // Each wire gets a different kind of garbage, rotating every sample.
            let duty = std::array::from_fn(|i| GARBAGE[(i + seq as usize) % GARBAGE.len()]);
            let cmd = PoseCommand {
                seq,
                stamp_ns: monotonic_ns(),
                sensor_seq: s.seq,
                duty,
            };
            publisher.send(cmd).expect("send");
            seq += 1;
        }
    }
}
