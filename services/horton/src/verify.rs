//! `horton verify`: the supervisor's safety conditions, one row per wire.

use horton_config::Config;
use horton_safety::{VerifyReport, WireConservatism};

fn opt_c(x: Option<f64>) -> String {
    x.map(|v| format!("{v:.1}"))
        .unwrap_or_else(|| "n/a".to_string())
}

/// Every failure: the report's, and each wire the declared uncertainty
/// leaves without usable duty (a full request on the nominal plant heats it
/// by less than 1 C).
pub fn failures(report: &VerifyReport, cost: Option<&[WireConservatism]>) -> Vec<String> {
    let mut out = report.failures();
    for w in cost.unwrap_or(&[]) {
        if w.unusable() {
            out.push(format!(
                "wire {} ({}): the declared uncertainty leaves no usable duty (a full request holds the nominal wire at {:.1} C, ambient {:.1} C)",
                w.index, w.name, w.steady_c, w.ambient_c
            ));
        }
    }
    out
}

/// The report as a table; the caller prints it and picks the exit code.
/// `cost` is the closed loop on the nominal plant (None when the config
/// fails verification and no supervisor can be built).
pub fn render(report: &VerifyReport, cost: Option<&[WireConservatism]>) -> String {
    let l = &report.limits;
    let u = &l.uncertainty;
    let mut out = String::new();
    out.push_str(&format!(
        "T_max {:.1} C (bound aims at {:.1} C, margin {:.1} C), gamma {}, horizon h = sensor_age_max_s + sensor_wire_s + command_wire_s + 2 link_latency_s + hold_s = {:.4} s\n",
        l.t_max_c,
        l.t_bound_c(),
        l.margin_c,
        l.gamma,
        l.bound_horizon_s()
    ));
    out.push_str(&format!(
        "  = {:.4} + {:.4} + {:.4} + 2 x {:.4} + {:.4} s; declared uncertainty: a2_rel {}, tau_rel {}, ambient_c {}, reading_c {}, sensor_lag_s {}, link_latency_s {}\n",
        l.sensor_age_max_s,
        l.sensor_wire_s,
        l.command_wire_s,
        u.link_latency_s,
        l.hold_s,
        u.a2_rel,
        u.tau_rel,
        u.ambient_c,
        u.reading_c,
        u.sensor_lag_s,
        u.link_latency_s
    ));
    out.push_str("conditions: 1 a2 > 0 | 2 0 <= a1 < 1 | 4 ambient < T_max | 5 full-duty > T_max (warning)\n\n");
    out.push_str(&format!(
        "{:<5} {:>10} {:>10} {:>10} {:>6} | {:>10} {:>10} {:>10} | {:>4} {:>4} {:>4} {:>4} | {:>9} {:>8} {:>9}\n",
        "wire", "a1", "a2", "a3", "dt_s", "a1(h)", "a2(h)", "a3(h)", "c1", "c2", "c4", "c5", "(1-g)a1", "ambient", "full-duty"
    ));
    for w in &report.wires {
        let f = &w.fit_model;
        let h = &w.model;
        out.push_str(&format!(
            "{:<5} {:>10.7} {:>10.7} {:>10.7} {:>6.3} | {:>10.7} {:>10.7} {:>10.7} | {:>4} {:>4} {:>4} {:>4} | {:>9.6} {:>8} {:>9}\n",
            w.name,
            f.a1,
            f.a2,
            f.a3,
            f.dt_s,
            h.a1,
            h.a2,
            h.a3,
            w.condition1.as_str(),
            w.condition2.as_str(),
            w.condition4.as_str(),
            if w.condition5_warning.is_fail() { "warn" } else { w.condition5_warning.as_str() },
            w.closed_loop_rate,
            opt_c(w.ambient_c),
            opt_c(w.full_duty_c),
        ));
    }
    out.push_str(&format!(
        "\ncondition 3 (0 < gamma < 1): {}\n",
        report.gamma.as_str()
    ));
    let inv = &report.invariance;
    out.push_str(&format!(
        "S_invariance on (1 - gamma) diag(a1) ({}x{}): entrywise >= 0 {}, spectral radius {} ({})\n",
        report.wires.len(),
        report.wires.len(),
        if inv.nonnegative { "pass" } else { "FAIL" },
        inv.spectral_radius.map(|r| format!("{r:.6}")).unwrap_or_else(|| "n/a".into()),
        if inv.stable { "< 1, stable" } else { "NOT < 1" }
    ));
    if let Some(cost) = cost {
        out.push_str(&format!(
            "\nwhat the uncertainty costs: every wire asked for full duty from ambient, the nominal plant, an exact reading ({:.0} s closed loop)\n",
            horton_safety::conservatism::RUN_S
        ));
        out.push_str(&format!(
            "{:<5} {:>9} {:>9} {:>9} {:>12} {:>10}\n",
            "wire", "ambient", "peak", "steady", "T_max-steady", "hot amb."
        ));
        for (w, r) in cost.iter().zip(&report.wires) {
            out.push_str(&format!(
                "{:<5} {:>9.2} {:>9.2} {:>9.2} {:>12.2} {:>10}\n",
                w.name,
                w.ambient_c,
                w.peak_c,
                w.steady_c,
                w.margin_c,
                r.robust_ambient.as_str()
            ));
        }
    }
    for w in report.warnings() {
        out.push_str(&format!("warning: {w}\n"));
    }
    if failures(report, cost).is_empty() {
        out.push_str("verify: every wire passes\n");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use horton_msgs::SMA_COUNT;
    use horton_safety::{SupervisorLimits, ThermalModel, Uncertainty, conservatism, verify};

    fn models() -> [ThermalModel; SMA_COUNT] {
        [ThermalModel::from_physical(3.0, 25.0, 160.0, 0.01); SMA_COUNT]
    }

    #[test]
    fn prints_the_horizon_the_uncertainty_and_what_it_costs() {
        let limits = SupervisorLimits {
            sensor_wire_s: 0.004,
            command_wire_s: 0.003,
            uncertainty: Uncertainty {
                a2_rel: 0.1,
                tau_rel: 0.1,
                ambient_c: 3.0,
                reading_c: 0.6,
                sensor_lag_s: 0.1,
                link_latency_s: 0.0,
                rest_spread_c: None,
            },
            ..SupervisorLimits::default()
        };
        let report = verify(&models(), &limits);
        let cost = conservatism(&models(), &limits, 0.01).unwrap();
        let text = render(&report, Some(&cost));
        assert!(
            text.contains("h = sensor_age_max_s + sensor_wire_s"),
            "{text}"
        );
        assert!(
            text.contains("= 0.0200 + 0.0040 + 0.0030 + 2 x 0.0000 + 0.0200"),
            "{text}"
        );
        assert!(text.contains("what the uncertainty costs"), "{text}");
        assert!(text.contains("verify: every wire passes"), "{text}");
        for w in &cost {
            assert!(text.contains(&format!("{:.2}", w.steady_c)), "{text}");
            assert!(w.steady_c < 90.0 && w.steady_c > 80.0, "{w:?}");
        }
        assert!(failures(&report, Some(&cost)).is_empty());
    }

    #[test]
    fn an_uncertainty_that_leaves_no_duty_fails_naming_the_wire() {
        let mut m = models();
        // L2-: ambient 80 C, so with 12 C of ambient uncertainty the hot
        // corner already sits above T_max.
        m[3] = ThermalModel::from_physical(3.0, 80.0, 160.0, 0.01);
        let limits = SupervisorLimits {
            uncertainty: Uncertainty {
                ambient_c: 12.0,
                ..Uncertainty::default()
            },
            ..SupervisorLimits::default()
        };
        let report = verify(&m, &limits);
        let f = failures(&report, None);
        assert_eq!(f.len(), 1, "{f:?}");
        assert!(
            f[0].starts_with("wire 3 (L2-): the declared uncertainty leaves no usable duty"),
            "{f:?}"
        );
        assert!(!render(&report, None).contains("every wire passes"));
    }
}

/// The simulated robot against the declared box, one line per kind of
/// uncertainty: the guarantee holds for the simulator only where it is
/// inside. (A test may put it outside on purpose; a user should know.)
pub fn sim_against_box(config: &Config) -> Vec<String> {
    let sim = &config.sim;
    let u = &config.supervisor.uncertainty;
    let sensor_c: [f64; horton_msgs::SMA_COUNT] =
        std::array::from_fn(|i| 3.0 * sim.temp_noise_c.get(i) + sim.temp_quant_c.get(i));
    let sensor_max_c = sensor_c.iter().fold(0.0f64, |m, x| m.max(*x));
    let rows = [
        ("a2_mismatch", sim.a2_mismatch.max_abs(), "a2_rel", u.a2_rel),
        (
            "tau_mismatch",
            sim.tau_mismatch.max_abs(),
            "tau_rel",
            u.tau_rel,
        ),
        (
            "ambient_offset_c",
            sim.ambient_offset_c.max_abs(),
            "ambient_c",
            u.ambient_c,
        ),
        (
            "3 temp_noise_c + temp_quant_c",
            sensor_max_c,
            "reading_c",
            u.reading_c,
        ),
        (
            "temp_lag_s",
            sim.temp_lag_s.max_abs(),
            "sensor_lag_s",
            u.sensor_lag_s,
        ),
        (
            "usb_latency_max_s",
            sim.usb_latency_max_s,
            "link_latency_s",
            u.link_latency_s,
        ),
    ];
    let mut out: Vec<String> = rows
        .iter()
        .map(|(sim_key, worst, box_key, declared)| {
            let verdict = if worst <= declared { "inside" } else { "OUTSIDE" };
            format!("sim.{sim_key} {worst:.4} vs supervisor.uncertainty.{box_key} {declared:.4}: {verdict}")
        })
        .collect();
    if let Some(spread_c) = u.rest_spread_c {
        let offsets = sim.ambient_offset_c.values();
        let lo = offsets.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = offsets.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let verdict = if hi - lo <= spread_c {
            "inside"
        } else {
            "OUTSIDE"
        };
        out.push(format!(
            "sim.ambient_offset_c spread {:.4} vs supervisor.uncertainty.rest_spread_c {spread_c:.4}: {verdict}",
            hi - lo
        ));
    }
    out
}

#[cfg(test)]
mod sim_box_tests {
    use super::*;

    #[test]
    fn the_default_simulator_is_inside_its_box_and_an_edit_is_not() {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/horton.toml");
        let mut config = horton_config::load(&path).expect("the default config loads");
        let lines = sim_against_box(&config);
        assert!(lines.iter().all(|l| l.ends_with(": inside")), "{lines:#?}");
        config.sim.usb_latency_max_s = 0.003;
        let lines = sim_against_box(&config);
        let outside: Vec<_> = lines.iter().filter(|l| l.ends_with("OUTSIDE")).collect();
        assert_eq!(outside.len(), 1, "{lines:#?}");
        assert!(
            outside[0].starts_with("sim.usb_latency_max_s"),
            "{outside:?}"
        );
    }
}
