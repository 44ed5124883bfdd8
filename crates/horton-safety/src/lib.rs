//! The safety supervisor's math (docs/ARCHITECTURE.md sections 4 and 5), pure: no bus,
//! no OS.
//!
//! - [`model`]: the per-wire thermal model and its exact rediscretization.
//! - [`bound`]: `u_max`, the supervisor's limits, rounding toward safety.
//! - [`gate`]: the [`Supervisor`], the one place that builds a `SafeCommand`.
//! - [`verify`](mod@verify): conditions 1-5 and the S_invariance check, as a report.
//! - [`fit`](mod@fit): least-squares calibration of a wire's model.

pub mod bound;
pub mod fit;
mod frozen;
pub mod gate;
pub mod model;
pub mod verify;

pub use bound::{SupervisorLimits, f32_at_most, u_max};
pub use fit::{FitError, MAX_CONDITION_NUMBER, MIN_WINDOWS, fit};
pub use gate::Supervisor;
pub use model::ThermalModel;
pub use verify::{
    Check, InvarianceCheck, VerifyReport, WireReport, check_invariance, closed_loop_error_map,
    verify,
};
