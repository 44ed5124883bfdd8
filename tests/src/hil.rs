//! What the firmware tests read off horton-hil's log
//! (services/horton-hil/src/run.rs writes these lines).

/// The line horton-hil prints when the firmware zeroed the outputs itself
/// (its hold, horizon, caps or backstop), not at the host's asking.
pub const OUTPUTS_ZEROED: &str = "outputs zeroed by the firmware";

/// How long after the last valid command's last byte the firmware zeroed
/// the outputs, in ms of the MCU clock, from an [`OUTPUTS_ZEROED`] line.
pub fn zeroed_after_ms(line: &str) -> f64 {
    line.split("firmware ")
        .nth(1)
        .and_then(|s| s.split(" ms").next())
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or_else(|| panic!("cannot read the time from: {line}"))
}
