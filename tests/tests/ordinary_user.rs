//! The stack as an ordinary user: a non-root user in the dialout group runs
//! a short scenario; its run state lives in its own private directory
//! (`horton_bus::run_state`: `$XDG_RUNTIME_DIR/horton`), its iceoryx2 files
//! in its own root path and prefix (crates/horton-bus/src/iceoryx_config.rs),
//! never in /tmp/horton-run; and a run-state directory another user made
//! first is refused.
//!
//! It must run as root (CI does): it creates the user `horton-ci` (useradd,
//! idempotent) and runs the stack as that user (runuser). Run as anyone
//! else, it fails saying so: it cannot show what it claims.

use horton_system_tests::*;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const USER: &str = "horton-ci";

fn run(cmd: &mut Command) -> Output {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e}"));
    assert!(out.status.success(), "{cmd:?} failed: {}", describe(&out));
    out
}

/// Creates the user (in group dialout) unless it exists; its uid and
/// whether this run created it.
fn ensure_user() -> (u32, bool) {
    let exists = Command::new("id").arg("-u").arg(USER).output().unwrap();
    let create = !exists.status.success();
    if create {
        run(Command::new("useradd")
            .args(["--no-create-home", "--shell", "/usr/sbin/nologin"])
            .args(["--groups", "dialout"])
            .arg(USER));
    }
    // An existing user may have lost the group: add it again (no-op if in it).
    run(Command::new("usermod").args(["-a", "-G", "dialout", USER]));
    let groups = run(Command::new("id").arg("-nG").arg(USER));
    assert!(
        String::from_utf8_lossy(&groups.stdout)
            .split_whitespace()
            .any(|g| g == "dialout"),
        "{USER} is in group dialout"
    );
    let uid = run(Command::new("id").arg("-u").arg(USER));
    (
        String::from_utf8_lossy(&uid.stdout).trim().parse().unwrap(),
        create,
    )
}

/// What the test leaves on the machine, removed on drop (a failed assert
/// too): the staged files, the user's fallback run root, its iceoryx2
/// shared memory, and the user if this run created it. A second run starts
/// from the same state as the first.
struct Cleanup {
    uid: u32,
    created_user: bool,
    paths: Vec<PathBuf>,
}

/// The user's iceoryx2 shared-memory files (prefix `iox2_u<uid>_`).
fn user_shm_files(uid: u32) -> Vec<PathBuf> {
    let prefix = format!("iox2_u{uid}_");
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
                .map(|e| e.path())
                .collect()
        })
        .unwrap_or_default()
}

/// The pids of the processes running as `uid`.
fn processes_of_uid(uid: u32) -> Vec<u32> {
    std::fs::read_dir("/proc")
        .map(|d| {
            d.flatten()
                .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
                .filter(|pid| {
                    std::fs::metadata(format!("/proc/{pid}")).is_ok_and(|m| m.uid() == uid)
                })
                .collect()
        })
        .unwrap_or_default()
}

impl Drop for Cleanup {
    fn drop(&mut self) {
        // A failed run may leave the stack running as the user (this
        // test's processes: nothing else runs as it); userdel needs it gone.
        for pid in processes_of_uid(self.uid) {
            // SAFETY: kill(2) on a pid read from /proc.
            unsafe { libc::kill(pid as i32, libc::SIGKILL) };
        }
        for path in &self.paths {
            let _ = std::fs::remove_dir_all(path);
        }
        for file in user_shm_files(self.uid) {
            let _ = std::fs::remove_file(file);
        }
        if self.created_user {
            let _ = Command::new("userdel").arg(USER).status();
        }
    }
}

/// A directory the user owns, mode `mode`.
fn user_dir(path: &Path, uid: u32, mode: u32) {
    std::fs::create_dir_all(path).unwrap();
    std::os::unix::fs::chown(path, Some(uid), None).unwrap();
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).unwrap();
}

/// The binaries and the config where the user can read them (the repository
/// may live under /root, which the user cannot enter).
fn stage(base: &Path, config: &Path) -> (PathBuf, PathBuf) {
    let bin = base.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    for entry in std::fs::read_dir(bin_dir()).unwrap().flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let is_binary = (name == "horton" || name.starts_with("horton-"))
            && !name.contains('.')
            && entry.file_type().unwrap().is_file();
        if is_binary {
            std::fs::copy(entry.path(), bin.join(&name)).unwrap();
            std::fs::set_permissions(bin.join(&name), std::fs::Permissions::from_mode(0o755))
                .unwrap();
        }
    }
    let staged_config = base.join("horton.toml");
    std::fs::copy(config, &staged_config).unwrap();
    std::fs::set_permissions(&staged_config, std::fs::Permissions::from_mode(0o644)).unwrap();
    (bin, staged_config)
}

/// `horton ARGS` as the user, with `XDG_RUNTIME_DIR` as given (or unset).
fn as_user(bin: &Path, xdg: Option<&Path>, args: &[&str]) -> Command {
    let mut cmd = Command::new("runuser");
    cmd.args([
        "-u",
        USER,
        "--",
        "env",
        "-u",
        "XDG_RUNTIME_DIR",
        "-u",
        "HORTON_NS",
    ]);
    if let Some(xdg) = xdg {
        cmd.arg(format!("XDG_RUNTIME_DIR={}", xdg.display()));
    }
    cmd.arg("IOX2_LOG_LEVEL=Error")
        .arg(bin.join("horton"))
        .args(args)
        .env_remove("CARGO")
        .env_remove("CARGO_PKG_NAME")
        .current_dir(bin);
    cmd
}

fn owner_of_process(pid: u32) -> u32 {
    std::fs::metadata(format!("/proc/{pid}")).unwrap().uid()
}

#[test]
fn an_ordinary_user_runs_the_stack_with_private_run_state() {
    // SAFETY: geteuid(2) cannot fail.
    let euid = unsafe { libc::geteuid() };
    assert_eq!(
        euid, 0,
        "tests/tests/ordinary_user.rs must run as root (CI does): it creates the user {USER} and runs the stack as that user. Run it with sudo, or leave this test binary out"
    );
    let _lock = untimed();
    let (uid, created_user) = ensure_user();
    let ns = namespace("ordinary");
    let dir = run_dir("ordinary");
    let config = write_config(&dir, &ns, |t| t);
    let scenario = Scenario::load(&config);
    // A short private base in /tmp: socket paths under it stay short.
    let base = PathBuf::from(format!("/tmp/horton-ordinary-{}", std::process::id()));
    let fallback = PathBuf::from(format!("/tmp/horton-run-{uid}"));
    let _cleanup = Cleanup {
        uid,
        created_user,
        paths: vec![base.clone(), fallback.clone()],
    };
    let _ = std::fs::remove_dir_all(&base);
    std::fs::create_dir_all(&base).unwrap();
    std::fs::set_permissions(&base, std::fs::Permissions::from_mode(0o755)).unwrap();
    let (bin, staged_config) = stage(&base, &config);
    let xdg = base.join("xdg");
    user_dir(&xdg, uid, 0o700); // what systemd makes /run/user/<uid>
    let log_dir = base.join("run");
    user_dir(&log_dir, uid, 0o755);

    // A runtime directory of another user (here root's) is refused, before anything starts.
    let foreign = base.join("foreign-xdg");
    std::fs::create_dir_all(&foreign).unwrap();
    let refused = as_user(&bin, Some(&foreign), &["ps", "--ns", &ns])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(
        !refused.status.success()
            && err.contains("belongs to uid 0")
            && err.contains("XDG_RUNTIME_DIR"),
        "a foreign XDG_RUNTIME_DIR is refused naming it: {}",
        describe(&refused)
    );

    let started = Instant::now();
    let mut child = as_user(
        &bin,
        Some(&xdg),
        &[
            "up",
            "--config",
            staged_config.to_str().unwrap(),
            "--log-dir",
            log_dir.to_str().unwrap(),
            "--duration",
            "5",
        ],
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .expect("runuser horton up");

    // While it runs: the state file is in the user's directory, the driver
    // runs as the user, and nothing is in the old shared place.
    let state_file = xdg.join("horton").join(&ns).join("services.json");
    wait_until(
        Duration::from_secs(20),
        "the launcher's state file in $XDG_RUNTIME_DIR/horton/<ns>/",
        || {
            std::fs::read_to_string(&state_file)
                .is_ok_and(|t| t.contains("\"driver\"") && t.contains("\"running\""))
        },
    );
    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&state_file).unwrap()).unwrap();
    let driver_pid = state["services"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["name"] == "driver")
        .and_then(|r| r["pid"].as_u64())
        .expect("the driver's pid") as u32;
    assert_eq!(
        owner_of_process(driver_pid),
        uid,
        "the driver runs as {USER}"
    );
    let run_root = xdg.join("horton");
    assert_eq!(std::fs::metadata(&run_root).unwrap().mode() & 0o777, 0o700);
    assert_eq!(std::fs::metadata(&run_root).unwrap().uid(), uid);
    assert!(
        run_root.join(&ns).join("supervisor.pid").exists(),
        "supervisor.pid beside the state file"
    );
    assert!(
        !Path::new("/tmp/horton-run").join(&ns).exists(),
        "nothing of the run in the old shared /tmp/horton-run"
    );
    let node_dir = run_root.join("iceoryx2").join("nodes");
    assert!(
        std::fs::read_dir(&node_dir).is_ok_and(|mut d| d.next().is_some()),
        "the user's iceoryx2 nodes live under {}",
        node_dir.display()
    );
    let prefix = format!("iox2_u{uid}_");
    assert!(
        std::fs::read_dir("/dev/shm")
            .unwrap()
            .flatten()
            .any(|e| e.file_name().to_string_lossy().starts_with(&prefix)),
        "the user's shared memory carries the prefix {prefix}"
    );
    // `horton ps` as the user finds it; as root (another user) it does not.
    let ps = run(&mut as_user(&bin, Some(&xdg), &["ps", "--ns", &ns]));
    assert!(String::from_utf8_lossy(&ps.stdout).contains("driver"));

    let deadline = started + Duration::from_secs(40);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("horton up as {USER} did not stop after --duration");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let out = child.wait_with_output().unwrap();
    assert!(status.success(), "horton up as {USER}: {}", describe(&out));

    let rows = truth::read(&log_dir.join(truth::FILE_NAME))
        .expect("sim_truth.csv written by the user's simulator");
    assert!(
        rows.iter().any(|r| !all_zero(r)),
        "the robot was driven (some non-zero duty in the ground truth)"
    );
    assert_safe(&rows, &scenario, "the stack as an ordinary user");
    assert!(!state_file.exists(), "a clean exit removes the state file");

    // The private fallback: without XDG_RUNTIME_DIR the run root is
    // /tmp/horton-run-<uid>; one that another user created first is refused.
    let _ = std::fs::remove_dir_all(&fallback);
    std::fs::create_dir(&fallback).unwrap();
    std::fs::set_permissions(&fallback, std::fs::Permissions::from_mode(0o700)).unwrap();
    let refused = as_user(&bin, None, &["ps", "--ns", &ns]).output().unwrap();
    std::fs::remove_dir(&fallback).unwrap();
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(
        !refused.status.success()
            && err.contains(&fallback.display().to_string())
            && err.contains("belongs to uid 0"),
        "a fallback directory made by another user is refused: {}",
        describe(&refused)
    );
    let made = as_user(&bin, None, &["ps", "--ns", &ns]).output().unwrap();
    let facts = std::fs::metadata(&fallback).expect("horton made the fallback directory");
    assert_eq!((facts.uid(), facts.mode() & 0o777), (uid, 0o700));
    assert!(
        String::from_utf8_lossy(&made.stderr).contains("no horton up is running"),
        "{}",
        describe(&made)
    );
    // A clean exit leaves none of the user's iceoryx2 files behind but the
    // machine-wide management segment iceoryx2 keeps by design (root's
    // `iox2_..._node.*.global_mgmt` stays too); the cleanup removes it.
    let left: Vec<PathBuf> = user_shm_files(uid)
        .into_iter()
        .filter(|p| !p.to_string_lossy().ends_with(".global_mgmt"))
        .collect();
    assert!(
        left.is_empty(),
        "iceoryx2 files of {USER} left in /dev/shm after a clean exit: {left:?}"
    );
}
