//! The chain over iceoryx2 through horton-bus: the stack's own publishers
//! (send + notify) and subscribers woken by a WaitSet.

use super::{Hop, PeerArgs, Role};
use horton_bus::{Bus, BusPublisher, BusSubscriber, TopicSample, Waiter, Wake};
use horton_msgs::{PoseCommand, SafeCommand, SensorSample};
use std::collections::VecDeque;
use std::time::{Duration, Instant};

struct IoxHop<'a, In: TopicSample, Out: TopicSample> {
    publisher: BusPublisher<Out>,
    subscriber: &'a BusSubscriber<In>,
    waiter: &'a Waiter,
    queue: VecDeque<In>,
}

impl<In: TopicSample, Out: TopicSample> Hop<In, Out> for IoxHop<'_, In, Out> {
    fn send(&mut self, value: &Out) -> anyhow::Result<()> {
        Ok(self.publisher.send(*value)?)
    }

    fn recv(&mut self, timeout: Duration) -> anyhow::Result<Option<In>> {
        let deadline = Instant::now() + timeout;
        loop {
            if self.queue.is_empty() {
                self.subscriber.drain(|s| self.queue.push_back(s))?;
            }
            if let Some(s) = self.queue.pop_front() {
                return Ok(Some(s));
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            if self.waiter.wait(left)? == Wake::Stop {
                anyhow::bail!("stopped by a signal");
            }
        }
    }
}

fn with_hop<In: TopicSample, Out: TopicSample>(
    bus: &Bus,
    f: impl FnOnce(&mut IoxHop<'_, In, Out>) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let subscriber = bus.subscriber::<In>(16)?;
    let waiter = Waiter::new()?;
    let _attached = waiter.attach(&subscriber)?;
    let mut hop = IoxHop {
        publisher: bus.publisher::<Out>()?,
        subscriber: &subscriber,
        waiter: &waiter,
        queue: VecDeque::new(),
    };
    f(&mut hop)
}

pub fn run(args: &PeerArgs) -> anyhow::Result<()> {
    let ns = format!("bpeer_{}", args.tag);
    let bus = Bus::join(&format!("bench-peer-{:?}", args.role).to_lowercase(), &ns)?;
    match args.role {
        Role::Driver => with_hop::<SafeCommand, SensorSample>(&bus, |h| super::run_driver(args, h)),
        Role::Controller => with_hop::<SensorSample, PoseCommand>(&bus, |h| {
            super::relay(args, h, super::controller_answer)
        }),
        Role::Supervisor => with_hop::<PoseCommand, SafeCommand>(&bus, |h| {
            super::relay(args, h, super::supervisor_answer)
        }),
    }
}
