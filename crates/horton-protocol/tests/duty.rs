//! Duties are rounded down, never up; fixed-point readings convert safely.

use horton_protocol::{
    DUTY_FULL_SCALE, FIXED_INVALID, alpha_deg_to_fixed, counts_to_duty, duty_to_counts,
    fixed_to_f32, temp_c_to_fixed,
};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(4096))]

    #[test]
    fn duty_to_counts_is_the_floor(u in 0.0f32..=1.0) {
        let c = duty_to_counts(u);
        let exact = u as f64 * DUTY_FULL_SCALE as f64; // exact in f64
        prop_assert!(c as f64 <= exact, "rounded up: {} -> {}", u, c);
        prop_assert!(c as f64 + 1.0 > exact, "rounded down too far: {} -> {}", u, c);
        prop_assert!(counts_to_duty(c) <= u);
    }

    #[test]
    fn any_f32_gives_counts_in_range_and_never_more_duty(bits in any::<u32>()) {
        let u = f32::from_bits(bits);
        let c = duty_to_counts(u);
        prop_assert!(c <= DUTY_FULL_SCALE);
        if u.is_nan() || u <= 0.0 {
            prop_assert_eq!(c, 0);
        } else {
            prop_assert!(counts_to_duty(c) <= u);
        }
        if u >= 1.0 {
            prop_assert_eq!(c, DUTY_FULL_SCALE);
        }
    }

    #[test]
    fn duty_to_counts_is_monotone(a in 0.0f32..=1.0, b in 0.0f32..=1.0) {
        let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
        prop_assert!(duty_to_counts(lo) <= duty_to_counts(hi));
    }

    #[test]
    fn fixed_point_never_panics_and_keeps_nan(bits in any::<u32>()) {
        let x = f32::from_bits(bits);
        let t = temp_c_to_fixed(x);
        let a = alpha_deg_to_fixed(x);
        prop_assert_eq!(x.is_nan(), t == FIXED_INVALID);
        prop_assert_eq!(fixed_to_f32(t).is_nan(), x.is_nan());
        if !x.is_finite() {
            prop_assert_eq!(a, FIXED_INVALID);
        }
        if x.is_finite() && x.abs() <= 327.67 {
            prop_assert!((fixed_to_f32(t) as f64 - x as f64).abs() <= 0.005 + 1e-4);
            prop_assert!((fixed_to_f32(a) as f64 - x as f64).abs() <= 0.005 + 1e-4);
        }
    }
}
