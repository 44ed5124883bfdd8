//! How far an SMA wire has transformed (0 = cold martensite, 1 = fully
//! austenite and contracted), as a smooth function of its temperature.
//!
//! A logistic curve around the transition stands in for the alloy's
//! hysteretic transformation; hysteresis is left out because the pose
//! controller closes the loop on the angle anyway.

/// `act(T) = 1 / (1 + exp(-(T - t_transition_c) / transition_width_c))`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Activation {
    /// Temperature at half activation.
    pub t_transition_c: f64,
    /// Logistic scale: 10% to 90% of the stroke spans `4.39 x` this.
    pub transition_width_c: f64,
}

impl Activation {
    pub fn is_valid(&self) -> bool {
        self.t_transition_c.is_finite()
            && self.transition_width_c.is_finite()
            && self.transition_width_c > 0.0
    }

    /// Activation in [0, 1] at `t_c`; increasing in `t_c`.
    pub fn at(&self, t_c: f64) -> f64 {
        let x = (t_c - self.t_transition_c) / self.transition_width_c;
        1.0 / (1.0 + (-x).exp())
    }

    /// The temperature at which the activation is `act` (in (0, 1)).
    pub fn temperature_c(&self, act: f64) -> f64 {
        self.t_transition_c + self.transition_width_c * (act / (1.0 - act)).ln()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn logistic_shape() {
        let a = Activation {
            t_transition_c: 75.0,
            transition_width_c: 5.0,
        };
        assert_eq!(a.at(75.0), 0.5);
        assert!(a.at(25.0) < 1e-4);
        assert!(a.at(160.0) > 0.9999);
        assert!(a.at(80.0) > a.at(79.0));
        assert!((a.temperature_c(a.at(83.0)) - 83.0).abs() < 1e-9);
        // 10%..90% span is 2 ln 9 widths.
        let span = a.temperature_c(0.9) - a.temperature_c(0.1);
        assert!((span - 2.0 * 9f64.ln() * 5.0).abs() < 1e-9);
    }
}
