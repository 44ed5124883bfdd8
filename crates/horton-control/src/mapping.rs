//! The antagonistic mapping of one limb input `mu_j` onto its two wires
//! (paper section III): positive `mu` drives the `+` wire `2j`, negative the
//! `-` wire `2j+1`; never both.

use horton_msgs::{LIMB_COUNT, SMA_COUNT, minus_wire, plus_wire};

/// `(v_plus, v_minus)` for one limb's `mu`.
///
/// `mu >= 0` gives `(mu, 0)`, `mu < 0` gives `(0, -mu)`. `mu` is clamped to
/// [-1, 1] first, so the duties always lie in [0, 1]; a NaN gives `(0, 0)`
/// (an undefined request must not heat anything).
pub fn antagonistic_pair(mu: f32) -> (f32, f32) {
    if mu.is_nan() {
        return (0.0, 0.0);
    }
    let mu = mu.clamp(-1.0, 1.0);
    // Three branches so that -0.0 maps to (0, 0), not to a duty of -0.0.
    if mu > 0.0 {
        (mu, 0.0)
    } else if mu < 0.0 {
        (0.0, -mu)
    } else {
        (0.0, 0.0)
    }
}

/// The ten wire duties for the five limb inputs.
pub fn antagonistic(mu: &[f32; LIMB_COUNT]) -> [f32; SMA_COUNT] {
    let mut duty = [0.0; SMA_COUNT];
    for (limb, &m) in mu.iter().enumerate() {
        let (plus, minus) = antagonistic_pair(m);
        duty[plus_wire(limb)] = plus;
        duty[minus_wire(limb)] = minus;
    }
    duty
}

/// The limb input that ten applied duties amount to: `duty[2j] - duty[2j+1]`.
///
/// This is the inverse of the mapping for duties it produced, and the net
/// effort for duties a supervisor cut. `None` when either duty is not
/// finite (nothing trustworthy was reported).
pub fn applied_mu(duty: &[f32; SMA_COUNT], limb: usize) -> Option<f64> {
    let plus = duty[plus_wire(limb)];
    let minus = duty[minus_wire(limb)];
    if plus.is_finite() && minus.is_finite() {
        Some((f64::from(plus) - f64::from(minus)).clamp(-1.0, 1.0))
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn sign_selects_the_wire() {
        assert_eq!(antagonistic_pair(0.4), (0.4, 0.0));
        assert_eq!(antagonistic_pair(-0.25), (0.0, 0.25));
        assert_eq!(antagonistic_pair(0.0), (0.0, 0.0));
        assert_eq!(antagonistic_pair(f32::NAN), (0.0, 0.0));
        assert_eq!(antagonistic_pair(7.0), (1.0, 0.0));
        assert_eq!(antagonistic_pair(f32::NEG_INFINITY), (0.0, 1.0));
        let d = antagonistic(&[0.5, -0.5, 0.0, 1.0, -1.0]);
        assert_eq!(d, [0.5, 0.0, 0.0, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn applied_mu_inverts_the_mapping_and_rejects_nan() {
        let d = antagonistic(&[0.5, -0.25, 0.0, 1.0, -1.0]);
        let back: Vec<f64> = (0..LIMB_COUNT)
            .map(|j| applied_mu(&d, j).unwrap())
            .collect();
        assert_eq!(back, vec![0.5, -0.25, 0.0, 1.0, -1.0]);
        let mut d = d;
        d[3] = f32::NAN;
        assert_eq!(applied_mu(&d, 1), None);
        assert_eq!(applied_mu(&d, 0), Some(0.5));
    }

    fn any_f32() -> impl Strategy<Value = f32> {
        prop_oneof![
            -2.0f32..2.0,
            any::<f32>(),
            Just(f32::NAN),
            Just(f32::INFINITY),
            Just(f32::NEG_INFINITY),
            Just(-0.0f32),
        ]
    }

    proptest! {
        #[test]
        fn never_both_wires_and_always_in_unit_range(mu in prop::array::uniform5(any_f32())) {
            let d = antagonistic(&mu);
            for limb in 0..LIMB_COUNT {
                let (p, m) = (d[plus_wire(limb)], d[minus_wire(limb)]);
                prop_assert!(p == 0.0 || m == 0.0, "limb {limb}: both wires {p} {m}");
                prop_assert!((0.0..=1.0).contains(&p) && (0.0..=1.0).contains(&m));
                if mu[limb].is_finite() && mu[limb].abs() <= 1.0 {
                    // Inside the range the mapping is lossless.
                    prop_assert_eq!(p - m, mu[limb]);
                }
            }
        }
    }
}
