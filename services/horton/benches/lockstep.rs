//! `cargo bench -p horton --bench lockstep [-- --runs 3 --seconds 130 --cpus both --bin-dir DIR]`:
//! the lockstep goal of issue 9 (the 130-s scenario in at most 2 s of wall
//! time, docs/ARCHITECTURE.md section 11). Builds the stack in release
//! (unless `--bin-dir` names binaries already built, e.g. target/debug,
//! relative to the repository root),
//! runs `horton up --lockstep --duration 130` on config/horton.toml in its
//! own namespace a few times, as `horton up --lockstep` runs by default (the
//! CPUs kept out of deep idle) and with `--let-cpus-sleep` (`--cpus awake`,
//! `sleep` or `both`; the modes take turns run by run), and prints each run's wall time, the share the
//! simulator spent waiting for the stack's answers, the CPU its processes
//! used (user and system: a run whose time goes to the kernel's wake-ups
//! shows it), and the machine's load.
//! It judges nothing: a number to watch, not a test.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};

const GOAL_WALL_S: f64 = 2.0;

struct Options {
    runs: usize,
    seconds: f64,
    bin_dir: Option<PathBuf>,
    /// `--let-cpus-sleep` off, on: the modes to run, each `runs` times.
    let_cpus_sleep: Vec<bool>,
}

fn options() -> Result<Options, String> {
    let mut o = Options {
        runs: 3,
        seconds: 130.0,
        bin_dir: None,
        let_cpus_sleep: vec![false, true],
    };
    let mut args = std::env::args().skip(1).filter(|a| a != "--bench");
    while let Some(a) = args.next() {
        let mut value = |name: &str| args.next().ok_or(format!("{name} needs a value"));
        match a.as_str() {
            "--runs" => {
                o.runs = value("--runs")?
                    .parse()
                    .map_err(|e| format!("--runs: {e}"))?
            }
            "--seconds" => {
                o.seconds = value("--seconds")?
                    .parse()
                    .map_err(|e| format!("--seconds: {e}"))?
            }
            "--bin-dir" => o.bin_dir = Some(PathBuf::from(value("--bin-dir")?)),
            "--cpus" => {
                o.let_cpus_sleep = match value("--cpus")?.as_str() {
                    "awake" => vec![false],
                    "sleep" => vec![true],
                    "both" => vec![false, true],
                    other => return Err(format!("--cpus {other:?}: awake, sleep or both")),
                }
            }
            other => return Err(format!("unknown argument {other:?}")),
        }
    }
    if o.runs == 0 || !(o.seconds.is_finite() && o.seconds > 0.0) {
        return Err("--runs must be >= 1 and --seconds > 0".into());
    }
    Ok(o)
}

/// CPU time (user, system) of the terminated and reaped descendants so far:
/// the launcher reaps the stack's processes, and this bench the launcher.
fn children_cpu_s() -> (f64, f64) {
    // SAFETY: getrusage fills the struct we own.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut usage) };
    let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    (s(usage.ru_utime), s(usage.ru_stime))
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|l| l.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "?".into())
}

/// The launcher's `simulated X s in Y s wall` figure Y.
fn wall_s(stdout: &str) -> Option<f64> {
    let line = stdout
        .lines()
        .find(|l| l.starts_with("horton: lockstep: simulated "))?;
    line.split_whitespace().nth(6)?.parse().ok()
}

/// horton-sim's `... s waiting for answers, N answers late` figures.
fn sim_waits(log_dir: &Path) -> Option<(f64, u64)> {
    let log = std::fs::read_to_string(log_dir.join("sim.log")).ok()?;
    let line = log.lines().find(|l| l.contains(" s waiting for answers"))?;
    let words: Vec<&str> = line.split_whitespace().collect();
    let at = words.iter().position(|w| *w == "waiting")?;
    let waited = words.get(at - 2)?.parse().ok()?;
    let late_at = words.iter().position(|w| *w == "late,")?;
    let late = words.get(late_at - 2)?.parse().ok()?;
    Some((waited, late))
}

fn main() -> ExitCode {
    let o = match options() {
        Ok(o) => o,
        Err(e) => {
            eprintln!("lockstep bench: {e}");
            return ExitCode::FAILURE;
        }
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let bin_dir = match &o.bin_dir {
        // Relative to the repository root (cargo runs benches in the package's directory).
        Some(d) => root.join(d),
        None => {
            let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
            eprintln!("lockstep bench: cargo build --release --workspace --bins");
            let built = Command::new(cargo)
                .args(["build", "--release", "--workspace", "--bins", "--quiet"])
                .current_dir(&root)
                .status();
            if !built.is_ok_and(|s| s.success()) {
                eprintln!("lockstep bench: building the stack in release failed");
                return ExitCode::FAILURE;
            }
            root.join("target/release")
        }
    };
    let ns = format!("bench_lockstep_{}", std::process::id());
    let dir = std::env::temp_dir().join(&ns);
    let _ = std::fs::remove_dir_all(&dir);
    if let Err(e) = std::fs::create_dir_all(&dir) {
        eprintln!("lockstep bench: cannot create {}: {e}", dir.display());
        return ExitCode::FAILURE;
    }
    let base = match std::fs::read_to_string(root.join("config/horton.toml")) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("lockstep bench: config/horton.toml: {e}");
            return ExitCode::FAILURE;
        }
    };
    let config = dir.join("horton.toml");
    let text = base.replacen(
        "namespace = \"horton\"",
        &format!("namespace = \"{ns}\""),
        1,
    );
    if let Err(e) = std::fs::write(&config, text) {
        eprintln!("lockstep bench: cannot write {}: {e}", config.display());
        return ExitCode::FAILURE;
    }
    let period_s = match horton_config::load(&config) {
        Ok(c) => c.robot.period_s(),
        Err(e) => {
            eprintln!("lockstep bench: {e}");
            return ExitCode::FAILURE;
        }
    };
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!(
        "lockstep bench: {} s simulated per run, binaries in {}, {cores} cores, load before {}",
        o.seconds,
        bin_dir.display(),
        load_average()
    );
    // Per mode: the runs' wall times and how many held the CPUs awake.
    let mut walls = vec![Vec::new(); o.let_cpus_sleep.len()];
    let mut held_awake = vec![0; o.let_cpus_sleep.len()];
    let mode_name = |let_cpus_sleep: bool| {
        if let_cpus_sleep {
            "--let-cpus-sleep"
        } else {
            "default"
        }
    };
    // The modes take turns run by run, so a host whose speed drifts
    // weighs on both alike.
    for run in 0..o.runs {
        for (m, &let_cpus_sleep) in o.let_cpus_sleep.iter().enumerate() {
            let mode = mode_name(let_cpus_sleep);
            let log_dir = dir.join(format!("run{run}{}", if let_cpus_sleep { "s" } else { "" }));
            let cpu_before = children_cpu_s();
            let launched = std::time::Instant::now();
            let mut up = Command::new(bin_dir.join("horton"));
            up.arg("up")
                .arg("--lockstep")
                .arg("--duration")
                .arg(o.seconds.to_string())
                .arg("--config")
                .arg(&config)
                .arg("--log-dir")
                .arg(&log_dir)
                .env("IOX2_LOG_LEVEL", "Error")
                .env_remove("CARGO_PKG_NAME")
                .stdin(Stdio::null());
            if let_cpus_sleep {
                up.arg("--let-cpus-sleep");
            }
            let out = up.output();
            // Taken as the launcher returns, before this bench reads its logs.
            let launcher_wall_s = launched.elapsed().as_secs_f64();
            let cpu_after = children_cpu_s();
            let out = match out {
                Ok(o) => o,
                Err(e) => {
                    eprintln!("lockstep bench: cannot run horton up: {e}");
                    return ExitCode::FAILURE;
                }
            };
            let stdout = String::from_utf8_lossy(&out.stdout);
            let stderr = String::from_utf8_lossy(&out.stderr);
            let Some(wall) = wall_s(&stdout).filter(|_| out.status.success()) else {
                eprintln!(
                    "lockstep bench: {mode} run {run} failed ({}):\n{stdout}\n{stderr}",
                    out.status,
                );
                return ExitCode::FAILURE;
            };
            let awake = stdout.contains("horton: lockstep: the CPUs are kept out of deep idle");
            held_awake[m] += usize::from(awake);
            // The launcher's reason, where it could not hold them.
            for warning in stderr
                .lines()
                .filter(|l| l.contains("cannot keep the CPUs out of deep idle"))
            {
                println!("lockstep bench: {mode} run {run}: {warning}");
            }
            let (waited, late) = sim_waits(&log_dir).unwrap_or((f64::NAN, 0));
            let (user_s, sys_s) = (cpu_after.0 - cpu_before.0, cpu_after.1 - cpu_before.1);
            // The CPU of every process of the run, the launcher and the
            // simulator included, over the launcher's whole run (start-up and
            // shutdown too): the same span. Idle polling is the idle task's,
            // not in it.
            let cores_used = (user_s + sys_s) / launcher_wall_s;
            println!(
                "lockstep bench: {mode} run {run} (CPUs {}): {} s simulated in {wall:.2} s wall ({:.0} x real time, \
                 {:.0} us per {:.0}-ms period), {waited:.2} s of it the simulator waiting for the stack's answers, \
                 {late} answers late; CPU of all its processes {:.2} s (user {user_s:.2}, system {sys_s:.2}) \
                 in the launcher's {launcher_wall_s:.2} s, {cores_used:.2} of the {cores} cores on average; load {}",
                if awake { "kept awake" } else { "may sleep" },
                o.seconds,
                o.seconds / wall,
                wall / (o.seconds / period_s) * 1e6,
                period_s * 1e3,
                user_s + sys_s,
                load_average()
            );
            walls[m].push(wall);
        }
    }
    for (m, &let_cpus_sleep) in o.let_cpus_sleep.iter().enumerate() {
        let walls = &mut walls[m];
        walls.sort_by(f64::total_cmp);
        let median = walls[walls.len() / 2];
        // The goal is judged on `horton up --lockstep` as a user runs it.
        let verdict = if let_cpus_sleep {
            "not judged (--let-cpus-sleep)"
        } else if o.seconds != 130.0 {
            "not judged (not a 130-s run)"
        } else if held_awake[m] < o.runs {
            "not judged: the launcher could not keep the CPUs awake (its warning is above)"
        } else if median <= GOAL_WALL_S {
            "met"
        } else {
            "not met"
        };
        println!(
            "lockstep bench: {}: median {median:.2} s wall for {} s simulated (best {:.2} s); goal <= {GOAL_WALL_S} s for 130 s: {verdict}",
            mode_name(let_cpus_sleep),
            o.seconds,
            walls[0],
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
    ExitCode::SUCCESS
}
