//! `horton top`'s pure part: the latest samples of a running stack in, a
//! view model out (every number already formatted, so that what the screen
//! shows is what these tests check). No bus, no terminal, time passed in.

use crate::up::state_file::LauncherState;
use horton_msgs::{
    ArmState, DriverStats, FAULT_WIRE_MASK, LIMB_COUNT, LIMB_NAMES, SMA_COUNT, SMA_NAMES,
    SafeCommand, SensorSample, Setpoint, SupervisorState, angle_valid_bit, fault_names,
    fault_wire_bit, limited_bit, temp_valid_bit,
};
use std::collections::VecDeque;

/// The loop rate is the sensor samples of the last second.
const RATE_WINDOW_NS: u64 = 1_000_000_000;
/// A sensor sample older than this makes the header say the data is stale.
const STALE_NS: u64 = 500_000_000;

/// Everything `horton top` has seen, latest first.
#[derive(Debug, Default)]
pub struct Watch {
    pub t_max_c: f64,
    sensor: Option<SensorSample>,
    /// When each recent sensor sample arrived (our clock), for the rate.
    sensor_arrivals_ns: VecDeque<u64>,
    safe: Option<SafeCommand>,
    setpoint: Option<Setpoint>,
    supervisor: Option<SupervisorState>,
    stats: Option<DriverStats>,
    arm: Option<ArmState>,
    launcher: Option<Result<LauncherState, String>>,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ArmWord {
    Armed,
    Disarmed,
    Estop,
    /// No arm_state sample yet.
    Unknown,
}

impl ArmWord {
    pub fn text(&self) -> &'static str {
        match self {
            ArmWord::Armed => "ARMED",
            ArmWord::Disarmed => "DISARMED",
            ArmWord::Estop => "E-STOP",
            ArmWord::Unknown => "arm state ?",
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    pub namespace: String,
    pub arm: ArmWord,
    /// "loop 100.0 Hz" or "loop - (no sensor samples)".
    pub loop_rate: String,
    /// Latency percentiles and misses of the driver's last window.
    pub latency: String,
    /// "link up" / "link DOWN" / "link ?".
    pub link: String,
    /// Why the numbers below may be old, if they are.
    pub stale: Option<String>,
    /// The reasons every wire is zeroed, if any (no_pose_cmd, estop, ...).
    pub faults: String,
}

#[derive(Debug, Clone, PartialEq)]
pub struct WireRow {
    pub name: &'static str,
    /// Temperature reading, C, 2 decimals; "NaN" or "-" when invalid or absent.
    pub temp_c: String,
    /// reading / T_max in [0, 1] for the gauge (0 when invalid).
    pub temp_ratio: f64,
    pub u_max: String,
    pub requested: String,
    pub duty: String,
    pub limited: bool,
    /// Zeroed by a temperature fault (`safe_cmd.faults` bit of the wire).
    pub fault: bool,
    /// The trust monitor's flags: "suspect", "DISTRUSTED" or "".
    pub trust: &'static str,
    /// Reading minus the envelope's prediction, C, signed, 2 decimals.
    pub residual_c: String,
}

#[derive(Debug, Clone, PartialEq)]
pub struct LimbRow {
    pub name: &'static str,
    pub angle_deg: String,
    pub setpoint_deg: String,
    pub error_deg: String,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ServiceLine {
    pub name: String,
    pub state: String,
    pub pid: String,
    pub restarts: u32,
    pub uptime: String,
    pub last_exit: String,
}

#[derive(Debug, Clone, PartialEq)]
pub struct View {
    pub header: Header,
    pub t_max: String,
    pub wires: Vec<WireRow>,
    pub limbs: Vec<LimbRow>,
    /// The launcher's services, or why they cannot be shown.
    pub services: Result<Vec<ServiceLine>, String>,
}

fn fixed(x: f32, decimals: usize) -> String {
    if x.is_finite() {
        format!("{x:.decimals$}")
    } else {
        "-".to_string()
    }
}

fn ms(ns: u64) -> String {
    format!("{:.2}", ns as f64 / 1e6)
}

impl Watch {
    pub fn new(t_max_c: f64) -> Self {
        Self {
            t_max_c,
            ..Self::default()
        }
    }

    pub fn on_sensor(&mut self, s: SensorSample, now_ns: u64) {
        self.sensor = Some(s);
        self.sensor_arrivals_ns.push_back(now_ns);
        while self
            .sensor_arrivals_ns
            .front()
            .is_some_and(|t| now_ns.saturating_sub(*t) > RATE_WINDOW_NS)
        {
            self.sensor_arrivals_ns.pop_front();
        }
    }
    pub fn on_safe_cmd(&mut self, c: SafeCommand) {
        self.safe = Some(c);
    }
    pub fn on_setpoint(&mut self, s: Setpoint) {
        self.setpoint = Some(s);
    }
    pub fn on_supervisor_state(&mut self, v: SupervisorState) {
        self.supervisor = Some(v);
    }
    pub fn on_driver_stats(&mut self, d: DriverStats) {
        self.stats = Some(d);
    }
    pub fn on_arm_state(&mut self, a: ArmState) {
        self.arm = Some(a);
    }
    pub fn on_launcher(&mut self, state: Result<LauncherState, String>) {
        self.launcher = Some(state);
    }

    fn header(&self, namespace: &str, now_ns: u64) -> Header {
        let arm = match &self.arm {
            None => ArmWord::Unknown,
            Some(a) if a.estop != 0 => ArmWord::Estop,
            Some(a) if a.armed != 0 => ArmWord::Armed,
            Some(_) => ArmWord::Disarmed,
        };
        let recent = self
            .sensor_arrivals_ns
            .iter()
            .filter(|t| now_ns.saturating_sub(**t) <= RATE_WINDOW_NS)
            .count();
        let loop_rate = match self.sensor {
            None => "loop - (no sensor samples)".to_string(),
            Some(_) => format!("loop {:.1} Hz", recent as f64 * 1e9 / RATE_WINDOW_NS as f64),
        };
        let latency = match &self.stats {
            Some(d) if d.window_cycles > 0 => format!(
                "latency p50 {} p99 {} p99.9 {} max {} ms, missed {}",
                ms(d.latency_p50_ns),
                ms(d.latency_p99_ns),
                ms(d.latency_p999_ns),
                ms(d.latency_max_ns),
                d.missed_total
            ),
            Some(_) => "latency - (no cycles)".to_string(),
            None => "latency - (no driver stats yet)".to_string(),
        };
        let link = match &self.stats {
            Some(d) if d.link_up != 0 => "link up",
            Some(_) => "link DOWN",
            None => "link ?",
        }
        .to_string();
        let last = self.sensor_arrivals_ns.back().copied();
        let stale = match last {
            None => Some("no sensor sample yet".to_string()),
            Some(t) if now_ns.saturating_sub(t) > STALE_NS => Some(format!(
                "last sensor sample {:.1} s ago",
                now_ns.saturating_sub(t) as f64 / 1e9
            )),
            Some(_) => None,
        };
        let reasons = self
            .safe
            .map(|c| fault_names(c.faults & !FAULT_WIRE_MASK))
            .unwrap_or_default();
        let faults = if reasons.is_empty() {
            "-".to_string()
        } else {
            reasons.join(",")
        };
        Header {
            namespace: namespace.to_string(),
            arm,
            loop_rate,
            latency,
            link,
            stale,
            faults,
        }
    }

    fn wire(&self, i: usize) -> WireRow {
        let temp = self
            .sensor
            .filter(|s| s.valid & temp_valid_bit(i) != 0)
            .map(|s| s.temperature_c[i]);
        let temp_c = match (self.sensor, temp) {
            (None, _) => "-".to_string(),
            (Some(_), None) => "invalid".to_string(),
            (Some(_), Some(t)) => fixed(t, 2),
        };
        let temp_ratio = temp
            .filter(|t| t.is_finite() && self.t_max_c > 0.0)
            .map_or(0.0, |t| (f64::from(t) / self.t_max_c).clamp(0.0, 1.0));
        let (u_max, requested, duty, limited, fault) = match &self.safe {
            Some(c) => (
                fixed(c.u_max[i], 3),
                fixed(c.requested[i], 3),
                fixed(c.duty[i], 3),
                c.limited & limited_bit(i) != 0,
                c.faults & fault_wire_bit(i) != 0,
            ),
            None => ("-".into(), "-".into(), "-".into(), false, false),
        };
        let (trust, residual_c) = match &self.supervisor {
            Some(v) => {
                let trust = if v.distrusted & (1 << i) != 0 {
                    "DISTRUSTED"
                } else if v.suspect & (1 << i) != 0 {
                    "suspect"
                } else {
                    ""
                };
                let r = v.residual_c[i];
                (
                    trust,
                    if r.is_finite() {
                        format!("{r:+.2}")
                    } else {
                        "-".into()
                    },
                )
            }
            None => ("", "-".to_string()),
        };
        WireRow {
            name: SMA_NAMES[i],
            temp_c,
            temp_ratio,
            u_max,
            requested,
            duty,
            limited,
            fault,
            trust,
            residual_c,
        }
    }

    fn limb(&self, j: usize) -> LimbRow {
        let angle = self
            .sensor
            .filter(|s| s.valid & angle_valid_bit(j) != 0)
            .map(|s| s.angle_deg[j]);
        let target = self.setpoint.map(|s| s.angle_deg[j]);
        let error = match (angle, target) {
            (Some(a), Some(t)) => fixed(a - t, 2),
            _ => "-".to_string(),
        };
        LimbRow {
            name: LIMB_NAMES[j],
            angle_deg: angle.map_or("-".into(), |a| fixed(a, 2)),
            setpoint_deg: target.map_or("-".into(), |t| fixed(t, 2)),
            error_deg: error,
        }
    }

    fn services(&self) -> Result<Vec<ServiceLine>, String> {
        match &self.launcher {
            None => Err("waiting for the launcher's state file".to_string()),
            Some(Err(e)) => Err(e.clone()),
            Some(Ok(s)) => Ok(s
                .services
                .iter()
                .map(|r| ServiceLine {
                    name: r.name.clone(),
                    state: r.state.clone(),
                    pid: r.pid.map_or("-".into(), |p| p.to_string()),
                    restarts: r.restarts,
                    uptime: format!("{:.1}s", r.uptime_s),
                    last_exit: r.last_exit.clone().unwrap_or_else(|| "-".into()),
                })
                .collect()),
        }
    }

    /// The view of everything seen so far, at `now_ns` (our clock).
    pub fn view(&self, namespace: &str, now_ns: u64) -> View {
        View {
            header: self.header(namespace, now_ns),
            t_max: format!("{:.2}", self.t_max_c),
            wires: (0..SMA_COUNT).map(|i| self.wire(i)).collect(),
            limbs: (0..LIMB_COUNT).map(|j| self.limb(j)).collect(),
            services: self.services(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::up::state_file::ServiceRow;
    use horton_msgs::{FAULT_ESTOP, VALID_ALL_ANGLES, VALID_ALL_TEMPS};

    const S: u64 = 1_000_000_000;

    fn sensor(temp: f32) -> SensorSample {
        SensorSample {
            temperature_c: [temp; SMA_COUNT],
            angle_deg: [10.0; LIMB_COUNT],
            valid: VALID_ALL_TEMPS | VALID_ALL_ANGLES,
            ..SensorSample::invalid()
        }
    }

    fn safe(faults: u32) -> SafeCommand {
        SafeCommand {
            seq: 0,
            stamp_ns: 0,
            sensor_seq: 0,
            duty: [0.0; SMA_COUNT],
            u_max: [0.0; SMA_COUNT],
            requested: [0.0; SMA_COUNT],
            limited: 0,
            faults,
        }
    }

    #[test]
    fn nothing_seen_says_so_rather_than_showing_zeros() {
        let v = Watch::new(90.0).view("ns", 5 * S);
        assert_eq!(v.header.arm, ArmWord::Unknown);
        assert_eq!(v.header.loop_rate, "loop - (no sensor samples)");
        assert_eq!(v.header.stale.as_deref(), Some("no sensor sample yet"));
        assert!(v.wires.iter().all(|w| w.temp_c == "-" && w.duty == "-"));
        assert!(v.services.is_err());
    }

    #[test]
    fn a_wire_row_shows_temperature_bound_request_duty_flags_and_residual() {
        let mut w = Watch::new(90.0);
        let mut s = sensor(45.0);
        s.temperature_c[4] = 88.456;
        s.valid &= !temp_valid_bit(7);
        w.on_sensor(s, S);
        let mut c = safe(0);
        c.u_max[4] = 0.1234;
        c.requested[4] = 1.0;
        c.duty[4] = 0.1234;
        c.requested[5] = f32::NAN;
        c.limited = limited_bit(4);
        c.faults = fault_wire_bit(7) | horton_msgs::FAULT_TEMP_NAN;
        w.on_safe_cmd(c);
        let mut st = SupervisorState::empty();
        st.residual_c[4] = -0.4149;
        st.suspect = 1 << 4;
        st.distrusted = 1 << 7;
        w.on_supervisor_state(st);
        let v = w.view("ns", S);
        let l3p = &v.wires[4];
        assert_eq!(l3p.name, "L3+");
        assert_eq!(l3p.temp_c, "88.46");
        assert!((l3p.temp_ratio - 88.456 / 90.0).abs() < 1e-6);
        assert_eq!(
            (
                l3p.u_max.as_str(),
                l3p.requested.as_str(),
                l3p.duty.as_str()
            ),
            ("0.123", "1.000", "0.123")
        );
        assert!(l3p.limited && !l3p.fault);
        assert_eq!(l3p.trust, "suspect");
        assert_eq!(l3p.residual_c, "-0.41");
        assert_eq!(v.wires[5].requested, "-", "NaN request: nothing fresh");
        let s1m = &v.wires[7];
        assert_eq!(s1m.name, "S1-");
        assert_eq!(s1m.temp_c, "invalid");
        assert!(s1m.fault && !s1m.limited);
        assert_eq!(s1m.trust, "DISTRUSTED");
        assert_eq!(s1m.residual_c, "-", "NaN residual");
        assert_eq!(v.header.faults, "temp_nan");
        assert_eq!(v.t_max, "90.00");
    }

    #[test]
    fn the_loop_rate_counts_the_last_second_and_old_data_is_stale() {
        let mut w = Watch::new(90.0);
        for k in 0..250 {
            w.on_sensor(sensor(40.0), S + k * 10_000_000); // 100 Hz for 2.5 s
        }
        let now = S + 249 * 10_000_000;
        let v = w.view("ns", now);
        assert_eq!(v.header.loop_rate, "loop 101.0 Hz"); // both ends of the window
        assert_eq!(v.header.stale, None);
        let v = w.view("ns", now + 2 * S);
        assert_eq!(v.header.loop_rate, "loop 0.0 Hz");
        assert_eq!(
            v.header.stale.as_deref(),
            Some("last sensor sample 2.0 s ago")
        );
    }

    #[test]
    fn arm_state_estop_wins_over_armed() {
        let mut w = Watch::new(90.0);
        w.on_arm_state(ArmState {
            armed: 1,
            ..ArmState::default()
        });
        assert_eq!(w.view("ns", 0).header.arm, ArmWord::Armed);
        w.on_arm_state(ArmState {
            armed: 1,
            estop: 1,
            ..ArmState::default()
        });
        assert_eq!(w.view("ns", 0).header.arm.text(), "E-STOP");
        w.on_arm_state(ArmState::default());
        assert_eq!(w.view("ns", 0).header.arm, ArmWord::Disarmed);
        w.on_safe_cmd(safe(FAULT_ESTOP));
        assert_eq!(w.view("ns", 0).header.faults, "estop");
    }

    #[test]
    fn limbs_show_angle_setpoint_and_error() {
        let mut w = Watch::new(90.0);
        let mut s = sensor(40.0);
        s.angle_deg[2] = -12.345;
        s.valid &= !angle_valid_bit(4);
        w.on_sensor(s, 0);
        let mut sp = Setpoint::default();
        sp.angle_deg[2] = -10.0;
        w.on_setpoint(sp);
        let v = w.view("ns", 0);
        assert_eq!(v.limbs[2].name, "L3");
        assert_eq!(v.limbs[2].angle_deg, "-12.35");
        assert_eq!(v.limbs[2].setpoint_deg, "-10.00");
        assert_eq!(v.limbs[2].error_deg, "-2.35");
        assert_eq!(v.limbs[4].angle_deg, "-");
        assert_eq!(v.limbs[4].error_deg, "-");
    }

    #[test]
    fn services_come_from_the_launchers_state_file() {
        let mut w = Watch::new(90.0);
        w.on_launcher(Ok(LauncherState {
            launcher_pid: 1,
            namespace: "ns".into(),
            log_dir: "/x".into(),
            services: vec![ServiceRow {
                name: "driver".into(),
                pid: Some(42),
                state: "running".into(),
                restarts: 2,
                uptime_s: 3.26,
                last_exit: Some("signal SIGKILL".into()),
                start_time: None,
            }],
        }));
        let lines = w.view("ns", 0).services.unwrap();
        assert_eq!(
            lines[0],
            ServiceLine {
                name: "driver".into(),
                state: "running".into(),
                pid: "42".into(),
                restarts: 2,
                uptime: "3.3s".into(),
                last_exit: "signal SIGKILL".into()
            }
        );
        w.on_launcher(Err("the horton up of namespace ns (pid 1) is gone".into()));
        assert!(w.view("ns", 0).services.unwrap_err().contains("is gone"));
    }
}
