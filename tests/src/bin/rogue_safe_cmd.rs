//! Test fixture: a rogue `safe_cmd` publisher. Whenever the slot is free (it
//! clears dead nodes itself, e.g. a supervisor killed with SIGKILL) it takes
//! it and publishes full duty on every wire, answering each fresh sensor
//! sample, for `HOLD_S` seconds (argument 2, default 2.0); then lets go and
//! waits for the next chance, until `TOTAL_S` (argument 1) have passed.
//! Prints `rogue: got the slot` each time it gets it and
//! `rogue: sent N answering samples` each time it lets go.

use horton_bus::{Bus, BusPublisher, monotonic_ns, remove_dead_nodes};
use horton_msgs::{SafeCommand, SensorSample};
use std::time::{Duration, Instant};

fn main() {
    let ns = std::env::var("HORTON_NS").expect("HORTON_NS");
    let mut args = std::env::args().skip(1);
    let total = Duration::from_secs_f64(args.next().map_or(30.0, |a| a.parse().expect("TOTAL_S")));
    let hold = Duration::from_secs_f64(args.next().map_or(2.0, |a| a.parse().expect("HOLD_S")));
    let bus = Bus::join("rogue", &ns).expect("bus");
    let topic = bus.topic::<SafeCommand>().expect("safe_cmd");
    let sensor = bus.subscriber::<SensorSample>(16).expect("sensor");
    let start = Instant::now();
    let mut seq = 0u64;
    while start.elapsed() < total {
        let publisher: BusPublisher<SafeCommand> = match topic.publisher() {
            Ok(p) => p,
            Err(_) => {
                remove_dead_nodes();
                std::thread::sleep(Duration::from_micros(500));
                continue;
            }
        };
        println!("rogue: got the slot");
        let got = Instant::now();
        let mut sent = 0u64;
        while got.elapsed() < hold {
            if let Some(s) = sensor.latest().expect("receive") {
                let cmd = SafeCommand {
                    seq,
                    stamp_ns: monotonic_ns(),
                    sensor_seq: s.seq,
                    duty: [1.0; 10],
                    u_max: [1.0; 10],
                    requested: [1.0; 10],
                    limited: 0,
                    faults: 0,
                };
                publisher.send(cmd).expect("send");
                seq += 1;
                sent += 1;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        drop(publisher);
        println!("rogue: sent {sent} answering samples");
        // Not our own slot again at once: wait until someone else holds it.
        while topic.publisher_count() == 0 && start.elapsed() < total {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}
