//! Runs the workspace's test binaries a few at a time instead of one after
//! the other as `cargo test` does, so that system tests which judge no timing
//! overlap (the machine has 2 cores; most of a system test is a robot running
//! in real time).
//!
//! The rules, in order:
//!
//! 1. `cargo build --all-targets` builds every binary the system tests start
//!    (`cargo test` alone does not link other packages' binaries), then
//!    `cargo test --no-run --message-format=json`, which compiles nothing
//!    more, names every test executable `cargo test` would run.
//! 2. Up to `HORTON_TEST_JOBS` (default 3) executables run at once, each in
//!    its package's directory with the environment `cargo test` gives it.
//! 3. Timing is protected by the machine-wide lock of tests/src/lib.rs: a
//!    system test that judges timing takes it exclusively itself; every
//!    other package's test executable (pure unit and property tests, which
//!    can load both cores) runs under a shared hold that this runner takes
//!    for it. The doc tests run last under a shared hold.
//! 4. The system test executables whose source takes the exclusive lock
//!    (`serial()`) run one after another on a lane of their own, so that
//!    they never fill every worker while waiting for each other; the other
//!    lanes run everything else, and the timed lane joins them when it is done.
//! 5. Each executable's output is printed whole when it ends, then a table of
//!    wall times, slowest first; any failure makes the run fail, after all
//!    have run (as `--no-fail-fast`).

use std::collections::VecDeque;
use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The package whose tests lock the machine themselves (tests/src/lib.rs).
const SYSTEM_TESTS_PACKAGE: &str = "horton-system-tests";
const LOCK_FILE: &str = "horton-system-tests.lock";
const DEFAULT_JOBS: usize = 3;

/// One thing to run: a test executable, or cargo for the doc tests.
struct Job {
    label: String,
    program: PathBuf,
    args: Vec<String>,
    dir: PathBuf,
    envs: Vec<(String, String)>,
    /// Held shared by the runner (rule 3) rather than by the tests.
    shared_hold: bool,
    /// Takes the exclusive lock itself (rule 4).
    timed: bool,
}

struct Outcome {
    label: String,
    ok: bool,
    /// From the start of the job, the wait for the shared hold included.
    wall: Duration,
    /// Of `wall`, waiting for the shared hold (a timed test held the lock).
    waited: Duration,
    output: String,
}

/// `cargo_args` go to cargo, `test_args` (after `--`) to every executable.
pub fn run(
    root: &Path,
    cargo: &str,
    envs: &[(String, String)],
    cargo_args: &[String],
    test_args: &[String],
) -> Result<(), String> {
    let started = Instant::now();
    let mut jobs = test_executables(root, cargo, envs, cargo_args, test_args)?;
    let mut doc_args = vec!["test".to_string()];
    doc_args.extend(workspace_flag(cargo_args));
    doc_args.extend(cargo_args.iter().cloned());
    doc_args.push("--doc".into());
    if !test_args.is_empty() {
        doc_args.push("--".into());
        doc_args.extend(test_args.iter().cloned());
    }
    jobs.push_back(Job {
        label: "doc tests".into(),
        program: cargo.into(),
        args: doc_args,
        dir: root.to_path_buf(),
        envs: envs.to_vec(),
        shared_hold: true,
        timed: false,
    });
    let jobs_count = jobs.len();
    let width = std::env::var("HORTON_TEST_JOBS")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
        .filter(|&n| n > 0)
        .unwrap_or(DEFAULT_JOBS);

    let (timed, others): (VecDeque<Job>, VecDeque<Job>) = jobs.into_iter().partition(|j| j.timed);
    println!(
        "xtask: {jobs_count} test executables, {width} at a time ({} timed ones on one lane)",
        timed.len()
    );
    let queues = Arc::new(Mutex::new((timed, others)));
    let outcomes = Arc::new(Mutex::new(Vec::new()));
    let workers: Vec<_> = (0..width)
        .map(|lane| {
            let queues = Arc::clone(&queues);
            let outcomes = Arc::clone(&outcomes);
            std::thread::spawn(move || {
                loop {
                    let next = {
                        let mut q = queues.lock().unwrap();
                        if lane == 0 {
                            q.0.pop_front().or_else(|| q.1.pop_front())
                        } else {
                            q.1.pop_front()
                        }
                    };
                    let Some(job) = next else {
                        break;
                    };
                    let outcome = run_job(job);
                    let mut done = outcomes.lock().unwrap();
                    done.push(outcome);
                    let o = done.last().unwrap();
                    println!(
                        "\nxtask: [{}/{jobs_count}] {}: {} in {:.1} s{}\n{}",
                        done.len(),
                        o.label,
                        if o.ok { "ok" } else { "FAILED" },
                        o.wall.as_secs_f64(),
                        waited_note(o.waited),
                        o.output.trim_end()
                    );
                }
            })
        })
        .collect();
    for w in workers {
        w.join().map_err(|_| "a test runner thread panicked")?;
    }

    let mut outcomes = std::mem::take(&mut *outcomes.lock().unwrap());
    outcomes.sort_by_key(|o| std::cmp::Reverse(o.wall));
    println!(
        "\nxtask: wall time per test executable, slowest first (all: {:.1} s)",
        started.elapsed().as_secs_f64()
    );
    for o in &outcomes {
        println!(
            "  {:>7.1} s  {}{}{}",
            o.wall.as_secs_f64(),
            o.label,
            waited_note(o.waited),
            if o.ok { "" } else { "  FAILED" }
        );
    }
    let failed: Vec<&str> = outcomes
        .iter()
        .filter(|o| !o.ok)
        .map(|o| o.label.as_str())
        .collect();
    if failed.is_empty() {
        Ok(())
    } else {
        Err(format!("failed: {}", failed.join(", ")))
    }
}

/// " (N s of it waiting for the lock)" when the wait was worth saying.
fn waited_note(waited: Duration) -> String {
    if waited >= Duration::from_millis(500) {
        format!(
            " ({:.1} s of it waiting for the lock)",
            waited.as_secs_f64()
        )
    } else {
        String::new()
    }
}

/// `--workspace` unless the caller chose packages.
fn workspace_flag(cargo_args: &[String]) -> Option<String> {
    let chose = cargo_args
        .iter()
        .any(|a| a == "-p" || a.starts_with("--package") || a.starts_with("-p"));
    (!chose).then(|| "--workspace".to_string())
}

/// Rule 1: builds the tests and lists them in cargo's order.
fn test_executables(
    root: &Path,
    cargo: &str,
    envs: &[(String, String)],
    cargo_args: &[String],
    test_args: &[String],
) -> Result<VecDeque<Job>, String> {
    println!("xtask: cargo build --all-targets {}", cargo_args.join(" "));
    let built = Command::new(cargo)
        .current_dir(root)
        .arg("build")
        .args(workspace_flag(cargo_args))
        .args(cargo_args)
        .arg("--all-targets")
        .envs(envs.iter().map(|(k, v)| (k, v)))
        .status()
        .map_err(|e| format!("cannot run cargo build: {e}"))?;
    if !built.success() {
        return Err(format!("building the workspace failed ({built})"));
    }
    let mut cmd = Command::new(cargo);
    cmd.current_dir(root)
        .arg("test")
        .args(workspace_flag(cargo_args))
        .args(cargo_args)
        .args(["--no-run", "--message-format=json-render-diagnostics"])
        .envs(envs.iter().map(|(k, v)| (k, v)))
        .stdout(Stdio::piped());
    println!("xtask: cargo test --no-run {}", cargo_args.join(" "));
    let mut child = cmd
        .spawn()
        .map_err(|e| format!("cannot run cargo test --no-run: {e}"))?;
    let stdout = child.stdout.take().expect("piped");
    let mut jobs = VecDeque::new();
    for line in BufReader::new(stdout).lines() {
        let line = line.map_err(|e| format!("reading cargo's output: {e}"))?;
        if !line.contains(r#""reason":"compiler-artifact""#) {
            continue;
        }
        let (Some(exe), Some(manifest), Some(package_id), Some(src)) = (
            json_string(&line, "executable"),
            json_string(&line, "manifest_path"),
            json_string(&line, "package_id"),
            json_string(&line, "src_path"),
        ) else {
            continue;
        };
        // A test harness, not a plain binary built for the tests to run.
        let profile = line.split(r#""profile":{"#).nth(1).unwrap_or("");
        if !profile[..profile.find('}').unwrap_or(0)].contains(r#""test":true"#) {
            continue;
        }
        let dir = Path::new(&manifest)
            .parent()
            .ok_or_else(|| format!("cargo named the manifest {manifest}"))?
            .to_path_buf();
        let package = package_name(&package_id);
        let src_rel = Path::new(&src)
            .strip_prefix(&dir)
            .map_or_else(|_| src.clone(), |p| p.display().to_string());
        let system_test = package == SYSTEM_TESTS_PACKAGE;
        let timed = system_test
            && std::fs::read_to_string(&src).is_ok_and(|text| text.contains("serial()"));
        let mut job_envs = envs.to_vec();
        job_envs.push(("CARGO".into(), cargo.into()));
        job_envs.push(("CARGO_MANIFEST_DIR".into(), dir.display().to_string()));
        job_envs.push(("CARGO_PKG_NAME".into(), package.clone()));
        jobs.push_back(Job {
            label: format!("{package} {src_rel}"),
            program: exe.into(),
            args: test_args.to_vec(),
            dir,
            envs: job_envs,
            shared_hold: !system_test,
            timed,
        });
    }
    let status = child
        .wait()
        .map_err(|e| format!("waiting for cargo test --no-run: {e}"))?;
    if !status.success() {
        return Err(format!("building the tests failed ({status})"));
    }
    Ok(jobs)
}

/// Rules 2 and 3 for one job.
fn run_job(job: Job) -> Outcome {
    let started = Instant::now();
    let hold = if job.shared_hold {
        match shared_hold() {
            Ok(file) => Some(file),
            Err(e) => {
                return Outcome {
                    label: job.label,
                    ok: false,
                    wall: started.elapsed(),
                    waited: started.elapsed(),
                    output: e,
                };
            }
        }
    } else {
        None
    };
    let waited = started.elapsed();
    let result = Command::new(&job.program)
        .args(&job.args)
        .current_dir(&job.dir)
        .envs(job.envs.iter().map(|(k, v)| (k, v)))
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .and_then(|mut child| {
            // stderr on a thread of its own, so that neither pipe fills up.
            let mut stderr = child.stderr.take().expect("piped");
            let err_reader = std::thread::spawn(move || {
                let mut s = String::new();
                let _ = stderr.read_to_string(&mut s);
                s
            });
            let mut out = String::new();
            let _ = child.stdout.take().expect("piped").read_to_string(&mut out);
            let status = child.wait()?;
            out.push_str(&err_reader.join().unwrap_or_default());
            Ok((status, out))
        });
    drop(hold);
    let wall = started.elapsed();
    match result {
        Ok((status, output)) => Outcome {
            label: job.label,
            ok: status.success(),
            wall,
            waited,
            output: if status.success() {
                output
            } else {
                format!("{output}\nxtask: exited with {status}")
            },
        },
        Err(e) => Outcome {
            label: job.label,
            ok: false,
            wall,
            waited,
            output: format!("cannot run {}: {e}", job.program.display()),
        },
    }
}

/// The shared hold on the machine-wide lock (the file tests/src/lib.rs uses).
fn shared_hold() -> Result<File, String> {
    let path = std::env::temp_dir().join(LOCK_FILE);
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .map_err(|e| format!("cannot open {}: {e}", path.display()))?;
    file.lock_shared()
        .map_err(|e| format!("cannot lock {}: {e}", path.display()))?;
    Ok(file)
}

/// The string value of `"key":"..."` in one line of cargo's JSON (paths and
/// ids: cargo escapes only `"` and `\` in them, which a workspace path here
/// does not contain).
fn json_string(line: &str, key: &str) -> Option<String> {
    let pattern = format!("\"{key}\":\"");
    let start = line.find(&pattern)? + pattern.len();
    let end = start + line[start..].find('"')?;
    Some(line[start..end].replace("\\\\", "\\"))
}

/// `path+file:///work/main/tests#horton-system-tests@0.1.0` is
/// horton-system-tests; `path+file:///work/main/crates/horton-bus#0.1.0`
/// (directory named as the package) is horton-bus.
fn package_name(package_id: &str) -> String {
    let (path, fragment) = package_id.split_once('#').unwrap_or((package_id, ""));
    match fragment.split_once('@') {
        Some((name, _)) => name.to_string(),
        None => path.rsplit('/').next().unwrap_or(path).to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn package_names_from_cargo_ids() {
        assert_eq!(
            package_name("path+file:///work/main/tests#horton-system-tests@0.1.0"),
            "horton-system-tests"
        );
        assert_eq!(
            package_name("path+file:///work/main/crates/horton-bus#0.1.0"),
            "horton-bus"
        );
    }

    #[test]
    fn strings_from_a_line_of_cargo_json() {
        let line = r#"{"reason":"compiler-artifact","manifest_path":"/w/tests/Cargo.toml","executable":"/w/target/debug/deps/chaos-1"}"#;
        assert_eq!(
            json_string(line, "executable").as_deref(),
            Some("/w/target/debug/deps/chaos-1")
        );
        assert_eq!(json_string(line, "nothing"), None);
        assert_eq!(json_string(r#"{"executable":null}"#, "executable"), None);
    }

    #[test]
    fn packages_chosen_by_the_caller_drop_workspace() {
        assert_eq!(workspace_flag(&[]).as_deref(), Some("--workspace"));
        assert_eq!(workspace_flag(&["-p".into(), "horton-bus".into()]), None);
        assert_eq!(workspace_flag(&["--package=horton-bus".into()]), None);
    }
}
