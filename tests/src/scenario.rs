//! What a system test judges against, read from the config the run uses:
//! `T_max`, the timing budget, the setpoints. Never copied numbers, so a
//! changed config changes the tests' deadlines with it.

use horton_msgs::LIMB_COUNT;
use std::path::Path;

/// The CSV keeps 4 decimals; the tests allow this much rounding on `T_max`.
pub const CSV_ROUNDING_C: f64 = 1e-3;

/// The limbs the default scenario can reach (S1 is commanded beyond what it
/// reaches at `T_max`, so the supervisor holds S1- at its bound).
pub const REACHABLE_LIMBS: [usize; 4] = [0, 1, 2, 4];

/// Duties reach the robot as counts of 1e-4 rounded down, and the CSV keeps
/// 4 decimals: a truth row applies a command when they agree this closely.
pub const DUTY_MATCH: f64 = 2e-4;

/// The six services of a run on the simulated robot, as the launcher names them.
pub const SERVICES: [&str; 6] = [
    "logger",
    "sim",
    "supervisor",
    "driver",
    "trajectory",
    "controller",
];

/// The recording the logger writes in a run's log directory.
pub const LOG_FILE: &str = "horton.hlog";

/// The numbers of one config that the tests judge by.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// `[supervisor] t_max_c`.
    pub t_max_c: f64,
    /// `[supervisor] hold_s`: the robot zeroes its outputs this long after the last command.
    pub hold_ns: u64,
    /// `[robot] period_ms`: one sensor frame per period.
    pub period_ns: u64,
    /// `[supervisor] sensor_age_max_s`.
    pub sensor_age_max_ns: u64,
    /// `[supervisor] pose_cmd_wait_s`.
    pub pose_cmd_wait_ns: u64,
    /// `[supervisor] frozen_window_s`.
    pub frozen_window_ns: u64,
    /// `[driver] keepalive_s`.
    pub keepalive_ns: u64,
    /// `[sim] step_s`: the ground truth's row interval (its time resolution).
    pub row_ns: u64,
    /// How long a command written just before a fault may still be on its
    /// way to the robot: one command frame's time on the wire at
    /// `robot.baud` plus `sim.usb_latency_max_s` when `sim.serial_timing`
    /// is on (the robot counts its hold from the frame's last byte), else 0.
    pub command_in_flight_ns: u64,
    /// The last trajectory waypoint: where the limbs settle.
    pub setpoint_deg: [f64; LIMB_COUNT],
    /// When the trajectory reaches its last waypoint, s after the start.
    pub setpoint_time_s: f64,
    /// `[services.controller] max_restarts` (every service has the same default).
    pub controller_max_restarts: u32,
}

fn ns(s: f64) -> u64 {
    (s * 1e9).round() as u64
}

impl Scenario {
    /// The scenario of the config file at `path` (which must parse).
    pub fn load(path: &Path) -> Scenario {
        let c = horton_config::load(path)
            .unwrap_or_else(|e| panic!("the test's config {} must parse: {e}", path.display()));
        let last = c
            .trajectory
            .waypoint
            .last()
            .unwrap_or_else(|| panic!("{}: no trajectory waypoint", path.display()));
        Scenario {
            t_max_c: c.supervisor.t_max_c,
            hold_ns: ns(c.supervisor.hold_s),
            period_ns: u64::from(c.robot.period_ms) * 1_000_000,
            sensor_age_max_ns: ns(c.supervisor.sensor_age_max_s),
            pose_cmd_wait_ns: ns(c.supervisor.pose_cmd_wait_s),
            frozen_window_ns: ns(c.supervisor.frozen_window_s),
            keepalive_ns: ns(c.driver.keepalive_s),
            row_ns: ns(c.sim.step_s),
            command_in_flight_ns: if c.sim.serial_timing {
                ns(c.supervisor_limits().command_wire_s + c.sim.usb_latency_max_s)
            } else {
                0
            },
            setpoint_deg: std::array::from_fn(|j| last.angle_deg[j]),
            setpoint_time_s: last.time_s,
            controller_max_restarts: c.services.controller.max_restarts,
        }
    }

    /// The repository's default config, `config/horton.toml`.
    pub fn default_config() -> Scenario {
        Scenario::load(&crate::repo_root().join("config/horton.toml"))
    }

    /// How soon the robot must be at zero once the supervisor stops sending
    /// fresh duties: one period for a sample in flight, the last command's
    /// way to the robot, the robot's hold for it, one truth row of resolution.
    pub fn zero_deadline_ns(&self) -> u64 {
        self.period_ns + self.hold_deadline_ns()
    }

    /// How soon the robot must be at zero once nothing writes to the port:
    /// the last command written may still be on the wire, then the robot's
    /// own hold, and one truth row.
    pub fn hold_deadline_ns(&self) -> u64 {
        self.command_in_flight_ns + self.hold_ns + self.row_ns
    }
}
