//! One run of the real stack (`horton up` on horton-sim) at one rate, with
//! or without real-time scheduling: loop latency inside (the driver's
//! DriverStats) and outside (our own subscriber), missed periods, CPU per
//! process, and the recovery after supervisor SIGKILLs judged on the
//! simulator's ground truth.

use crate::cpu::CpuTracker;
use crate::observe::{Observed, Observer};
use crate::stats::Percentiles;
use anyhow::{Context, bail};
use horton_bus::monotonic_ns;
use horton_config::Config;
use horton_sim::truth::{self, TruthRow};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Kills are this far apart: longer than the launcher's backoff reset
/// (services/horton/src/up/machine.rs BACKOFF_RESET_AFTER, 10 s), so every
/// kill meets the first backoff and the kills are alike.
const KILL_SPACING_S: f64 = 11.0;
/// Latency and missed periods leave out this long after each kill: the
/// recovery is measured on its own (time to zero, time to control again).
const AFTER_KILL_EXCLUDED_NS: u64 = 1_000_000_000;
/// DriverStats windows are one second long (services/horton-driver/src/main.rs).
const STATS_WINDOW_NS: u64 = 1_000_000_000;
/// Bauds the robot's AVR can run from 16 MHz exactly, slowest first.
const BAUDS: [u32; 6] = [115_200, 250_000, 500_000, 1_000_000, 2_000_000, 4_000_000];
/// The services whose CPU is measured (the launcher's names) and the launcher.
pub const SERVICES: [&str; 6] = [
    "sim",
    "driver",
    "supervisor",
    "controller",
    "logger",
    "trajectory",
];
/// SCHED_FIFO priorities with `--rt`: the driver (the serial I/O) highest.
const RT_PRIORITIES: [(&str, u8); 3] = [("driver", 60), ("supervisor", 55), ("controller", 50)];

pub struct StackSpec {
    pub rate_hz: u32,
    pub rt: bool,
    pub seconds: f64,
    pub base_config: PathBuf,
    pub bin_dir: PathBuf,
    /// This run's own directory (config, logs, ground truth).
    pub dir: PathBuf,
}

impl StackSpec {
    pub fn label(&self) -> String {
        format!("{}hz{}", self.rate_hz, if self.rt { "-rt" } else { "" })
    }
}

#[derive(Debug, Serialize)]
pub struct InsideLatency {
    /// DriverStats windows (1 s) used: fully inside the span, none within a kill's exclusion.
    pub windows: usize,
    pub p50_us_median: f64,
    pub p99_us_median: f64,
    pub p999_us_median: f64,
    pub p50_us_worst: f64,
    pub p99_us_worst: f64,
    pub p999_us_worst: f64,
    pub max_us: f64,
}

#[derive(Debug, Serialize)]
pub struct Kill {
    /// Seconds into the measured span.
    pub at_s: f64,
    /// Some wire had non-zero duty in the 100 ms before (else it proves nothing and is not counted).
    pub driven_before: bool,
    /// Kill to the first all-zero-duty ground-truth row.
    pub zero_ms: Option<f64>,
    /// Kill to the first non-zero row after that: gated control again.
    pub control_again_ms: Option<f64>,
}

#[derive(Debug, Serialize)]
pub struct Spread {
    pub count: usize,
    pub min: f64,
    pub median: f64,
    pub max: f64,
}

impl Spread {
    fn of(mut v: Vec<f64>) -> Option<Spread> {
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        Some(Spread {
            count: v.len(),
            min: v[0],
            median: v[(v.len() - 1) / 2],
            max: v[v.len() - 1],
        })
    }
}

#[derive(Debug, Serialize)]
pub struct StackResult {
    pub label: String,
    pub rate_hz: u32,
    pub period_ms: u32,
    pub baud: u32,
    pub sensor_frame_wire_ms: f64,
    pub rt: bool,
    /// Per RT service: the scheduling policy seen in /proc (0 other, 1 FIFO).
    pub sched_policy: BTreeMap<String, u32>,
    pub measured_s: f64,
    pub inside: Option<InsideLatency>,
    pub outside: Option<Percentiles>,
    /// Driver cycles (sensor samples) and missed periods over the whole span.
    pub cycles: u64,
    pub missed_periods: u64,
    /// The same, leaving out each kill's exclusion window.
    pub cycles_clean: u64,
    pub missed_periods_clean: u64,
    /// Sensor samples in the span outside kill windows that no safe_cmd answered (seen by us).
    pub unanswered_clean: u64,
    /// Percent of one core, per service and the launcher.
    pub cpu_percent: BTreeMap<String, f64>,
    /// Per service and the launcher: sleeps (voluntary context switches,
    /// every thread) per period of the loop, and CPU per sleep in us.
    pub wakeups_per_period: BTreeMap<String, f64>,
    pub cpu_us_per_wakeup: BTreeMap<String, f64>,
    /// The sums, only when every service and the launcher were measured.
    pub cpu_total_percent: Option<f64>,
    pub cpu_without_sim_percent: Option<f64>,
    pub kills: Vec<Kill>,
    pub zero_ms: Option<Spread>,
    pub control_again_ms: Option<Spread>,
    pub log_dir: String,
}

/// The config of this run: the base config with its own namespace, the
/// rate's period, the slowest AVR baud whose sensor frame takes at most half
/// the period on the wire (the base baud if it does), and the RT keys.
pub fn derive_config(base: &Config, spec: &StackSpec, ns: &str) -> anyhow::Result<Config> {
    if base.robot.port != "sim" {
        bail!(
            "the benchmark runs on the simulator: robot.port must be \"sim\", not {:?}",
            base.robot.port
        );
    }
    if spec.rate_hz == 0 || 1000 % spec.rate_hz != 0 {
        bail!(
            "--rates: {} Hz is not a whole number of milliseconds",
            spec.rate_hz
        );
    }
    let mut config = base.clone();
    config.bus.namespace = ns.to_string();
    config.robot.period_ms = 1000 / spec.rate_hz;
    let period_s = f64::from(config.robot.period_ms) / 1000.0;
    let fits = |baud: u32| horton_protocol_wire_s(baud) <= period_s / 2.0;
    if !fits(config.robot.baud) {
        config.robot.baud = *BAUDS.iter().find(|&&b| fits(b)).with_context(|| {
            format!("no baud up to 4 Mbaud carries a sensor frame in half of {period_s} s")
        })?;
    }
    if spec.rt {
        for (name, priority) in RT_PRIORITIES {
            let policy = match name {
                "driver" => &mut config.services.driver,
                "supervisor" => &mut config.services.supervisor,
                _ => &mut config.services.controller,
            };
            policy.rt_priority = Some(priority);
        }
    } else {
        config.services.driver.rt_priority = None;
        config.services.supervisor.rt_priority = None;
        config.services.controller.rt_priority = None;
    }
    Ok(config)
}

/// A sensor frame's time on the wire at `baud` (10 bit times a byte).
fn horton_protocol_wire_s(baud: u32) -> f64 {
    horton_protocol::sensor_frame_wire_s(baud)
}

/// When to kill the supervisor, in seconds into the span: 2 s in, then
/// every KILL_SPACING_S while 2 s remain; a short run gets one kill 1.5 s
/// before its end.
pub fn kill_schedule(seconds: f64) -> Vec<f64> {
    let mut at = Vec::new();
    let mut t = 2.0;
    while t + 2.0 <= seconds {
        at.push(t);
        t += KILL_SPACING_S;
    }
    if at.is_empty() && seconds > 2.0 {
        at.push(seconds - 1.5);
    }
    at
}

fn services_json(ns: &str) -> std::io::Result<PathBuf> {
    Ok(horton_bus::run_state::run_dir(ns)?.join("services.json"))
}

/// Running pids by service name, from the launcher's state file.
fn running_pids(ns: &str) -> BTreeMap<String, u32> {
    let Ok(text) = services_json(ns).and_then(std::fs::read_to_string) else {
        return BTreeMap::new();
    };
    let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
        return BTreeMap::new();
    };
    v["services"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|r| r["state"] == "running")
        .filter_map(|r| Some((r["name"].as_str()?.to_string(), r["pid"].as_u64()? as u32)))
        .collect()
}

struct Launcher {
    child: Child,
}

impl Drop for Launcher {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            // SAFETY: signalling our own child by its pid.
            unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
            let deadline = Instant::now() + Duration::from_secs(15);
            while Instant::now() < deadline {
                if self.child.try_wait().ok().flatten().is_some() {
                    return;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

pub fn run(spec: &StackSpec) -> anyhow::Result<StackResult> {
    let base = horton_config::load(&spec.base_config)?;
    let ns = format!(
        "bench_{}_{}",
        spec.label().replace('-', "_"),
        std::process::id()
    );
    let config = derive_config(&base, spec, &ns)?;
    std::fs::create_dir_all(&spec.dir)?;
    let config_path = spec.dir.join("bench.toml");
    std::fs::write(&config_path, config.to_toml())?;
    // The derived config must pass the same checks `horton up` makes.
    horton_config::load(&config_path)
        .with_context(|| format!("the derived config {} is refused", config_path.display()))?;
    let log_dir = spec.dir.join("run");
    let kills_at = kill_schedule(spec.seconds);
    let horton_duration_s = spec.seconds + 60.0;
    let child = Command::new(spec.bin_dir.join("horton"))
        .arg("up")
        .arg("--config")
        .arg(&config_path)
        .arg("--log-dir")
        .arg(&log_dir)
        .arg("--duration")
        .arg(format!("{horton_duration_s}"))
        .env("IOX2_LOG_LEVEL", "Error")
        .env_remove("CARGO")
        .env_remove("CARGO_PKG_NAME")
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(spec.dir.join("up.stdout"))?)
        .stderr(std::fs::File::create(spec.dir.join("up.stderr"))?)
        .spawn()
        .with_context(|| format!("cannot start {}", spec.bin_dir.join("horton").display()))?;
    let launcher_pid = child.id();
    let mut launcher = Launcher { child };

    // Up: every service running, then the loop answering for a second.
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let pids = running_pids(&ns);
        if SERVICES.iter().all(|s| pids.contains_key(*s)) {
            break;
        }
        if let Some(status) = launcher.child.try_wait()? {
            bail!(
                "horton up exited ({status}) before the stack ran; see {}",
                spec.dir.join("up.stderr").display()
            );
        }
        if Instant::now() > deadline {
            bail!("the stack did not start within 30 s: {:?}", pids);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let observer = Observer::start(&ns)?;
    let answered = observer.answered.clone();
    let deadline = Instant::now() + Duration::from_secs(30);
    while answered.load(std::sync::atomic::Ordering::Relaxed) < u64::from(spec.rate_hz) {
        if Instant::now() > deadline {
            bail!("the supervisor answered no second's worth of samples within 30 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }

    let mut sched_policy = BTreeMap::new();
    for (name, _) in RT_PRIORITIES {
        if let Some(pid) = running_pids(&ns).get(name)
            && let Some(policy) = horton_bus::realtime::policy_of(*pid)
        {
            sched_policy.insert(name.to_string(), policy);
        }
    }
    let mut cpu = CpuTracker::default();
    let at_start = running_pids(&ns);
    let t0 = monotonic_ns();
    for (name, pid) in &at_start {
        cpu.sample(name, *pid, false);
    }
    cpu.sample("launcher", launcher_pid, false);
    let end_ns = t0 + (spec.seconds * 1e9) as u64;
    let mut kill_ns = Vec::new();
    let mut next_kill = kills_at.iter().map(|s| t0 + (s * 1e9) as u64).peekable();
    loop {
        let now = monotonic_ns();
        if now >= end_ns {
            break;
        }
        let pids = running_pids(&ns);
        for (name, pid) in &pids {
            let born_inside = at_start.get(name) != Some(pid);
            cpu.sample(name, *pid, born_inside);
        }
        cpu.sample("launcher", launcher_pid, false);
        if let Some(&due) = next_kill.peek()
            && now >= due
            && let Some(&pid) = pids.get("supervisor")
        {
            next_kill.next();
            cpu.sample("supervisor", pid, at_start.get("supervisor") != Some(&pid));
            kill_ns.push(monotonic_ns());
            // SAFETY: SIGKILL to the supervisor this run's launcher started.
            unsafe { libc::kill(pid as i32, libc::SIGKILL) };
            continue;
        }
        let until_next = next_kill.peek().copied().unwrap_or(end_ns).min(end_ns);
        let nap = until_next.saturating_sub(monotonic_ns()).min(100_000_000);
        std::thread::sleep(Duration::from_nanos(nap.max(1_000_000)));
    }
    for (name, pid) in running_pids(&ns) {
        let born_inside = at_start.get(&name) != Some(&pid);
        cpu.sample(&name, pid, born_inside);
    }
    cpu.sample("launcher", launcher_pid, false);
    let t1 = monotonic_ns();
    // A little after the span so the answers to its last samples arrive.
    std::thread::sleep(Duration::from_millis(100));
    let seen = observer.finish()?;
    drop(launcher);
    let rows = truth::read(&log_dir.join(truth::FILE_NAME))
        .with_context(|| format!("reading the ground truth in {}", log_dir.display()))?;

    let measured_s = (t1 - t0) as f64 / 1e9;
    let used_s = cpu.used_s();
    let cpu_percent: BTreeMap<String, f64> = used_s
        .iter()
        .map(|(name, s)| (name.clone(), 100.0 * s / measured_s))
        .collect();
    let periods = measured_s * f64::from(spec.rate_hz);
    let (wakeups_per_period, cpu_us_per_wakeup) = per_wakeup(&used_s, &cpu.sleeps(), periods);
    let (cpu_total_percent, cpu_without_sim_percent) = cpu_totals(&cpu_percent);
    let excluded = |t: u64| {
        kill_ns
            .iter()
            .any(|&k| t >= k && t < k + AFTER_KILL_EXCLUDED_NS)
    };
    let (inside, cycles, missed, cycles_clean, missed_clean) =
        inside_latency(&seen, t0, t1, &kill_ns);
    let outside_ns: Vec<u64> = seen
        .outside
        .iter()
        .filter(|(stamp, _)| *stamp >= t0 && *stamp < t1 && !excluded(*stamp))
        .map(|(_, lat)| *lat)
        .collect();
    let clean_samples = seen
        .sensor_stamps
        .iter()
        .filter(|&&s| s >= t0 && s < t1 && !excluded(s))
        .count() as u64;
    let kills: Vec<Kill> = kill_ns.iter().map(|&k| judge_kill(&rows, k, t0)).collect();
    let counted = |f: fn(&Kill) -> Option<f64>| {
        Spread::of(
            kills
                .iter()
                .filter(|k| k.driven_before)
                .filter_map(f)
                .collect(),
        )
    };
    Ok(StackResult {
        label: spec.label(),
        rate_hz: spec.rate_hz,
        period_ms: config.robot.period_ms,
        baud: config.robot.baud,
        sensor_frame_wire_ms: horton_protocol_wire_s(config.robot.baud) * 1e3,
        rt: spec.rt,
        sched_policy,
        measured_s,
        inside,
        outside: Percentiles::of_ns(&outside_ns),
        cycles,
        missed_periods: missed,
        cycles_clean,
        missed_periods_clean: missed_clean,
        unanswered_clean: clean_samples.saturating_sub(outside_ns.len() as u64),
        cpu_percent,
        wakeups_per_period,
        cpu_us_per_wakeup,
        cpu_total_percent,
        cpu_without_sim_percent,
        zero_ms: counted(|k| k.zero_ms),
        control_again_ms: counted(|k| k.control_again_ms),
        kills,
        log_dir: log_dir.display().to_string(),
    })
}

/// The whole stack's CPU and the stack's without the simulator, only when
/// every service and the launcher were measured (a partial sum is no total).
pub fn cpu_totals(cpu_percent: &BTreeMap<String, f64>) -> (Option<f64>, Option<f64>) {
    let all_measured = SERVICES
        .iter()
        .chain(&["launcher"])
        .all(|name| cpu_percent.contains_key(*name));
    let total = all_measured.then(|| cpu_percent.values().sum::<f64>());
    (total, total.map(|t| t - cpu_percent["sim"]))
}

/// Per name: sleeps per period, and CPU us per sleep (left out where it
/// never slept).
fn per_wakeup(
    cpu_s: &BTreeMap<String, f64>,
    sleeps: &BTreeMap<String, f64>,
    periods: f64,
) -> (BTreeMap<String, f64>, BTreeMap<String, f64>) {
    let per_period = sleeps
        .iter()
        .map(|(name, n)| (name.clone(), n / periods))
        .collect();
    let per_sleep = sleeps
        .iter()
        .filter(|(_, n)| **n > 0.0)
        .filter_map(|(name, n)| Some((name.clone(), cpu_s.get(name)? * 1e6 / n)))
        .collect();
    (per_period, per_sleep)
}

/// The DriverStats windows fully inside [t0, t1]: latency over the clean
/// ones, and cycles and missed periods over all and over the clean ones.
fn inside_latency(
    seen: &Observed,
    t0: u64,
    t1: u64,
    kill_ns: &[u64],
) -> (Option<InsideLatency>, u64, u64, u64, u64) {
    let in_span: Vec<_> = seen
        .stats
        .iter()
        .filter(|s| s.stamp_ns >= t0 + STATS_WINDOW_NS && s.stamp_ns <= t1)
        .collect();
    // The window before the first in the span: its totals are the baseline.
    let baseline = seen
        .stats
        .iter()
        .rfind(|s| s.stamp_ns < t0 + STATS_WINDOW_NS);
    let (mut cycles, mut missed, mut cycles_clean, mut missed_clean) = (0, 0, 0, 0);
    let mut clean = Vec::new();
    let mut prev = baseline;
    for s in &in_span {
        let (dc, dm) = match prev {
            Some(p) if p.cycles_total <= s.cycles_total => (
                s.cycles_total - p.cycles_total,
                s.missed_total.saturating_sub(p.missed_total),
            ),
            _ => (s.window_cycles, 0),
        };
        cycles += dc;
        missed += dm;
        let window_start = s.stamp_ns.saturating_sub(STATS_WINDOW_NS);
        let touches_kill = kill_ns
            .iter()
            .any(|&k| s.stamp_ns > k && window_start < k + AFTER_KILL_EXCLUDED_NS);
        if !touches_kill && prev.is_some() {
            cycles_clean += dc;
            missed_clean += dm;
            if s.window_cycles > 0 {
                clean.push(*s);
            }
        }
        prev = Some(*s);
    }
    let inside = (!clean.is_empty()).then(|| {
        let us = |ns: u64| ns as f64 / 1000.0;
        let median = |f: fn(&horton_msgs::DriverStats) -> u64| {
            let mut v: Vec<u64> = clean.iter().map(|s| f(s)).collect();
            v.sort_unstable();
            us(v[(v.len() - 1) / 2])
        };
        let worst = |f: fn(&horton_msgs::DriverStats) -> u64| {
            us(clean.iter().map(|s| f(s)).max().unwrap_or(0))
        };
        InsideLatency {
            windows: clean.len(),
            p50_us_median: median(|s| s.latency_p50_ns),
            p99_us_median: median(|s| s.latency_p99_ns),
            p999_us_median: median(|s| s.latency_p999_ns),
            p50_us_worst: worst(|s| s.latency_p50_ns),
            p99_us_worst: worst(|s| s.latency_p99_ns),
            p999_us_worst: worst(|s| s.latency_p999_ns),
            max_us: worst(|s| s.latency_max_ns),
        }
    });
    (inside, cycles, missed, cycles_clean, missed_clean)
}

/// How far back the robot must have been driven for a kill to count
/// (tests/src/lib.rs DRIVEN_WINDOW_NS: the same 100 ms).
const DRIVEN_WINDOW_NS: u64 = 100_000_000;

fn all_zero(r: &TruthRow) -> bool {
    r.duty.iter().all(|d| *d == 0.0)
}

fn judge_kill(rows: &[TruthRow], k: u64, t0: u64) -> Kill {
    let driven_before = rows
        .iter()
        .filter(|r| r.mono_ns <= k && r.mono_ns + DRIVEN_WINDOW_NS >= k)
        .any(|r| !all_zero(r));
    let zero = rows.iter().find(|r| r.mono_ns > k && all_zero(r));
    let again = zero.and_then(|z| rows.iter().find(|r| r.mono_ns > z.mono_ns && !all_zero(r)));
    let ms = |r: &TruthRow| (r.mono_ns - k) as f64 / 1e6;
    Kill {
        at_s: (k - t0) as f64 / 1e9,
        driven_before,
        zero_ms: zero.map(ms),
        control_again_ms: again.map(ms),
    }
}

/// Where the binaries are: beside this one (target/release).
pub fn default_bin_dir() -> PathBuf {
    std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(Path::to_path_buf))
        .unwrap_or_else(|| PathBuf::from("."))
}
