//! `horton up`: create the services, start every process, watch and restart
//! them, print a status line a second, and stop in the safe order.

pub mod child;
pub mod control;
pub mod lockstep;
pub mod machine;
pub mod state_file;
pub mod status;
pub mod supervisor_pid;
pub mod wakeup;

use crate::build_siblings::{bin_dir, ensure_built};
use child::{ChildEnv, Children};
use control::{ControlServer, Pending};
use horton_bus::{Bus, BusSubscriber, Waiter, Wake};
use horton_config::Config;
use horton_exit::{BAD_CONFIG, OK, SERVICE_FAILED, VERIFY_FAILED};
use horton_msgs::{ArmState, DriverStats, SafeCommand, SensorSample, SupervisorState};
use machine::{Answer, ServiceSpec, Stack};
use status::Status;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Default)]
pub struct UpArgs {
    pub config: Option<PathBuf>,
    pub duration_s: Option<f64>,
    pub log_dir: Option<PathBuf>,
    pub controller: Option<String>,
    pub port: Option<String>,
    /// Run on the simulator's virtual clock (`--lockstep`; `duration_s` is simulated).
    pub lockstep: bool,
    /// Hold the CPUs out of deep idle for the run (lockstep without `--let-cpus-sleep`).
    pub keep_cpus_awake: bool,
}

fn new_run_dir() -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let (y, mo, d, h, mi, s) = civil_utc(secs);
    let base = PathBuf::from("runs").join(format!("{y:04}{mo:02}{d:02}-{h:02}{mi:02}{s:02}"));
    let mut dir = base.clone();
    let mut n = 1;
    while dir.exists() {
        dir = PathBuf::from(format!("{}-{n}", base.display()));
        n += 1;
    }
    dir
}

/// UTC calendar fields of a Unix time (Howard Hinnant's civil_from_days).
fn civil_utc(secs: u64) -> (i64, u32, u32, u32, u32, u32) {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (
        y,
        m,
        d,
        (rem / 3600) as u32,
        (rem % 3600 / 60) as u32,
        (rem % 60) as u32,
    )
}

fn absolute(p: &Path) -> PathBuf {
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        std::env::current_dir().unwrap_or_default().join(p)
    }
}

/// Loads and verifies the config: the exit code on failure, after printing why.
pub fn load_verified(path: &Path) -> Result<Config, u8> {
    let config = match horton_config::load(path) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("horton: {e}");
            return Err(BAD_CONFIG);
        }
    };
    let report = config.verify();
    if !report.passes() {
        eprintln!(
            "horton: {} fails verification; nothing was started:",
            path.display()
        );
        for line in report.failures() {
            eprintln!("  {line}");
        }
        eprintln!(
            "  (run `horton verify --config {}` for the full table)",
            path.display()
        );
        return Err(VERIFY_FAILED);
    }
    Ok(config)
}

/// The guarantee covers horton-sim only where its robot is inside the
/// declared box (`horton verify` shows the table): a run on a simulator set
/// outside it, on purpose or by a stale `[sim]`, says so before it starts.
fn sim_outside_box_warning(config: &Config, port_given: bool) -> Option<String> {
    if !config.robot.is_sim() || port_given {
        return None;
    }
    let outside: Vec<String> = crate::verify::sim_against_box(config)
        .into_iter()
        .filter(|l| l.ends_with("OUTSIDE"))
        .collect();
    (!outside.is_empty()).then(|| {
        format!(
            "horton: warning: the simulated robot is off its model by more than \
             [supervisor.uncertainty] declares, so T_max is not guaranteed on it: {}",
            outside.join("; ")
        )
    })
}

/// The simulated robot `horton up` starts (as the service "sim") for
/// `robot.port`: "sim" is horton-sim, "simavr" the real firmware under
/// simavr (horton-hil); a device path starts none.
pub(crate) fn simulated_robot(port: &str) -> Option<&'static str> {
    match port {
        "sim" => Some("horton-sim"),
        "simavr" => Some("horton-hil"),
        _ => None,
    }
}

fn specs(config: &Config, args: &UpArgs, log_dir: &Path) -> Result<Vec<ServiceSpec>, String> {
    let bin = bin_dir();
    let p = &config.services;
    let log = log_dir.display().to_string();
    let robot = simulated_robot(&config.robot.port).filter(|_| args.port.is_none());
    let start_sim = robot.is_some();
    let port = match (&args.port, start_sim) {
        (Some(port), _) => port.clone(),
        (None, true) => log_dir.join("robot.pty").display().to_string(),
        (None, false) => config.robot.port.clone(),
    };
    let mut specs = vec![ServiceSpec {
        name: "logger",
        program: bin.join("horton-logger"),
        args: vec!["--log-dir".into(), log.clone()],
        policy: p.logger.clone(),
    }];
    if let Some(robot_program) = robot {
        specs.push(ServiceSpec {
            name: "sim",
            program: bin.join(robot_program),
            args: vec!["--log-dir".into(), log.clone()],
            policy: p.sim.clone(),
        });
    }
    specs.push(ServiceSpec {
        name: "supervisor",
        program: bin.join("horton-supervisor"),
        args: vec![],
        policy: p.supervisor.clone(),
    });
    specs.push(ServiceSpec {
        name: "driver",
        program: bin.join("horton-driver"),
        args: vec!["--port".into(), port],
        policy: p.driver.clone(),
    });
    specs.push(ServiceSpec {
        name: "trajectory",
        program: bin.join("horton-trajectory"),
        args: vec![],
        policy: p.trajectory.clone(),
    });
    let (program, cargs) = match &args.controller {
        // No local pose controller, e.g. a remote one through the Zenoh bridge.
        Some(cmdline) if cmdline.trim() == NO_CONTROLLER => (PathBuf::new(), vec![]),
        Some(cmdline) => {
            let words = shlex::split(cmdline)
                .filter(|w| !w.is_empty())
                .ok_or_else(|| {
                    format!(
                        "--controller '{cmdline}': cannot split into words (unbalanced quotes?)"
                    )
                })?;
            (PathBuf::from(&words[0]), words[1..].to_vec())
        }
        None => (bin.join("horton-controller"), vec![]),
    };
    if !program.as_os_str().is_empty() {
        specs.push(ServiceSpec {
            name: "controller",
            program,
            args: cargs,
            policy: p.controller.clone(),
        });
    }
    specs.extend(bridges(config));
    Ok(specs)
}

/// `--controller none`: start no pose controller.
pub const NO_CONTROLLER: &str = "none";

/// The optional services `[services.zenoh]` and `[services.foxglove]` enable.
fn bridges(config: &Config) -> Vec<ServiceSpec> {
    let bin = bin_dir();
    let p = &config.services;
    let mut specs = Vec::new();
    if p.zenoh.enabled {
        specs.push(ServiceSpec {
            name: "zenoh",
            program: bin.join("horton-zenoh"),
            args: vec![],
            policy: p.zenoh.policy(),
        });
    }
    if p.foxglove.enabled {
        specs.push(ServiceSpec {
            name: "foxglove",
            program: bin.join("horton-foxglove"),
            args: vec![],
            policy: p.foxglove.policy(),
        });
    }
    specs
}

pub fn run(args: UpArgs) -> u8 {
    let config_path = absolute(&horton_config::resolve_path(args.config.as_deref()));
    let config = match load_verified(&config_path) {
        Ok(c) => c,
        Err(code) => return code,
    };
    if let Some(warning) = sim_outside_box_warning(&config, args.port.is_some()) {
        eprintln!("{warning}");
    }
    if args.lockstep
        && let Err(why) = lockstep::check(&config, &config_path, args.port.as_deref())
    {
        eprintln!("horton: {why}");
        return BAD_CONFIG;
    }
    let namespace = horton_config::resolve_namespace(&config);
    // The run state is private to the user (horton_bus::run_state): refuse
    // before anything starts if it cannot be.
    let run_dir = match horton_bus::run_state::create_run_dir(&namespace) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("horton: {e}");
            return SERVICE_FAILED;
        }
    };
    if let Ok(running) = state_file::read(&namespace) {
        eprintln!(
            "horton: a horton up (pid {}) is already running in namespace {namespace}; stop it first or use another [bus] namespace",
            running.launcher_pid
        );
        return SERVICE_FAILED;
    }
    if let Err(e) = ensure_built() {
        eprintln!("horton: {e}");
        return SERVICE_FAILED;
    }
    let log_dir = absolute(&args.log_dir.clone().unwrap_or_else(new_run_dir));
    if let Err(e) = std::fs::create_dir_all(&log_dir) {
        eprintln!(
            "horton: cannot create the log directory {}: {e}",
            log_dir.display()
        );
        return SERVICE_FAILED;
    }
    let _ = std::fs::copy(&config_path, log_dir.join("config.toml"));
    // Lockstep: the clock file first, before anything here reads the time.
    let lockstep = if args.lockstep {
        match lockstep::create(
            &log_dir,
            args.duration_s,
            reports_ready(args.controller.as_deref()),
        ) {
            Ok(l) => Some(l),
            Err(e) => {
                eprintln!("horton: {e}");
                return SERVICE_FAILED;
            }
        }
    } else {
        None
    };
    let iceoryx_config = run_dir.join("iceoryx2.toml");
    if let Err(e) = horton_bus::write_iceoryx_config(&iceoryx_config) {
        eprintln!("horton: {e}");
        return SERVICE_FAILED;
    }

    // Create every service first, with the stack's settings, and hold them.
    let bus = match Bus::join("horton-launcher", &namespace) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("horton: {e}");
            return SERVICE_FAILED;
        }
    };
    let topics = match bus.create_all() {
        Ok(t) => t,
        Err(e) => {
            eprintln!("horton: {e}");
            return SERVICE_FAILED;
        }
    };
    let subs = (|| {
        Ok::<_, horton_bus::BusError>((
            topics.sensor.subscriber(1024)?,
            topics.safe_cmd.subscriber(1024)?,
            topics.driver_stats.subscriber(16)?,
            topics.supervisor_state.subscriber(1024)?,
        ))
    })();
    let status_inputs = match subs {
        Ok((sensor, safe_cmd, driver_stats, supervisor_state)) => StatusInputs {
            sensor,
            safe_cmd,
            driver_stats,
            supervisor_state,
        },
        Err(e) => {
            eprintln!("horton: {e}");
            return SERVICE_FAILED;
        }
    };
    // The arm state is the launcher's, so that an e-stop outlives a supervisor restart.
    let arm_pub = match topics.arm_state.publisher() {
        Ok(p) => p,
        Err(e) => {
            eprintln!("horton: {e}");
            return SERVICE_FAILED;
        }
    };
    let mut arm = ArmState::default();
    // Before any child starts, so that no exit goes unheard.
    let wakeup = match wakeup::Wakeup::new() {
        Ok(w) => w,
        Err(e) => {
            eprintln!("horton: cannot set up the launcher's wake-ups: {e}");
            return SERVICE_FAILED;
        }
    };
    let control = match wakeup
        .waker()
        .map_err(|e| e.to_string())
        .and_then(|waker| ControlServer::bind(&namespace, waker))
    {
        Ok(c) => c,
        Err(e) => {
            eprintln!("horton: {e}");
            return SERVICE_FAILED;
        }
    };

    let specs = match specs(&config, &args, &log_dir) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("horton: {e}");
            return BAD_CONFIG;
        }
    };
    let env = ChildEnv {
        namespace: namespace.clone(),
        config_path: config_path.clone(),
        log_dir: log_dir.clone(),
        run_start_ns: match &lockstep {
            Some(_) => horton_bus::lockstep::EPOCH_NS,
            None => horton_bus::monotonic_ns(),
        },
        lockstep_clock: lockstep.as_ref().map(|l| l.path.clone()),
        iceoryx_config,
    };
    let mut children = Children::new(env, specs.len());
    let mut stack = Stack::new(specs, config.supervisor.start_armed);
    println!(
        "horton: namespace {namespace}, config {}, logs in {}, run state in {}{}",
        config_path.display(),
        log_dir.display(),
        run_dir.display(),
        args.duration_s
            .map(|d| format!(
                ", for {d} {}s",
                if lockstep.is_some() { "simulated " } else { "" }
            ))
            .unwrap_or_default()
    );
    if let Some(l) = &lockstep {
        println!(
            "horton: lockstep: the simulator moves the clock ({}); the run starts when the stack is ready",
            l.path.display()
        );
    }
    // Held until the run ends: the kernel withdraws it when this is dropped.
    let _cpus_kept_awake = args.keep_cpus_awake.then(cpus_kept_awake).flatten();
    let start = Instant::now();
    let clock = || start.elapsed();
    stack.start_all(clock(), &mut children);
    print_notes(&mut stack);

    let wake_fd = horton_bus::WakeFd::new(wakeup.raw_fd());
    let waiter = match Waiter::new() {
        Ok(w) => Some(w),
        Err(e) => {
            eprintln!("horton: {e}");
            stack.stop_all(clock(), SERVICE_FAILED, &mut children);
            None
        }
    };
    let wakes = waiter.as_ref().map(|w| {
        wake_fd
            .as_ref()
            .map_err(Clone::clone)
            .and_then(|fd| w.attach_fd(fd))
    });
    let _wakes = match wakes {
        Some(Ok(attachment)) => Some(attachment),
        Some(Err(e)) => {
            eprintln!("horton: {e}");
            stack.stop_all(clock(), SERVICE_FAILED, &mut children);
            None
        }
        // The waiter failed: already reported, and the stack is stopping.
        None => None,
    };
    // In lockstep --duration is simulated time: the clock says when it is over.
    let end = args
        .duration_s
        .filter(|_| lockstep.is_none())
        .map(|d| start + Duration::from_secs_f64(d));
    let mut lockstep_watch = lockstep.as_ref().map(|_| lockstep::Watch::default());
    let mut status = Status {
        on_virtual_clock: lockstep.is_some(),
        ..Status::default()
    };
    let mut next_line = start + Duration::from_secs(1);
    let mut state_writer = StateWriter::default();
    let mut arm_notified: Option<(u32, u32)> = None;
    let mut swap_client: Option<Pending> = None;
    let mut next_status_drain = start;
    // Lockstep: simulated time may run many times faster than the wall
    // clock; take the samples every tick so the queues never overflow.
    let status_drain_every = if lockstep.is_some() {
        Duration::ZERO
    } else {
        STATUS_DRAIN_EVERY
    };
    let mut arm_notified_at = start;
    // One tick: take inputs, feed the machine, carry out what it decided,
    // publish. Nothing in it waits on a client or a child. A child's exit
    // or a request ends the sleep at once (wakeup.rs); so does the
    // machine's next timer, the next status line and the end of the run.
    let exit_code = loop {
        let now = Instant::now();
        let tick = if lockstep.is_some() {
            machine::TICK_BUSY
        } else {
            stack.tick_interval(clock())
        };
        // Another wake-up (a status line, a request, an exit) must not push
        // the next arm_state heartbeat out.
        let mut until = (now + tick).min(arm_notified_at + machine::TICK_IDLE);
        if let Some(due) = stack.next_due() {
            until = until.min(start + due);
        }
        if lockstep.is_none() {
            until = until.min(next_line);
        }
        if let Some(e) = end {
            until = until.min(e);
        }
        let timeout = whole_ms_up(until.saturating_duration_since(now));
        match (&waiter, stack.stopping()) {
            (Some(w), false) => match w.wait(timeout) {
                Ok(Wake::Stop) => {
                    println!("horton: stop requested");
                    stack.stop_all(clock(), OK, &mut children);
                }
                Ok(Wake::Ready) => {}
                Err(e) => {
                    eprintln!("horton: {e}");
                    stack.stop_all(clock(), SERVICE_FAILED, &mut children);
                }
            },
            // Stopping: the stop signal has been seen; just pace the ticks.
            _ => std::thread::sleep(Duration::from_millis(5)),
        }
        // The status needs the samples only by its next line: they are taken
        // in batches, not every tick (the subscribers queue 1024).
        if Instant::now() >= next_status_drain {
            status_inputs.drain_into(&mut status);
            next_status_drain = Instant::now() + status_drain_every;
        }
        wakeup.drain();
        while let Some(pending) = control.try_next() {
            match stack.request(pending.request.clone(), clock(), &mut children) {
                Answer::Now(reply) => pending.answer(reply),
                Answer::Later => swap_client = Some(pending),
            }
        }
        arm.armed = u32::from(stack.armed);
        arm.estop = u32::from(stack.estop);
        arm.stamp_ns = horton_bus::monotonic_ns();
        // A change wakes the supervisor at once; otherwise it reads the
        // newest state at its next wake-up (every period while the robot
        // streams, else its own 100-ms timeout), so the heartbeat wakes the
        // listeners only every ARM_WAKE_EVERY, for one that waits on nothing else.
        let arm_word_now = (arm.armed, arm.estop);
        let wall = Instant::now();
        let sent = if arm_notified != Some(arm_word_now)
            || wall.duration_since(arm_notified_at) >= ARM_WAKE_EVERY
        {
            // Tried, even if it fails: the sleep is capped from this instant,
            // and a send that keeps failing must not spin the loop.
            arm_notified_at = wall;
            arm_pub
                .send(arm)
                .map(|()| arm_notified = Some(arm_word_now))
        } else {
            arm_pub.send_quietly(arm)
        };
        if let Err(e) = sent {
            eprintln!("horton: {e}");
        }
        arm.seq += 1;

        for (index, exit) in children.reap() {
            stack.on_exit(index, exit, clock(), &mut children);
        }
        stack.tick(clock(), &mut children);
        if let Some(reply) = stack.take_swap_reply()
            && let Some(client) = swap_client.take()
        {
            client.answer(reply);
        }
        print_notes(&mut stack);
        if let Some(code) = stack.finished() {
            break code;
        }

        let now = Instant::now();
        state_writer.write_if_due(&stack, &namespace, &log_dir, clock(), now);
        if let Some(watch) = lockstep_watch.as_mut() {
            let sim = watch.observe();
            if let Some(due) = sim.status_due {
                status_inputs.drain_into(&mut status);
                println!(
                    "{} | {}",
                    status.line(due.elapsed_s, due.window, &stack.running().join(",")),
                    arm_word(&arm)
                );
            }
            if sim.ended && !stack.stopping() {
                println!("horton: --duration reached (simulated)");
                stack.stop_all(clock(), OK, &mut children);
            }
        } else if now >= next_line {
            status_inputs.drain_into(&mut status);
            let swapping = if stack.swap_under_way() {
                " | swapping the controller"
            } else {
                ""
            };
            println!(
                "{} | {}{swapping}",
                status.line(
                    now.duration_since(start).as_secs_f64(),
                    Duration::from_secs(1),
                    &stack.running().join(",")
                ),
                arm_word(&arm)
            );
            next_line += Duration::from_secs(1);
        }
        if end.is_some_and(|e| now >= e) && !stack.stopping() {
            println!("horton: --duration reached");
            stack.stop_all(clock(), OK, &mut children);
        }
    };
    state_file::remove(&namespace);
    status_inputs.drain_into(&mut status);
    print_summary(&status, &stack, start.elapsed());
    if let Some(watch) = &lockstep_watch {
        println!("{}", watch.summary(start.elapsed()));
    }
    drop(topics);
    exit_code
}

/// Lockstep's request to keep the CPUs out of deep idle, with one line
/// saying whether it holds (a run without it is correct, only slower).
fn cpus_kept_awake() -> Option<horton_bus::cpu_wakeup::CpusKeptAwake> {
    match horton_bus::cpu_wakeup::keep_cpus_awake() {
        Ok(hold) => {
            println!(
                "horton: lockstep: the CPUs are kept out of deep idle for the run ({} = 0 us; --let-cpus-sleep to not)",
                horton_bus::cpu_wakeup::DEVICE
            );
            Some(hold)
        }
        Err(why) => {
            eprintln!(
                "horton: lockstep: warning: cannot keep the CPUs out of deep idle ({why}); each step may wait on sleeping CPUs, so the run may be slower"
            );
            None
        }
    }
}

/// How often an unchanged arm_state wakes its listeners. A little under
/// the idle tick, so that every idle tick wakes them.
const ARM_WAKE_EVERY: Duration = Duration::from_millis(95);

/// `d` rounded up to whole milliseconds: a timer that wakes the loop a
/// fraction of a millisecond early (epoll counts in milliseconds) would
/// find nothing due and sleep again for the rest.
fn whole_ms_up(d: Duration) -> Duration {
    Duration::from_millis(d.as_nanos().div_ceil(1_000_000) as u64)
}

/// How often the launcher takes what its status subscribers queued: a
/// quarter of their buffer at 1 kHz.
const STATUS_DRAIN_EVERY: Duration = Duration::from_millis(250);

/// What the status line is made from.
struct StatusInputs {
    sensor: BusSubscriber<SensorSample>,
    safe_cmd: BusSubscriber<SafeCommand>,
    driver_stats: BusSubscriber<DriverStats>,
    supervisor_state: BusSubscriber<SupervisorState>,
}

impl StatusInputs {
    /// Hands everything queued to `status` (a receive error only costs the
    /// status line some samples).
    fn drain_into(&self, status: &mut Status) {
        let _ = self.sensor.drain(|s| status.on_sensor(&s));
        let _ = self.safe_cmd.drain(|c| status.on_safe_cmd(&c));
        let _ = self.driver_stats.drain(|d| status.on_driver_stats(&d));
        let _ = self
            .supervisor_state
            .drain(|v| status.on_supervisor_state(&v));
    }
}

fn print_notes(stack: &mut Stack) {
    for note in stack.take_notes() {
        if note.error {
            eprintln!("horton: {}", note.text);
        } else {
            println!("horton: {}", note.text);
        }
    }
}

/// Writes the state file (`state_file`) when a service's pid, state,
/// restarts or last exit changed, and at least every second for the
/// uptimes: rewriting it every 250 ms, with a /proc read per service, was
/// a fifth of the launcher's CPU (perf).
#[derive(Default)]
struct StateWriter {
    /// What the last file said, less the uptimes, and when it was written.
    last: Option<(Vec<state_file::ServiceRow>, Instant)>,
    /// Start times read from /proc, by pid (read once per process).
    start_times: HashMap<u32, u64>,
}

impl StateWriter {
    fn write_if_due(
        &mut self,
        stack: &Stack,
        namespace: &str,
        log_dir: &Path,
        now: Duration,
        wall: Instant,
    ) {
        let start_times = &mut self.start_times;
        let rows: Vec<state_file::ServiceRow> = stack
            .services
            .iter()
            .map(|s| state_file::ServiceRow {
                name: s.spec.name.to_string(),
                pid: s.pid,
                state: s.state.as_str().to_string(),
                restarts: s.restarts,
                uptime_s: 0.0,
                last_exit: s.last_exit.clone(),
                start_time: s.pid.and_then(|pid| match start_times.get(&pid) {
                    Some(&t) => Some(t),
                    None => {
                        // Cached only once read: a failed read is tried again.
                        let t = state_file::process_start_time(pid)?;
                        start_times.insert(pid, t);
                        Some(t)
                    }
                }),
            })
            .collect();
        let unchanged = self.last.as_ref().is_some_and(|(last, at)| {
            *last == rows && wall.saturating_duration_since(*at) < Duration::from_secs(1)
        });
        if unchanged {
            return;
        }
        // A pid that is gone may come back as another process.
        start_times.retain(|pid, _| rows.iter().any(|r| r.pid == Some(*pid)));
        let state = state_file::LauncherState {
            launcher_pid: std::process::id(),
            namespace: namespace.to_string(),
            log_dir: log_dir.display().to_string(),
            services: rows
                .iter()
                .zip(&stack.services)
                .map(|(r, s)| state_file::ServiceRow {
                    uptime_s: s.uptime(now).as_secs_f64(),
                    ..r.clone()
                })
                .collect(),
        };
        // A failed write is tried again on the next change or after a
        // second, not every tick (with a message each time).
        if let Err(e) = state_file::write(&state) {
            eprintln!("horton: cannot write the state file of namespace {namespace}: {e}");
        }
        self.last = Some((rows, wall));
    }
}

fn arm_word(arm: &ArmState) -> &'static str {
    match (arm.armed, arm.estop) {
        (_, 1..) => "E-STOP",
        (1.., 0) => "armed",
        _ => "disarmed",
    }
}

fn print_summary(status: &Status, stack: &Stack, elapsed: Duration) {
    println!("horton: summary after {:.1} s", elapsed.as_secs_f64());
    println!(
        "  sensor samples {}, safe commands {}",
        status.total_sensor_samples, status.total_safe_cmds
    );
    if let Some(d) = &status.driver {
        let latency = if status.on_virtual_clock {
            "latency not measured on the virtual clock".to_string()
        } else {
            format!(
                "worst 1 s window p99 {:.2} ms, max {:.2} ms",
                status.worst_p99_ns as f64 / 1e6,
                status.worst_max_ns as f64 / 1e6
            )
        };
        println!(
            "  driver: {} cycles, {} missed their period, {latency}; frames ok {}, bad CRC {}, malformed {}, dropped bytes {}, keep-alive zeros {}",
            d.cycles_total,
            d.missed_total,
            d.frames_ok_total,
            d.bad_crc_total,
            d.malformed_total,
            d.dropped_bytes_total,
            d.keepalive_total
        );
    }
    println!(
        "  wires limited by the supervisor: {}",
        status::wire_list(status.limited_ever)
    );
    println!(
        "  gaps: sensor {}, safe_cmd {}",
        status.sensor_gaps.gaps, status.safe_cmd_gaps.gaps
    );
    for s in &stack.services {
        println!(
            "  {:<10} {:<9} restarts {:<3} last exit {}",
            s.spec.name,
            s.state.as_str(),
            s.restarts,
            s.last_exit.as_deref().unwrap_or("-")
        );
    }
}

/// Whether the pose controller reports ready on the lockstep clock: the
/// stock one, and `horton calibrate`'s excitation (`horton calibrate-excite`,
/// services/horton/src/calibrate/excite.rs). Another `--controller` is not
/// asked to (docs/ARCHITECTURE.md section 11).
fn reports_ready(controller: Option<&str>) -> bool {
    controller.is_none_or(|c| {
        shlex::split(c).is_some_and(|words| words.get(1).is_some_and(|w| w == "calibrate-excite"))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn civil_time_is_right() {
        assert_eq!(civil_utc(0), (1970, 1, 1, 0, 0, 0));
        // 2026-12-12T06:56:16Z
        assert_eq!(civil_utc(1_797_058_576), (2026, 12, 12, 6, 56, 16));
    }

    #[test]
    fn a_simulator_outside_its_box_is_warned_of_by_what_is_outside() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/horton.toml");
        let mut config = horton_config::load(&path).expect("the default config loads");
        assert_eq!(sim_outside_box_warning(&config, false), None);
        config.sim.a2_mismatch = horton_config::PerWire::All(0.2);
        let warning = sim_outside_box_warning(&config, false).expect("a warning");
        assert!(
            warning.contains("sim.a2_mismatch 0.2000 vs supervisor.uncertainty.a2_rel"),
            "{warning}"
        );
        assert!(!warning.contains("tau_mismatch"), "{warning}");
        // --port: the robot is not the simulator.
        assert_eq!(sim_outside_box_warning(&config, true), None);
    }
}
