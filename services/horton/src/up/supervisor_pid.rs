//! Tells the driver which process is the supervisor: after every spawn of
//! the supervisor, its pid goes to the run state (`horton_bus::run_state`),
//! and the driver obeys `safe_cmd` only from a publisher that process created.

/// Records `pid` if `service` is the supervisor. A failure is reported and
/// costs only control (the driver then sends zeros), never safety.
pub fn on_spawn(service: &str, namespace: &str, pid: u32) {
    if service != "supervisor" {
        return;
    }
    if let Err(e) = horton_bus::run_state::write_supervisor_pid(namespace, pid) {
        eprintln!(
            "horton: cannot record the supervisor's pid: {e}; the driver will send only zeros"
        );
    }
}
