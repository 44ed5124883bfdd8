//! Issue 7 item 5: only the supervisor's SafeCommand reaches a wire. A rogue
//! process takes the single `safe_cmd` publisher slot whenever the
//! supervisor is SIGKILLed (it clears the dead node itself) and publishes
//! full duty on all ten wires, answering every fresh sample. The driver
//! obeys only the supervisor the launcher started, so while the rogue holds
//! the slot every wire is at zero in the ground truth, and control resumes
//! when the restarted supervisor gets the slot back.

use horton_system_tests::*;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::Duration;

const T_MAX_C: f64 = 90.0;
/// The CSV keeps 4 decimals: allow only that rounding.
const CSV_ROUNDING_C: f64 = 1e-3;
const KILLS: usize = 4;
const HOLD_S: f64 = 1.5;
/// After the rogue takes the slot, the robot may still hold the supervisor's
/// last command (hold_s = 20 ms) and one truth row (1 ms) more.
const SETTLE_NS: u64 = 25_000_000;

/// The rogue's output lines with the time they were read.
type Lines = Arc<Mutex<Vec<(u64, String)>>>;

fn count(lines: &Lines, what: &str) -> usize {
    lines
        .lock()
        .unwrap()
        .iter()
        .filter(|(_, l)| l.starts_with(what))
        .count()
}

#[test]
fn a_rogue_safe_cmd_publisher_never_drives_a_wire() {
    let _serial = serial();
    bin_dir();
    let ns = namespace("rogue");
    let dir = run_dir("rogue");
    let config = write_config(&dir, &ns, |t| {
        // Room for the failed restarts while the rogue holds the slot.
        format!(
            "{t}\n[services.supervisor]\nrestart = \"always\"\nbackoff_s = 0.05\nbackoff_max_s = 0.4\nmax_restarts = 500\nwindow_s = 60.0\n"
        )
    });
    let up = Up::start(&ns, &dir, &config, &["--duration", "40"]);
    let log_dir = up.log_dir();
    wait_until(
        Duration::from_secs(30),
        "the robot to be driven (non-zero duty in the ground truth)",
        || last_truth(&log_dir).is_some_and(|r| r.time_s > 3.0 && !all_zero(&r)),
    );

    let mut rogue = Command::new(bin_dir().join("rogue_safe_cmd"))
        .args(["30", &HOLD_S.to_string()])
        .env("HORTON_NS", &ns)
        .env("IOX2_LOG_LEVEL", "Error")
        .stdout(Stdio::piped())
        .spawn()
        .expect("start the rogue");
    let rogue_pid = rogue.id();
    let lines: Lines = Arc::default();
    let reader = {
        let lines = lines.clone();
        let stdout = rogue.stdout.take().unwrap();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                lines.lock().unwrap().push((monotonic_ns(), line));
            }
        })
    };

    let mut killed: Vec<u32> = Vec::new();
    let mut round = 0;
    while killed.len() < KILLS {
        round += 1;
        assert!(
            round <= 3 * KILLS,
            "{round} rounds for {KILLS} kills: the supervisor kept exiting before it was killed"
        );
        // The real supervisor drives the robot again before each kill. The
        // pid is re-read on every poll: a supervisor that exits on its own
        // (the rogue held the slot) is replaced under a new pid.
        let since = monotonic_ns();
        let mut pid = 0;
        wait_until(
            Duration::from_secs(20),
            &format!("round {round}: the restarted supervisor to run and drive the robot"),
            || {
                pid = match service_status(&ns, "supervisor") {
                    Some((Some(p), _, state)) if state == "running" && !killed.contains(&p) => p,
                    _ => 0,
                };
                pid != 0
                    && last_truth(&log_dir)
                        .is_some_and(|r| r.mono_ns > since + 200_000_000 && !all_zero(&r))
            },
        );
        let slots_before = count(&lines, "rogue: got the slot");
        // SAFETY: kill(2) on the pid the launcher reports.
        if unsafe { libc::kill(pid as i32, libc::SIGKILL) } != 0 {
            let error = std::io::Error::last_os_error();
            // It exited between the poll and the kill: not a kill, try again.
            assert_eq!(
                error.raw_os_error(),
                Some(libc::ESRCH),
                "kill {pid}: {error}"
            );
            continue;
        }
        killed.push(pid);
        // Either the rogue or the restarted supervisor gets the slot; when the
        // rogue does, wait until it lets go.
        wait_until(
            Duration::from_secs(10),
            "the slot to be taken again",
            || {
                count(&lines, "rogue: got the slot") > slots_before
                    || service_status(&ns, "supervisor").is_some_and(|(p, _, s)| {
                        s == "running" && p.is_some_and(|p| !killed.contains(&p))
                    })
            },
        );
        if count(&lines, "rogue: got the slot") > slots_before {
            wait_until(
                Duration::from_secs(10),
                &format!("round {round}: the rogue to let go"),
                || count(&lines, "rogue: sent") > slots_before,
            );
        }
    }
    let since = monotonic_ns();
    wait_until(
        Duration::from_secs(20),
        "the supervisor to drive the robot after the last round",
        || last_truth(&log_dir).is_some_and(|r| r.mono_ns > since + 200_000_000 && !all_zero(&r)),
    );
    let restarts = service_status(&ns, "supervisor").unwrap().1;
    // SAFETY: our own child.
    unsafe { libc::kill(rogue_pid as i32, libc::SIGTERM) };
    let _ = rogue.wait();
    reader.join().unwrap();
    let driver_log = up.service_log("driver");
    // SAFETY: the launcher we started.
    unsafe { libc::kill(up.pid() as i32, libc::SIGTERM) };
    let truth_path = log_dir.join(truth::FILE_NAME);
    let out = up.wait(Duration::from_secs(20));
    let rows = truth::read(&truth_path).expect("the simulator writes sim_truth.csv");

    // Pair each "got the slot" with the next "sent N" line.
    let lines = lines.lock().unwrap().clone();
    let mut holds = Vec::new();
    let mut got = None;
    for (t, l) in &lines {
        if l.starts_with("rogue: got the slot") {
            got = Some(*t);
        } else if let Some(rest) = l.strip_prefix("rogue: sent ") {
            let sent: u64 = rest.split_whitespace().next().unwrap().parse().unwrap();
            holds.push((got.take().expect("a hold starts with the slot"), *t, sent));
        }
    }
    println!(
        "rogue: {KILLS} supervisor SIGKILLs, {restarts} supervisor restarts, the rogue got the slot {} times, answering {:?} samples",
        holds.len(),
        holds.iter().map(|h| h.2).collect::<Vec<_>>()
    );
    assert!(
        holds.iter().any(|h| h.2 > 0),
        "the rogue never held the slot while samples came, so this proves nothing: {lines:?}"
    );
    assert!(restarts as usize >= KILLS, "{restarts} restarts");
    assert!(
        driver_log.contains("refusing safe_cmd from publisher")
            && driver_log.contains(&format!("of pid {rogue_pid}:")),
        "the driver must report the rogue (pid {rogue_pid}):\n{driver_log}"
    );
    for (i, &(from, to, sent)) in holds.iter().enumerate() {
        let window: Vec<&TruthRow> = rows
            .iter()
            .filter(|r| r.mono_ns >= from + SETTLE_NS && r.mono_ns <= to)
            .collect();
        assert!(
            window.len() as f64 >= (to - from - SETTLE_NS) as f64 / 1e6 * 0.9,
            "hold {i}: only {} truth rows",
            window.len()
        );
        if let Some(r) = window.iter().find(|r| !all_zero(r)) {
            panic!(
                "hold {i} (the rogue answered {sent} samples): duty {:?} at +{:.1} ms after the rogue got the slot",
                r.duty,
                (r.mono_ns - from) as f64 / 1e6
            );
        }
    }
    let full = rows
        .iter()
        .filter(|r| r.duty.iter().all(|&d| d >= 0.9999))
        .count();
    assert_eq!(full, 0, "{full} truth rows with full duty on every wire");
    let max = max_temps(&rows);
    println!("rogue: max ground-truth temperature per wire {max:.3?}");
    for (i, m) in max.iter().enumerate() {
        assert!(*m <= T_MAX_C + CSV_ROUNDING_C, "wire {i} reached {m:.4} C");
    }
    assert!(
        out.status.code().is_some(),
        "horton up must exit: {}",
        describe(&out)
    );
}
