//! The real processes behind the launcher's state machine (`machine.rs`):
//! starting, signalling and reaping children. Children run in their own
//! process group (a Ctrl-C reaches the launcher only) and get SIGTERM if the
//! launcher dies.

use super::machine::{Exit, ServiceSpec, Spawner};
use std::fs::{File, OpenOptions};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};

/// The environment every child gets.
#[derive(Debug, Clone)]
pub struct ChildEnv {
    pub namespace: String,
    pub config_path: PathBuf,
    pub log_dir: PathBuf,
    /// CLOCK_MONOTONIC ns at the launcher's start: the run's time origin
    /// (in lockstep, simulated time 0 on the lockstep clock).
    pub run_start_ns: u64,
    /// Lockstep: the clock file every child reads its time from.
    pub lockstep_clock: Option<PathBuf>,
    /// This user's iceoryx2 config, for children that do not build it
    /// themselves (the Python controller): `horton_bus::ICEORYX_CONFIG_ENV`.
    pub iceoryx_config: PathBuf,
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

/// The children of one `horton up`, by service index.
pub struct Children {
    env: ChildEnv,
    children: Vec<Option<Child>>,
}

impl Children {
    pub fn new(env: ChildEnv, count: usize) -> Self {
        Self {
            env,
            children: (0..count).map(|_| None).collect(),
        }
    }

    /// The children that have exited since the last call, without blocking.
    pub fn reap(&mut self) -> Vec<(usize, Exit)> {
        let mut ended = Vec::new();
        for (i, slot) in self.children.iter_mut().enumerate() {
            if let Some(child) = slot
                && let Ok(Some(status)) = child.try_wait()
            {
                *slot = None;
                ended.push((i, exit_of(status)));
            }
        }
        ended
    }

    fn signal(&self, index: usize, sig: libc::c_int) {
        if let Some(child) = &self.children[index] {
            // SAFETY: kill(2) on the pid of a child we have not reaped yet.
            unsafe { libc::kill(child.id() as libc::pid_t, sig) };
        }
    }
}

fn exit_of(status: ExitStatus) -> Exit {
    match (status.code(), status.signal()) {
        (Some(code), _) => Exit::Code(code),
        (None, Some(sig)) => Exit::Signal(sig),
        _ => Exit::Code(-1),
    }
}

impl Spawner for Children {
    /// Starts the process; its stdout and stderr go to `<log_dir>/<name>.log`.
    fn spawn(&mut self, index: usize, spec: &ServiceSpec) -> Result<u32, String> {
        let env = &self.env;
        let out = log_file(&env.log_dir, spec.name)
            .map_err(|e| format!("cannot open the log of {}: {e}", spec.name))?;
        let err = out.try_clone().map_err(|e| e.to_string())?;
        let launcher_pid = std::process::id() as libc::pid_t;
        let mut cmd = Command::new(&spec.program);
        match &env.lockstep_clock {
            Some(path) => cmd.env(horton_bus::lockstep::CLOCK_ENV, path),
            None => cmd.env_remove(horton_bus::lockstep::CLOCK_ENV),
        };
        cmd.args(&spec.args)
            .env(horton_config::NAMESPACE_ENV, &env.namespace)
            .env(horton_config::CONFIG_ENV, &env.config_path)
            .env("HORTON_LOG_DIR", &env.log_dir)
            .env(horton_bus::RUN_START_ENV, env.run_start_ns.to_string())
            .env(horton_bus::ICEORYX_CONFIG_ENV, &env.iceoryx_config)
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
                spec.name,
                spec.program.display()
            )
        })?;
        let pid = child.id();
        super::supervisor_pid::on_spawn(spec.name, &env.namespace, pid);
        self.children[index] = Some(child);
        Ok(pid)
    }

    fn terminate(&mut self, index: usize) {
        self.signal(index, libc::SIGTERM);
        self.signal(index, libc::SIGCONT);
    }

    fn kill(&mut self, index: usize) {
        self.signal(index, libc::SIGKILL);
    }
}

impl Drop for Children {
    /// A launcher leaving early (a panic) leaves no child behind.
    fn drop(&mut self) {
        for child in self.children.iter_mut().flatten() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}
