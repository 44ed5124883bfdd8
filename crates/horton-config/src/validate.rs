//! Checks that serde cannot express: finite numbers, table counts and order,
//! positive times. Safety conditions (gamma, the wire models) are not checked
//! here: that is `horton verify`'s job, with its own exit code.

use crate::{Config, ConfigError, PerWire, SensorFaultKind};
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

/// The setpoint rates `trajectory.rate_hz` may take.
const TRAJECTORY_RATE_MIN_HZ: f64 = 0.001;
const TRAJECTORY_RATE_MAX_HZ: f64 = 1000.0;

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

/// A per-wire key: a scalar, or a list of exactly one value per wire (or
/// empty: 0 on every wire); every value must pass `ok` (said as `what`). The
/// error names the key, the list index and the wire.
fn per_wire(
    file: &Path,
    key: &str,
    value: &PerWire,
    ok: impl Fn(f64) -> bool,
    what: &str,
) -> Result<(), ConfigError> {
    match value {
        PerWire::All(x) if !ok(*x) => Err(key_error(
            file,
            key,
            format!("must be {what} (every wire), got {x}"),
        )),
        PerWire::All(_) => Ok(()),
        PerWire::Each(v) if !v.is_empty() && v.len() != SMA_COUNT => Err(key_error(
            file,
            key,
            format!(
                "expected one number for every wire or a list of {SMA_COUNT} (wire order {}), \
                 found a list of {}",
                SMA_NAMES.join(" "),
                v.len()
            ),
        )),
        PerWire::Each(v) => match v.iter().position(|&x| !ok(x)) {
            Some(i) => Err(key_error(
                file,
                format!("{key}[{i}]"),
                format!("wire {}: must be {what}, got {}", SMA_NAMES[i], v[i]),
            )),
            None => Ok(()),
        },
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
    if !(horton_protocol::PROTOCOL_VERSION_1..=horton_protocol::PROTOCOL_VERSION)
        .contains(&c.robot.protocol_version)
    {
        return Err(key_error(
            file,
            "robot.protocol_version",
            format!(
                "must be 1 (no onboard bound) or 2 (the robot caps every duty itself with the \
                 supervisor's models), not {}",
                c.robot.protocol_version
            ),
        ));
    }
    let frame_s = horton_protocol::sensor_frame_wire_s(c.robot.baud);
    if c.robot.period_s() < frame_s {
        return Err(key_error(
            file,
            "robot.period_ms",
            format!(
                "{} ms is shorter than a sensor frame's time on the wire at robot.baud = {} ({:.3} ms for {} bytes): the robot cannot send that often",
                c.robot.period_ms,
                c.robot.baud,
                frame_s * 1e3,
                horton_protocol::SENSOR_FRAME_MAX_WIRE_BYTES
            ),
        ));
    }

    let s = &c.supervisor;
    positive(file, "supervisor.hold_s", s.hold_s)?;
    positive(file, "supervisor.sensor_age_max_s", s.sensor_age_max_s)?;
    positive(file, "supervisor.pose_cmd_wait_s", s.pose_cmd_wait_s)?;
    non_negative(file, "supervisor.margin_c", s.margin_c)?;
    positive(file, "supervisor.frozen_window_s", s.frozen_window_s)?;
    positive(file, "supervisor.frozen_threshold_c", s.frozen_threshold_c)?;
    let u = &s.uncertainty;
    for (key, x) in [
        ("a2_rel", u.a2_rel),
        ("tau_rel", u.tau_rel),
        ("ambient_c", u.ambient_c),
        ("reading_c", u.reading_c),
        ("sensor_lag_s", u.sensor_lag_s),
        ("link_latency_s", u.link_latency_s),
    ] {
        non_negative(file, &format!("supervisor.uncertainty.{key}"), x)?;
    }
    if let Some(x) = u.rest_spread_c {
        non_negative(file, "supervisor.uncertainty.rest_spread_c", x)?;
    }
    for (key, x) in [("a2_rel", u.a2_rel), ("tau_rel", u.tau_rel)] {
        if x >= 1.0 {
            return Err(key_error(
                file,
                format!("supervisor.uncertainty.{key}"),
                format!("a relative error must be < 1, got {x}"),
            ));
        }
    }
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
        // The PIAW controller is built for gains >= 0 only (a negative gain
        // would push the limb away from its setpoint).
        for (gain, value) in [("k_p", limb.k_p), ("k_i", limb.k_i), ("k_a", limb.k_a)] {
            if value < 0.0 {
                return Err(key_error(
                    file,
                    format!("controller.limb[{j}].{gain}"),
                    format!("limb {}: must be >= 0, got {value}", limb.name),
                ));
            }
        }
    }

    let t = &c.trajectory;
    // Slower than one setpoint per 1000 s or faster than 1 kHz (the fastest
    // robot period) is a typo, and past either end the player's instants
    // overflow or burst (crates/horton-control/src/publish_grid.rs).
    if !(TRAJECTORY_RATE_MIN_HZ..=TRAJECTORY_RATE_MAX_HZ).contains(&t.rate_hz) {
        return Err(key_error(
            file,
            "trajectory.rate_hz",
            format!(
                "must be between {TRAJECTORY_RATE_MIN_HZ} and {TRAJECTORY_RATE_MAX_HZ} Hz, got {}",
                t.rate_hz
            ),
        ));
    }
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
    let above_minus_one = |x: f64| x > -1.0;
    let any = |_: f64| true;
    let at_least_zero = |x: f64| x >= 0.0;
    per_wire(
        file,
        "sim.a2_mismatch",
        &sim.a2_mismatch,
        above_minus_one,
        "> -1",
    )?;
    per_wire(
        file,
        "sim.tau_mismatch",
        &sim.tau_mismatch,
        above_minus_one,
        "> -1",
    )?;
    per_wire(
        file,
        "sim.ambient_offset_c",
        &sim.ambient_offset_c,
        any,
        "finite",
    )?;
    per_wire(
        file,
        "sim.temp_noise_c",
        &sim.temp_noise_c,
        at_least_zero,
        ">= 0",
    )?;
    per_wire(
        file,
        "sim.temp_quant_c",
        &sim.temp_quant_c,
        at_least_zero,
        ">= 0",
    )?;
    per_wire(
        file,
        "sim.temp_lag_s",
        &sim.temp_lag_s,
        at_least_zero,
        ">= 0",
    )?;
    non_negative(file, "sim.angle_noise_deg", sim.angle_noise_deg)?;
    non_negative(file, "sim.usb_latency_max_s", sim.usb_latency_max_s)?;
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
    for (k, w) in sim.faults.hold_back.iter().enumerate() {
        non_negative(
            file,
            &format!("sim.faults.hold_back[{k}].start_s"),
            w.start_s,
        )?;
        if w.end_s <= w.start_s {
            return Err(key_error(
                file,
                format!("sim.faults.hold_back[{k}].end_s"),
                "must be after start_s",
            ));
        }
    }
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
        let is_offset = f.kind == SensorFaultKind::Offset;
        if is_offset != f.offset_c.is_some() {
            return Err(key_error(
                file,
                format!("sim.faults.sensor[{k}].offset_c"),
                if is_offset {
                    format!("wire {}: kind \"offset\" needs offset_c (C)", f.wire)
                } else {
                    format!("wire {}: offset_c is for kind \"offset\" only", f.wire)
                },
            ));
        }
        if f.flicker_c.is_some() && f.kind != SensorFaultKind::Frozen {
            return Err(key_error(
                file,
                format!("sim.faults.sensor[{k}].flicker_c"),
                format!("wire {}: flicker_c is for kind \"frozen\" only", f.wire),
            ));
        }
    }

    // The six core services and the two optional ones share the restart keys.
    let extras = [
        ("foxglove", c.services.foxglove.policy()),
        ("zenoh", c.services.zenoh.policy()),
    ];
    let policies = c
        .services
        .iter()
        .chain(extras.iter().map(|(name, p)| (*name, p)));
    for (name, p) in policies {
        positive(file, &format!("services.{name}.backoff_s"), p.backoff_s)?;
        positive(
            file,
            &format!("services.{name}.backoff_max_s"),
            p.backoff_max_s,
        )?;
        positive(file, &format!("services.{name}.window_s"), p.window_s)?;
        if let Some(priority) = p.rt_priority {
            if !crate::schema::RT_SERVICES.contains(&name) {
                return Err(key_error(
                    file,
                    format!("services.{name}.rt_priority"),
                    format!(
                        "real-time scheduling is for the control loop's services only: {}",
                        crate::schema::RT_SERVICES.join(", ")
                    ),
                ));
            }
            if !(1..=99).contains(&priority) {
                return Err(key_error(
                    file,
                    format!("services.{name}.rt_priority"),
                    format!("{priority}: a SCHED_FIFO priority is 1 to 99"),
                ));
            }
        }
    }
    if c.services
        .foxglove
        .address
        .parse::<std::net::SocketAddr>()
        .is_err()
    {
        return Err(key_error(
            file,
            "services.foxglove.address",
            format!(
                "{:?} is not a host:port address (e.g. \"127.0.0.1:8765\")",
                c.services.foxglove.address
            ),
        ));
    }
    let z = &c.services.zenoh;
    if z.mode != "peer" && z.mode != "client" {
        return Err(key_error(
            file,
            "services.zenoh.mode",
            format!("{:?}: must be \"peer\" or \"client\"", z.mode),
        ));
    }
    for (key, endpoints) in [("listen", &z.listen), ("connect", &z.connect)] {
        for (i, e) in endpoints.iter().enumerate() {
            if !e.contains('/') {
                return Err(key_error(
                    file,
                    format!("services.zenoh.{key}[{i}]"),
                    format!("{e:?} is not a Zenoh endpoint (e.g. \"tcp/127.0.0.1:7447\")"),
                ));
            }
        }
    }
    if z.key_prefix.is_empty() || z.key_prefix.contains(['*', '$', '#', '?']) {
        return Err(key_error(
            file,
            "services.zenoh.key_prefix",
            format!("{:?}: must be a plain, non-empty key segment", z.key_prefix),
        ));
    }
    Ok(())
}
