//! Fixture of the simulator's binary tests (tests/binary.rs), not a tool: a
//! stand-in "driver" that opens the port given in `HORTON_SIM_TEST_OPEN`
//! (`HORTON_SIM_TEST_MODE`: "shared", as the driver does, or "exclusive";
//! "retry" keeps trying for 5 s, as the driver's backoff does), gets a
//! hello, prints `OPENED uid U after N tries, M ms`, and waits to be killed.

#[path = "../tests/common/link.rs"]
mod link;

use link::Link;
use std::io::Write;
use std::path::Path;
use std::process::ExitCode;
use std::time::{Duration, Instant};

fn main() -> ExitCode {
    let Some(path) = std::env::var_os("HORTON_SIM_TEST_OPEN") else {
        eprintln!("driver_child: set HORTON_SIM_TEST_OPEN to the port to open");
        return ExitCode::from(2);
    };
    let mode = std::env::var("HORTON_SIM_TEST_MODE").unwrap_or_default();
    let started = Instant::now();
    let mut tries = 0;
    let mut link = loop {
        tries += 1;
        match Link::try_open(Path::new(&path), mode.contains("exclusive")) {
            Ok(l) => break l,
            Err(_) if mode.contains("retry") && started.elapsed() < Duration::from_secs(5) => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => {
                eprintln!(
                    "driver_child: opening {}: {e} ({:?})",
                    Path::new(&path).display(),
                    e.kind()
                );
                return ExitCode::from(1);
            }
        }
    };
    link.hello();
    // SAFETY: getuid has no preconditions.
    let uid = unsafe { libc::getuid() };
    println!(
        "OPENED uid {uid} after {tries} tries, {} ms",
        started.elapsed().as_millis()
    );
    std::io::stdout().flush().unwrap();
    std::thread::sleep(Duration::from_secs(60));
    ExitCode::SUCCESS
}
