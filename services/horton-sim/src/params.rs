//! The config's view of the robot: the true plant's parameters and the
//! simulator's settings (timing, noise, faults).

use horton_config::Config;
use horton_msgs::{SMA_COUNT, SMA_NAMES};
use horton_plant::{PlantParams, Push, SensorNoise, WireThermal};
use horton_protocol::Hello;

use crate::faults::{self, SensorFault};

/// The true plant: the supervisor's thermal models from `[[sma]]`, each
/// wire's `a2` scaled by `1 + sim.a2_mismatch[i]`, the scripted pushes, the
/// config's step; limbs and activation are the default simulated Horton's.
pub fn plant_params(config: &Config) -> PlantParams {
    let mut p = PlantParams::horton_default();
    for (i, w) in p.wires.iter_mut().enumerate() {
        let s = &config.sma[i];
        w.thermal = WireThermal::from_parts(s.a1, s.a2, s.a3, s.dt_s);
        w.a2_mismatch = config.sim.a2_mismatch.get(i).copied().unwrap_or(0.0);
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
    pub noise: SensorNoise,
    pub bit_flip_rate: f64,
    pub garbage_rate: f64,
    pub command_delay_max_ns: u64,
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
            hello: Hello::new(hold_ms as u16, period_ms),
            run_start_ns,
            boot_ns,
            noise: SensorNoise {
                temp_std_c: config.sim.temp_noise_c,
                tip_angle_std_deg: config.sim.angle_noise_deg,
                seed: config.sim.seed,
            },
            bit_flip_rate: f.bit_flip_rate,
            garbage_rate: f.garbage_rate,
            command_delay_max_ns: (f.command_delay_max_s * 1e9).round() as u64,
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

/// A one-line summary of the true plant's wires, for the start-up message.
pub fn describe_mismatch(params: &PlantParams) -> Option<String> {
    let parts: Vec<String> = (0..SMA_COUNT)
        .filter(|&i| params.wires[i].a2_mismatch != 0.0)
        .map(|i| format!("{} {:+}", SMA_NAMES[i], params.wires[i].a2_mismatch))
        .collect();
    (!parts.is_empty()).then(|| format!("a2 mismatch of the true plant: {}", parts.join(", ")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn default_config() -> Config {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/horton.toml");
        horton_config::load(&path).expect("the default config loads")
    }

    #[test]
    fn plant_uses_the_configs_models_pushes_and_mismatch() {
        let mut c = default_config();
        c.sim.a2_mismatch = (0..SMA_COUNT).map(|i| i as f64 * 0.01).collect();
        let p = plant_params(&c);
        p.validate().unwrap();
        for i in 0..SMA_COUNT {
            let s = &c.sma[i];
            let t = p.wires[i].true_thermal();
            assert_eq!((t.a1, t.a3, t.dt_s), (s.a1, s.a3, s.dt_s));
            assert!((t.a2 - s.a2 * (1.0 + i as f64 * 0.01)).abs() < 1e-12);
        }
        assert_eq!(p.step_s, c.sim.step_s);
        assert_eq!(p.pushes.len(), c.sim.push.len());
        assert_eq!(p.pushes[0].limb, 2, "L3");
        assert!(describe_mismatch(&p).unwrap().contains("L1- +0.01"));
        assert!(describe_mismatch(&plant_params(&default_config())).is_none());
    }

    #[test]
    fn settings_from_the_default_config() {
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
