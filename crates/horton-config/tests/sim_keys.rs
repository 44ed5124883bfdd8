//! The `[sim]` keys: per-wire values as a scalar or a list, the new
//! thermocouple and link keys, the sensor fault kinds, and errors that name
//! the key and the wire.

use horton_config::{ConfigError, PerWire, SensorFaultKind, parse};
use std::path::Path;

fn default_text() -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/horton.toml");
    std::fs::read_to_string(p).unwrap()
}

/// The default config with its `[sim]` table's per-wire and link keys
/// replaced by `sim_keys` (the table is the file's last but for its pushes).
fn with_sim(sim_keys: &str) -> String {
    let text = default_text();
    let start = text.find("[sim]\n").unwrap();
    let end = text.find("# A hand pressing").unwrap();
    format!("{}[sim]\n{sim_keys}\n{}", &text[..start], &text[end..])
}

fn refused(text: &str) -> ConfigError {
    parse(text, Path::new("sim.toml")).expect_err("the config must be refused")
}

#[test]
fn a_scalar_means_every_wire_and_a_list_is_in_wire_order() {
    let c = parse(
        &with_sim(
            "a2_mismatch = 0.05\ntau_mismatch = [0.1, -0.1, 0, 0, 0, 0, 0, 0, 0, 0.02]\n\
             ambient_offset_c = -2\ntemp_lag_s = 0.2",
        ),
        Path::new("x.toml"),
    )
    .unwrap();
    assert_eq!(c.sim.a2_mismatch, PerWire::All(0.05));
    assert_eq!(c.sim.a2_mismatch.values(), [0.05; 10]);
    assert_eq!(c.sim.tau_mismatch.get(0), 0.1);
    assert_eq!(c.sim.tau_mismatch.get(1), -0.1);
    assert_eq!(c.sim.tau_mismatch.get(9), 0.02);
    assert_eq!(c.sim.tau_mismatch.max_abs(), 0.1);
    assert_eq!(
        c.sim.ambient_offset_c.values(),
        [-2.0; 10],
        "an integer is a number"
    );
    assert_eq!(c.sim.temp_lag_s.get(4), 0.2);
    // Left out: exact plant, perfect sensor, serial timing on.
    assert_eq!(c.sim.temp_noise_c, PerWire::All(0.0));
    assert_eq!(c.sim.temp_quant_c.values(), [0.0; 10]);
    assert!(c.sim.serial_timing);
    assert_eq!(c.sim.usb_latency_max_s, 0.0);
    // An empty list is no mismatch, as `a2_mismatch = []` always was.
    let c = parse(&with_sim("a2_mismatch = []"), Path::new("x.toml")).unwrap();
    assert_eq!(c.sim.a2_mismatch.values(), [0.0; 10]);
    // The config round-trips through its TOML form (the logger's header).
    let c = parse(&default_text(), Path::new("x.toml")).unwrap();
    let again = parse(&c.to_toml(), Path::new("again.toml")).unwrap();
    assert_eq!(again.sim, c.sim);
}

#[test]
fn a_list_of_the_wrong_length_is_refused_naming_the_key() {
    let e = refused(&with_sim("tau_mismatch = [0.1, 0.2, 0.3]"));
    let msg = e.to_string();
    assert_eq!(e.key(), Some("sim.tau_mismatch"), "{msg}");
    assert!(
        msg.contains("list of 10") && msg.contains("found a list of 3"),
        "{msg}"
    );
    assert!(msg.contains("L1+ L1- L2+"), "names the wire order: {msg}");
}

#[test]
fn a_bad_value_is_refused_naming_the_key_and_the_wire() {
    let e = refused(&with_sim("a2_mismatch = [0, 0, 0, 0, 0, 0, 0, -1.0, 0, 0]"));
    let msg = e.to_string();
    assert_eq!(e.key(), Some("sim.a2_mismatch[7]"), "{msg}");
    assert!(
        msg.contains("wire S1-") && msg.contains("> -1") && msg.contains("-1"),
        "{msg}"
    );
    for (keys, key, wire) in [
        (
            "temp_noise_c = [0.1, 0.1, -0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]",
            "sim.temp_noise_c[2]",
            "L2+",
        ),
        (
            "temp_quant_c = [0, 0, 0, 0, 0, 0, 0, 0, 0, -0.25]",
            "sim.temp_quant_c[9]",
            "S2-",
        ),
        (
            "temp_lag_s = [0, -1, 0, 0, 0, 0, 0, 0, 0, 0]",
            "sim.temp_lag_s[1]",
            "L1-",
        ),
        (
            "tau_mismatch = [0, 0, 0, 0, -2, 0, 0, 0, 0, 0]",
            "sim.tau_mismatch[4]",
            "L3+",
        ),
    ] {
        let e = refused(&with_sim(keys));
        assert_eq!(e.key(), Some(key), "{e}");
        assert!(e.to_string().contains(&format!("wire {wire}")), "{e}");
    }
    let e = refused(&with_sim("temp_lag_s = -0.1"));
    assert_eq!(e.key(), Some("sim.temp_lag_s"), "{e}");
    assert!(e.to_string().contains("every wire"), "{e}");
    let e = refused(&with_sim("usb_latency_max_s = -0.001"));
    assert_eq!(e.key(), Some("sim.usb_latency_max_s"), "{e}");
    let e = refused(&with_sim(
        "ambient_offset_c = [1, 2, nan, 0, 0, 0, 0, 0, 0, 0]",
    ));
    assert_eq!(e.key(), Some("sim.ambient_offset_c[2]"), "{e}");
    let e = refused(&with_sim("a2_mismatch = \"ten percent\""));
    assert_eq!(e.key(), Some("sim.a2_mismatch"), "{e}");
    assert!(
        e.to_string().contains("a number (every wire) or a list"),
        "{e}"
    );
    let e = refused(&with_sim("serial_timing = 1"));
    assert_eq!(e.key(), Some("sim.serial_timing"), "{e}");
}

fn with_sensor_fault(table: &str) -> String {
    format!("{}\n[[sim.faults.sensor]]\n{table}\n", default_text())
}

#[test]
fn the_new_sensor_fault_kinds_parse_with_their_parameters() {
    let text = format!(
        "{}\n[[sim.faults.sensor]]\nwire = \"L1+\"\nstart_s = 3.0\nend_s = 9.0\nkind = \"frozen\"\nflicker_c = 0.5\n\
         [[sim.faults.sensor]]\nwire = \"L2-\"\nstart_s = 1.0\nend_s = 2.0\nkind = \"detached\"\n\
         [[sim.faults.sensor]]\nwire = \"S2+\"\nstart_s = 1.0\nend_s = 2.0\nkind = \"offset\"\noffset_c = -1.25\n\
         [[sim.faults.sensor]]\nwire = \"S2-\"\nstart_s = 1.0\nend_s = 2.0\nkind = \"frozen\"\n",
        default_text()
    );
    let c = parse(&text, Path::new("x.toml")).unwrap();
    let f = &c.sim.faults.sensor;
    assert_eq!(
        (f[0].kind, f[0].flicker_c),
        (SensorFaultKind::Frozen, Some(0.5))
    );
    assert_eq!(
        (f[1].kind, f[1].offset_c),
        (SensorFaultKind::Detached, None)
    );
    assert_eq!(
        (f[2].kind, f[2].offset_c),
        (SensorFaultKind::Offset, Some(-1.25))
    );
    assert_eq!((f[3].kind, f[3].flicker_c), (SensorFaultKind::Frozen, None));
}

#[test]
fn a_sensor_fault_parameter_on_the_wrong_kind_or_missing_is_refused() {
    let e = refused(&with_sensor_fault(
        "wire = \"L3+\"\nstart_s = 1.0\nend_s = 2.0\nkind = \"offset\"",
    ));
    assert_eq!(e.key(), Some("sim.faults.sensor[0].offset_c"), "{e}");
    assert!(
        e.to_string().contains("wire L3+") && e.to_string().contains("needs offset_c"),
        "{e}"
    );
    let e = refused(&with_sensor_fault(
        "wire = \"L3+\"\nstart_s = 1.0\nend_s = 2.0\nkind = \"nan\"\noffset_c = 1.0",
    ));
    assert_eq!(e.key(), Some("sim.faults.sensor[0].offset_c"), "{e}");
    let e = refused(&with_sensor_fault(
        "wire = \"S1+\"\nstart_s = 1.0\nend_s = 2.0\nkind = \"detached\"\nflicker_c = 1.0",
    ));
    assert_eq!(e.key(), Some("sim.faults.sensor[0].flicker_c"), "{e}");
    assert!(e.to_string().contains("wire S1+"), "{e}");
    let e = refused(&with_sensor_fault(
        "wire = \"S1+\"\nstart_s = 1.0\nend_s = 2.0\nkind = \"unplugged\"",
    ));
    assert_eq!(e.key(), Some("sim.faults.sensor[0].kind"), "{e}");
}
