//! Everything iceoryx2 in one place: nodes, the four topics with their
//! paired event services and the stack's settings, publishers that notify
//! after every send, subscribers that drain their listener, and a WaitSet
//! loop that sleeps until an event, a deadline or a termination signal.
//!
//! Services never name iceoryx2 types; they call this crate.

pub mod abandoned_segments;
mod clock;
pub mod cpu_wakeup;
mod error;
mod iceoryx_config;
pub mod realtime;
pub mod run_state;
mod settings;
mod topic;
mod wait;

pub use clock::{RUN_START_ENV, monotonic_ns, run_start_ns};
pub use error::BusError;
/// The lockstep run's virtual clock (docs/ARCHITECTURE.md section 11).
pub use horton_lockstep as lockstep;
pub use iceoryx_config::{
    ICEORYX_CONFIG_ENV, iceoryx_config, iceoryx_node_dir, iceoryx_prefix, private_locations,
    write_iceoryx_config,
};
pub use settings::{TopicSettings, settings_for};
pub use topic::{BusPublisher, BusSubscriber, Origin, TopicHandle, TopicSample};
pub use wait::{Attachment, Waiter, Wake, WakeFd, termination_requested};

use iceoryx2::prelude::*;

/// The iceoryx2 service flavour the stack uses: inter-process.
pub type Service = ipc::Service;

/// One process's membership of the bus: its node and namespace.
pub struct Bus {
    node: Node<Service>,
    namespace: String,
}

/// Quieten iceoryx2's own logging to errors only, unless IOX2_LOG_LEVEL
/// asks for another level. Before anything reads iceoryx2's config (`iceoryx_config`): it
/// warns on every start that no config file was loaded, which is the
/// stack's normal case.
pub(crate) fn quiet_iceoryx_logging() {
    // Once per process: iceoryx2 complains about a bad IOX2_LOG_LEVEL on
    // every read of it.
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error)
    });
}

/// Removes what processes that died without cleaning up left on the bus
/// (their nodes and the ports those held); how many dead nodes were cleared.
/// Creating a node does this too; this is for a process that already has one.
pub fn remove_dead_nodes() -> usize {
    let Ok(config) = iceoryx_config() else {
        return 0;
    };
    remove_abandoned_segments();
    let mut removed = 0;
    let _ = Node::<Service>::list(&config, |state| {
        if let NodeState::<Service>::Dead(view) = state
            && view.try_remove_stale_resources().is_ok()
        {
            removed += 1;
        }
        CallbackProgression::Continue
    });
    removed
}

/// Removes this user's segments that a killed creator left empty
/// (`abandoned_segments`), saying on stderr which and why. Only root's
/// cleanup hangs on them (anyone else fails to open a write-only file at
/// once, and iceoryx2 then removes it), so only root sweeps.
fn remove_abandoned_segments() {
    let uid = run_state::current_uid();
    if uid != 0 {
        return;
    }
    let Ok(prefix) = iceoryx_prefix() else {
        return;
    };
    for path in abandoned_segments::remove_abandoned_segments(&prefix, uid) {
        eprintln!(
            "horton-bus: removed {}: an iceoryx2 segment left empty and write-only by a process \
             killed while creating it (iceoryx2 would wait for it forever)",
            path.display()
        );
    }
}

impl Drop for Bus {
    /// Before the node goes: dropping it cleans up dead nodes too.
    fn drop(&mut self) {
        remove_abandoned_segments();
    }
}

impl Bus {
    /// Joins the bus as `process` (the node name, e.g. `horton-driver`) in `namespace`.
    /// Creating the node also cleans up nodes that died without cleaning up.
    pub fn join(process: &str, namespace: &str) -> Result<Self, BusError> {
        let name = NodeName::new(&format!("{process}@{namespace}")).map_err(|e| {
            BusError::new(format!("invalid node name {process}@{namespace}: {e:?}"))
        })?;
        let config = iceoryx_config()?;
        // Before the node: creating it cleans up dead nodes, which hangs on such a segment.
        remove_abandoned_segments();
        let node = NodeBuilder::new()
            .name(&name)
            // Per user: two users' stacks never share iceoryx2's files (iceoryx_config.rs).
            .config(&config)
            // The WaitSet reports SIGINT/SIGTERM to the loop instead of the process dying.
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<Service>()
            .map_err(|e| BusError::new(format!("cannot create iceoryx2 node {process}: {e:?}")))?;
        Ok(Self {
            node,
            namespace: namespace.to_string(),
        })
    }

    pub fn namespace(&self) -> &str {
        &self.namespace
    }

    /// Opens (or creates, with the stack's settings) the topic carrying `T`.
    pub fn topic<T: TopicSample>(&self) -> Result<TopicHandle<T>, BusError> {
        // Opening a service cleans up dead nodes too.
        remove_abandoned_segments();
        TopicHandle::open_or_create(&self.node, &self.namespace)
    }

    /// A publisher on `T`'s topic; fails clearly if the topic has no free
    /// publisher slot (for `safe_cmd`: another supervisor is already running).
    pub fn publisher<T: TopicSample>(&self) -> Result<BusPublisher<T>, BusError> {
        self.topic::<T>()?.publisher()
    }

    /// A subscriber on `T`'s topic that queues up to `buffer` samples.
    pub fn subscriber<T: TopicSample>(&self, buffer: usize) -> Result<BusSubscriber<T>, BusError> {
        self.topic::<T>()?.subscriber(buffer)
    }

    /// Opens every topic of the namespace with the stack's settings and checks
    /// that an existing service has exactly them. The launcher holds the
    /// returned handles so the services outlive any one process.
    pub fn create_all(&self) -> Result<AllTopics, BusError> {
        let all = AllTopics {
            sensor: self.topic()?,
            setpoint: self.topic()?,
            pose_cmd: self.topic()?,
            safe_cmd: self.topic()?,
            driver_stats: self.topic()?,
            arm_state: self.topic()?,
            supervisor_state: self.topic()?,
        };
        all.sensor.check_settings()?;
        all.setpoint.check_settings()?;
        all.pose_cmd.check_settings()?;
        all.safe_cmd.check_settings()?;
        all.driver_stats.check_settings()?;
        all.arm_state.check_settings()?;
        all.supervisor_state.check_settings()?;
        Ok(all)
    }
}

/// Handles to all four topics of a namespace.
pub struct AllTopics {
    pub sensor: TopicHandle<horton_msgs::SensorSample>,
    pub setpoint: TopicHandle<horton_msgs::Setpoint>,
    pub pose_cmd: TopicHandle<horton_msgs::PoseCommand>,
    pub safe_cmd: TopicHandle<horton_msgs::SafeCommand>,
    pub driver_stats: TopicHandle<horton_msgs::DriverStats>,
    pub arm_state: TopicHandle<horton_msgs::ArmState>,
    pub supervisor_state: TopicHandle<horton_msgs::SupervisorState>,
}
