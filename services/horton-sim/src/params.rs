//! The config's view of the robot: the true plant's parameters and the
//! simulator's settings (timing, noise, faults).

use horton_config::Config;
use horton_msgs::{SMA_COUNT, SMA_NAMES};
use horton_plant::{PlantParams, Push, SensorModel, Thermocouple, WireThermal};
use horton_protocol::Hello;

use crate::faults::{self, SensorFault};
use crate::serial::LinkTiming;

/// The true plant: the supervisor's thermal models from `[[sma]]`, each
/// wire off its model by `sim.a2_mismatch`, `sim.tau_mismatch` and
/// `sim.ambient_offset_c` (see `horton_plant::WireParams`), its thermocouple
/// bead lagging by `sim.temp_lag_s`; the scripted pushes, the config's step;
/// limbs and activation are the default simulated Horton's.
pub fn plant_params(config: &Config) -> PlantParams {
    let mut p = PlantParams::horton_default();
    let sim = &config.sim;
    for (i, w) in p.wires.iter_mut().enumerate() {
        let s = &config.sma[i];
        w.thermal = WireThermal::from_parts(s.a1, s.a2, s.a3, s.dt_s);
        w.a2_mismatch = sim.a2_mismatch.get(i);
        w.tau_mismatch = sim.tau_mismatch.get(i);
        w.ambient_offset_c = sim.ambient_offset_c.get(i);
        w.sensor_lag_s = sim.temp_lag_s.get(i);
    }
    p.step_s = config.sim.step_s;
    p.pushes = config
        .sim
        .push
        .iter()
        .filter_map(|c| {
            Some(Push {
                start_s: c.start_s,
                end_s: c.end_s,
                limb: Config::limb_index(&c.limb)?,
                size_deg: c.size_deg,
            })
        })
        .collect();
    p
}

/// Everything but the plant that the robot runs with.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotSettings {
    /// The plant step: one truth row each.
    pub step_ns: u64,
    /// One sensor frame each.
    pub period_ns: u64,
    /// What the robot says in its hello (its hold and period).
    pub hello: Hello,
    /// The run's timeline origin (CLOCK_MONOTONIC ns): pushes and scripted
    /// faults are in run time, which a restarted simulator keeps.
    pub run_start_ns: u64,
    /// The robot's `micros()` origin: its boot.
    pub boot_ns: u64,
    /// Thermocouple noise and quantisation, bend-sensor noise.
    pub sensors: SensorModel,
    /// The robot's UART and USB adapter, each direction.
    pub link: LinkTiming,
    pub bit_flip_rate: f64,
    pub garbage_rate: f64,
    pub command_delay_max_ns: u64,
    /// `[[sim.faults.hold_back]]`: windows (run time, ns) in which frames to
    /// the host are held back, then delivered at the window's end.
    pub hold_back_ns: Vec<(u64, u64)>,
    pub seed: u64,
    pub sensor_faults: Vec<SensorFault>,
    pub out_of_range_c: f64,
}

impl RobotSettings {
    /// `Err` names the config key the simulator cannot run with.
    pub fn from_config(config: &Config, run_start_ns: u64, boot_ns: u64) -> Result<Self, String> {
        let hold_ms = (config.supervisor.hold_s * 1000.0).round();
        if !(1.0..=f64::from(u16::MAX)).contains(&hold_ms) {
            return Err(format!(
                "supervisor.hold_s = {} s: the hello carries it as 1..=65535 whole ms",
                config.supervisor.hold_s
            ));
        }
        let period_ms = u16::try_from(config.robot.period_ms).map_err(|_| {
            format!(
                "robot.period_ms = {}: the hello carries at most 65535",
                config.robot.period_ms
            )
        })?;
        let step_ns = (config.sim.step_s * 1e9).round() as u64;
        if step_ns == 0 {
            return Err(format!(
                "sim.step_s = {} s is below 1 ns",
                config.sim.step_s
            ));
        }
        let f = &config.sim.faults;
        Ok(Self {
            step_ns,
            period_ns: u64::from(period_ms) * 1_000_000,
            hello: Hello {
                protocol_version: config.robot.protocol_version,
                ..Hello::new(hold_ms as u16, period_ms)
            },
            run_start_ns,
            boot_ns,
            sensors: SensorModel {
                thermocouples: std::array::from_fn(|i| Thermocouple {
                    noise_std_c: config.sim.temp_noise_c.get(i),
                    quant_c: config.sim.temp_quant_c.get(i),
                }),
                tip_angle_std_deg: config.sim.angle_noise_deg,
                seed: config.sim.seed,
            },
            link: LinkTiming {
                baud: config.sim.serial_timing.then_some(config.robot.baud),
                latency_max_ns: (config.sim.usb_latency_max_s * 1e9).round() as u64,
            },
            bit_flip_rate: f.bit_flip_rate,
            garbage_rate: f.garbage_rate,
            command_delay_max_ns: (f.command_delay_max_s * 1e9).round() as u64,
            hold_back_ns: f
                .hold_back
                .iter()
                .map(|w| {
                    (
                        (w.start_s * 1e9).round() as u64,
                        (w.end_s * 1e9).round() as u64,
                    )
                })
                .collect(),
            seed: config.sim.seed,
            sensor_faults: faults::sensor_faults(config),
            out_of_range_c: faults::out_of_range_value_c(
                config.supervisor.temp_min_c,
                config.supervisor.temp_max_c,
            ),
        })
    }

    pub fn hold_ns(&self) -> u64 {
        u64::from(self.hello.hold_ms) * 1_000_000
    }
}

/// One line per way the true plant is off its model, for the start-up
/// message; empty when it is the model exactly.
pub fn describe_mismatch(params: &PlantParams) -> Vec<String> {
    let w = &params.wires;
    let line = |what: &str, value: &dyn Fn(usize) -> f64, unit: &str| {
        let parts: Vec<String> = (0..SMA_COUNT)
            .filter(|&i| value(i) != 0.0)
            .map(|i| format!("{} {:+}{unit}", SMA_NAMES[i], value(i)))
            .collect();
        (!parts.is_empty()).then(|| format!("{what}: {}", parts.join(", ")))
    };
    [
        line("a2 mismatch of the true plant", &|i| w[i].a2_mismatch, ""),
        line("tau mismatch of the true plant", &|i| w[i].tau_mismatch, ""),
        line(
            "true ambient minus the model's",
            &|i| w[i].ambient_offset_c,
            " C",
        ),
        line("thermocouple lag", &|i| w[i].sensor_lag_s, " s"),
    ]
    .into_iter()
    .flatten()
    .collect()
}

/// `name v` for a value every wire shares, else every wire's.
fn per_wire_text(values: [f64; SMA_COUNT], unit: &str) -> String {
    if values.iter().all(|&v| v == values[0]) {
        format!("{}{unit}", values[0])
    } else {
        let parts: Vec<String> = (0..SMA_COUNT)
            .map(|i| format!("{} {}{unit}", SMA_NAMES[i], values[i]))
            .collect();
        format!("[{}]", parts.join(", "))
    }
}

/// The sensors' imperfections, for the start-up message.
pub fn describe_sensors(m: &SensorModel) -> String {
    let tc = &m.thermocouples;
    format!(
        "thermocouples: noise sd {} (truncated at 3 sd), readings truncated down to steps of {} \
         (0: none); tip angles noise sd {} deg; seed {}",
        per_wire_text(tc.map(|t| t.noise_std_c), " C"),
        per_wire_text(tc.map(|t| t.quant_c), " C"),
        m.tip_angle_std_deg,
        m.seed
    )
}

/// The link's timing, for the start-up message.
pub fn describe_link(l: &LinkTiming) -> String {
    use horton_protocol::{COMMAND_FRAME_MAX_WIRE_BYTES, SENSOR_FRAME_MAX_WIRE_BYTES};
    let timing = match l.baud {
        Some(baud) => format!(
            "serial timing: 10 bits per byte at {baud} baud both ways (sensor frame {:.3} ms, \
             command {:.3} ms on the wire)",
            l.wire_ns(SENSOR_FRAME_MAX_WIRE_BYTES) as f64 * 1e-6,
            l.wire_ns(COMMAND_FRAME_MAX_WIRE_BYTES) as f64 * 1e-6
        ),
        None => "serial timing off: bytes take no time on the wire".to_string(),
    };
    format!(
        "{timing}; USB latency up to {:.3} ms per frame, order kept",
        l.latency_max_ns as f64 * 1e-6
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    use horton_config::PerWire;

    fn default_config() -> Config {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/horton.toml");
        horton_config::load(&path).expect("the default config loads")
    }

    /// The default config with an exact plant and perfect sensors.
    fn ideal_config() -> Config {
        let mut c = default_config();
        c.sim.make_ideal();
        c
    }

    #[test]
    fn plant_uses_the_configs_models_pushes_and_mismatch() {
        let mut c = ideal_config();
        c.sim.a2_mismatch = PerWire::Each((0..SMA_COUNT).map(|i| i as f64 * 0.01).collect());
        let p = plant_params(&c);
        p.validate().unwrap();
        for i in 0..SMA_COUNT {
            let s = &c.sma[i];
            let t = p.wires[i].true_thermal();
            assert!((t.a1 - s.a1).abs() < 1e-15 && (t.a3 - s.a3).abs() < 1e-12);
            assert_eq!(t.dt_s, s.dt_s);
            assert!((t.a2 - s.a2 * (1.0 + i as f64 * 0.01)).abs() < 1e-12);
        }
        assert_eq!(p.step_s, c.sim.step_s);
        assert_eq!(p.pushes.len(), c.sim.push.len());
        assert_eq!(p.pushes[0].limb, 2, "L3");
        assert!(describe_mismatch(&p)[0].contains("L1- +0.01"));
        assert!(describe_mismatch(&plant_params(&ideal_config())).is_empty());
    }

    #[test]
    fn the_default_profile_reaches_the_plant_and_the_sensors() {
        let c = default_config();
        let p = plant_params(&c);
        let s = RobotSettings::from_config(&c, 0, 0).unwrap();
        for i in 0..SMA_COUNT {
            let w = &p.wires[i];
            assert_eq!(w.a2_mismatch, c.sim.a2_mismatch.get(i));
            assert_eq!(w.tau_mismatch, c.sim.tau_mismatch.get(i));
            assert_eq!(w.ambient_offset_c, c.sim.ambient_offset_c.get(i));
            assert_eq!(w.sensor_lag_s, 0.1);
            let n = w.thermal;
            let t = w.true_thermal();
            assert!((t.tau_s() - n.tau_s() * (1.0 + w.tau_mismatch)).abs() < 1e-9);
            assert!((t.ambient_c() - n.ambient_c() - w.ambient_offset_c).abs() < 1e-9);
            assert_eq!(s.sensors.thermocouples[i].noise_std_c, 0.1);
            assert_eq!(s.sensors.thermocouples[i].quant_c, 0.25);
        }
        // The realistic profile: within +-10 %, +-3 C, both signs,
        // and the worst corner (a2 +10 %, tau -10 %) on some wire.
        for k in [&c.sim.a2_mismatch, &c.sim.tau_mismatch] {
            assert!(k.max_abs() <= 0.1 + 1e-12);
            assert!(k.values().iter().any(|&x| x > 0.0) && k.values().iter().any(|&x| x < 0.0));
        }
        assert!(c.sim.ambient_offset_c.max_abs() <= 3.0);
        assert!(c.sim.ambient_offset_c.values().contains(&3.0));
        assert!(
            (0..SMA_COUNT)
                .any(|i| c.sim.a2_mismatch.get(i) == 0.1 && c.sim.tau_mismatch.get(i) == -0.1)
        );
        assert_eq!(s.link.baud, Some(115_200), "serial timing on");
        assert_eq!(s.link.latency_max_ns, 0);
        assert_eq!(describe_mismatch(&p).len(), 4);
        let line = describe_sensors(&s.sensors);
        assert!(
            line.contains("noise sd 0.1 C") && line.contains("steps of 0.25 C"),
            "{line}"
        );
        let line = describe_link(&s.link);
        assert!(
            line.contains("115200 baud") && line.contains("sensor frame 4.167 ms"),
            "{line}"
        );
        assert!(line.contains("command 2.778 ms"), "{line}");
    }

    #[test]
    fn settings_from_the_default_config() {
        let mut c = default_config();
        c.sim.usb_latency_max_s = 0.0025;
        c.sim.serial_timing = false;
        assert_eq!(
            RobotSettings::from_config(&c, 0, 0).unwrap().link,
            LinkTiming {
                baud: None,
                latency_max_ns: 2_500_000
            }
        );
        let c = default_config();
        let s = RobotSettings::from_config(&c, 5, 7).unwrap();
        assert_eq!(s.step_ns, 1_000_000);
        assert_eq!(s.period_ns, 10_000_000);
        assert_eq!(s.hello, Hello::new(20, 10));
        assert_eq!(s.hold_ns(), 20_000_000);
        assert_eq!((s.run_start_ns, s.boot_ns, s.seed), (5, 7, 1));
        assert_eq!(s.out_of_range_c, -100.0);
        let mut c = c;
        c.supervisor.hold_s = 100.0;
        assert!(
            RobotSettings::from_config(&c, 0, 0)
                .unwrap_err()
                .contains("hold_s")
        );
    }
}
