//! `cargo xtask test`: the README's test command. It prepares what the suite
//! needs on a fresh machine, then runs `cargo test --workspace`:
//!
//! 1. the Debian packages in `xtask/apt-packages.txt` (installed when running
//!    as root; otherwise the exact apt-get command is printed and it stops);
//! 2. a Python virtual environment at `target/venv` with the pinned packages
//!    of `xtask/requirements.txt` (python/horton_controller.py's iceoryx2);
//! 3. the workspace's tests, as `cargo test --workspace --no-fail-fast`
//!    would run them but a few test executables at a time (runner.rs), with
//!    the venv's `bin` first on PATH, so the tests' and the launcher's
//!    `python3` is the venv's.
//!
//! `cargo xtask setup` does 1 and 2 only and prints the PATH to use for
//! running single test binaries by hand. Arguments after `test` go to cargo
//! (e.g. `--release`, `-p horton-safety`), those after a `--` to every test
//! executable (e.g. `cargo xtask test -- --ignored`). `HORTON_TEST_JOBS`
//! sets how many executables run at once (default 3).

mod apt;
mod runner;
mod venv;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let root = workspace_root();
    let result = match args.first().map(String::as_str) {
        Some("test") => setup(&root).and_then(|venv_bin| run_tests(&root, &venv_bin, &args[1..])),
        Some("setup") => setup(&root).map(|venv_bin| {
            println!(
                "xtask: ready; run single tests with PATH={}:$PATH",
                venv_bin.display()
            );
        }),
        _ => Err("usage: cargo xtask test [CARGO TEST ARGS...] | cargo xtask setup".into()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("xtask: {message}");
            ExitCode::FAILURE
        }
    }
}

/// The workspace root: this crate's parent directory.
fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask lives in the workspace root")
        .to_path_buf()
}

/// Where cargo puts its output (`$CARGO_TARGET_DIR`, else `target/`); the
/// system tests look for the venv at the same place.
fn target_dir(root: &Path) -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("target"))
}

/// Debian packages, then the venv; returns the venv's `bin` directory.
fn setup(root: &Path) -> Result<PathBuf, String> {
    apt::ensure(&root.join("xtask/apt-packages.txt"))?;
    venv::ensure(
        &target_dir(root).join("venv"),
        &root.join("xtask/requirements.txt"),
    )
}

fn run_tests(root: &Path, venv_bin: &Path, extra: &[String]) -> Result<(), String> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    let mut dirs = vec![venv_bin.to_path_buf()];
    dirs.extend(std::env::split_paths(&path));
    let path = std::env::join_paths(dirs).map_err(|e| format!("PATH: {e}"))?;
    let envs = vec![
        ("PATH".to_string(), path.to_string_lossy().into_owned()),
        (
            "VIRTUAL_ENV".to_string(),
            venv_bin.parent().unwrap_or(venv_bin).display().to_string(),
        ),
    ];
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let (cargo_args, test_args) = match extra.iter().position(|a| a == "--") {
        Some(at) => (&extra[..at], &extra[at + 1..]),
        None => (extra, &[][..]),
    };
    runner::run(root, &cargo, &envs, cargo_args, test_args)
}
