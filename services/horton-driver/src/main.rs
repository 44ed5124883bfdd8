//! horton-driver: the only process that touches the serial port. Robot
//! frames become `sensor` samples; `safe_cmd` (and nothing else) becomes
//! command frames. Without a fresh safe command it sends zeros, never a
//! repeat of an old non-zero command.

mod cycle;
mod link;

use clap::Parser;
use cycle::Cycles;
use horton_bus::{Bus, BusPublisher, BusSubscriber, Waiter, Wake, WakeFd, monotonic_ns};
use horton_config::Config;
use horton_msgs::{DriverStats, SafeCommand, SensorSample};
use horton_protocol::{CommandFrame, Decoder, HostFrame, McuClock, RobotFrame, SensorFrame};
use std::os::fd::AsRawFd;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Exit code for a robot or config the driver refuses (the launcher does not restart it).
const EXIT_REFUSED: u8 = horton_exit::REFUSED;

#[derive(Parser)]
#[command(name = "horton-driver", about = "Horton's serial I/O driver")]
struct Args {
    /// Serial port [default: the config's robot.port]
    #[arg(long)]
    port: Option<String>,
    /// Config file [default: $HORTON_CONFIG, else config/horton.toml]
    #[arg(long)]
    config: Option<PathBuf>,
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err((code, message)) => {
            eprintln!("horton-driver: {message}");
            ExitCode::from(code)
        }
    }
}

struct Ports {
    sensor: BusPublisher<SensorSample>,
    stats: BusPublisher<DriverStats>,
    safe: BusSubscriber<SafeCommand>,
}

/// Everything the driver keeps across reconnects.
struct State {
    seq: u64,
    cycles: Cycles,
    stats: DriverStats,
    decoder_totals: [u64; 4],
}

fn run(args: Args) -> Result<(), (u8, String)> {
    let horton_config::ServiceConfig {
        config,
        namespace: ns,
        ..
    } = horton_config::load_for_service(args.config.as_deref())
        .map_err(|e| (horton_exit::BAD_CONFIG, e.to_string()))?;
    let port_path = args
        .port
        .clone()
        .unwrap_or_else(|| config.robot.port.clone());
    let bus_err = |e: horton_bus::BusError| (horton_exit::SERVICE_FAILED, e.to_string());
    let bus = Bus::join("horton-driver", &ns).map_err(bus_err)?;
    let safe_topic = bus.topic::<SafeCommand>().map_err(bus_err)?;
    // The supervisor must be the only source of what reaches the hardware.
    safe_topic
        .require_single_publisher()
        .map_err(|e| (EXIT_REFUSED, e.to_string()))?;
    let ports = Ports {
        sensor: bus.publisher::<SensorSample>().map_err(bus_err)?,
        stats: bus.publisher::<DriverStats>().map_err(bus_err)?,
        safe: safe_topic.subscriber(8).map_err(bus_err)?,
    };
    let waiter = Waiter::new().map_err(bus_err)?;
    let _safe_attached = waiter.attach(&ports.safe).map_err(bus_err)?;
    println!(
        "horton-driver: namespace {ns}, port {port_path} at {} baud",
        config.robot.baud
    );

    let mut state = State {
        seq: 0,
        cycles: Cycles::default(),
        stats: DriverStats::default(),
        decoder_totals: [0; 4],
    };
    let backoff = Duration::from_secs_f64(config.driver.reconnect_backoff_s);
    let mut said_waiting = false;
    loop {
        let mut port = match link::open(&port_path, config.robot.baud) {
            Ok(p) => p,
            Err(e) => {
                if !said_waiting {
                    println!(
                        "horton-driver: {e}; retrying every {} ms",
                        backoff.as_millis()
                    );
                    said_waiting = true;
                }
                if waiter.wait(backoff).map_err(bus_err)? == Wake::Stop {
                    return Ok(());
                }
                continue;
            }
        };
        let mut decoder = Decoder::<RobotFrame>::new();
        let hold_ms = (config.supervisor.hold_s * 1000.0).round() as u16;
        let hello = link::handshake(
            &mut port,
            &mut decoder,
            config.robot.protocol_version,
            hold_ms,
            Duration::from_secs_f64(config.driver.hello_timeout_s),
        );
        match hello {
            Ok(info) => {
                println!(
                    "horton-driver: connected to the robot on {port_path} (hold {} ms, period {} ms)",
                    info.hold_ms, info.period_ms
                );
            }
            Err((true, why)) => {
                return Err((
                    EXIT_REFUSED,
                    format!("refusing the robot on {port_path}: {why}"),
                ));
            }
            Err((false, why)) => {
                if !said_waiting {
                    println!(
                        "horton-driver: {port_path}: {why}; retrying every {} ms",
                        backoff.as_millis()
                    );
                    said_waiting = true;
                }
                drop(port);
                if waiter.wait(backoff).map_err(bus_err)? == Wake::Stop {
                    return Ok(());
                }
                continue;
            }
        }
        state.cycles.reset_connection();
        let end = connected(
            &config,
            &ports,
            &waiter,
            &mut port,
            &mut decoder,
            &mut state,
        )
        .map_err(bus_err)?;
        state.stats.link_up = 0;
        let d = decoder.stats();
        for (total, n) in state.decoder_totals.iter_mut().zip([
            d.frames_ok,
            d.bad_crc,
            d.malformed + d.oversize + d.bad_version,
            d.dropped_bytes,
        ]) {
            *total += n;
        }
        match end {
            Ended::Stop => {
                // The last thing the robot hears from us is zero.
                let _ = link::write_frame(
                    &mut port,
                    &HostFrame::Command(CommandFrame::zero(0)),
                    &mut Vec::new(),
                );
                println!(
                    "horton-driver: stopping after {} cycles ({} missed), {} keep-alive zeros",
                    state.cycles.cycles_total,
                    state.cycles.missed_total,
                    state.stats.keepalive_total
                );
                return Ok(());
            }
            Ended::LinkLost(why) => {
                println!(
                    "horton-driver: lost the link to the robot on {port_path}: {why}; reconnecting"
                );
                said_waiting = true;
            }
        }
    }
}

enum Ended {
    Stop,
    LinkLost(String),
}

fn sample_from(
    frame: &SensorFrame,
    seq: u64,
    stamp_ns: u64,
    mcu_time_us: u64,
    config: &Config,
) -> SensorSample {
    let alpha = frame.alpha_deg();
    SensorSample {
        seq,
        stamp_ns,
        mcu_time_us,
        temperature_c: frame.temperature_c(),
        angle_deg: std::array::from_fn(|j| {
            config.robot.angle.theta_deg(f64::from(alpha[j])) as f32
        }),
        valid: frame.sample_valid_bits(),
        mcu_seq: frame.seq,
        _pad: 0,
    }
}

fn connected(
    config: &Config,
    ports: &Ports,
    waiter: &Waiter,
    port: &mut serialport::TTYPort,
    decoder: &mut Decoder<RobotFrame>,
    state: &mut State,
) -> Result<Ended, horton_bus::BusError> {
    let fd = WakeFd::new(port.as_raw_fd())?;
    let _fd_attached = waiter.attach_fd(&fd)?;
    let period_ns = u64::from(config.robot.period_ms) * 1_000_000;
    let keepalive_ns = (config.driver.keepalive_s * 1e9) as u64;
    let max_age_ns = (config.supervisor.sensor_age_max_s * 1e9) as u64;
    let mut clock = McuClock::new();
    let mut buf = [0u8; 1024];
    let mut scratch = Vec::with_capacity(64);
    let mut frames = Vec::with_capacity(8);
    let mut cmd_seq: u32 = 0;
    let mut last_write_ns = monotonic_ns();
    let mut next_stats_ns = last_write_ns + 1_000_000_000;
    state.stats.link_up = 1;
    loop {
        let now = monotonic_ns();
        let until_keepalive = (last_write_ns + keepalive_ns).saturating_sub(now);
        if waiter.wait(Duration::from_nanos(until_keepalive.max(100_000)))? == Wake::Stop {
            return Ok(Ended::Stop);
        }

        // Robot -> bus.
        frames.clear();
        if let Err(why) = link::read_available(port, &mut buf, |bytes| {
            decoder.feed(bytes, |f| frames.push(f))
        }) {
            return Ok(Ended::LinkLost(why));
        }
        for frame in frames.drain(..) {
            match frame {
                RobotFrame::Sensor(f) => {
                    let decode_ns = monotonic_ns();
                    let sample = sample_from(
                        &f,
                        state.seq,
                        decode_ns,
                        clock.extend(f.mcu_time_us),
                        config,
                    );
                    ports.sensor.send(sample)?;
                    state.cycles.on_sample(state.seq, decode_ns);
                    state.seq += 1;
                }
                RobotFrame::Hello(h) => {
                    // An unasked hello: the robot rebooted; its clock starts again.
                    clock.reset();
                    if h.hold_ms != (config.supervisor.hold_s * 1000.0).round() as u16
                        || h.protocol_version != config.robot.protocol_version
                    {
                        return Ok(Ended::LinkLost(format!(
                            "the robot rebooted with hold {} ms, protocol {}",
                            h.hold_ms, h.protocol_version
                        )));
                    }
                    println!("horton-driver: the robot rebooted (hello received)");
                }
            }
        }

        // Bus -> robot: the newest safe command that answers a fresh sample.
        let mut newest: Option<SafeCommand> = None;
        ports.safe.drain(|c| newest = Some(c))?;
        let now = monotonic_ns();
        if let Some(cmd) = newest
            && state
                .cycles
                .accept(cmd.sensor_seq, now, max_age_ns, period_ns)
        {
            let frame = CommandFrame::from_duty(cmd_seq, &cmd.duty);
            if let Err(why) = link::write_frame(port, &HostFrame::Command(frame), &mut scratch) {
                return Ok(Ended::LinkLost(why));
            }
            cmd_seq = cmd_seq.wrapping_add(1);
            last_write_ns = monotonic_ns();
        }
        if monotonic_ns() >= last_write_ns + keepalive_ns {
            if let Err(why) = link::write_frame(
                port,
                &HostFrame::Command(CommandFrame::zero(cmd_seq)),
                &mut scratch,
            ) {
                return Ok(Ended::LinkLost(why));
            }
            cmd_seq = cmd_seq.wrapping_add(1);
            last_write_ns = monotonic_ns();
            state.stats.keepalive_total += 1;
        }
        state.cycles.count_unanswered(monotonic_ns(), period_ns);

        let now = monotonic_ns();
        if now >= next_stats_ns {
            publish_stats(ports, state, decoder, now)?;
            next_stats_ns = now + 1_000_000_000;
        }
    }
}

fn publish_stats(
    ports: &Ports,
    state: &mut State,
    decoder: &Decoder<RobotFrame>,
    now: u64,
) -> Result<(), horton_bus::BusError> {
    let d = decoder.stats();
    let (n, [p50, p99, p999, max]) = state.cycles.take_window();
    let s = &mut state.stats;
    s.stamp_ns = now;
    s.window_cycles = n as u64;
    (
        s.latency_p50_ns,
        s.latency_p99_ns,
        s.latency_p999_ns,
        s.latency_max_ns,
    ) = (p50, p99, p999, max);
    s.cycles_total = state.cycles.cycles_total;
    s.missed_total = state.cycles.missed_total;
    // Decoder counts are per connection; keep running totals across reconnects.
    let current = [
        d.frames_ok,
        d.bad_crc,
        d.malformed + d.oversize + d.bad_version,
        d.dropped_bytes,
    ];
    s.frames_ok_total = state.decoder_totals[0] + current[0];
    s.bad_crc_total = state.decoder_totals[1] + current[1];
    s.malformed_total = state.decoder_totals[2] + current[2];
    s.dropped_bytes_total = state.decoder_totals[3] + current[3];
    ports.stats.send(*s)?;
    s.seq += 1;
    Ok(())
}
