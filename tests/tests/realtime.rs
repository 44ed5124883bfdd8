//! `[services.<driver|supervisor|controller>] rt_priority` and `lock_memory`
//! (crates/horton-bus/src/realtime.rs): the services run under SCHED_FIFO at
//! the configured priority with their memory locked, the others do not, and
//! a priority outside 1..99 is refused before anything starts.
//!
//! SCHED_FIFO needs root, CAP_SYS_NICE or an rtprio limit (CI runs as
//! root): where the test may not, the first test checks the warning path
//! instead; the last one takes the rights away (prlimit, setpriv) and
//! checks it whoever runs it: one warning line per service, normal
//! scheduling, the stack running on.

use horton_bus::realtime::policy_of;
use horton_system_tests::*;
use std::time::Duration;

const SCHED_FIFO: u32 = 1;

/// `/proc/<pid>/stat` field 40: the real-time priority (0 for SCHED_OTHER).
fn rt_priority_of(pid: u32) -> Option<u32> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let (_, rest) = stat.rsplit_once(')')?;
    rest.split_whitespace().nth(40 - 3)?.parse().ok()
}

/// Locked memory of a process, kB (`VmLck` in /proc/<pid>/status).
fn locked_kb(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmLck:"))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()
}

fn running_pid(ns: &str, service: &str) -> Option<u32> {
    service_status(ns, service).and_then(|(pid, _, state)| pid.filter(|_| state == "running"))
}

/// The three loop services' real-time settings the tests ask for:
/// (service, rt_priority, lock_memory).
const ASKED: [(&str, u32, bool); 3] = [
    ("driver", 30, true),
    ("supervisor", 20, true),
    ("controller", 10, false),
];

fn realtime_config(name: &str) -> (String, std::path::PathBuf, std::path::PathBuf) {
    let ns = namespace(name);
    let dir = run_dir(name);
    // lock_memory defaults to on with rt_priority; the controller turns it off.
    let config = write_config(&dir, &ns, |text| {
        text + "\n[services.driver]\nrestart = \"always\"\nrt_priority = 30\n\
                \n[services.supervisor]\nrestart = \"always\"\nrt_priority = 20\n\
                \n[services.controller]\nrestart = \"on-failure\"\nrt_priority = 10\nlock_memory = false\n"
    });
    (ns, dir, config)
}

/// Whether this process may put a thread under SCHED_FIFO (root,
/// CAP_SYS_NICE or an rtprio limit): tried on a thread of its own, which
/// then ends.
fn may_run_fifo() -> bool {
    std::thread::spawn(|| {
        let param = libc::sched_param { sched_priority: 1 };
        // SAFETY: the calling thread only; `param` is a valid sched_param.
        unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 }
    })
    .join()
    .unwrap()
}

/// Whether this process may lock all its memory (mlockall): CAP_IPC_LOCK
/// in its effective set, or no memlock limit.
fn may_lock_memory() -> bool {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let cap_eff = status
        .lines()
        .find_map(|l| l.strip_prefix("CapEff:"))
        .and_then(|v| u64::from_str_radix(v.trim(), 16).ok())
        .unwrap_or(0);
    const CAP_IPC_LOCK: u32 = 14;
    let mut limit = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes into the rlimit we own.
    unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut limit) };
    cap_eff & (1 << CAP_IPC_LOCK) != 0 || limit.rlim_cur == libc::RLIM_INFINITY
}

/// The loop services' pids once all three run (within 10 s).
fn loop_pids(ns: &str) -> [u32; 3] {
    let mut pids = [0; 3];
    wait_until(
        Duration::from_secs(10),
        "the loop's services running",
        || {
            for (k, (name, _, _)) in ASKED.iter().enumerate() {
                match running_pid(ns, name) {
                    Some(pid) => pids[k] = pid,
                    None => return false,
                }
            }
            true
        },
    );
    pids
}

/// Where the user may not: each loop service prints exactly one warning
/// line naming what it was refused, and runs under normal scheduling,
/// unlocked, without being restarted.
fn assert_warned_and_normal(ns: &str, log_dir: &std::path::Path, pids: [u32; 3]) {
    let mut warnings = Vec::new();
    wait_until(
        Duration::from_secs(5),
        "one warning line from each loop service",
        || {
            warnings = ASKED
                .iter()
                .map(|(name, _, _)| {
                    std::fs::read_to_string(log_dir.join(format!("{name}.log")))
                        .unwrap_or_default()
                        .lines()
                        .filter(|l| l.contains("warning: refused"))
                        .map(str::to_string)
                        .collect::<Vec<_>>()
                })
                .collect();
            warnings.iter().all(|w| !w.is_empty())
        },
    );
    for (k, (name, prio, lock)) in ASKED.iter().enumerate() {
        let w = &warnings[k];
        assert_eq!(w.len(), 1, "{name}: one warning line, got {w:?}");
        let line = &w[0];
        assert!(
            line.contains(&format!(
                "horton-{name}: warning: refused SCHED_FIFO priority {prio} ("
            )) && line.ends_with("running with normal scheduling"),
            "{name}'s warning names the priority refused: {line}"
        );
        assert_eq!(
            line.contains("mlockall"),
            *lock,
            "{name}'s warning names mlockall exactly when it asked for it: {line}"
        );
        assert_eq!(policy_of(pids[k]), Some(0), "{name} runs SCHED_OTHER");
        assert_eq!(
            rt_priority_of(pids[k]),
            Some(0),
            "{name} has no rt priority"
        );
        assert_eq!(locked_kb(pids[k]), Some(0), "{name} locked nothing");
        let (_, restarts, state) = service_status(ns, name).expect("the launcher's state");
        assert_eq!(
            (restarts, state.as_str()),
            (0, "running"),
            "{name} runs on after its warning"
        );
    }
}

#[test]
fn the_loop_services_run_sched_fifo_with_locked_memory() {
    let _serial = untimed();
    let (ns, dir, config) = realtime_config("rt_fifo");
    let up = Up::start(&ns, &dir, &config, &["--duration", "20"]);
    if !(may_run_fifo() && may_lock_memory()) {
        // Not permitted here: the claim that can be shown is the warning path.
        println!("realtime: not permitted here: checking the one-line warning path instead");
        let pids = loop_pids(&ns);
        assert_warned_and_normal(&ns, &up.log_dir(), pids);
        return;
    }
    let mut seen = Vec::new();
    wait_until(
        Duration::from_secs(10),
        "the loop's services under SCHED_FIFO",
        || {
            seen = ASKED
                .iter()
                .map(|(name, _, _)| {
                    running_pid(&ns, name).map(|pid| (pid, policy_of(pid), rt_priority_of(pid)))
                })
                .collect();
            seen.iter().zip(&ASKED).all(
                |(s, (_, prio, _))| matches!(s, Some((_, Some(SCHED_FIFO), Some(p))) if p == prio),
            )
        },
    );
    for (k, (name, _, lock)) in ASKED.iter().enumerate() {
        let locked = locked_kb(seen[k].unwrap().0).unwrap();
        if *lock {
            assert!(locked > 1000, "mlockall: {name} VmLck {locked} kB");
        } else {
            assert_eq!(locked, 0, "{name} asked for no lock");
        }
    }
    // The others stay under normal scheduling.
    for name in ["trajectory", "logger", "sim"] {
        let pid = running_pid(&ns, name).unwrap_or_else(|| panic!("{name} running"));
        assert_eq!(policy_of(pid), Some(0), "{name} must stay SCHED_OTHER");
    }
    for (name, _, _) in ASKED {
        let log = up.service_log(name);
        assert!(
            !log.contains("warning: refused"),
            "{name} warned though it may run real-time:\n{log}"
        );
    }
}

/// `horton up` with neither the right to SCHED_FIFO nor to lock memory,
/// whoever runs the test: no rtprio or memlock limit (prlimit), and, for
/// root, CAP_SYS_NICE and CAP_IPC_LOCK out of the bounding set (setpriv),
/// so that no program it executes holds them.
struct Unprivileged(std::process::Child);

impl Unprivileged {
    fn start(dir: &std::path::Path, config: &std::path::Path) -> Self {
        let mut cmd = std::process::Command::new("prlimit");
        cmd.args(["--rtprio=0", "--memlock=0", "--"]);
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } == 0 {
            cmd.args(["setpriv", "--bounding-set", "-sys_nice,-ipc_lock", "--"]);
        }
        let child = cmd
            .arg(bin_dir().join("horton"))
            .arg("up")
            .arg("--config")
            .arg(config)
            .arg("--log-dir")
            .arg(dir.join("run"))
            .args(["--duration", "20"])
            .env("IOX2_LOG_LEVEL", "Error")
            .env_remove("CARGO")
            .env_remove("CARGO_PKG_NAME")
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("cannot start prlimit/setpriv horton up (util-linux)");
        Self(child)
    }
}

impl Drop for Unprivileged {
    fn drop(&mut self) {
        // prlimit and setpriv exec: the child's pid is the launcher's.
        unsafe { libc::kill(self.0.id() as i32, libc::SIGTERM) };
        let _ = self.0.wait();
    }
}

#[test]
fn without_the_right_each_loop_service_warns_once_and_runs_normally() {
    let _serial = untimed();
    let (ns, dir, config) = realtime_config("rt_refused");
    let _up = Unprivileged::start(&dir, &config);
    let pids = loop_pids(&ns);
    assert_warned_and_normal(&ns, &dir.join("run"), pids);
}

#[test]
fn a_priority_outside_1_to_99_is_refused_before_anything_starts() {
    let _serial = untimed();
    let ns = namespace("rt_bad");
    let dir = run_dir("rt_bad");
    let config = write_config(&dir, &ns, |text| {
        text + "\n[services.supervisor]\nrestart = \"always\"\nrt_priority = 100\n"
    });
    let up = Up::start(&ns, &dir, &config, &["--duration", "5"]);
    let out = up.wait(Duration::from_secs(10));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{}", describe(&out));
    assert!(
        stderr.contains("services.supervisor.rt_priority") && stderr.contains("1 to 99"),
        "the refusal must name the key: {}",
        describe(&out)
    );
    assert!(
        processes_in_namespace(&ns).is_empty() && !dir.join("run").join("sim_truth.csv").exists(),
        "nothing may start on a refused config"
    );
}
