//! One supervised child process: how to start it, its restart policy and
//! its history. Children run in their own process group (a Ctrl-C reaches
//! the launcher only) and get SIGTERM if the launcher dies.

use horton_config::{RestartPolicy, ServicePolicy};
use std::fs::{File, OpenOptions};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// The exit code with which a service says it refuses its config or robot.
pub const EXIT_REFUSED: i32 = 78;

/// What to run for a service.
#[derive(Debug, Clone)]
pub struct ServiceSpec {
    /// Short name: sim, driver, supervisor, logger, trajectory, controller.
    pub name: &'static str,
    pub program: PathBuf,
    pub args: Vec<String>,
    pub policy: ServicePolicy,
}

/// The environment every child gets.
#[derive(Debug, Clone)]
pub struct ChildEnv {
    pub namespace: String,
    pub config_path: PathBuf,
    pub log_dir: PathBuf,
    /// CLOCK_MONOTONIC ns at the launcher's start: the run's time origin.
    pub run_start_ns: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    Running,
    /// Exited; waiting for its backoff before a restart.
    Backoff,
    /// Exited and not to be restarted (policy, or asked to stop).
    Stopped,
    /// Restarted too often within the window.
    Failed,
}

impl State {
    pub fn as_str(self) -> &'static str {
        match self {
            State::Running => "running",
            State::Backoff => "restarting",
            State::Stopped => "stopped",
            State::Failed => "failed",
        }
    }
}

pub struct Supervised {
    pub spec: ServiceSpec,
    child: Option<Child>,
    pub state: State,
    pub started_at: Instant,
    pub restarts: u32,
    recent_restarts: Vec<Instant>,
    backoff: Duration,
    next_start: Option<Instant>,
    pub last_exit: Option<String>,
    /// The launcher asked it to stop (shutdown or swap): do not restart.
    stop_requested: bool,
}

/// How a child ended, in words.
pub fn describe_exit(status: ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(code), _) => format!("exit code {code}"),
        (None, Some(sig)) => format!("killed by {}", signal_name(sig)),
        _ => "ended".to_string(),
    }
}

pub fn signal_name(sig: i32) -> String {
    let name = match sig {
        libc::SIGKILL => "SIGKILL",
        libc::SIGTERM => "SIGTERM",
        libc::SIGINT => "SIGINT",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGABRT => "SIGABRT",
        libc::SIGSTOP => "SIGSTOP",
        libc::SIGCONT => "SIGCONT",
        libc::SIGHUP => "SIGHUP",
        libc::SIGUSR1 => "SIGUSR1",
        libc::SIGUSR2 => "SIGUSR2",
        _ => return format!("signal {sig}"),
    };
    name.to_string()
}

fn log_file(log_dir: &Path, name: &str) -> std::io::Result<File> {
    OpenOptions::new()
        .create(true)
        .append(true)
        .open(log_dir.join(format!("{name}.log")))
}

impl Supervised {
    pub fn new(spec: ServiceSpec) -> Self {
        let backoff = Duration::from_secs_f64(spec.policy.backoff_s);
        Self {
            spec,
            child: None,
            state: State::Stopped,
            started_at: Instant::now(),
            restarts: 0,
            recent_restarts: Vec::new(),
            backoff,
            next_start: None,
            last_exit: None,
            stop_requested: false,
        }
    }

    pub fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(|c| c.id())
    }

    /// Starts the process; its stdout and stderr go to `<log_dir>/<name>.log`.
    pub fn start(&mut self, env: &ChildEnv) -> Result<(), String> {
        let out = log_file(&env.log_dir, self.spec.name)
            .map_err(|e| format!("cannot open the log of {}: {e}", self.spec.name))?;
        let err = out.try_clone().map_err(|e| e.to_string())?;
        let launcher_pid = std::process::id() as libc::pid_t;
        let mut cmd = Command::new(&self.spec.program);
        cmd.args(&self.spec.args)
            .env(horton_config::NAMESPACE_ENV, &env.namespace)
            .env(horton_config::CONFIG_ENV, &env.config_path)
            .env("HORTON_LOG_DIR", &env.log_dir)
            .env(horton_bus::RUN_START_ENV, env.run_start_ns.to_string())
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .process_group(0);
        // SAFETY: only async-signal-safe calls between fork and exec.
        unsafe {
            cmd.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                // The launcher may have died before prctl took effect.
                if libc::getppid() != launcher_pid {
                    libc::_exit(1);
                }
                Ok(())
            });
        }
        let child = cmd.spawn().map_err(|e| {
            format!(
                "cannot start {} ({}): {e}",
                self.spec.name,
                self.spec.program.display()
            )
        })?;
        super::supervisor_pid::on_spawn(self.spec.name, &env.namespace, child.id());
        self.child = Some(child);
        self.state = State::Running;
        self.started_at = Instant::now();
        self.stop_requested = false;
        Ok(())
    }

    /// Reaps the child if it exited; decides whether and when to restart.
    /// Returns a line to report when something happened.
    pub fn poll(&mut self, now: Instant) -> Option<String> {
        let child = self.child.as_mut()?;
        let status = match child.try_wait() {
            Ok(Some(status)) => status,
            _ => return None,
        };
        self.child = None;
        let reason = describe_exit(status);
        self.last_exit = Some(reason.clone());
        let name = self.spec.name;
        if self.stop_requested {
            self.state = State::Stopped;
            return None;
        }
        // 78 (EX_CONFIG): the service refused its config or the robot; a
        // restart would refuse again.
        if status.code() == Some(EXIT_REFUSED) {
            self.state = State::Failed;
            return Some(format!(
                "{name} refused to run ({reason}); see {name}.log: not restarted"
            ));
        }
        let failed = !status.success();
        let restart = match self.spec.policy.restart {
            RestartPolicy::Always => true,
            RestartPolicy::OnFailure => failed,
            RestartPolicy::Never => false,
        };
        if !restart {
            self.state = State::Stopped;
            return Some(format!(
                "{name} ended ({reason}); policy {:?}: not restarted",
                self.spec.policy.restart
            ));
        }
        let window = Duration::from_secs_f64(self.spec.policy.window_s);
        self.recent_restarts
            .retain(|t| now.duration_since(*t) < window);
        if self.recent_restarts.len() as u32 >= self.spec.policy.max_restarts {
            self.state = State::Failed;
            return Some(format!(
                "{name} ended ({reason}) after {} restarts within {:.0} s: giving up",
                self.recent_restarts.len(),
                window.as_secs_f64()
            ));
        }
        // A service that ran a while before dying starts again at the first backoff.
        if now.duration_since(self.started_at) > Duration::from_secs(10) {
            self.backoff = Duration::from_secs_f64(self.spec.policy.backoff_s);
        }
        self.next_start = Some(now + self.backoff);
        self.state = State::Backoff;
        let line = format!(
            "{name} ended ({reason}); restarting in {} ms",
            self.backoff.as_millis()
        );
        self.backoff =
            (self.backoff * 2).min(Duration::from_secs_f64(self.spec.policy.backoff_max_s));
        Some(line)
    }

    /// Restarts the service when its backoff has passed.
    pub fn restart_if_due(
        &mut self,
        now: Instant,
        env: &ChildEnv,
    ) -> Option<Result<String, String>> {
        if self.state != State::Backoff || self.next_start.is_some_and(|t| now < t) {
            return None;
        }
        self.next_start = None;
        self.recent_restarts.push(now);
        self.restarts += 1;
        Some(self.start(env).map(|()| {
            format!(
                "{} restarted (pid {})",
                self.spec.name,
                self.pid().unwrap_or(0)
            )
        }))
    }

    /// Asks the process to stop and waits up to `grace` before SIGKILL.
    /// A stopped (SIGSTOP) process is continued so it can see the SIGTERM.
    pub fn stop(&mut self, grace: Duration) {
        self.stop_requested = true;
        self.next_start = None;
        if self.state == State::Backoff {
            self.state = State::Stopped;
        }
        let Some(mut child) = self.child.take() else {
            return;
        };
        let pid = child.id() as libc::pid_t;
        unsafe {
            libc::kill(pid, libc::SIGTERM);
            libc::kill(pid, libc::SIGCONT);
        }
        let deadline = Instant::now() + grace;
        let status = loop {
            match child.try_wait() {
                Ok(Some(status)) => break Some(status),
                Ok(None) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(5))
                }
                _ => {
                    let _ = child.kill();
                    break child.wait().ok();
                }
            }
        };
        self.last_exit = status.map(describe_exit);
        self.state = State::Stopped;
    }

    pub fn uptime(&self, now: Instant) -> Duration {
        if self.state == State::Running {
            now.duration_since(self.started_at)
        } else {
            Duration::ZERO
        }
    }
}
