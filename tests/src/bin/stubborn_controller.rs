//! Test fixture: a pose controller that ignores SIGTERM, so that stopping it
//! (a swap, a shutdown) takes the launcher's full grace before SIGKILL. It
//! asks for a third of full duty on every wire for every sensor sample
//! (the supervisor caps it), so that the robot is driven until it stops.

use horton_bus::{Bus, monotonic_ns};
use horton_msgs::{PoseCommand, SensorSample};
use std::time::Duration;

fn main() {
    let ns = std::env::var("HORTON_NS").expect("HORTON_NS");
    let bus = Bus::join("stubborn-controller", &ns).expect("bus");
    let publisher = bus.publisher::<PoseCommand>().expect("publisher");
    let sensor = bus.subscriber::<SensorSample>(4).expect("subscriber");
    // After the bus (iceoryx2 installs its own SIGTERM handler with the node).
    // SAFETY: setting a signal's disposition to SIG_IGN.
    unsafe { libc::signal(libc::SIGTERM, libc::SIG_IGN) };
    eprintln!("stubborn_controller: ignoring SIGTERM");
    let mut seq = 0;
    let mut last_answered = None;
    loop {
        // Polled, not waited on: a waiter would report the ignored SIGTERM.
        std::thread::sleep(Duration::from_micros(500));
        let Some(s) = sensor.latest().expect("receive") else {
            continue;
        };
        if last_answered == Some(s.seq) {
            continue;
        }
        let cmd = PoseCommand {
            seq,
            stamp_ns: monotonic_ns(),
            sensor_seq: s.seq,
            duty: [0.33; 10],
        };
        publisher.send(cmd).expect("send");
        last_answered = Some(s.seq);
        seq += 1;
    }
}
