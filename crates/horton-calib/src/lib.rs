//! Per-wire calibration, pure (time and readings passed in):
//! - [`schedule`]: the excitation, a state machine that says what duty to
//!   ask for now, when a wire is done and when it has cooled down;
//! - [`fit`]: one wire's model from its readings and the applied duties;
//! - [`uncertainty`]: the `[supervisor.uncertainty]` the fits support;
//! - [`write`]: the config with the new models and box, comments kept (and
//!   the simulated robot's mismatch restated against the new models).
//!
//! `horton calibrate` (services/horton/src/calibrate/) is the shell.

pub mod fit;
pub mod schedule;
pub mod uncertainty;
pub mod write;

pub use fit::{FitError, FitOptions, Physical, WireFit, WireSeries, fit_wire};
pub use schedule::{Event, Excitation, ExcitationPlan, Output, Phase, Step};
pub use uncertainty::{BoxNeed, declared};
pub use write::{SimMismatch, restated_sim, updated_config};
