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

/// The firmware's last counters line in horton-hil's log (its `horton_stats`,
/// "horton-hil: firmware: boots ...", services/horton-hil/src/run.rs).
pub fn last_counters(log: &str) -> &str {
    log.lines()
        .rev()
        .find(|l| l.contains("firmware: boots"))
        .unwrap_or_else(|| panic!("no firmware counters in:\n{log}"))
}

/// The number after `key ` in the firmware's last counters line.
pub fn counter(log: &str, key: &str) -> u64 {
    let line = last_counters(log);
    line.split(&format!("{key} "))
        .nth(1)
        .and_then(|s| s.split([',', ';', ' ', ')']).next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no number after '{key}' in: {line}"))
}
