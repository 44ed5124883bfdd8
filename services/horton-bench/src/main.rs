//! horton-bench: the stack's benchmark. Runs the real stack (release
//! binaries beside this one) on horton-sim at each rate, with and without
//! real-time scheduling, and the same loop over iceoryx2, Unix sockets and
//! Zenoh as bare peers; writes `<run>/bench/bench.md` and `bench.json`.
//!
//! `cargo bench -p horton-bench [-- ARGS]` builds everything in release and
//! runs this (services/horton-bench/benches/stack.rs).

mod cpu;
mod goals;
mod machine;
mod observe;
mod peers;
mod report;
mod stack;
mod stats;

use anyhow::Context;
use clap::{Parser, Subcommand};
use peers::{PeerResult, Transport};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "horton-bench",
    about = "Benchmark the stack: loop latency, missed periods, CPU, recovery after a supervisor kill, against Unix sockets and Zenoh",
    args_conflicts_with_subcommands = true
)]
struct Args {
    #[command(subcommand)]
    peer: Option<Sub>,
    /// Seconds measured per stack run (600 for the long run)
    #[arg(long, default_value_t = 60.0)]
    seconds: f64,
    /// Loop rates to run, Hz (the period is 1000/rate ms; the baud is derived)
    #[arg(long, value_delimiter = ',', default_value = "100,1000")]
    rates: Vec<u32>,
    /// Real-time scheduling of driver, supervisor and controller
    #[arg(long, value_enum, default_value_t = RtMode::Both)]
    rt: RtMode,
    /// Seconds per transport in the peer comparison [default: min(seconds, 20)]
    #[arg(long)]
    peer_seconds: Option<f64>,
    /// Transports to compare (iceoryx2 always runs: the ratios are to it)
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = Transport::ALL.to_vec())]
    peers: Vec<Transport>,
    /// Skip the peer comparison
    #[arg(long)]
    no_peers: bool,
    /// The base config (the rate, baud and RT keys are changed in a copy)
    #[arg(long, default_value = "config/horton.toml")]
    config: PathBuf,
    /// The run's directory [default: runs/<UTC time>-bench]
    #[arg(long)]
    run_dir: Option<PathBuf>,
    /// Where horton and the services are [default: beside this executable]
    #[arg(long)]
    bin_dir: Option<PathBuf>,
}

#[derive(Subcommand)]
enum Sub {
    /// One process of the peer chain (started by the benchmark itself)
    #[command(hide = true)]
    Peer(peers::PeerArgs),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum RtMode {
    Off,
    On,
    Both,
}

/// The peers' loop period: the stack's default rate.
const PEER_PERIOD_US: u64 = 10_000;

fn main() -> ExitCode {
    let args = Args::parse();
    let result = match &args.peer {
        Some(Sub::Peer(p)) => peers::run_peer(p),
        None => run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("horton-bench: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn utc_now() -> (String, String) {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    // Howard Hinnant's civil_from_days.
    let z = (secs / 86_400) as i64 + 719_468;
    let (era, doe) = (z.div_euclid(146_097), z.rem_euclid(146_097));
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    let rem = secs % 86_400;
    let (h, mi, s) = (rem / 3600, rem % 3600 / 60, rem % 60);
    (
        format!("{y:04}{m:02}{d:02}-{h:02}{mi:02}{s:02}"),
        format!("{y:04}-{m:02}-{d:02} {h:02}:{mi:02}:{s:02}"),
    )
}

fn run(args: &Args) -> anyhow::Result<()> {
    if !(args.seconds > 0.0 && args.seconds.is_finite()) {
        anyhow::bail!("--seconds must be a positive number, got {}", args.seconds);
    }
    let (stamp, started_utc) = utc_now();
    let run_dir = args
        .run_dir
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("{stamp}-bench")));
    let bench_dir = run_dir.join("bench");
    std::fs::create_dir_all(&bench_dir)
        .with_context(|| format!("cannot create {}", bench_dir.display()))?;
    let bin_dir = args.bin_dir.clone().unwrap_or_else(stack::default_bin_dir);
    let exe = std::env::current_exe()?;
    let peer_seconds = args.peer_seconds.unwrap_or(args.seconds.min(20.0));
    let rt_modes = match args.rt {
        RtMode::Off => vec![false],
        RtMode::On => vec![true],
        RtMode::Both => vec![false, true],
    };
    // Refuse a bad base config before anything runs.
    let base_config = horton_config::load(&args.config)?;
    let mut machine = machine::Machine::at_start();
    eprintln!(
        "horton-bench: {} cores, load {:.2} {:.2} {:.2}, Linux {}; writing {}",
        machine.cores,
        machine.load_start[0],
        machine.load_start[1],
        machine.load_start[2],
        machine.kernel,
        bench_dir.display()
    );
    let mut failures = Vec::new();

    let mut peer_results: Vec<PeerResult> = Vec::new();
    if !args.no_peers {
        let mut transports = vec![Transport::Iceoryx2];
        transports.extend(args.peers.iter().filter(|t| **t != Transport::Iceoryx2));
        for (i, t) in transports.into_iter().enumerate() {
            eprintln!("horton-bench: peers over {} for {peer_seconds} s", t.name());
            let tag = std::process::id() * 8 + i as u32;
            let dir = run_dir.join("peers").join(t.name());
            match peers::run_chain(&exe, t, &dir, tag, PEER_PERIOD_US, peer_seconds) {
                Ok(peers::ChainRun {
                    record,
                    cpu_percent,
                    wakeups_per_period,
                    cpu_us_per_wakeup,
                }) => {
                    eprintln!(
                        "horton-bench: {} answered first after {:.0} ms; {} round trips, {} lost",
                        t.name(),
                        record.connect_ms,
                        record.round_trip_ns.len(),
                        record.lost
                    );
                    let round_trip = stats::Percentiles::of_ns(&record.round_trip_ns);
                    let to_last_hop = stats::Percentiles::of_ns(&record.to_last_hop_ns);
                    // A run with no figure says why instead of leaving a null.
                    let error = round_trip.is_none().then(|| {
                        format!(
                            "no round trip completed in the {peer_seconds} s counted ({} lost)",
                            record.lost
                        )
                    });
                    if let Some(e) = &error {
                        failures.push(format!("peers over {}: {e}", t.name()));
                    }
                    peer_results.push(PeerResult {
                        transport: t,
                        round_trip,
                        to_last_hop,
                        lost: record.lost,
                        cpu_percent,
                        wakeups_per_period,
                        cpu_us_per_wakeup,
                        connect_ms: Some(record.connect_ms),
                        p50_ratio: None,
                        p99_ratio: None,
                        error,
                    })
                }
                Err(e) => {
                    failures.push(format!("peers over {}: {e:#}", t.name()));
                    peer_results.push(PeerResult {
                        transport: t,
                        round_trip: None,
                        to_last_hop: None,
                        lost: 0,
                        cpu_percent: Default::default(),
                        wakeups_per_period: Default::default(),
                        cpu_us_per_wakeup: Default::default(),
                        connect_ms: None,
                        p50_ratio: None,
                        p99_ratio: None,
                        error: Some(format!("{e:#}")),
                    });
                }
            }
        }
        let reference = peer_results
            .iter()
            .find(|p| p.transport == Transport::Iceoryx2)
            .and_then(|p| p.round_trip);
        if let Some(iox) = reference {
            for p in &mut peer_results {
                if let Some(rt) = p.round_trip {
                    p.p50_ratio = Some(rt.p50_us / iox.p50_us);
                    p.p99_ratio = Some(rt.p99_us / iox.p99_us);
                }
            }
        }
    }

    let mut stack_results = Vec::new();
    for &rate_hz in &args.rates {
        for &rt in &rt_modes {
            let spec = stack::StackSpec {
                rate_hz,
                rt,
                seconds: args.seconds,
                base_config: args.config.clone(),
                bin_dir: bin_dir.clone(),
                dir: PathBuf::new(),
            };
            let spec = stack::StackSpec {
                dir: run_dir.join(spec.label()),
                ..spec
            };
            eprintln!(
                "horton-bench: the stack at {} for {} s",
                spec.label(),
                args.seconds
            );
            match stack::run(&spec) {
                Ok(r) => stack_results.push(r),
                Err(e) => failures.push(format!("stack {}: {e:#}", spec.label())),
            }
        }
    }
    machine.finish();
    let goals = goals::judge(&stack_results, &peer_results, PEER_PERIOD_US);
    let report = report::Report {
        run: run_dir.display().to_string(),
        started_utc,
        machine,
        settings: report::Settings {
            seconds: args.seconds,
            rates_hz: args.rates.clone(),
            rt_modes,
            peer_seconds: if args.no_peers { 0.0 } else { peer_seconds },
            peer_period_us: PEER_PERIOD_US,
            base_config: args.config.display().to_string(),
        },
        stack: stack_results,
        peers: peer_results,
        goals,
        clock_drift_max_ppm: base_config.driver.clock_drift_max_ppm,
        failures,
    };
    let md = report::markdown(&report);
    std::fs::write(bench_dir.join("bench.md"), &md)?;
    std::fs::write(
        bench_dir.join("bench.json"),
        serde_json::to_string_pretty(&report)? + "\n",
    )?;
    println!("{md}");
    eprintln!(
        "horton-bench: wrote {} and bench.json",
        bench_dir.join("bench.md").display()
    );
    if report.failures.is_empty() {
        Ok(())
    } else {
        anyhow::bail!(
            "{} part(s) failed: {}",
            report.failures.len(),
            report.failures.join("; ")
        )
    }
}
