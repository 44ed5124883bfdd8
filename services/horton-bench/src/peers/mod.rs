//! The stack's loop with nothing but the transport: driver -> controller ->
//! supervisor -> driver, three processes, three hops carrying samples of
//! the sizes of SensorSample (96 B), PoseCommand (64 B) and SafeCommand
//! (152 B), each process sleeping until its input arrives. The driver
//! publishes a sample every period and times the round trip to the answer.
//!
//! Each peer also measures its own CPU (getrusage, every thread) over the
//! counted periods, so the stack's CPU per process has the transport's own
//! cost beside it.
//!
//! Transports: iceoryx2 through horton-bus (publish-subscribe + event, the
//! stack's own code), Unix domain stream sockets (blocking reads), Zenoh in
//! peer mode over TCP on loopback, and Zenoh with its shared-memory buffers.

mod iox;
mod uds;
#[cfg(feature = "zenoh")]
mod zenoh_link;

use crate::stats::Percentiles;
use anyhow::{Context, bail};
use horton_bus::monotonic_ns;
use horton_msgs::{PoseCommand, SafeCommand, SensorSample};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The driver waits this long for an answer before counting it lost.
const ANSWER_TIMEOUT: Duration = Duration::from_millis(200);
/// How long the chain may take to answer its first sample (Zenoh's
/// discovery on a loaded machine takes seconds) before the run fails.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(20);
/// Marks the last sample: each hop passes it on and exits.
const STOP_SEQ: u64 = u64::MAX;
/// Set in the seq of every sample of the driver's counted span, so that
/// each relay measures its CPU over the same span: a relay's first input
/// may be a connect probe seconds before the chain answers (Zenoh's
/// discovery), at a twentieth of the rate.
const COUNTED_SEQ_BIT: u64 = 1 << 62;
/// How long the driver waits for the stop to come back before sending it again.
const STOP_ECHO_WAIT: Duration = Duration::from_millis(500);
/// How many times the driver sends the stop.
const STOP_SENDS: u32 = 3;
/// How long a relay stays after passing the stop on, passing on any stop
/// sent again: longer than the driver's wait between two sends.
const STOP_LINGER: Duration = Duration::from_millis(600);

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Transport {
    Iceoryx2,
    Uds,
    ZenohTcp,
    ZenohShm,
}

impl Transport {
    pub const ALL: [Transport; 4] = [
        Transport::Iceoryx2,
        Transport::Uds,
        Transport::ZenohTcp,
        Transport::ZenohShm,
    ];
    pub fn name(self) -> &'static str {
        match self {
            Transport::Iceoryx2 => "iceoryx2",
            Transport::Uds => "uds",
            Transport::ZenohTcp => "zenoh-tcp",
            Transport::ZenohShm => "zenoh-shm",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Role {
    Driver,
    Controller,
    Supervisor,
}

impl Role {
    pub const ALL: [Role; 3] = [Role::Driver, Role::Controller, Role::Supervisor];
    pub fn name(self) -> &'static str {
        match self {
            Role::Driver => "driver",
            Role::Controller => "controller",
            Role::Supervisor => "supervisor",
        }
    }
}

/// What one peer process needs to know.
#[derive(Debug, Clone, clap::Args)]
pub struct PeerArgs {
    #[arg(long, value_enum)]
    pub transport: Transport,
    #[arg(long, value_enum)]
    pub role: Role,
    /// A directory private to this chain (sockets, the result).
    #[arg(long)]
    pub dir: PathBuf,
    /// A tag unique to this chain (iceoryx2 namespace, Zenoh keys and ports).
    #[arg(long)]
    pub tag: u32,
    #[arg(long, default_value_t = 10_000)]
    pub period_us: u64,
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Round trips in the first this-many seconds after the chain first
    /// answers are not counted (connections settle).
    #[arg(long, default_value_t = 1.0)]
    pub warmup_s: f64,
}

/// The driver's record of one chain run.
#[derive(Debug, Serialize, Deserialize)]
pub struct ChainRecord {
    pub round_trip_ns: Vec<u64>,
    /// Per answered sample: its stamp to the last hop's answer stamp, the
    /// two hops (controller and supervisor wake-ups) the stack's outside
    /// latency also passes.
    pub to_last_hop_ns: Vec<u64>,
    pub lost: u64,
    /// From the driver's start to the chain's first answer.
    pub connect_ms: f64,
}

/// One peer's CPU over its counted span, written as `<role>.cpu.json`.
#[derive(Debug, Serialize, Deserialize)]
pub struct PeerCpu {
    pub cpu_ns: u64,
    pub wall_ns: u64,
    /// Voluntary context switches, every thread: its wake-ups.
    pub sleeps: u64,
}

/// What a chain run measured.
#[derive(Debug)]
pub struct ChainRun {
    pub record: ChainRecord,
    /// Per role name: % of one core; a peer that left no figure is missing.
    pub cpu_percent: BTreeMap<String, f64>,
    /// Per role name: wake-ups per period, and CPU us per wake-up.
    pub wakeups_per_period: BTreeMap<String, f64>,
    pub cpu_us_per_wakeup: BTreeMap<String, f64>,
}

#[derive(Debug, Serialize)]
pub struct PeerResult {
    pub transport: Transport,
    pub round_trip: Option<Percentiles>,
    /// The sample's stamp to the last hop's answer stamp.
    pub to_last_hop: Option<Percentiles>,
    pub lost: u64,
    /// Per role, % of one core over its counted span (getrusage of every
    /// thread of the peer, user + system, over the span's wall time).
    pub cpu_percent: BTreeMap<String, f64>,
    /// Per role, wake-ups (voluntary context switches, getrusage) per
    /// period, and CPU us per wake-up, over the same span.
    pub wakeups_per_period: BTreeMap<String, f64>,
    pub cpu_us_per_wakeup: BTreeMap<String, f64>,
    /// From the driver peer's start to the chain's first answer.
    pub connect_ms: Option<f64>,
    /// p50 and p99 over iceoryx2's, in this run.
    pub p50_ratio: Option<f64>,
    pub p99_ratio: Option<f64>,
    /// Why it did not run, if it did not.
    pub error: Option<String>,
}

/// A process's two ends: what it receives (`In`) and what it sends (`Out`).
pub trait Hop<In, Out> {
    fn send(&mut self, value: &Out) -> anyhow::Result<()>;
    /// The next input within `timeout`; `None` on timeout; Err when the upstream is gone.
    fn recv(&mut self, timeout: Duration) -> anyhow::Result<Option<In>>;
}

/// This process's CPU time so far (every thread, user + system, in ns)
/// and its voluntary context switches (every thread).
fn self_usage() -> (u64, u64) {
    // SAFETY: getrusage fills the struct we own.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) };
    let ns = |t: libc::timeval| t.tv_sec as u64 * 1_000_000_000 + t.tv_usec as u64 * 1_000;
    (
        ns(usage.ru_utime) + ns(usage.ru_stime),
        usage.ru_nvcsw.max(0) as u64,
    )
}

/// A peer's CPU over a span of wall time, from a start mark to its write.
/// Divided by wall time, not by samples: a lost sample or a transport's
/// background threads then count as what they cost per second.
#[derive(Default)]
struct CpuWindow {
    start: Option<((u64, u64), Instant)>,
}

impl CpuWindow {
    /// Starts the span (once).
    fn start(&mut self) {
        self.start
            .get_or_insert_with(|| (self_usage(), Instant::now()));
    }
    fn write(&self, dir: &Path, role: Role) -> anyhow::Result<()> {
        let Some(((cpu_start_ns, sleeps_start), wall_start)) = self.start else {
            bail!("the {} peer never started counting", role.name());
        };
        let (cpu_ns, sleeps) = self_usage();
        let cpu = PeerCpu {
            cpu_ns: cpu_ns.saturating_sub(cpu_start_ns),
            wall_ns: wall_start.elapsed().as_nanos() as u64,
            sleeps: sleeps.saturating_sub(sleeps_start),
        };
        let path = dir.join(format!("{}.cpu.json", role.name()));
        std::fs::write(&path, serde_json::to_vec(&cpu)?)
            .with_context(|| format!("cannot write {}", path.display()))
    }
}

/// A zeroed sample (every message type is plain integers and floats).
pub fn zeroed<T: Copy>() -> T {
    // SAFETY: the message types are #[repr(C)] u64/u32/f32 fields: all-zero is valid.
    unsafe { std::mem::zeroed() }
}

/// A sample's bytes exactly as in memory (the contract's wire form).
pub fn bytes_of<T: Copy>(value: &T) -> &[u8] {
    // SAFETY: any initialised #[repr(C)] value may be read as bytes; the message types have no padding holes they leave uninitialised here (built from zeroed()).
    unsafe { std::slice::from_raw_parts((value as *const T).cast::<u8>(), size_of::<T>()) }
}

/// A sample from exactly size_of::<T>() bytes.
pub fn from_bytes<T: Copy>(bytes: &[u8]) -> anyhow::Result<T> {
    if bytes.len() != size_of::<T>() {
        bail!("a {}-byte sample, expected {}", bytes.len(), size_of::<T>());
    }
    // SAFETY: length checked; every bit pattern is a valid message (integers and floats).
    Ok(unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<T>()) })
}

pub(crate) fn run_driver(
    args: &PeerArgs,
    hop: &mut impl Hop<SafeCommand, SensorSample>,
) -> anyhow::Result<()> {
    let period = Duration::from_micros(args.period_us);
    let start = Instant::now();
    let mut seq = 0u64;
    // The clock starts when the chain first answers, not when this process
    // does: a transport still connecting would otherwise lose the whole
    // counted window on a slow machine and leave no figure at all.
    loop {
        if start.elapsed() > CONNECT_TIMEOUT {
            bail!(
                "no answer through the chain within {} s of {seq} samples sent: the peers never connected",
                CONNECT_TIMEOUT.as_secs()
            );
        }
        let (sent_at, stamp_ns) = send_sample(hop, seq)?;
        let probe_deadline = sent_at + period.max(Duration::from_millis(50));
        let answered = await_answer(hop, seq, stamp_ns, probe_deadline)?.is_some();
        seq += 1;
        if answered {
            break;
        }
    }
    let connected = Instant::now();
    let warm_end = connected + Duration::from_secs_f64(args.warmup_s);
    let end = warm_end + Duration::from_secs_f64(args.seconds);
    let mut record = ChainRecord {
        round_trip_ns: Vec::new(),
        to_last_hop_ns: Vec::new(),
        lost: 0,
        connect_ms: (connected - start).as_secs_f64() * 1e3,
    };
    let mut cpu = CpuWindow::default();
    let mut next = connected;
    while next < end {
        next += period;
        if let Some(nap) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(nap);
        }
        let counted = Instant::now() >= warm_end;
        let wire_seq = if counted {
            cpu.start();
            seq | COUNTED_SEQ_BIT
        } else {
            seq
        };
        let (sent_at, stamp_ns) = send_sample(hop, wire_seq)?;
        match await_answer(hop, wire_seq, stamp_ns, sent_at + ANSWER_TIMEOUT)? {
            Some(answer) if counted => {
                record.round_trip_ns.push(answer.round_trip_ns);
                record.to_last_hop_ns.push(answer.to_last_hop_ns);
            }
            None if counted => record.lost += 1,
            _ => {}
        }
        seq += 1;
    }
    let cpu_written = cpu.write(&args.dir, Role::Driver);
    std::fs::write(args.dir.join("record.json"), serde_json::to_vec(&record)?)?;
    // Wait for the stop to come back round: each relay writes its CPU
    // figure before it passes the stop on, and a transport whose buffers
    // live in this process (Zenoh's shared memory) would lose a stop still
    // in flight when it exits. The chain is over: its errors end the wait.
    let mut stop: SensorSample = zeroed();
    stop.seq = STOP_SEQ;
    for _ in 0..STOP_SENDS {
        if hop.send(&stop).is_err() {
            break;
        }
        let deadline = Instant::now() + STOP_ECHO_WAIT;
        match await_answer(hop, STOP_SEQ, monotonic_ns(), deadline) {
            Ok(None) => continue,
            Ok(Some(_)) | Err(_) => break,
        }
    }
    cpu_written
}

/// Sends sample `seq`, stamped now; returns when it was sent and its stamp.
fn send_sample(
    hop: &mut impl Hop<SafeCommand, SensorSample>,
    seq: u64,
) -> anyhow::Result<(Instant, u64)> {
    let mut sensor: SensorSample = zeroed();
    sensor.seq = seq;
    sensor.stamp_ns = monotonic_ns();
    let sent_at = Instant::now();
    hop.send(&sensor)?;
    Ok((sent_at, sensor.stamp_ns))
}

/// One answered sample's times, ns.
struct Answered {
    /// Its stamp to the answer's arrival here.
    round_trip_ns: u64,
    /// Its stamp to the answer's own stamp (one host clock, CLOCK_MONOTONIC).
    to_last_hop_ns: u64,
}

/// The answer to sample `seq` (stamped `stamp_ns`), or `None` if it did
/// not come by `deadline`; answers to earlier samples are passed over.
fn await_answer(
    hop: &mut impl Hop<SafeCommand, SensorSample>,
    seq: u64,
    stamp_ns: u64,
    deadline: Instant,
) -> anyhow::Result<Option<Answered>> {
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match hop.recv(left)? {
            Some(answer) if answer.sensor_seq == seq => {
                return Ok(Some(Answered {
                    round_trip_ns: monotonic_ns().saturating_sub(stamp_ns),
                    to_last_hop_ns: answer.stamp_ns.saturating_sub(stamp_ns),
                }));
            }
            Some(_) => continue,
            None => return Ok(None),
        }
    }
}

/// What a relay's input is, from the sensor seq it carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Input {
    /// A connect probe or a warm-up sample.
    Uncounted,
    /// A sample of the driver's counted span.
    Counted,
    /// The stop.
    Stop,
}

impl Input {
    fn of(sensor_seq: u64) -> Input {
        match sensor_seq {
            STOP_SEQ => Input::Stop,
            seq if seq & COUNTED_SEQ_BIT != 0 => Input::Counted,
            _ => Input::Uncounted,
        }
    }
}

/// A middle or last hop: answer each input at once, pass the stop on. Its
/// CPU counts from the driver's first counted sample to the stop.
pub(crate) fn relay<In, Out>(
    args: &PeerArgs,
    hop: &mut impl Hop<In, Out>,
    answer: impl Fn(&In) -> (Out, Input),
) -> anyhow::Result<()> {
    let mut cpu = CpuWindow::default();
    // Until the first input the peers may still be connecting: wait as long
    // as the driver would; after it, five quiet seconds end the chain.
    let mut quiet_limit = CONNECT_TIMEOUT + Duration::from_secs(5);
    loop {
        match hop.recv(quiet_limit) {
            Ok(Some(input)) => {
                quiet_limit = Duration::from_secs(5);
                let (out, input) = answer(&input);
                if input == Input::Stop {
                    // Measure, pass the stop on, then stay a moment passing
                    // on any stop the driver sends again: a transport whose
                    // buffers live in the sender (Zenoh's shared memory)
                    // loses a stop still in flight when its sender exits.
                    let written = cpu.write(&args.dir, args.role);
                    let _ = hop.send(&out);
                    while let Ok(Some(again)) = hop.recv(STOP_LINGER) {
                        let _ = hop.send(&answer(&again).0);
                    }
                    return written;
                }
                if input == Input::Counted {
                    cpu.start();
                }
                hop.send(&out)?;
            }
            // The quiet limit passed or the upstream is gone: the chain is over.
            Ok(None) | Err(_) => return Ok(()),
        }
    }
}

pub(crate) fn controller_answer(s: &SensorSample) -> (PoseCommand, Input) {
    let mut p: PoseCommand = zeroed();
    p.stamp_ns = monotonic_ns();
    p.seq = s.seq;
    p.sensor_seq = s.seq;
    (p, Input::of(s.seq))
}

pub(crate) fn supervisor_answer(p: &PoseCommand) -> (SafeCommand, Input) {
    let mut c: SafeCommand = zeroed();
    c.stamp_ns = monotonic_ns();
    c.seq = p.seq;
    c.sensor_seq = p.sensor_seq;
    c.duty = p.duty;
    (c, Input::of(p.sensor_seq))
}

/// One peer process (`horton-bench peer ...`).
pub fn run_peer(args: &PeerArgs) -> anyhow::Result<()> {
    match args.transport {
        Transport::Iceoryx2 => iox::run(args),
        Transport::Uds => uds::run(args),
        #[cfg(feature = "zenoh")]
        Transport::ZenohTcp => zenoh_link::run(args, false),
        #[cfg(feature = "zenoh")]
        Transport::ZenohShm => zenoh_link::run(args, true),
        #[cfg(not(feature = "zenoh"))]
        Transport::ZenohTcp | Transport::ZenohShm => {
            bail!("horton-bench was built without its \"zenoh\" feature")
        }
    }
}

/// Runs one chain over `transport` as three processes of this executable
/// for `seconds` (after the warm-up) at `period_us`.
pub fn run_chain(
    exe: &Path,
    transport: Transport,
    dir: &Path,
    tag: u32,
    period_us: u64,
    seconds: f64,
) -> anyhow::Result<ChainRun> {
    std::fs::create_dir_all(dir)?;
    let spawn = |role: &str| {
        Command::new(exe)
            .arg("peer")
            .args(["--transport", transport.name()])
            .args(["--role", role])
            .arg("--dir")
            .arg(dir)
            .args(["--tag", &tag.to_string()])
            .args(["--period-us", &period_us.to_string()])
            .args(["--seconds", &seconds.to_string()])
            .env("IOX2_LOG_LEVEL", "Error")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.join(format!("{role}.stderr"))).unwrap())
            .spawn()
            .with_context(|| format!("cannot start the {role} peer"))
    };
    let mut others = vec![spawn("supervisor")?, spawn("controller")?];
    let mut driver = spawn("driver")?;
    let deadline = Instant::now() + Duration::from_secs_f64(seconds + 60.0);
    let status = loop {
        if let Some(status) = driver.try_wait()? {
            break status;
        }
        if Instant::now() > deadline {
            let _ = driver.kill();
            let _ = driver.wait();
            break driver.wait()?;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    for child in &mut others {
        let end = Instant::now() + Duration::from_secs(8);
        while child.try_wait()?.is_none() && Instant::now() < end {
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = child.kill();
        let _ = child.wait();
    }
    if !status.success() {
        let err = std::fs::read_to_string(dir.join("driver.stderr")).unwrap_or_default();
        bail!(
            "the {} driver peer failed ({status}): {}",
            transport.name(),
            err.trim()
        );
    }
    let text = std::fs::read(dir.join("record.json"))?;
    let record = serde_json::from_slice(&text)?;
    // A peer that left no figure (it never saw the stop) is a missing CPU
    // figure, not a failed run: its round trips were measured all the same.
    let mut cpu_percent = BTreeMap::new();
    let mut wakeups_per_period = BTreeMap::new();
    let mut cpu_us_per_wakeup = BTreeMap::new();
    for role in Role::ALL {
        let path = dir.join(format!("{}.cpu.json", role.name()));
        let cpu = std::fs::read(&path)
            .ok()
            .and_then(|text| serde_json::from_slice::<PeerCpu>(&text).ok());
        match cpu {
            Some(cpu) if cpu.wall_ns > 0 => {
                let percent = cpu.cpu_ns as f64 / cpu.wall_ns as f64 * 100.0;
                cpu_percent.insert(role.name().to_string(), percent);
                let periods = cpu.wall_ns as f64 / (period_us as f64 * 1000.0);
                wakeups_per_period.insert(role.name().to_string(), cpu.sleeps as f64 / periods);
                if cpu.sleeps > 0 {
                    cpu_us_per_wakeup.insert(
                        role.name().to_string(),
                        cpu.cpu_ns as f64 / 1000.0 / cpu.sleeps as f64,
                    );
                }
            }
            _ => eprintln!(
                "horton-bench: the {} {} peer left no CPU figure ({})",
                transport.name(),
                role.name(),
                path.display()
            ),
        }
    }
    Ok(ChainRun {
        record,
        cpu_percent,
        wakeups_per_period,
        cpu_us_per_wakeup,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relays_tell_counted_samples_from_probes_and_the_stop() {
        assert_eq!(Input::of(7), Input::Uncounted);
        assert_eq!(Input::of(7 | COUNTED_SEQ_BIT), Input::Counted);
        assert_eq!(Input::of(STOP_SEQ), Input::Stop);
        let mut sensor: SensorSample = zeroed();
        sensor.seq = 9 | COUNTED_SEQ_BIT;
        let (pose, input) = controller_answer(&sensor);
        assert_eq!(input, Input::Counted);
        // The mark reaches the last hop with the sensor seq it answers.
        assert_eq!(supervisor_answer(&pose).1, Input::Counted);
        assert_eq!(supervisor_answer(&pose).0.sensor_seq, sensor.seq);
    }
}
