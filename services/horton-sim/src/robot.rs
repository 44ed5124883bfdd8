//! The robot as firmware would behave, around the true plant. Pure: the
//! shell passes in the time (CLOCK_MONOTONIC ns) and the bytes that came,
//! and sends the bytes and writes the truth rows that come out.
//!
//! Timed events, processed in time order by [`Robot::advance_to`]:
//! - a host frame arriving: its last byte is through the robot's UART (bytes
//!   read from the pty take their wire time at `robot.baud`, queued behind
//!   each other, plus the USB latency; see [`crate::serial`]);
//! - a delayed command falling due (the `command_delay_max_s` fault);
//! - a plant step boundary every `step_ns`: the hold check, then a truth row;
//! - a sensor frame every `period_ns`, sampled and stamped at its own
//!   instant and handed to the UART then;
//! - bytes reaching the host: the last byte of a frame the robot sent, one
//!   wire time (plus latency) after the UART could start it.
//!
//! Between events the plant integrates the duty it holds, exactly; a command
//! is applied at the instant it has arrived (or falls due), mid-step, so a
//! command that comes late heats for exactly as long as it is really held,
//! and the hold timer starts then. The shell need not wake at every event:
//! see [`Robot::next_wake_ns`].

use horton_msgs::SMA_COUNT;
use horton_plant::{Plant, PlantParams, PlantParamsError, Sensors};
use std::collections::VecDeque;

use horton_protocol::{
    CommandFrame, DELIMITER, Decoder, DecoderStats, HostFrame, RobotFrame,
    SENSOR_FRAME_MAX_WIRE_BYTES, SENSOR_MODEL_HELD_BIT, SensorFrame, counts_to_duty,
    write_wire_with_version,
};

use crate::faults::{
    CommandDelay, LineFaultCounts, LineFaults, STREAM_DELAY, STREAM_RX, STREAM_RX_LATENCY,
    STREAM_TX, STREAM_TX_LATENCY, SensorFaults,
};
use crate::hold::HoldTimer;
use crate::onboard::OnboardGate;
use crate::params::RobotSettings;
use crate::serial::SerialLine;
use crate::truth::TruthRow;

/// A previous run's last truth row older than this is not resumed: after a
/// minute unpowered every wire is at ambient and every limb at rest anyway.
pub const RESUME_MAX_GAP_NS: u64 = 60_000_000_000;

/// What the robot emits while it advances.
#[derive(Debug, Default)]
pub struct Outbox {
    /// Bytes that have reached the host by the time advanced to, in order
    /// (faults already applied): the shell writes them to the pty at once.
    pub tx: Vec<u8>,
    /// One row per plant step boundary passed.
    pub rows: Vec<TruthRow>,
}

impl Outbox {
    pub fn clear(&mut self) {
        self.tx.clear();
        self.rows.clear();
    }
}

/// What the robot did so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RobotCounters {
    pub hellos_sent: u64,
    pub sensor_frames: u64,
    /// Frames not sent because the robot fell behind by more than a period,
    /// or its UART was still a period behind (a firmware sends the next one,
    /// not a burst).
    pub sensor_frames_skipped: u64,
    pub commands_applied: u64,
    /// Times the hold zeroed a non-zero duty.
    pub hold_expiries: u64,
    /// Chunks to the host delayed by a `[[sim.faults.hold_back]]` window.
    pub frames_held_back: u64,
}

#[derive(Debug)]
pub struct Robot {
    settings: RobotSettings,
    plant: Plant,
    sensors: Sensors,
    sensor_faults: SensorFaults,
    tx_line: LineFaults,
    rx_line: LineFaults,
    delay: CommandDelay,
    /// The robot's UART toward the host, and the host's toward the robot.
    tx_serial: SerialLine,
    rx_serial: SerialLine,
    /// Bytes handed to the UART, not yet at the host, and where each chunk
    /// ends with its delivery instant.
    tx_pending: VecDeque<u8>,
    tx_chunks: VecDeque<(u64, usize)>,
    /// Host frames decoded from bytes read, with the instant their last byte
    /// reaches the robot.
    rx_in_flight: VecDeque<(u64, HostFrame)>,
    /// The least time a sensor frame takes from its stamp to the host.
    sensor_wire_ns: u64,
    boot_at_ns: u64,
    hold: HoldTimer,
    decoder: Decoder<HostFrame>,
    /// Protocol 2's own bound (crate::onboard).
    gate: OnboardGate,
    /// The duty in force, in counts (never above the gate's caps).
    applied_counts: [u16; SMA_COUNT],
    duty: [f32; SMA_COUNT],
    /// The plant is integrated up to here.
    plant_ns: u64,
    next_step_ns: u64,
    next_sensor_ns: u64,
    seq: u32,
    counters: RobotCounters,
    resumed_gap_ns: Option<u64>,
    frame: Vec<u8>,
    scratch: Vec<u8>,
    rx: Vec<u8>,
}

impl Robot {
    /// A robot booting at `start_ns`, every output off. With `resume` (the
    /// last truth row of a simulator that ran before), the plant starts from
    /// that row's state, cooled at zero duty over the gap, as a real robot's
    /// wires would be after its controller rebooted.
    pub fn new(
        params: PlantParams,
        settings: RobotSettings,
        start_ns: u64,
        resume: Option<TruthRow>,
    ) -> Result<Self, PlantParamsError> {
        let mut plant = Plant::new(params)?;
        let mut plant_ns = start_ns;
        let mut resumed_gap_ns = None;
        if let Some(row) = resume {
            let gap = start_ns.checked_sub(row.mono_ns);
            if let Some(gap) = gap.filter(|&g| g <= RESUME_MAX_GAP_NS) {
                plant.set_temps_c(row.temps_c);
                plant.set_angles_deg(row.angles_deg);
                plant_ns = row.mono_ns;
                resumed_gap_ns = Some(gap);
            }
        }
        let s = &settings;
        let mut robot = Self {
            sensors: Sensors::new(s.sensors),
            sensor_faults: SensorFaults::new(s.sensor_faults.clone(), s.out_of_range_c),
            tx_line: LineFaults::new(s.bit_flip_rate, s.garbage_rate, s.seed, STREAM_TX),
            rx_line: LineFaults::new(s.bit_flip_rate, s.garbage_rate, s.seed, STREAM_RX),
            delay: CommandDelay::new(s.command_delay_max_ns, s.seed, STREAM_DELAY),
            tx_serial: SerialLine::new(s.link, s.seed, STREAM_TX_LATENCY),
            rx_serial: SerialLine::new(s.link, s.seed, STREAM_RX_LATENCY),
            tx_pending: VecDeque::new(),
            tx_chunks: VecDeque::new(),
            rx_in_flight: VecDeque::new(),
            sensor_wire_ns: s.link.wire_ns(SENSOR_FRAME_MAX_WIRE_BYTES),
            boot_at_ns: start_ns,
            hold: HoldTimer::new(s.hold_ns()),
            decoder: Decoder::with_version(s.hello.protocol_version),
            gate: OnboardGate::new(s.hello.protocol_version),
            applied_counts: [0; SMA_COUNT],
            duty: [0.0; SMA_COUNT],
            plant_ns,
            next_step_ns: start_ns,
            next_sensor_ns: start_ns,
            seq: 0,
            counters: RobotCounters::default(),
            resumed_gap_ns,
            frame: Vec::new(),
            scratch: Vec::new(),
            rx: Vec::new(),
            plant,
            settings,
        };
        robot.integrate_to(start_ns);
        Ok(robot)
    }

    /// What firmware does at reset: an idle delimiter (ends whatever the
    /// host had buffered), then a hello; what of it has reached the host at
    /// the boot instant goes to `out` (all of it without serial timing).
    pub fn boot(&mut self, out: &mut Outbox) {
        let t = self.boot_at_ns;
        self.frame.clear();
        self.frame.push(DELIMITER);
        self.queue_tx(t, self.frame.len());
        self.send_hello(t);
        self.deliver_tx(t, out);
    }

    /// Processes every timed event up to and including `now_ns`.
    pub fn advance_to(&mut self, now_ns: u64, out: &mut Outbox) {
        loop {
            let rx_due = self.rx_in_flight.front().map_or(u64::MAX, |&(t, _)| t);
            let cmd_due = self.delay.next_due_ns().unwrap_or(u64::MAX);
            let tx_due = self.tx_chunks.front().map_or(u64::MAX, |&(t, _)| t);
            let t = rx_due
                .min(cmd_due)
                .min(self.next_step_ns)
                .min(self.next_sensor_ns)
                .min(tx_due);
            if t > now_ns {
                break;
            }
            self.integrate_to(t);
            if rx_due == t {
                let (_, frame) = self.rx_in_flight.pop_front().expect("the head is due");
                match frame {
                    HostFrame::HelloRequest => self.send_hello(t),
                    HostFrame::Command(cmd) => {
                        self.delay.push(t, cmd);
                    }
                    HostFrame::Model(m) => {
                        self.gate.take_model(*m);
                        let cut = self.gate.cut(t, self.applied_counts);
                        if cut != self.applied_counts {
                            self.set_counts(cut, t);
                        }
                    }
                }
            } else if cmd_due == t {
                let (_, cmd) = self.delay.pop_due(t).expect("the head is due");
                self.apply(t, &cmd);
            } else if self.next_step_ns == t {
                self.step_boundary(t, out);
                self.next_step_ns += self.settings.step_ns;
            } else if self.next_sensor_ns == t {
                let late = now_ns >= t + self.settings.period_ns + self.sensor_wire_ns;
                let backlog = self.tx_serial.busy_until_ns() >= t + self.settings.period_ns;
                if late || backlog {
                    self.counters.sensor_frames_skipped += 1;
                } else {
                    self.send_sensor_frame(t);
                }
                self.next_sensor_ns += self.settings.period_ns;
            } else {
                self.deliver_tx(t, out);
            }
        }
    }

    /// Bytes read from the line at `now_ns` (after the events up to it).
    /// They enter the robot's UART now, as if the host had just written
    /// them; each frame in them arrives when its delimiter is through.
    pub fn receive(&mut self, now_ns: u64, bytes: &[u8], out: &mut Outbox) {
        self.advance_to(now_ns, out);
        self.integrate_to(now_ns);
        self.rx.clear();
        self.rx_line.receive(bytes, &mut self.rx);
        let mut from = 0;
        while from < self.rx.len() {
            let end = self.rx[from..]
                .iter()
                .position(|&b| b == DELIMITER)
                .map_or(self.rx.len(), |at| from + at + 1);
            let due = self.rx_serial.deliver_at(now_ns, end - from);
            self.decoder.push(&self.rx[from..end]);
            while let Some(frame) = self.decoder.next_frame() {
                self.rx_in_flight.push_back((due, frame));
            }
            from = end;
        }
        // Without serial timing or latency, frames arrive now.
        self.advance_to(now_ns, out);
    }

    /// When the next timed event is due (a frame arriving at either end, a
    /// step boundary, a sensor frame or a delayed command).
    pub fn next_event_ns(&self) -> u64 {
        let cmd = self.delay.next_due_ns().unwrap_or(u64::MAX);
        let rx = self.rx_in_flight.front().map_or(u64::MAX, |&(t, _)| t);
        let tx = self.tx_chunks.front().map_or(u64::MAX, |&(t, _)| t);
        self.next_step_ns
            .min(self.next_sensor_ns)
            .min(cmd)
            .min(rx)
            .min(tx)
    }

    /// When the robot must next act where the outside can see it: bytes
    /// reaching the host (the next frame in the UART, or the next sensor
    /// frame, which cannot reach it before its wire time), or a hello
    /// request arriving (it is answered). Steps, hold expiries, commands
    /// arriving and delayed commands in between fall on the same instants
    /// whether [`advance_to`](Self::advance_to) runs at each of them or once
    /// at this wake-up (nothing else can reach the robot meanwhile: bytes
    /// read wake the shell, which calls [`receive`](Self::receive) at their
    /// reading). So the shell sleeps until this instant or until bytes come,
    /// not every step: on this kind of machine a 1 kHz wake-up alone costs
    /// ~10% of a core.
    pub fn next_wake_ns(&self) -> u64 {
        let tx = self.tx_chunks.front().map_or(u64::MAX, |&(t, _)| t);
        let hello = self
            .rx_in_flight
            .iter()
            .find(|(_, f)| matches!(f, HostFrame::HelloRequest))
            .map_or(u64::MAX, |&(t, _)| t);
        (self.next_sensor_ns + self.sensor_wire_ns)
            .min(tx)
            .min(hello)
    }

    /// Protocol 2's own bound: (model frames taken, duties cut, lapses
    /// that zeroed a duty), and whether a model frame is held.
    pub fn onboard_counts(&self) -> ((u64, u64, u64), bool) {
        (self.gate.counts(), self.gate.holds_model())
    }

    pub fn decoder_stats(&self) -> DecoderStats {
        self.decoder.stats()
    }
    /// The protocol version this robot speaks (its hello says it).
    pub fn protocol_version(&self) -> u8 {
        self.settings.hello.protocol_version
    }
    pub fn counters(&self) -> RobotCounters {
        self.counters
    }
    /// Faults injected on the bytes sent and on the bytes received.
    pub fn line_fault_counts(&self) -> (LineFaultCounts, LineFaultCounts) {
        (self.tx_line.counts(), self.rx_line.counts())
    }
    pub fn delayed_commands(&self) -> u64 {
        self.delay.delayed()
    }
    /// Frames (or chunks) held back by the USB latency: (to the host, to the robot).
    pub fn latency_delayed(&self) -> (u64, u64) {
        (self.tx_serial.delayed(), self.rx_serial.delayed())
    }
    /// Bytes in the robot's UART not yet at the host.
    pub fn tx_pending_bytes(&self) -> usize {
        self.tx_pending.len()
    }
    pub fn plant(&self) -> &Plant {
        &self.plant
    }
    /// The duty held now.
    pub fn duty(&self) -> [f32; SMA_COUNT] {
        self.duty
    }
    /// How long the previous simulator had been gone, if its state was resumed.
    pub fn resumed_gap_ns(&self) -> Option<u64> {
        self.resumed_gap_ns
    }

    fn time_s(&self, ns: u64) -> f64 {
        (i128::from(ns) - i128::from(self.settings.run_start_ns)) as f64 * 1e-9
    }

    fn integrate_to(&mut self, t_ns: u64) {
        if t_ns > self.plant_ns {
            let dt_s = (t_ns - self.plant_ns) as f64 * 1e-9;
            let t_s = self.time_s(self.plant_ns);
            self.plant.step(&self.duty, dt_s, t_s);
            self.plant_ns = t_ns;
        }
    }

    fn set_duty(&mut self, duty: [f32; SMA_COUNT], t_ns: u64) {
        self.duty = duty;
        // A zero-length step only records the duty as the applied one.
        let t_s = self.time_s(t_ns);
        self.plant.step(&self.duty, 0.0, t_s);
    }

    /// The duty in force, in counts (what the firmware's timers hold).
    fn set_counts(&mut self, counts: [u16; SMA_COUNT], t_ns: u64) {
        self.applied_counts = counts;
        self.set_duty(counts.map(counts_to_duty), t_ns);
    }

    fn apply(&mut self, t_ns: u64, cmd: &CommandFrame) {
        let counts = self.gate.cut(t_ns, cmd.duty_counts);
        self.set_counts(counts, t_ns);
        self.hold.refresh(t_ns);
        self.counters.commands_applied += 1;
    }

    fn step_boundary(&mut self, t_ns: u64, out: &mut Outbox) {
        let step = self.settings.step_ns;
        let live = self.duty != [0.0; SMA_COUNT];
        if self.hold.must_zero(t_ns, step) && live {
            self.set_counts([0; SMA_COUNT], t_ns);
            self.counters.hold_expiries += 1;
        } else if self.gate.must_zero(t_ns, step) && live {
            self.set_counts([0; SMA_COUNT], t_ns);
            self.gate.count_expiry();
        }
        out.rows.push(TruthRow {
            mono_ns: t_ns,
            time_s: self.time_s(t_ns),
            temps_c: self.plant.temps_c(),
            duty: self.plant.applied_duty(),
            angles_deg: self.plant.angles_deg(),
        });
    }

    fn send_sensor_frame(&mut self, t_ns: u64) {
        let t_s = self.time_s(t_ns);
        let conditions = self.sensor_faults.conditions(t_s);
        let m = self.sensors.measure_with(&self.plant, &conditions);
        let mut temps_c = m.temperature_c;
        self.sensor_faults.apply(t_s, &mut temps_c);
        // micros() since boot, wrapping as on the Mega.
        let mcu_time_us = (t_ns.saturating_sub(self.settings.boot_ns) / 1000) as u32;
        let mut frame = SensorFrame::from_readings(
            self.seq,
            mcu_time_us,
            &temps_c.map(|t| t as f32),
            &m.tip_angle_deg.map(|a| a as f32),
        );
        if self.gate.holds_model() {
            frame.valid |= SENSOR_MODEL_HELD_BIT;
        }
        // The robot's own bound from this reading: the duty in force comes
        // down to it at once.
        self.gate.on_reading(t_ns, &frame);
        let cut = self.gate.cut(t_ns, self.applied_counts);
        if cut != self.applied_counts {
            self.set_counts(cut, t_ns);
        }
        self.seq = self.seq.wrapping_add(1);
        self.counters.sensor_frames += 1;
        self.send(t_ns, &RobotFrame::Sensor(frame));
    }

    fn send_hello(&mut self, t_ns: u64) {
        self.counters.hellos_sent += 1;
        self.send(t_ns, &RobotFrame::Hello(self.settings.hello));
    }

    /// Hands a frame to the UART at `t_ns` (line faults applied on the way).
    fn send(&mut self, t_ns: u64, frame: &RobotFrame) {
        self.scratch.clear();
        write_wire_with_version(
            frame,
            self.settings.hello.protocol_version,
            &mut self.scratch,
        );
        self.frame.clear();
        self.tx_line.send_frame(&self.scratch, &mut self.frame);
        self.queue_tx(t_ns, self.frame.len());
    }

    /// Queues the first `len` bytes of `self.frame`, ready at `t_ns`.
    fn queue_tx(&mut self, t_ns: u64, len: usize) {
        let on_time = self.tx_serial.deliver_at(t_ns, len);
        let due = self.held_back(on_time);
        self.tx_pending.extend(&self.frame[..len]);
        self.tx_chunks.push_back((due, len));
    }

    /// A delivery falling due inside a hold-back window waits for its end
    /// (order is kept: every later chunk is due later still).
    fn held_back(&mut self, due_ns: u64) -> u64 {
        let run_ns = due_ns.saturating_sub(self.settings.run_start_ns);
        match self
            .settings
            .hold_back_ns
            .iter()
            .find(|&&(start, end)| (start..end).contains(&run_ns))
        {
            Some(&(_, end)) => {
                self.counters.frames_held_back += 1;
                self.settings.run_start_ns + end
            }
            None => due_ns,
        }
    }

    /// Moves every chunk that has reached the host by `t_ns` to `out`.
    fn deliver_tx(&mut self, t_ns: u64, out: &mut Outbox) {
        while let Some(&(due, len)) = self.tx_chunks.front() {
            if due > t_ns {
                break;
            }
            self.tx_chunks.pop_front();
            out.tx.extend(self.tx_pending.drain(..len));
        }
    }
}
