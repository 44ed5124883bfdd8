//! horton-foxglove: the live Foxglove view. The foxglove crate's WebSocket
//! server on `[services.foxglove] address` (127.0.0.1:8765 by default), one
//! channel per topic of the namespace, named `/<topic>` (`/sensor`,
//! `/safe_cmd`, ...: a Foxglove layout works for any namespace), each with its
//! JSON schema and JSON messages from crates/horton-json (the same as the
//! MCAP export). A sample is encoded only while a client subscribes to its
//! channel. Open it in Foxglove: "Open connection", ws://127.0.0.1:8765.

use clap::Parser;
use horton_bus::{Bus, BusSubscriber, TopicSample, Waiter, Wake};
use horton_json::ToJson;
use horton_msgs::{
    ArmState, DriverStats, PoseCommand, SafeCommand, SensorSample, Setpoint, SupervisorState,
    type_names,
};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

const NAME: &str = "horton-foxglove";

#[derive(Parser)]
#[command(
    name = "horton-foxglove",
    about = "Live Foxglove view of every topic (WebSocket)"
)]
struct Args {
    /// Config file [default: $HORTON_CONFIG, else config/horton.toml]
    #[arg(long)]
    config: Option<PathBuf>,
}

fn main() -> ExitCode {
    let args = Args::parse();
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

/// One topic: its subscriber and its Foxglove channel.
struct Feed<T: TopicSample + ToJson> {
    sub: BusSubscriber<T>,
    channel: Arc<foxglove::RawChannel>,
    sent: std::cell::Cell<u64>,
}

impl<T: TopicSample + ToJson> Feed<T> {
    fn new(bus: &Bus, ctx: &Arc<foxglove::Context>, type_name: &str) -> Result<Self, String> {
        let sub = bus.subscriber::<T>(256).map_err(|e| e.to_string())?;
        let schema = horton_json::schema(type_name)
            .ok_or_else(|| format!("crates/horton-json has no schema for {type_name}"))?;
        let topic = format!("/{}", T::TOPIC.suffix());
        let channel = foxglove::ChannelBuilder::new(topic.clone())
            .context(ctx)
            .message_encoding("json")
            .schema(foxglove::Schema::new(
                type_name,
                "jsonschema",
                schema.to_string().into_bytes(),
            ))
            .build_raw()
            .map_err(|e| format!("cannot create the Foxglove channel {topic}: {e}"))?;
        Ok(Self {
            sub,
            channel,
            sent: std::cell::Cell::new(0),
        })
    }

    /// Logs every queued sample while a client listens; drops them otherwise.
    fn forward(&self) -> Result<(), String> {
        let listening = self.channel.has_sinks();
        self.sub
            .drain(|sample| {
                if listening {
                    let json = sample.to_json().to_string();
                    self.channel.log(json.as_bytes());
                    self.sent.set(self.sent.get() + 1);
                }
            })
            .map_err(|e| e.to_string())?;
        Ok(())
    }
}

fn run(loaded: horton_config::ServiceConfig) -> Result<(), String> {
    let ns = loaded.namespace;
    let address: SocketAddr = loaded
        .config
        .services
        .foxglove
        .address
        .parse()
        .map_err(|e| format!("services.foxglove.address: {e}"))?;
    let e = |e: horton_bus::BusError| e.to_string();
    let bus = Bus::join(NAME, &ns).map_err(e)?;
    let ctx = foxglove::Context::new();
    let sensor = Feed::<SensorSample>::new(&bus, &ctx, type_names::SENSOR_SAMPLE)?;
    let setpoint = Feed::<Setpoint>::new(&bus, &ctx, type_names::SETPOINT)?;
    let pose_cmd = Feed::<PoseCommand>::new(&bus, &ctx, type_names::POSE_COMMAND)?;
    let safe_cmd = Feed::<SafeCommand>::new(&bus, &ctx, type_names::SAFE_COMMAND)?;
    let state = Feed::<SupervisorState>::new(&bus, &ctx, type_names::SUPERVISOR_STATE)?;
    let stats = Feed::<DriverStats>::new(&bus, &ctx, type_names::DRIVER_STATS)?;
    let arm = Feed::<ArmState>::new(&bus, &ctx, type_names::ARM_STATE)?;
    let server = foxglove::WebSocketServer::new()
        .name(format!("horton {ns}"))
        .bind(address.ip().to_string(), address.port())
        .context(&ctx)
        .start_blocking()
        .map_err(|e| format!("cannot start the WebSocket server on {address}: {e}"))?;
    let waiter = Waiter::new().map_err(e)?;
    let _attached = (
        waiter.attach(&sensor.sub).map_err(e)?,
        waiter.attach(&setpoint.sub).map_err(e)?,
        waiter.attach(&pose_cmd.sub).map_err(e)?,
        waiter.attach(&safe_cmd.sub).map_err(e)?,
        waiter.attach(&state.sub).map_err(e)?,
        waiter.attach(&stats.sub).map_err(e)?,
        waiter.attach(&arm.sub).map_err(e)?,
    );
    println!(
        "{NAME}: namespace {ns}, serving ws://{}:{} (channels /<topic>, JSON)",
        address.ip(),
        server.port()
    );
    let result = loop {
        match waiter.wait(Duration::from_millis(200)) {
            Ok(Wake::Stop) => break Ok(()),
            Ok(Wake::Ready) => {}
            Err(err) => break Err(err.to_string()),
        }
        let forwarded = sensor
            .forward()
            .and_then(|()| setpoint.forward())
            .and_then(|()| pose_cmd.forward())
            .and_then(|()| safe_cmd.forward())
            .and_then(|()| state.forward())
            .and_then(|()| stats.forward())
            .and_then(|()| arm.forward());
        if let Err(err) = forwarded {
            break Err(err);
        }
    };
    println!(
        "{NAME}: stopping; sent sensor {}, setpoint {}, pose_cmd {}, safe_cmd {}, supervisor_state {}, driver_stats {}, arm_state {}",
        sensor.sent.get(),
        setpoint.sent.get(),
        pose_cmd.sent.get(),
        safe_cmd.sent.get(),
        state.sent.get(),
        stats.sent.get(),
        arm.sent.get()
    );
    server.stop().wait_blocking();
    result
}
