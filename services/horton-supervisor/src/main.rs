//! horton-supervisor: for each sensor sample, exactly one `SafeCommand`,
//! gated by `horton_safety::Supervisor::gate` (the safety rule lives there,
//! in crates/horton-safety/src/gate.rs). This file only wires topics to it;
//! pairing.rs says which sample a command answers, sensor_watch.rs when
//! (in lockstep) the supervisor sleeps through samples.

mod pairing;
mod sensor_watch;

use clap::Parser;
use horton_bus::{Bus, Waiter, Wake, monotonic_ns, realtime};
use horton_msgs::{ArmState, PoseCommand, SafeCommand, SensorSample, SupervisorState};
use horton_safety::Supervisor;
use pairing::Pairing;
use sensor_watch::{Answered, SensorWatch};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Exit code for a config the supervisor refuses (the launcher does not restart it).
const EXIT_REFUSED: u8 = horton_exit::REFUSED;

#[derive(Parser)]
#[command(name = "horton-supervisor", about = "Horton's safety supervisor")]
struct Args {
    /// Config file [default: $HORTON_CONFIG, else config/horton.toml]
    #[arg(long)]
    config: Option<PathBuf>,
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err((code, message)) => {
            eprintln!("horton-supervisor: {message}");
            ExitCode::from(code)
        }
    }
}

/// Follows the launcher's arm state; says so when it changes.
fn apply_arm_state(supervisor: &mut Supervisor, state: ArmState) {
    let before = (supervisor.is_armed(), supervisor.is_estopped());
    if state.estop != 0 {
        supervisor.estop();
    } else if state.armed != 0 {
        supervisor.arm();
    } else {
        supervisor.disarm();
    }
    let after = (supervisor.is_armed(), supervisor.is_estopped());
    if after != before {
        let word = match after {
            (_, true) => "E-STOP (latched until armed)",
            (true, false) => "armed",
            (false, false) => "disarmed",
        };
        println!("horton-supervisor: {word}");
    }
}

fn run(args: Args) -> Result<(), (u8, String)> {
    let horton_config::ServiceConfig {
        path,
        config,
        namespace: ns,
    } = horton_config::load_for_service(args.config.as_deref())
        .map_err(|e| (horton_exit::BAD_CONFIG, e.to_string()))?;
    let rt = &config.services.supervisor;
    realtime::apply("horton-supervisor", rt.rt_priority, rt.locks_memory());
    let mut supervisor = Supervisor::new(
        config.thermal_models(),
        config.supervisor_limits(),
        config.supervisor.start_armed,
    )
    .map_err(|report| {
        (
            EXIT_REFUSED,
            format!(
                "refusing to run: {} fails verification: {}",
                path.display(),
                report.failures().join("; ")
            ),
        )
    })?;

    let bus_err = |e: horton_bus::BusError| (horton_exit::SERVICE_FAILED, e.to_string());
    let bus = Bus::join("horton-supervisor", &ns).map_err(bus_err)?;
    let safe_topic = bus.topic::<SafeCommand>().map_err(bus_err)?;
    // Only one gate may feed the driver: refuse a safe_cmd that allows more.
    safe_topic
        .require_single_publisher()
        .map_err(|e| (EXIT_REFUSED, e.to_string()))?;
    let safe_pub = safe_topic.publisher().map_err(bus_err)?;
    // One state sample per gated sample, for the status line and the log.
    let state_pub = bus.publisher::<SupervisorState>().map_err(bus_err)?;
    let sensor_sub = bus.subscriber::<SensorSample>(16).map_err(bus_err)?;
    let pose_sub = bus.subscriber::<PoseCommand>(16).map_err(bus_err)?;
    // Under a launcher, arming is the launcher's: it publishes the state every
    // tick. A (re)started supervisor stays disarmed until it hears it, so an
    // e-stop survives a supervisor restart. Alone, the config decides.
    let arm_topic = bus.topic::<ArmState>().map_err(bus_err)?;
    let arm_sub = arm_topic.subscriber(4).map_err(bus_err)?;
    if arm_topic.publisher_count() > 0 {
        supervisor.disarm();
    }
    let waiter = Waiter::new().map_err(bus_err)?;
    let _pose_wakes = waiter.attach(&pose_sub).map_err(bus_err)?;
    let _arm_wakes = waiter.attach(&arm_sub).map_err(bus_err)?;
    let mut sensor_wakes = Some(waiter.attach(&sensor_sub).map_err(bus_err)?);

    let wait_ns = (config.supervisor.pose_cmd_wait_s * 1e9) as u64;
    let mut pairing = Pairing::new(wait_ns);
    // In lockstep, sensor samples wake it only while the controller leaves
    // them unanswered; in real time, always (sensor_watch.rs says why).
    let mut watch = horton_bus::lockstep::global()
        .map(|_| SensorWatch::new(u64::from(config.robot.period_ms) * 1_000_000, wait_ns));
    println!(
        "horton-supervisor: namespace {ns}, T_max {} C, gamma {}, bound horizon {:.4} s, {}",
        config.supervisor.t_max_c,
        config.supervisor.gamma,
        supervisor.limits().bound_horizon_s(),
        if supervisor.is_armed() {
            "armed"
        } else {
            "disarmed"
        }
    );

    let mut answers = Vec::with_capacity(4);
    let mut published: u64 = 0;
    loop {
        let now = monotonic_ns();
        let timeout = [
            pairing.time_left_ns(now),
            watch.as_ref().and_then(|w| w.time_left_ns(now)),
        ]
        .into_iter()
        .flatten()
        .min()
        .map_or(Duration::from_millis(100), Duration::from_nanos);
        if waiter.wait(timeout).map_err(bus_err)? == Wake::Stop {
            break;
        }
        if let Some(state) = arm_sub.latest().map_err(bus_err)? {
            apply_arm_state(&mut supervisor, state);
            // Lockstep: the run starts only once the launcher's arm state is
            // in force here (docs/ARCHITECTURE.md section 11).
            if let Some(clock) = horton_bus::lockstep::global()
                && !clock.is_ready(horton_bus::lockstep::Slot::Supervisor)
            {
                clock.report(horton_bus::lockstep::Slot::Supervisor, u64::MAX);
            }
        }
        sensor_sub
            .drain(|s| answers.extend(pairing.on_sensor(s, monotonic_ns()).into_iter().flatten()))
            .map_err(bus_err)?;
        pose_sub
            .drain(|c| answers.extend(pairing.on_pose_cmd(c)))
            .map_err(bus_err)?;
        answers.extend(pairing.on_time(monotonic_ns()));
        let mut answered = Answered::default();
        for (sample, request) in answers.drain(..) {
            answered.by_pose_cmd |= request.is_some();
            answered.without_pose_cmd |= request.is_none();
            let cmd = supervisor.gate(&sample, request.as_ref(), monotonic_ns());
            safe_pub.send(cmd).map_err(bus_err)?;
            state_pub.send(*supervisor.state()).map_err(bus_err)?;
            published += 1;
        }
        if let Some(watch) = watch.as_mut() {
            watch.after_wake(answered, monotonic_ns());
            match (watch.listening(), sensor_wakes.is_some()) {
                (true, false) => {
                    sensor_wakes = Some(waiter.attach(&sensor_sub).map_err(bus_err)?);
                }
                (false, true) => sensor_wakes = None,
                _ => {}
            }
        }
    }
    println!("horton-supervisor: stopping after {published} safe commands");
    Ok(())
}
