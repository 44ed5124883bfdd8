//! Each kind of bad config gives an error that names the file and the key.

use horton_config::{ConfigError, parse};
use std::path::{Path, PathBuf};

fn repo_file(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

fn default_text() -> String {
    std::fs::read_to_string(repo_file("config/horton.toml")).unwrap()
}

fn broken(edit: impl FnOnce(String) -> String) -> ConfigError {
    let text = edit(default_text());
    parse(&text, Path::new("broken.toml")).expect_err("the broken config must be refused")
}

#[test]
fn shipped_configs_parse() {
    for rel in ["config/horton.toml", "config/hardware.toml"] {
        let c = horton_config::load(&repo_file(rel)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.sma.len(), 10);
        assert_eq!(c.bus.namespace, "horton");
    }
    let sim = horton_config::load(&repo_file("config/horton.toml")).unwrap();
    let hw = horton_config::load(&repo_file("config/hardware.toml")).unwrap();
    assert!(sim.robot.is_sim() && sim.supervisor.start_armed);
    assert!(!hw.robot.is_sim() && !hw.supervisor.start_armed);
    assert_eq!(hw.robot.port, "/dev/ttyACM0");
}

#[test]
fn missing_key_is_named_with_its_wire() {
    let e = broken(|t| t.replacen("a2 = 0.41867919\n", "", 1));
    let msg = e.to_string();
    assert_eq!(e.key(), Some("sma[1].a2"), "{msg}");
    assert!(
        msg.contains("broken.toml") && msg.contains("wire L1-") && msg.contains("missing"),
        "{msg}"
    );
}

#[test]
fn missing_supervisor_key_is_named() {
    let e = broken(|t| t.replacen("gamma = 0.2 ", "", 1));
    assert_eq!(e.key(), Some("supervisor.gamma"), "{e}");
}

#[test]
fn unknown_key_is_named() {
    let e = broken(|t| t.replacen("t_max_c = 90.0", "t_max_c = 90.0\ntmax = 1.0", 1));
    let msg = e.to_string();
    assert!(
        msg.contains("tmax") && msg.contains("unknown field"),
        "{msg}"
    );
    assert_eq!(e.key(), Some("supervisor.tmax"), "{msg}");
}

#[test]
fn wrong_type_is_named() {
    let e = broken(|t| t.replacen("hold_s = 0.02", "hold_s = \"fast\"", 1));
    let msg = e.to_string();
    assert_eq!(e.key(), Some("supervisor.hold_s"), "{msg}");
    assert!(msg.contains("invalid type"), "{msg}");
}

#[test]
fn nan_and_infinity_are_refused_with_the_key() {
    let e = broken(|t| t.replacen("a1 = 0.99667222", "a1 = nan", 1));
    assert_eq!(e.key(), Some("sma[0].a1"), "{e}");
    assert!(
        e.to_string().contains("wire L1+") && e.to_string().contains("finite"),
        "{e}"
    );
    let e = broken(|t| t.replacen("gamma = 0.2", "gamma = inf", 1));
    assert_eq!(e.key(), Some("supervisor.gamma"), "{e}");
    let e = broken(|t| t.replacen("angle_deg = [10.0,", "angle_deg = [-inf,", 1));
    assert_eq!(e.key(), Some("trajectory.waypoint[1].angle_deg[0]"), "{e}");
}

#[test]
fn wrong_number_of_sma_tables_is_refused() {
    let e = broken(|t| {
        let start = t.rfind("[[sma]]").unwrap();
        let end = start + t[start..].find("dt_s = 0.01\n").unwrap() + "dt_s = 0.01\n".len();
        format!("{}{}", &t[..start], &t[end..])
    });
    let msg = e.to_string();
    assert_eq!(e.key(), Some("sma"), "{msg}");
    assert!(
        msg.contains("expected 10") && msg.contains("found 9"),
        "{msg}"
    );
}

#[test]
fn sma_tables_out_of_order_are_refused() {
    let e = broken(|t| t.replacen("name = \"L1-\"", "name = \"L2-\"", 1));
    assert_eq!(e.key(), Some("sma[1].name"), "{e}");
}

#[test]
fn syntax_error_names_file_and_line() {
    let e = parse("[bus\nnamespace = 1", Path::new("x.toml")).unwrap_err();
    let msg = e.to_string();
    assert!(msg.starts_with("x.toml:1:"), "{msg}");
}

#[test]
fn unreadable_file_is_named() {
    let e = horton_config::load(Path::new("/nonexistent/horton.toml")).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/horton.toml"), "{e}");
}

#[test]
fn config_round_trips_through_toml() {
    let c = parse(&default_text(), Path::new("a.toml")).unwrap();
    let again = parse(&c.to_toml(), Path::new("b.toml")).unwrap();
    assert_eq!(c, again);
}

#[test]
fn negative_controller_gains_are_refused_naming_key_and_limb() {
    for (gain, j, limb) in [("k_p", 0, "L1"), ("k_i", 2, "L3"), ("k_a", 4, "S2")] {
        let e = broken(|t| {
            // The j-th [[controller.limb]] table's gain line.
            let start = t.match_indices("[[controller.limb]]").nth(j).unwrap().0;
            let at = start + t[start..].find(&format!("{gain} = ")).unwrap();
            let end = at + t[at..].find('\n').unwrap();
            format!("{}{gain} = -0.5{}", &t[..at], &t[end..])
        });
        let msg = e.to_string();
        let key = format!("controller.limb[{j}].{gain}");
        assert_eq!(e.key(), Some(key.as_str()), "{msg}");
        assert!(
            msg.contains(&format!("limb {limb}")) && msg.contains("-0.5"),
            "{msg}"
        );
    }
}

#[test]
fn a_setpoint_rate_outside_0_001_to_1000_hz_is_refused_with_the_key() {
    for bad in ["0.0", "0.0001", "2000.0", "-50.0"] {
        let e = broken(|t| t.replacen("rate_hz = 50.0", &format!("rate_hz = {bad}"), 1));
        let msg = e.to_string();
        assert_eq!(e.key(), Some("trajectory.rate_hz"), "{msg}");
        assert!(msg.contains("between 0.001 and 1000 Hz"), "{msg}");
    }
    let text = default_text().replacen("rate_hz = 50.0", "rate_hz = 1000.0", 1);
    parse(&text, Path::new("ok.toml")).unwrap();
}

#[test]
fn a_period_shorter_than_a_sensor_frame_on_the_wire_is_refused() {
    let e = broken(|t| t.replacen("period_ms = 10 ", "period_ms = 1 ", 1));
    let msg = e.to_string();
    assert_eq!(e.key(), Some("robot.period_ms"), "{msg}");
    assert!(
        msg.contains("robot.baud = 115200") && msg.contains("4.167 ms") && msg.contains("1 ms"),
        "{msg}"
    );
    // 5 ms is longer than 4.17 ms: accepted.
    let text = default_text().replacen("period_ms = 10 ", "period_ms = 5 ", 1);
    parse(&text, Path::new("ok.toml")).unwrap();
}

#[test]
fn uncertainty_keys_are_validated_and_named() {
    for (edit, key) in [
        ("a2_rel = 0.1", "a2_rel = 1.0"),
        ("tau_rel = 0.1", "tau_rel = -0.1"),
        ("reading_c = 0.6", "reading_c = -1.0"),
        ("sensor_lag_s = 0.1", "sensor_lag_s = -0.5"),
    ] {
        let name = edit.split(' ').next().unwrap();
        let e = broken(|t| t.replacen(edit, key, 1));
        assert_eq!(
            e.key(),
            Some(format!("supervisor.uncertainty.{name}").as_str()),
            "{e}"
        );
    }
    let e = broken(|t| t.replacen("ambient_c = 3.0", "ambient_c = nan", 1));
    assert_eq!(e.key(), Some("supervisor.uncertainty.ambient_c"), "{e}");
    let e = broken(|t| t.replacen("link_latency_s = 0.0", "link_latncy_s = 0.0", 1));
    assert!(e.to_string().contains("link_latncy_s"), "{e}");
}

#[test]
fn the_limits_carry_the_uncertainty_and_both_wire_times() {
    let c = horton_config::load(&repo_file("config/horton.toml")).unwrap();
    let l = c.supervisor_limits();
    assert_eq!(l.uncertainty.a2_rel, 0.1);
    assert_eq!(l.uncertainty.reading_c, 0.6);
    assert!((l.sensor_wire_s - 48.0 * 10.0 / 115_200.0).abs() < 1e-12);
    assert!((l.command_wire_s - 32.0 * 10.0 / 115_200.0).abs() < 1e-12);
    assert!(
        (l.bound_horizon_s() - (0.02 + l.sensor_wire_s + l.command_wire_s + 0.02)).abs() < 1e-12
    );
}
