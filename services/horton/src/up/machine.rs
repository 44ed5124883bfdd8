//! The launcher's rules as a pure state machine: restart policies, the
//! doubling backoff, the restart cap per window, refusals (exit 78 and 2),
//! the fatal services, the arm state, a live controller swap and the safe
//! stop order. No processes and no clock here: time comes in as `now` (time
//! since the launcher started) and processes are started and signalled
//! through a [`Spawner`]; the shell in `up/mod.rs` reaps children and feeds
//! their exits in. README.md, "Faults", states the rules; each has a unit
//! test below named after it.

use horton_config::{RestartPolicy, ServicePolicy};
use std::path::PathBuf;
use std::time::Duration;

use super::control::{Reply, Request};

/// The order in which services stop: the controller first (and the Zenoh
/// bridge, which carries remote pose commands), then the driver (which sends
/// zeros on its way out), then the rest, the robot last. `zenoh` and
/// `foxglove` run only when enabled in `[services.*]`.
pub const STOP_ORDER: [&str; 8] = [
    "controller",
    "zenoh",
    "driver",
    "trajectory",
    "supervisor",
    "foxglove",
    "logger",
    "sim",
];

/// Without these the robot is not under control: when one has failed (its
/// restart cap, a refusal, or it cannot be started) everything stops.
pub const FATAL_SERVICES: [&str; 3] = ["driver", "supervisor", "sim"];

/// How long a service asked to stop (SIGTERM) may take before SIGKILL.
pub const STOP_GRACE: Duration = Duration::from_secs(3);

/// A service that ran at least this long before it died starts again at the
/// first backoff (it was not crash-looping).
pub const BACKOFF_RESET_AFTER: Duration = Duration::from_secs(10);
/// How long a swapped-in controller must stay up before its swap is
/// reported done: one that exits at once (a missing module, a refused
/// config) fails the swap with its exit, not hidden in controller.log.
pub const SWAP_SETTLE: Duration = Duration::from_secs(1);

/// The launcher's tick while the stack changes ([`Stack::tick_interval`]).
pub const TICK_BUSY: Duration = Duration::from_millis(20);
/// The launcher's tick while nothing changes: exits and control requests
/// wake it at once, timers at their time, so this paces only `arm_state`.
pub const TICK_IDLE: Duration = Duration::from_millis(100);
/// How long after a service starts the launcher keeps ticking busy.
pub const BUSY_AFTER_START: Duration = Duration::from_secs(1);

/// What to run for a service.
#[derive(Debug, Clone, PartialEq)]
pub struct ServiceSpec {
    /// Short name: sim, driver, supervisor, logger, trajectory, controller.
    pub name: &'static str,
    pub program: PathBuf,
    pub args: Vec<String>,
    pub policy: ServicePolicy,
}

/// How a process ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    Code(i32),
    Signal(i32),
}

impl Exit {
    pub fn success(self) -> bool {
        self == Exit::Code(i32::from(horton_exit::OK))
    }

    /// The process refused to run and would refuse again: its config or
    /// robot was refused (78), or its config does not parse (2).
    pub fn refused(self) -> bool {
        matches!(self, Exit::Code(c) if !horton_exit::restartable(c))
    }

    pub fn describe(self) -> String {
        match self {
            Exit::Code(code) => format!("exit code {code}"),
            Exit::Signal(sig) => format!("killed by {}", super::child::signal_name(sig)),
        }
    }
}

/// Starts and signals processes; the machine's only way to act.
pub trait Spawner {
    /// Starts service `index` as `spec` says; its pid, or why it could not start.
    fn spawn(&mut self, index: usize, spec: &ServiceSpec) -> Result<u32, String>;
    /// Asks it to stop: SIGTERM (and SIGCONT, so a stopped process sees it).
    fn terminate(&mut self, index: usize);
    /// SIGKILL.
    fn kill(&mut self, index: usize);
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    Running,
    /// Exited; waiting for its backoff before a restart.
    Backoff,
    /// Asked to stop; waiting for it to exit (SIGKILL at the deadline).
    Stopping,
    /// Exited and not to be restarted (policy, or asked to stop).
    Stopped,
    /// Restarted too often within the window, or could not be started.
    Failed,
    /// Refused its config or robot (exit 78 or 2): a restart would refuse again.
    Refused,
}

impl State {
    pub fn as_str(self) -> &'static str {
        match self {
            State::Running => "running",
            State::Backoff => "restarting",
            State::Stopping => "stopping",
            State::Stopped => "stopped",
            State::Failed => "failed",
            State::Refused => "refused",
        }
    }

    fn has_process(self) -> bool {
        matches!(self, State::Running | State::Stopping)
    }
}

/// One service and its history.
#[derive(Debug, Clone)]
pub struct Service {
    pub spec: ServiceSpec,
    pub state: State,
    pub pid: Option<u32>,
    pub started_at: Duration,
    /// Restarts since the launcher started (a swap does not count).
    pub restarts: u32,
    /// When each restart within the current window happened.
    recent_restarts: Vec<Duration>,
    /// The delay before the next restart.
    pub backoff: Duration,
    /// When the service in backoff is due to start again.
    pub next_start: Option<Duration>,
    /// When a service in `Stopping` gets SIGKILL; `None` once it has.
    kill_at: Option<Duration>,
    pub last_exit: Option<String>,
}

impl Service {
    fn new(spec: ServiceSpec) -> Self {
        let backoff = Duration::from_secs_f64(spec.policy.backoff_s);
        Self {
            spec,
            state: State::Stopped,
            pid: None,
            started_at: Duration::ZERO,
            restarts: 0,
            recent_restarts: Vec::new(),
            backoff,
            next_start: None,
            kill_at: None,
            last_exit: None,
        }
    }

    pub fn uptime(&self, now: Duration) -> Duration {
        if self.state == State::Running {
            now.saturating_sub(self.started_at)
        } else {
            Duration::ZERO
        }
    }

    fn first_backoff(&self) -> Duration {
        Duration::from_secs_f64(self.spec.policy.backoff_s)
    }

    fn is_fatal(&self) -> bool {
        FATAL_SERVICES.contains(&self.spec.name)
    }
}

/// A line for the launcher to print.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Note {
    pub text: String,
    /// Goes to stderr.
    pub error: bool,
}

/// The swap under way: the old controller is stopping, then this starts.
#[derive(Debug, Clone)]
struct Swap {
    index: usize,
    program: PathBuf,
    args: Vec<String>,
}

/// A swapped-in controller that has started and must stay up until `until`.
#[derive(Debug, Clone)]
struct SwapSettling {
    index: usize,
    pid: u32,
    /// "controller swapped to `CMD` (pid P)": the reply once it has settled.
    line: String,
    until: Duration,
}

/// The safe stop under way: one service at a time in [`STOP_ORDER`].
#[derive(Debug, Clone, Copy)]
struct Shutdown {
    /// Position in STOP_ORDER of the service being stopped.
    next: usize,
}

/// What the launcher answers a control request.
#[derive(Debug, Clone, PartialEq)]
pub enum Answer {
    Now(Reply),
    /// A swap has begun; its reply comes from [`Stack::take_swap_reply`].
    Later,
}

/// The whole stack: every service, the arm state, a swap and a stop under way.
#[derive(Debug)]
pub struct Stack {
    pub services: Vec<Service>,
    pub armed: bool,
    pub estop: bool,
    swap: Option<Swap>,
    swap_settling: Option<SwapSettling>,
    swap_reply: Option<Reply>,
    shutdown: Option<Shutdown>,
    exit_code: u8,
    notes: Vec<Note>,
}

impl Stack {
    pub fn new(specs: Vec<ServiceSpec>, start_armed: bool) -> Self {
        Self {
            services: specs.into_iter().map(Service::new).collect(),
            armed: start_armed,
            estop: false,
            swap: None,
            swap_settling: None,
            swap_reply: None,
            shutdown: None,
            exit_code: horton_exit::OK,
            notes: Vec::new(),
        }
    }

    fn note(&mut self, text: impl Into<String>) {
        self.notes.push(Note {
            text: text.into(),
            error: false,
        });
    }

    fn error(&mut self, text: impl Into<String>) {
        self.notes.push(Note {
            text: text.into(),
            error: true,
        });
    }

    /// The lines to print since the last call.
    pub fn take_notes(&mut self) -> Vec<Note> {
        std::mem::take(&mut self.notes)
    }

    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.services.iter().position(|s| s.spec.name == name)
    }

    /// Starts every service in order. On the first that cannot start the
    /// stack stops safely (exit 3).
    pub fn start_all(&mut self, now: Duration, spawner: &mut impl Spawner) {
        for i in 0..self.services.len() {
            if let Err(e) = self.spawn(i, now, spawner) {
                self.error(e);
                self.stop_all(now, horton_exit::SERVICE_FAILED, spawner);
                return;
            }
        }
        let started = self
            .services
            .iter()
            .map(|s| format!("{} ({})", s.spec.name, s.pid.unwrap_or(0)))
            .collect::<Vec<_>>()
            .join(", ");
        self.note(format!("started {started}"));
    }

    fn spawn(&mut self, i: usize, now: Duration, spawner: &mut impl Spawner) -> Result<(), String> {
        let s = &mut self.services[i];
        match spawner.spawn(i, &s.spec) {
            Ok(pid) => {
                s.pid = Some(pid);
                s.state = State::Running;
                s.started_at = now;
                Ok(())
            }
            Err(e) => {
                s.pid = None;
                s.state = State::Failed;
                s.last_exit = Some("could not start".into());
                Err(e)
            }
        }
    }

    /// A child of service `index` ended: decide whether and when it restarts.
    pub fn on_exit(&mut self, index: usize, exit: Exit, now: Duration, spawner: &mut impl Spawner) {
        // A swapped-in controller that has not settled fails its swap; the
        // reply says what the launcher does next.
        let settling = self.swap_settling.take_if(|w| w.index == index);
        self.decide_after_exit(index, exit, now, spawner);
        if let Some(w) = settling {
            let next = match self.services[index].state {
                State::Backoff => "it is restarted per its restart policy",
                _ => "it is not restarted",
            };
            self.swap_reply = Some(Reply::err(format!(
                "the new controller (pid {}) exited within {} s of its start ({}); {next}; see \
                 controller.log; the supervisor keeps the robot at zero while no controller answers",
                w.pid,
                SWAP_SETTLE.as_secs_f64(),
                exit.describe()
            )));
        }
    }

    fn decide_after_exit(
        &mut self,
        index: usize,
        exit: Exit,
        now: Duration,
        spawner: &mut impl Spawner,
    ) {
        let s = &mut self.services[index];
        let name = s.spec.name;
        let reason = exit.describe();
        s.pid = None;
        s.kill_at = None;
        s.last_exit = Some(reason.clone());
        if s.state == State::Stopping {
            s.state = State::Stopped;
            if self.swap.as_ref().is_some_and(|w| w.index == index) {
                self.finish_swap(now, spawner);
            }
            return;
        }
        if exit.refused() {
            s.state = State::Refused;
            self.note(format!(
                "{name} refused to run ({reason}); see {name}.log: not restarted"
            ));
            self.on_failed(index, now, spawner);
            return;
        }
        let restart = match s.spec.policy.restart {
            RestartPolicy::Always => true,
            RestartPolicy::OnFailure => !exit.success(),
            RestartPolicy::Never => false,
        };
        if !restart || self.shutdown.is_some() {
            s.state = State::Stopped;
            let policy = s.spec.policy.restart.as_str();
            self.note(format!(
                "{name} ended ({reason}); policy {policy}: not restarted"
            ));
            return;
        }
        let window = Duration::from_secs_f64(s.spec.policy.window_s);
        s.recent_restarts
            .retain(|t| now.saturating_sub(*t) < window);
        if s.recent_restarts.len() as u32 >= s.spec.policy.max_restarts {
            s.state = State::Failed;
            let n = s.recent_restarts.len();
            self.note(format!(
                "{name} ended ({reason}) after {n} restarts within {:.0} s: giving up",
                window.as_secs_f64()
            ));
            self.on_failed(index, now, spawner);
            return;
        }
        if now.saturating_sub(s.started_at) >= BACKOFF_RESET_AFTER {
            s.backoff = s.first_backoff();
        }
        s.next_start = Some(now + s.backoff);
        s.state = State::Backoff;
        let line = format!(
            "{name} ended ({reason}); restarting in {} ms",
            s.backoff.as_millis()
        );
        let max = Duration::from_secs_f64(s.spec.policy.backoff_max_s);
        s.backoff = (s.backoff * 2).min(max);
        self.note(line);
    }

    /// A service has failed or refused: for a fatal one, everything stops.
    fn on_failed(&mut self, index: usize, now: Duration, spawner: &mut impl Spawner) {
        let s = &self.services[index];
        if s.is_fatal() && self.shutdown.is_none() {
            let name = s.spec.name;
            self.error(format!("{name} has failed; stopping everything safely"));
            self.stop_all(now, horton_exit::SERVICE_FAILED, spawner);
        }
    }

    /// Restarts whose backoff has passed, SIGKILLs whose grace has passed,
    /// and the next step of a stop under way.
    pub fn tick(&mut self, now: Duration, spawner: &mut impl Spawner) {
        if let Some(w) = self.swap_settling.take_if(|w| now >= w.until) {
            self.swap_reply = Some(Reply::ok(w.line));
        }
        for i in 0..self.services.len() {
            let s = &mut self.services[i];
            if s.state == State::Stopping
                && let Some(at) = s.kill_at
                && now >= at
            {
                s.kill_at = None;
                spawner.kill(i);
                let name = s.spec.name;
                self.note(format!(
                    "{name} did not stop within {} s: SIGKILL",
                    STOP_GRACE.as_secs()
                ));
            }
            let s = &mut self.services[i];
            if s.state == State::Backoff
                && self.shutdown.is_none()
                && s.next_start.is_some_and(|t| now >= t)
            {
                s.next_start = None;
                s.recent_restarts.push(now);
                s.restarts += 1;
                match self.spawn(i, now, spawner) {
                    Ok(()) => {
                        let s = &self.services[i];
                        let line =
                            format!("{} restarted (pid {})", s.spec.name, s.pid.unwrap_or(0));
                        self.note(line);
                    }
                    Err(e) => {
                        self.error(e);
                        self.on_failed(i, now, spawner);
                    }
                }
            }
        }
        self.advance_shutdown(now, spawner);
    }

    fn begin_stop(&mut self, index: usize, now: Duration, spawner: &mut impl Spawner) {
        let s = &mut self.services[index];
        match s.state {
            State::Running => {
                spawner.terminate(index);
                s.state = State::Stopping;
                s.kill_at = Some(now + STOP_GRACE);
            }
            State::Backoff => {
                s.state = State::Stopped;
                s.next_start = None;
            }
            _ => {}
        }
    }

    /// Stops everything safely, one service at a time in [`STOP_ORDER`];
    /// the run ends with `exit_code` (a failure already recorded wins).
    pub fn stop_all(&mut self, now: Duration, exit_code: u8, spawner: &mut impl Spawner) {
        if self.exit_code == horton_exit::OK {
            self.exit_code = exit_code;
        }
        if self.shutdown.is_some() {
            return;
        }
        self.shutdown = Some(Shutdown { next: 0 });
        if self.swap.take().is_some() {
            self.swap_reply = Some(Reply::err("the stack is stopping: the swap was abandoned"));
        }
        if let Some(w) = self.swap_settling.take() {
            self.swap_reply = Some(Reply::ok(format!("{}; the stack is stopping", w.line)));
        }
        self.advance_shutdown(now, spawner);
    }

    fn advance_shutdown(&mut self, now: Duration, spawner: &mut impl Spawner) {
        let Some(mut sd) = self.shutdown else { return };
        while sd.next < STOP_ORDER.len() {
            let name = STOP_ORDER[sd.next];
            let Some(i) = self.index_of(name) else {
                sd.next += 1;
                continue;
            };
            self.begin_stop(i, now, spawner);
            if self.services[i].state.has_process() {
                break; // wait for it to exit before the next one
            }
            sd.next += 1;
        }
        self.shutdown = Some(sd);
    }

    /// `Some(exit code)` once a stop has finished: nothing runs any more.
    pub fn finished(&self) -> Option<u8> {
        let sd = self.shutdown?;
        if sd.next < STOP_ORDER.len() || self.services.iter().any(|s| s.state.has_process()) {
            return None;
        }
        let failed = self
            .services
            .iter()
            .any(|s| matches!(s.state, State::Failed | State::Refused));
        Some(if failed {
            horton_exit::SERVICE_FAILED
        } else {
            self.exit_code
        })
    }

    pub fn stopping(&self) -> bool {
        self.shutdown.is_some()
    }

    /// One request from `horton arm|disarm|estop|swap`. Arm state changes
    /// take effect at once, whatever else is under way.
    pub fn request(
        &mut self,
        request: Request,
        now: Duration,
        spawner: &mut impl Spawner,
    ) -> Answer {
        match request {
            Request::Arm => {
                self.armed = true;
                self.estop = false;
                self.note("armed");
                Answer::Now(Reply::ok("armed"))
            }
            Request::Disarm => {
                self.armed = false;
                self.note("disarmed");
                Answer::Now(Reply::ok(
                    "disarmed: the supervisor sends zeros until `horton arm`",
                ))
            }
            Request::Estop => {
                self.armed = false;
                self.estop = true;
                self.note("E-STOP");
                Answer::Now(Reply::ok(
                    "e-stop: every wire at zero, latched until `horton arm`",
                ))
            }
            Request::Swap { service, argv } => self.begin_swap(&service, argv, now, spawner),
        }
    }

    fn begin_swap(
        &mut self,
        service: &str,
        argv: Vec<String>,
        now: Duration,
        spawner: &mut impl Spawner,
    ) -> Answer {
        let refuse = |m: String| Answer::Now(Reply::err(m));
        if service != "controller" {
            return refuse(format!("only the controller can be swapped, not {service}"));
        }
        let Some(program) = argv.first() else {
            return refuse("swap needs a command: horton swap controller -- CMD [ARGS...]".into());
        };
        let Some(index) = self.index_of("controller") else {
            return refuse("this stack has no controller".into());
        };
        if self.shutdown.is_some() {
            return refuse("the stack is stopping".into());
        }
        if self.swap_under_way() {
            return refuse("a swap is already under way".into());
        }
        self.swap = Some(Swap {
            index,
            program: PathBuf::from(program),
            args: argv[1..].to_vec(),
        });
        // The supervisor zeroes the robot while no controller answers.
        self.begin_stop(index, now, spawner);
        if !self.services[index].state.has_process() {
            self.finish_swap(now, spawner);
            return match self.swap_reply.take() {
                Some(reply) => Answer::Now(reply),
                None => Answer::Later,
            };
        }
        Answer::Later
    }

    /// The old controller is gone: start the new one.
    fn finish_swap(&mut self, now: Duration, spawner: &mut impl Spawner) {
        let Some(swap) = self.swap.take() else { return };
        let s = &mut self.services[swap.index];
        s.spec.program = swap.program;
        s.spec.args = swap.args;
        // A new program gets a fresh cap and backoff.
        s.recent_restarts.clear();
        s.backoff = s.first_backoff();
        let command = std::iter::once(s.spec.program.display().to_string())
            .chain(s.spec.args.iter().cloned())
            .collect::<Vec<_>>()
            .join(" ");
        match self.spawn(swap.index, now, spawner) {
            Ok(()) => {
                let pid = self.services[swap.index].pid.unwrap_or(0);
                let line = format!("controller swapped to `{command}` (pid {pid})");
                self.note(line.clone());
                // Replied once it has stayed up (tick) or failed (on_exit).
                self.swap_settling = Some(SwapSettling {
                    index: swap.index,
                    pid,
                    line,
                    until: now + SWAP_SETTLE,
                });
            }
            Err(e) => {
                self.swap_reply = Some(Reply::err(format!(
                    "{e}; no controller is running (the supervisor keeps the robot at zero)"
                )));
            }
        }
    }

    /// The reply to a swap that has finished (or was abandoned), once.
    pub fn take_swap_reply(&mut self) -> Option<Reply> {
        self.swap_reply.take()
    }

    /// From the request until the new controller has settled or failed.
    pub fn swap_under_way(&self) -> bool {
        self.swap.is_some() || self.swap_settling.is_some()
    }

    /// The earliest time at which [`tick`](Self::tick) has something to do
    /// on its own (a restart whose backoff ends, a SIGKILL whose grace ends,
    /// a swap that settles); `None` when only an event (an exit, a request)
    /// can change anything. The launcher sleeps no longer than this.
    pub fn next_due(&self) -> Option<Duration> {
        let timers = self.services.iter().filter_map(|s| match s.state {
            State::Stopping => s.kill_at,
            State::Backoff if self.shutdown.is_none() => s.next_start,
            _ => None,
        });
        timers
            .chain(self.swap_settling.as_ref().map(|w| w.until))
            .min()
    }

    /// How often the launcher ticks (publishing `arm_state`) at `now`:
    /// [`TICK_BUSY`] while the stack changes (a stop or a swap under way, a
    /// service restarting or started within [`BUSY_AFTER_START`], so that
    /// a new supervisor hears the arm state at once), else [`TICK_IDLE`].
    pub fn tick_interval(&self, now: Duration) -> Duration {
        let changing = self.shutdown.is_some()
            || self.swap_under_way()
            || self.services.iter().any(|s| {
                s.state == State::Backoff
                    || s.state == State::Stopping
                    || (s.state == State::Running
                        && now.saturating_sub(s.started_at) < BUSY_AFTER_START)
            });
        if changing { TICK_BUSY } else { TICK_IDLE }
    }

    /// Names of the services that are running.
    pub fn running(&self) -> Vec<&'static str> {
        self.services
            .iter()
            .filter(|s| s.state == State::Running)
            .map(|s| s.spec.name)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    //! One test per rule of README.md's "Faults" and "Operating" sections,
    //! named after the rule. The spawner is a recording fake; time is a number.
    use super::*;

    const SIGKILL: i32 = 9;

    #[derive(Debug, Clone, PartialEq)]
    enum Call {
        Spawn(&'static str),
        Term(&'static str),
        Kill(&'static str),
    }

    #[derive(Default)]
    struct FakeSpawner {
        names: Vec<&'static str>,
        calls: Vec<Call>,
        next_pid: u32,
        /// Services whose next spawn fails.
        refuse_spawn: Vec<&'static str>,
    }

    impl Spawner for FakeSpawner {
        fn spawn(&mut self, index: usize, spec: &ServiceSpec) -> Result<u32, String> {
            self.calls.push(Call::Spawn(spec.name));
            if let Some(k) = self.refuse_spawn.iter().position(|n| *n == spec.name) {
                self.refuse_spawn.remove(k);
                return Err(format!("cannot start {}", self.names[index]));
            }
            self.next_pid += 1;
            Ok(1000 + self.next_pid)
        }
        fn terminate(&mut self, index: usize) {
            self.calls.push(Call::Term(self.names[index]));
        }
        fn kill(&mut self, index: usize) {
            self.calls.push(Call::Kill(self.names[index]));
        }
    }

    impl FakeSpawner {
        fn spawns_of(&self, name: &str) -> usize {
            self.calls
                .iter()
                .filter(|c| matches!(c, Call::Spawn(n) if *n == name))
                .count()
        }
    }

    fn ms(n: u64) -> Duration {
        Duration::from_millis(n)
    }

    /// The sim stack in start order with both bridges enabled, every service
    /// `always` but the controller `on-failure` (the config's defaults), with
    /// `edit` applied to the policies.
    fn stack_with(edit: impl Fn(&'static str, &mut ServicePolicy)) -> (Stack, FakeSpawner) {
        let defaults = horton_config::ServicesConfig::default();
        let order = [
            "logger",
            "sim",
            "supervisor",
            "driver",
            "trajectory",
            "controller",
            "zenoh",
            "foxglove",
        ];
        let specs: Vec<ServiceSpec> = order
            .iter()
            .map(|&name| {
                let mut p = match name {
                    "zenoh" => defaults.zenoh.policy(),
                    "foxglove" => defaults.foxglove.policy(),
                    _ => defaults
                        .iter()
                        .find(|(n, _)| *n == name)
                        .map(|(_, p)| p.clone())
                        .unwrap(),
                };
                p.backoff_s = 0.05;
                p.backoff_max_s = 0.4;
                edit(name, &mut p);
                ServiceSpec {
                    name,
                    program: PathBuf::from(format!("horton-{name}")),
                    args: vec![],
                    policy: p,
                }
            })
            .collect();
        let mut sp = FakeSpawner {
            names: order.to_vec(),
            ..Default::default()
        };
        let mut stack = Stack::new(specs, true);
        stack.start_all(Duration::ZERO, &mut sp);
        assert!(stack.services.iter().all(|s| s.state == State::Running));
        sp.calls.clear();
        (stack, sp)
    }

    fn stack() -> (Stack, FakeSpawner) {
        stack_with(|_, _| {})
    }

    fn state(stack: &Stack, name: &str) -> State {
        stack.services[stack.index_of(name).unwrap()].state
    }

    fn exit(stack: &mut Stack, sp: &mut FakeSpawner, name: &str, e: Exit, now: Duration) {
        let i = stack.index_of(name).unwrap();
        stack.on_exit(i, e, now, sp);
        stack.tick(now, sp);
    }

    /// Ticks every millisecond from `from` to `to` (inclusive).
    fn run(stack: &mut Stack, sp: &mut FakeSpawner, from: Duration, to: Duration) {
        let mut t = from;
        while t <= to {
            stack.tick(t, sp);
            t += ms(1);
        }
    }

    /// Crashes `name` right after each start and returns the delays between
    /// each crash and the restart that followed, for `n` restarts.
    fn crash_loop(stack: &mut Stack, sp: &mut FakeSpawner, name: &str, n: usize) -> Vec<Duration> {
        let mut t = Duration::from_secs(1);
        let mut delays = Vec::new();
        for _ in 0..n {
            let before = sp.spawns_of(name);
            exit(stack, sp, name, Exit::Code(1), t);
            let crashed = t;
            while sp.spawns_of(name) == before {
                t += ms(1);
                stack.tick(t, sp);
                assert!(t < Duration::from_secs(100), "{name} never restarted");
            }
            delays.push(t - crashed);
            t += ms(1);
        }
        delays
    }

    #[test]
    fn rule_the_launcher_sleeps_until_the_next_restart_or_sigkill_and_no_longer() {
        let (mut s, mut sp) = stack();
        assert_eq!(s.next_due(), None, "a steady stack waits only on events");
        exit(&mut s, &mut sp, "logger", Exit::Code(1), ms(2000));
        assert_eq!(s.next_due(), Some(ms(2050)), "the logger's 50-ms backoff");
        // Ticking at that time, not before, restarts it.
        s.tick(ms(2049), &mut sp);
        assert_eq!(state(&s, "logger"), State::Backoff);
        s.tick(ms(2050), &mut sp);
        assert_eq!(state(&s, "logger"), State::Running);
        assert_eq!(s.next_due(), None);
        // Two timers: the earlier one, whichever order they came in.
        exit(&mut s, &mut sp, "trajectory", Exit::Code(1), ms(2500));
        exit(&mut s, &mut sp, "logger", Exit::Code(1), ms(2510));
        assert_eq!(s.next_due(), Some(ms(2550)), "the trajectory's 50 ms");
        s.tick(ms(2550), &mut sp);
        // The logger's backoff has doubled: 100 ms after its exit.
        assert_eq!(s.next_due(), Some(ms(2610)));
        // A stop: restarts are not due any more, only the SIGKILL.
        exit(&mut s, &mut sp, "trajectory", Exit::Code(1), ms(2600));
        s.stop_all(ms(3000), horton_exit::OK, &mut sp);
        assert_eq!(
            s.next_due(),
            Some(ms(3000) + STOP_GRACE),
            "the first service stopping gets SIGKILL at its grace, no restart is due"
        );
    }

    #[test]
    fn rule_a_swap_is_due_when_its_controller_has_settled() {
        let (mut s, mut sp) = stack();
        s.request(swap_request(), ms(2000), &mut sp);
        assert_eq!(
            s.next_due(),
            Some(ms(2000) + STOP_GRACE),
            "the old one's SIGKILL"
        );
        assert_eq!(s.tick_interval(ms(2001)), TICK_BUSY, "a swap under way");
        exit(&mut s, &mut sp, "controller", Exit::Code(0), ms(2100));
        assert_eq!(state(&s, "controller"), State::Running, "the new one");
        assert_eq!(s.next_due(), Some(ms(2100) + SWAP_SETTLE));
        s.tick(ms(2100) + SWAP_SETTLE, &mut sp);
        assert!(s.take_swap_reply().is_some_and(|r| r.ok));
        assert_eq!(s.next_due(), None);
        assert_eq!(s.tick_interval(ms(2100) + SWAP_SETTLE), TICK_IDLE);
    }

    #[test]
    fn rule_the_launcher_ticks_fast_while_the_stack_changes_and_slowly_when_steady() {
        let (mut s, mut sp) = stack();
        assert_eq!(s.tick_interval(ms(500)), TICK_BUSY, "just started");
        assert_eq!(s.tick_interval(BUSY_AFTER_START), TICK_IDLE);
        exit(
            &mut s,
            &mut sp,
            "supervisor",
            Exit::Signal(SIGKILL),
            ms(5000),
        );
        assert_eq!(s.tick_interval(ms(5001)), TICK_BUSY, "restarting");
        run(&mut s, &mut sp, ms(5001), ms(5100));
        assert_eq!(state(&s, "supervisor"), State::Running);
        let restarted = ms(5050);
        assert_eq!(
            s.tick_interval(restarted + ms(999)),
            TICK_BUSY,
            "just restarted"
        );
        assert_eq!(s.tick_interval(restarted + BUSY_AFTER_START), TICK_IDLE);
        s.stop_all(ms(9000), horton_exit::OK, &mut sp);
        assert_eq!(s.tick_interval(ms(9001)), TICK_BUSY, "stopping");
    }

    #[test]
    fn rule_defaults_every_service_always_and_the_controller_on_failure() {
        let d = horton_config::ServicesConfig::default();
        for (name, p) in d.iter() {
            let want = if name == "controller" {
                RestartPolicy::OnFailure
            } else {
                RestartPolicy::Always
            };
            assert_eq!(p.restart, want, "{name}");
        }
    }

    #[test]
    fn rule_always_restarts_after_a_clean_exit_and_after_a_crash() {
        let (mut s, mut sp) = stack();
        exit(&mut s, &mut sp, "logger", Exit::Code(0), ms(1000));
        assert_eq!(state(&s, "logger"), State::Backoff);
        run(&mut s, &mut sp, ms(1000), ms(1100));
        assert_eq!(state(&s, "logger"), State::Running);
        exit(&mut s, &mut sp, "logger", Exit::Signal(SIGKILL), ms(1200));
        run(&mut s, &mut sp, ms(1200), ms(1400));
        assert_eq!(state(&s, "logger"), State::Running);
        assert_eq!(sp.spawns_of("logger"), 2);
        assert_eq!(s.services[s.index_of("logger").unwrap()].restarts, 2);
    }

    #[test]
    fn rule_on_failure_restarts_after_a_crash_or_a_signal_but_not_after_exit_0() {
        let (mut s, mut sp) = stack();
        exit(&mut s, &mut sp, "controller", Exit::Code(1), ms(1000));
        run(&mut s, &mut sp, ms(1000), ms(1100));
        assert_eq!(state(&s, "controller"), State::Running);
        exit(
            &mut s,
            &mut sp,
            "controller",
            Exit::Signal(SIGKILL),
            ms(1200),
        );
        run(&mut s, &mut sp, ms(1200), ms(1400));
        assert_eq!(state(&s, "controller"), State::Running);
        exit(&mut s, &mut sp, "controller", Exit::Code(0), ms(1500));
        run(&mut s, &mut sp, ms(1500), ms(5000));
        assert_eq!(state(&s, "controller"), State::Stopped);
        assert_eq!(sp.spawns_of("controller"), 2);
    }

    #[test]
    fn rule_never_is_not_restarted_after_a_crash_nor_a_clean_exit() {
        let (mut s, mut sp) = stack_with(|name, p| {
            if matches!(name, "trajectory" | "logger") {
                p.restart = RestartPolicy::Never;
            }
        });
        exit(&mut s, &mut sp, "trajectory", Exit::Code(1), ms(1000));
        exit(&mut s, &mut sp, "logger", Exit::Code(0), ms(1000));
        run(&mut s, &mut sp, ms(1000), ms(20_000));
        assert_eq!(state(&s, "trajectory"), State::Stopped);
        assert_eq!(state(&s, "logger"), State::Stopped);
        assert_eq!(sp.spawns_of("trajectory") + sp.spawns_of("logger"), 0);
        // Not a failure: the stack runs on and a stop ends with 0.
        assert!(!s.stopping());
        s.stop_all(ms(20_000), horton_exit::OK, &mut sp);
        finish(&mut s, &mut sp, ms(20_000));
        assert_eq!(s.finished(), Some(horton_exit::OK));
    }

    #[test]
    fn rule_backoff_doubles_from_backoff_s_up_to_backoff_max_s() {
        let (mut s, mut sp) = stack_with(|_, p| p.max_restarts = 100);
        let delays = crash_loop(&mut s, &mut sp, "trajectory", 6);
        let ms_of: Vec<u128> = delays.iter().map(|d| d.as_millis()).collect();
        assert_eq!(ms_of, vec![50, 100, 200, 400, 400, 400]);
    }

    #[test]
    fn rule_backoff_starts_again_at_backoff_s_after_a_run_of_10_s() {
        let (mut s, mut sp) = stack_with(|_, p| p.max_restarts = 100);
        let delays = crash_loop(&mut s, &mut sp, "trajectory", 3);
        assert_eq!(delays[2], ms(200));
        let i = s.index_of("trajectory").unwrap();
        let started = s.services[i].started_at;
        // It now runs for BACKOFF_RESET_AFTER before dying: back to 50 ms.
        let t = started + BACKOFF_RESET_AFTER;
        exit(&mut s, &mut sp, "trajectory", Exit::Code(1), t);
        assert_eq!(s.services[i].next_start, Some(t + ms(50)));
    }

    #[test]
    fn rule_max_restarts_within_window_s_then_the_service_is_failed() {
        let (mut s, mut sp) = stack_with(|_, p| p.max_restarts = 3);
        crash_loop(&mut s, &mut sp, "controller", 3);
        exit(&mut s, &mut sp, "controller", Exit::Code(1), ms(5000));
        run(&mut s, &mut sp, ms(5000), ms(10_000));
        assert_eq!(state(&s, "controller"), State::Failed);
        assert_eq!(s.services[s.index_of("controller").unwrap()].restarts, 3);
        assert_eq!(sp.spawns_of("controller"), 3);
        let notes = s.take_notes();
        assert!(
            notes.iter().any(|n| n
                .text
                .contains("controller ended (exit code 1) after 3 restarts")),
            "{notes:?}"
        );
        // The controller is not fatal: the stack runs on, and ends with 3.
        assert!(!s.stopping());
        s.stop_all(ms(10_000), horton_exit::OK, &mut sp);
        finish(&mut s, &mut sp, ms(10_000));
        assert_eq!(s.finished(), Some(horton_exit::SERVICE_FAILED));
    }

    #[test]
    fn rule_restarts_older_than_window_s_do_not_count_toward_the_cap() {
        let (mut s, mut sp) = stack_with(|_, p| {
            p.max_restarts = 2;
            p.window_s = 5.0;
        });
        crash_loop(&mut s, &mut sp, "logger", 2);
        // 6 s later the two restarts are out of the window: it restarts again.
        exit(&mut s, &mut sp, "logger", Exit::Code(1), ms(7000));
        assert_eq!(state(&s, "logger"), State::Backoff);
        // But two more within the window hit the cap.
        run(&mut s, &mut sp, ms(7000), ms(7500));
        exit(&mut s, &mut sp, "logger", Exit::Code(1), ms(7600));
        run(&mut s, &mut sp, ms(7600), ms(8000));
        exit(&mut s, &mut sp, "logger", Exit::Code(1), ms(8100));
        assert_eq!(state(&s, "logger"), State::Failed);
    }

    #[test]
    fn rule_exit_78_refused_is_never_restarted_whatever_the_policy() {
        for name in ["controller", "trajectory", "logger"] {
            let (mut s, mut sp) = stack_with(|_, p| p.restart = RestartPolicy::Always);
            exit(&mut s, &mut sp, name, Exit::Code(78), ms(1000));
            run(&mut s, &mut sp, ms(1000), ms(10_000));
            assert_eq!(state(&s, name), State::Refused, "{name}");
            assert_eq!(sp.spawns_of(name), 0, "{name}");
            assert!(!s.stopping(), "{name} is not fatal");
        }
    }

    #[test]
    fn rule_exit_2_config_does_not_parse_is_never_restarted() {
        let (mut s, mut sp) = stack();
        exit(&mut s, &mut sp, "controller", Exit::Code(2), ms(1000));
        run(&mut s, &mut sp, ms(1000), ms(10_000));
        assert_eq!(state(&s, "controller"), State::Refused);
        assert_eq!(sp.spawns_of("controller"), 0);
    }

    /// Plays every stopping service's exit until the stop is over.
    fn finish(s: &mut Stack, sp: &mut FakeSpawner, mut t: Duration) -> Vec<&'static str> {
        let mut stopped = Vec::new();
        for _ in 0..20 {
            let Some(i) = s.services.iter().position(|v| v.state == State::Stopping) else {
                break;
            };
            stopped.push(s.services[i].spec.name);
            t += ms(10);
            s.on_exit(i, Exit::Code(0), t, sp);
            s.tick(t, sp);
        }
        assert!(s.finished().is_some(), "the stop did not finish");
        stopped
    }

    #[test]
    fn rule_fatal_exit_3_when_the_driver_supervisor_or_sim_hits_its_cap() {
        for name in FATAL_SERVICES {
            let (mut s, mut sp) = stack_with(|_, p| p.max_restarts = 2);
            crash_loop(&mut s, &mut sp, name, 2);
            exit(&mut s, &mut sp, name, Exit::Code(1), ms(9000));
            assert_eq!(state(&s, name), State::Failed, "{name}");
            assert!(s.stopping(), "{name} failed: everything stops");
            let order = finish(&mut s, &mut sp, ms(9000));
            let expected: Vec<&str> = STOP_ORDER.iter().copied().filter(|n| *n != name).collect();
            assert_eq!(order, expected, "{name}: the safe stop order");
            assert_eq!(s.finished(), Some(horton_exit::SERVICE_FAILED), "{name}");
            assert_eq!(sp.spawns_of(name), 2, "{name}");
        }
    }

    #[test]
    fn rule_fatal_exit_3_when_the_driver_supervisor_or_sim_refuses() {
        for name in FATAL_SERVICES {
            let (mut s, mut sp) = stack();
            exit(&mut s, &mut sp, name, Exit::Code(78), ms(500));
            assert_eq!(state(&s, name), State::Refused);
            assert!(s.stopping(), "{name} refused: everything stops");
            finish(&mut s, &mut sp, ms(500));
            assert_eq!(s.finished(), Some(horton_exit::SERVICE_FAILED), "{name}");
            assert_eq!(sp.spawns_of(name), 0);
        }
    }

    #[test]
    fn rule_fatal_exit_3_when_a_fatal_service_cannot_be_restarted() {
        let (mut s, mut sp) = stack();
        sp.refuse_spawn.push("driver");
        exit(&mut s, &mut sp, "driver", Exit::Signal(SIGKILL), ms(500));
        run(&mut s, &mut sp, ms(500), ms(600));
        assert_eq!(state(&s, "driver"), State::Failed);
        assert!(s.stopping());
        finish(&mut s, &mut sp, ms(600));
        assert_eq!(s.finished(), Some(horton_exit::SERVICE_FAILED));
    }

    #[test]
    fn rule_a_service_that_cannot_start_at_all_stops_the_stack_with_exit_3() {
        let defaults = horton_config::ServicesConfig::default();
        let specs = vec![
            ServiceSpec {
                name: "logger",
                program: "horton-logger".into(),
                args: vec![],
                policy: defaults.logger.clone(),
            },
            ServiceSpec {
                name: "driver",
                program: "missing".into(),
                args: vec![],
                policy: defaults.driver.clone(),
            },
        ];
        let mut sp = FakeSpawner {
            names: vec!["logger", "driver"],
            refuse_spawn: vec!["driver"],
            ..Default::default()
        };
        let mut s = Stack::new(specs, true);
        s.start_all(Duration::ZERO, &mut sp);
        assert!(s.stopping());
        assert_eq!(finish(&mut s, &mut sp, Duration::ZERO), vec!["logger"]);
        assert_eq!(s.finished(), Some(horton_exit::SERVICE_FAILED));
    }

    #[test]
    fn rule_stop_order_controller_first_then_driver_one_at_a_time() {
        let (mut s, mut sp) = stack();
        s.stop_all(ms(1000), horton_exit::OK, &mut sp);
        // Only the controller is asked; the driver waits for it to exit.
        assert_eq!(sp.calls, vec![Call::Term("controller")]);
        run(&mut s, &mut sp, ms(1000), ms(1500));
        assert_eq!(sp.calls, vec![Call::Term("controller")]);
        let order = finish(&mut s, &mut sp, ms(1500));
        assert_eq!(order, STOP_ORDER.to_vec());
        let terms: Vec<Call> = STOP_ORDER.iter().map(|n| Call::Term(n)).collect();
        assert_eq!(sp.calls, terms);
        assert_eq!(s.finished(), Some(horton_exit::OK));
    }

    #[test]
    fn rule_a_service_that_ignores_sigterm_gets_sigkill_after_3_s() {
        let (mut s, mut sp) = stack();
        s.stop_all(ms(1000), horton_exit::OK, &mut sp);
        run(&mut s, &mut sp, ms(1000), ms(3999));
        assert!(!sp.calls.contains(&Call::Kill("controller")));
        run(&mut s, &mut sp, ms(4000), ms(4000));
        assert_eq!(sp.calls.last(), Some(&Call::Kill("controller")));
        exit(
            &mut s,
            &mut sp,
            "controller",
            Exit::Signal(SIGKILL),
            ms(4001),
        );
        // The next in the stop order is asked to stop at once.
        assert_eq!(sp.calls.last(), Some(&Call::Term(STOP_ORDER[1])));
    }

    #[test]
    fn rule_nothing_restarts_while_the_stack_stops() {
        let (mut s, mut sp) = stack();
        exit(&mut s, &mut sp, "logger", Exit::Code(1), ms(1000));
        assert_eq!(state(&s, "logger"), State::Backoff);
        s.stop_all(ms(1001), horton_exit::OK, &mut sp);
        exit(&mut s, &mut sp, "trajectory", Exit::Code(1), ms(1002));
        run(&mut s, &mut sp, ms(1002), ms(2000));
        finish(&mut s, &mut sp, ms(2000));
        assert_eq!(sp.spawns_of("logger") + sp.spawns_of("trajectory"), 0);
        assert_eq!(s.finished(), Some(horton_exit::OK));
    }

    fn swap_request() -> Request {
        Request::Swap {
            service: "controller".into(),
            argv: vec!["python3".into(), "ctl.py".into()],
        }
    }

    #[test]
    fn rule_estop_during_a_swap_takes_effect_at_once() {
        let (mut s, mut sp) = stack();
        assert_eq!(s.request(swap_request(), ms(1000), &mut sp), Answer::Later);
        assert!(s.swap_under_way());
        assert_eq!(sp.calls, vec![Call::Term("controller")]);
        // The old controller ignores SIGTERM; an e-stop comes in meanwhile.
        run(&mut s, &mut sp, ms(1000), ms(1500));
        let answer = s.request(Request::Estop, ms(1500), &mut sp);
        assert!(matches!(answer, Answer::Now(Reply { ok: true, .. })));
        assert!(
            s.estop && !s.armed,
            "the e-stop is in force during the swap"
        );
        assert!(s.swap_under_way());
        assert_eq!(s.take_swap_reply(), None);
        // SIGKILL at the grace, then the new controller starts.
        run(&mut s, &mut sp, ms(1500), ms(4000));
        assert_eq!(sp.calls.last(), Some(&Call::Kill("controller")));
        exit(
            &mut s,
            &mut sp,
            "controller",
            Exit::Signal(SIGKILL),
            ms(4002),
        );
        assert_eq!(sp.calls.last(), Some(&Call::Spawn("controller")));
        let i = s.index_of("controller").unwrap();
        assert_eq!(s.services[i].spec.program, PathBuf::from("python3"));
        assert_eq!(s.services[i].spec.args, vec!["ctl.py".to_string()]);
        // Replied once the new controller has stayed up for SWAP_SETTLE.
        run(&mut s, &mut sp, ms(4002), ms(4002) + SWAP_SETTLE - ms(1));
        assert_eq!(s.take_swap_reply(), None);
        assert!(s.swap_under_way());
        run(
            &mut s,
            &mut sp,
            ms(4002) + SWAP_SETTLE,
            ms(4002) + SWAP_SETTLE,
        );
        assert!(!s.swap_under_way());
        let reply = s.take_swap_reply().expect("the swap's reply");
        assert!(
            reply.ok && reply.message.contains("python3 ctl.py"),
            "{reply:?}"
        );
        assert!(s.estop, "the swap does not clear the e-stop");
    }

    #[test]
    fn rule_a_second_swap_during_a_swap_is_refused() {
        let (mut s, mut sp) = stack();
        assert_eq!(s.request(swap_request(), ms(1000), &mut sp), Answer::Later);
        let again = s.request(swap_request(), ms(1001), &mut sp);
        assert!(matches!(again, Answer::Now(Reply { ok: false, .. })));
    }

    #[test]
    fn rule_swap_of_a_stopped_controller_starts_the_new_one_at_once() {
        let (mut s, mut sp) = stack();
        exit(&mut s, &mut sp, "controller", Exit::Code(0), ms(1000));
        assert_eq!(state(&s, "controller"), State::Stopped);
        let answer = s.request(swap_request(), ms(1100), &mut sp);
        assert_eq!(answer, Answer::Later);
        assert_eq!(state(&s, "controller"), State::Running);
        run(&mut s, &mut sp, ms(1100), ms(1100) + SWAP_SETTLE);
        let reply = s.take_swap_reply().expect("the swap's reply");
        assert!(reply.ok, "{reply:?}");
    }

    #[test]
    fn rule_a_swapped_in_controller_that_exits_at_once_fails_the_swap() {
        let (mut s, mut sp) = stack();
        exit(&mut s, &mut sp, "controller", Exit::Code(0), ms(1000));
        assert_eq!(s.request(swap_request(), ms(1100), &mut sp), Answer::Later);
        // A config it refuses: exit 78, within the settle time.
        exit(&mut s, &mut sp, "controller", Exit::Code(78), ms(1300));
        let reply = s.take_swap_reply().expect("the failed swap's reply");
        assert!(
            !reply.ok
                && reply.message.contains("exit code 78")
                && reply.message.contains("controller.log"),
            "{reply:?}"
        );
        assert!(reply.message.contains("it is not restarted"), "{reply:?}");
        assert!(!s.swap_under_way());
        assert_eq!(state(&s, "controller"), State::Refused);
        // A second swap may follow at once.
        assert_eq!(s.request(swap_request(), ms(1400), &mut sp), Answer::Later);
    }

    #[test]
    fn rule_a_swapped_in_controller_that_crashes_at_once_fails_the_swap_and_restarts() {
        let (mut s, mut sp) = stack();
        exit(&mut s, &mut sp, "controller", Exit::Code(0), ms(1000));
        assert_eq!(s.request(swap_request(), ms(1100), &mut sp), Answer::Later);
        exit(&mut s, &mut sp, "controller", Exit::Code(1), ms(1200));
        let reply = s.take_swap_reply().expect("the failed swap's reply");
        assert!(
            !reply.ok && reply.message.contains("exit code 1"),
            "{reply:?}"
        );
        assert!(
            reply.message.contains("restarted per its restart policy"),
            "{reply:?}"
        );
        // The restart is of the new program, and no second reply comes.
        run(&mut s, &mut sp, ms(1200), ms(1200) + SWAP_SETTLE * 2);
        assert_eq!(state(&s, "controller"), State::Running);
        let i = s.index_of("controller").unwrap();
        assert_eq!(s.services[i].spec.program, PathBuf::from("python3"));
        assert_eq!(s.take_swap_reply(), None);
    }

    #[test]
    fn rule_a_stop_while_a_swapped_in_controller_settles_answers_its_client_once() {
        let (mut s, mut sp) = stack();
        exit(&mut s, &mut sp, "controller", Exit::Code(0), ms(1000));
        assert_eq!(s.request(swap_request(), ms(1100), &mut sp), Answer::Later);
        s.stop_all(ms(1300), horton_exit::OK, &mut sp);
        let reply = s.take_swap_reply().expect("the swap's reply");
        assert!(
            reply.ok && reply.message.contains("the stack is stopping"),
            "{reply:?}"
        );
        finish(&mut s, &mut sp, ms(1300));
        run(&mut s, &mut sp, ms(1400), ms(1400) + SWAP_SETTLE);
        assert_eq!(s.take_swap_reply(), None);
    }

    #[test]
    fn rule_only_the_controller_can_be_swapped() {
        let (mut s, mut sp) = stack();
        let answer = s.request(
            Request::Swap {
                service: "driver".into(),
                argv: vec!["x".into()],
            },
            ms(1000),
            &mut sp,
        );
        assert!(matches!(answer, Answer::Now(Reply { ok: false, .. })));
        assert!(sp.calls.is_empty());
    }

    #[test]
    fn rule_a_stop_abandons_a_swap_and_answers_its_client() {
        let (mut s, mut sp) = stack();
        assert_eq!(s.request(swap_request(), ms(1000), &mut sp), Answer::Later);
        s.stop_all(ms(1100), horton_exit::OK, &mut sp);
        let reply = s.take_swap_reply().expect("the abandoned swap's reply");
        assert!(!reply.ok);
        finish(&mut s, &mut sp, ms(1100));
        assert_eq!(sp.spawns_of("controller"), 0);
    }

    #[test]
    fn rule_estop_is_latched_until_arm_and_disarm_keeps_zero() {
        let (mut s, mut sp) = stack();
        assert!(s.armed && !s.estop);
        s.request(Request::Estop, ms(1), &mut sp);
        assert!(!s.armed && s.estop);
        // A supervisor restart does not touch the launcher's arm state.
        exit(&mut s, &mut sp, "supervisor", Exit::Signal(SIGKILL), ms(2));
        run(&mut s, &mut sp, ms(2), ms(200));
        assert_eq!(state(&s, "supervisor"), State::Running);
        assert!(s.estop);
        s.request(Request::Disarm, ms(201), &mut sp);
        assert!(!s.armed && s.estop);
        s.request(Request::Arm, ms(202), &mut sp);
        assert!(s.armed && !s.estop);
        s.request(Request::Disarm, ms(203), &mut sp);
        assert!(!s.armed && !s.estop);
    }
}
