//! Zenoh to the local bus: setpoints and pose commands from remote
//! publishers, on a thread of their own so that a remote pose command
//! reaches the supervisor as soon as it arrives (its `pose_cmd_wait_s`
//! is a few milliseconds). Only `wire::Inbound` types can be published.

use crate::NAME;
use crate::wire::{self, Inbound as InboundSample, Rejected};
use horton_bus::{Bus, BusPublisher, TopicSample};
use horton_config::ZenohService;
use horton_msgs::{PoseCommand, Setpoint, Topic};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::Duration;
use zenoh::Wait;
use zenoh::sample::{Locality, Sample};

/// A received Zenoh sample and the topic it is for.
type Received = (Topic, Sample);

/// The running inbound side.
pub struct Inbound {
    thread: JoinHandle<String>,
    topics: Vec<&'static str>,
}

impl Inbound {
    /// The topics taken in, for the start-up line.
    pub fn topics(&self) -> Vec<&'static str> {
        if self.topics.is_empty() {
            vec!["nothing (accept_setpoint and accept_pose_cmd are false)"]
        } else {
            self.topics.clone()
        }
    }

    pub fn finished(&self) -> bool {
        self.thread.is_finished()
    }

    /// Waits for the thread (after `stop` was set); its counts.
    pub fn join(self) -> String {
        self.thread
            .join()
            .unwrap_or_else(|_| "the inbound thread panicked".to_string())
    }
}

/// One inbound topic: its local publisher and what it did.
struct In<T: TopicSample + InboundSample> {
    publisher: BusPublisher<T>,
    published: u64,
    rejected: u64,
}

impl<T: TopicSample + InboundSample> In<T> {
    fn new(bus: &Bus) -> Result<Self, String> {
        Ok(Self {
            publisher: bus.publisher::<T>().map_err(|e| e.to_string())?,
            published: 0,
            rejected: 0,
        })
    }

    fn take(&mut self, sample: &Sample) -> Result<(), String> {
        let payload = sample.payload().to_bytes();
        match wire::decode::<T>(&payload, &sample.encoding().to_string()) {
            Ok(value) => {
                self.publisher.send(value).map_err(|e| e.to_string())?;
                self.published += 1;
            }
            Err(why) => {
                if self.rejected == 0 {
                    report_rejected(sample, &why);
                }
                self.rejected += 1;
            }
        }
        Ok(())
    }
}

fn report_rejected(sample: &Sample, why: &Rejected) {
    eprintln!(
        "{NAME}: dropped a sample on {} ({why}); further drops on it are only counted",
        sample.key_expr()
    );
}

/// Starts the inbound thread: subscribes to `<prefix>/<ns>/setpoint` and
/// `<prefix>/<ns>/pose_cmd` (as `[services.zenoh] accept_*` say), remote
/// publishers only, until `stop` is set. Fails if it cannot set up.
pub fn start(
    z: &ZenohService,
    ns: &str,
    zenoh: zenoh::Session,
    stop: Arc<AtomicBool>,
) -> Result<Inbound, String> {
    let mut topics = Vec::new();
    if z.accept_setpoint {
        topics.push(Topic::Setpoint);
    }
    if z.accept_pose_cmd {
        topics.push(Topic::PoseCmd);
    }
    let keys: Vec<(Topic, String)> = topics
        .iter()
        .map(|t| (*t, wire::key(&z.key_prefix, ns, *t)))
        .collect();
    let ns = ns.to_string();
    let (ready_tx, ready_rx) = mpsc::channel::<Result<(), String>>();
    let thread = std::thread::Builder::new()
        .name("zenoh-inbound".into())
        .spawn(move || match Worker::set_up(&ns, &zenoh, &keys) {
            Ok(mut worker) => {
                let _ = ready_tx.send(Ok(()));
                worker.run(&stop)
            }
            Err(e) => {
                let _ = ready_tx.send(Err(e.clone()));
                e
            }
        })
        .map_err(|e| format!("cannot start the inbound thread: {e}"))?;
    match ready_rx.recv() {
        Ok(Ok(())) => Ok(Inbound {
            thread,
            topics: topics.iter().map(|t| t.suffix()).collect(),
        }),
        Ok(Err(e)) => Err(e),
        Err(_) => Err("the inbound thread died while setting up".to_string()),
    }
}

struct Worker {
    // Held: dropping a subscriber undeclares it.
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    rx: mpsc::Receiver<Received>,
    setpoint: In<Setpoint>,
    pose_cmd: In<PoseCommand>,
    // Held: the publishers' node.
    _bus: Bus,
}

impl Worker {
    fn set_up(ns: &str, zenoh: &zenoh::Session, keys: &[(Topic, String)]) -> Result<Self, String> {
        let bus = Bus::join(&format!("{NAME}-in"), ns).map_err(|e| e.to_string())?;
        let setpoint = In::new(&bus)?;
        let pose_cmd = In::new(&bus)?;
        let (tx, rx) = mpsc::channel::<Received>();
        let mut subscribers = Vec::new();
        for (topic, key) in keys {
            let tx = tx.clone();
            let topic = *topic;
            let subscriber = zenoh
                .declare_subscriber(key.clone())
                // Never this session's own publications.
                .allowed_origin(Locality::Remote)
                .callback(move |sample| {
                    let _ = tx.send((topic, sample));
                })
                .wait()
                .map_err(|e| format!("cannot subscribe to {key}: {e}"))?;
            subscribers.push(subscriber);
        }
        Ok(Self {
            _subscribers: subscribers,
            rx,
            setpoint,
            pose_cmd,
            _bus: bus,
        })
    }

    /// Publishes what arrives until `stop`; the counts, or why it failed.
    fn run(&mut self, stop: &AtomicBool) -> String {
        while !stop.load(Ordering::Relaxed) {
            let (topic, sample) = match self.rx.recv_timeout(Duration::from_millis(100)) {
                Ok(received) => received,
                Err(mpsc::RecvTimeoutError::Timeout) => continue,
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
            };
            let result = match topic {
                Topic::Setpoint => self.setpoint.take(&sample),
                Topic::PoseCmd => self.pose_cmd.take(&sample),
                _ => Ok(()),
            };
            if let Err(e) = result {
                eprintln!("{NAME}: {e}");
                return format!("failed: {e}");
            }
        }
        format!(
            "setpoint {} (dropped {}), pose_cmd {} (dropped {})",
            self.setpoint.published,
            self.setpoint.rejected,
            self.pose_cmd.published,
            self.pose_cmd.rejected
        )
    }
}
