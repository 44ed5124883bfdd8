//! PIAW pose control for Horton (paper section III, "Pose Controller").
//!
//! One scalar proportional-integral controller with anti-windup ([`Piaw`])
//! per limb computes `mu_j` in [-1, 1]; [`antagonistic`] maps it onto the
//! limb's two wires. [`PoseController`] runs all five limbs on a sample.
//!
//! Pure: no OS, no bus. The service shell feeds it `SensorSample`s and
//! `Setpoint`s and publishes the duties as a `PoseCommand`. The setpoints'
//! side lives here too: [`Trajectory`] (what a setpoint holds) and
//! [`PublishGrid`] (when the player publishes one).

mod mapping;
mod piaw;
mod pose;
mod publish_grid;
mod trajectory;

pub use mapping::{antagonistic, antagonistic_pair, applied_mu};
pub use piaw::{Piaw, PiawGains, PiawOutput, sat};
pub use pose::{AntiWindupSource, PoseController};
pub use publish_grid::{CATCH_UP_NS, PublishGrid};
pub use trajectory::{Trajectory, Waypoint};
