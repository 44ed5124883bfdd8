//! CPU time of processes from /proc/<pid>/stat (utime + stime), and their
//! sleeps (voluntary context switches of every thread, from
//! /proc/<pid>/task/*/status), summed over every pid a service had during
//! the measured span. A sleep is a wait the process was woken from: on this
//! stack, where every process blocks between events, its wake-ups.

use std::collections::BTreeMap;

/// Clock ticks per second (USER_HZ).
fn ticks_per_s() -> f64 {
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if hz > 0 { hz as f64 } else { 100.0 }
}

/// utime + stime of `pid` in seconds, `None` if it is gone.
pub fn cpu_s(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let (_, rest) = stat.rsplit_once(')')?;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // Fields 14 and 15 (utime, stime); `rest` starts at field 3.
    let utime: u64 = fields.get(14 - 3)?.parse().ok()?;
    let stime: u64 = fields.get(15 - 3)?.parse().ok()?;
    Some((utime + stime) as f64 / ticks_per_s())
}

/// `voluntary_ctxt_switches` of one /proc status text.
fn voluntary_switches(status: &str) -> Option<u64> {
    status
        .lines()
        .find_map(|l| l.strip_prefix("voluntary_ctxt_switches:"))
        .and_then(|v| v.trim().parse().ok())
}

/// Voluntary context switches of every live thread of `pid` (a process's
/// own status counts its main thread only); `None` if it is gone.
pub fn sleeps(pid: u32) -> Option<u64> {
    let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).ok()?;
    let mut total = 0;
    for task in tasks.flatten() {
        // A thread that ended since the listing has nothing to add.
        if let Ok(status) = std::fs::read_to_string(task.path().join("status")) {
            total += voluntary_switches(&status)?;
        }
    }
    Some(total)
}

/// What a process had used at one sight.
#[derive(Debug, Clone, Copy, Default)]
struct Usage {
    cpu_s: f64,
    sleeps: u64,
}

fn usage(pid: u32) -> Option<Usage> {
    Some(Usage {
        cpu_s: cpu_s(pid)?,
        sleeps: sleeps(pid)?,
    })
}

/// Per service, per pid: usage at first and at last sight.
#[derive(Default)]
pub struct CpuTracker {
    seen: BTreeMap<String, BTreeMap<u32, (Usage, Usage)>>,
}

impl CpuTracker {
    /// Samples `pid` as `service`. `started_inside`: the pid was born during
    /// the span, so everything it used counts (its first sight counts from 0).
    pub fn sample(&mut self, service: &str, pid: u32, started_inside: bool) {
        let Some(now) = usage(pid) else { return };
        let pids = self.seen.entry(service.to_string()).or_default();
        pids.entry(pid)
            .and_modify(|(_, last)| *last = now)
            .or_insert((
                if started_inside {
                    Usage::default()
                } else {
                    now
                },
                now,
            ));
    }

    /// CPU seconds each service used over the span.
    pub fn used_s(&self) -> BTreeMap<String, f64> {
        self.sum(|(a, b)| b.cpu_s - a.cpu_s)
    }

    /// Sleeps each service made over the span.
    pub fn sleeps(&self) -> BTreeMap<String, f64> {
        self.sum(|(a, b)| b.sleeps.saturating_sub(a.sleeps) as f64)
    }

    fn sum(&self, of: impl Fn(&(Usage, Usage)) -> f64) -> BTreeMap<String, f64> {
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
    fn this_process_is_seen_sleeping() {
        let pid = std::process::id();
        let before = sleeps(pid).expect("our own /proc entry");
        // Each sleep blocks this thread: a voluntary switch apiece.
        for _ in 0..5 {
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        let after = sleeps(pid).unwrap();
        assert!(after >= before + 5, "{before} -> {after}");
    }
}
