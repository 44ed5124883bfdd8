//! `horton`: the launcher and the tools of the Horton control stack.

mod build_siblings;
mod ops;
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
    /// Show the services of the running stack: pid, state, restarts, uptime, last exit.
    Ps {
        /// Namespace [default: $HORTON_NS, else the config's]
        #[arg(long)]
        ns: Option<String>,
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Send a signal to one service of the running stack (fault injection by hand).
    Kill {
        /// sim, driver, supervisor, logger, trajectory or controller
        service: String,
        /// KILL, STOP, CONT, TERM, INT, ... or a number
        #[arg(long, default_value = "KILL")]
        signal: String,
        #[arg(long)]
        ns: Option<String>,
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Let the supervisor pass the controller's duties (clears an e-stop).
    Arm {
        #[arg(long)]
        ns: Option<String>,
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// The supervisor sends zeros whatever the controller asks, until `horton arm`.
    Disarm {
        #[arg(long)]
        ns: Option<String>,
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Emergency stop: every wire at zero at once, latched until `horton arm`
    /// (also across a supervisor restart).
    Estop {
        #[arg(long)]
        ns: Option<String>,
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Stop the running pose controller and start CMD in its place:
    /// `horton swap controller -- python3 python/horton_controller.py`.
    Swap {
        /// The service to replace (only `controller`).
        service: String,
        /// The command and its arguments.
        #[arg(last = true, required = true, value_name = "CMD")]
        argv: Vec<String>,
        #[arg(long)]
        ns: Option<String>,
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Work with a run's recording (`horton.hlog` in its log directory).
    Log {
        #[command(subcommand)]
        command: LogCommand,
    },
}

#[derive(Subcommand)]
enum LogCommand {
    /// Write one CSV per topic (header row, one column per array element).
    Export {
        /// Directory for sensor.csv, setpoint.csv, pose_cmd.csv, safe_cmd.csv, driver_stats.csv.
        #[arg(long = "csv", value_name = "OUT_DIR")]
        out_dir: PathBuf,
        /// The log file, e.g. runs/<time>/horton.hlog.
        logfile: PathBuf,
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
                return ExitCode::from(horton_exit::BAD_CONFIG);
            }
            up::run(up::UpArgs {
                config,
                duration_s: duration,
                log_dir,
                controller,
                port,
            })
        }
        Command::Ps { ns, config } => {
            report(ops::namespace(ns, config.as_deref()).and_then(|ns| ops::ps(&ns)))
        }
        Command::Kill {
            service,
            signal,
            ns,
            config,
        } => report(
            ops::namespace(ns, config.as_deref()).and_then(|ns| ops::kill(&ns, &service, &signal)),
        ),
        Command::Arm { ns, config } => control(ns, config, up::control::Request::Arm),
        Command::Disarm { ns, config } => control(ns, config, up::control::Request::Disarm),
        Command::Estop { ns, config } => control(ns, config, up::control::Request::Estop),
        Command::Swap {
            service,
            argv,
            ns,
            config,
        } => control(ns, config, up::control::Request::Swap { service, argv }),
        Command::Log {
            command: LogCommand::Export { out_dir, logfile },
        } => run_log_export(out_dir, logfile),
    };
    ExitCode::from(code)
}

fn control(ns: Option<String>, config: Option<PathBuf>, request: up::control::Request) -> u8 {
    report(ops::namespace(ns, config.as_deref()).and_then(|ns| ops::request(&ns, request)))
}

fn report(result: Result<(), String>) -> u8 {
    match result {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("horton: {e}");
            horton_exit::VERIFY_FAILED
        }
    }
}

fn run_log_export(out_dir: PathBuf, logfile: PathBuf) -> u8 {
    let file = match std::fs::File::open(&logfile) {
        Ok(f) => std::io::BufReader::new(f),
        Err(e) => {
            eprintln!("horton log export: cannot open {}: {e}", logfile.display());
            return 2;
        }
    };
    match horton_log::export_csv(file, &out_dir) {
        Ok(summary) => {
            for (topic, rows) in summary.rows.iter() {
                println!(
                    "{}: {rows} rows -> {}",
                    topic.suffix(),
                    out_dir.join(format!("{}.csv", topic.suffix())).display()
                );
            }
            println!("{}", summary.log);
            0
        }
        Err(e) => {
            eprintln!("horton log export: {}: {e}", logfile.display());
            1
        }
    }
}

fn run_verify(config: Option<PathBuf>) -> u8 {
    let path = horton_config::resolve_path(config.as_deref());
    let config = match horton_config::load(&path) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("horton verify: {e}");
            return horton_exit::BAD_CONFIG;
        }
    };
    let report = config.verify();
    let cost = config.conservatism();
    println!(
        "{}: {}",
        path.display(),
        verify::render(&report, cost.as_deref()).trim_end()
    );
    let failures = verify::failures(&report, cost.as_deref());
    if failures.is_empty() {
        horton_exit::OK
    } else {
        for line in failures {
            println!("FAIL {line}");
        }
        horton_exit::VERIFY_FAILED
    }
}
