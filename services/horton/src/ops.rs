//! Operating a running stack from a second terminal: `horton ps`, `horton kill`.

use crate::up::child::signal_name;
use crate::up::control::{self, Request};
use crate::up::state_file;

/// The namespace a tool talks to: `--ns`, else `$HORTON_NS`, else the config's.
pub fn namespace(ns: Option<String>, config: Option<&std::path::Path>) -> Result<String, String> {
    if let Some(ns) = ns {
        return Ok(ns);
    }
    Ok(horton_config::load_for_service(config)
        .map_err(|e| e.to_string())?
        .namespace)
}

/// Sends one request to the running launcher and prints its answer.
pub fn request(ns: &str, request: Request) -> Result<(), String> {
    let reply = control::send(ns, &request)?;
    if reply.ok {
        println!("{}", reply.message);
        Ok(())
    } else {
        Err(reply.message)
    }
}

pub fn ps(ns: &str) -> Result<(), String> {
    let s = state_file::read(ns)?;
    println!(
        "namespace {} (launcher pid {}), logs in {}",
        s.namespace, s.launcher_pid, s.log_dir
    );
    println!(
        "{:<11} {:>7} {:<11} {:>8} {:>9}  last exit",
        "service", "pid", "state", "restarts", "uptime"
    );
    for r in &s.services {
        // A service the launcher counts as running may be stopped by a
        // signal (`horton kill --signal STOP`): the kernel knows, not it.
        let stopped = r.pid.is_some_and(|pid| {
            process_state(pid) == Some('T')
                && check_same_process(&r.name, pid, r.start_time, s.launcher_pid).is_ok()
        });
        println!(
            "{:<11} {:>7} {:<11} {:>8} {:>8.1}s  {}",
            r.name,
            r.pid.map(|p| p.to_string()).unwrap_or_else(|| "-".into()),
            if stopped {
                "sigstopped"
            } else {
                r.state.as_str()
            },
            r.restarts,
            r.uptime_s,
            r.last_exit.as_deref().unwrap_or("-")
        );
    }
    Ok(())
}

/// Parses a signal name (KILL, SIGKILL, STOP, CONT, TERM, INT, HUP, USR1, USR2) or number.
pub fn parse_signal(name: &str) -> Result<i32, String> {
    if let Ok(n) = name.parse::<i32>() {
        return Ok(n);
    }
    let upper = name.to_ascii_uppercase();
    let bare = upper.strip_prefix("SIG").unwrap_or(&upper);
    Ok(match bare {
        "KILL" => libc::SIGKILL,
        "TERM" => libc::SIGTERM,
        "INT" => libc::SIGINT,
        "STOP" => libc::SIGSTOP,
        "CONT" => libc::SIGCONT,
        "HUP" => libc::SIGHUP,
        "USR1" => libc::SIGUSR1,
        "USR2" => libc::SIGUSR2,
        "SEGV" => libc::SIGSEGV,
        "ABRT" => libc::SIGABRT,
        _ => {
            return Err(format!(
                "unknown signal {name} (try KILL, STOP, CONT, TERM, INT)"
            ));
        }
    })
}

pub fn kill(ns: &str, service: &str, signal: &str) -> Result<(), String> {
    let sig = parse_signal(signal)?;
    let s = state_file::read(ns)?;
    let row = s
        .services
        .iter()
        .find(|r| r.name == service)
        .ok_or_else(|| {
            format!(
                "no service {service} in namespace {ns} (have: {})",
                s.services
                    .iter()
                    .map(|r| r.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })?;
    let pid = row
        .pid
        .ok_or_else(|| format!("{service} is not running ({})", row.state))?;
    check_same_process(service, pid, row.start_time, s.launcher_pid)?;
    // SAFETY: kill(2); the pid was just checked to be the service's process.
    if unsafe { libc::kill(pid as libc::pid_t, sig) } != 0 {
        return Err(format!(
            "cannot send {} to {service} (pid {pid}): {}",
            signal_name(sig),
            std::io::Error::last_os_error()
        ));
    }
    println!("sent {} to {service} (pid {pid})", signal_name(sig));
    Ok(())
}

/// The pid in the state file may be stale (the service exited or restarted
/// since the last write: a change is written when the launcher next wakes,
/// at once for an exit, within its tick for anything else; a failed
/// write is tried again a second later) and the kernel may have given it
/// to another process: only signal it while it is the launcher's child that
/// started when the state file says.
fn check_same_process(
    service: &str,
    pid: u32,
    recorded_start: Option<u64>,
    launcher_pid: u32,
) -> Result<(), String> {
    let stale = || {
        format!(
            "{service}'s pid {pid} in the state file is no longer {service} (it exited or restarted since); nothing was sent: run `horton ps` and try again"
        )
    };
    let recorded = recorded_start.ok_or_else(|| {
        format!("the state file records no start time for {service} (pid {pid}); nothing was sent")
    })?;
    let now = state_file::process_start_time(pid).ok_or_else(stale)?;
    if now != recorded || parent_pid(pid) != Some(launcher_pid) {
        return Err(stale());
    }
    Ok(())
}

/// The process's state letter in /proc (R, S, D, T for stopped, Z...).
fn process_state(pid: u32) -> Option<char> {
    state_file::proc_stat_field(pid, 3)?.chars().next()
}

fn parent_pid(pid: u32) -> Option<u32> {
    state_file::proc_stat_field(pid, 4)?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A child process that only sleeps, for /proc to be read about.
    fn sleeping_child() -> std::process::Child {
        std::process::Command::new("sleep")
            .arg("30")
            .spawn()
            .unwrap()
    }

    #[test]
    fn a_process_stopped_by_a_signal_reads_as_state_t() {
        let mut child = sleeping_child();
        let pid = child.id();
        assert_ne!(
            process_state(pid),
            Some('T'),
            "a fresh sleep is not stopped"
        );
        // SAFETY: kill has no memory preconditions; pid is our own child.
        unsafe { libc::kill(pid as i32, libc::SIGSTOP) };
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
        while process_state(pid) != Some('T') {
            assert!(
                std::time::Instant::now() < deadline,
                "pid {pid} not stopped 5 s after SIGSTOP: {:?}",
                process_state(pid)
            );
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        child.kill().unwrap();
        child.wait().unwrap();
    }

    #[test]
    fn kill_refuses_a_pid_whose_start_time_differs_from_the_state_file() {
        let mut child = sleeping_child();
        let pid = child.id();
        let me = std::process::id();
        let start = state_file::process_start_time(pid).expect("the child's start time");
        assert_eq!(check_same_process("logger", pid, Some(start), me), Ok(()));
        let err = check_same_process("logger", pid, Some(start + 1), me).unwrap_err();
        assert!(err.contains("no longer logger"), "{err}");
        // Not the launcher's child.
        assert!(check_same_process("logger", pid, Some(start), me + 1).is_err());
        assert!(check_same_process("logger", pid, None, me).is_err());
        child.kill().unwrap();
        child.wait().unwrap();
        let err = check_same_process("logger", pid, Some(start), me).unwrap_err();
        assert!(err.contains("no longer logger"), "{err}");
    }
}
