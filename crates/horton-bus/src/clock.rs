//! CLOCK_MONOTONIC nanoseconds: the time base of every sample's `stamp_ns`,
//! shared by all processes on the machine (Rust's `Instant` is opaque).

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
