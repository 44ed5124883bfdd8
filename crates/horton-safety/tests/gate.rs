//! The gate's behaviour through the public API: fault handling, arm state,
//! limited bits, rounding, and the closed loop at the bound.

use horton_msgs::*;
use horton_safety::{Supervisor, SupervisorLimits, ThermalModel, robust_u_max, u_max};

const MS: u64 = 1_000_000;

/// The default Horton wire: fit dt 10 ms, tau 3 s, ambient 25 C, full duty 160 C.
fn horton() -> ThermalModel {
    ThermalModel::from_physical(3.0, 25.0, 160.0, 0.01)
}

fn supervisor(armed: bool) -> Supervisor {
    Supervisor::new([horton(); SMA_COUNT], SupervisorLimits::default(), armed).unwrap()
}

fn sample(seq: u64, stamp_ns: u64, temps_c: [f32; SMA_COUNT]) -> SensorSample {
    SensorSample {
        seq,
        stamp_ns,
        temperature_c: temps_c,
        valid: VALID_ALL_TEMPS | VALID_ALL_ANGLES,
        ..SensorSample::invalid()
    }
}

fn request(duty: [f32; SMA_COUNT]) -> PoseCommand {
    PoseCommand {
        duty,
        ..PoseCommand::zero()
    }
}

/// The f64 bound the last gate should have computed for wire `i`, from the
/// temperature it computed it at (rule 3).
fn exact_bound(sup: &Supervisor, i: usize) -> f64 {
    let l = sup.limits();
    robust_u_max(
        sup.wire_box(i),
        l.hold_s,
        l.t_bound_c(),
        l.gamma,
        sup.arrival_c()[i],
    )
}

#[test]
fn a_passing_request_goes_through_with_its_fields() {
    let mut sup = supervisor(true);
    let s = sample(41, 1_000 * MS, [30.0; SMA_COUNT]);
    let duty = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 1.0];
    for expect_seq in 0..3 {
        let cmd = sup.gate(&s, Some(&request(duty)), 1_005 * MS);
        assert_eq!(cmd.seq, expect_seq);
        assert_eq!(cmd.stamp_ns, 1_005 * MS);
        assert_eq!(cmd.sensor_seq, 41);
        assert_eq!(cmd.duty, duty);
        assert_eq!(cmd.requested, duty);
        assert_eq!(cmd.limited, 0);
        assert_eq!(cmd.faults, 0);
        for i in 0..SMA_COUNT {
            // At 30 C the bound lies well above 1 and is reported unclamped.
            assert!(cmd.u_max[i] > 1.0);
            assert!(f64::from(cmd.u_max[i]) <= exact_bound(&sup, i));
            assert!(exact_bound(&sup, i) - f64::from(cmd.u_max[i]) < 1e-6);
        }
    }
}

#[test]
fn no_request_gives_zeros_and_no_pose_cmd() {
    let mut sup = supervisor(true);
    let s = sample(7, 100 * MS, [30.0; SMA_COUNT]);
    let cmd = sup.gate(&s, None, 101 * MS);
    assert_eq!(cmd.duty, [0.0; SMA_COUNT]);
    assert_eq!(cmd.faults, FAULT_NO_POSE_CMD);
    assert!(cmd.requested.iter().all(|v| v.is_nan()));
    assert_eq!(cmd.limited, 0);
    assert_eq!(cmd.sensor_seq, 7);
    // The bound is still reported, from the trusted readings.
    assert!(cmd.u_max.iter().all(|&u| u > 1.0));
}

#[test]
fn a_stale_sample_zeroes_every_wire() {
    let mut sup = supervisor(true);
    let req = request([0.5; SMA_COUNT]);
    let s = sample(1, 1_000 * MS, [30.0; SMA_COUNT]);
    // Exactly sensor_age_max_s (20 ms) old: still fresh.
    let cmd = sup.gate(&s, Some(&req), 1_020 * MS);
    assert_eq!(cmd.faults, 0);
    assert_eq!(cmd.duty, [0.5; SMA_COUNT]);
    // One nanosecond more: stale.
    let cmd = sup.gate(&s, Some(&req), 1_020 * MS + 1);
    assert_eq!(cmd.faults, FAULT_SENSOR_STALE);
    assert_eq!(cmd.duty, [0.0; SMA_COUNT]);
    assert_eq!(cmd.limited, 0);
    assert_eq!(cmd.requested, [0.5; SMA_COUNT]);
    // A stamp in the future counts as age 0.
    let cmd = sup.gate(&s, Some(&req), 900 * MS);
    assert_eq!(cmd.faults, 0);
    assert_eq!(cmd.duty, [0.5; SMA_COUNT]);
    // Stale and no request: both reasons are reported.
    let cmd = sup.gate(&s, None, 2_000 * MS);
    assert_eq!(cmd.faults, FAULT_SENSOR_STALE | FAULT_NO_POSE_CMD);
}

#[test]
fn a_nan_or_unflagged_temperature_zeroes_its_wire() {
    let mut sup = supervisor(true);
    let mut temps = [30.0; SMA_COUNT];
    temps[3] = f32::NAN;
    let mut s = sample(1, 0, temps);
    // Wire 8 reads a number but the robot marked it invalid.
    s.valid &= !temp_valid_bit(8);
    let cmd = sup.gate(&s, Some(&request([0.5; SMA_COUNT])), 0);
    assert_eq!(
        cmd.faults,
        fault_wire_bit(3) | fault_wire_bit(8) | FAULT_TEMP_NAN
    );
    for i in 0..SMA_COUNT {
        let zeroed = i == 3 || i == 8;
        assert_eq!(cmd.duty[i], if zeroed { 0.0 } else { 0.5 }, "wire {i}");
        if zeroed {
            assert_eq!(cmd.u_max[i], 0.0, "wire {i}");
        }
    }
}

#[test]
fn an_out_of_range_temperature_zeroes_its_wire() {
    let mut sup = supervisor(true);
    let mut temps = [30.0; SMA_COUNT];
    temps[2] = -30.0;
    temps[6] = 450.0;
    temps[7] = f32::INFINITY;
    temps[0] = -20.0; // the range's ends are valid
    temps[1] = 400.0;
    let s = sample(1, 0, temps);
    let cmd = sup.gate(&s, Some(&request([0.5; SMA_COUNT])), 0);
    assert_eq!(
        cmd.faults,
        fault_wire_bit(2) | fault_wire_bit(6) | fault_wire_bit(7) | FAULT_TEMP_OUT_OF_RANGE
    );
    assert_eq!(cmd.duty[2], 0.0);
    assert_eq!(cmd.duty[6], 0.0);
    assert_eq!(cmd.duty[7], 0.0);
    // -20 C is in range but below any ambient the model allows: not
    // zeroed yet (one sample is not enough to distrust), and the bound
    // rests on the envelope, not on that reading.
    assert!(cmd.duty[0] > 0.3 && cmd.duty[0] <= 0.5, "{}", cmd.duty[0]);
    // 400 C is a valid reading far above T_max: the bound is negative, the duty 0.
    assert!(cmd.u_max[1] < 0.0);
    assert_eq!(cmd.duty[1], 0.0);
    assert_eq!(cmd.limited, limited_bit(0) | limited_bit(1));
}

#[test]
fn a_stuck_reading_is_caught_and_ambient_idle_is_not() {
    let mut sup = supervisor(true);
    // Wire 4 is asked for full duty but its reading never changes; the other
    // wires idle at ambient with zero duty and equally constant readings;
    // wire 5 holds 0.3 at exactly its equilibrium for that duty.
    let steady_c = 25.0 + 0.3 * 135.0;
    let mut duty = [0.0; SMA_COUNT];
    duty[4] = 1.0;
    duty[5] = 0.3;
    let mut temps = [25.0; SMA_COUNT];
    temps[5] = steady_c;
    let mut first_flagged = None;
    for k in 0..100u64 {
        let now = k * 10 * MS;
        let cmd = sup.gate(&sample(k, now, temps), Some(&request(duty)), now);
        if cmd.faults != 0 {
            // Only wire 4, as implausible (the envelope) or frozen.
            assert_eq!(
                cmd.faults & !(FAULT_TEMP_IMPLAUSIBLE | FAULT_TEMP_FROZEN),
                fault_wire_bit(4),
                "step {k}"
            );
            assert_eq!(cmd.duty[4], 0.0, "step {k}");
            first_flagged.get_or_insert(k);
        } else {
            assert!(first_flagged.is_none(), "step {k}: wire 4 trusted again");
            assert!(cmd.duty[4] > 0.9, "step {k}: {}", cmd.duty[4]);
        }
        assert_eq!(cmd.duty[5], 0.3, "step {k}");
    }
    // Full duty from 25 C heats the coolest plant of the model ~0.45 C per
    // sample: the stuck reading leaves the envelope within a few samples
    // and stays out for DISTRUST_AFTER_S.
    let k = first_flagged.expect("the stuck reading is caught");
    assert!(k <= 10, "caught only at step {k}");
    // A changed reading that still disagrees does not re-enable the wire.
    temps[4] = 25.25;
    let cmd = sup.gate(
        &sample(101, 1_010 * MS, temps),
        Some(&request(duty)),
        1_010 * MS,
    );
    assert_eq!(cmd.faults, fault_wire_bit(4) | FAULT_TEMP_IMPLAUSIBLE);
    assert_eq!(cmd.duty[4], 0.0);
}

#[test]
fn the_frozen_detector_uses_the_issued_duty_not_the_request() {
    // Disarmed: every issued duty is zero whatever is requested, so a wire
    // idling at ambient is never frozen, even asked for full duty.
    let mut sup = supervisor(false);
    for k in 0..200u64 {
        let now = k * 10 * MS;
        let cmd = sup.gate(
            &sample(k, now, [25.0; SMA_COUNT]),
            Some(&request([1.0; SMA_COUNT])),
            now,
        );
        assert_eq!(cmd.faults, FAULT_DISARMED, "step {k}");
    }
}

#[test]
fn ambient_idle_for_a_long_time_is_never_flagged() {
    let mut sup = supervisor(true);
    for k in 0..2_000u64 {
        let now = k * 10 * MS;
        let cmd = sup.gate(
            &sample(k, now, [25.0; SMA_COUNT]),
            Some(&request([0.0; SMA_COUNT])),
            now,
        );
        assert_eq!(cmd.faults, 0, "step {k}");
    }
}

#[test]
fn disarm_and_a_latched_estop() {
    let s = sample(1, 0, [30.0; SMA_COUNT]);
    let req = request([0.5; SMA_COUNT]);
    let mut sup = supervisor(false);
    assert!(!sup.is_armed());
    let cmd = sup.gate(&s, Some(&req), 0);
    assert_eq!((cmd.duty, cmd.faults), ([0.0; SMA_COUNT], FAULT_DISARMED));

    sup.arm();
    assert!(sup.is_armed());
    assert_eq!(sup.gate(&s, Some(&req), 0).duty, [0.5; SMA_COUNT]);

    sup.estop();
    assert!(!sup.is_armed() && sup.is_estopped());
    for _ in 0..3 {
        let cmd = sup.gate(&s, Some(&req), 0);
        assert_eq!(cmd.duty, [0.0; SMA_COUNT]);
        assert_eq!(cmd.faults, FAULT_ESTOP | FAULT_DISARMED);
    }
    // Disarming does not clear the latch; only arm() does.
    sup.disarm();
    assert_eq!(
        sup.gate(&s, Some(&req), 0).faults,
        FAULT_ESTOP | FAULT_DISARMED
    );
    sup.arm();
    assert!(sup.is_armed() && !sup.is_estopped());
    let cmd = sup.gate(&s, Some(&req), 0);
    assert_eq!((cmd.duty, cmd.faults), ([0.5; SMA_COUNT], 0));

    sup.disarm();
    assert_eq!(sup.gate(&s, Some(&req), 0).faults, FAULT_DISARMED);
}

#[test]
fn limited_bits_mark_the_wires_cut_to_their_bound() {
    let mut sup = supervisor(true);
    let mut temps = [30.0; SMA_COUNT];
    temps[4] = 89.0; // near T_max: u_max ~ 0.59
    temps[9] = 89.0;
    let mut duty = [0.5; SMA_COUNT];
    duty[4] = 1.0;
    duty[9] = 0.2; // below its bound: passes
    let cmd = sup.gate(&sample(1, 0, temps), Some(&request(duty)), 0);
    assert_eq!(cmd.limited, limited_bit(4));
    assert_eq!(cmd.faults, 0);
    let bound = exact_bound(&sup, 4);
    assert!(bound > 0.3 && bound < 0.9, "{bound}");
    assert_eq!(cmd.duty[4], cmd.u_max[4]);
    assert!(f64::from(cmd.duty[4]) <= bound);
    assert!(bound - f64::from(cmd.duty[4]) < 1e-7);
    assert_eq!(cmd.duty[9], 0.2);
}

#[test]
fn requests_that_are_not_duties() {
    let mut sup = supervisor(true);
    let duty = [
        f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        -0.5,
        1e9,
        1.5,
        0.25,
        0.0,
        1.0,
        -0.0,
    ];
    let cmd = sup.gate(&sample(1, 0, [30.0; SMA_COUNT]), Some(&request(duty)), 0);
    assert_eq!(
        cmd.duty,
        [0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.25, 0.0, 1.0, 0.0]
    );
    assert_eq!(
        cmd.faults,
        FAULT_REQUEST_NON_FINITE | FAULT_REQUEST_OUT_OF_RANGE
    );
    // What was asked is echoed bit for bit.
    let bits = |a: [f32; SMA_COUNT]| a.map(f32::to_bits);
    assert_eq!(bits(cmd.requested), bits(duty));
    // u_max is ~7.1 at 30 C: 1e9 was cut by the bound, 1.5 only by the clamp.
    assert_eq!(cmd.limited, limited_bit(4));

    let cmd = sup.gate(
        &sample(2, 0, [30.0; SMA_COUNT]),
        Some(&request([0.5; SMA_COUNT])),
        0,
    );
    assert_eq!(cmd.faults, 0, "request faults do not stick");
}

#[test]
fn the_bound_is_never_rounded_up() {
    // Readings near T_max, each on a fresh supervisor; count those whose
    // bound f32 rounding would raise.
    let mut checked = 0;
    for k in 0..2_000 {
        let t = 85.0f32 + k as f32 * 0.0025;
        let mut sup = supervisor(true);
        let cmd = sup.gate(
            &sample(k, 0, [t; SMA_COUNT]),
            Some(&request([1.0; SMA_COUNT])),
            0,
        );
        let bound = exact_bound(&sup, 0);
        assert!(f64::from(cmd.u_max[0]) <= bound, "t {t}");
        assert!(f64::from(cmd.duty[0]) <= bound, "t {t}");
        if f64::from(bound as f32) > bound && (0.0..1.0).contains(&bound) {
            assert_eq!(cmd.u_max[0], (bound as f32).next_down(), "t {t}");
            checked += 1;
        }
    }
    assert!(
        checked > 100,
        "only {checked} readings exercised the rounding"
    );
}

/// docs/ARCHITECTURE.md section 4: at the bound `e(k+1) = (1 - gamma) a1 e(k)` with
/// `e = T - T_max`. The paper writes this error map as `gamma A`; the algebra
/// of u_max gives `(1 - gamma) a1`, which is what is checked here.
#[test]
fn the_closed_loop_at_the_bound_contracts_at_one_minus_gamma_a1() {
    let limits = SupervisorLimits::default();
    let h = horton().rediscretize(limits.bound_horizon_s());
    let rate = (1.0 - limits.gamma) * h.a1;
    // The pure math, applying u_max itself.
    let mut t = 40.0;
    for _ in 0..40 {
        let next = h.step(t, u_max(&h, limits.t_max_c, limits.gamma, t));
        let (e, e_next) = (t - limits.t_max_c, next - limits.t_max_c);
        assert!(
            (e_next - rate * e).abs() <= 1e-9 * e.abs().max(1e-6),
            "{e} -> {e_next}"
        );
        t = next;
    }
    assert!((t - limits.t_max_c).abs() < 50.0 * rate.powi(40));

    // Through the gate, on the exact model: a full-duty request from
    // 88.5 C, where u_max < 1, so the bound alone sets the duty; the wire
    // approaches T_max from below and never passes it.
    let mut sup = supervisor(true);
    let m = horton();
    let mut t = 88.5f64;
    for k in 0..200u64 {
        let now = k * 10 * MS;
        let cmd = sup.gate(
            &sample(k, now, [t as f32; SMA_COUNT]),
            Some(&request([1.0; SMA_COUNT])),
            now,
        );
        assert_eq!(
            cmd.limited,
            (1 << SMA_COUNT) - 1,
            "step {k}: {cmd:?} {:?}",
            sup.state()
        );
        t = m.step(t, f64::from(cmd.duty[0]));
        assert!(t <= limits.t_max_c, "step {k}: {t}");
    }
    assert!(t > limits.t_max_c - 0.5, "settled at {t}");
}

#[test]
fn a_configuration_that_fails_verify_is_refused() {
    let mut models = [horton(); SMA_COUNT];
    models[4] = ThermalModel::from_physical(3.0, 95.2, 160.0, 0.01);
    let report = Supervisor::new(models, SupervisorLimits::default(), true).unwrap_err();
    assert_eq!(
        report.failures(),
        vec!["wire 4 (L3+): condition 4 (ambient equilibrium 95.2 C >= T_max 90.0 C)"]
    );
    let limits = SupervisorLimits {
        gamma: 1.0,
        ..SupervisorLimits::default()
    };
    assert!(Supervisor::new([horton(); SMA_COUNT], limits, true).is_err());
}

#[test]
fn the_margin_lowers_the_bound() {
    let limits = SupervisorLimits {
        margin_c: 5.0,
        ..SupervisorLimits::default()
    };
    let mut sup = Supervisor::new([horton(); SMA_COUNT], limits, true).unwrap();
    let cmd = sup.gate(
        &sample(1, 0, [85.0; SMA_COUNT]),
        Some(&request([1.0; SMA_COUNT])),
        0,
    );
    let h = sup.models()[0];
    // 85 C is the bound now: the duty keeps it there, not at 90 C.
    assert!(h.step(85.0, f64::from(cmd.duty[0])) <= 85.0);
    assert!(cmd.duty[0] > 0.3, "{}", cmd.duty[0]);
}
