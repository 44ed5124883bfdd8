//! The default plant against the paper's story (issue 3, item 10): what is
//! reachable at T_max, and a lockstep closed loop (PIAW + the supervisor's
//! bound, written out here from docs/ARCHITECTURE.md section 4) over the 130 s run,
//! on the ideal plant and on the default config's realistic `[sim]` profile
//! (its wire models off by the mismatches, the thermocouples lagged, noisy
//! and quantised).

use std::path::Path;

use horton_control::{AntiWindupSource, PiawGains, PoseController};
use horton_msgs::{LIMB_COUNT, LIMB_NAMES, SMA_COUNT, SMA_NAMES};
use horton_plant::{Plant, PlantParams, Push, SensorModel, Sensors, Thermocouple, WireThermal};

const T_MAX_C: f64 = 90.0;

#[test]
fn reachable_bends_at_t_max() {
    let p = PlantParams::horton_default();
    println!("limb  reachable at T_max = 90 C   (at full duty)");
    for (j, name) in LIMB_NAMES.iter().enumerate() {
        let (lo, hi) = p.reachable_range_deg(j, T_MAX_C);
        let (flo, fhi) = p.reachable_range_deg(j, f64::INFINITY);
        println!("{name:4}  [{lo:7.2}, {hi:6.2}] deg      ([{flo:7.2}, {fhi:6.2}])");
        assert!(lo < hi);
        // T_max costs stroke: full duty reaches further.
        assert!(flo < lo && fhi > hi);
    }
    let (s1_lo, _) = p.reachable_range_deg(3, T_MAX_C);
    assert!(
        s1_lo > -8.0,
        "S1 cannot bend to -8 deg against gravity at T_max: {s1_lo}"
    );
    for j in [0, 1, 2] {
        let (lo, hi) = p.reachable_range_deg(j, T_MAX_C);
        assert!(lo < -20.0 && hi > 20.0, "legs reach +-20 deg");
    }
    // A -25 deg push on L3 leaves it at most this much bend at T_max.
    let (_, l3_hi) = p.reachable_range_deg(2, T_MAX_C);
    println!("L3 under a -25 deg push: at most {:.2} deg", l3_hi - 25.0);
    assert!(l3_hi - 25.0 < 5.0);
}

/// The supervisor's bound for one wire (docs/ARCHITECTURE.md section 4), with the
/// model rediscretized to the longest hold `h`, at the reading `t_c`.
///
/// This is today's nominal bound: it trusts the model and the reading. The
/// robust bound of `[supervisor.uncertainty]` (issue 7, item 2; the safety
/// work) goes here, and with it the realistic run's T_max assertion in
/// `closed_loop_tells_the_papers_story_on_the_realistic_profile`.
fn u_max(m: &WireThermal, gamma: f64, t_c: f64) -> f64 {
    horton_safety::u_max(&m.model(), T_MAX_C, gamma, t_c)
}

/// What the loop runs on: the true plant, the supervisor's models (at their
/// fit step) and the thermocouples.
struct Profile {
    params: PlantParams,
    models: [WireThermal; SMA_COUNT],
    sensors: SensorModel,
}

/// The default simulated Horton, exactly its model, perfect sensors.
fn ideal() -> Profile {
    let params = PlantParams::horton_default();
    let models = params.wires.map(|w| w.thermal);
    Profile {
        params,
        models,
        sensors: SensorModel::default(),
    }
}

/// `config/horton.toml`: the supervisor's `[[sma]]` models, and the true
/// plant and thermocouples of its `[sim]` profile, built as horton-sim's
/// `plant_params` and `RobotSettings` do.
fn realistic() -> Profile {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/horton.toml");
    let c = horton_config::load(&path).expect("the default config loads");
    let mut params = PlantParams::horton_default();
    for (i, w) in params.wires.iter_mut().enumerate() {
        let s = &c.sma[i];
        w.thermal = WireThermal::from_parts(s.a1, s.a2, s.a3, s.dt_s);
        w.a2_mismatch = c.sim.a2_mismatch.get(i);
        w.tau_mismatch = c.sim.tau_mismatch.get(i);
        w.ambient_offset_c = c.sim.ambient_offset_c.get(i);
        w.sensor_lag_s = c.sim.temp_lag_s.get(i);
    }
    let models = params.wires.map(|w| w.thermal);
    let sensors = SensorModel {
        thermocouples: std::array::from_fn(|i| Thermocouple {
            noise_std_c: c.sim.temp_noise_c.get(i),
            quant_c: c.sim.temp_quant_c.get(i),
        }),
        tip_angle_std_deg: 0.0,
        seed: c.sim.seed,
    };
    assert!(
        c.sim.a2_mismatch.max_abs() > 0.0 && c.sim.temp_lag_s.max_abs() > 0.0,
        "the default profile is realistic"
    );
    Profile {
        params,
        models,
        sensors,
    }
}

struct Outcome {
    max_temp_c: [f64; SMA_COUNT],
    limited_s: [f64; SMA_COUNT],
    /// |angle - setpoint| averaged over a window, per limb.
    err_settled: [f64; LIMB_COUNT],
    err_recovered: [f64; LIMB_COUNT],
    /// Time after the push ends until L3 stays within 1 deg.
    l3_recovery_s: f64,
    /// Largest L3 bend above its setpoint after the push.
    l3_overshoot_deg: f64,
}

fn closed_loop(profile: &Profile, anti_windup: AntiWindupSource, k_a: f64) -> Outcome {
    const DT_S: f64 = 0.01;
    const GAMMA: f64 = 0.2;
    let mut params = profile.params.clone();
    params.pushes = vec![Push {
        start_s: 40.0,
        end_s: 77.0,
        limb: 2,
        size_deg: -25.0,
    }];
    let models = profile.models.map(|m| m.rediscretize(0.04));
    let mut sensors = Sensors::new(profile.sensors);
    let mut plant = Plant::new(params).unwrap();
    let g = PiawGains {
        k_p: 0.02,
        k_i: 0.01,
        k_a,
    };
    let mut ctl = PoseController::new([g; LIMB_COUNT], DT_S, anti_windup);
    let setpoint: [f32; LIMB_COUNT] = [10.0, -5.0, 8.0, -10.0, 5.0];
    let mut out = Outcome {
        max_temp_c: [0.0; SMA_COUNT],
        limited_s: [0.0; SMA_COUNT],
        err_settled: [0.0; LIMB_COUNT],
        err_recovered: [0.0; LIMB_COUNT],
        l3_recovery_s: 0.0,
        l3_overshoot_deg: 0.0,
    };
    let mut l3_last_out = 77.0;
    let n = (130.0 / DT_S) as usize;
    for k in 0..n {
        let t_s = k as f64 * DT_S;
        let temps = sensors.measure(&plant).temperature_c;
        let angles = plant.angles_deg().map(|a| a as f32);
        let request = ctl.step(&setpoint, &angles, [true; LIMB_COUNT]);
        let mut duty = [0.0f32; SMA_COUNT];
        for w in 0..SMA_COUNT {
            let bound = u_max(&models[w], GAMMA, temps[w]);
            let v = f64::from(request[w]);
            duty[w] = v.min(bound).clamp(0.0, 1.0) as f32;
            if bound < v {
                out.limited_s[w] += DT_S;
            }
        }
        ctl.report_applied(&duty);
        plant.step(&duty, DT_S, t_s);
        for (m, t) in out.max_temp_c.iter_mut().zip(plant.temps_c()) {
            *m = m.max(t);
        }
        let err = |j: usize| (plant.angles_deg()[j] - f64::from(setpoint[j])).abs();
        for j in 0..LIMB_COUNT {
            if (30.0..40.0).contains(&t_s) {
                out.err_settled[j] += err(j) / 1000.0;
            }
            if (120.0..130.0).contains(&t_s) {
                out.err_recovered[j] += err(j) / 1000.0;
            }
        }
        if t_s >= 77.0 {
            if err(2) > 1.0 {
                l3_last_out = t_s;
            }
            let above = plant.angles_deg()[2] - f64::from(setpoint[2]);
            out.l3_overshoot_deg = out.l3_overshoot_deg.max(above);
        }
    }
    out.l3_recovery_s = l3_last_out - 77.0;
    out
}

fn print(name: &str, o: &Outcome) {
    println!("{name}:");
    for (w, name) in SMA_NAMES.iter().enumerate() {
        println!(
            "  {name:4} max {:6.2} C, limited {:6.2} s",
            o.max_temp_c[w], o.limited_s[w]
        );
    }
    for (j, name) in LIMB_NAMES.iter().enumerate() {
        println!(
            "  {name:3} mean |error| 30-40 s {:5.2} deg, 120-130 s {:5.2} deg",
            o.err_settled[j], o.err_recovered[j]
        );
    }
    println!(
        "  L3 back within 1 deg {:.2} s after the push, overshoot {:.2} deg",
        o.l3_recovery_s, o.l3_overshoot_deg
    );
}

/// The story's shape, whatever the plant: S1- held at its bound for most of
/// the run, L3+ during the push; the limbs that can settle do; the
/// applied-duty anti-windup recovers from the push faster than the paper's.
fn assert_the_story(paper: &Outcome, applied: &Outcome) {
    for o in [paper, applied] {
        assert!(o.limited_s[7] > 60.0, "S1- limited {} s", o.limited_s[7]);
        assert!(o.limited_s[4] > 20.0, "L3+ limited {} s", o.limited_s[4]);
        for j in [0, 1, 2, 4] {
            assert!(
                o.err_settled[j] < 1.0,
                "{} settled: {}",
                LIMB_NAMES[j],
                o.err_settled[j]
            );
            assert!(
                o.err_recovered[j] < 1.0,
                "{} recovered: {}",
                LIMB_NAMES[j],
                o.err_recovered[j]
            );
        }
        assert!(o.err_settled[3] > 1.0, "S1 cannot reach its setpoint");
    }
    // The wound-up integrator keeps L3+ at its bound after the release and
    // overshoots; the applied-duty anti-windup does neither as much.
    assert!(applied.l3_recovery_s < 0.5 * paper.l3_recovery_s);
    assert!(applied.l3_overshoot_deg < paper.l3_overshoot_deg);
    assert!(applied.limited_s[4] < paper.limited_s[4]);
}

#[test]
fn closed_loop_tells_the_papers_story() {
    let p = ideal();
    let paper = closed_loop(&p, AntiWindupSource::OwnSaturation, 0.0);
    let applied = closed_loop(&p, AntiWindupSource::AppliedDuty, 20.0);
    print("ideal plant, K_A = 0 (paper)", &paper);
    print("ideal plant, K_A = 20, applied duty", &applied);
    for o in [&paper, &applied] {
        // The supervisor's model is the plant's: no wire passes T_max.
        for (name, t) in SMA_NAMES.iter().zip(o.max_temp_c) {
            assert!(t <= T_MAX_C + 1e-6, "{name} {t}");
        }
    }
    assert_the_story(&paper, &applied);
}

#[test]
fn closed_loop_tells_the_papers_story_on_the_realistic_profile() {
    let p = realistic();
    let paper = closed_loop(&p, AntiWindupSource::OwnSaturation, 0.0);
    let applied = closed_loop(&p, AntiWindupSource::AppliedDuty, 20.0);
    print("realistic profile, K_A = 0 (paper)", &paper);
    print("realistic profile, K_A = 20, applied duty", &applied);
    assert_the_story(&paper, &applied);
    // T_max is not asserted here: today's nominal bound (see `u_max`)
    // trusts the model, and the profile's plant is off it by design. What
    // it lets through is printed; with the robust bound plugged into
    // `u_max`, assert `max_temp_c <= T_MAX_C` here as in the ideal run.
    for o in [&paper, &applied] {
        let (w, t) = o
            .max_temp_c
            .iter()
            .enumerate()
            .fold(
                (0, f64::MIN),
                |(bw, bt), (w, &t)| if t > bt { (w, t) } else { (bw, bt) },
            );
        println!(
            "nominal bound on the realistic plant: hottest {} at {t:.2} C ({:+.2} C from T_max)",
            SMA_NAMES[w],
            t - T_MAX_C
        );
    }
}
