//! The pose controller for all five limbs: one [`Piaw`] per limb and the
//! antagonistic mapping onto the ten wires.

use horton_msgs::{LIMB_COUNT, SMA_COUNT};

use crate::mapping::{antagonistic, applied_mu};
use crate::piaw::{Piaw, PiawGains};

/// Which input the anti-windup term `K_A (mu_fb - eta)` compares `eta` with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AntiWindupSource {
    /// The paper's form: the controller's own `sat(eta)`.
    OwnSaturation,
    /// The net input really applied to the limb's wires,
    /// `duty[2j] - duty[2j+1]` of the supervisor's `SafeCommand`, reported
    /// with [`PoseController::report_applied`]. A supervisor cut then does
    /// not wind the integrator up. Without a report for the last step the
    /// limb falls back to its own saturation. Has no effect when `K_A = 0`.
    AppliedDuty,
}

/// PIAW control of the five limbs.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseController {
    limbs: [Piaw; LIMB_COUNT],
    anti_windup: AntiWindupSource,
}

impl PoseController {
    /// # Panics
    /// As [`Piaw::new`]: on a negative or non-finite gain or a `dt_s` that is
    /// not positive and finite.
    pub fn new(gains: [PiawGains; LIMB_COUNT], dt_s: f64, anti_windup: AntiWindupSource) -> Self {
        Self {
            limbs: gains.map(|g| Piaw::new(g, dt_s)),
            anti_windup,
        }
    }

    /// One control step: the ten wire duties for this sample.
    ///
    /// The error of limb j is `setpoint_deg[j] - angle_deg[j]`. A limb whose
    /// angle is not valid (or whose angle or setpoint is not finite) gets
    /// both wires 0 and its integrator is frozen ([`Piaw::skip`]).
    pub fn step(
        &mut self,
        setpoint_deg: &[f32; LIMB_COUNT],
        angle_deg: &[f32; LIMB_COUNT],
        angle_valid: [bool; LIMB_COUNT],
    ) -> [f32; SMA_COUNT] {
        let mut mu = [0.0f32; LIMB_COUNT];
        for (j, limb) in self.limbs.iter_mut().enumerate() {
            let error = f64::from(setpoint_deg[j]) - f64::from(angle_deg[j]);
            if angle_valid[j] && error.is_finite() {
                mu[j] = limb.step(error).mu as f32;
            } else {
                limb.skip();
            }
        }
        antagonistic(&mu)
    }

    /// Report the duties really applied for the step that just ran (the
    /// `duty` of the `SafeCommand` answering the same sensor sample). The
    /// caller should pass only the command whose `sensor_seq` matches the
    /// sample of the last `step`; a late one belongs to no step. Ignored
    /// under [`AntiWindupSource::OwnSaturation`]; a limb with a non-finite
    /// duty keeps its own saturation.
    pub fn report_applied(&mut self, duty: &[f32; SMA_COUNT]) {
        if self.anti_windup != AntiWindupSource::AppliedDuty {
            return;
        }
        for (j, limb) in self.limbs.iter_mut().enumerate() {
            if let Some(m) = applied_mu(duty, j) {
                limb.report_applied(m);
            }
        }
    }

    /// Every limb back to its initial state.
    pub fn reset(&mut self) {
        self.limbs.iter_mut().for_each(Piaw::reset);
    }

    pub fn anti_windup(&self) -> AntiWindupSource {
        self.anti_windup
    }

    /// Limb j's controller, for diagnostics (its integral).
    pub fn limb(&self, limb: usize) -> &Piaw {
        &self.limbs[limb]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: PiawGains = PiawGains {
        k_p: 0.05,
        k_i: 0.1,
        k_a: 10.0,
    };

    fn ctl(src: AntiWindupSource) -> PoseController {
        PoseController::new([G; LIMB_COUNT], 0.01, src)
    }

    #[test]
    fn error_sign_drives_the_matching_wire() {
        let mut c = ctl(AntiWindupSource::OwnSaturation);
        // L1 below its setpoint: + wire. L2 above: - wire. L3 exact: none.
        let d = c.step(
            &[10.0, -10.0, 5.0, 30.0, 0.0],
            &[0.0, 0.0, 5.0, 0.0, 0.0],
            [true; LIMB_COUNT],
        );
        assert_eq!(d[0], 0.5);
        assert_eq!(d[1], 0.0);
        assert_eq!(d[2], 0.0);
        assert_eq!(d[3], 0.5);
        assert_eq!((d[4], d[5]), (0.0, 0.0));
        assert_eq!((d[6], d[7]), (1.0, 0.0), "saturated at 1");
    }

    #[test]
    fn invalid_angle_zeroes_the_limb_and_freezes_its_integral() {
        let mut c = ctl(AntiWindupSource::OwnSaturation);
        let sp = [10.0; LIMB_COUNT];
        let ang = [0.0; LIMB_COUNT];
        c.step(&sp, &ang, [true; LIMB_COUNT]);
        let sum_l2 = c.limb(1).sum();
        let mut valid = [true; LIMB_COUNT];
        valid[1] = false;
        let mut nan_angle = ang;
        nan_angle[2] = f32::NAN;
        for _ in 0..50 {
            let d = c.step(&sp, &nan_angle, valid);
            assert_eq!((d[2], d[3]), (0.0, 0.0), "invalid angle: L2 wires off");
            assert_eq!((d[4], d[5]), (0.0, 0.0), "NaN angle: L3 wires off");
            assert!(d[0] > 0.0, "valid limbs keep working");
        }
        assert_eq!(c.limb(1).sum(), sum_l2);
        assert!(c.limb(0).sum() > sum_l2);
    }

    #[test]
    fn applied_report_is_ignored_under_own_saturation() {
        let sp = [20.0; LIMB_COUNT];
        let ang = [0.0; LIMB_COUNT];
        let mut own = ctl(AntiWindupSource::OwnSaturation);
        let mut app = ctl(AntiWindupSource::AppliedDuty);
        let mut own_ref = ctl(AntiWindupSource::OwnSaturation);
        let cut = [0.3, 0.0, 0.3, 0.0, 0.3, 0.0, 0.3, 0.0, 0.3, 0.0];
        for _ in 0..100 {
            own.step(&sp, &ang, [true; LIMB_COUNT]);
            app.step(&sp, &ang, [true; LIMB_COUNT]);
            own_ref.step(&sp, &ang, [true; LIMB_COUNT]);
            own.report_applied(&cut);
            app.report_applied(&cut);
        }
        assert_eq!(own, own_ref);
        assert!(app.limb(0).sum() < own.limb(0).sum());
    }

    #[test]
    fn reset_clears_every_limb() {
        let mut c = ctl(AntiWindupSource::AppliedDuty);
        let first = c.step(&[5.0; LIMB_COUNT], &[0.0; LIMB_COUNT], [true; LIMB_COUNT]);
        c.step(&[5.0; LIMB_COUNT], &[0.0; LIMB_COUNT], [true; LIMB_COUNT]);
        c.reset();
        assert!((0..LIMB_COUNT).all(|j| c.limb(j).sum() == 0.0));
        assert_eq!(
            c.step(&[5.0; LIMB_COUNT], &[0.0; LIMB_COUNT], [true; LIMB_COUNT]),
            first
        );
    }
}
