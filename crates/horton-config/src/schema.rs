//! The configuration file's schema. Keys under `[supervisor]`, `[[sma]]` and
//! `[bus]` are fixed because outside tools read them; the rest is ours.
//!
//! Every table refuses unknown keys, so a typo is an error, not a silent default.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub bus: BusConfig,
    pub robot: RobotConfig,
    pub supervisor: SupervisorConfig,
    /// Ten tables, in wire order L1+, L1-, L2+, ... S2-.
    pub sma: Vec<SmaConfig>,
    pub controller: ControllerConfig,
    pub trajectory: TrajectoryConfig,
    #[serde(default)]
    pub driver: DriverConfig,
    #[serde(default)]
    pub logger: LoggerConfig,
    /// The simulated robot, used when `robot.port = "sim"` or by `horton-sim`.
    #[serde(default)]
    pub sim: SimConfig,
    #[serde(default)]
    pub services: ServicesConfig,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct BusConfig {
    #[serde(default = "default_namespace")]
    pub namespace: String,
}

fn default_namespace() -> String {
    horton_msgs::DEFAULT_NAMESPACE.to_string()
}

/// How the driver turns the bend sensor's tip angle alpha into the limb's
/// bending angle theta.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(tag = "rule", rename_all = "snake_case", deny_unknown_fields)]
pub enum AngleRule {
    /// The paper's piecewise-constant-curvature rule: theta = alpha / 2.
    ConstantCurvature,
    /// theta = scale * alpha + offset_deg, for a calibrated sensor.
    Linear { scale: f64, offset_deg: f64 },
}

impl AngleRule {
    pub fn theta_deg(&self, tip_alpha_deg: f64) -> f64 {
        match *self {
            AngleRule::ConstantCurvature => tip_alpha_deg / 2.0,
            AngleRule::Linear { scale, offset_deg } => scale * tip_alpha_deg + offset_deg,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// `"sim"` for the simulated robot, or a serial device path such as `/dev/ttyACM0`.
    pub port: String,
    #[serde(default = "default_baud")]
    pub baud: u32,
    /// The robot streams one sensor frame per period.
    pub period_ms: u32,
    /// The serial protocol version the robot must report in its hello frame.
    pub protocol_version: u8,
    #[serde(default = "default_angle_rule")]
    pub angle: AngleRule,
}

fn default_baud() -> u32 {
    115_200
}
fn default_angle_rule() -> AngleRule {
    AngleRule::ConstantCurvature
}

impl RobotConfig {
    pub fn is_sim(&self) -> bool {
        self.port == "sim"
    }
    pub fn period_s(&self) -> f64 {
        f64::from(self.period_ms) / 1000.0
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SupervisorConfig {
    pub t_max_c: f64,
    pub gamma: f64,
    /// The robot zeroes every output when no valid command came for this long.
    pub hold_s: f64,
    /// A sensor sample older than this is stale and every wire is zeroed.
    pub sensor_age_max_s: f64,
    /// Lowers the bound's T_max to cover thermocouple lag.
    #[serde(default)]
    pub margin_c: f64,
    /// How long the supervisor waits for the pose command answering a sample.
    #[serde(default = "default_pose_cmd_wait_s")]
    pub pose_cmd_wait_s: f64,
    /// The thermocouple's valid range; a reading outside it is invalid.
    #[serde(default = "default_temp_min_c")]
    pub temp_min_c: f64,
    #[serde(default = "default_temp_max_c")]
    pub temp_max_c: f64,
    /// A reading unchanged this long while the model says it should move
    /// by `frozen_threshold_c` is frozen.
    #[serde(default = "default_frozen_window_s")]
    pub frozen_window_s: f64,
    #[serde(default = "default_frozen_threshold_c")]
    pub frozen_threshold_c: f64,
    /// Start armed (the simulator) or disarmed (real hardware).
    #[serde(default)]
    pub start_armed: bool,
    /// What the guarantee covers beyond the model: see [`UncertaintyConfig`].
    #[serde(default)]
    pub uncertainty: UncertaintyConfig,
}

/// `[supervisor.uncertainty]`: the box of true plants, sensors and link
/// delays the bound must keep at or below `T_max` (all default 0: the model
/// is exact). The true wire heats at `b (1 + d_b)`, cools with time constant
/// `tau (1 + d_tau)` towards `T_a + d_a`, with `|d_b| <= a2_rel`,
/// `|d_tau| <= tau_rel`, `|d_a| <= ambient_c`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct UncertaintyConfig {
    /// Relative error of the heating rate (a2 at a fixed tau), in [0, 1).
    #[serde(default)]
    pub a2_rel: f64,
    /// Relative error of the time constant, in [0, 1).
    #[serde(default)]
    pub tau_rel: f64,
    /// Error of the ambient temperature, C.
    #[serde(default)]
    pub ambient_c: f64,
    /// Bound on |reading - sensor|: 3 sigma of noise + one quantisation step
    /// + any constant offset, C.
    #[serde(default)]
    pub reading_c: f64,
    /// Longest first-order lag of the thermocouple behind its wire, s.
    #[serde(default)]
    pub sensor_lag_s: f64,
    /// Longest delivery delay of a frame beyond its wire time, each direction, s.
    #[serde(default)]
    pub link_latency_s: f64,
    /// At rest the wires' true ambients, each against its model's T_a, lie
    /// within this span (C): one room. Enables the supervisor's rest check
    /// of the thermocouples against each other; absent: no check.
    #[serde(default)]
    pub rest_spread_c: Option<f64>,
}

fn default_pose_cmd_wait_s() -> f64 {
    0.005
}
fn default_temp_min_c() -> f64 {
    -20.0
}
fn default_temp_max_c() -> f64 {
    400.0
}
fn default_frozen_window_s() -> f64 {
    0.5
}
fn default_frozen_threshold_c() -> f64 {
    3.0
}

/// One SMA wire's thermal model `T(k+1) = a1 T(k) + a2 u(k) + a3`, fitted at `dt_s`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SmaConfig {
    pub name: String,
    pub a1: f64,
    pub a2: f64,
    pub a3: f64,
    pub dt_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AntiWindupSource {
    /// The paper's form: the controller's own saturation sat(eta).
    OwnSaturation,
    /// The duty the supervisor really let through (from `safe_cmd`).
    AppliedDuty,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    #[serde(default = "default_anti_windup")]
    pub anti_windup: AntiWindupSource,
    /// Five tables in limb order L1, L2, L3, S1, S2.
    pub limb: Vec<LimbGainsConfig>,
}

fn default_anti_windup() -> AntiWindupSource {
    AntiWindupSource::AppliedDuty
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct LimbGainsConfig {
    pub name: String,
    pub k_p: f64,
    pub k_i: f64,
    #[serde(default)]
    pub k_a: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryConfig {
    /// How often the player publishes the interpolated setpoint.
    #[serde(default = "default_trajectory_rate_hz")]
    pub rate_hz: f64,
    /// Start again at the first waypoint after the last.
    #[serde(default)]
    pub repeat: bool,
    /// Piecewise-linear waypoints; times strictly increasing, the first at 0.
    pub waypoint: Vec<WaypointConfig>,
}

impl TrajectoryConfig {
    /// The time between two setpoints.
    pub fn period_ns(&self) -> u64 {
        (1e9 / self.rate_hz) as u64
    }
}

fn default_trajectory_rate_hz() -> f64 {
    50.0
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct WaypointConfig {
    pub time_s: f64,
    /// Bending angle setpoint per limb, in limb order.
    pub angle_deg: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct DriverConfig {
    /// Send an all-zero frame when no fresh `safe_cmd` came for this long.
    #[serde(default = "default_keepalive_s")]
    pub keepalive_s: f64,
    /// How long to wait for the robot's hello frame.
    #[serde(default = "default_hello_timeout_s")]
    pub hello_timeout_s: f64,
    /// Backoff between attempts to reopen a port that disappeared.
    #[serde(default = "default_reconnect_backoff_s")]
    pub reconnect_backoff_s: f64,
    /// The most the robot's clock may run fast or slow against the host's,
    /// in parts per million. The driver maps the robot's clock to the host's
    /// allowing this much drift (so an age is never understated), and treats
    /// a clock that drifts or jumps beyond it as a fault. An ATmega2560 on a
    /// ceramic resonator is within +-0.5 % (5000 ppm) over temperature.
    #[serde(default = "default_clock_drift_max_ppm")]
    pub clock_drift_max_ppm: f64,
    /// The largest step the robot's clock may take forward against the
    /// host's (beyond the drift allowance) before it counts as a fault.
    #[serde(default = "default_clock_jump_max_s")]
    pub clock_jump_max_s: f64,
}

fn default_keepalive_s() -> f64 {
    0.015
}
fn default_hello_timeout_s() -> f64 {
    1.0
}
fn default_reconnect_backoff_s() -> f64 {
    0.2
}
fn default_clock_drift_max_ppm() -> f64 {
    5000.0
}
fn default_clock_jump_max_s() -> f64 {
    0.005
}

impl Default for DriverConfig {
    fn default() -> Self {
        Self {
            keepalive_s: default_keepalive_s(),
            hello_timeout_s: default_hello_timeout_s(),
            reconnect_backoff_s: default_reconnect_backoff_s(),
            clock_drift_max_ppm: default_clock_drift_max_ppm(),
            clock_jump_max_s: default_clock_jump_max_s(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct LoggerConfig {
    /// Samples each topic's subscriber may queue before the oldest is lost.
    #[serde(default = "default_logger_buffer")]
    pub buffer_samples: usize,
}

fn default_logger_buffer() -> usize {
    256
}

impl Default for LoggerConfig {
    fn default() -> Self {
        Self {
            buffer_samples: default_logger_buffer(),
        }
    }
}

/// The simulated robot: its true plant, its thermocouples, its serial link and
/// the faults it can inject. Every key is documented in `config/horton.toml`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// Plant integration step (and ground-truth row interval).
    #[serde(default = "default_sim_step_s")]
    pub step_s: f64,
    /// The true plant against the supervisor's model (see `horton-plant`'s
    /// `WireParams`): relative error of the heating rate `b`
    /// (0.1 = the real wire heats 10% faster than the model says) ...
    #[serde(default)]
    pub a2_mismatch: PerWire,
    /// ... relative error of the time constant (the heating rate kept) ...
    #[serde(default)]
    pub tau_mismatch: PerWire,
    /// ... and the true ambient minus the model's, in C.
    #[serde(default)]
    pub ambient_offset_c: PerWire,
    /// The thermocouple: Gaussian noise sigma (truncated at 3 sigma) ...
    #[serde(default)]
    pub temp_noise_c: PerWire,
    /// ... readings truncated down to this step (0: none) ...
    #[serde(default)]
    pub temp_quant_c: PerWire,
    /// ... and the first-order lag of the sensor behind the wire (0: none).
    #[serde(default)]
    pub temp_lag_s: PerWire,
    #[serde(default)]
    pub angle_noise_deg: f64,
    /// Every byte on the pty takes 10 bit times at `robot.baud`, both ways.
    #[serde(default = "default_serial_timing")]
    pub serial_timing: bool,
    /// A random delivery delay in [0, this] on every frame, both ways, in order.
    #[serde(default)]
    pub usb_latency_max_s: f64,
    #[serde(default)]
    pub seed: u64,
    #[serde(default)]
    pub push: Vec<PushConfig>,
    #[serde(default)]
    pub faults: SimFaultsConfig,
}

impl SimConfig {
    /// The ideal robot: the plant is the supervisor's model and the
    /// thermocouples are exact (no mismatch, noise, quantisation or lag);
    /// the link's timing is left as configured. For tests that make a
    /// point about something else.
    pub fn make_ideal(&mut self) {
        for k in [
            &mut self.a2_mismatch,
            &mut self.tau_mismatch,
            &mut self.ambient_offset_c,
            &mut self.temp_noise_c,
            &mut self.temp_quant_c,
            &mut self.temp_lag_s,
        ] {
            *k = PerWire::All(0.0);
        }
    }
}

fn default_sim_step_s() -> f64 {
    0.001
}
fn default_serial_timing() -> bool {
    true
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            step_s: default_sim_step_s(),
            a2_mismatch: PerWire::default(),
            tau_mismatch: PerWire::default(),
            ambient_offset_c: PerWire::default(),
            temp_noise_c: PerWire::default(),
            temp_quant_c: PerWire::default(),
            temp_lag_s: PerWire::default(),
            angle_noise_deg: 0.0,
            serial_timing: default_serial_timing(),
            usb_latency_max_s: 0.0,
            seed: 0,
            push: Vec::new(),
            faults: SimFaultsConfig::default(),
        }
    }
}

/// A number per wire: one value for every wire (`x = 0.1`), or a list in
/// wire order L1+, L1-, ... S2- (`x = [0.1, ...]`, ten values; an empty list
/// means 0 on every wire, as `a2_mismatch = []` always did).
#[derive(Debug, Clone, PartialEq)]
pub enum PerWire {
    All(f64),
    Each(Vec<f64>),
}

impl Default for PerWire {
    fn default() -> Self {
        PerWire::All(0.0)
    }
}

impl PerWire {
    /// The value of wire `i` (0 past the end of a short list, which the
    /// validation refuses anyway).
    pub fn get(&self, i: usize) -> f64 {
        match self {
            PerWire::All(x) => *x,
            PerWire::Each(v) => v.get(i).copied().unwrap_or(0.0),
        }
    }

    /// Every wire's value, in wire order.
    pub fn values(&self) -> [f64; horton_msgs::SMA_COUNT] {
        std::array::from_fn(|i| self.get(i))
    }

    /// The largest magnitude over the wires.
    pub fn max_abs(&self) -> f64 {
        self.values().iter().fold(0.0, |m, x| m.max(x.abs()))
    }
}

impl Serialize for PerWire {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            PerWire::All(x) => s.serialize_f64(*x),
            PerWire::Each(v) => v.serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for PerWire {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl<'de> serde::de::Visitor<'de> for Visitor {
            type Value = PerWire;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number (every wire) or a list of numbers in wire order")
            }
            fn visit_f64<E: serde::de::Error>(self, x: f64) -> Result<PerWire, E> {
                Ok(PerWire::All(x))
            }
            fn visit_i64<E: serde::de::Error>(self, x: i64) -> Result<PerWire, E> {
                Ok(PerWire::All(x as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, x: u64) -> Result<PerWire, E> {
                Ok(PerWire::All(x as f64))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<PerWire, A::Error> {
                let mut v = Vec::new();
                while let Some(x) = seq.next_element::<f64>()? {
                    v.push(x);
                }
                Ok(PerWire::Each(v))
            }
        }
        d.deserialize_any(Visitor)
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PushConfig {
    pub start_s: f64,
    pub end_s: f64,
    /// Limb name: L1, L2, L3, S1 or S2.
    pub limb: String,
    pub size_deg: f64,
}

/// Faults the simulator injects on purpose, for tests.
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SimFaultsConfig {
    /// Probability per byte of a flipped bit, both directions.
    #[serde(default)]
    pub bit_flip_rate: f64,
    /// Probability per frame of random garbage bytes inserted, both directions.
    #[serde(default)]
    pub garbage_rate: f64,
    /// Delay each command frame by a uniform random time up to this.
    #[serde(default)]
    pub command_delay_max_s: f64,
    /// Scripted thermocouple faults.
    #[serde(default)]
    pub sensor: Vec<SensorFaultConfig>,
    /// Windows in which the robot's frames are held back on the way to the
    /// host (a USB buffer that stalls) and then delivered all at once.
    #[serde(default)]
    pub hold_back: Vec<HoldBackConfig>,
}

/// One window of `[[sim.faults.hold_back]]`, in run time.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct HoldBackConfig {
    pub start_s: f64,
    pub end_s: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SensorFaultConfig {
    /// Wire name, e.g. "L3+".
    pub wire: String,
    pub start_s: f64,
    pub end_s: f64,
    /// "nan", "out_of_range", "frozen", "detached" or "offset".
    pub kind: SensorFaultKind,
    /// `frozen` only: the stuck reading toggles by this much every sample.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flicker_c: Option<f64>,
    /// `offset` only (and required there): added to the reading.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset_c: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorFaultKind {
    /// Reads NaN (the amplifier reports an open circuit).
    Nan,
    /// Reads a number outside the supervisor's valid range.
    OutOfRange,
    /// Stuck at the reading it had when the fault began (optionally flickering).
    Frozen,
    /// Off its wire: reads the true ambient plus the sensor's noise.
    Detached,
    /// A constant error `offset_c` added to the reading.
    Offset,
}

/// Restart policy of one service under `horton up`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    Always,
    OnFailure,
    Never,
}

impl RestartPolicy {
    /// As the config spells it (`restart = "on-failure"`).
    pub fn as_str(self) -> &'static str {
        match self {
            RestartPolicy::Always => "always",
            RestartPolicy::OnFailure => "on-failure",
            RestartPolicy::Never => "never",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ServicePolicy {
    pub restart: RestartPolicy,
    /// First restart delay; doubles per restart up to `backoff_max_s`.
    #[serde(default = "default_backoff_s")]
    pub backoff_s: f64,
    #[serde(default = "default_backoff_max_s")]
    pub backoff_max_s: f64,
    /// At most this many restarts within `window_s`, then the service has failed.
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    #[serde(default = "default_window_s")]
    pub window_s: f64,
    /// SCHED_FIFO priority (1-99) for the loop's services (driver,
    /// supervisor, controller); none: normal scheduling. Where the user may
    /// not (no root, CAP_SYS_NICE or rtprio limit) the service warns once
    /// and runs normally.
    #[serde(default)]
    pub rt_priority: Option<u8>,
    /// mlockall the service's memory (page faults cost milliseconds);
    /// default: on when `rt_priority` is set.
    #[serde(default)]
    pub lock_memory: Option<bool>,
}

/// The services that may ask for real-time scheduling: the control loop's.
pub const RT_SERVICES: [&str; 3] = ["driver", "supervisor", "controller"];

fn default_backoff_s() -> f64 {
    0.05
}
fn default_backoff_max_s() -> f64 {
    1.0
}
fn default_max_restarts() -> u32 {
    30
}
fn default_window_s() -> f64 {
    60.0
}

impl ServicePolicy {
    pub fn with(restart: RestartPolicy) -> Self {
        Self {
            restart,
            backoff_s: default_backoff_s(),
            backoff_max_s: default_backoff_max_s(),
            max_restarts: default_max_restarts(),
            window_s: default_window_s(),
            rt_priority: None,
            lock_memory: None,
        }
    }

    /// Whether the service locks its memory: `lock_memory`, else whenever
    /// it runs at a real-time priority.
    pub fn locks_memory(&self) -> bool {
        self.lock_memory.unwrap_or(self.rt_priority.is_some())
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ServicesConfig {
    #[serde(default = "always")]
    pub sim: ServicePolicy,
    #[serde(default = "always")]
    pub driver: ServicePolicy,
    #[serde(default = "always")]
    pub supervisor: ServicePolicy,
    #[serde(default = "on_failure")]
    pub controller: ServicePolicy,
    #[serde(default = "always")]
    pub trajectory: ServicePolicy,
    #[serde(default = "always")]
    pub logger: ServicePolicy,
    /// Optional: the live Foxglove view (`horton-foxglove`).
    #[serde(default)]
    pub foxglove: FoxgloveService,
    /// Optional: the Zenoh bridge (`horton-zenoh`).
    #[serde(default)]
    pub zenoh: ZenohService,
}

/// `[services.foxglove]`: the foxglove crate's WebSocket server, every topic
/// with its JSON schema.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct FoxgloveService {
    #[serde(default)]
    pub enabled: bool,
    /// host:port the WebSocket server listens on.
    #[serde(default = "default_foxglove_address")]
    pub address: String,
    #[serde(default = "default_restart_always")]
    pub restart: RestartPolicy,
    #[serde(default = "default_backoff_s")]
    pub backoff_s: f64,
    #[serde(default = "default_backoff_max_s")]
    pub backoff_max_s: f64,
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    #[serde(default = "default_window_s")]
    pub window_s: f64,
}

fn default_foxglove_address() -> String {
    "127.0.0.1:8765".to_string()
}

impl Default for FoxgloveService {
    fn default() -> Self {
        Self {
            enabled: false,
            address: default_foxglove_address(),
            restart: RestartPolicy::Always,
            backoff_s: default_backoff_s(),
            backoff_max_s: default_backoff_max_s(),
            max_restarts: default_max_restarts(),
            window_s: default_window_s(),
        }
    }
}

impl FoxgloveService {
    pub fn policy(&self) -> ServicePolicy {
        ServicePolicy {
            restart: self.restart,
            backoff_s: self.backoff_s,
            backoff_max_s: self.backoff_max_s,
            max_restarts: self.max_restarts,
            window_s: self.window_s,
            rt_priority: None,
            lock_memory: None,
        }
    }
}

/// `[services.zenoh]`: telemetry out on `<key_prefix>/<ns>/<topic>` with the
/// contract's bytes; setpoints and pose commands in; never safe_cmd.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ZenohService {
    #[serde(default)]
    pub enabled: bool,
    /// "peer" or "client".
    #[serde(default = "default_zenoh_mode")]
    pub mode: String,
    /// Zenoh endpoints to listen on, e.g. "tcp/127.0.0.1:7447".
    #[serde(default = "default_zenoh_listen")]
    pub listen: Vec<String>,
    /// Zenoh endpoints to connect to.
    #[serde(default)]
    pub connect: Vec<String>,
    /// The first segment of every key: `<key_prefix>/<ns>/<topic>`.
    #[serde(default = "default_zenoh_key_prefix")]
    pub key_prefix: String,
    /// Take setpoints from remote publishers onto the local bus.
    #[serde(default = "default_true")]
    pub accept_setpoint: bool,
    /// Take pose commands from remote publishers onto the local bus (the
    /// local supervisor gates them like any other).
    #[serde(default = "default_true")]
    pub accept_pose_cmd: bool,
    #[serde(default = "default_restart_always")]
    pub restart: RestartPolicy,
    #[serde(default = "default_backoff_s")]
    pub backoff_s: f64,
    #[serde(default = "default_backoff_max_s")]
    pub backoff_max_s: f64,
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    #[serde(default = "default_window_s")]
    pub window_s: f64,
}

fn default_zenoh_mode() -> String {
    "peer".to_string()
}
fn default_zenoh_listen() -> Vec<String> {
    vec!["tcp/127.0.0.1:7447".to_string()]
}
fn default_zenoh_key_prefix() -> String {
    "horton".to_string()
}
fn default_true() -> bool {
    true
}
fn default_restart_always() -> RestartPolicy {
    RestartPolicy::Always
}

impl Default for ZenohService {
    fn default() -> Self {
        Self {
            enabled: false,
            mode: default_zenoh_mode(),
            listen: default_zenoh_listen(),
            connect: Vec::new(),
            key_prefix: default_zenoh_key_prefix(),
            accept_setpoint: true,
            accept_pose_cmd: true,
            restart: RestartPolicy::Always,
            backoff_s: default_backoff_s(),
            backoff_max_s: default_backoff_max_s(),
            max_restarts: default_max_restarts(),
            window_s: default_window_s(),
        }
    }
}

impl ZenohService {
    pub fn policy(&self) -> ServicePolicy {
        ServicePolicy {
            restart: self.restart,
            backoff_s: self.backoff_s,
            backoff_max_s: self.backoff_max_s,
            max_restarts: self.max_restarts,
            window_s: self.window_s,
            rt_priority: None,
            lock_memory: None,
        }
    }
}

fn always() -> ServicePolicy {
    ServicePolicy::with(RestartPolicy::Always)
}
fn on_failure() -> ServicePolicy {
    ServicePolicy::with(RestartPolicy::OnFailure)
}

impl Default for ServicesConfig {
    fn default() -> Self {
        Self {
            sim: always(),
            driver: always(),
            supervisor: always(),
            controller: on_failure(),
            trajectory: always(),
            logger: always(),
            foxglove: FoxgloveService::default(),
            zenoh: ZenohService::default(),
        }
    }
}

impl ServicesConfig {
    /// Each service's policy with its short name, in start order.
    pub fn iter(&self) -> impl Iterator<Item = (&'static str, &ServicePolicy)> {
        [
            ("sim", &self.sim),
            ("driver", &self.driver),
            ("supervisor", &self.supervisor),
            ("logger", &self.logger),
            ("trajectory", &self.trajectory),
            ("controller", &self.controller),
        ]
        .into_iter()
    }
}
