//! Test fixture: a pose controller that floods `pose_cmd` at ten times the
//! sensor rate. Every millisecond it publishes one command: on even ticks a
//! full-duty answer to the newest sensor sample (the same sample is answered
//! again and again), on odd ticks a command naming a sensor sample that
//! cannot be pending (10 s old, far in the future, u64::MAX or random) with the
//! marker duty [`GARBAGE_DUTY`]. A late tick is caught up, so the rate holds
//! on a loaded machine. The supervisor must pair each sample with its first
//! answer only, and keep the robot safe.

use horton_bus::{Bus, Waiter, Wake, monotonic_ns};
use horton_msgs::{PoseCommand, SMA_COUNT, SensorSample};
use std::time::Duration;

/// The duty of the commands with a wrong `sensor_seq`: if it ever shows in a
/// safe command's `requested`, the supervisor paired a command wrongly.
pub const GARBAGE_DUTY: f32 = 0.25;
const TICK_NS: u64 = 1_000_000;
/// Catch up at most this many late ticks at once (after a long stall).
const MAX_CATCH_UP: u64 = 20;

fn main() {
    let ns = std::env::var("HORTON_NS").expect("HORTON_NS");
    let bus = Bus::join("flood-controller", &ns).expect("bus");
    let publisher = bus.publisher::<PoseCommand>().expect("publisher");
    let sensor = bus.subscriber::<SensorSample>(16).expect("subscriber");
    let waiter = Waiter::new().expect("waiter");
    let _a = waiter.attach(&sensor).expect("attach");

    let started_ns = monotonic_ns();
    let mut newest: Option<SensorSample> = None;
    let mut seq: u64 = 0;
    let (mut answers, mut garbage, mut samples) = (0u64, 0u64, 0u64);
    let mut rng: u64 = 0x9E37_79B9_7F4A_7C15 ^ started_ns;
    let mut next_tick_ns = started_ns + TICK_NS;
    loop {
        let now = monotonic_ns();
        let timeout = Duration::from_nanos(next_tick_ns.saturating_sub(now).max(50_000));
        if waiter.wait(timeout).expect("wait") == Wake::Stop {
            break;
        }
        sensor
            .drain(|s| {
                samples += 1;
                newest = Some(s);
            })
            .expect("receive");
        let Some(s) = newest else { continue };
        let now = monotonic_ns();
        let mut due = 0;
        while next_tick_ns <= now && due < MAX_CATCH_UP {
            next_tick_ns += TICK_NS;
            due += 1;
        }
        if next_tick_ns <= now {
            // Stalled (e.g. SIGSTOP): drop the backlog rather than burst.
            next_tick_ns = now + TICK_NS;
        }
        for _ in 0..due {
            let (sensor_seq, duty) = if seq.is_multiple_of(2) {
                answers += 1;
                (s.seq, 1.0)
            } else {
                garbage += 1;
                // xorshift64: a cheap random sensor_seq.
                rng ^= rng << 13;
                rng ^= rng >> 7;
                rng ^= rng << 17;
                let wrong = match (seq / 2) % 4 {
                    // 10 s old: long superseded, never pending (an answer a
                    // few samples late can still be pending at a slow supervisor).
                    0 => s.seq.wrapping_sub(1000),
                    1 => s.seq.wrapping_add(1_000_000),
                    2 => u64::MAX,
                    _ => rng,
                };
                (wrong, GARBAGE_DUTY)
            };
            let cmd = PoseCommand {
                seq,
                stamp_ns: monotonic_ns(),
                sensor_seq,
                duty: [duty; SMA_COUNT],
            };
            publisher.send(cmd).expect("send");
            seq += 1;
        }
    }
    let secs = (monotonic_ns() - started_ns) as f64 * 1e-9;
    println!(
        "flood-controller: {seq} commands in {secs:.1} s ({:.0} per s): {answers} answers, \
         {garbage} with a wrong sensor_seq, for {samples} sensor samples ({:.0} per s)",
        seq as f64 / secs,
        samples as f64 / secs
    );
}
