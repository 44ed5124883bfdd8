//! The Python the tests run: the venv `cargo xtask test` prepares at
//! `target/venv` (xtask/requirements.txt) when it exists, else `python3`
//! from PATH.

use std::path::PathBuf;
use std::process::Command;

/// The Python interpreter for the tests: `target/venv/bin/python3` if
/// `cargo xtask test` (or `cargo xtask setup`) made it, else `python3`.
pub fn python3() -> PathBuf {
    let venv = crate::target_dir().join("venv/bin/python3");
    if venv.exists() {
        venv
    } else {
        PathBuf::from("python3")
    }
}

/// [`python3`] must import iceoryx2, or a Python test cannot run: fails,
/// saying how to fix it.
pub fn require_python_iceoryx2() {
    let python = python3();
    let out = Command::new(&python)
        .args([
            "-c",
            "import importlib.metadata as m, iceoryx2; print(m.version('iceoryx2'))",
        ])
        .output();
    match out {
        Ok(out) if out.status.success() => println!(
            "{} has iceoryx2 {}",
            python.display(),
            String::from_utf8_lossy(&out.stdout).trim()
        ),
        Ok(out) => panic!(
            "{} cannot import iceoryx2: run the tests with `cargo xtask test` (or `cargo xtask setup` once), \
             which makes target/venv from xtask/requirements.txt\n{}",
            python.display(),
            String::from_utf8_lossy(&out.stderr)
        ),
        Err(e) => panic!(
            "cannot run {} ({e}): install Python 3.11+ and run `cargo xtask test`",
            python.display()
        ),
    }
}
