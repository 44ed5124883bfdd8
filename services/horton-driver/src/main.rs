//! horton-driver: the only process that touches the serial port. Robot
//! frames become `sensor` samples; `safe_cmd` from the supervisor the
//! launcher started (and nothing else) becomes command frames. Without a
//! fresh safe command it sends zeros, never a repeat of an old non-zero
//! command.
//!
//! This is the shell: it opens the port, reads and writes bytes, sleeps on
//! the port and the bus, and publishes. Every decision is made by
//! `horton_driver_core::Driver`, with the time passed in.

mod link;

use clap::Parser;
use horton_bus::{
    Attachment, Bus, BusPublisher, BusSubscriber, Origin, Waiter, Wake, WakeFd, monotonic_ns,
    realtime, run_state,
};
use horton_driver_core::{Driver, Event, Outbox, Publisher, Settings};
use horton_msgs::{DriverStats, SafeCommand, SensorSample};
use serialport::TTYPort;
use std::os::fd::AsRawFd;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Exit code for a robot or config the driver refuses (the launcher does not restart it).
const EXIT_REFUSED: u8 = horton_exit::REFUSED;
const EXIT_BUS: u8 = horton_exit::SERVICE_FAILED;
const STATS_EVERY_NS: u64 = 1_000_000_000;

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

type Failure = (u8, String);

fn bus_err(e: horton_bus::BusError) -> Failure {
    (EXIT_BUS, e.to_string())
}

/// The shell's I/O: bus ports, the waiter, and where the run state is.
struct Shell<'a> {
    ns: String,
    port_path: String,
    backoff_ms: u128,
    sensor: BusPublisher<SensorSample>,
    stats: BusPublisher<DriverStats>,
    safe: &'a BusSubscriber<SafeCommand>,
    waiter: &'a Waiter,
    next_stats_ns: u64,
    safe_batch: Vec<(SafeCommand, Origin)>,
}

enum Ended {
    Stop,
    Closed,
}

fn run(args: Args) -> Result<(), Failure> {
    let horton_config::ServiceConfig {
        config,
        namespace: ns,
        ..
    } = horton_config::load_for_service(args.config.as_deref())
        .map_err(|e| (horton_exit::BAD_CONFIG, e.to_string()))?;
    let rt = &config.services.driver;
    realtime::apply("horton-driver", rt.rt_priority, rt.locks_memory());
    let port_path = args
        .port
        .clone()
        .unwrap_or_else(|| config.robot.port.clone());
    let bus = Bus::join("horton-driver", &ns).map_err(bus_err)?;
    let safe_topic = bus.topic::<SafeCommand>().map_err(bus_err)?;
    // The supervisor must be the only source of what reaches the hardware.
    safe_topic
        .require_single_publisher()
        .map_err(|e| (EXIT_REFUSED, e.to_string()))?;
    let safe = safe_topic.subscriber(8).map_err(bus_err)?;
    let waiter = Waiter::new().map_err(bus_err)?;
    let _safe_attached = waiter.attach(&safe).map_err(bus_err)?;
    let mut shell = Shell {
        backoff_ms: (config.driver.reconnect_backoff_s * 1000.0).round() as u128,
        sensor: bus.publisher::<SensorSample>().map_err(bus_err)?,
        stats: bus.publisher::<DriverStats>().map_err(bus_err)?,
        safe: &safe,
        waiter: &waiter,
        next_stats_ns: monotonic_ns() + STATS_EVERY_NS,
        safe_batch: Vec::with_capacity(8),
        ns: ns.clone(),
        port_path: port_path.clone(),
    };
    println!(
        "horton-driver: namespace {ns}, port {port_path} at {} baud; obeying safe_cmd only from the supervisor in {}",
        config.robot.baud,
        run_state::supervisor_pid_path(&ns)
            .map(|p| p.display().to_string())
            .unwrap_or_else(|e| format!("(none: {e}; obeying nobody)"))
    );
    let mut driver = Driver::new(Settings::from_config(&config));
    let mut out = Outbox::default();
    // Lockstep: open the port only once the simulator has started the run,
    // so that the hello exchange happens at simulated time 0 whatever the
    // processes' start-up took (docs/ARCHITECTURE.md section 11).
    if let Some(clock) = horton_bus::lockstep::global() {
        while !clock.started() {
            if waiter.wait(Duration::from_millis(2)).map_err(bus_err)? == Wake::Stop {
                return Ok(());
            }
        }
    }
    loop {
        let now = monotonic_ns();
        if !driver.wants_port(now) {
            if shell.sleep(&driver)? == Wake::Stop {
                return Ok(());
            }
            shell.take_safe_cmds(&mut driver, &mut out)?;
            shell.flush(&mut driver, None, &mut out)?;
            continue;
        }
        match link::open(&port_path, config.robot.baud) {
            Err(why) => {
                driver.on_open_failed(now, why, &mut out);
                shell.flush(&mut driver, None, &mut out)?;
            }
            Ok(mut port) => {
                driver.on_port_opened(monotonic_ns(), &mut out);
                if let Ended::Stop = shell.connected(&mut driver, &mut port, &mut out)? {
                    return Ok(());
                }
            }
        }
    }
}

impl Shell<'_> {
    /// Sleeps until the driver's next deadline, the stats, or an input.
    fn sleep(&self, driver: &Driver) -> Result<Wake, Failure> {
        self.sleep_watching(driver, None).map(|(wake, _)| wake)
    }

    /// [`sleep`](Self::sleep), and whether `watched` woke it.
    fn sleep_watching(
        &self,
        driver: &Driver,
        watched: Option<&Attachment<'_, '_>>,
    ) -> Result<(Wake, bool), Failure> {
        let now = monotonic_ns();
        let until = driver.next_wake_ns().min(self.next_stats_ns);
        self.waiter
            .wait_watching(
                Duration::from_nanos(until.saturating_sub(now).max(100_000)),
                watched,
            )
            .map_err(bus_err)
    }

    /// The port is open: serve it until the driver closes it or we are stopped.
    fn connected(
        &mut self,
        driver: &mut Driver,
        port: &mut TTYPort,
        out: &mut Outbox,
    ) -> Result<Ended, Failure> {
        let fd = WakeFd::new(port.as_raw_fd()).map_err(bus_err)?;
        let fd_attached = self.waiter.attach_fd(&fd).map_err(bus_err)?;
        let mut buf = [0u8; 1024];
        loop {
            if self.flush(driver, Some(port), out)? {
                return Ok(Ended::Closed);
            }
            let (wake, port_ready) = self.sleep_watching(driver, Some(&fd_attached))?;
            if wake == Wake::Stop {
                driver.on_stop(out);
                let _ = link::write_all(port, &out.tx);
                print_totals(driver);
                return Ok(Ended::Stop);
            }
            // Robot -> bus: publish at once, the supervisor is waiting. Only
            // when the port woke us: polling it on a wake-up for a safe_cmd
            // or a deadline finds nothing, and on a pseudo-terminal that poll
            // can sleep on the kernel's delivery work (link::read_available).
            if port_ready
                && let Err(why) = link::read_available(port, &mut buf, |bytes| {
                    driver.on_bytes(monotonic_ns(), bytes, out)
                })
            {
                driver.on_link_lost(monotonic_ns(), why, out);
            }
            self.publish_samples(out)?;
            // Bus -> robot.
            self.take_safe_cmds(driver, out)?;
            driver.advance_to(monotonic_ns(), out);
        }
    }

    /// Hands every queued safe command to the driver with its publisher,
    /// reading the launcher's supervisor pid when the driver asks.
    fn take_safe_cmds(&mut self, driver: &mut Driver, out: &mut Outbox) -> Result<(), Failure> {
        let batch = &mut self.safe_batch;
        batch.clear();
        self.safe
            .drain_with_origin(|cmd, origin| batch.push((cmd, origin)))
            .map_err(bus_err)?;
        for &(cmd, origin) in batch.iter() {
            let now = monotonic_ns();
            if driver.supervisor_pid_due(now, origin.publisher_id) {
                driver.set_supervisor_pid(now, run_state::read_supervisor_pid(&self.ns));
            }
            let publisher = Publisher {
                id: origin.publisher_id,
                pid: origin.pid,
            };
            driver.on_safe_cmd(cmd, publisher, out);
        }
        Ok(())
    }

    fn publish_samples(&self, out: &mut Outbox) -> Result<(), Failure> {
        for s in out.samples.drain(..) {
            self.sensor.send(s).map_err(bus_err)?;
        }
        Ok(())
    }

    /// Sends the driver's bytes, publishes its samples and stats, acts on its
    /// events. True when the port is to be closed.
    fn flush(
        &mut self,
        driver: &mut Driver,
        port: Option<&mut TTYPort>,
        out: &mut Outbox,
    ) -> Result<bool, Failure> {
        if let Some(port) = port
            && !out.tx.is_empty()
            && let Err(why) = link::write_all(port, &out.tx)
        {
            out.tx.clear();
            driver.on_link_lost(monotonic_ns(), why, out);
        }
        out.tx.clear();
        self.publish_samples(out)?;
        let path = &self.port_path;
        for event in out.events.drain(..) {
            match event {
                Event::Retrying(why) => println!(
                    "horton-driver: {path}: {why}; retrying every {} ms",
                    self.backoff_ms
                ),
                Event::Connected { hold_ms, period_ms } => println!(
                    "horton-driver: connected to the robot on {path} (hold {hold_ms} ms, period {period_ms} ms)"
                ),
                Event::Refused(why) => {
                    return Err((EXIT_REFUSED, format!("refusing the robot on {path}: {why}")));
                }
                Event::LinkLost(why) => println!(
                    "horton-driver: lost the link to the robot on {path}: {why}; reconnecting"
                ),
                Event::Rebooted => println!("horton-driver: the robot rebooted (hello received)"),
                Event::ForeignPublisher {
                    publisher,
                    supervisor_pid,
                } => eprintln!(
                    "horton-driver: refusing safe_cmd from publisher {:x} of pid {}: not the supervisor the launcher started ({}); sending zeros instead",
                    publisher.id,
                    publisher.pid.map_or("unknown".into(), |p| p.to_string()),
                    supervisor_pid
                        .map_or("no supervisor pid recorded".into(), |p| format!("pid {p}"))
                ),
            }
        }
        let now = monotonic_ns();
        if now >= self.next_stats_ns {
            self.stats.send(driver.stats(now)).map_err(bus_err)?;
            self.next_stats_ns = now + STATS_EVERY_NS;
        }
        Ok(std::mem::take(&mut out.close_port))
    }
}

fn print_totals(driver: &Driver) {
    let (cycles, missed) = driver.cycles();
    let c = driver.counters();
    println!(
        "horton-driver: stopping after {cycles} cycles ({missed} missed), {} keep-alive zeros; \
         {} frames stale on arrival, {} answers stale at write, {} robot clock faults, \
         {} safe_cmd samples refused from other publishers",
        driver.keepalive_total(),
        c.stale_on_arrival,
        c.stale_at_write,
        c.clock_faults,
        c.foreign_samples
    );
}
