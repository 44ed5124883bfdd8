//! Test fixture: an unsafe pose controller that asks for full duty on every
//! wire for every sensor sample. The supervisor must keep the robot safe.

use horton_bus::{Bus, Waiter, Wake, monotonic_ns};
use horton_msgs::{PoseCommand, SensorSample};
use std::time::Duration;

fn main() {
    let ns = std::env::var("HORTON_NS").expect("HORTON_NS");
    let bus = Bus::join("full-duty-controller", &ns).expect("bus");
    let publisher = bus.publisher::<PoseCommand>().expect("publisher");
    let sensor = bus.subscriber::<SensorSample>(4).expect("subscriber");
    let waiter = Waiter::new().expect("waiter");
    let _a = waiter.attach(&sensor).expect("attach");
    let mut seq = 0;
    while waiter.wait(Duration::from_millis(200)).expect("wait") == Wake::Ready {
        if let Some(s) = sensor.latest().expect("receive") {
            let cmd = PoseCommand {
                seq,
                stamp_ns: monotonic_ns(),
                sensor_seq: s.seq,
                duty: [1.0; 10],
            };
            publisher.send(cmd).expect("send");
            seq += 1;
        }
    }
}
