//! The simulated Horton's physics: ten SMA wires heated by PWM duty, five
//! soft limbs bent by the difference of their two wires' activation.
//!
//! Pure: no OS, no clock. The simulator service calls [`Plant::step`] with
//! the duty the robot holds and the simulated time, and reads the state
//! back; [`Sensors`] turns it into (optionally noisy) sensor readings.
//!
//! - [`thermal`]: each wire's `T(k+1) = a1 T(k) + a2 u(k) + a3`, integrated
//!   exactly over any step.
//! - [`activation`]: the alloy's fraction of transformation, a logistic
//!   function of temperature.
//! - [`params`]: the true plant, with [`PlantParams::horton_default`].
//! - [`push`]: scripted external pushes.
//! - [`plant`]: the integration.
//! - [`sensors`]: thermocouples (lagged bead, truncated noise, quantisation,
//!   offset, detached) and bend sensors, seeded.

pub mod activation;
pub mod params;
pub mod plant;
pub mod push;
pub mod sensors;
pub mod thermal;

pub use activation::Activation;
pub use params::{LimbParams, PlantParams, PlantParamsError, WireParams};
pub use plant::{Plant, clamp_duty};
pub use push::{Push, push_offset_deg};
pub use sensors::{
    Measurement, NOISE_TRUNCATION_SIGMA, SensorModel, Sensors, Thermocouple, ThermocoupleCondition,
    floor_to_step,
};
pub use thermal::WireThermal;
