//! CPU time of processes from /proc/<pid>/stat (utime + stime), summed over
//! every pid a service had during the measured span.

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

/// Per service, per pid: CPU seconds at first and at last sight.
#[derive(Default)]
pub struct CpuTracker {
    seen: BTreeMap<String, BTreeMap<u32, (f64, f64)>>,
}

impl CpuTracker {
    /// Samples `pid` as `service`. `started_inside`: the pid was born during
    /// the span, so everything it used counts (its first sight counts from 0).
    pub fn sample(&mut self, service: &str, pid: u32, started_inside: bool) {
        let Some(now) = cpu_s(pid) else { return };
        let pids = self.seen.entry(service.to_string()).or_default();
        pids.entry(pid)
            .and_modify(|(_, last)| *last = now)
            .or_insert((if started_inside { 0.0 } else { now }, now));
    }

    /// CPU seconds each service used over the span.
    pub fn used_s(&self) -> BTreeMap<String, f64> {
        self.seen
            .iter()
            .map(|(name, pids)| (name.clone(), pids.values().map(|(a, b)| b - a).sum()))
            .collect()
    }
}
