//! The safety supervisor's math (docs/ARCHITECTURE.md sections 4 and 5), pure: no bus,
//! no OS.
//!
//! - [`model`]: the per-wire thermal model and its exact rediscretization.
//! - [`uncertainty`]: the declared uncertainty, the box of true plants per
//!   wire and its extreme flows.
//! - [`bound`]: `u_max` and its robust form, the supervisor's limits,
//!   rounding toward safety.
//! - `envelope`: the sensor-trust monitor (envelope of the true temperature).
//! - `rest`: the ten thermocouples checked against each other at rest.
//! - [`conservatism`](mod@conservatism): what the uncertainty costs, measured
//!   in closed loop on the nominal plant.
//! - [`gate`]: the [`Supervisor`], the one place that builds a `SafeCommand`.
//! - [`verify`](mod@verify): conditions 1-5 and the S_invariance check, as a report.
//! - [`fit`](mod@fit): least-squares calibration of a wire's model.

pub mod bound;
pub mod conservatism;
mod envelope;
pub mod fit;
mod frozen;
pub mod gate;
pub mod model;
mod rest;
pub mod uncertainty;
pub mod verify;

pub use bound::{SupervisorLimits, f32_at_most, robust_u_max, u_max};
pub use conservatism::{WireConservatism, conservatism};
pub use envelope::{DISTRUST_AFTER_S, REPEAT_MEMORY, TIMING_SLACK_S, TRUST_AGAIN_AFTER_S};
pub use fit::{FitError, MAX_CONDITION_NUMBER, MIN_WINDOWS, fit};
pub use gate::Supervisor;
pub use model::ThermalModel;
pub use rest::{REST_FLAT_C, REST_MIN_WIRES, REST_UNPOWERED_S, REST_WINDOW_S};
pub use uncertainty::{Uncertainty, WireBox};
pub use verify::{
    Check, InvarianceCheck, VerifyReport, WireReport, check_invariance, closed_loop_error_map,
    verify,
};
