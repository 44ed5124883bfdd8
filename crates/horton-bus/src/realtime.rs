//! Real-time scheduling for the control loop's services (driver, supervisor,
//! controller): `[services.<name>] rt_priority` (SCHED_FIFO) and
//! `lock_memory` (mlockall), applied once at start.
//!
//! Where the user may not (no root, CAP_SYS_NICE or rtprio limit for the
//! priority; no CAP_IPC_LOCK or memlock limit for the lock) the service
//! prints ONE warning line naming what failed and why, and runs with normal
//! scheduling: a loop that is late is still gated by the supervisor, so
//! refusing to run would be worse than running unprivileged.

use std::io;

/// What [`apply`] achieved.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Realtime {
    /// The SCHED_FIFO priority now in force, if one was asked for and granted.
    pub fifo_priority: Option<u8>,
    /// mlockall(MCL_CURRENT | MCL_FUTURE) succeeded.
    pub memory_locked: bool,
    /// The one warning line printed, if anything asked for failed.
    pub warning: Option<String>,
}

/// Puts the calling thread (and every thread it starts later) under
/// SCHED_FIFO at `rt_priority`, and locks the process's memory when
/// `lock_memory`. Call it once, early in `main`, before starting threads.
/// Prints one warning line to stderr, prefixed with `process`, if any of it
/// failed; never fails itself.
pub fn apply(process: &str, rt_priority: Option<u8>, lock_memory: bool) -> Realtime {
    let mut failed = Vec::new();
    let mut outcome = Realtime::default();
    if let Some(priority) = rt_priority {
        match set_fifo(priority) {
            Ok(()) => outcome.fifo_priority = Some(priority),
            Err(e) => failed.push(format!(
                "SCHED_FIFO priority {priority} ({})",
                explain(
                    &e,
                    "needs root, CAP_SYS_NICE or an rtprio limit (ulimit -r)"
                )
            )),
        }
    }
    if lock_memory {
        match lock_all() {
            Ok(()) => outcome.memory_locked = true,
            Err(e) => failed.push(format!(
                "mlockall ({})",
                explain(
                    &e,
                    "needs root, CAP_IPC_LOCK or a large enough memlock limit (ulimit -l)"
                )
            )),
        }
    }
    if !failed.is_empty() {
        let line = format!(
            "{process}: warning: refused {}; running with normal scheduling",
            failed.join(" and ")
        );
        eprintln!("{line}");
        outcome.warning = Some(line);
    }
    outcome
}

/// The OS error and, for a permission error, what would grant it.
fn explain(e: &io::Error, permission_hint: &str) -> String {
    match e.raw_os_error() {
        Some(libc::EPERM) | Some(libc::ENOMEM) | Some(libc::EAGAIN) => {
            format!("{e}: {permission_hint}")
        }
        _ => e.to_string(),
    }
}

fn set_fifo(priority: u8) -> io::Result<()> {
    let param = libc::sched_param {
        sched_priority: i32::from(priority),
    };
    // SAFETY: pid 0 is the calling thread; `param` is a valid sched_param.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

fn lock_all() -> io::Result<()> {
    // SAFETY: mlockall takes flags only.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// The scheduling policy of a process, from `/proc/<pid>/stat` (field 41):
/// 0 SCHED_OTHER, 1 SCHED_FIFO, 2 SCHED_RR, ... `None` if it is gone.
pub fn policy_of(pid: u32) -> Option<u32> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name "(...)": state is field 3, policy 41.
    let (_, rest) = stat.rsplit_once(')')?;
    rest.split_whitespace().nth(41 - 3)?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nothing_asked_changes_nothing_and_warns_nothing() {
        let before = policy_of(std::process::id());
        let outcome = apply("test", None, false);
        assert_eq!(outcome, Realtime::default());
        assert_eq!(policy_of(std::process::id()), before);
    }

    #[test]
    fn an_invalid_priority_is_one_warning_and_normal_scheduling() {
        // 0 is not a SCHED_FIFO priority for anyone, root included: EINVAL.
        let outcome = std::thread::spawn(|| apply("test", Some(0), false))
            .join()
            .unwrap();
        assert_eq!(outcome.fifo_priority, None);
        let warning = outcome.warning.expect("a warning");
        assert!(
            warning.starts_with("test: warning: refused SCHED_FIFO priority 0 (")
                && warning.ends_with("running with normal scheduling")
                && !warning.contains('\n'),
            "{warning}"
        );
    }

    #[test]
    fn policy_of_reads_this_process() {
        assert_eq!(policy_of(std::process::id()), Some(0));
        assert_eq!(policy_of(u32::MAX), None);
    }
}
