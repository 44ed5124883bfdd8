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
        self.record(service, pid, started_inside, cpu_now, sleeps_now);
    }

    /// One sight of `pid`: its CPU seconds and its live threads' sleeps.
    fn record(
        &mut self,
        service: &str,
        pid: u32,
        started_inside: bool,
        cpu_now: f64,
        sleeps_now: BTreeMap<u32, u64>,
    ) {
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
    fn each_thread_counts_from_its_first_sight_and_an_ended_one_keeps_its_count() {
        let mut t = CpuTracker::default();
        let sight = |pairs: &[(u32, u64)]| pairs.iter().copied().collect::<BTreeMap<_, _>>();
        // Threads 1 and 2 alive at the start: they count from here.
        t.record("s", 10, false, 1.0, sight(&[(1, 100), (2, 50)]));
        // Thread 2 ends after 5 more sleeps; thread 3 is born and sleeps 4 times.
        t.record("s", 10, false, 1.5, sight(&[(1, 110), (2, 55), (3, 4)]));
        t.record("s", 10, false, 2.0, sight(&[(1, 120), (3, 9)]));
        // 20 + 5 + 9: thread 2's end takes nothing back.
        assert_eq!(t.sleeps()["s"], 34.0);
        assert!((t.used_s()["s"] - 1.0).abs() < 1e-12);
        // A pid born inside the span counts everything from 0.
        t.record("s", 11, true, 0.25, sight(&[(7, 6)]));
        assert_eq!(t.sleeps()["s"], 40.0);
        assert!((t.used_s()["s"] - 1.25).abs() < 1e-12);
    }

    #[test]
    fn every_thread_of_this_process_is_read_with_its_own_sleeps() {
        let (tid_tx, tid_rx) = std::sync::mpsc::channel();
        let (done_tx, done_rx) = std::sync::mpsc::channel::<()>();
        let helper = std::thread::spawn(move || {
            // Each sleep blocks this thread: a voluntary switch apiece.
            for _ in 0..7 {
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
            // SAFETY: gettid has no preconditions.
            tid_tx.send(unsafe { libc::gettid() } as u32).unwrap();
            let _ = done_rx.recv();
        });
        let helper_tid = tid_rx.recv().unwrap();
        let sleeps = thread_sleeps(std::process::id()).expect("our own /proc entry");
        drop(done_tx);
        helper.join().unwrap();
        let seen = sleeps.get(&helper_tid).copied();
        assert!(
            seen.is_some_and(|n| n >= 7),
            "thread {helper_tid} slept at least 7 times, read {seen:?} among {sleeps:?}"
        );
        // The main thread is listed too, not only the threads.
        assert!(sleeps.contains_key(&std::process::id()), "{sleeps:?}");
    }
}
