//! Service names: `<ns>/sensor`, `<ns>/setpoint`, `<ns>/pose_cmd`, `<ns>/safe_cmd`.

/// The default namespace when the config names none.
pub const DEFAULT_NAMESPACE: &str = "horton";

/// The four publish-subscribe topics of the stack.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    Sensor,
    Setpoint,
    PoseCmd,
    SafeCmd,
    /// Internal: the driver's loop statistics, once per second (not part of
    /// the four-sample contract).
    DriverStats,
    /// Internal: the launcher's arm / e-stop state for the supervisor.
    ArmState,
    /// Internal: the supervisor's envelope, residuals and bounds per wire.
    SupervisorState,
}

impl Topic {
    /// The four public topics (not the internal statistics).
    pub const ALL: [Topic; 4] = [
        Topic::Sensor,
        Topic::Setpoint,
        Topic::PoseCmd,
        Topic::SafeCmd,
    ];

    /// The last path element of the service name.
    pub const fn suffix(self) -> &'static str {
        match self {
            Topic::Sensor => "sensor",
            Topic::Setpoint => "setpoint",
            Topic::PoseCmd => "pose_cmd",
            Topic::SafeCmd => "safe_cmd",
            Topic::DriverStats => "driver_stats",
            Topic::ArmState => "arm_state",
            Topic::SupervisorState => "supervisor_state",
        }
    }

    /// The full service name in namespace `ns`.
    pub fn service_name(self, ns: &str) -> String {
        format!("{ns}/{}", self.suffix())
    }
}

pub fn sensor_service(ns: &str) -> String {
    Topic::Sensor.service_name(ns)
}
pub fn setpoint_service(ns: &str) -> String {
    Topic::Setpoint.service_name(ns)
}
pub fn pose_cmd_service(ns: &str) -> String {
    Topic::PoseCmd.service_name(ns)
}
pub fn safe_cmd_service(ns: &str) -> String {
    Topic::SafeCmd.service_name(ns)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_carry_the_namespace() {
        assert_eq!(sensor_service("horton"), "horton/sensor");
        assert_eq!(setpoint_service("robot2"), "robot2/setpoint");
        assert_eq!(pose_cmd_service("t"), "t/pose_cmd");
        assert_eq!(safe_cmd_service("t"), "t/safe_cmd");
    }
}
