//! Integrator windup against a saturating first-order plant, measured.
//!
//! Plant: `angle' = (GAIN * mu_applied - angle) / TAU`, integrated exactly
//! over each control step, so with `|mu| <= 1` it can reach at most GAIN.

use horton_control::{AntiWindupSource, Piaw, PiawGains, PoseController};
use horton_msgs::LIMB_COUNT;

const DT_S: f64 = 0.01;
const GAIN_DEG: f64 = 20.0;
const TAU_S: f64 = 1.0;

fn plant_step(angle: f64, mu_applied: f64) -> f64 {
    let target = GAIN_DEG * mu_applied;
    target + (angle - target) * (-DT_S / TAU_S).exp()
}

#[derive(Debug)]
struct Run {
    /// Largest integral term `|K_I dt S|` while the setpoint is out of reach.
    peak_integral: f64,
    /// Time after the release until the angle first comes within 1 deg of
    /// the new setpoint.
    recover_s: f64,
    /// Largest excursion past the new setpoint, on the far side from where
    /// the angle was at the release.
    overshoot_deg: f64,
    /// Time after the release until the angle stays within 1 deg of it.
    settle_s: f64,
    /// Integral of |angle - setpoint| after the release (deg s).
    iae_deg_s: f64,
}

/// `hold_s` at `hold_sp`, out of reach (beyond GAIN, or beyond the cut),
/// then `after_s` at `release_sp` with no cut. `cut` limits the applied
/// input during the hold (1.0 = no cut); `report` feeds the applied input
/// back to the controller.
fn run(
    k_a: f64,
    hold_sp: f64,
    release_sp: f64,
    cut: f64,
    report: bool,
    hold_s: f64,
    after_s: f64,
) -> Run {
    let mut c = Piaw::new(
        PiawGains {
            k_p: 0.05,
            k_i: 0.05,
            k_a,
        },
        DT_S,
    );
    let mut angle = 0.0;
    let hold_n = (hold_s / DT_S) as usize;
    let after_n = (after_s / DT_S) as usize;
    let mut peak_integral = 0.0f64;
    let mut side = 0.0;
    let mut recover = None;
    let mut overshoot_deg = 0.0f64;
    let mut last_outside = 0usize;
    let mut iae_deg_s = 0.0;
    for k in 0..hold_n + after_n {
        let holding = k < hold_n;
        if k == hold_n {
            side = (angle - release_sp).signum();
        }
        let sp = if holding { hold_sp } else { release_sp };
        let mu = c.step(sp - angle).mu;
        let applied = if holding { mu.clamp(-cut, cut) } else { mu };
        if report {
            c.report_applied(applied);
        }
        angle = plant_step(angle, applied);
        if holding {
            peak_integral = peak_integral.max(c.integral_term().abs());
            continue;
        }
        let after = k - hold_n + 1;
        let off = angle - release_sp;
        iae_deg_s += off.abs() * DT_S;
        overshoot_deg = overshoot_deg.max(-off * side);
        if off.abs() <= 1.0 {
            recover.get_or_insert(after);
        } else {
            last_outside = after;
        }
    }
    assert!(last_outside < after_n, "never settled: {angle}");
    Run {
        peak_integral,
        recover_s: recover.expect("never recovered") as f64 * DT_S,
        overshoot_deg,
        settle_s: last_outside as f64 * DT_S,
        iae_deg_s,
    }
}

#[test]
fn anti_windup_winds_up_less_and_recovers_faster() {
    // 20 s asking for 30 deg (GAIN is 20), then 10 deg.
    let without = run(0.0, 30.0, 10.0, 1.0, false, 20.0, 60.0);
    let with = run(20.0, 30.0, 10.0, 1.0, false, 20.0, 60.0);
    println!("K_A = 0:  {without:?}");
    println!("K_A = 20: {with:?}");
    assert!(with.peak_integral < 0.5 * without.peak_integral);
    assert!(with.recover_s < 0.5 * without.recover_s);
    // Coming down from the bound neither run passes below 10 deg; the
    // wound-up one stays high instead, which the IAE shows.
    assert!(with.overshoot_deg <= without.overshoot_deg + 1e-6);
    assert!(with.iae_deg_s < 0.2 * without.iae_deg_s);
    assert!(with.settle_s < 0.5 * without.settle_s);
}

#[test]
fn applied_duty_feedback_winds_up_less_under_a_cut() {
    // A supervisor-like cut holds the applied input at 0.3 (6 deg) for 20 s
    // while the controller asks for 18 deg (sat(eta) = 1); then the cut
    // lifts and 18 deg is reachable.
    let own = run(20.0, 18.0, 18.0, 0.3, false, 20.0, 60.0);
    let applied = run(20.0, 18.0, 18.0, 0.3, true, 20.0, 60.0);
    println!("own saturation: {own:?}");
    println!("applied duty:   {applied:?}");
    assert!(applied.peak_integral < 0.7 * own.peak_integral);
    assert!(applied.overshoot_deg < own.overshoot_deg);
    // Without K_A the source makes no difference: the term is multiplied by 0.
    let own0 = run(0.0, 18.0, 18.0, 0.3, false, 20.0, 200.0);
    let applied0 = run(0.0, 18.0, 18.0, 0.3, true, 20.0, 200.0);
    println!("K_A = 0, either source: {own0:?}");
    assert_eq!(own0.peak_integral, applied0.peak_integral);
    assert!(applied.peak_integral < 0.2 * own0.peak_integral);
}

#[test]
fn applied_duty_through_the_pose_controller_matches_the_scalar_one() {
    // The same cut, fed as ten duties: the pose controller must read
    // duty[2j] - duty[2j+1] and wind up exactly as the scalar controller.
    let g = PiawGains {
        k_p: 0.05,
        k_i: 0.05,
        k_a: 20.0,
    };
    let mut pose = PoseController::new([g; LIMB_COUNT], DT_S, AntiWindupSource::AppliedDuty);
    let mut own = PoseController::new([g; LIMB_COUNT], DT_S, AntiWindupSource::OwnSaturation);
    let mut scalar = Piaw::new(g, DT_S);
    let mut angle = [0.0f64; LIMB_COUNT];
    let mut angle_own = [0.0f64; LIMB_COUNT];
    // L1 up, L2 down: both directions of the cut.
    let sp = [18.0f32, -18.0, 0.0, 0.0, 0.0];
    for _ in 0..2000 {
        let a32 = angle.map(|a| a as f32);
        let mut duty = pose.step(&sp, &a32, [true; LIMB_COUNT]);
        let mu_s = scalar.step(f64::from(sp[0]) - f64::from(a32[0])).mu;
        duty.iter_mut().for_each(|d| *d = d.min(0.3));
        pose.report_applied(&duty);
        scalar.report_applied(mu_s.min(0.3));
        for j in 0..LIMB_COUNT {
            angle[j] = plant_step(
                angle[j],
                f64::from(duty[2 * j]) - f64::from(duty[2 * j + 1]),
            );
        }
        let mut d_own = own.step(&sp, &angle_own.map(|a| a as f32), [true; LIMB_COUNT]);
        d_own.iter_mut().for_each(|d| *d = d.min(0.3));
        own.report_applied(&d_own);
        for j in 0..LIMB_COUNT {
            angle_own[j] = plant_step(
                angle_own[j],
                f64::from(d_own[2 * j]) - f64::from(d_own[2 * j + 1]),
            );
        }
    }
    let (p, s) = (pose.limb(0).integral_term(), scalar.integral_term());
    println!(
        "L1 integral: pose {p:.4}, scalar {s:.4}; own saturation {:.4}",
        own.limb(0).integral_term()
    );
    // f32 angles in the pose controller: allow their rounding.
    assert!((p - s).abs() < 1e-3 * s.abs().max(1.0));
    assert!(pose.limb(0).integral_term() < own.limb(0).integral_term());
    assert!(
        pose.limb(1).integral_term() > own.limb(1).integral_term(),
        "mirror image for the - wire"
    );
}
