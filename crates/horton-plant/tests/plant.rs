//! The plant's physics against closed forms.

use horton_msgs::{LIMB_COUNT, LIMB_NAMES, SMA_COUNT};
use horton_plant::{Plant, PlantParams, Push, SensorModel, Sensors};

const TAU_S: f64 = 3.0;
const AMBIENT_C: f64 = 25.0;
const FULL_C: f64 = 160.0;

fn default_plant() -> Plant {
    Plant::new(PlantParams::horton_default()).unwrap()
}

/// The continuous solution under a held duty: the thermal model is exact,
/// so every way of stepping must land on it.
fn closed_form_c(t0_c: f64, u: f64, t_s: f64) -> f64 {
    let eq = AMBIENT_C + u * (FULL_C - AMBIENT_C);
    eq + (t0_c - eq) * (-t_s / TAU_S).exp()
}

#[test]
fn thermal_step_is_exact_whatever_the_step() {
    let duty: [f32; SMA_COUNT] = std::array::from_fn(|w| w as f32 / 9.0);
    let mut one = default_plant();
    let mut fine = default_plant();
    let mut odd = default_plant();
    one.step(&duty, 0.5, 0.0);
    for i in 0..500 {
        fine.step(&duty, 0.001, i as f64 * 0.001);
    }
    // 0.5 s as 40 steps of 12.5 ms: not a multiple of the 1 ms fine step.
    for i in 0..40 {
        odd.step(&duty, 0.0125, i as f64 * 0.0125);
    }
    // The nominal model at its own 10 ms step, 50 times.
    let nominal = PlantParams::horton_default().wires[0].thermal;
    for (w, &d) in duty.iter().enumerate() {
        let u = f64::from(d);
        let want = closed_form_c(AMBIENT_C, u, 0.5);
        let mut t = AMBIENT_C;
        for _ in 0..50 {
            t = nominal.step(t, u);
        }
        for (name, got) in [
            ("one", one.temps_c()[w]),
            ("fine", fine.temps_c()[w]),
            ("odd", odd.temps_c()[w]),
            ("nominal", t),
        ] {
            assert!(
                (got - want).abs() < 1e-9,
                "wire {w} {name}: {got} vs {want}"
            );
        }
    }
}

#[test]
fn zero_duty_cools_to_ambient() {
    let mut p = default_plant();
    p.set_temps_c([120.0; SMA_COUNT]);
    let mut last = 120.0;
    for i in 0..600 {
        p.step(&[0.0; SMA_COUNT], 0.1, i as f64 * 0.1);
        let t = p.temps_c()[3];
        assert!(t < last && t > AMBIENT_C, "monotone toward ambient: {t}");
        last = t;
    }
    // 60 s = 20 tau: 95 C e^-20 = 2e-7 C above ambient.
    for t in p.temps_c() {
        assert!((t - AMBIENT_C).abs() < 1e-6, "{t}");
    }
}

#[test]
fn full_duty_heats_toward_its_equilibrium() {
    let mut p = default_plant();
    for i in 0..3000 {
        p.step(&[1.0; SMA_COUNT], 0.001, i as f64 * 0.001);
    }
    // After one time constant: 1 - 1/e of the way.
    let want = FULL_C - (FULL_C - AMBIENT_C) * (-1.0f64).exp();
    for t in p.temps_c() {
        assert!((t - want).abs() < 1e-6, "{t} vs {want}");
    }
    p.step(&[1.0; SMA_COUNT], 57.0, 3.0);
    for t in p.temps_c() {
        assert!(t < FULL_C && FULL_C - t < 0.01, "{t}");
    }
}

#[test]
fn mismatch_changes_the_true_heating() {
    let mut params = PlantParams::horton_default();
    params.wires[4].a2_mismatch = 0.2;
    let mut p = Plant::new(params).unwrap();
    p.step(&[1.0; SMA_COUNT], 100.0, 0.0);
    assert!((p.temps_c()[4] - (AMBIENT_C + 1.2 * 135.0)).abs() < 1e-3);
    assert!((p.temps_c()[5] - FULL_C).abs() < 1e-3);
}

#[test]
fn angle_follows_the_activation_difference_with_its_lag() {
    let params = PlantParams::horton_default();
    let mut p = Plant::new(params.clone()).unwrap();
    // L1+ held at the equilibrium of duty 0.35 (so it stays put), L1- cold.
    let u = 0.35;
    let t_plus = params.wires[0].true_thermal().equilibrium_c(u);
    let mut temps = p.temps_c();
    temps[0] = t_plus;
    p.set_temps_c(temps);
    let mut duty = [0.0f32; SMA_COUNT];
    duty[0] = u as f32;
    // The duty is f32; its equilibrium differs from t_plus by ~1e-6 C.
    let act = &params.wires[0].activation;
    let target = 30.0 * (act.at(t_plus) - act.at(AMBIENT_C));
    assert_eq!(p.angles_deg()[0], 0.0);
    let tau = params.limbs[0].tau_s;
    let n = (tau / 0.001).round() as usize;
    for i in 0..n {
        p.step(&duty, 0.001, i as f64 * 0.001);
    }
    assert!((p.temps_c()[0] - t_plus).abs() < 1e-4, "temperature held");
    let want = target * (1.0 - (-1.0f64).exp());
    let got = p.angles_deg()[0];
    println!(
        "L1+ at {t_plus:.2} C: target {target:.3} deg, after one lag {got:.4} (want {want:.4})"
    );
    assert!((got - want).abs() < 1e-3, "{got} vs {want}");
    // Mirror: heating L1- by the same amount bends it back to rest.
    temps[1] = t_plus;
    p.set_temps_c(temps);
    duty[1] = u as f32;
    p.step(&duty, 5.0, 1.0);
    assert!(p.angles_deg()[0].abs() < 1e-3, "{}", p.angles_deg()[0]);
    // Other limbs stayed at rest.
    for j in 1..LIMB_COUNT {
        assert_eq!(p.angles_deg()[j], params.limbs[j].initial_angle_deg);
    }
    assert_eq!(p.tip_angle_deg()[0], 2.0 * p.angles_deg()[0]);
}

#[test]
fn push_acts_only_within_its_interval() {
    let mut params = PlantParams::horton_default();
    params.pushes = vec![Push {
        start_s: 1.0,
        end_s: 2.0,
        limb: 2,
        size_deg: -10.0,
    }];
    let rest = params.limbs[2].initial_angle_deg;
    let tau = params.limbs[2].tau_s;
    let mut p = Plant::new(params).unwrap();
    let zero = [0.0f32; SMA_COUNT];
    // Up to 1 s the push is not active: the limb does not move at all.
    for i in 0..1000 {
        p.step(&zero, 0.001, i as f64 * 0.001);
    }
    assert_eq!(p.angles_deg()[2], rest);
    // The step that starts at 1.0 s already feels it.
    p.step(&zero, 0.001, 1.0);
    let first = p.angles_deg()[2];
    let want_first = rest - 10.0 * (1.0 - (-0.001 / tau).exp());
    assert!(
        (first - want_first).abs() < 1e-12,
        "{first} vs {want_first}"
    );
    for i in 1001..2000 {
        p.step(&zero, 0.001, i as f64 * 0.001);
    }
    let at_end = p.angles_deg()[2];
    let want_end = rest - 10.0 * (1.0 - (-1.0 / tau).exp());
    assert!((at_end - want_end).abs() < 1e-9, "{at_end} vs {want_end}");
    // From 2.0 s on it is gone: the limb relaxes back.
    p.step(&zero, 0.001, 2.0);
    assert!(p.angles_deg()[2] > at_end);
    p.step(&zero, 10.0, 2.001);
    assert!((p.angles_deg()[2] - rest).abs() < 1e-9);
    let others = p.angles_deg();
    let defaults = PlantParams::horton_default();
    for j in [0, 1, 3, 4] {
        assert_eq!(
            others[j], defaults.limbs[j].initial_angle_deg,
            "{}",
            LIMB_NAMES[j]
        );
    }
}

#[test]
fn nan_duty_is_zero_and_duty_is_clamped() {
    let mut odd = default_plant();
    let mut clean = default_plant();
    let raw = [
        f32::NAN,
        5.0,
        -1.0,
        f32::INFINITY,
        f32::NEG_INFINITY,
        0.5,
        f32::NAN,
        1.0,
        0.0,
        2.0,
    ];
    let clamped = [0.0f32, 1.0, 0.0, 1.0, 0.0, 0.5, 0.0, 1.0, 0.0, 1.0];
    for i in 0..200 {
        odd.step(&raw, 0.01, i as f64 * 0.01);
        clean.step(&clamped, 0.01, i as f64 * 0.01);
    }
    assert_eq!(odd.temps_c(), clean.temps_c());
    assert_eq!(odd.angles_deg(), clean.angles_deg());
    assert_eq!(odd.applied_duty(), clamped.map(f64::from));
    assert!(odd.temps_c().iter().all(|t| t.is_finite()));
    assert!(
        (odd.temps_c()[0] - AMBIENT_C).abs() < 1e-9,
        "NaN did not heat"
    );
}

#[test]
fn noise_is_reproducible_and_has_the_stated_spread() {
    let p = default_plant();
    let noise = SensorModel {
        tip_angle_std_deg: 0.5,
        ..SensorModel::with_temp_noise(0.25, 7)
    };
    let mut a = Sensors::new(noise);
    let mut b = Sensors::new(noise);
    let mut c = Sensors::new(SensorModel { seed: 8, ..noise });
    let mut quiet = Sensors::new(SensorModel::default());
    let (mut sum_t, mut sum_tt, mut sum_a, mut sum_aa) = (0.0, 0.0, 0.0, 0.0);
    let n = 4000;
    let mut differs = false;
    for _ in 0..n {
        let (ma, mb, mc) = (a.measure(&p), b.measure(&p), c.measure(&p));
        assert_eq!(ma, mb);
        differs |= ma != mc;
        let q = quiet.measure(&p);
        assert_eq!(q.temperature_c, p.temps_c());
        assert_eq!(q.tip_angle_deg, p.tip_angle_deg());
        for w in 0..SMA_COUNT {
            let e = ma.temperature_c[w] - p.temps_c()[w];
            assert!(e.abs() <= 3.0 * 0.25, "truncated at 3 sigma: {e}");
            sum_t += e;
            sum_tt += e * e;
        }
        for j in 0..LIMB_COUNT {
            let e = ma.tip_angle_deg[j] - p.tip_angle_deg()[j];
            sum_a += e;
            sum_aa += e * e;
        }
    }
    assert!(differs, "another seed gives other readings");
    let (nt, na) = ((n * SMA_COUNT) as f64, (n * LIMB_COUNT) as f64);
    let std_t = (sum_tt / nt - (sum_t / nt).powi(2)).sqrt();
    let std_a = (sum_aa / na - (sum_a / na).powi(2)).sqrt();
    // Truncated at 3 sigma, the spread is 0.25 sqrt(0.9733) = 0.2466 C.
    println!("temperature noise std {std_t:.4} C (0.2466), tip angle {std_a:.4} deg (0.5)");
    assert!((std_t - 0.2466).abs() < 0.005 && (sum_t / nt).abs() < 0.01);
    assert!((std_a - 0.5).abs() < 0.02 && (sum_a / na).abs() < 0.02);
}
