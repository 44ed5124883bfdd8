//! `horton verify`: the supervisor's safety conditions, one row per wire.

use horton_safety::VerifyReport;

fn opt_c(x: Option<f64>) -> String {
    x.map(|v| format!("{v:.1}"))
        .unwrap_or_else(|| "n/a".to_string())
}

/// The report as a table; the caller prints it and picks the exit code.
pub fn render(report: &VerifyReport) -> String {
    let l = &report.limits;
    let mut out = String::new();
    out.push_str(&format!(
        "T_max {:.1} C (bound aims at {:.1} C, margin {:.1} C), gamma {}, horizon h = sensor_age_max_s + hold_s = {:.3} s\n",
        l.t_max_c,
        l.t_bound_c(),
        l.margin_c,
        l.gamma,
        l.bound_horizon_s()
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
    for w in report.warnings() {
        out.push_str(&format!("warning: {w}\n"));
    }
    if report.passes() {
        out.push_str("verify: every wire passes\n");
    }
    out
}
