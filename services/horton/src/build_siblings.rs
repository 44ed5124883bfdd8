//! The services are separate binaries beside this one. `cargo run -p horton`
//! builds only this package, so when run through cargo we build the rest of
//! the workspace's binaries first, in the same profile.

use std::path::{Path, PathBuf};
use std::process::Command;

/// Every service binary the launcher may start.
pub const SERVICE_BINARIES: [&str; 9] = [
    "horton-sim",
    "horton-hil",
    "horton-driver",
    "horton-supervisor",
    "horton-logger",
    "horton-trajectory",
    "horton-controller",
    "horton-zenoh",
    "horton-foxglove",
];

/// The directory holding this executable (and its siblings).
pub fn bin_dir() -> PathBuf {
    std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(Path::to_path_buf))
        .unwrap_or_else(|| PathBuf::from("."))
}

/// Builds the sibling binaries when this process was started by
/// `cargo run -p horton` (cargo sets `CARGO` and `CARGO_PKG_NAME` for it);
/// otherwise checks they exist.
pub fn ensure_built() -> Result<(), String> {
    let dir = bin_dir();
    let via_cargo_run = std::env::var("CARGO_PKG_NAME").is_ok_and(|n| n == "horton");
    if let Some(cargo) = std::env::var_os("CARGO").filter(|_| via_cargo_run) {
        let release = dir.file_name().is_some_and(|n| n == "release");
        let mut cmd = Command::new(cargo);
        cmd.args(["build", "--workspace", "--bins", "--quiet"]);
        if release {
            cmd.arg("--release");
        }
        if let Some(manifest_dir) = std::env::var_os("CARGO_MANIFEST_DIR") {
            cmd.current_dir(Path::new(&manifest_dir).join("../.."));
        }
        eprintln!(
            "horton: building the service binaries (cargo build --workspace --bins{})",
            if release { " --release" } else { "" }
        );
        let status = cmd
            .status()
            .map_err(|e| format!("cannot run cargo to build the services: {e}"))?;
        if !status.success() {
            return Err("building the service binaries failed (see cargo's output above)".into());
        }
    }
    let missing: Vec<&str> = SERVICE_BINARIES
        .iter()
        .copied()
        .filter(|b| !dir.join(b).exists())
        .collect();
    if missing.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "service binaries missing next to {}: {} (build them with `cargo build --workspace --bins`)",
            dir.display(),
            missing.join(", ")
        ))
    }
}
