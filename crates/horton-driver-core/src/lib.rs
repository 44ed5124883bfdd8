//! The driver's logic, pure: the shell (`services/horton-driver`) passes in
//! the time (CLOCK_MONOTONIC ns), the bytes read from the port, the
//! `safe_cmd` samples with their publishers, and whether the port opened;
//! it sends the bytes, publishes the samples and acts on the events that
//! come out in an [`Outbox`]. As `horton_sim::Robot` is on the other end.
//!
//! What it decides:
//! - the link: open the port, the hello handshake (a robot whose version,
//!   counts or hold time differ from the config is [`Event::Refused`]: the
//!   shell exits 78), backoff and reconnect;
//! - sensor frames become [`SensorSample`]s stamped on the robot's clock
//!   ([`clock_map`]); a robot clock that jumps or drifts past its bound is a
//!   fault: a zero command, and the connection starts over;
//! - a safe command is written once, only if its publisher is the
//!   launcher's supervisor ([`trust`]) and it answers a sample of this
//!   connection no older than `sensor_age_max_s` by the robot's clock
//!   ([`cycles`]); otherwise, after `keepalive_s` without a write, zeros.
//!   A non-zero command is never repeated.

pub mod clock_map;
pub mod cycles;
pub mod trust;

use clock_map::{ClockFault, ClockMap};
use cycles::{Cycles, Refusal};
use horton_config::{AngleRule, Config};
use horton_msgs::{DriverStats, SafeCommand, SensorSample};
use horton_protocol::{
    CommandFrame, Decoder, DecoderStats, Hello, HostFrame, ModelFrame, PROTOCOL_VERSION_1,
    RobotFrame, SENSOR_MODEL_HELD_BIT, SensorFrame, write_wire_with_version,
};
use horton_safety::{SupervisorLimits, ThermalModel};
pub use trust::{Publisher, SafeSource, Verdict};

/// What the driver needs from the config, in the units it works in.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    pub protocol_version: u8,
    pub hold_ms: u16,
    pub period_ns: u64,
    pub keepalive_ns: u64,
    pub sensor_age_max_ns: u64,
    pub hello_timeout_ns: u64,
    /// Ask for a hello again this often while waiting for one.
    pub hello_retry_ns: u64,
    pub reconnect_backoff_ns: u64,
    pub clock_drift_max_ppm: f64,
    pub clock_jump_max_ns: u64,
    pub angle: AngleRule,
    /// Protocol 2's model frame is built from these (the supervisor's models
    /// as fitted and its limits) at the period the robot's hello states.
    pub onboard: Option<(
        Box<[ThermalModel; horton_msgs::SMA_COUNT]>,
        SupervisorLimits,
    )>,
}

fn ns(s: f64) -> u64 {
    (s * 1e9).round() as u64
}

impl Settings {
    pub fn from_config(c: &Config) -> Self {
        Self {
            protocol_version: c.robot.protocol_version,
            hold_ms: (c.supervisor.hold_s * 1000.0).round() as u16,
            period_ns: u64::from(c.robot.period_ms) * 1_000_000,
            keepalive_ns: ns(c.driver.keepalive_s),
            sensor_age_max_ns: ns(c.supervisor.sensor_age_max_s),
            hello_timeout_ns: ns(c.driver.hello_timeout_s),
            hello_retry_ns: 200_000_000,
            reconnect_backoff_ns: ns(c.driver.reconnect_backoff_s),
            clock_drift_max_ppm: c.driver.clock_drift_max_ppm,
            clock_jump_max_ns: ns(c.driver.clock_jump_max_s),
            angle: c.robot.angle,
            onboard: (c.robot.protocol_version > PROTOCOL_VERSION_1)
                .then(|| (Box::new(c.thermal_models()), c.supervisor_limits())),
        }
    }
}

/// The state of the serial link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Link {
    /// No port; open one at `retry_at_ns`.
    Closed { retry_at_ns: u64 },
    /// Port open, waiting for the robot's hello.
    Hello {
        deadline_ns: u64,
        next_request_ns: u64,
    },
    /// The robot said hello and matches the config.
    Up,
}

/// Something for the shell to say or do.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// The link is not up; the driver retries every backoff. Said once.
    Retrying(String),
    Connected {
        hold_ms: u16,
        period_ms: u16,
    },
    /// The robot does not match the config: exit 78, never retried.
    Refused(String),
    /// The connection ended (the port is closed); it reconnects after the backoff.
    LinkLost(String),
    /// An unasked hello: the robot rebooted.
    Rebooted,
    /// A `safe_cmd` publisher other than the launcher's supervisor (first sample).
    ForeignPublisher {
        publisher: Publisher,
        supervisor_pid: Option<u32>,
    },
}

/// What comes out of each call.
#[derive(Debug, Default)]
pub struct Outbox {
    /// Bytes for the port, in order.
    pub tx: Vec<u8>,
    /// Samples for `<ns>/sensor`, in order.
    pub samples: Vec<SensorSample>,
    pub events: Vec<Event>,
    /// Close the port (after sending `tx`).
    pub close_port: bool,
}

impl Outbox {
    pub fn clear(&mut self) {
        self.tx.clear();
        self.samples.clear();
        self.events.clear();
        self.close_port = false;
    }
}

/// Counts since start that `DriverStats` has no field for.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Robot clock faults (each ended its connection).
    pub clock_faults: u64,
    /// Frames whose age by the robot's clock was past `sensor_age_max_s`
    /// when they were decoded (they waited in a buffer).
    pub stale_on_arrival: u64,
    /// Safe commands from the supervisor refused because their sample had
    /// grown too old by the time they could be written.
    pub stale_at_write: u64,
    /// `safe_cmd` samples refused because another process published them.
    pub foreign_samples: u64,
    pub connections: u64,
}

#[derive(Debug)]
pub struct Driver {
    settings: Settings,
    link: Link,
    decoder: Decoder<RobotFrame>,
    decoder_totals: [u64; 4],
    clock: ClockMap,
    cycles: Cycles,
    source: SafeSource,
    pending: Option<SafeCommand>,
    seq: u64,
    cmd_seq: u32,
    last_write_ns: u64,
    said_retrying: bool,
    stats: DriverStats,
    counters: Counters,
    /// Protocol 2: the model frame of this connection, when it was last
    /// sent, and whether the robot has said it holds one.
    model: Option<Box<ModelFrame>>,
    model_sent_ns: u64,
    model_held: bool,
}

impl Driver {
    /// A driver that opens its port at once.
    pub fn new(settings: Settings) -> Self {
        let version = settings.protocol_version;
        Self {
            clock: ClockMap::new(settings.clock_drift_max_ppm, settings.clock_jump_max_ns),
            settings,
            link: Link::Closed { retry_at_ns: 0 },
            decoder: Decoder::with_version(version),
            decoder_totals: [0; 4],
            cycles: Cycles::default(),
            source: SafeSource::default(),
            pending: None,
            seq: 0,
            cmd_seq: 0,
            last_write_ns: 0,
            said_retrying: false,
            stats: DriverStats::default(),
            counters: Counters::default(),
            model: None,
            model_sent_ns: 0,
            model_held: false,
        }
    }

    /// Protocol 2: whether the robot's last sensor frame said it holds the
    /// model frame (its own bound armed; it drives nothing without it).
    pub fn robot_holds_model(&self) -> bool {
        self.model_held
    }

    pub fn link(&self) -> Link {
        self.link
    }
    pub fn settings(&self) -> &Settings {
        &self.settings
    }
    pub fn counters(&self) -> Counters {
        Counters {
            foreign_samples: self.source.refused_total,
            ..self.counters
        }
    }
    /// Sensor frames published and those not answered within a period.
    pub fn cycles(&self) -> (u64, u64) {
        (self.cycles.cycles_total, self.cycles.missed_total)
    }
    pub fn keepalive_total(&self) -> u64 {
        self.stats.keepalive_total
    }

    /// Whether the shell should open the port now.
    pub fn wants_port(&self, now_ns: u64) -> bool {
        matches!(self.link, Link::Closed { retry_at_ns } if now_ns >= retry_at_ns)
    }

    /// When the driver must next act without input.
    pub fn next_wake_ns(&self) -> u64 {
        match self.link {
            Link::Closed { retry_at_ns } => retry_at_ns,
            Link::Hello {
                deadline_ns,
                next_request_ns,
            } => deadline_ns.min(next_request_ns),
            Link::Up => self.last_write_ns + self.settings.keepalive_ns,
        }
    }

    /// The port could not be opened.
    pub fn on_open_failed(&mut self, now_ns: u64, why: String, out: &mut Outbox) {
        self.retry_later(now_ns, why, out);
    }

    /// The port is open (anything buffered before was discarded): ask for a hello.
    pub fn on_port_opened(&mut self, now_ns: u64, out: &mut Outbox) {
        self.decoder = Decoder::with_version(self.settings.protocol_version);
        self.link = Link::Hello {
            deadline_ns: now_ns + self.settings.hello_timeout_ns,
            next_request_ns: now_ns,
        };
        self.advance_to(now_ns, out);
    }

    /// Reading or writing the port failed: the connection is over.
    pub fn on_link_lost(&mut self, now_ns: u64, why: String, out: &mut Outbox) {
        if matches!(self.link, Link::Closed { .. }) {
            return;
        }
        self.end_connection(now_ns, out);
        out.events.push(Event::LinkLost(why));
        self.said_retrying = true;
    }

    /// Bytes read from the port at `now_ns`.
    pub fn on_bytes(&mut self, now_ns: u64, bytes: &[u8], out: &mut Outbox) {
        self.decoder.push(bytes);
        while let Some(frame) = self.decoder.next_frame() {
            match (self.link, frame) {
                (Link::Hello { .. }, RobotFrame::Hello(h)) => match self.check_hello(&h) {
                    Ok(()) => self.connect(now_ns, &h, out),
                    Err(why) => {
                        out.events.push(Event::Refused(why));
                        self.close(now_ns, out);
                        return;
                    }
                },
                (Link::Up, RobotFrame::Sensor(f)) => {
                    self.check_model_held(now_ns, &f, out);
                    if let Err(fault) = self.on_sensor(now_ns, &f, out) {
                        self.counters.clock_faults += 1;
                        self.write(HostFrame::Command(CommandFrame::zero(self.cmd_seq)), out);
                        self.end_connection(now_ns, out);
                        out.events.push(Event::LinkLost(format!(
                            "{fault}; zeros sent, starting the connection over"
                        )));
                        return;
                    }
                }
                (Link::Up, RobotFrame::Hello(h)) => {
                    if let Err(why) = self.check_hello(&h) {
                        self.end_connection(now_ns, out);
                        out.events
                            .push(Event::LinkLost(format!("the robot rebooted and {why}")));
                        return;
                    }
                    // Its clock starts again; samples before the reboot answer nothing.
                    self.clock.reset();
                    self.cycles.reset_connection();
                    out.events.push(Event::Rebooted);
                    // It lost its model frame with its RAM.
                    self.send_model(now_ns, out);
                }
                // Sensor frames before the hello, and anything while closed.
                _ => {}
            }
        }
    }

    /// Whether the shell should read the supervisor's pid (the launcher's
    /// run state) before judging a sample of `publisher_id`.
    pub fn supervisor_pid_due(&self, now_ns: u64, publisher_id: u128) -> bool {
        self.source.pid_due(now_ns, publisher_id)
    }

    pub fn set_supervisor_pid(&mut self, now_ns: u64, pid: Option<u32>) {
        self.source.set_supervisor_pid(now_ns, pid);
    }

    /// A `safe_cmd` sample (they come oldest first). Only the launcher's
    /// supervisor's count; the newest of those is written by `advance_to`.
    pub fn on_safe_cmd(&mut self, cmd: SafeCommand, publisher: Publisher, out: &mut Outbox) {
        match self.source.judge(publisher) {
            Verdict::Obey => {
                if self.link == Link::Up {
                    self.pending = Some(cmd);
                }
            }
            Verdict::Refuse { first } => {
                if first {
                    out.events.push(Event::ForeignPublisher {
                        publisher,
                        supervisor_pid: self.source.supervisor_pid(),
                    });
                }
            }
        }
    }

    /// Everything due at `now_ns`: hello requests and timeouts, the pending
    /// safe command, the keep-alive zero.
    pub fn advance_to(&mut self, now_ns: u64, out: &mut Outbox) {
        match self.link {
            Link::Closed { .. } => {}
            Link::Hello {
                deadline_ns,
                next_request_ns,
            } => {
                if now_ns >= deadline_ns {
                    if let Some(v) = self.decoder.stats().last_bad_version {
                        out.events.push(Event::Refused(version_refusal(
                            v,
                            self.settings.protocol_version,
                        )));
                        self.close(now_ns, out);
                    } else {
                        let why = format!(
                            "no hello from the robot within {:.1} s",
                            self.settings.hello_timeout_ns as f64 / 1e9
                        );
                        self.retry_later(now_ns, why, out);
                    }
                } else if now_ns >= next_request_ns {
                    self.write(HostFrame::HelloRequest, out);
                    self.link = Link::Hello {
                        deadline_ns,
                        next_request_ns: now_ns + self.settings.hello_retry_ns,
                    };
                }
            }
            Link::Up => {
                let s = &self.settings;
                if let Some(cmd) = self.pending.take() {
                    match self.cycles.accept(
                        cmd.sensor_seq,
                        now_ns,
                        s.sensor_age_max_ns,
                        s.period_ns,
                    ) {
                        Ok(()) => {
                            let frame = CommandFrame::from_duty(self.cmd_seq, &cmd.duty);
                            self.write(HostFrame::Command(frame), out);
                            self.last_write_ns = now_ns;
                        }
                        Err(Refusal::Stale) => self.counters.stale_at_write += 1,
                        Err(Refusal::AlreadyAnswered | Refusal::Unknown) => {}
                    }
                }
                if now_ns >= self.last_write_ns + self.settings.keepalive_ns {
                    self.write(HostFrame::Command(CommandFrame::zero(self.cmd_seq)), out);
                    self.last_write_ns = now_ns;
                    self.stats.keepalive_total += 1;
                }
                self.cycles
                    .count_unanswered(now_ns, self.settings.period_ns);
            }
        }
    }

    /// Stopping: the last thing the robot hears from us is zero.
    pub fn on_stop(&mut self, out: &mut Outbox) {
        if self.link == Link::Up {
            self.write(HostFrame::Command(CommandFrame::zero(self.cmd_seq)), out);
        }
    }

    /// The statistics of the window since the last call, stamped `now_ns`.
    pub fn stats(&mut self, now_ns: u64) -> DriverStats {
        let (n, [p50, p99, p999, max]) = self.cycles.take_window();
        let current = decoder_counts(&self.decoder.stats());
        let s = &mut self.stats;
        s.stamp_ns = now_ns;
        s.window_cycles = n as u64;
        (
            s.latency_p50_ns,
            s.latency_p99_ns,
            s.latency_p999_ns,
            s.latency_max_ns,
        ) = (p50, p99, p999, max);
        s.cycles_total = self.cycles.cycles_total;
        s.missed_total = self.cycles.missed_total;
        s.frames_ok_total = self.decoder_totals[0] + current[0];
        s.bad_crc_total = self.decoder_totals[1] + current[1];
        s.malformed_total = self.decoder_totals[2] + current[2];
        s.dropped_bytes_total = self.decoder_totals[3] + current[3];
        s.link_up = u32::from(self.link == Link::Up);
        let out = *s;
        s.seq += 1;
        out
    }

    fn on_sensor(
        &mut self,
        now_ns: u64,
        f: &SensorFrame,
        out: &mut Outbox,
    ) -> Result<(), ClockFault> {
        let (stamp_ns, mcu_time_us) = self.clock.stamp(f.mcu_time_us, now_ns)?;
        if now_ns - stamp_ns > self.settings.sensor_age_max_ns {
            self.counters.stale_on_arrival += 1;
        }
        let angle = self.settings.angle;
        let alpha = f.alpha_deg();
        out.samples.push(SensorSample {
            seq: self.seq,
            stamp_ns,
            mcu_time_us,
            temperature_c: f.temperature_c(),
            angle_deg: std::array::from_fn(|j| angle.theta_deg(f64::from(alpha[j])) as f32),
            valid: f.sample_valid_bits(),
            mcu_seq: f.seq,
            _pad: 0,
        });
        self.cycles.on_sample(self.seq, now_ns, stamp_ns);
        self.seq += 1;
        Ok(())
    }

    fn check_hello(&self, h: &Hello) -> Result<(), String> {
        let s = &self.settings;
        if h.protocol_version != s.protocol_version {
            return Err(version_refusal(h.protocol_version, s.protocol_version));
        }
        if usize::from(h.sma_count) != horton_msgs::SMA_COUNT
            || usize::from(h.limb_count) != horton_msgs::LIMB_COUNT
        {
            return Err(format!(
                "the robot has {} wires and {} limbs; this stack drives {} and {}",
                h.sma_count,
                h.limb_count,
                horton_msgs::SMA_COUNT,
                horton_msgs::LIMB_COUNT
            ));
        }
        if h.hold_ms != s.hold_ms {
            return Err(format!(
                "the robot holds a command for {} ms but the config's supervisor.hold_s says {} ms; \
                 the safety bound assumes the config's value, so fix one of them",
                h.hold_ms, s.hold_ms
            ));
        }
        Ok(())
    }

    fn connect(&mut self, now_ns: u64, h: &Hello, out: &mut Outbox) {
        if let Some((models, limits)) = &self.settings.onboard {
            let Some(frame) = ModelFrame::from_supervisor(models, limits, h.period_ms) else {
                out.events.push(Event::Refused(format!(
                    "cannot build protocol 2's model frame for a {} ms period from the \
                     supervisor's models (a wire model has no first-order reading, or a \
                     number is not finite)",
                    h.period_ms
                )));
                self.close(now_ns, out);
                return;
            };
            self.model = Some(Box::new(frame));
        }
        self.link = Link::Up;
        self.clock.reset();
        self.cycles.reset_connection();
        self.pending = None;
        self.last_write_ns = now_ns;
        self.counters.connections += 1;
        out.events.push(Event::Connected {
            hold_ms: h.hold_ms,
            period_ms: h.period_ms,
        });
        self.model_held = false;
        self.send_model(now_ns, out);
    }

    /// Protocol 2: the model frame, right after the hello and whenever the
    /// robot says it lacks one (rebooted, or the frame was lost), at most
    /// once per hello retry interval.
    fn send_model(&mut self, now_ns: u64, out: &mut Outbox) {
        if let Some(m) = self.model.clone() {
            self.write(HostFrame::Model(m), out);
            self.model_sent_ns = now_ns;
        }
    }

    fn check_model_held(&mut self, now_ns: u64, f: &SensorFrame, out: &mut Outbox) {
        if self.model.is_none() {
            return;
        }
        self.model_held = f.valid & SENSOR_MODEL_HELD_BIT != 0;
        if !self.model_held && now_ns >= self.model_sent_ns + self.settings.hello_retry_ns {
            self.send_model(now_ns, out);
        }
    }

    fn write(&mut self, frame: HostFrame, out: &mut Outbox) {
        write_wire_with_version(&frame, self.settings.protocol_version, &mut out.tx);
        if matches!(frame, HostFrame::Command(_)) {
            self.cmd_seq = self.cmd_seq.wrapping_add(1);
        }
    }

    fn retry_later(&mut self, now_ns: u64, why: String, out: &mut Outbox) {
        if !self.said_retrying {
            out.events.push(Event::Retrying(why));
            self.said_retrying = true;
        }
        self.close(now_ns, out);
    }

    /// Closes the port and schedules the next attempt.
    fn close(&mut self, now_ns: u64, out: &mut Outbox) {
        if !matches!(self.link, Link::Closed { .. }) {
            out.close_port = true;
        }
        for (total, n) in self
            .decoder_totals
            .iter_mut()
            .zip(decoder_counts(&self.decoder.stats()))
        {
            *total += n;
        }
        self.decoder = Decoder::new();
        self.link = Link::Closed {
            retry_at_ns: now_ns + self.settings.reconnect_backoff_ns,
        };
    }

    fn end_connection(&mut self, now_ns: u64, out: &mut Outbox) {
        self.pending = None;
        self.cycles.reset_connection();
        self.clock.reset();
        self.close(now_ns, out);
    }
}

/// Why a robot of protocol `robot` is refused by a config of `config`.
fn version_refusal(robot: u8, config: u8) -> String {
    let hint = match (robot, config) {
        (1, 2) => {
            "; it has no onboard bound (protocol 2's model frame): update its firmware, or set \
             robot.protocol_version = 1 to drive it with the supervisor alone"
        }
        (2, 1) => "; set robot.protocol_version = 2 (it then gets the model frame)",
        _ => "",
    };
    format!("the robot speaks protocol version {robot}, the config expects {config}{hint}")
}

/// frames ok, bad CRC, malformed (incl. oversize and bad version), dropped bytes.
fn decoder_counts(d: &DecoderStats) -> [u64; 4] {
    [
        d.frames_ok,
        d.bad_crc,
        d.malformed + d.oversize + d.bad_version,
        d.dropped_bytes,
    ]
}
