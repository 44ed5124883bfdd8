//! horton-controller: on each sensor sample, the PIAW controller's duties as
//! a `PoseCommand` answering it. Nothing is published before a setpoint came.
//! It reads `safe_cmd` (never writes it) to feed the applied duty into the
//! anti-windup term.

use clap::Parser;
use horton_bus::{Bus, Waiter, Wake, monotonic_ns, realtime};
use horton_control::PoseController;
use horton_msgs::{LIMB_COUNT, PoseCommand, SafeCommand, SensorSample, Setpoint};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

#[derive(Parser)]
#[command(name = "horton-controller", about = "Horton's PIAW pose controller")]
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
            eprintln!("horton-controller: {e}");
            return ExitCode::from(horton_exit::BAD_CONFIG);
        }
    };
    match run(loaded) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("horton-controller: {message}");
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
    let rt = &config.services.controller;
    realtime::apply("horton-controller", rt.rt_priority, rt.locks_memory());
    let mut controller = PoseController::new(
        config.piaw_gains(),
        config.robot.period_s(),
        config.anti_windup(),
    );

    let e = |e: horton_bus::BusError| e.to_string();
    let bus = Bus::join("horton-controller", &ns).map_err(e)?;
    let pose_pub = bus.publisher::<PoseCommand>().map_err(e)?;
    let sensor_sub = bus.subscriber::<SensorSample>(4).map_err(e)?;
    let setpoint_sub = bus.subscriber::<Setpoint>(4).map_err(e)?;
    let safe_sub = bus.subscriber::<SafeCommand>(4).map_err(e)?;
    let waiter = Waiter::new().map_err(e)?;
    let _a = waiter.attach(&sensor_sub).map_err(e)?;
    // Lockstep: wake on setpoints too until the first, so the run starts
    // promptly; then only the samples (a setpoint wake-up in the run would
    // do nothing but cost a wake-up: the sample's wake-up reads it).
    let mut setpoint_wake = match horton_bus::lockstep::global() {
        Some(_) => Some(waiter.attach(&setpoint_sub).map_err(e)?),
        None => None,
    };

    println!(
        "horton-controller: namespace {ns}, anti-windup {:?}",
        config.anti_windup()
    );
    let mut setpoint: Option<Setpoint> = None;
    let mut last_answered: Option<u64> = None;
    let mut seq = 0u64;
    loop {
        if waiter.wait(Duration::from_millis(200)).map_err(e)? == Wake::Stop {
            break;
        }
        // The sample first: a setpoint or a safe_cmd published before it is
        // then certainly in its queue below. Read the other way round, a
        // sample that came while this loop was descheduled between the two
        // reads was answered with the setpoint before the newest (lockstep
        // runs differed under a loaded machine).
        let newest_sample = sensor_sub.latest().map_err(e)?;
        if let Some(s) = setpoint_sub.latest().map_err(e)? {
            setpoint = Some(s);
            // Lockstep: the run starts only once we can answer a sample
            // (docs/ARCHITECTURE.md section 11).
            if let Some(clock) = horton_bus::lockstep::global()
                && !clock.is_ready(horton_bus::lockstep::Slot::Controller)
            {
                clock.report(horton_bus::lockstep::Slot::Controller, u64::MAX);
            }
            drop(setpoint_wake.take());
        }
        // The supervisor's answer to our last command: what the wires really got.
        safe_sub
            .drain(|c| {
                if Some(c.sensor_seq) == last_answered {
                    controller.report_applied(&c.duty);
                }
            })
            .map_err(e)?;
        // Answer only the newest sample: the supervisor has zeroed older ones.
        let Some(sample) = newest_sample else {
            continue;
        };
        let Some(sp) = setpoint else { continue };
        let valid: [bool; LIMB_COUNT] = std::array::from_fn(|j| sample.angle_valid(j));
        let duty = controller.step(&sp.angle_deg, &sample.angle_deg, valid);
        pose_pub
            .send(PoseCommand {
                seq,
                stamp_ns: monotonic_ns(),
                sensor_seq: sample.seq,
                duty,
            })
            .map_err(e)?;
        last_answered = Some(sample.seq);
        seq += 1;
    }
    println!("horton-controller: stopping after {seq} pose commands");
    Ok(())
}
