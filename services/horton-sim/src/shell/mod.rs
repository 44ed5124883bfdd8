//! The simulator's contact with the OS: clock, signals, pseudo-terminal,
//! ground-truth file. No decisions here; those are in the library.

pub mod clock;
pub mod pty;
pub mod signals;
pub mod truth_file;
