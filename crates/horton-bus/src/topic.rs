//! A topic: a publish-subscribe service and the event service of the same
//! name that wakes its subscribers.

use crate::{BusError, Service, TopicSettings, settings_for};
use horton_msgs::{
    ArmState, DriverStats, PoseCommand, SafeCommand, SensorSample, Setpoint, SupervisorState, Topic,
};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::header::payload_header::PayloadHeader;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use std::cell::Cell;
use std::fmt::Debug;
use std::marker::PhantomData;

/// The highest event id a topic's event service carries: the stack and the
/// Python controller notify with iceoryx2's default id, 0; three more are
/// room for a tool that labels its notifications.
const EVENT_ID_MAX: usize = 3;

/// A sample type and the topic that carries it.
pub trait TopicSample: Debug + Copy + ZeroCopySend + 'static {
    const TOPIC: Topic;
}
impl TopicSample for SensorSample {
    const TOPIC: Topic = Topic::Sensor;
}
impl TopicSample for Setpoint {
    const TOPIC: Topic = Topic::Setpoint;
}
impl TopicSample for PoseCommand {
    const TOPIC: Topic = Topic::PoseCmd;
}
impl TopicSample for SafeCommand {
    const TOPIC: Topic = Topic::SafeCmd;
}
impl TopicSample for DriverStats {
    const TOPIC: Topic = Topic::DriverStats;
}
impl TopicSample for ArmState {
    const TOPIC: Topic = Topic::ArmState;
}
impl TopicSample for SupervisorState {
    const TOPIC: Topic = Topic::SupervisorState;
}

/// An open topic: keeps both services alive while held.
pub struct TopicHandle<T: TopicSample> {
    name: String,
    pubsub: publish_subscribe::PortFactory<Service, T, ()>,
    event: event::PortFactory<Service>,
}

impl<T: TopicSample> TopicHandle<T> {
    pub(crate) fn open_or_create(node: &Node<Service>, namespace: &str) -> Result<Self, BusError> {
        let name = T::TOPIC.service_name(namespace);
        let service_name = ServiceName::new(&name)
            .map_err(|e| BusError::new(format!("invalid service name {name}: {e:?}")))?;
        let s = settings_for(T::TOPIC);
        let pubsub = node
            .service_builder(&service_name)
            .publish_subscribe::<T>()
            .max_publishers(s.max_publishers)
            .max_subscribers(s.max_subscribers)
            .subscriber_max_buffer_size(s.subscriber_max_buffer_size)
            .max_nodes(s.max_nodes)
            .history_size(0)
            // A slow subscriber loses its oldest samples; a publisher never blocks.
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| BusError::new(format!("cannot open service {name}: {e:?}")))?;
        let event = node
            .service_builder(&service_name)
            .event()
            // Every notification is event id 0. A listener's drain clears one
            // counter per possible id (iceoryx2's default allows 256), and it
            // drains at every wake-up: that loop was most of the supervisor's
            // own CPU. Opening a service made with more ids still works.
            .event_id_max_value(EVENT_ID_MAX)
            .max_notifiers(s.max_publishers.max(4) + 4)
            .max_listeners(s.max_subscribers)
            .max_nodes(s.max_nodes)
            .open_or_create()
            .map_err(|e| BusError::new(format!("cannot open event service {name}: {e:?}")))?;
        Ok(Self {
            name,
            pubsub,
            event,
        })
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// The publisher limit of the service as it exists (it may have been
    /// created by someone else with other settings).
    pub fn max_publishers(&self) -> usize {
        self.pubsub.static_config().max_publishers()
    }

    /// Refuses a service whose settings differ from the stack's: `open`
    /// accepts "at least" what was asked, so a `safe_cmd` created elsewhere
    /// with room for two publishers would otherwise pass unnoticed.
    pub fn check_settings(&self) -> Result<(), BusError> {
        let want: TopicSettings = settings_for(T::TOPIC);
        let have = self.pubsub.static_config();
        if have.max_publishers() != want.max_publishers {
            return Err(BusError::new(format!(
                "service {} allows {} publishers but the stack requires exactly {}; \
                 another program created it with other settings: stop it and start again",
                self.name,
                have.max_publishers(),
                want.max_publishers
            )));
        }
        if have.subscriber_max_buffer_size() < want.subscriber_max_buffer_size {
            return Err(BusError::new(format!(
                "service {} allows subscriber buffers of {} samples; the stack needs {}",
                self.name,
                have.subscriber_max_buffer_size(),
                want.subscriber_max_buffer_size
            )));
        }
        Ok(())
    }

    /// Refuses a topic that allows more than one publisher. `open` accepts a
    /// service whose limits are "at least" what was asked, so the driver and
    /// the supervisor check that `safe_cmd` really has a single writer.
    pub fn require_single_publisher(&self) -> Result<(), BusError> {
        match self.max_publishers() {
            1 => Ok(()),
            n => Err(BusError::new(format!(
                "{} allows {n} publishers but must allow exactly one (the supervisor); \
                 another program created it with other settings",
                self.name
            ))),
        }
    }

    /// How many publishers are attached right now.
    pub fn publisher_count(&self) -> usize {
        self.pubsub.dynamic_config().number_of_publishers()
    }

    pub fn publisher(&self) -> Result<BusPublisher<T>, BusError> {
        let port = self.pubsub.publisher_builder().create().map_err(|e| {
            BusError::new(format!(
                "cannot attach a publisher to {}: {e:?} (it allows {} publisher{} and {} attached{})",
                self.name,
                self.max_publishers(),
                if self.max_publishers() == 1 { "" } else { "s" },
                self.publisher_count(),
                if T::TOPIC == Topic::SafeCmd { "; is another supervisor running in this namespace?" } else { "" }
            ))
        })?;
        let notifier = self.event.notifier_builder().create().map_err(|e| {
            BusError::new(format!("cannot create a notifier on {}: {e:?}", self.name))
        })?;
        Ok(BusPublisher {
            port,
            notifier,
            name: self.name.clone(),
        })
    }

    pub fn subscriber(&self, buffer: usize) -> Result<BusSubscriber<T>, BusError> {
        let port = self
            .pubsub
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .map_err(|e| {
                BusError::new(format!(
                    "cannot attach a subscriber to {}: {e:?}",
                    self.name
                ))
            })?;
        let listener = self.event.listener_builder().create().map_err(|e| {
            BusError::new(format!("cannot create a listener on {}: {e:?}", self.name))
        })?;
        Ok(BusSubscriber {
            port,
            listener,
            waiters: Cell::new(0),
            name: self.name.clone(),
            _marker: PhantomData,
        })
    }
}

/// Publishes samples of `T` and wakes the subscribers after each.
pub struct BusPublisher<T: TopicSample> {
    port: Publisher<Service, T, ()>,
    notifier: Notifier<Service>,
    name: String,
}

impl<T: TopicSample> BusPublisher<T> {
    /// Sends a copy of `value` and notifies the topic's listeners.
    pub fn send(&self, value: T) -> Result<(), BusError> {
        self.send_quietly(value)?;
        self.notifier
            .notify()
            .map_err(|e| BusError::new(format!("cannot notify {}: {e:?}", self.name)))?;
        Ok(())
    }

    /// Sends a copy of `value` without waking the listeners: they find it
    /// at their next wake-up. For a heartbeat nobody needs at once.
    pub fn send_quietly(&self, value: T) -> Result<(), BusError> {
        self.port
            .send_copy(value)
            .map_err(|e| BusError::new(format!("cannot send on {}: {e:?}", self.name)))?;
        Ok(())
    }
}

/// Who published a sample: the publisher port's id (unique on the machine)
/// and the pid of the process whose node created it, both from the
/// sample's iceoryx2 header (a node id carries its creator's pid).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Origin {
    pub publisher_id: u128,
    pub pid: Option<u32>,
}

/// Receives samples of `T`; its listener wakes a [`crate::Waiter`].
pub struct BusSubscriber<T: TopicSample> {
    port: Subscriber<Service, T, ()>,
    pub(crate) listener: Listener<Service>,
    /// How many waiters it is attached to now. A listener nobody waits on is
    /// left notified: then its publishers skip the wake-up syscall for it
    /// and a drain makes none either (an idle listener costs two).
    pub(crate) waiters: Cell<u32>,
    name: String,
    _marker: PhantomData<T>,
}

impl<T: TopicSample> BusSubscriber<T> {
    /// Hands every queued sample to `f`, oldest first; returns how many.
    /// Drains the listener first, so that a sample arriving meanwhile wakes
    /// the next wait instead of being missed.
    pub fn drain(&self, mut f: impl FnMut(T)) -> Result<usize, BusError> {
        self.reset_listener();
        let mut count = 0;
        loop {
            match self.port.receive() {
                Ok(Some(sample)) => {
                    f(*sample.payload());
                    count += 1;
                }
                Ok(None) => return Ok(count),
                Err(e) => {
                    return Err(BusError::new(format!(
                        "cannot receive on {}: {e:?}",
                        self.name
                    )));
                }
            }
        }
    }

    /// [`drain`](Self::drain), with who published each sample.
    pub fn drain_with_origin(&self, mut f: impl FnMut(T, Origin)) -> Result<usize, BusError> {
        self.reset_listener();
        let mut count = 0;
        loop {
            match self.port.receive() {
                Ok(Some(sample)) => {
                    let header = sample.header();
                    let origin = Origin {
                        publisher_id: sample.origin().value(),
                        pid: header
                            .node_id()
                            .pid::<Service>()
                            .ok()
                            .and_then(|p| u32::try_from(p.value()).ok()),
                    };
                    f(*sample.payload(), origin);
                    count += 1;
                }
                Ok(None) => return Ok(count),
                Err(e) => {
                    return Err(BusError::new(format!(
                        "cannot receive on {}: {e:?}",
                        self.name
                    )));
                }
            }
        }
    }

    /// Takes the listener's pending notification, so that the waiter sleeps
    /// until the next one; nothing to do when no waiter listens.
    fn reset_listener(&self) {
        if self.waiters.get() > 0 {
            let _ = self.listener.try_wait(|_| {});
        }
    }

    /// The newest queued sample, discarding older ones.
    pub fn latest(&self) -> Result<Option<T>, BusError> {
        let mut last = None;
        self.drain(|s| last = Some(s))?;
        Ok(last)
    }

    pub fn name(&self) -> &str {
        &self.name
    }
}
