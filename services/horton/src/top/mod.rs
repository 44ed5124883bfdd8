//! `horton top`: a live view of a running stack in the terminal. This is
//! the shell: it subscribes to the stack's topics, reads the launcher's
//! state file, feeds `model::Watch`, draws its view (`draw.rs`) and sends
//! the keys' requests (`keys.rs`) over the launcher's control socket, as
//! `horton arm`, `disarm` and `estop` do.

mod draw;
mod keys;
mod model;

use crate::up::control::{self, Request};
use crate::up::state_file;
use horton_bus::{Bus, BusSubscriber, TopicSample, Waiter, Wake, WakeFd, monotonic_ns};
use horton_msgs::{ArmState, DriverStats, SafeCommand, SensorSample, Setpoint, SupervisorState};
use keys::{Action, Key, Keys};
use model::Watch;
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use std::path::Path;
use std::time::{Duration, Instant};

/// How often the screen is redrawn, and the longest a key waits.
const FRAME: Duration = Duration::from_millis(100);
/// How often the launcher's state file is read (it is rewritten on a change
/// and every second).
const STATE_EVERY: Duration = Duration::from_millis(250);

struct Inputs {
    sensor: BusSubscriber<SensorSample>,
    safe: BusSubscriber<SafeCommand>,
    setpoint: BusSubscriber<Setpoint>,
    supervisor: BusSubscriber<SupervisorState>,
    stats: BusSubscriber<DriverStats>,
    arm: BusSubscriber<ArmState>,
}

fn sub<T: TopicSample>(bus: &Bus, buffer: usize) -> Result<BusSubscriber<T>, String> {
    bus.subscriber::<T>(buffer).map_err(|e| e.to_string())
}

impl Inputs {
    fn join(bus: &Bus) -> Result<Self, String> {
        Ok(Self {
            sensor: sub(bus, 256)?,
            safe: sub(bus, 256)?,
            setpoint: sub(bus, 16)?,
            supervisor: sub(bus, 256)?,
            stats: sub(bus, 4)?,
            arm: sub(bus, 64)?,
        })
    }

    fn drain_into(&self, watch: &mut Watch) {
        let now = monotonic_ns();
        let _ = self.sensor.drain(|s| watch.on_sensor(s, now));
        let _ = self.safe.drain(|c| watch.on_safe_cmd(c));
        let _ = self.setpoint.drain(|s| watch.on_setpoint(s));
        let _ = self.supervisor.drain(|v| watch.on_supervisor_state(v));
        let _ = self.stats.drain(|d| watch.on_driver_stats(d));
        let _ = self.arm.drain(|a| watch.on_arm_state(a));
    }
}

/// T_max of the running stack: `--config` if given, else the copy of its
/// config the launcher left in its log directory.
fn t_max_c(config: Option<&Path>, log_dir: &str) -> Result<f64, String> {
    let path = match config {
        Some(p) => p.to_path_buf(),
        None => Path::new(log_dir).join("config.toml"),
    };
    horton_config::load(&path)
        .map(|c| c.supervisor.t_max_c)
        .map_err(|e| format!("cannot read T_max: {e}"))
}

fn key_of(ev: &Event) -> Option<Key> {
    let Event::Key(k) = ev else { return None };
    if k.kind != KeyEventKind::Press {
        return None;
    }
    match k.code {
        KeyCode::Char('c') if k.modifiers.contains(KeyModifiers::CONTROL) => Some(Key::CtrlC),
        KeyCode::Char(c) => Some(Key::Char(c)),
        KeyCode::Esc => Some(Key::Esc),
        _ => None,
    }
}

/// Sends a key's request to the launcher; the line to show about it.
fn carry_out(ns: &str, action: Action) -> String {
    let request = match action {
        Action::Estop => Request::Estop,
        Action::Arm => Request::Arm,
        Action::Disarm => Request::Disarm,
        Action::Quit => return String::new(),
    };
    match control::send(ns, &request) {
        Ok(reply) if reply.ok => format!("{request:?}: {}", reply.message),
        Ok(reply) => format!("{request:?} REFUSED: {}", reply.message),
        Err(e) => format!("{request:?} FAILED: {e}"),
    }
}

pub fn run(ns: &str, config: Option<&Path>) -> Result<(), String> {
    // It draws on the terminal and reads keys from it: say so plainly
    // rather than fail later in the WaitSet or the terminal set-up.
    // SAFETY: isatty only inspects the descriptors.
    if unsafe { libc::isatty(0) == 0 || libc::isatty(1) == 0 } {
        return Err(
            "horton top needs a terminal on stdin and stdout (for a log of the run: horton up's status lines, or `horton ps`)"
                .to_string(),
        );
    }
    let launcher = state_file::read(ns)?;
    let mut watch = Watch::new(t_max_c(config, &launcher.log_dir)?);
    watch.on_launcher(Ok(launcher));
    let bus = Bus::join("horton-top", ns).map_err(|e| e.to_string())?;
    let inputs = Inputs::join(&bus)?;
    let waiter = Waiter::new().map_err(|e| e.to_string())?;
    // Keys wake the loop at once; SIGINT/SIGTERM end it (the Waiter sees them).
    let stdin = WakeFd::new(0).map_err(|e| e.to_string())?;
    let _stdin_attached = waiter.attach_fd(&stdin).map_err(|e| e.to_string())?;

    let mut terminal =
        ratatui::try_init().map_err(|e| format!("cannot set up the terminal: {e}"))?;
    let result = (|| -> Result<(), String> {
        let mut keys = Keys::default();
        let mut message = String::new();
        let mut next_state = Instant::now() + STATE_EVERY;
        loop {
            inputs.drain_into(&mut watch);
            if Instant::now() >= next_state {
                watch.on_launcher(state_file::read(ns));
                next_state = Instant::now() + STATE_EVERY;
            }
            let view = watch.view(ns, monotonic_ns());
            terminal
                .draw(|frame| draw::draw(frame, &view, keys.prompt(), &message))
                .map_err(|e| format!("cannot draw: {e}"))?;
            if waiter.wait(FRAME).map_err(|e| e.to_string())? == Wake::Stop {
                return Ok(());
            }
            while event::poll(Duration::ZERO).map_err(|e| e.to_string())? {
                let ev = event::read().map_err(|e| e.to_string())?;
                let Some(action) = key_of(&ev).and_then(|k| keys.on_key(k)) else {
                    continue;
                };
                if action == Action::Quit {
                    return Ok(());
                }
                message = carry_out(ns, action);
            }
        }
    })();
    ratatui::restore();
    drop(terminal);
    result
}
