//! Checks that serde cannot express: finite numbers, table counts and order,
//! positive times. Safety conditions (gamma, the wire models) are not checked
//! here: that is `horton verify`'s job, with its own exit code.

use crate::{Config, ConfigError};
use horton_msgs::{LIMB_COUNT, LIMB_NAMES, SMA_COUNT, SMA_NAMES};
use std::path::Path;

fn key_error(file: &Path, key: impl Into<String>, message: impl Into<String>) -> ConfigError {
    ConfigError::Key {
        file: file.to_path_buf(),
        line: None,
        key: key.into(),
        message: message.into(),
    }
}

/// TOML accepts `nan` and `inf`; no number in this config may be either.
pub fn refuse_non_finite(table: &toml::Table, file: &Path) -> Result<(), ConfigError> {
    fn walk(value: &toml::Value, key: &str, file: &Path) -> Result<(), ConfigError> {
        match value {
            toml::Value::Float(x) if !x.is_finite() => {
                Err(key_error(file, key, format!("{x} is not a finite number")))
            }
            toml::Value::Table(t) => {
                for (k, v) in t {
                    let sub = if key.is_empty() {
                        k.clone()
                    } else {
                        format!("{key}.{k}")
                    };
                    walk(v, &sub, file)?;
                }
                Ok(())
            }
            toml::Value::Array(items) => {
                for (i, v) in items.iter().enumerate() {
                    walk(v, &format!("{key}[{i}]"), file)?;
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }
    for (k, v) in table {
        walk(v, k, file)?;
    }
    Ok(())
}

fn positive(file: &Path, key: &str, x: f64) -> Result<(), ConfigError> {
    if x > 0.0 {
        Ok(())
    } else {
        Err(key_error(file, key, format!("must be > 0, got {x}")))
    }
}

fn non_negative(file: &Path, key: &str, x: f64) -> Result<(), ConfigError> {
    if x >= 0.0 {
        Ok(())
    } else {
        Err(key_error(file, key, format!("must be >= 0, got {x}")))
    }
}

fn probability(file: &Path, key: &str, x: f64) -> Result<(), ConfigError> {
    if (0.0..=1.0).contains(&x) {
        Ok(())
    } else {
        Err(key_error(
            file,
            key,
            format!("must be a probability in [0, 1], got {x}"),
        ))
    }
}

pub fn check(c: &Config, file: &Path) -> Result<(), ConfigError> {
    if c.bus.namespace.is_empty() || c.bus.namespace.contains(char::is_whitespace) {
        return Err(key_error(
            file,
            "bus.namespace",
            "must be a non-empty name without spaces",
        ));
    }

    if c.robot.period_ms == 0 {
        return Err(key_error(file, "robot.period_ms", "must be > 0"));
    }
    if c.robot.baud == 0 {
        return Err(key_error(file, "robot.baud", "must be > 0"));
    }

    let s = &c.supervisor;
    positive(file, "supervisor.hold_s", s.hold_s)?;
    positive(file, "supervisor.sensor_age_max_s", s.sensor_age_max_s)?;
    positive(file, "supervisor.pose_cmd_wait_s", s.pose_cmd_wait_s)?;
    non_negative(file, "supervisor.margin_c", s.margin_c)?;
    positive(file, "supervisor.frozen_window_s", s.frozen_window_s)?;
    positive(file, "supervisor.frozen_threshold_c", s.frozen_threshold_c)?;
    if s.temp_min_c >= s.temp_max_c {
        return Err(key_error(
            file,
            "supervisor.temp_max_c",
            "must be above supervisor.temp_min_c",
        ));
    }

    if c.sma.len() != SMA_COUNT {
        return Err(key_error(
            file,
            "sma",
            format!(
                "expected {SMA_COUNT} [[sma]] tables (one per wire, {}), found {}",
                SMA_NAMES.join(" "),
                c.sma.len()
            ),
        ));
    }
    for (i, sma) in c.sma.iter().enumerate() {
        if sma.name != SMA_NAMES[i] {
            return Err(key_error(
                file,
                format!("sma[{i}].name"),
                format!(
                    "expected \"{}\" (tables go in wire order), found \"{}\"",
                    SMA_NAMES[i], sma.name
                ),
            ));
        }
        positive(file, &format!("sma[{i}].dt_s"), sma.dt_s)?;
    }

    if c.controller.limb.len() != LIMB_COUNT {
        return Err(key_error(
            file,
            "controller.limb",
            format!(
                "expected {LIMB_COUNT} [[controller.limb]] tables ({}), found {}",
                LIMB_NAMES.join(" "),
                c.controller.limb.len()
            ),
        ));
    }
    for (j, limb) in c.controller.limb.iter().enumerate() {
        if limb.name != LIMB_NAMES[j] {
            return Err(key_error(
                file,
                format!("controller.limb[{j}].name"),
                format!(
                    "expected \"{}\" (tables go in limb order), found \"{}\"",
                    LIMB_NAMES[j], limb.name
                ),
            ));
        }
    }

    let t = &c.trajectory;
    positive(file, "trajectory.rate_hz", t.rate_hz)?;
    if t.waypoint.is_empty() {
        return Err(key_error(
            file,
            "trajectory.waypoint",
            "needs at least one waypoint",
        ));
    }
    for (k, w) in t.waypoint.iter().enumerate() {
        if w.angle_deg.len() != LIMB_COUNT {
            return Err(key_error(
                file,
                format!("trajectory.waypoint[{k}].angle_deg"),
                format!(
                    "expected {LIMB_COUNT} angles (limb order), found {}",
                    w.angle_deg.len()
                ),
            ));
        }
        if k == 0 && w.time_s != 0.0 {
            return Err(key_error(
                file,
                "trajectory.waypoint[0].time_s",
                "the first waypoint must be at 0",
            ));
        }
        if k > 0 && w.time_s <= t.waypoint[k - 1].time_s {
            return Err(key_error(
                file,
                format!("trajectory.waypoint[{k}].time_s"),
                "times must increase strictly",
            ));
        }
    }

    let d = &c.driver;
    positive(file, "driver.keepalive_s", d.keepalive_s)?;
    positive(file, "driver.hello_timeout_s", d.hello_timeout_s)?;
    positive(file, "driver.reconnect_backoff_s", d.reconnect_backoff_s)?;
    // Below 5 % so that a mapped interval keeps its sign; NaN fails both.
    if !(d.clock_drift_max_ppm >= 0.0 && d.clock_drift_max_ppm <= 50_000.0) {
        return Err(key_error(
            file,
            "driver.clock_drift_max_ppm",
            format!("must be in [0, 50000], got {}", d.clock_drift_max_ppm),
        ));
    }
    positive(file, "driver.clock_jump_max_s", d.clock_jump_max_s)?;
    if c.logger.buffer_samples == 0 {
        return Err(key_error(file, "logger.buffer_samples", "must be > 0"));
    }

    let sim = &c.sim;
    positive(file, "sim.step_s", sim.step_s)?;
    if !sim.a2_mismatch.is_empty() && sim.a2_mismatch.len() != SMA_COUNT {
        return Err(key_error(
            file,
            "sim.a2_mismatch",
            format!(
                "expected {SMA_COUNT} values (wire order) or none, found {}",
                sim.a2_mismatch.len()
            ),
        ));
    }
    non_negative(file, "sim.temp_noise_c", sim.temp_noise_c)?;
    non_negative(file, "sim.angle_noise_deg", sim.angle_noise_deg)?;
    for (k, p) in sim.push.iter().enumerate() {
        if Config::limb_index(&p.limb).is_none() {
            return Err(key_error(
                file,
                format!("sim.push[{k}].limb"),
                format!(
                    "unknown limb \"{}\" (one of {})",
                    p.limb,
                    LIMB_NAMES.join(" ")
                ),
            ));
        }
        if p.end_s <= p.start_s {
            return Err(key_error(
                file,
                format!("sim.push[{k}].end_s"),
                "must be after start_s",
            ));
        }
    }
    probability(file, "sim.faults.bit_flip_rate", sim.faults.bit_flip_rate)?;
    probability(file, "sim.faults.garbage_rate", sim.faults.garbage_rate)?;
    non_negative(
        file,
        "sim.faults.command_delay_max_s",
        sim.faults.command_delay_max_s,
    )?;
    for (k, f) in sim.faults.sensor.iter().enumerate() {
        if Config::wire_index(&f.wire).is_none() {
            return Err(key_error(
                file,
                format!("sim.faults.sensor[{k}].wire"),
                format!(
                    "unknown wire \"{}\" (one of {})",
                    f.wire,
                    SMA_NAMES.join(" ")
                ),
            ));
        }
        if f.end_s <= f.start_s {
            return Err(key_error(
                file,
                format!("sim.faults.sensor[{k}].end_s"),
                "must be after start_s",
            ));
        }
    }

    for (name, p) in c.services.iter() {
        positive(file, &format!("services.{name}.backoff_s"), p.backoff_s)?;
        positive(
            file,
            &format!("services.{name}.backoff_max_s"),
            p.backoff_max_s,
        )?;
        positive(file, &format!("services.{name}.window_s"), p.window_s)?;
    }
    Ok(())
}
