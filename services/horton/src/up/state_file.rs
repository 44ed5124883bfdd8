//! The running launcher's view of its services, as a small JSON file at
//! `<run dir>/services.json` (`horton_bus::run_state::run_dir`), rewritten atomically every
//! second and on every change. `horton ps` reads it; `horton kill` takes pids
//! from it. One launcher per namespace, so the path is per namespace.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ServiceRow {
    pub name: String,
    pub pid: Option<u32>,
    pub state: String,
    pub restarts: u32,
    pub uptime_s: f64,
    pub last_exit: Option<String>,
    /// The process's start time (`/proc/<pid>/stat` field 22, clock ticks
    /// since boot): `horton kill` checks the pid is still this process.
    #[serde(default)]
    pub start_time: Option<u64>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct LauncherState {
    pub launcher_pid: u32,
    pub namespace: String,
    pub log_dir: String,
    pub services: Vec<ServiceRow>,
}

/// The namespace's run-state directory (`horton_bus::run_state`).
pub fn dir(namespace: &str) -> std::io::Result<PathBuf> {
    horton_bus::run_state::run_dir(namespace)
}

pub fn path(namespace: &str) -> std::io::Result<PathBuf> {
    Ok(dir(namespace)?.join("services.json"))
}

pub fn write(state: &LauncherState) -> std::io::Result<()> {
    let dir = horton_bus::run_state::create_run_dir(&state.namespace)?;
    let tmp = dir.join(format!("services.json.{}", std::process::id()));
    std::fs::write(
        &tmp,
        serde_json::to_vec_pretty(state).expect("state serialises"),
    )?;
    std::fs::rename(tmp, dir.join("services.json"))
}

pub fn remove(namespace: &str) {
    if let Ok(dir) = dir(namespace) {
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// The state of the launcher running `namespace`, if one is running.
pub fn read(namespace: &str) -> Result<LauncherState, String> {
    let p = path(namespace).map_err(|e| e.to_string())?;
    let text = std::fs::read_to_string(&p).map_err(|_| {
        format!(
            "no horton up is running in namespace {namespace} (no {})",
            p.display()
        )
    })?;
    let state: LauncherState =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", p.display()))?;
    // A launcher killed with SIGKILL leaves its file behind: check it lives.
    if unsafe { libc::kill(state.launcher_pid as libc::pid_t, 0) } != 0 {
        return Err(format!(
            "the horton up of namespace {namespace} (pid {}) is gone",
            state.launcher_pid
        ));
    }
    Ok(state)
}

/// Start time of process `pid` in clock ticks since boot (field 22 of
/// `/proc/<pid>/stat`), `None` when there is no such process. A recycled pid
/// has another start time.
pub fn process_start_time(pid: u32) -> Option<u64> {
    proc_stat_field(pid, 22)?.parse().ok()
}

/// Field `field` (3 or later, numbered as in proc(5): 3 the state, 4 the
/// parent pid, 22 the start time) of `/proc/<pid>/stat`, `None` when there
/// is no such process.
pub fn proc_stat_field(pid: u32, field: usize) -> Option<String> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) is in parentheses and may hold spaces.
    let after_name = stat.rsplit_once(')')?.1;
    after_name
        .split_whitespace()
        .nth(field.checked_sub(3)?)
        .map(str::to_string)
}
