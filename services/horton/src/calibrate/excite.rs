//! `horton calibrate-excite` (hidden): the excitation as the stack's pose
//! controller. `horton calibrate` starts it through `horton up --controller`,
//! so the supervisor gates every duty it asks for. On each sensor sample it
//! calls the pure state machine (`crates/horton-calib/src/schedule.rs`) with
//! the sample's stamp and readings and publishes its duties as a
//! `PoseCommand` answering that sample. It writes where it is to the
//! progress file (`horton calibrate` draws its bar from it) and each wire's
//! span to the spans file; once every wire is done it asks for nothing more
//! (the supervisor then sends zeros) and waits to be stopped.

use super::progress::{Progress, write_atomically};
use horton_bus::{Bus, Waiter, Wake, monotonic_ns};
use horton_calib::{Event, Excitation, ExcitationPlan, Phase};
use horton_msgs::{PoseCommand, SMA_COUNT, SMA_NAMES, SensorSample};
use std::path::PathBuf;
use std::time::Duration;

pub struct ExciteArgs {
    pub wires: Vec<usize>,
    pub ceiling_c: f64,
    pub progress: PathBuf,
    pub spans: PathBuf,
}

pub fn run(args: ExciteArgs) -> u8 {
    let loaded = match horton_config::load_for_service(None) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("horton calibrate-excite: {e}");
            return horton_exit::BAD_CONFIG;
        }
    };
    match excite(args, loaded) {
        Ok(()) => horton_exit::OK,
        Err(e) => {
            eprintln!("horton calibrate-excite: {e}");
            horton_exit::SERVICE_FAILED
        }
    }
}

fn excite(args: ExciteArgs, loaded: horton_config::ServiceConfig) -> Result<(), String> {
    let config = loaded.config;
    let plan = ExcitationPlan::standard(args.wires.clone(), args.ceiling_c);
    let problems = plan.problems(config.supervisor.t_max_c);
    if !problems.is_empty() {
        return Err(problems.join("; "));
    }
    let mut excitation = Excitation::new(plan, &config.thermal_models());
    let e = |e: horton_bus::BusError| e.to_string();
    let bus = Bus::join("horton-calibrate-excite", &loaded.namespace).map_err(e)?;
    let pose_pub = bus.publisher::<PoseCommand>().map_err(e)?;
    let sensor_sub = bus.subscriber::<SensorSample>(4).map_err(e)?;
    let waiter = Waiter::new().map_err(e)?;
    let _a = waiter.attach(&sensor_sub).map_err(e)?;
    // Lockstep: subscribed, so the run may start (services/horton/src/up/mod.rs
    // names this controller a participant); no timed work of its own.
    if let Some(clock) = horton_bus::lockstep::global() {
        clock.report(horton_bus::lockstep::Slot::Controller, u64::MAX);
    }
    println!(
        "horton calibrate-excite: wires {}, ceiling {} C",
        args.wires
            .iter()
            .map(|&w| SMA_NAMES[w])
            .collect::<Vec<_>>()
            .join(","),
        args.ceiling_c
    );
    let steps = excitation.plan().steps.len();
    let mut spans = String::new();
    let mut span_start_ns = 0u64;
    let mut seq = 0u64;
    let mut last_progress_ns = 0u64;
    loop {
        if waiter.wait(Duration::from_millis(200)).map_err(e)? == Wake::Stop {
            break;
        }
        let Some(sample) = sensor_sub.latest().map_err(e)? else {
            continue;
        };
        if excitation.is_done() {
            continue;
        }
        let readings: [f64; SMA_COUNT] = std::array::from_fn(|w| {
            if sample.temperature_valid(w) {
                f64::from(sample.temperature_c[w])
            } else {
                f64::NAN
            }
        });
        let out = excitation.on_sample(sample.stamp_ns as f64 * 1e-9, &readings);
        pose_pub
            .send(PoseCommand {
                seq,
                stamp_ns: monotonic_ns(),
                sensor_seq: sample.seq,
                duty: out.duty.map(|u| u as f32),
            })
            .map_err(e)?;
        seq += 1;
        for event in excitation.take_events() {
            match event {
                Event::WireStarted { wire } => {
                    span_start_ns = sample.stamp_ns;
                    println!("calibrate: {} started", SMA_NAMES[wire]);
                }
                Event::CeilingReached {
                    wire,
                    step,
                    reading_c,
                } => println!(
                    "calibrate: {} step {step} cut at the ceiling, reading {reading_c:.2} C",
                    SMA_NAMES[wire]
                ),
                Event::CoolDownTimedOut { wire, reading_c } => println!(
                    "calibrate: {} did not cool down in time (reading {reading_c:.2} C); going on",
                    SMA_NAMES[wire]
                ),
                Event::WireDone { wire } => {
                    println!("calibrate: {} done", SMA_NAMES[wire]);
                    spans.push_str(&format!("{wire} {span_start_ns} {}\n", sample.stamp_ns));
                    write_atomically(&args.spans, &spans).map_err(|e| e.to_string())?;
                }
            }
        }
        let now = monotonic_ns();
        if excitation.is_done() || now.saturating_sub(last_progress_ns) >= 100_000_000 {
            last_progress_ns = now;
            let (phase_index, phase_name) = match out.phase {
                Phase::Idle => (0, "idle".to_string()),
                Phase::Rest => (0, "rest".to_string()),
                Phase::Step(i) => (1 + i, format!("step {}", i + 1)),
                Phase::CoolDown => (1 + steps, "cool-down".to_string()),
                Phase::Done => (2 + steps, "done".to_string()),
            };
            let wire = out.wire_in_plan.map(|i| args.wires[i]);
            let progress = Progress {
                wires_done: excitation.wires_done(),
                wires_total: args.wires.len(),
                phase_index,
                phases: 2 + steps,
                wire,
                phase: phase_name,
                reading_c: wire.map_or(f64::NAN, |w| readings[w]),
                done: excitation.is_done(),
            };
            write_atomically(&args.progress, &progress.to_line()).map_err(|e| e.to_string())?;
        }
    }
    println!("horton calibrate-excite: stopping after {seq} pose commands");
    Ok(())
}
