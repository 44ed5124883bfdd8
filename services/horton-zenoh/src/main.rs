//! horton-zenoh: the bridge between the local bus and Zenoh.
//!
//! Out: every topic of the namespace (sensor, setpoint, pose_cmd, safe_cmd,
//! supervisor_state, driver_stats, arm_state) on `<key_prefix>/<ns>/<topic>`,
//! each sample's contract bytes with the encoding
//! `application/octet-stream;<type name>` (src/wire.rs).
//! In: setpoint and pose_cmd from remote publishers, onto the local bus,
//! where the local supervisor gates a remote pose controller like any other.
//! Nothing reaches safe_cmd: the bridge has no publisher for it (the
//! `wire::Inbound` trait admits only setpoint and pose_cmd).
//!
//! No echo: Zenoh publications go to remote subscribers only and the
//! inbound subscribers hear remote publishers only (`Locality::Remote`); the
//! outbound side skips local samples this process published itself.
//!
//! Zenoh endpoints come from `[services.zenoh]` (listen, connect); multicast
//! scouting is off so that a bridge meets only the peers it is told of.

mod inbound;
mod outbound;
mod session;
mod wire;

use clap::Parser;
use horton_bus::{Bus, Waiter, Wake};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "horton-zenoh",
    about = "Zenoh bridge: telemetry out as the contract's bytes, setpoints and pose commands in"
)]
struct Args {
    /// Config file [default: $HORTON_CONFIG, else config/horton.toml]
    #[arg(long)]
    config: Option<PathBuf>,
}

pub(crate) const NAME: &str = "horton-zenoh";

fn main() -> ExitCode {
    let args = Args::parse();
    // A config that does not parse would not parse on a restart either.
    let loaded = match horton_config::load_for_service(args.config.as_deref()) {
        Ok(loaded) => loaded,
        Err(e) => {
            eprintln!("{NAME}: {e}");
            return ExitCode::from(horton_exit::BAD_CONFIG);
        }
    };
    match run(loaded) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("{NAME}: {message}");
            ExitCode::from(horton_exit::SERVICE_FAILED)
        }
    }
}

fn run(loaded: horton_config::ServiceConfig) -> Result<(), String> {
    let ns = loaded.namespace;
    let z = loaded.config.services.zenoh.clone();
    let zenoh = session::open(&z)?;

    let e = |e: horton_bus::BusError| e.to_string();
    let bus = Bus::join(NAME, &ns).map_err(e)?;
    let out = outbound::Outbound::new(&bus, &zenoh, &z.key_prefix, &ns)?;
    let stop = Arc::new(AtomicBool::new(false));
    let inbound = inbound::start(&z, &ns, zenoh.clone(), stop.clone())?;
    let waiter = Waiter::new().map_err(e)?;
    let attach = |r: Result<_, horton_bus::BusError>| r.map_err(e);
    let _attached = (
        attach(waiter.attach(&out.sensor.sub))?,
        attach(waiter.attach(&out.setpoint.sub))?,
        attach(waiter.attach(&out.safe_cmd.sub))?,
        attach(waiter.attach(&out.pose_cmd.sub))?,
        attach(waiter.attach(&out.supervisor_state.sub))?,
        attach(waiter.attach(&out.driver_stats.sub))?,
        attach(waiter.attach(&out.arm_state.sub))?,
    );
    println!(
        "{NAME}: namespace {ns}, mode {}, listen {:?}, connect {:?}, keys {}/{ns}/<topic>; in: {}",
        z.mode,
        z.listen,
        z.connect,
        z.key_prefix,
        inbound.topics().join(", ")
    );

    let result = loop {
        match waiter.wait(Duration::from_millis(200)) {
            Ok(Wake::Stop) => break Ok(()),
            Ok(Wake::Ready) => {}
            Err(err) => break Err(err.to_string()),
        }
        if let Err(err) = out.forward() {
            break Err(err);
        }
        if inbound.finished() {
            break Err("the inbound thread ended".to_string());
        }
    };
    stop.store(true, Ordering::Relaxed);
    let in_counts = inbound.join();
    println!(
        "{NAME}: stopping; out: {}; in: {in_counts}",
        out.counts_line()
    );
    drop(_attached);
    drop(out);
    session::close(zenoh);
    result
}
