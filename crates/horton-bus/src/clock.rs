//! CLOCK_MONOTONIC nanoseconds: the time base of every sample's `stamp_ns`,
//! shared by all processes on the machine (Rust's `Instant` is opaque).
//! In a lockstep run (`$HORTON_LOCKSTEP_CLOCK` set by `horton up --lockstep`)
//! it is the simulator's virtual clock instead (crates/horton-lockstep).

/// Now, in CLOCK_MONOTONIC nanoseconds (the lockstep clock in a lockstep run).
pub fn monotonic_ns() -> u64 {
    horton_lockstep::now_ns()
}

/// The environment variable holding the run's start (CLOCK_MONOTONIC ns), so
/// that a restarted trajectory player or simulator keeps the run's timeline.
pub const RUN_START_ENV: &str = "HORTON_RUN_START_NS";

/// The run's start: `$HORTON_RUN_START_NS` when the launcher set it, else now.
pub fn run_start_ns() -> u64 {
    std::env::var(RUN_START_ENV)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(monotonic_ns)
}
