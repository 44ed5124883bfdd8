//! CLOCK_MONOTONIC, the time base every Horton process shares (the same call
//! as horton-bus's, copied so that the robot does not link the bus).

/// Now, in CLOCK_MONOTONIC nanoseconds.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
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
