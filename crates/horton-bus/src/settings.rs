//! The service settings the stack needs, per topic.

use horton_msgs::Topic;

/// What a topic's publish-subscribe service is created with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicSettings {
    /// `safe_cmd` and `sensor` have one source each; a second publisher is refused.
    pub max_publishers: usize,
    pub max_subscribers: usize,
    /// The largest queue a subscriber may ask for (the logger's).
    pub subscriber_max_buffer_size: usize,
    pub max_nodes: usize,
}

/// Settings for `topic`. Only the supervisor publishes `safe_cmd` and only the
/// driver `sensor`; a few pose controllers or setpoint sources may overlap
/// briefly during a swap.
pub const fn settings_for(topic: Topic) -> TopicSettings {
    let max_publishers = match topic {
        Topic::SafeCmd
        | Topic::Sensor
        | Topic::DriverStats
        | Topic::ArmState
        | Topic::SupervisorState => 1,
        Topic::PoseCmd | Topic::Setpoint => 4,
    };
    TopicSettings {
        max_publishers,
        max_subscribers: 16,
        subscriber_max_buffer_size: 1024,
        max_nodes: 32,
    }
}
