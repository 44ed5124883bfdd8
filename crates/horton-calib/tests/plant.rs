//! The calibration against the simulated plant (pure, fast): per-wire
//! mismatch up to +-25 % in the heating rate and the time constant (the
//! spines' wires, 25 % longer, heat slower and cool slower), ambient
//! offsets up to +-3 C, the realistic thermocouple (noise 0.1 C truncated at
//! 3 sigma, 0.25 C steps, 0.1 s lag), the command reaching the robot 7 ms
//! into each 10 ms period. Recovered a2 within 3 %, tau within 5 %, ambient
//! within 1 C, and the truth inside the box the fit declares.

use horton_calib::{BoxNeed, Event, Excitation, ExcitationPlan, FitOptions, WireSeries, fit_wire};
use horton_msgs::{SMA_COUNT, SMA_NAMES};
use horton_plant::{Plant, PlantParams, SensorModel, Sensors, Thermocouple, WireThermal};
use horton_safety::ThermalModel;

const PERIOD_S: f64 = 0.01;
/// When in each period the command computed from its sample arrives.
const ARRIVAL_S: f64 = 0.007;
const LAG_S: f64 = 0.1;
const READING_C: f64 = 0.6;

fn config() -> horton_config::Config {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/horton.toml");
    horton_config::load(path.as_ref()).unwrap()
}

/// A profile: (a2 mismatch, tau mismatch, ambient offset) per wire.
type Profile = [(f64, f64, f64); SMA_COUNT];

/// Both signs at the +-25 % corners on the legs; the spines' wires, 25 %
/// longer than the prior says, heat 25 % slower (b per unit length of a
/// longer wire at the same current) and cool 25 % slower.
const PROFILE: Profile = [
    (0.25, -0.25, 3.0),
    (-0.25, 0.25, -3.0),
    (0.25, 0.25, 1.5),
    (-0.25, -0.25, -1.5),
    (0.10, -0.05, 2.0),
    (0.0, 0.0, 0.0),
    (-0.25, 0.25, 2.5),
    (-0.25, 0.25, -2.5),
    (-0.2, 0.25, 3.0),
    (-0.25, 0.2, -3.0),
];

struct Run {
    series: Vec<WireSeries>,
    truth: Vec<ThermalModel>,
    max_true_c: [f64; SMA_COUNT],
    duration_s: f64,
}

fn run(profile: &Profile, wires: Vec<usize>, seed: u64) -> Run {
    let cfg = config();
    let prior = cfg.thermal_models();
    let mut params = PlantParams::horton_default();
    for (w, p) in params.wires.iter_mut().enumerate() {
        let m = prior[w];
        p.thermal = WireThermal::from_parts(m.a1, m.a2, m.a3, m.dt_s);
        (p.a2_mismatch, p.tau_mismatch, p.ambient_offset_c) = profile[w];
        p.sensor_lag_s = LAG_S;
    }
    let truth = params
        .wires
        .iter()
        .map(|w| w.true_thermal().model())
        .collect();
    let mut plant = Plant::new(params).unwrap();
    let mut sensors = Sensors::new(SensorModel {
        thermocouples: [Thermocouple {
            noise_std_c: 0.1,
            quant_c: 0.25,
        }; SMA_COUNT],
        tip_angle_std_deg: 0.0,
        seed,
    });
    let plan = ExcitationPlan::standard(wires, 70.0);
    let longest = plan.longest_s();
    let mut ex = Excitation::new(plan, &prior);
    let mut series = vec![WireSeries::default(); SMA_COUNT];
    let mut held = [0.0f32; SMA_COUNT];
    let mut max_true_c = [f64::MIN; SMA_COUNT];
    // Each wire's span, as `horton calibrate` cuts the recording.
    let mut span_start = [0usize; SMA_COUNT];
    let mut spans = Vec::new();
    let mut t = 0.0;
    while !ex.is_done() {
        assert!(t < longest + 1.0, "the excitation overran its plan");
        let m = sensors.measure(&plant);
        let out = ex.on_sample(t, &m.temperature_c);
        for e in ex.take_events() {
            match e {
                Event::WireStarted { wire } => span_start[wire] = series[wire].len(),
                Event::WireDone { wire } => {
                    spans.push((wire, span_start[wire], series[wire].len()))
                }
                _ => {}
            }
        }
        let duty = out.duty.map(|u| u as f32);
        for w in 0..SMA_COUNT {
            // The duty the robot applies, as the supervisor passes it (f32).
            series[w].push(t, m.temperature_c[w], f64::from(duty[w]));
        }
        plant.step(&held, ARRIVAL_S, t);
        plant.step(&duty, PERIOD_S - ARRIVAL_S, t + ARRIVAL_S);
        held = duty;
        for (w, x) in plant.temps_c().iter().enumerate() {
            max_true_c[w] = max_true_c[w].max(*x);
        }
        t += PERIOD_S;
    }
    let series = (0..SMA_COUNT)
        .map(|w| match spans.iter().find(|(x, _, _)| *x == w) {
            Some(&(_, start, end)) => WireSeries {
                t_s: series[w].t_s[start..end].to_vec(),
                reading_c: series[w].reading_c[start..end].to_vec(),
                duty: series[w].duty[start..end].to_vec(),
            },
            None => WireSeries::default(),
        })
        .collect();
    Run {
        series,
        truth,
        max_true_c,
        duration_s: t,
    }
}

fn check(profile: &Profile, wires: Vec<usize>, seed: u64) {
    let r = run(profile, wires.clone(), seed);
    let o = FitOptions::for_robot(PERIOD_S, LAG_S);
    eprintln!(
        "{} wires in {:.1} s of robot time",
        wires.len(),
        r.duration_s
    );
    for &w in &wires {
        let name = SMA_NAMES[w];
        let fit = fit_wire(&r.series[w], &o).unwrap_or_else(|e| panic!("{name}: {e}"));
        let truth = r.truth[w];
        let a2_err = fit.model.a2 / truth.a2 - 1.0;
        let tau_true = truth.time_constant_s().unwrap();
        let tau_err = fit.physical.tau_s / tau_true - 1.0;
        let amb_err = fit.physical.ambient_c - truth.ambient_c().unwrap();
        let rate_true = truth.a2 / ((1.0 - truth.a1) * tau_true);
        let rate_err = fit.physical.heat_rate_c_per_s / rate_true - 1.0;
        let need = BoxNeed::of(&fit, READING_C);
        eprintln!(
            "{name}: a2 {:+.2} %, tau {:+.2} %, ambient {:+.3} C; rms {:.3} C, {} windows in {} runs; \
             box a2_rel {:.3} tau_rel {:.3} ambient_c {:.2} (sigma {:.4} {:.4} {:.3}, loo {:.4} {:.4} {:.3}); max {:.1} C",
            100.0 * a2_err,
            100.0 * tau_err,
            amb_err,
            fit.residual_rms_c,
            fit.windows,
            fit.runs,
            need.a2_rel,
            need.tau_rel,
            need.ambient_c,
            fit.sigma_rate_rel,
            fit.sigma_tau_rel,
            fit.sigma_ambient_c,
            fit.leave_one_out_rate_rel,
            fit.leave_one_out_tau_rel,
            fit.leave_one_out_ambient_c,
            r.max_true_c[w],
        );
        assert_eq!(fit.model.dt_s, PERIOD_S);
        assert!(
            a2_err.abs() <= 0.03,
            "{name}: a2 off by {:.2} %",
            100.0 * a2_err
        );
        assert!(
            tau_err.abs() <= 0.05,
            "{name}: tau off by {:.2} %",
            100.0 * tau_err
        );
        assert!(
            amb_err.abs() <= 1.0,
            "{name}: ambient off by {amb_err:.3} C"
        );
        // The declared box is not smaller than the error the data leaves.
        assert!(
            rate_err.abs() <= need.a2_rel,
            "{name}: rate {rate_err} outside {need:?}"
        );
        assert!(
            tau_err.abs() <= need.tau_rel,
            "{name}: tau {tau_err} outside {need:?}"
        );
        assert!(
            amb_err.abs() <= need.ambient_c,
            "{name}: ambient {amb_err} outside {need:?}"
        );
        // The excitation kept the true wire well below T_max (the ceiling
        // plus how far the wire runs ahead of its lagged thermocouple).
        assert!(r.max_true_c[w] < 75.0, "{name}: {:.2} C", r.max_true_c[w]);
    }
}

#[test]
fn every_wire_of_the_mismatched_robot_is_recovered() {
    check(&PROFILE, (0..SMA_COUNT).collect(), 1);
}

#[test]
fn another_seed_and_order() {
    let mut p = PROFILE;
    p.reverse();
    check(&p, vec![9, 2, 5], 77);
}
