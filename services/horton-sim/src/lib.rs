//! The simulated Horton robot: the far end of the serial link.
//!
//! The binary (`src/main.rs`) is a thin shell: a pseudo-terminal, the clock,
//! the ground-truth file. Everything it decides is here, pure and tested:
//!
//! - [`robot`]: the firmware's behaviour around the true plant (frames,
//!   hold, timing of events), driven by the time the shell passes in;
//! - [`params`]: the config's true plant and the simulator's settings;
//! - [`hold`]: the command hold (zero every output after `hold_ms`);
//! - [`onboard`]: protocol 2's own bound (the model frame's caps);
//! - [`faults`]: line corruption, command delays, thermocouple faults;
//! - [`truth`]: the ground-truth CSV's format, and its reader for tests
//!   ([`fixed`]: its numbers, printed fast and exactly as `{:.N}` would);
//! - [`serial`]: the time bytes take on the link (baud, USB latency);
//! - [`link`], [`report`]: what the shell prints about the link;
//! - [`lockstep`]: whether the host has answered (a lockstep run).

pub mod faults;
pub mod fixed;
pub mod hold;
pub mod link;
pub mod lockstep;
pub mod onboard;
pub mod params;
pub mod report;
pub mod robot;
pub mod serial;
pub mod truth;

pub use params::{RobotSettings, plant_params};
pub use robot::{Outbox, Robot, RobotCounters};
