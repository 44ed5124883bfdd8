//! Which `safe_cmd` publisher the driver obeys: only the supervisor the
//! launcher started. The shell reads that supervisor's pid from the run
//! state (`horton_bus::run_state`) when [`SafeSource::pid_due`] says so, and
//! hands each sample's publisher (its id and the pid of the process whose
//! node created it, from the sample's header) to [`SafeSource::judge`].

/// Who published a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Publisher {
    /// The publisher port's id, unique on the machine.
    pub id: u128,
    /// The pid of the process that created it, if it could be read.
    pub pid: Option<u32>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    Obey,
    /// Not the launcher's supervisor; `first` on the first sample of this
    /// publisher (report it once).
    Refuse {
        first: bool,
    },
}

/// Re-read the supervisor's pid at least this often.
pub const PID_REFRESH_NS: u64 = 1_000_000_000;
/// A publisher not yet judged may be the supervisor just restarted: re-read
/// the pid for it, but not more often than this.
pub const PID_RETRY_NS: u64 = 5_000_000;
/// Publishers remembered (a few restarts' worth).
const REMEMBERED: usize = 32;

#[derive(Debug, Default)]
pub struct SafeSource {
    supervisor_pid: Option<u32>,
    pid_read_ns: Option<u64>,
    /// Publisher ids judged against the current pid, and the verdict.
    judged: Vec<(u128, bool)>,
    /// Publisher ids reported as refused (each once).
    reported: Vec<u128>,
    pub refused_total: u64,
}

impl SafeSource {
    /// Whether the shell should read the supervisor's pid before judging a
    /// sample of `publisher_id`.
    pub fn pid_due(&self, now_ns: u64, publisher_id: u128) -> bool {
        let Some(read) = self.pid_read_ns else {
            return true;
        };
        let since = now_ns.saturating_sub(read);
        since >= PID_REFRESH_NS
            || (since >= PID_RETRY_NS && !self.judged.iter().any(|(id, _)| *id == publisher_id))
    }

    /// The launcher's supervisor is `pid` (None: no launcher said so).
    pub fn set_supervisor_pid(&mut self, now_ns: u64, pid: Option<u32>) {
        if pid != self.supervisor_pid {
            self.judged.clear();
        }
        self.supervisor_pid = pid;
        self.pid_read_ns = Some(now_ns);
    }

    pub fn supervisor_pid(&self) -> Option<u32> {
        self.supervisor_pid
    }

    /// Obey `p` only if it was created by the launcher's supervisor.
    pub fn judge(&mut self, p: Publisher) -> Verdict {
        let obey = match self.judged.iter().find(|(id, _)| *id == p.id) {
            Some(&(_, obey)) => obey,
            None => {
                let obey = p.pid.is_some() && p.pid == self.supervisor_pid;
                if self.judged.len() == REMEMBERED {
                    self.judged.remove(0);
                }
                self.judged.push((p.id, obey));
                obey
            }
        };
        if obey {
            return Verdict::Obey;
        }
        self.refused_total += 1;
        let first = !self.reported.contains(&p.id);
        if first {
            if self.reported.len() == REMEMBERED {
                self.reported.remove(0);
            }
            self.reported.push(p.id);
        }
        Verdict::Refuse { first }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn p(id: u128, pid: u32) -> Publisher {
        Publisher { id, pid: Some(pid) }
    }

    #[test]
    fn obeys_only_the_launchers_supervisor_and_reports_each_other_once() {
        let mut s = SafeSource::default();
        assert!(s.pid_due(0, 1), "nothing read yet");
        s.set_supervisor_pid(0, Some(100));
        assert_eq!(s.judge(p(1, 100)), Verdict::Obey);
        assert_eq!(s.judge(p(2, 666)), Verdict::Refuse { first: true });
        assert_eq!(s.judge(p(2, 666)), Verdict::Refuse { first: false });
        assert_eq!(
            s.judge(Publisher { id: 3, pid: None }),
            Verdict::Refuse { first: true },
            "an unreadable origin is refused"
        );
        assert_eq!(s.refused_total, 3);
    }

    #[test]
    fn no_launcher_means_no_publisher_is_obeyed() {
        let mut s = SafeSource::default();
        s.set_supervisor_pid(0, None);
        assert_eq!(s.judge(p(1, 100)), Verdict::Refuse { first: true });
    }

    #[test]
    fn a_restarted_supervisor_is_obeyed_once_the_pid_is_read_again() {
        let mut s = SafeSource::default();
        s.set_supervisor_pid(0, Some(100));
        assert_eq!(s.judge(p(1, 100)), Verdict::Obey);
        // The old supervisor dies; a new publisher appears from pid 200.
        assert!(!s.pid_due(2 * MS, 5), "not before the retry interval");
        assert!(
            s.pid_due(6 * MS, 5),
            "an unjudged publisher asks for a re-read"
        );
        assert!(!s.pid_due(6 * MS, 1), "a judged one does not");
        s.set_supervisor_pid(6 * MS, Some(200));
        assert_eq!(s.judge(p(5, 200)), Verdict::Obey);
        assert_eq!(
            s.judge(p(1, 100)),
            Verdict::Refuse { first: true },
            "the old supervisor's publisher no longer"
        );
        assert!(s.pid_due(6 * MS + PID_REFRESH_NS, 5), "periodic re-read");
    }
}
