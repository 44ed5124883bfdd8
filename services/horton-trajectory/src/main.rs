//! horton-trajectory: publishes the configured piecewise-linear setpoint
//! trajectory at `trajectory.rate_hz`. Time runs from the run's start
//! (`$HORTON_RUN_START_NS`), so a restarted player picks up where the run is,
//! on the run's phase (crates/horton-control/src/publish_grid.rs).

use clap::Parser;
use horton_bus::lockstep::Slot;
use horton_bus::{Bus, Waiter, Wake, monotonic_ns, run_start_ns};
use horton_control::PublishGrid;
use horton_msgs::Setpoint;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// In a lockstep run, the longest sleep (wall time) before looking at signals.
const LOCKSTEP_SLICE_NS: u64 = 20_000_000;
// A lockstep step serves every instant it passed only if the catch-up spans it.
const _: () = assert!(horton_bus::lockstep::STEP_MAX_NS <= horton_control::CATCH_UP_NS);

#[derive(Parser)]
#[command(
    name = "horton-trajectory",
    about = "Horton's setpoint trajectory player"
)]
struct Args {
    /// Config file [default: $HORTON_CONFIG, else config/horton.toml]
    #[arg(long)]
    config: Option<PathBuf>,
}

fn main() -> ExitCode {
    let args = Args::parse();
    // A config that does not parse would not parse on a restart either.
    let loaded = match horton_config::load_for_service(args.config.as_deref()) {
        Ok(loaded) => loaded,
        Err(e) => {
            eprintln!("horton-trajectory: {e}");
            return ExitCode::from(horton_exit::BAD_CONFIG);
        }
    };
    // A trajectory the player cannot build would fail again on a restart.
    if let Err(e) = loaded.config.trajectory() {
        eprintln!("horton-trajectory: {e}");
        return ExitCode::from(horton_exit::REFUSED);
    }
    match run(loaded) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("horton-trajectory: {message}");
            ExitCode::from(horton_exit::SERVICE_FAILED)
        }
    }
}

fn run(loaded: horton_config::ServiceConfig) -> Result<(), String> {
    let horton_config::ServiceConfig {
        config,
        namespace: ns,
        ..
    } = loaded;
    let trajectory = config.trajectory()?;
    let e = |e: horton_bus::BusError| e.to_string();
    let bus = Bus::join("horton-trajectory", &ns).map_err(e)?;
    let publisher = bus.publisher::<Setpoint>().map_err(e)?;
    let waiter = Waiter::new().map_err(e)?;

    let start_ns = run_start_ns();
    let period_ns = config.trajectory.period_ns();
    println!(
        "horton-trajectory: namespace {ns}, {} waypoints over {:.1} s at {} Hz",
        config.trajectory.waypoint.len(),
        trajectory.span_s(),
        config.trajectory.rate_hz
    );
    let mut seq = 0u64;
    // Instants on the run's phase, each stamped as its own: a late wake-up
    // (a lockstep step) publishes what a punctual one would have.
    let mut grid = PublishGrid::new(start_ns, period_ns, monotonic_ns());
    let lockstep = horton_bus::lockstep::global();
    // Installs the signal handlers the lockstep sleep below relies on.
    let _ = horton_bus::termination_requested();
    loop {
        // Read before "now": a clock step after it ends the sleep at once.
        let generation = lockstep.map_or(0, |c| c.generation());
        for instant_ns in grid.due(monotonic_ns()) {
            let t_s = instant_ns.saturating_sub(start_ns) as f64 / 1e9;
            let angle = trajectory.at(t_s);
            publisher
                .send(Setpoint {
                    seq,
                    stamp_ns: instant_ns,
                    angle_deg: angle.map(|a| a as f32),
                    _pad: 0,
                })
                .map_err(e)?;
            seq += 1;
        }
        let next_ns = grid.next_ns();
        let sleep = Duration::from_nanos(next_ns.saturating_sub(monotonic_ns()));
        if let Some(clock) = lockstep {
            // Lockstep: tell the simulator the next deadline, then sleep
            // until it moves the clock (docs/ARCHITECTURE.md section 11).
            clock.report(Slot::Trajectory, next_ns);
            let wall_ns = if clock.started() {
                LOCKSTEP_SLICE_NS
            } else {
                (sleep.as_nanos() as u64).min(LOCKSTEP_SLICE_NS)
            };
            clock.wait_generation(generation, wall_ns);
            if horton_bus::termination_requested() {
                break;
            }
        } else if waiter.wait(sleep).map_err(e)? == Wake::Stop {
            break;
        }
    }
    println!("horton-trajectory: stopping after {seq} setpoints");
    Ok(())
}
