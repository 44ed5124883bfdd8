//! Property tests of the safety guarantee (issue 2): for any models that
//! pass verification, any readings at or below the bound and any request
//! (NaN, infinities, negatives, 1e9 included), the gated duty keeps the next
//! temperature at or below the bound, `u_max >= 0` and `0 <= duty <= 1`.

use horton_msgs::{PoseCommand, SMA_COUNT, SensorSample, VALID_ALL_TEMPS};
use horton_safety::{Supervisor, SupervisorLimits, ThermalModel, verify};
use proptest::prelude::*;

/// A wire as (tau_s, ambient offset below the bound, full-duty equilibrium
/// above ambient). The full-duty equilibrium may lie below T_max (condition
/// 5 is only a warning).
fn wire() -> impl Strategy<Value = (f64, f64, f64)> {
    (0.3f64..30.0, 0.5f64..80.0, 1.0f64..400.0)
}

fn request_value() -> impl Strategy<Value = f32> {
    prop_oneof![
        Just(f32::NAN),
        Just(f32::INFINITY),
        Just(f32::NEG_INFINITY),
        Just(1e9f32),
        Just(-1e9f32),
        Just(0.0f32),
        Just(1.0f32),
        -2.0f32..2.0,
        0.0f32..=1.0,
    ]
}

#[derive(Debug, Clone)]
struct Case {
    models: [ThermalModel; SMA_COUNT],
    limits: SupervisorLimits,
    /// Each wire's reading as a fraction of the way from the sensor's
    /// minimum to the bound.
    where_c: [f64; SMA_COUNT],
    duty: [f32; SMA_COUNT],
}

fn case() -> impl Strategy<Value = Case> {
    (
        prop::array::uniform10(wire()),
        40.0f64..200.0,                                       // t_max_c
        0.01f64..0.99,                                        // gamma
        0.0f64..5.0,                                          // margin_c
        0.001f64..0.05,                                       // hold_s
        0.001f64..0.05,                                       // sensor_age_max_s
        prop::sample::select(vec![0.001, 0.005, 0.01, 0.02]), // fit dt
        // Often exactly at the bound, where rounding matters most.
        prop::array::uniform10(prop_oneof![Just(1.0f64), 0.0f64..=1.0]),
        prop::array::uniform10(request_value()),
    )
        .prop_map(
            |(wires, t_max_c, gamma, margin_c, hold_s, sensor_age_max_s, dt_s, where_c, duty)| {
                let limits = SupervisorLimits {
                    t_max_c,
                    gamma,
                    margin_c,
                    hold_s,
                    sensor_age_max_s,
                    ..SupervisorLimits::default()
                };
                let models = wires.map(|(tau_s, below_c, rise_c)| {
                    let ambient_c = limits.t_bound_c() - below_c;
                    ThermalModel::from_physical(tau_s, ambient_c, ambient_c + rise_c, dt_s)
                });
                Case {
                    models,
                    limits,
                    where_c,
                    duty,
                }
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2_000))]

    #[test]
    fn the_gated_duty_keeps_every_wire_at_or_below_the_bound(c in case()) {
        let report = verify(&c.models, &c.limits);
        prop_assert!(report.passes(), "{}", report);
        let mut sup = Supervisor::new(c.models, c.limits, true).unwrap();
        let t_bound_c = c.limits.t_bound_c();
        let temps: [f32; SMA_COUNT] = core::array::from_fn(|i| {
            let lo = c.limits.temp_min_c;
            // Round the reading down so that it stays <= the bound as f32.
            horton_safety::f32_at_most(lo + c.where_c[i] * (t_bound_c - lo))
        });
        let sensor = SensorSample {
            seq: 3,
            stamp_ns: 1_000_000,
            temperature_c: temps,
            valid: VALID_ALL_TEMPS,
            ..SensorSample::invalid()
        };
        let request = PoseCommand { duty: c.duty, ..PoseCommand::zero() };
        let cmd = sup.gate(&sensor, Some(&request), 1_000_000);
        prop_assert_eq!(cmd.faults & !(horton_msgs::FAULT_REQUEST_NON_FINITE
            | horton_msgs::FAULT_REQUEST_OUT_OF_RANGE), 0);
        for (i, &reading) in temps.iter().enumerate() {
            let t_c = f64::from(reading);
            prop_assert!(t_c <= t_bound_c);
            let duty = cmd.duty[i];
            prop_assert!(duty.is_finite() && (0.0..=1.0).contains(&duty), "wire {} duty {}", i, duty);
            prop_assert!(cmd.u_max[i] >= 0.0, "wire {} u_max {} at {} C", i, cmd.u_max[i], t_c);
            let next_c = sup.models()[i].step(t_c, f64::from(duty));
            // Only f64 rounding: the f32 duty is never rounded up.
            let eps = 1e-12 * (1.0 + t_bound_c.abs());
            prop_assert!(next_c <= t_bound_c + eps,
                "wire {}: {} C -> {} C > {} C (duty {}, u_max {})", i, t_c, next_c, t_bound_c, duty, cmd.u_max[i]);
            // The duty never exceeds a finite request in [0, 1] (a non-finite
            // one counts as 0).
            let v = c.duty[i];
            if v.is_finite() {
                prop_assert!(duty <= v.max(0.0));
            } else {
                prop_assert_eq!(duty, 0.0);
            }
        }
    }
}
