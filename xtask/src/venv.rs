//! The Python virtual environment the tests use, at `target/venv`, with the
//! pinned packages of `xtask/requirements.txt`. Re-created only when the
//! requirements change (a copy of them is kept inside the venv).

use std::path::{Path, PathBuf};
use std::process::Command;

const STAMP: &str = "horton-requirements.txt";

fn run(cmd: &mut Command, what: &str) -> Result<(), String> {
    let status = cmd
        .status()
        .map_err(|e| format!("cannot run {what}: {e}"))?;
    if status.success() {
        Ok(())
    } else {
        Err(format!("{what} failed ({status})"))
    }
}

/// Creates (or reuses) the venv at `dir`; returns its `bin` directory.
pub fn ensure(dir: &Path, requirements: &Path) -> Result<PathBuf, String> {
    let wanted = std::fs::read_to_string(requirements)
        .map_err(|e| format!("cannot read {}: {e}", requirements.display()))?;
    let bin = dir.join("bin");
    let stamp = dir.join(STAMP);
    if bin.join("python3").exists() && std::fs::read_to_string(&stamp).ok() == Some(wanted.clone())
    {
        return Ok(bin);
    }
    println!(
        "xtask: creating the Python venv {} ({})",
        dir.display(),
        requirements.display()
    );
    run(
        Command::new("python3")
            .args(["-m", "venv", "--clear"])
            .arg(dir),
        "python3 -m venv (on Debian: apt-get install python3-venv)",
    )?;
    run(
        Command::new(bin.join("python3"))
            .args([
                "-m",
                "pip",
                "install",
                "--quiet",
                "--disable-pip-version-check",
                "-r",
            ])
            .arg(requirements),
        "pip install -r xtask/requirements.txt",
    )?;
    std::fs::write(&stamp, wanted).map_err(|e| format!("{}: {e}", stamp.display()))?;
    Ok(bin)
}
