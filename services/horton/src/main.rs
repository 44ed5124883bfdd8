//! `horton`: the launcher and the tools of the Horton control stack.

mod build_siblings;
mod calibrate;
mod mcap_export;
mod ops;
mod paper;
mod plot;
mod recorded_run;
mod replay;
mod top;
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
        /// Run this pose controller instead of horton-controller (one string, split like a shell);
        /// `none`: no local controller (e.g. a remote one through the Zenoh bridge).
        #[arg(long, value_name = "'CMD ARGS'")]
        controller: Option<String>,
        /// Use the robot already on this serial port; no simulator is started.
        #[arg(long, value_name = "PATH")]
        port: Option<String>,
        /// Run on the simulator's clock, stepped only when the stack has answered: a run
        /// takes as long as its computation, and --duration counts simulated seconds
        /// (robot.port = "sim" or "simavr" only). It keeps the CPUs out of deep idle
        /// while it runs (/dev/cpu_dma_latency: root or write access to it; otherwise
        /// one warning and a slower run): each step is seven wake-ups, and a sleeping
        /// CPU wakes slowly.
        #[arg(long)]
        lockstep: bool,
        /// With --lockstep: let the CPUs sleep when idle (slower; no idle polling).
        #[arg(long, requires = "lockstep")]
        let_cpus_sleep: bool,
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
    /// Feed a recording's sensor and pose_cmd samples through the supervisor's
    /// gate again and compare with its safe_cmd bit for bit (exit 0 identical,
    /// 1 with the first differing sample); with --config, what that config's
    /// bound would have been, per wire.
    Replay {
        /// The log file, e.g. runs/<time>/horton.hlog.
        logfile: PathBuf,
        /// Another config: per wire, the bound (mean/min u_max) and time limited, old vs new.
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Draw the paper's Fig. 4 from a recording: limb angles and setpoints,
    /// wire temperatures against T_max with the bound's active intervals,
    /// duties requested and applied.
    Plot {
        /// The log file, e.g. runs/<time>/horton.hlog.
        logfile: PathBuf,
        /// The picture to write (PNG; SVG with --svg or a name ending in .svg).
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
        /// Write SVG instead of PNG.
        #[arg(long)]
        svg: bool,
    },
    /// Write RUN_DIR/paper.md: the paper's reported outcomes beside this
    /// run's, from its horton.hlog and sim_truth.csv.
    Paper {
        /// A run's log directory (holds horton.hlog and sim_truth.csv).
        run_dir: PathBuf,
    },
    /// Fit each wire's model on the robot, the stack in the loop, and write
    /// the config with the new [[sma]] models and [supervisor.uncertainty].
    ///
    /// Per wire in turn: held duty steps (each cut at the ceiling, the
    /// supervisor gating them with the prior model), then a cool-down.
    /// Exit code 0: written; 1: a fit fails or the new config fails verify
    /// (nothing written); 2: bad config or arguments; 3: the stack failed.
    Calibrate {
        /// Config file [default: $HORTON_CONFIG, else config/horton.toml]
        #[arg(long)]
        config: Option<PathBuf>,
        /// Where the calibrated config goes.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
        /// The wires to calibrate, comma-separated [default: all ten].
        #[arg(long, value_delimiter = ',', value_name = "L1+,S1-")]
        wires: Option<Vec<String>>,
        /// No step is held once the wire reads this (C); below T_max.
        #[arg(long, default_value_t = 70.0, value_name = "C")]
        ceiling_c: f64,
        /// Where the run's logs go [default: runs/calibrate-<unix time>].
        #[arg(long, value_name = "DIR")]
        log_dir: Option<PathBuf>,
        /// On the simulator, run in real time even when `horton up --lockstep` exists.
        #[arg(long)]
        real_time: bool,
    },
    /// The excitation as a pose controller (started by `horton calibrate`).
    #[command(hide = true)]
    CalibrateExcite {
        #[arg(long, value_delimiter = ',')]
        wires: Vec<String>,
        #[arg(long)]
        ceiling_c: f64,
        #[arg(long)]
        progress: PathBuf,
        #[arg(long)]
        spans: PathBuf,
    },
    /// A live view of the running stack: wires against T_max, limbs against
    /// their setpoints, loop rate and latency, services; keys e (e-stop),
    /// a (arm, asks y/n), d (disarm), q (quit).
    Top {
        /// Namespace [default: $HORTON_NS, else the config's]
        #[arg(long)]
        ns: Option<String>,
        /// Config [default: the running stack's copy in its log directory]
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
    /// Write one CSV per topic (header row, one column per array element),
    /// or (`--mcap`) one MCAP file with a JSON channel per topic.
    #[command(group(clap::ArgGroup::new("format").required(true).args(["out_dir", "mcap"])))]
    Export {
        /// Directory for sensor.csv, setpoint.csv, pose_cmd.csv, safe_cmd.csv, driver_stats.csv,
        /// supervisor_state.csv.
        #[arg(long = "csv", value_name = "OUT_DIR")]
        out_dir: Option<PathBuf>,
        /// MCAP file to write (JSON messages with JSON schemas; opens in Foxglove).
        #[arg(long, value_name = "OUT.mcap")]
        mcap: Option<PathBuf>,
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
            lockstep,
            let_cpus_sleep,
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
                lockstep,
                keep_cpus_awake: lockstep && !let_cpus_sleep,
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
        Command::Replay { logfile, config } => replay::run(&logfile, config.as_deref()),
        Command::Plot { logfile, out, svg } => plot::run(&logfile, &out, svg),
        Command::Paper { run_dir } => paper::run(&run_dir),
        Command::Top { ns, config } => report(
            ops::namespace(ns, config.as_deref()).and_then(|ns| top::run(&ns, config.as_deref())),
        ),
        Command::Log {
            command:
                LogCommand::Export {
                    out_dir,
                    mcap,
                    logfile,
                },
        } => match (out_dir, mcap) {
            (Some(out_dir), _) => run_log_export(out_dir, logfile),
            (None, Some(mcap)) => run_mcap_export(mcap, logfile),
            (None, None) => unreachable!("clap requires --csv or --mcap"),
        },
        Command::Calibrate {
            config,
            out,
            wires,
            ceiling_c,
            log_dir,
            real_time,
        } => calibrate::run(calibrate::CalibrateArgs {
            config,
            out,
            wires,
            ceiling_c,
            log_dir,
            real_time,
            lockstep_available: up_has_lockstep(),
        }),
        Command::CalibrateExcite {
            wires,
            ceiling_c,
            progress,
            spans,
        } => match calibrate::parse_wires(&wires) {
            Ok(wires) => calibrate::excite::run(calibrate::excite::ExciteArgs {
                wires,
                ceiling_c,
                progress,
                spans,
            }),
            Err(e) => {
                eprintln!("horton calibrate-excite: {e}");
                horton_exit::BAD_CONFIG
            }
        },
    };
    ExitCode::from(code)
}

/// Whether `horton up` takes `--lockstep` (calibrate uses it on the simulator).
fn up_has_lockstep() -> bool {
    use clap::CommandFactory;
    Cli::command()
        .find_subcommand("up")
        .is_some_and(|up| up.get_arguments().any(|a| a.get_id() == "lockstep"))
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

fn run_mcap_export(out: PathBuf, logfile: PathBuf) -> u8 {
    let log = match std::fs::File::open(&logfile) {
        Ok(f) => std::io::BufReader::new(f),
        Err(e) => {
            eprintln!("horton log export: cannot open {}: {e}", logfile.display());
            return horton_exit::BAD_CONFIG;
        }
    };
    let file = match std::fs::File::create(&out) {
        Ok(f) => std::io::BufWriter::new(f),
        Err(e) => {
            eprintln!("horton log export: cannot create {}: {e}", out.display());
            return horton_exit::VERIFY_FAILED;
        }
    };
    match mcap_export::export_mcap(log, file) {
        Ok(summary) => {
            for (topic, n) in summary.messages.iter() {
                println!("{}: {n} messages", topic.suffix());
            }
            println!(
                "{} session(s), {} damaged span(s) skipped -> {}",
                summary.sessions,
                summary.skipped,
                out.display()
            );
            horton_exit::OK
        }
        Err(e) => {
            eprintln!("horton log export: {}: {e}", logfile.display());
            horton_exit::VERIFY_FAILED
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
    if config.robot.port == "sim" {
        println!(
            "\nthe simulated robot against the declared box (the guarantee covers it where inside):"
        );
        for line in verify::sim_against_box(&config) {
            println!("  {line}");
        }
    }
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
