//! Fixed-point fields of the frames: duties as counts, temperatures and
//! angles as centi-units.

/// Duty counts of a fully-on wire: a duty u travels as `floor(u * 10000)`.
///
/// 10000 (0.01 % steps) is finer than any PWM the Mega's timers run at a
/// usable frequency, and fits a `u16`. The firmware maps counts to its own
/// PWM resolution by rounding down again: `pwm = counts * TOP / 10000` in
/// integer arithmetic, so the applied duty never exceeds the gated one.
pub const DUTY_FULL_SCALE: u16 = 10_000;

/// Fixed-point marker for an invalid (NaN) temperature or angle.
pub const FIXED_INVALID: i16 = i16::MIN;

/// Fixed-point units per degree (C for temperatures, angle for angles).
pub const CENTI_PER_UNIT: f32 = 100.0;

/// Largest magnitude a valid fixed-point value holds, in centi-units.
const FIXED_MAX: i16 = i16::MAX;

/// Duty in [0, 1] to counts, rounded down (never up) so that quantisation can
/// never exceed the supervisor's `u_max`. NaN and negatives give 0, anything
/// above 1 (including +inf) gives `DUTY_FULL_SCALE`.
pub fn duty_to_counts(u: f32) -> u16 {
    if u.is_nan() || u <= 0.0 {
        return 0;
    }
    if u >= 1.0 {
        return DUTY_FULL_SCALE;
    }
    // In f64 the product is exact (24 + 14 significant bits), so the floor is
    // the true floor; in f32 the product could round up onto an integer.
    (u as f64 * DUTY_FULL_SCALE as f64).floor() as u16
}

/// Counts to a duty. `counts_to_duty(duty_to_counts(u)) <= u` for every
/// `u >= 0`: the quotient is correctly rounded and rounding is monotone, so it
/// cannot pass the f32 `u` that the count was floored from. Counts above full
/// scale (which the decoder refuses) give 1.
pub fn counts_to_duty(counts: u16) -> f32 {
    counts.min(DUTY_FULL_SCALE) as f32 / DUTY_FULL_SCALE as f32
}

/// Temperature (C) to centi-degrees, rounded to nearest (error <= 0.005 C,
/// far below a thermocouple's resolution). NaN gives `FIXED_INVALID`; values
/// beyond +-327.67 C (infinities included) saturate to +-327.67 C, which is
/// outside any sensor range the supervisor accepts, so it still zeroes the
/// wire while saying "very hot" rather than "unknown".
pub fn temp_c_to_fixed(t_c: f32) -> i16 {
    if t_c.is_nan() {
        return FIXED_INVALID;
    }
    let c = (t_c as f64 * CENTI_PER_UNIT as f64).round();
    c.clamp(-(FIXED_MAX as f64), FIXED_MAX as f64) as i16
}

/// Bend-sensor tip angle (deg) to centi-degrees, rounded to nearest. NaN,
/// infinities and values beyond +-327.67 deg give `FIXED_INVALID`: no bend
/// sensor reads that, and a saturated angle would be a plausible lie that the
/// controller acts on.
pub fn alpha_deg_to_fixed(alpha_deg: f32) -> i16 {
    if !alpha_deg.is_finite() {
        return FIXED_INVALID;
    }
    let c = (alpha_deg as f64 * CENTI_PER_UNIT as f64).round();
    if c.abs() > FIXED_MAX as f64 {
        return FIXED_INVALID;
    }
    c as i16
}

/// Centi-units to units; `FIXED_INVALID` gives NaN. Exact inverse of the two
/// conversions above on their image (`x_to_fixed(fixed_to_f32(c)) == c`).
pub fn fixed_to_f32(c: i16) -> f32 {
    if c == FIXED_INVALID {
        f32::NAN
    } else {
        c as f32 / CENTI_PER_UNIT
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn duty_edges() {
        assert_eq!(duty_to_counts(f32::NAN), 0);
        assert_eq!(duty_to_counts(-0.0), 0);
        assert_eq!(duty_to_counts(-1e9), 0);
        assert_eq!(duty_to_counts(f32::NEG_INFINITY), 0);
        assert_eq!(duty_to_counts(1.0), DUTY_FULL_SCALE);
        assert_eq!(duty_to_counts(1e9), DUTY_FULL_SCALE);
        assert_eq!(duty_to_counts(f32::INFINITY), DUTY_FULL_SCALE);
        assert_eq!(duty_to_counts(0.5), 5000);
        assert_eq!(duty_to_counts(0.99999), 9999);
        assert_eq!(duty_to_counts(9.999e-5), 0);
        // The f32 nearest to 0.3 is 0.30000001192...: 3000 counts, not 3001.
        assert_eq!(duty_to_counts(0.3), 3000);
        assert_eq!(counts_to_duty(0), 0.0);
        assert_eq!(counts_to_duty(DUTY_FULL_SCALE), 1.0);
        assert_eq!(counts_to_duty(u16::MAX), 1.0);
    }

    #[test]
    fn duty_just_below_every_step_is_not_rounded_up() {
        // For each step k, the largest f32 strictly below k / 10000 must give
        // k - 1 counts. For many k the f32 product `u * 10000.0` rounds up to
        // exactly k, which a floor in f32 would keep: count those to show the
        // test exercises that trap.
        let mut f32_product_rounds_up = 0;
        for k in 1..=DUTY_FULL_SCALE {
            let mut u = k as f32 / DUTY_FULL_SCALE as f32;
            while u as f64 * DUTY_FULL_SCALE as f64 >= k as f64 {
                u = f32::from_bits(u.to_bits() - 1);
            }
            assert_eq!(duty_to_counts(u), k - 1, "u = {u:e}");
            assert!(counts_to_duty(duty_to_counts(u)) <= u);
            if (u * DUTY_FULL_SCALE as f32).floor() == k as f32 {
                f32_product_rounds_up += 1;
            }
        }
        assert!(f32_product_rounds_up > 1000, "{f32_product_rounds_up}");
    }

    #[test]
    fn temperature_edges() {
        assert_eq!(temp_c_to_fixed(f32::NAN), FIXED_INVALID);
        assert_eq!(temp_c_to_fixed(25.0), 2500);
        assert_eq!(temp_c_to_fixed(-12.345), -1235);
        assert_eq!(temp_c_to_fixed(0.004), 0);
        assert_eq!(temp_c_to_fixed(1000.0), i16::MAX);
        assert_eq!(temp_c_to_fixed(f32::INFINITY), i16::MAX);
        assert_eq!(temp_c_to_fixed(-400.0), -i16::MAX);
        assert_eq!(temp_c_to_fixed(f32::NEG_INFINITY), -i16::MAX);
        assert!(fixed_to_f32(FIXED_INVALID).is_nan());
        assert_eq!(fixed_to_f32(2500), 25.0);
    }

    #[test]
    fn angle_edges() {
        assert_eq!(alpha_deg_to_fixed(f32::NAN), FIXED_INVALID);
        assert_eq!(alpha_deg_to_fixed(f32::INFINITY), FIXED_INVALID);
        assert_eq!(alpha_deg_to_fixed(327.67), i16::MAX);
        assert_eq!(alpha_deg_to_fixed(327.68), FIXED_INVALID);
        assert_eq!(alpha_deg_to_fixed(-327.67), -i16::MAX);
        assert_eq!(alpha_deg_to_fixed(-327.68), FIXED_INVALID);
        assert_eq!(alpha_deg_to_fixed(-45.5), -4550);
    }

    #[test]
    fn fixed_round_trip_is_exact_for_every_code() {
        for c in (i16::MIN + 1)..=i16::MAX {
            assert_eq!(temp_c_to_fixed(fixed_to_f32(c)), c);
            assert_eq!(alpha_deg_to_fixed(fixed_to_f32(c)), c);
        }
    }
}
