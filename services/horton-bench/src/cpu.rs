//! CPU time of processes from /proc/<pid>/stat (utime + stime), and their
//! sleeps (voluntary context switches of every thread, from
//! /proc/<pid>/task/*/status), summed over every pid a service had during
//! the measured span. A sleep is a wait the process was woken from: on this
//! stack, where every process blocks between events, its wake-ups.

use std::collections::BTreeMap;

/// Clock ticks per second (USER_HZ); `None` if the system will not say.
fn ticks_per_s() -> Option<f64> {
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    (hz > 0).then_some(hz as f64)
}

/// utime + stime of `pid` (every thread, the ended ones too) in seconds,
/// `None` if it is gone.
pub fn cpu_s(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let (_, rest) = stat.rsplit_once(')')?;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // Fields 14 and 15 (utime, stime); `rest` starts at field 3.
    let utime: u64 = fields.get(14 - 3)?.parse().ok()?;
    let stime: u64 = fields.get(15 - 3)?.parse().ok()?;
    Some((utime + stime) as f64 / ticks_per_s()?)
}

/// `voluntary_ctxt_switches` of one /proc status text.
fn voluntary_switches(status: &str) -> Option<u64> {
    status
        .lines()
        .find_map(|l| l.strip_prefix("voluntary_ctxt_switches:"))
        .and_then(|v| v.trim().parse().ok())
}

/// Voluntary context switches per live thread of `pid` (a process's own
/// status counts its main thread only); `None` if it is gone.
pub fn thread_sleeps(pid: u32) -> Option<BTreeMap<u32, u64>> {
    let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).ok()?;
    let mut sleeps = BTreeMap::new();
    for task in tasks.flatten() {
        let Some(tid) = task.file_name().to_str().and_then(|t| t.parse().ok()) else {
            continue;
        };
        // A thread that ended since the listing has nothing to add.
        if let Ok(status) = std::fs::read_to_string(task.path().join("status")) {
            sleeps.insert(tid, voluntary_switches(&status)?);
        }
    }
    Some(sleeps)
}

/// One pid's CPU and its threads' sleeps, each at first and at last sight.
#[derive(Default)]
struct PidUsage {
    cpu_s: (f64, f64),
    sleeps: BTreeMap<u32, (u64, u64)>,
}

/// Per service, per pid: what it used between first and last sight. Sleeps
/// count per thread, so a thread that ends loses only what it did after its
/// last sight, and one born during the span counts from 0.
#[derive(Default)]
pub struct CpuTracker {
    seen: BTreeMap<String, BTreeMap<u32, PidUsage>>,
}

impl CpuTracker {
    /// Samples `pid` as `service`. `started_inside`: the pid was born during
    /// the span, so everything it used counts (its first sight counts from 0).
    pub fn sample(&mut self, service: &str, pid: u32, started_inside: bool) {
        let (Some(cpu_now), Some(sleeps_now)) = (cpu_s(pid), thread_sleeps(pid)) else {
            return;
        };
        let pids = self.seen.entry(service.to_string()).or_default();
        let first_sight = !pids.contains_key(&pid);
        let usage = pids.entry(pid).or_default();
        usage.cpu_s = if first_sight {
            (if started_inside { 0.0 } else { cpu_now }, cpu_now)
        } else {
            (usage.cpu_s.0, cpu_now)
        };
        for (tid, now) in sleeps_now {
            usage
                .sleeps
                .entry(tid)
                .and_modify(|(_, last)| *last = now)
                // A thread first seen later than its pid was born inside the span.
                .or_insert((
                    if first_sight && !started_inside {
                        now
                    } else {
                        0
                    },
                    now,
                ));
        }
    }

    /// CPU seconds each service used over the span.
    pub fn used_s(&self) -> BTreeMap<String, f64> {
        self.sum(|u| u.cpu_s.1 - u.cpu_s.0)
    }

    /// Sleeps each service made over the span.
    pub fn sleeps(&self) -> BTreeMap<String, f64> {
        self.sum(|u| {
            u.sleeps
                .values()
                .map(|(a, b)| b.saturating_sub(*a) as f64)
                .sum()
        })
    }

    fn sum(&self, of: impl Fn(&PidUsage) -> f64) -> BTreeMap<String, f64> {
        self.seen
            .iter()
            .map(|(name, pids)| (name.clone(), pids.values().map(&of).sum()))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn voluntary_switches_are_read_from_their_own_line() {
        let status = "Name:\thorton-driver\nvoluntary_ctxt_switches:\t2187\nnonvoluntary_ctxt_switches:\t12\n";
        assert_eq!(voluntary_switches(status), Some(2187));
        assert_eq!(voluntary_switches("Name:\tx\n"), None);
    }

    #[test]
    fn this_process_is_seen_sleeping_in_each_of_its_threads() {
        let pid = std::process::id();
        let mut tracker = CpuTracker::default();
        tracker.sample("test", pid, false);
        // Each sleep blocks its thread: a voluntary switch apiece, in this
        // thread and in one that starts and ends between the sightings.
        let pause = || std::thread::sleep(std::time::Duration::from_millis(1));
        for _ in 0..5 {
            pause();
        }
        let (to_helper, helper_rx) = std::sync::mpsc::channel::<()>();
        let (ready_tx, ready) = std::sync::mpsc::channel::<()>();
        let helper = std::thread::spawn(move || {
            for _ in 0..7 {
                pause();
            }
            ready_tx.send(()).unwrap();
            // Stay alive until sampled, so its sleeps are seen.
            let _ = helper_rx.recv();
        });
        ready.recv().unwrap();
        tracker.sample("test", pid, false);
        drop(to_helper);
        helper.join().unwrap();
        // The helper has ended: its sleeps up to the last sight still count.
        tracker.sample("test", pid, false);
        let slept = tracker.sleeps()["test"];
        assert!(slept >= 12.0, "{slept} sleeps seen, at least 5 + 7 made");
    }
}
