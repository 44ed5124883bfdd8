//! Helpers for the launcher's system tests (`tests/tests/launcher.rs`,
//! `restarts.rs`, `operate.rs`): running `horton` subcommands, watching
//! processes end, reading the launcher's arm_state from the bus.

use crate::{bin_dir, monotonic_ns};
use horton_msgs::ArmState;
use std::path::Path;
use std::process::{Command, Output};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Runs `horton ARGS...` to completion.
pub fn horton_output(args: &[&str]) -> Output {
    Command::new(bin_dir().join("horton"))
        .args(args)
        .env("IOX2_LOG_LEVEL", "Error")
        .output()
        .expect("cannot run horton")
}

/// The process is alive (not gone, not a zombie waiting to be reaped).
pub fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => !stat
            .rsplit_once(')')
            .is_some_and(|(_, rest)| rest.trim_start().starts_with('Z')),
        Err(_) => false,
    }
}

/// Polls every 0.5 ms until each pid has ended; returns, per pid, the
/// CLOCK_MONOTONIC time at which it was first seen gone. Panics after `timeout`.
pub fn watch_exits(pids: &[u32], timeout: Duration) -> Vec<u64> {
    let deadline = Instant::now() + timeout;
    let mut gone: Vec<Option<u64>> = vec![None; pids.len()];
    while gone.iter().any(Option::is_none) {
        assert!(
            Instant::now() < deadline,
            "processes {pids:?} still alive after {timeout:?} (gone: {gone:?})"
        );
        for (pid, at) in pids.iter().zip(gone.iter_mut()) {
            if at.is_none() && !alive(*pid) {
                *at = Some(monotonic_ns());
            }
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    gone.into_iter().map(Option::unwrap).collect()
}

/// The start times (CLOCK_MONOTONIC ns) the crash_controller fixture recorded.
pub fn crash_controller_starts(log_dir: &Path) -> Vec<u64> {
    std::fs::read_to_string(log_dir.join("crash_controller.starts"))
        .unwrap_or_default()
        .lines()
        .map(|l| l.trim().parse().expect("a start time in ns"))
        .collect()
}

/// Records every arm_state sample the launcher publishes, on a thread.
pub struct ArmWatch {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Vec<ArmState>>>,
}

impl ArmWatch {
    pub fn start(ns: &str) -> ArmWatch {
        let ns = ns.to_string();
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = std::thread::spawn({
            let stop = stop.clone();
            move || {
                let bus = horton_bus::Bus::join("arm-watch", &ns).expect("join the bus");
                let sub = bus
                    .subscriber::<ArmState>(1024)
                    .expect("arm_state subscriber");
                ready_tx.send(()).unwrap();
                let mut seen = Vec::new();
                while !stop.load(Ordering::Relaxed) {
                    sub.drain(|a| seen.push(a)).expect("receive arm_state");
                    std::thread::sleep(Duration::from_millis(2));
                }
                sub.drain(|a| seen.push(a)).expect("receive arm_state");
                seen
            }
        });
        ready_rx
            .recv_timeout(Duration::from_secs(10))
            .expect("the arm_state watcher did not start");
        ArmWatch {
            stop,
            thread: Some(thread),
        }
    }

    /// Every sample seen, in order.
    pub fn finish(mut self) -> Vec<ArmState> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread
            .take()
            .unwrap()
            .join()
            .expect("arm watch thread")
    }
}

/// The longest time between consecutive arm_state samples (by the launcher's
/// stamps) whose stamps fall within `[from_ns, to_ns]`, in ns.
pub fn longest_arm_gap_ns(samples: &[ArmState], from_ns: u64, to_ns: u64) -> u64 {
    let stamps: Vec<u64> = samples
        .iter()
        .map(|a| a.stamp_ns)
        .filter(|t| *t >= from_ns && *t <= to_ns)
        .collect();
    stamps
        .windows(2)
        .map(|w| w[1].saturating_sub(w[0]))
        .max()
        .unwrap_or(u64::MAX)
}
