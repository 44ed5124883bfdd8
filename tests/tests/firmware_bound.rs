//! The firmware's onboard bound (firmware/src/onboard.c, compiled for the
//! host with gcc from the same source file) against crates/horton-safety's
//! robust bound, over random models, uncertainty boxes, limits, periods and
//! readings. The model frame is built by the driver's code
//! (`ModelFrame::from_supervisor`) and goes through the firmware's own
//! decoder.
//!
//! Tolerance: the firmware evaluates `k0 - k1 T` in float32 from
//! coefficients rounded to float32 (k0 down, k1 up) and `T = centi / 100` in
//! float32, so its u_max may differ from horton-safety's f64 value by a few
//! float32 ulps of the terms: `4 * f32::EPSILON * (|k0| + |k1 T|)` (one ulp
//! each for k0, k1, T and the product/difference, rounded up). The cap the
//! firmware applies is one count below its u_max, which this error never
//! reaches, so the applied duty is never above horton-safety's bound: checked
//! too.

use horton_protocol::onboard::reference_u_max;
use horton_protocol::{HostFrame, ModelFrame, WireFrame};
use horton_safety::{SupervisorLimits, ThermalModel, Uncertainty, WireBox};
use horton_system_tests::{repo_root, untimed};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::io::Write;
use std::process::{Command, Stdio};

fn bound_eval() -> std::path::PathBuf {
    let out = Command::new("make")
        .arg("-C")
        .arg(repo_root().join("firmware"))
        .arg("bound_eval")
        .output()
        .expect("cannot run make");
    assert!(
        out.status.success(),
        "make -C firmware bound_eval failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    repo_root().join("firmware/build/host/bound_eval")
}

/// The C bound's answers (u_max, cap counts) to `queries` (wire, centi C).
fn run_c(exe: &std::path::Path, frame: &[u8], queries: &[(usize, i16)]) -> Vec<(f32, u16)> {
    let mut child = Command::new(exe)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("run bound_eval");
    let mut input: String = frame.iter().map(|b| format!("{b:02x} ")).collect();
    input.push('\n');
    for (w, c) in queries {
        input.push_str(&format!("{w} {c}\n"));
    }
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(out.status.success(), "bound_eval refused the frame: {text}");
    text.lines()
        .map(|l| {
            let (u, c) = l.split_once(' ').expect("u_max cap");
            (u.parse().expect("u_max"), c.parse().expect("cap"))
        })
        .collect()
}

#[test]
fn the_c_bound_is_horton_safetys_over_random_states_and_models() {
    // gcc and 9000 evaluations load the machine: never beside a timed test.
    let _lock = untimed();
    let exe = bound_eval();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let (mut compared, mut capped, mut worst_rel) = (0usize, 0usize, 0.0f64);
    for case in 0..150 {
        let fit_dt_s = rng.random_range(0.005..0.05);
        let models: [ThermalModel; 10] = std::array::from_fn(|_| {
            ThermalModel::from_physical(
                rng.random_range(0.5..10.0),
                rng.random_range(5.0..35.0),
                rng.random_range(100.0..300.0),
                fit_dt_s,
            )
        });
        let limits = SupervisorLimits {
            t_max_c: rng.random_range(60.0..120.0),
            gamma: rng.random_range(0.05..0.95),
            margin_c: rng.random_range(0.0..3.0),
            uncertainty: Uncertainty {
                a2_rel: rng.random_range(0.0..0.3),
                tau_rel: rng.random_range(0.0..0.3),
                ambient_c: rng.random_range(0.0..5.0),
                reading_c: rng.random_range(0.0..1.0),
                sensor_lag_s: rng.random_range(0.0..0.05),
                link_latency_s: 0.0,
                rest_spread_c: None,
            },
            ..SupervisorLimits::default()
        };
        let period_ms = rng.random_range(2..=20u16);
        let frame = ModelFrame::from_supervisor(&models, &limits, period_ms).expect("usable");
        let horizon_s = f64::from(frame.horizon_ms) / 1000.0;
        // Half anywhere in the sensor's range, half in the few degrees below
        // T_max where the bound lies between 0 and full duty.
        let near_lo = ((limits.t_max_c - 8.0) * 100.0) as i16;
        let near_hi = ((limits.t_max_c + 1.0) * 100.0) as i16;
        let queries: Vec<(usize, i16)> = (0..60)
            .map(|k| {
                let centi = if k % 2 == 0 {
                    rng.random_range(-2000..15000)
                } else {
                    rng.random_range(near_lo..near_hi)
                };
                (rng.random_range(0..10), centi)
            })
            .collect();
        let wire = HostFrame::Model(Box::new(frame)).to_wire();
        let got = run_c(&exe, &wire, &queries);
        assert_eq!(got.len(), queries.len(), "case {case}");
        for (&(w, centi), &(u_c, cap_c)) in queries.iter().zip(&got) {
            let b = &frame.wires[w];
            let bx = WireBox::new(&models[w], &limits.uncertainty).unwrap();
            let t_c = f64::from(centi) / 100.0;
            let want = reference_u_max(&bx, &limits, horizon_s, t_c);
            let (k0, k1) = if (f32::from(centi) / 100.0) >= b.switch_c {
                (b.hot_k0, b.hot_k1)
            } else {
                (b.cold_k0, b.cold_k1)
            };
            let scale = f64::from(k0).abs() + (f64::from(k1) * t_c).abs();
            let tol = 4.0 * f64::from(f32::EPSILON) * scale;
            let err = (f64::from(u_c) - want).abs();
            assert!(
                err <= tol,
                "case {case} wire {w} T {t_c}: C u_max {u_c} vs horton-safety {want} \
                 (error {err:e} > tolerance {tol:e})"
            );
            worst_rel = worst_rel.max(err / scale.max(1e-30));
            // The Rust twin (horton-sim's) evaluates the same f32 expression.
            assert_eq!(u_c.to_bits(), b.u_max(f32::from(centi) / 100.0).to_bits());
            assert_eq!(cap_c, b.cap_counts(centi), "case {case} wire {w} T {t_c}");
            // What the firmware applies is never above horton-safety's bound.
            assert!(
                f64::from(cap_c) / 1e4 <= want.max(0.0),
                "case {case} wire {w} T {t_c}: cap {cap_c} above {want}"
            );
            if cap_c > 0 && cap_c < 10_000 {
                capped += 1;
            }
            compared += 1;
        }
    }
    println!(
        "compared {compared} readings ({capped} strictly between 0 and full duty); \
         worst |error| / (|k0| + |k1 T|) = {worst_rel:e} (f32 epsilon {:e})",
        f32::EPSILON
    );
    assert!(
        capped > compared / 10,
        "too few readings where the bound bites: {capped} of {compared}"
    );
}
