//! Run state shared by the launcher and the services of one namespace, under
//! `/tmp/horton-run/<namespace>/` (where the launcher keeps `services.json`).
//!
//! `supervisor.pid` names the supervisor the launcher started: the driver
//! obeys `safe_cmd` samples only from a publisher created by that process
//! (see [`crate::Origin`]). The launcher writes it right after each spawn of
//! the supervisor, before the new process can have created its publisher.

use std::path::PathBuf;

/// The directory of `namespace`'s run state.
pub fn run_dir(namespace: &str) -> PathBuf {
    PathBuf::from("/tmp/horton-run").join(namespace)
}

/// Where the launcher records its supervisor's pid.
pub fn supervisor_pid_path(namespace: &str) -> PathBuf {
    run_dir(namespace).join("supervisor.pid")
}

/// Records `pid` as the supervisor of `namespace` (atomically: a reader
/// sees the old pid or the new one, never half a file).
pub fn write_supervisor_pid(namespace: &str, pid: u32) -> std::io::Result<()> {
    let dir = run_dir(namespace);
    std::fs::create_dir_all(&dir)?;
    let tmp = dir.join(format!("supervisor.pid.{}", std::process::id()));
    std::fs::write(&tmp, format!("{pid}\n"))?;
    std::fs::rename(tmp, supervisor_pid_path(namespace))
}

/// The supervisor pid the launcher recorded, if any.
pub fn read_supervisor_pid(namespace: &str) -> Option<u32> {
    std::fs::read_to_string(supervisor_pid_path(namespace))
        .ok()?
        .trim()
        .parse()
        .ok()
}
