//! `{:.N}` for the ground truth's floats, byte for byte, without the
//! general formatter: a 130-s lockstep run writes 3.4 million of them, and
//! `core::fmt`'s exact mode (Grisu, then Dragon for the hard cases) was the
//! simulator's largest cost (docs/ARCHITECTURE.md section 11).
//!
//! A finite double is `m * 2^e` exactly; `m * 10^N * 2^e` rounded half to
//! even is what `{:.N}` prints. For the magnitudes the truth holds that
//! product fits a u128, so the rounding is exact integer arithmetic; any
//! other value (huge, NaN, infinite) goes to `core::fmt`.

use std::fmt::Write as _;

/// The largest N handled here (10^N * 2^53 must fit well inside a u128).
const MAX_DECIMALS: usize = 12;

/// Appends `v` as `format!("{v:.decimals$}")` would.
pub fn push_fixed(out: &mut String, v: f64, decimals: usize) {
    match fixed_digits(v, decimals) {
        Some((negative, scaled)) => {
            if negative {
                out.push('-');
            }
            let pow = 10u128.pow(decimals as u32);
            let (int, frac) = (scaled / pow, scaled % pow);
            push_digits(out, int, 1);
            if decimals > 0 {
                out.push('.');
                push_digits(out, frac, decimals);
            }
        }
        None => {
            let _ = write!(out, "{v:.decimals$}");
        }
    }
}

/// Appends `n` in decimal, zero-padded to at least `width` digits.
fn push_digits(out: &mut String, n: u128, width: usize) {
    let mut digits = [0u8; 40];
    let mut len = 0;
    // u64 division where it fits (almost always): u128's is a library call.
    let mut rest = n;
    while rest > u128::from(u64::MAX) {
        digits[len] = b'0' + (rest % 10) as u8;
        rest /= 10;
        len += 1;
    }
    let mut small = rest as u64;
    while small > 0 || len < width {
        digits[len] = b'0' + (small % 10) as u8;
        small /= 10;
        len += 1;
    }
    for &d in digits[..len].iter().rev() {
        out.push(d as char);
    }
}

/// The sign and `|v| * 10^decimals` rounded half to even, when exact in a u128.
fn fixed_digits(v: f64, decimals: usize) -> Option<(bool, u128)> {
    if !v.is_finite() || decimals > MAX_DECIMALS {
        return None;
    }
    let bits = v.to_bits();
    let negative = bits >> 63 != 0;
    let exp_bits = ((bits >> 52) & 0x7ff) as i32;
    let frac_bits = bits & ((1u64 << 52) - 1);
    // v = mantissa * 2^exp exactly.
    let (mantissa, exp) = if exp_bits == 0 {
        (frac_bits, -1074)
    } else {
        (frac_bits | (1u64 << 52), exp_bits - 1075)
    };
    let product = u128::from(mantissa) * 10u128.pow(decimals as u32);
    let scaled = if exp >= 0 {
        // An integer: exact if the shift keeps every bit.
        if exp > 20 {
            return None;
        }
        product << exp
    } else {
        let shift = (-exp) as u32;
        if shift >= 127 {
            // Below 2^-127 * product: rounds to 0 (product < 2^94).
            0
        } else {
            let q = product >> shift;
            let r = product & ((1u128 << shift) - 1);
            let half = 1u128 << (shift - 1);
            if r > half || (r == half && q & 1 == 1) {
                q + 1
            } else {
                q
            }
        }
    };
    Some((negative, scaled))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn check(v: f64, decimals: usize) {
        let mut s = String::new();
        push_fixed(&mut s, v, decimals);
        assert_eq!(s, format!("{v:.decimals$}"), "{v:e} at {decimals} decimals");
    }

    #[test]
    fn matches_core_fmt_on_ties_edges_and_random_values() {
        for v in [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.5,
            1.5,
            2.5,
            -2.5,
            0.00005,
            0.00015,
            0.00025,
            -0.00005,
            -0.00001,
            89.99995,
            90.00005,
            1e-320,
            -1e-320,
            5e-324,
            1e15,
            123_456_789.123_456_79,
            4503599627370496.5,
            1e30,
            f64::MAX,
            f64::MIN_POSITIVE,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ] {
            for d in [0, 1, 4, 6, 12, 13] {
                check(v, d);
            }
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..200_000 {
            // Exact ties at 4 and 6 decimals: k/2^n and k * 10^-d + half a unit.
            let tie = (rng.random_range(0..2_000_000i64) as f64 + 0.5) / 10_000.0;
            check(tie, 4);
            check(rng.random_range(-200.0..400.0), 4);
            check(rng.random_range(0.0..1.0e4), 6);
            check(rng.random_range(-1.0e-3..1.0e-3), 4);
            check(rng.random_range(0..1u64 << 20) as f64 / 1024.0, 4);
            check(f64::from_bits(rng.random::<u64>()), 4);
        }
    }
}
