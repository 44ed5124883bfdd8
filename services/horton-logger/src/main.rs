//! horton-logger: records every sample of the five topics, with its receive
//! time, to `<log-dir>/horton.hlog` (format: the `horton-log` crate).
//!
//! It never slows the loop: the topics use safe overflow, so a logger that
//! falls behind loses its oldest queued samples and publishers never wait.
//! It counts the sequence gaps that causes and says so. It wakes once per
//! sensor sample (whose `recv_ns` is then its arrival here, which tests use
//! to tell a sample that reached the host stale) and drains every topic at
//! each wake-up, and on a timer (`batch_interval`) when no sensor samples
//! come: one wake-up per period instead of one per sample of each topic.
//! The other topics' `recv_ns` is thus up to a period late. Records of one
//! drain are written topic by topic, so the file is in receive order per
//! topic, not across topics (sort by `recv_ns` for that).

mod logfile;
mod loss;

use clap::Parser;
use horton_bus::{Bus, BusSubscriber, TopicSample, Waiter, Wake, monotonic_ns};
use horton_log::{GapCounter, LogError, Sample, Session, TOPICS};
use horton_msgs::{DriverStats, PoseCommand, SafeCommand, SensorSample, Setpoint, SupervisorState};
use logfile::{LOG_FILE_NAME, Log};
use loss::LossReport;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Buffered records reach the file at least this often.
const FLUSH_INTERVAL_NS: u64 = 100_000_000;
/// The longest time between drains (a termination signal wakes it at once).
const BATCH_MAX: Duration = Duration::from_millis(50);
/// The environment variable through which the launcher passes the log directory.
const LOG_DIR_ENV: &str = "HORTON_LOG_DIR";

#[derive(Parser)]
#[command(
    name = "horton-logger",
    about = "Records every topic of the stack to a log file"
)]
struct Args {
    /// Directory of the log file [default: $HORTON_LOG_DIR, else "."]
    #[arg(long)]
    log_dir: Option<PathBuf>,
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
            eprintln!("horton-logger: {e}");
            return ExitCode::from(horton_exit::BAD_CONFIG);
        }
    };
    match run(args, loaded) {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("horton-logger: {message}");
            ExitCode::from(horton_exit::SERVICE_FAILED)
        }
    }
}

/// The subscribers, one per topic.
struct Inputs {
    sensor: BusSubscriber<SensorSample>,
    setpoint: BusSubscriber<Setpoint>,
    pose_cmd: BusSubscriber<PoseCommand>,
    safe_cmd: BusSubscriber<SafeCommand>,
    driver_stats: BusSubscriber<DriverStats>,
    supervisor_state: BusSubscriber<SupervisorState>,
}

/// Writes samples and counts them; keeps the first write error.
struct Recorder {
    log: Log,
    gaps: GapCounter,
    error: Option<LogError>,
    unflushed: bool,
}

impl Recorder {
    fn record(&mut self, sample: Sample) {
        let recv_ns = monotonic_ns();
        self.gaps.observe(sample.topic(), sample.seq());
        if self.error.is_none() {
            self.error = self.log.write_sample(recv_ns, sample).err();
            self.unflushed = true;
        }
    }

    /// Drains one subscriber; a receive error is reported (once a second at
    /// most, by the caller) and does not stop the logger.
    fn drain<T: TopicSample + Into<Sample>>(&mut self, sub: &BusSubscriber<T>) -> Option<String> {
        sub.drain(|s| self.record(s.into()))
            .err()
            .map(|e| e.to_string())
    }

    /// Drains every topic; the receive errors, per topic.
    fn drain_all(&mut self, inputs: &Inputs) -> [Option<String>; 6] {
        [
            self.drain(&inputs.sensor),
            self.drain(&inputs.setpoint),
            self.drain(&inputs.pose_cmd),
            self.drain(&inputs.safe_cmd),
            self.drain(&inputs.driver_stats),
            self.drain(&inputs.supervisor_state),
        ]
    }
}

/// The longest the logger sleeps without a sensor sample: at most
/// [`BATCH_MAX`], and short enough that a subscriber buffer of
/// `buffer_samples` holds four drains' worth of samples at the loop's
/// period (the busiest topics carry one sample per period).
fn batch_interval(buffer_samples: usize, period_s: f64) -> Duration {
    let fill_s = buffer_samples as f64 * period_s / 4.0;
    Duration::from_secs_f64(fill_s.clamp(0.001, BATCH_MAX.as_secs_f64()))
}

fn run(args: Args, loaded: horton_config::ServiceConfig) -> Result<(), String> {
    let horton_config::ServiceConfig {
        config,
        namespace: ns,
        ..
    } = loaded;
    let log_dir = args
        .log_dir
        .or_else(|| {
            std::env::var_os(LOG_DIR_ENV)
                .filter(|d| !d.is_empty())
                .map(PathBuf::from)
        })
        .unwrap_or_else(|| PathBuf::from("."));
    std::fs::create_dir_all(&log_dir)
        .map_err(|e| format!("cannot create {}: {e}", log_dir.display()))?;

    // Subscribe before the file exists: once its session record is there,
    // every later sample is recorded (the process tests rely on it).
    let bus_err = |e: horton_bus::BusError| e.to_string();
    let bus = Bus::join("horton-logger", &ns).map_err(bus_err)?;
    let buffer = config.logger.buffer_samples;
    let inputs = Inputs {
        sensor: bus.subscriber(buffer).map_err(bus_err)?,
        setpoint: bus.subscriber(buffer).map_err(bus_err)?,
        pose_cmd: bus.subscriber(buffer).map_err(bus_err)?,
        safe_cmd: bus.subscriber(buffer).map_err(bus_err)?,
        driver_stats: bus.subscriber(buffer).map_err(bus_err)?,
        supervisor_state: bus.subscriber(buffer).map_err(bus_err)?,
    };
    let waiter = Waiter::new().map_err(bus_err)?;
    let batch = batch_interval(buffer, config.robot.period_s());
    // The sensor samples wake it, in lockstep too: between two sensor
    // samples each topic queues about one period's samples, however fast
    // simulated time runs, far below the buffer (and a loss would be
    // counted as a gap, not hidden).
    let _attached = waiter.attach(&inputs.sensor).map_err(bus_err)?;
    if let Some(clock) = horton_bus::lockstep::global() {
        // The run starts only once every topic is subscribed here
        // (docs/ARCHITECTURE.md section 11), so no early sample is missed.
        clock.report(
            horton_bus::lockstep::Slot::Logger,
            horton_bus::lockstep::NO_LIMIT,
        );
    }

    let start_ns = monotonic_ns();
    let session = Session {
        start_mono_ns: start_ns,
        start_unix_ns: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64),
        pid: std::process::id(),
        namespace: ns.clone(),
        writer: format!("horton-logger {}", env!("CARGO_PKG_VERSION")),
        config_toml: config.to_toml(),
    };
    let path = log_dir.join(LOG_FILE_NAME);
    let opened = logfile::open(&path, &session)?;
    let mut rec = Recorder {
        log: opened.log,
        gaps: GapCounter::new(),
        error: None,
        unflushed: false,
    };
    rec.log
        .flush()
        .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    println!(
        "horton-logger: namespace {ns}, buffer {buffer} samples per topic, draining at least every {} ms, recording to {} ({})",
        batch.as_secs_f64() * 1e3,
        path.display(),
        opened.how
    );

    let mut last_flush_ns = start_ns;
    let mut loss = LossReport::default();
    let mut receive_errors: u64 = 0;
    let mut last_error_report_ns: Option<u64> = None;
    loop {
        // A drain at least every `batch` (wall clock), sooner on a sample.
        if waiter.wait(batch).map_err(bus_err)? == Wake::Stop {
            break;
        }
        let errors = rec.drain_all(&inputs);
        if let Some(e) = rec.error.take() {
            return Err(format!("cannot write {}: {e}", path.display()));
        }
        let now = monotonic_ns();
        if rec.unflushed && now.saturating_sub(last_flush_ns) >= FLUSH_INTERVAL_NS {
            rec.log
                .flush()
                .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
            rec.unflushed = false;
            last_flush_ns = now;
        }
        if let Some(line) = loss.check(now, &rec.gaps.lost()) {
            eprintln!("{line}");
        }
        for e in errors.iter().flatten() {
            receive_errors += 1;
            if last_error_report_ns.is_none_or(|t| now.saturating_sub(t) >= 1_000_000_000) {
                eprintln!("horton-logger: {e} ({receive_errors} receive errors so far)");
                last_error_report_ns = Some(now);
            }
        }
    }

    // What came since the last drain.
    for sub_error in rec.drain_all(&inputs).into_iter().flatten() {
        eprintln!("horton-logger: {sub_error}");
    }
    if let Some(e) = rec.error.take() {
        return Err(format!("cannot write {}: {e}", path.display()));
    }
    rec.log
        .flush()
        .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    let _ = rec.log.get_ref().get_ref().sync_data();
    let counts: Vec<String> = TOPICS
        .iter()
        .map(|&t| {
            let s = rec.gaps.stats(t);
            format!("{} {} ({} lost)", t.suffix(), s.samples, s.lost)
        })
        .collect();
    println!(
        "horton-logger: stopped after {:.1} s; recorded {}; {} bytes written to {}",
        (monotonic_ns() - start_ns) as f64 / 1e9,
        counts.join(", "),
        rec.log.bytes_written(),
        path.display()
    );
    Ok(())
}
