//! What `[supervisor.uncertainty]` the fits support: per wire, how far the
//! true heating rate, time constant and ambient may be from the fitted model
//! given the data; for the config, the largest over the wires.
//!
//! Per parameter, the half-width is
//! `CONFIDENCE_SIGMAS` x its standard deviation from the residuals (see
//! [`crate::fit::WireFit`]) + the largest shift when any one held run is
//! left out of the fit. The first term is the noise's share; the second is
//! the data's own disagreement with the first-order model (a lag transient,
//! a duty applied late, a wire that is not first order shows up there and
//! nowhere else). The ambient adds the declared `reading_c`: a constant
//! thermocouple offset within it shifts the fitted ambient one for one and
//! no fit can see it. Rounded up, never down.

use crate::fit::WireFit;

/// Standard deviations counted in the half-width.
pub const CONFIDENCE_SIGMAS: f64 = 3.0;

/// The box one wire's fit supports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxNeed {
    pub a2_rel: f64,
    pub tau_rel: f64,
    pub ambient_c: f64,
}

/// Rounds `x` up to a multiple of `step`.
fn ceil_to(x: f64, step: f64) -> f64 {
    (x / step - 1e-9).ceil() * step
}

impl BoxNeed {
    /// The box `fit` supports, with the declared `reading_c`.
    pub fn of(fit: &WireFit, reading_c: f64) -> BoxNeed {
        let k = CONFIDENCE_SIGMAS;
        BoxNeed {
            a2_rel: ceil_to(k * fit.sigma_rate_rel + fit.leave_one_out_rate_rel, 0.001),
            tau_rel: ceil_to(k * fit.sigma_tau_rel + fit.leave_one_out_tau_rel, 0.001),
            ambient_c: ceil_to(
                k * fit.sigma_ambient_c + fit.leave_one_out_ambient_c + reading_c,
                0.01,
            ),
        }
    }

    /// The larger of two boxes, key by key.
    pub fn max(self, other: BoxNeed) -> BoxNeed {
        BoxNeed {
            a2_rel: self.a2_rel.max(other.a2_rel),
            tau_rel: self.tau_rel.max(other.tau_rel),
            ambient_c: self.ambient_c.max(other.ambient_c),
        }
    }
}

/// The box the new config declares: the largest any calibrated wire needs,
/// and, while some wire keeps its old model, at least the old box (it is
/// still all that is known about that wire: the box is one for every wire).
pub fn declared(needs: &[BoxNeed], old: BoxNeed, every_wire_calibrated: bool) -> BoxNeed {
    let start = if every_wire_calibrated {
        BoxNeed {
            a2_rel: 0.0,
            tau_rel: 0.0,
            ambient_c: 0.0,
        }
    } else {
        old
    };
    needs.iter().fold(start, |acc, n| acc.max(*n))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_is_up() {
        assert_eq!(ceil_to(0.0201, 0.001), 0.021);
        assert!((ceil_to(0.02, 0.001) - 0.02).abs() < 1e-12);
        assert!((ceil_to(0.611, 0.01) - 0.62).abs() < 1e-12);
    }

    #[test]
    fn the_old_box_stays_while_a_wire_is_uncalibrated() {
        let old = BoxNeed {
            a2_rel: 0.3,
            tau_rel: 0.3,
            ambient_c: 4.0,
        };
        let new = BoxNeed {
            a2_rel: 0.02,
            tau_rel: 0.04,
            ambient_c: 0.8,
        };
        assert_eq!(declared(&[new], old, false), old);
        assert_eq!(declared(&[new], old, true), new);
        let wide = BoxNeed { a2_rel: 0.5, ..new };
        assert_eq!(declared(&[new, wide], old, false).a2_rel, 0.5);
    }
}
