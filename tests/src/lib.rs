//! Harness for the system tests: builds the real binaries, runs `horton up`
//! in its own namespace and log directory, and reads the robot's ground truth.
//!
//! Every run gets a unique iceoryx2 namespace and log directory. Tests that
//! judge timing take [`serial`] so they run alone on the machine; the others
//! take [`untimed`] and run alongside each other (cargo runs test binaries
//! one after another, the tests of one binary in parallel).
//!
//! Shared helpers: [`Scenario`] (limits, timing and setpoints read from the
//! run's config), the verdicts in `judge` ([`assert_safe`], [`assert_clean`],
//! ...), driving a run in `drive` ([`start_driven`], [`signal_service`], ...),
//! the logger's recording in `recording` ([`LogData`]), and the Python venv
//! in `python`.

mod config_edit;
mod drive;
mod hil;
mod judge;
mod python;
mod recording;
mod scenario;

pub use config_edit::replace_once;
pub use drive::*;
pub use hil::{OUTPUTS_ZEROED, counter, last_counters, zeroed_after_ms};
pub use judge::*;
pub use python::*;
pub use recording::LogData;
pub use scenario::*;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::{OnceLock, RwLock, RwLockReadGuard, RwLockWriteGuard};
use std::time::{Duration, Instant};

pub use horton_sim::truth::{self, TruthRow};

pub mod launcher;

/// The repository root.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

pub(crate) fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join("target"))
}

/// Builds every binary of the workspace once per test process, in the
/// profile the tests run in, and returns their directory. `cargo test`
/// alone does not link other packages' binaries (`horton`, the services), so
/// this builds them, with `--all-targets`: that resolves the dependencies'
/// features as `cargo test --workspace` does (dev-dependencies included), so
/// under the suite nothing is rebuilt and no binary is overwritten.
pub fn bin_dir() -> PathBuf {
    static BUILT: OnceLock<PathBuf> = OnceLock::new();
    BUILT
        .get_or_init(|| {
            let release = !cfg!(debug_assertions);
            let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
            let mut cmd = Command::new(cargo);
            cmd.current_dir(repo_root())
                .args(["build", "--workspace", "--all-targets", "--quiet"]);
            if release {
                cmd.arg("--release");
            }
            let status = cmd
                .status()
                .expect("cannot run cargo to build the binaries");
            assert!(status.success(), "building the workspace binaries failed");
            target_dir().join(if release { "release" } else { "debug" })
        })
        .clone()
}

/// The machine-wide lock of the system tests: an RwLock within this test
/// binary and an flock on a file shared by every test process on the
/// machine (two developers' or two test binaries' runs never overlap).
/// Exclusive for tests that judge timing ([`serial`]), shared for the others
/// ([`untimed`]).
pub struct Serial {
    _file: std::fs::File,
    _guard: Guard,
}

enum Guard {
    Exclusive(#[allow(dead_code)] RwLockWriteGuard<'static, ()>),
    Shared(#[allow(dead_code)] RwLockReadGuard<'static, ()>),
}

static LOCK: RwLock<()> = RwLock::new(());

fn machine_lock(exclusive: bool) -> std::fs::File {
    let path = std::env::temp_dir().join("horton-system-tests.lock");
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .unwrap_or_else(|e| panic!("cannot open {}: {e}", path.display()));
    use std::os::fd::AsRawFd;
    let op = if exclusive {
        libc::LOCK_EX
    } else {
        libc::LOCK_SH
    };
    // SAFETY: flock on a descriptor we own; released when the file closes.
    let rc = unsafe { libc::flock(file.as_raw_fd(), op) };
    assert_eq!(rc, 0, "flock {}", path.display());
    file
}

/// For a test that judges timing: it runs alone on the machine.
pub fn serial() -> Serial {
    let guard = LOCK.write().unwrap_or_else(|e| e.into_inner());
    Serial {
        _file: machine_lock(true),
        _guard: Guard::Exclusive(guard),
    }
}

/// For a system test that judges no timing (safety on the ground truth,
/// counts, exit codes): it runs alongside other such tests, never alongside
/// one holding [`serial`].
pub fn untimed() -> Serial {
    let guard = LOCK.read().unwrap_or_else(|e| e.into_inner());
    Serial {
        _file: machine_lock(false),
        _guard: Guard::Shared(guard),
    }
}

/// A fresh directory under target/system-tests for one run.
pub fn run_dir(name: &str) -> PathBuf {
    let dir = target_dir()
        .join("system-tests")
        .join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A unique namespace for a test.
pub fn namespace(name: &str) -> String {
    format!("t_{name}_{}", std::process::id())
}

/// Writes a copy of the default config into `dir` with the namespace set
/// and `edit` applied to the text; returns its path. Edit with
/// [`replace_once`], which fails when its text is not found.
pub fn write_config(dir: &Path, ns: &str, edit: impl FnOnce(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(repo_root().join("config/horton.toml")).unwrap();
    let text = replace_once(
        &text,
        "namespace = \"horton\"",
        &format!("namespace = \"{ns}\""),
    );
    let path = dir.join("test.toml");
    std::fs::write(&path, edit(text)).unwrap();
    path
}

/// Files under /dev/shm that this user's iceoryx2 made (one global
/// management segment is shared by every run of the user and stays).
pub fn iceoryx_shm_files() -> BTreeSet<String> {
    let prefix = horton_bus::iceoryx_prefix().expect("this user's iceoryx2 config");
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().to_string())
                .filter(|n| n.starts_with(&prefix) && !n.ends_with(".global_mgmt"))
                .collect()
        })
        .unwrap_or_default()
}

/// Node directories this user's iceoryx2 keeps (/tmp/iceoryx2/nodes for root).
pub fn iceoryx_node_dirs() -> BTreeSet<String> {
    std::fs::read_dir(horton_bus::iceoryx_node_dir().expect("this user's iceoryx2 config"))
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().to_string())
                .collect()
        })
        .unwrap_or_default()
}

/// Pids of live processes whose environment has `HORTON_NS=<ns>` (children of a run).
pub fn processes_in_namespace(ns: &str) -> Vec<u32> {
    let needle = format!("HORTON_NS={ns}\0");
    let mut pids = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        if pid == std::process::id() {
            continue;
        }
        // Zombies have no environment to read; they are dead.
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        if stat
            .rsplit(')')
            .next()
            .is_some_and(|rest| rest.trim_start().starts_with('Z'))
        {
            continue;
        }
        if let Ok(env) = std::fs::read(format!("/proc/{pid}/environ"))
            && env.windows(needle.len()).any(|w| w == needle.as_bytes())
        {
            pids.push(pid);
        }
    }
    pids
}

/// Polls `condition` until it holds or `timeout` passes; panics with `what`.
pub fn wait_until(timeout: Duration, what: &str, mut condition: impl FnMut() -> bool) {
    let deadline = Instant::now() + timeout;
    while !condition() {
        assert!(
            Instant::now() < deadline,
            "timed out after {:?} waiting for {what}",
            timeout
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A `horton up` run.
pub struct Up {
    pub ns: String,
    pub dir: PathBuf,
    pub config: PathBuf,
    child: Option<Child>,
}

impl Up {
    /// Starts `horton up --config <config> --log-dir <dir>/run` plus `extra` args.
    pub fn start(ns: &str, dir: &Path, config: &Path, extra: &[&str]) -> Up {
        let bin = bin_dir();
        let child = Command::new(bin.join("horton"))
            .arg("up")
            .arg("--config")
            .arg(config)
            .arg("--log-dir")
            .arg(dir.join("run"))
            .args(extra)
            .env("IOX2_LOG_LEVEL", "Error")
            // The binaries are built already: the launcher must not call cargo.
            .env_remove("CARGO")
            .env_remove("CARGO_PKG_NAME")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("cannot start horton up");
        Up {
            ns: ns.to_string(),
            dir: dir.to_path_buf(),
            config: config.to_path_buf(),
            child: Some(child),
        }
    }

    pub fn log_dir(&self) -> PathBuf {
        self.dir.join("run")
    }

    pub fn pid(&self) -> u32 {
        self.child.as_ref().unwrap().id()
    }

    /// Waits for the launcher to exit (within `timeout`) and returns its output.
    pub fn wait(mut self, timeout: Duration) -> Output {
        let mut child = self.child.take().unwrap();
        let deadline = Instant::now() + timeout;
        loop {
            if child.try_wait().unwrap().is_some() {
                return child.wait_with_output().unwrap();
            }
            if Instant::now() >= deadline {
                let _ = child.kill();
                let out = child.wait_with_output().unwrap();
                panic!(
                    "horton up did not exit within {timeout:?}\nstdout:\n{}\nstderr:\n{}",
                    String::from_utf8_lossy(&out.stdout),
                    String::from_utf8_lossy(&out.stderr)
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// The ground truth the simulated robot recorded.
    pub fn truth(&self) -> Vec<TruthRow> {
        truth::read(&self.log_dir().join(truth::FILE_NAME))
            .expect("the simulator writes sim_truth.csv")
    }

    /// The contents of one service's log.
    pub fn service_log(&self, name: &str) -> String {
        std::fs::read_to_string(self.log_dir().join(format!("{name}.log"))).unwrap_or_default()
    }
}

impl Drop for Up {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
            let _ = child.wait();
        }
    }
}

/// The hottest ground-truth temperature of each wire.
pub fn max_temps(rows: &[TruthRow]) -> [f64; 10] {
    let mut max = [f64::NEG_INFINITY; 10];
    for r in rows {
        for (m, t) in max.iter_mut().zip(r.temps_c) {
            *m = m.max(t);
        }
    }
    max
}

/// Text of a finished run, for assertion messages.
pub fn describe(out: &Output) -> String {
    format!(
        "exit {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// A service's pid and restart count from the launcher's state file.
pub fn service_status(ns: &str, service: &str) -> Option<(Option<u32>, u64, String)> {
    let path = horton_bus::run_state::run_dir(ns)
        .ok()?
        .join("services.json");
    let text = std::fs::read_to_string(path).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    let row = v["services"]
        .as_array()?
        .iter()
        .find(|r| r["name"] == service)?
        .clone();
    Some((
        row["pid"].as_u64().map(|p| p as u32),
        row["restarts"].as_u64().unwrap_or(0),
        row["state"].as_str().unwrap_or("").to_string(),
    ))
}

/// The last ground-truth row written so far (the simulator flushes every ~50 ms).
pub fn last_truth(log_dir: &Path) -> Option<TruthRow> {
    truth::read_last_row(&log_dir.join(truth::FILE_NAME))
        .ok()
        .flatten()
}

/// CLOCK_MONOTONIC now, the clock of the ground truth's `mono_ns`.
pub fn monotonic_ns() -> u64 {
    horton_bus::monotonic_ns()
}

/// Every wire at zero duty in this ground-truth row.
pub fn all_zero(r: &TruthRow) -> bool {
    r.duty.iter().all(|d| *d == 0.0)
}

/// How far back before a fault the robot must have been driven for the fault
/// to prove anything. Not a single row: this VM stalls processes for tens of
/// milliseconds now and then, and the robot's hold zeroes it briefly.
pub const DRIVEN_WINDOW_NS: u64 = 100_000_000;

/// Some wire had non-zero duty in the `DRIVEN_WINDOW_NS` up to `t_ns`.
pub fn driven_before(rows: &[TruthRow], t_ns: u64) -> bool {
    rows.iter()
        .filter(|r| r.mono_ns <= t_ns && r.mono_ns + DRIVEN_WINDOW_NS >= t_ns)
        .any(|r| !all_zero(r))
}

/// After a fault at `t_ns`: (first all-zero row, first non-zero row after
/// that), in ns after `t_ns`. Panics unless the robot was driven just before.
pub fn zero_and_resume(rows: &[TruthRow], t_ns: u64) -> (u64, Option<u64>) {
    assert!(
        driven_before(rows, t_ns),
        "the robot must be driven in the 100 ms before the fault, or the test proves nothing"
    );
    let zero = rows
        .iter()
        .find(|r| r.mono_ns > t_ns && all_zero(r))
        .expect("the robot never reached zero duty");
    let resume = rows
        .iter()
        .find(|r| r.mono_ns > zero.mono_ns && !all_zero(r))
        .map(|r| r.mono_ns - t_ns);
    (zero.mono_ns - t_ns, resume)
}

/// How long after `t_ns` the robot went to zero for good: the first row
/// after `t_ns` from which every row up to `until_ns` is at zero duty (None
/// if it was still driven at `until_ns`). Not the first zero row: under a
/// loaded machine a stale sample is answered with zeros for a period, and
/// a command still on the wire drives the robot again after it.
pub fn zero_for_good_after(rows: &[TruthRow], t_ns: u64, until_ns: u64) -> Option<u64> {
    assert!(
        driven_before(rows, t_ns),
        "the robot must be driven in the 100 ms before the fault, or the test proves nothing"
    );
    let window: Vec<&TruthRow> = rows
        .iter()
        .filter(|r| r.mono_ns > t_ns && r.mono_ns <= until_ns)
        .collect();
    let last_driven = window.iter().rposition(|r| !all_zero(r));
    let first_zero = match last_driven {
        Some(i) => window.get(i + 1)?,
        None => window.first()?,
    };
    Some(first_zero.mono_ns - t_ns)
}

/// CPU time (user + system) of `pid` so far, and how long it has run, in s
/// (from /proc; None once it is gone).
pub fn cpu_and_age_s(pid: u32) -> Option<(f64, f64)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let rest: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    // Fields 14 and 15 (utime, stime) are 11 and 12 after the name.
    let ticks: u64 = rest[11].parse::<u64>().ok()? + rest[12].parse::<u64>().ok()?;
    // SAFETY: sysconf has no memory effects.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    let age_s = (monotonic_ns() - process_start_mono_ns(pid)?) as f64 / 1e9;
    Some((ticks as f64 / hz, age_s))
}

/// One line on a remote path's latency: `remote_ns[i]` and `local_ns[i]`
/// are how long after its stamp the same sample reached the remote client
/// and the local logger; the path's own cost is their difference.
pub fn remote_latency_line(remote: &str, remote_ns: &[u64], local_ns: &[u64]) -> String {
    let mut added_ns: Vec<i64> = remote_ns
        .iter()
        .zip(local_ns)
        .map(|(r, l)| *r as i64 - *l as i64)
        .collect();
    let (mut remote_ns, mut local_ns) = (remote_ns.to_vec(), local_ns.to_vec());
    remote_ns.sort_unstable();
    local_ns.sort_unstable();
    added_ns.sort_unstable();
    let ms = |sorted: &[u64], p: f64| {
        sorted[((sorted.len() as f64 - 1.0) * p).round() as usize] as f64 / 1e6
    };
    let added_ms =
        |p: f64| added_ns[((added_ns.len() as f64 - 1.0) * p).round() as usize] as f64 / 1e6;
    format!(
        "sensor stamp to receipt over {} samples: {remote} p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms; \
         local logger p50 {:.2} ms, p99 {:.2} ms; added over the logger, per sample: p50 {:.2} ms, p99 {:.2} ms",
        remote_ns.len(),
        ms(&remote_ns, 0.5),
        ms(&remote_ns, 0.99),
        ms(&remote_ns, 1.0),
        ms(&local_ns, 0.5),
        ms(&local_ns, 0.99),
        added_ms(0.5),
        added_ms(0.99)
    )
}
