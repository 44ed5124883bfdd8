//! The per-wire table `horton calibrate` prints: old model, new model,
//! residual, equilibria.

use horton_calib::{BoxNeed, WireFit};
use horton_msgs::SMA_NAMES;
use horton_safety::ThermalModel;

fn row(label: &str, m: &ThermalModel) -> String {
    let tau = m
        .time_constant_s()
        .map_or("-".into(), |t| format!("{t:.3}"));
    let amb = m.ambient_c().map_or("-".into(), |t| format!("{t:.2}"));
    let full = m.full_duty_c().map_or("-".into(), |t| format!("{t:.1}"));
    format!(
        "  {label:<4} a1 {:.8}  a2 {:.6}  a3 {:.6}  dt {} s | tau {tau} s, ambient {amb} C, full duty {full} C\n",
        m.a1, m.a2, m.a3, m.dt_s
    )
}

/// One wire's block.
pub fn wire(w: usize, old: &ThermalModel, fit: &WireFit, need: &BoxNeed) -> String {
    let mut out = format!("{}\n", SMA_NAMES[w]);
    out.push_str(&row("old", old));
    out.push_str(&row("new", &fit.model));
    out.push_str(&format!(
        "  fit  residual rms {:.3} C over {} windows in {} held runs; heating rate {:.2} C/s\n",
        fit.residual_rms_c, fit.windows, fit.runs, fit.physical.heat_rate_c_per_s
    ));
    out.push_str(&format!(
        "  box  a2_rel {:.3} (3 sigma {:.4} + leave-one-run-out {:.4}), tau_rel {:.3} ({:.4} + {:.4}), ambient_c {:.2} ({:.3} + {:.3} + reading_c)\n",
        need.a2_rel,
        3.0 * fit.sigma_rate_rel,
        fit.leave_one_out_rate_rel,
        need.tau_rel,
        3.0 * fit.sigma_tau_rel,
        fit.leave_one_out_tau_rel,
        need.ambient_c,
        3.0 * fit.sigma_ambient_c,
        fit.leave_one_out_ambient_c
    ));
    out
}

/// The line for `[sim]` restated: the simulated robot's wires against the
/// new models (a good fit leaves little).
pub fn sim_restated(m: &horton_calib::SimMismatch) -> String {
    let largest = |v: &[f64]| v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    format!(
        "[sim]: the simulated robot restated against the new models, the same robot \
         (largest |a2_mismatch| {:.4}, |tau_mismatch| {:.4}, |ambient_offset_c| {:.3} C)",
        largest(&m.a2),
        largest(&m.tau),
        largest(&m.ambient_c)
    )
}
