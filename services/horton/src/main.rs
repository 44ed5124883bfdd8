//! `horton`: the launcher and the tools of the Horton control stack.

mod build_siblings;
mod up;
mod verify;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "horton",
    version,
    about = "Horton soft-robot control stack: launcher and tools"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Check the supervisor's safety conditions for every wire of a config.
    ///
    /// Exit code 0: every wire passes; 1: a safety condition fails; 2: the
    /// config does not parse or validate.
    Verify {
        /// Config file [default: $HORTON_CONFIG, else config/horton.toml]
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Start the whole stack (the simulated robot by default) and watch it.
    Up {
        /// Config file [default: $HORTON_CONFIG, else config/horton.toml]
        #[arg(long)]
        config: Option<PathBuf>,
        /// Stop cleanly after this many seconds.
        #[arg(long, value_name = "SECS")]
        duration: Option<f64>,
        /// Where logs and the ground truth go [default: runs/<UTC time>].
        #[arg(long, value_name = "DIR")]
        log_dir: Option<PathBuf>,
        /// Run this pose controller instead of horton-controller (one string, split like a shell).
        #[arg(long, value_name = "'CMD ARGS'")]
        controller: Option<String>,
        /// Use the robot already on this serial port; no simulator is started.
        #[arg(long, value_name = "PATH")]
        port: Option<String>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let code = match cli.command {
        Command::Verify { config } => run_verify(config),
        Command::Up {
            config,
            duration,
            log_dir,
            controller,
            port,
        } => {
            if let Some(d) = duration
                && !(d.is_finite() && d > 0.0)
            {
                eprintln!("horton: --duration must be a positive number of seconds, got {d}");
                return ExitCode::from(2);
            }
            up::run(up::UpArgs {
                config,
                duration_s: duration,
                log_dir,
                controller,
                port,
            })
        }
    };
    ExitCode::from(code as u8)
}

fn run_verify(config: Option<PathBuf>) -> i32 {
    let path = horton_config::resolve_path(config.as_deref());
    let config = match horton_config::load(&path) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("horton verify: {e}");
            return up::EXIT_BAD_CONFIG;
        }
    };
    let report = config.verify();
    println!("{}: {}", path.display(), verify::render(&report).trim_end());
    if report.passes() {
        up::EXIT_OK
    } else {
        for line in report.failures() {
            println!("FAIL {line}");
        }
        up::EXIT_VERIFY_FAILED
    }
}
