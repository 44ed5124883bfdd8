//! Test fixture: a pose controller that crashes (exit code 1) right after it
//! starts, every time. The launcher must restart it per policy and give up
//! at its cap. Each start appends its CLOCK_MONOTONIC time (ns) as one line
//! to `$HORTON_LOG_DIR/crash_controller.starts`, so a test can measure the backoff.

use std::io::Write;

fn main() {
    if let Some(dir) = std::env::var_os("HORTON_LOG_DIR") {
        let path = std::path::Path::new(&dir).join("crash_controller.starts");
        if let Ok(mut f) = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
        {
            let _ = writeln!(f, "{}", horton_bus::monotonic_ns());
        }
    }
    eprintln!("crash_controller: crashing on purpose");
    std::process::exit(1);
}
