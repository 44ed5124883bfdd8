//! Local bus to Zenoh: every topic of the namespace, each sample's contract
//! bytes on `<key_prefix>/<ns>/<topic>`, to remote subscribers only.

use crate::wire::{self, Wire};
use horton_bus::{Bus, BusSubscriber, TopicSample};
use horton_msgs::{
    ArmState, DriverStats, PoseCommand, SafeCommand, SensorSample, Setpoint, SupervisorState,
};
use zenoh::Wait;
use zenoh::bytes::Encoding;
use zenoh::pubsub::Publisher;
use zenoh::sample::Locality;

/// One topic carried out.
pub struct Out<T: TopicSample + Wire> {
    pub sub: BusSubscriber<T>,
    publisher: Publisher<'static>,
    sent: std::cell::Cell<u64>,
}

impl<T: TopicSample + Wire> Out<T> {
    fn new(bus: &Bus, zenoh: &zenoh::Session, prefix: &str, ns: &str) -> Result<Self, String> {
        // Room for a burst: the bridge drains every wake, a stall loses the oldest.
        let sub = bus.subscriber::<T>(256).map_err(|e| e.to_string())?;
        let key = wire::key(prefix, ns, T::TOPIC);
        let publisher = zenoh
            .declare_publisher(key.clone())
            .encoding(Encoding::from(wire::encoding_of::<T>()))
            // No batching: a remote pose controller answers each sample.
            .express(true)
            // Never back to this session's own inbound subscribers.
            .allowed_destination(Locality::Remote)
            .wait()
            .map_err(|e| format!("cannot declare the Zenoh publisher {key}: {e}"))?;
        Ok(Self {
            sub,
            publisher,
            sent: std::cell::Cell::new(0),
        })
    }

    /// Puts every queued sample except those this process published (the
    /// inbound side's): a remote publisher does not get its own back.
    fn forward(&self, own_pid: u32) -> Result<(), String> {
        let mut error = None;
        self.sub
            .drain_with_origin(|sample, origin| {
                if origin.pid == Some(own_pid) || error.is_some() {
                    return;
                }
                match self.publisher.put(wire::to_bytes(&sample)).wait() {
                    Ok(()) => self.sent.set(self.sent.get() + 1),
                    Err(e) => {
                        error = Some(format!("cannot put on {}: {e}", self.publisher.key_expr()))
                    }
                }
            })
            .map_err(|e| e.to_string())?;
        error.map_or(Ok(()), Err)
    }
}

/// Every topic, in the order a remote controller needs them first.
pub struct Outbound {
    pub sensor: Out<SensorSample>,
    pub setpoint: Out<Setpoint>,
    pub safe_cmd: Out<SafeCommand>,
    pub pose_cmd: Out<PoseCommand>,
    pub supervisor_state: Out<SupervisorState>,
    pub driver_stats: Out<DriverStats>,
    pub arm_state: Out<ArmState>,
    own_pid: u32,
}

impl Outbound {
    pub fn new(bus: &Bus, zenoh: &zenoh::Session, prefix: &str, ns: &str) -> Result<Self, String> {
        Ok(Self {
            sensor: Out::new(bus, zenoh, prefix, ns)?,
            setpoint: Out::new(bus, zenoh, prefix, ns)?,
            safe_cmd: Out::new(bus, zenoh, prefix, ns)?,
            pose_cmd: Out::new(bus, zenoh, prefix, ns)?,
            supervisor_state: Out::new(bus, zenoh, prefix, ns)?,
            driver_stats: Out::new(bus, zenoh, prefix, ns)?,
            arm_state: Out::new(bus, zenoh, prefix, ns)?,
            own_pid: std::process::id(),
        })
    }

    pub fn forward(&self) -> Result<(), String> {
        let pid = self.own_pid;
        self.sensor.forward(pid)?;
        self.setpoint.forward(pid)?;
        self.safe_cmd.forward(pid)?;
        self.pose_cmd.forward(pid)?;
        self.supervisor_state.forward(pid)?;
        self.driver_stats.forward(pid)?;
        self.arm_state.forward(pid)
    }

    pub fn counts_line(&self) -> String {
        format!(
            "sensor {}, setpoint {}, safe_cmd {}, pose_cmd {}, supervisor_state {}, driver_stats {}, arm_state {}",
            self.sensor.sent.get(),
            self.setpoint.sent.get(),
            self.safe_cmd.sent.get(),
            self.pose_cmd.sent.get(),
            self.supervisor_state.sent.get(),
            self.driver_stats.sent.get(),
            self.arm_state.sent.get()
        )
    }
}
