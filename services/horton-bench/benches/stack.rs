//! `cargo bench -p horton-bench [-- ARGS]`: builds the stack's binaries in
//! release, then runs the benchmark binary (services/horton-bench/src/main.rs)
//! with ARGS from the repository root. Cargo's own `--bench` flag is dropped.

use std::path::Path;
use std::process::{Command, ExitCode};

fn main() -> ExitCode {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    eprintln!("horton-bench: cargo build --release --workspace --bins");
    let built = Command::new(cargo)
        .args(["build", "--release", "--workspace", "--bins", "--quiet"])
        .current_dir(&root)
        .status();
    if !built.is_ok_and(|s| s.success()) {
        eprintln!("horton-bench: building the stack in release failed");
        return ExitCode::FAILURE;
    }
    let args = std::env::args().skip(1).filter(|a| a != "--bench");
    let exe = env!("CARGO_BIN_EXE_horton-bench");
    match Command::new(exe).args(args).current_dir(&root).status() {
        Ok(s) if s.success() => ExitCode::SUCCESS,
        Ok(_) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("horton-bench: cannot run {exe}: {e}");
            ExitCode::FAILURE
        }
    }
}
