//! One limb's scalar PIAW controller: the paper's recurrence
//!
//! ```text
//! eta(k) = K_P e(k) + K_I dt * sum_{tau=0}^{k-1} [ e(tau) + K_A (mu(tau-1) - eta(tau-1)) ]
//! mu(k)  = sat(eta(k)),  sat clamps to [-1, 1]
//! ```
//!
//! with `e = setpoint - angle`. The paper writes the error as
//! `delta = theta - theta_bar` (angle minus setpoint); `e = -delta`, so the
//! gains here are the paper's gains with the sign flipped and are positive
//! for a plant where more `mu` bends toward +angle.
//!
//! # Index structure, as a state machine
//!
//! Write `S(k) = sum_{tau=0}^{k-1} [...]` (so `S(0) = 0`). Step `k`:
//! 1. `eta(k) = K_P e(k) + K_I dt S(k)`, using only the sum of *previous*
//!    steps: the current error enters through `K_P` alone.
//! 2. `S(k+1) = S(k) + e(k) + K_A (mu_fb(k-1) - eta(k-1))`. The anti-windup
//!    term of the `tau = k` summand is one step older than the error: it
//!    uses the previous step's `mu` and `eta`, with `mu(-1) = eta(-1) = 0`.
//! 3. Remember `eta(k)` and `mu(k) = sat(eta(k))` for step `k+1`.
//!
//! `mu_fb(k-1)` is `sat(eta(k-1))` (the paper), or the input that was really
//! applied at step `k-1` when one was reported with [`Piaw::report_applied`]
//! between steps `k-1` and `k` (a supervisor's cut). The one-step lag in the
//! paper's formula is exactly what makes the applied value usable: it is
//! known by the time step `k` runs.

/// Gains of one limb. `K_P`, `K_I` in units of 1/deg and 1/(deg s) for an
/// error in degrees; `K_A` in degrees per unit of `eta` (it scales the
/// saturation excess back into the error's units). `K_A = 0` disables
/// anti-windup, as in the paper's experiment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PiawGains {
    pub k_p: f64,
    pub k_i: f64,
    pub k_a: f64,
}

impl PiawGains {
    /// Every gain finite and non-negative.
    pub fn is_valid(&self) -> bool {
        [self.k_p, self.k_i, self.k_a]
            .iter()
            .all(|g| g.is_finite() && *g >= 0.0)
    }
}

/// The saturation `sat(eta)`: clamp to [-1, 1]. NaN gives 0, so that an
/// undefined command never heats a wire.
pub fn sat(eta: f64) -> f64 {
    if eta.is_nan() {
        0.0
    } else {
        eta.clamp(-1.0, 1.0)
    }
}

/// What one step produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PiawOutput {
    /// The unsaturated command `eta(k)`.
    pub eta: f64,
    /// `mu(k) = sat(eta(k))`, in [-1, 1].
    pub mu: f64,
}

/// One limb's PIAW state. See the module docs for the exact recurrence.
#[derive(Debug, Clone, PartialEq)]
pub struct Piaw {
    gains: PiawGains,
    dt_s: f64,
    /// `S(k)`: the sum over previous steps (not yet multiplied by `K_I dt`).
    sum: f64,
    /// `eta(k-1)`, `mu(k-1)`; 0 before the first step (`eta(-1) = mu(-1) = 0`).
    prev_eta: f64,
    prev_mu: f64,
    /// The applied input reported for step `k-1`, consumed by step `k`.
    applied_prev: Option<f64>,
    /// Whether a step has run since construction or reset (a report before
    /// the first step has no step to belong to and is dropped).
    stepped: bool,
}

impl Piaw {
    /// # Panics
    /// If a gain is negative or not finite, or `dt_s` is not a positive
    /// finite number (the config layer validates both first).
    pub fn new(gains: PiawGains, dt_s: f64) -> Self {
        assert!(
            gains.is_valid(),
            "PIAW gains must be finite and >= 0: {gains:?}"
        );
        assert!(
            dt_s.is_finite() && dt_s > 0.0,
            "PIAW dt_s must be > 0: {dt_s}"
        );
        Self {
            gains,
            dt_s,
            sum: 0.0,
            prev_eta: 0.0,
            prev_mu: 0.0,
            applied_prev: None,
            stepped: false,
        }
    }

    pub fn gains(&self) -> PiawGains {
        self.gains
    }

    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// Step `k` with error `e(k) = setpoint - angle`.
    ///
    /// A non-finite error gives `mu = 0` and leaves the state untouched (as
    /// [`Piaw::skip`]).
    pub fn step(&mut self, error: f64) -> PiawOutput {
        if !error.is_finite() {
            self.skip();
            return PiawOutput { eta: 0.0, mu: 0.0 };
        }
        let g = self.gains;
        let eta = g.k_p * error + g.k_i * self.dt_s * self.sum;
        let mu = sat(eta);
        let mu_fb = self.applied_prev.take().unwrap_or(self.prev_mu);
        let next = self.sum + error + g.k_a * (mu_fb - self.prev_eta);
        // Never let an overflow poison the state for good.
        if next.is_finite() {
            self.sum = next;
        }
        self.prev_eta = if eta.is_finite() { eta } else { mu };
        self.prev_mu = mu;
        self.stepped = true;
        PiawOutput { eta, mu }
    }

    /// A step with no valid measurement: the output is 0 (the caller drives
    /// no wire) and the state is frozen, as if the step had not happened.
    /// A pending applied-duty report is dropped, and so is the next one
    /// (it would describe this step's zero output, not a PIAW step).
    pub fn skip(&mut self) {
        self.applied_prev = None;
        self.stepped = false;
    }

    /// Report the input really applied at the step that just ran (e.g.
    /// `duty[2j] - duty[2j+1]` of the supervisor's `SafeCommand`). The next
    /// step uses it as `mu_fb` in the anti-windup term instead of its own
    /// `sat(eta)`. Dropped if no step ran since the last report, reset or
    /// skip, or if it is not finite; clamped to [-1, 1].
    pub fn report_applied(&mut self, mu_applied: f64) {
        if self.stepped && mu_applied.is_finite() {
            self.applied_prev = Some(mu_applied.clamp(-1.0, 1.0));
        }
    }

    /// `S(k)`, the sum the next step will use (without `K_I dt`).
    pub fn sum(&self) -> f64 {
        self.sum
    }

    /// The integral term the next step will add: `K_I dt S(k)`.
    pub fn integral_term(&self) -> f64 {
        self.gains.k_i * self.dt_s * self.sum
    }

    /// Back to the initial state: `S = 0`, `mu(-1) = eta(-1) = 0`.
    pub fn reset(&mut self) {
        *self = Self::new(self.gains, self.dt_s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const G: PiawGains = PiawGains {
        k_p: 2.0,
        k_i: 0.5,
        k_a: 0.25,
    };

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    /// By hand, K_P = 2, K_I = 0.5, K_A = 0.25, dt = 0.1 (K_I dt = 0.05),
    /// errors 1, 0.5, 0.2, 0:
    /// k=0: S=0, eta=2, mu=1; S(1) = 1 + 0.25 (0 - 0) = 1
    /// k=1: eta = 1 + 0.05 = 1.05, mu=1; S(2) = 1 + 0.5 + 0.25 (1 - 2) = 1.25
    /// k=2: eta = 0.4 + 0.0625 = 0.4625; S(3) = 1.25 + 0.2 + 0.25 (1 - 1.05) = 1.4375
    /// k=3: eta = 0 + 0.071875
    #[test]
    fn matches_the_hand_computed_example() {
        let mut c = Piaw::new(G, 0.1);
        let out: Vec<PiawOutput> = [1.0, 0.5, 0.2, 0.0].iter().map(|&e| c.step(e)).collect();
        let eta: Vec<f64> = out.iter().map(|o| o.eta).collect();
        let mu: Vec<f64> = out.iter().map(|o| o.mu).collect();
        for (got, want) in eta.iter().zip([2.0, 1.05, 0.4625, 0.071875]) {
            assert!(close(*got, want), "eta {eta:?}");
        }
        for (got, want) in mu.iter().zip([1.0, 1.0, 0.4625, 0.071875]) {
            assert!(close(*got, want), "mu {mu:?}");
        }
        // S(4) = 1.4375 + 0 + 0.25 (0.4625 - 0.4625) = 1.4375
        assert!(close(c.sum(), 1.4375));
    }

    /// Same, with an applied input of 0.3 reported after step 0:
    /// S(2) = 1 + 0.5 + 0.25 (0.3 - 2) = 1.075; eta(2) = 0.4 + 0.05 * 1.075.
    /// Step 2 has no report, so it falls back to its own mu(1) = 1.
    #[test]
    fn applied_report_replaces_mu_one_step_later_only() {
        let mut c = Piaw::new(G, 0.1);
        c.step(1.0);
        c.report_applied(0.3);
        let o1 = c.step(0.5);
        assert!(close(o1.eta, 1.05), "the report must not touch eta(1)");
        assert!(close(c.sum(), 1.075));
        let o2 = c.step(0.2);
        assert!(close(o2.eta, 0.4 + 0.05 * 1.075));
        // S(3) = 1.075 + 0.2 + 0.25 (sat(1.05) - 1.05) = 1.2625
        assert!(close(c.sum(), 1.2625));
    }

    #[test]
    fn report_before_first_step_or_after_skip_is_dropped() {
        let mut a = Piaw::new(G, 0.1);
        let mut b = Piaw::new(G, 0.1);
        a.report_applied(-1.0);
        for e in [1.0, 0.5, 0.2] {
            assert_eq!(a.step(e), b.step(e));
        }
        a.skip();
        b.skip();
        a.report_applied(0.0);
        assert_eq!(a.step(0.3), b.step(0.3));
        assert_eq!(a.step(0.3), b.step(0.3));
        assert_eq!(a, b);
    }

    #[test]
    fn skip_freezes_the_state() {
        let mut c = Piaw::new(G, 0.1);
        c.step(1.0);
        c.step(0.5);
        let before = c.sum();
        c.skip();
        c.skip();
        assert_eq!(c.sum(), before);
        let o = c.step(f64::NAN);
        assert_eq!(o, PiawOutput { eta: 0.0, mu: 0.0 });
        assert_eq!(c.sum(), before);
        // The next real step uses eta(1), mu(1) as if nothing happened.
        let mut d = Piaw::new(G, 0.1);
        d.step(1.0);
        d.step(0.5);
        assert_eq!(c.step(0.2), d.step(0.2));
    }

    #[test]
    fn reset_returns_to_the_initial_state() {
        let mut c = Piaw::new(G, 0.1);
        let first = c.step(1.0);
        c.step(-3.0);
        c.report_applied(0.1);
        c.reset();
        assert_eq!(c.sum(), 0.0);
        assert_eq!(c.step(1.0), first);
    }

    #[test]
    fn sat_clamps_and_maps_nan_to_zero() {
        assert_eq!(sat(3.0), 1.0);
        assert_eq!(sat(-3.0), -1.0);
        assert_eq!(sat(0.25), 0.25);
        assert_eq!(sat(f64::NAN), 0.0);
        assert_eq!(sat(f64::NEG_INFINITY), -1.0);
    }

    proptest! {
        #[test]
        fn mu_stays_in_unit_range(
            k_p in 0.0f64..100.0,
            k_i in 0.0f64..100.0,
            k_a in 0.0f64..100.0,
            dt in 1e-4f64..1.0,
            errors in prop::collection::vec(
                prop_oneof![-1e4f64..1e4, Just(f64::NAN), Just(f64::INFINITY), Just(-1e300)],
                1..200),
            reports in prop::collection::vec(prop_oneof![-2.0f64..2.0, Just(f64::NAN)], 200),
        ) {
            let mut c = Piaw::new(PiawGains { k_p, k_i, k_a }, dt);
            for (i, e) in errors.iter().enumerate() {
                let o = c.step(*e);
                prop_assert!((-1.0..=1.0).contains(&o.mu), "mu {} eta {}", o.mu, o.eta);
                if e.is_finite() && o.eta.is_finite() {
                    prop_assert_eq!(o.mu, o.eta.clamp(-1.0, 1.0));
                }
                if i % 3 == 0 {
                    c.report_applied(reports[i]);
                }
                prop_assert!(c.sum().is_finite());
            }
        }
    }
}
