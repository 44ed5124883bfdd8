//! The benchmark's own subscriber on the stack's bus: every sensor sample,
//! every safe command and every DriverStats, with the outside latency
//! (sensor.stamp_ns to the answering safe_cmd.stamp_ns) worked out as they come.

use horton_bus::{Bus, Waiter, Wake};
use horton_msgs::{DriverStats, SafeCommand, SensorSample};
use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

/// What the observer saw.
#[derive(Default)]
pub struct Observed {
    /// (sensor stamp_ns, safe_cmd.stamp_ns - sensor.stamp_ns) per answered sample.
    pub outside: Vec<(u64, u64)>,
    /// Stamps of every sensor sample.
    pub sensor_stamps: Vec<u64>,
    pub stats: Vec<DriverStats>,
    /// Safe commands whose sensor sample the observer never saw.
    pub unmatched_safe: u64,
}

pub struct Observer {
    /// Safe commands answering a sample we saw, so far (for waiting on the stack).
    pub answered: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<anyhow::Result<Observed>>>,
}

impl Observer {
    /// Joins `ns`'s bus and starts recording; returns once subscribed.
    pub fn start(ns: &str) -> anyhow::Result<Observer> {
        let ns = ns.to_string();
        let stop = Arc::new(AtomicBool::new(false));
        let answered = Arc::new(AtomicU64::new(0));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = std::thread::spawn({
            let stop = stop.clone();
            let answered = answered.clone();
            move || -> anyhow::Result<Observed> {
                let bus = Bus::join("horton-bench", &ns)?;
                let sensor = bus.subscriber::<SensorSample>(1024)?;
                let safe = bus.subscriber::<SafeCommand>(1024)?;
                let stats = bus.subscriber::<DriverStats>(64)?;
                let waiter = Waiter::new()?;
                let _a = waiter.attach(&sensor)?;
                let _b = waiter.attach(&safe)?;
                let _c = waiter.attach(&stats)?;
                let _ = ready_tx.send(());
                let mut seen = Observed::default();
                let mut stamp_of_seq: HashMap<u64, u64> = HashMap::new();
                while !stop.load(Ordering::Relaxed) {
                    if waiter.wait(Duration::from_millis(50))? == Wake::Stop {
                        break;
                    }
                    sensor.drain(|s| {
                        stamp_of_seq.insert(s.seq, s.stamp_ns);
                        seen.sensor_stamps.push(s.stamp_ns);
                    })?;
                    safe.drain(|c| match stamp_of_seq.get(&c.sensor_seq) {
                        Some(&t) if c.stamp_ns >= t => {
                            seen.outside.push((t, c.stamp_ns - t));
                            answered.fetch_add(1, Ordering::Relaxed);
                        }
                        _ => seen.unmatched_safe += 1,
                    })?;
                    stats.drain(|s| seen.stats.push(s))?;
                    if stamp_of_seq.len() > 100_000 {
                        stamp_of_seq.clear();
                    }
                }
                Ok(seen)
            }
        });
        if ready_rx.recv_timeout(Duration::from_secs(10)).is_err() {
            stop.store(true, Ordering::Relaxed);
            return Err(match thread.join() {
                Ok(Err(e)) => e.context("the observer could not subscribe"),
                _ => anyhow::anyhow!("the observer did not subscribe within 10 s"),
            });
        }
        Ok(Observer {
            answered,
            stop,
            thread: Some(thread),
        })
    }

    pub fn finish(mut self) -> anyhow::Result<Observed> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread
            .take()
            .unwrap()
            .join()
            .map_err(|_| anyhow::anyhow!("the observer thread panicked"))?
    }
}
