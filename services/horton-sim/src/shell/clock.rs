//! CLOCK_MONOTONIC, the time base every Horton process shares (the same call
//! as horton-bus's, so that the robot does not link the bus). In a lockstep
//! run it is the virtual clock this simulator moves (crates/horton-lockstep).

/// Now, in CLOCK_MONOTONIC nanoseconds (the lockstep clock in a lockstep run).
pub fn monotonic_ns() -> u64 {
    horton_lockstep::now_ns()
}

/// The lockstep run's clock, if this is one (`$HORTON_LOCKSTEP_CLOCK`).
pub fn lockstep() -> Option<&'static horton_lockstep::Clock> {
    horton_lockstep::global()
}

/// Set by the launcher (horton-bus's `RUN_START_ENV`): the run's start, so
/// that a restarted simulator keeps the run's timeline.
pub const RUN_START_ENV: &str = "HORTON_RUN_START_NS";

/// The run's start: `$HORTON_RUN_START_NS` when set, else `default_ns`.
pub fn run_start_ns(default_ns: u64) -> u64 {
    std::env::var(RUN_START_ENV)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default_ns)
}
