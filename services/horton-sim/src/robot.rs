//! The robot as firmware would behave, around the true plant. Pure: the
//! shell passes in the time (CLOCK_MONOTONIC ns) and the bytes that came,
//! and sends the bytes and writes the truth rows that come out.
//!
//! Timed events, processed in time order by [`Robot::advance_to`]:
//! - a plant step boundary every `step_ns`: the hold check, then a truth row;
//! - a sensor frame every `period_ns`, sampled at its own instant;
//! - a delayed command falling due.
//!
//! Between events the plant integrates the duty it holds, exactly; a command
//! is applied at the instant it is received (or falls due), mid-step, so a
//! command that comes late heats for exactly as long as it is really held.
//! The shell need not wake at every event: see [`Robot::next_wake_ns`].

use horton_msgs::SMA_COUNT;
use horton_plant::{Plant, PlantParams, PlantParamsError, Sensors};
use horton_protocol::{
    CommandFrame, DELIMITER, Decoder, DecoderStats, HostFrame, RobotFrame, SensorFrame, WireFrame,
};

use crate::faults::{
    CommandDelay, LineFaultCounts, LineFaults, STREAM_DELAY, STREAM_RX, STREAM_TX, SensorFaults,
};
use crate::hold::HoldTimer;
use crate::params::RobotSettings;
use crate::truth::TruthRow;

/// A previous run's last truth row older than this is not resumed: after a
/// minute unpowered every wire is at ambient and every limb at rest anyway.
pub const RESUME_MAX_GAP_NS: u64 = 60_000_000_000;

/// What the robot emits while it advances.
#[derive(Debug, Default)]
pub struct Outbox {
    /// Bytes for the line, in order (faults already applied).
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
    /// Frames not sent because the robot fell behind by more than a period
    /// (a firmware sends the next one, not a burst).
    pub sensor_frames_skipped: u64,
    pub commands_applied: u64,
    /// Times the hold zeroed a non-zero duty.
    pub hold_expiries: u64,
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
    hold: HoldTimer,
    decoder: Decoder<HostFrame>,
    duty: [f32; SMA_COUNT],
    /// The plant is integrated up to here.
    plant_ns: u64,
    next_step_ns: u64,
    next_sensor_ns: u64,
    seq: u32,
    counters: RobotCounters,
    resumed_gap_ns: Option<u64>,
    frame: Vec<u8>,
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
            sensors: Sensors::new(s.noise),
            sensor_faults: SensorFaults::new(s.sensor_faults.clone(), s.out_of_range_c),
            tx_line: LineFaults::new(s.bit_flip_rate, s.garbage_rate, s.seed, STREAM_TX),
            rx_line: LineFaults::new(s.bit_flip_rate, s.garbage_rate, s.seed, STREAM_RX),
            delay: CommandDelay::new(s.command_delay_max_ns, s.seed, STREAM_DELAY),
            hold: HoldTimer::new(s.hold_ns()),
            decoder: Decoder::new(),
            duty: [0.0; SMA_COUNT],
            plant_ns,
            next_step_ns: start_ns,
            next_sensor_ns: start_ns,
            seq: 0,
            counters: RobotCounters::default(),
            resumed_gap_ns,
            frame: Vec::new(),
            rx: Vec::new(),
            plant,
            settings,
        };
        robot.integrate_to(start_ns);
        Ok(robot)
    }

    /// What firmware does at reset: an idle delimiter (ends whatever the
    /// host had buffered), then a hello.
    pub fn boot(&mut self, out: &mut Outbox) {
        out.tx.push(DELIMITER);
        self.send_hello(out);
    }

    /// Processes every timed event up to and including `now_ns`.
    pub fn advance_to(&mut self, now_ns: u64, out: &mut Outbox) {
        loop {
            let cmd_due = self.delay.next_due_ns().unwrap_or(u64::MAX);
            let t = cmd_due.min(self.next_step_ns).min(self.next_sensor_ns);
            if t > now_ns {
                break;
            }
            self.integrate_to(t);
            if cmd_due == t {
                let (_, cmd) = self.delay.pop_due(t).expect("the head is due");
                self.apply(t, &cmd);
            } else if self.next_step_ns == t {
                self.step_boundary(t, out);
                self.next_step_ns += self.settings.step_ns;
            } else {
                if now_ns >= t + self.settings.period_ns {
                    self.counters.sensor_frames_skipped += 1;
                } else {
                    self.send_sensor_frame(t, out);
                }
                self.next_sensor_ns += self.settings.period_ns;
            }
        }
    }

    /// Bytes read from the line at `now_ns` (after the events up to it).
    pub fn receive(&mut self, now_ns: u64, bytes: &[u8], out: &mut Outbox) {
        self.advance_to(now_ns, out);
        self.integrate_to(now_ns);
        self.rx.clear();
        self.rx_line.receive(bytes, &mut self.rx);
        self.decoder.push(&self.rx);
        while let Some(frame) = self.decoder.next_frame() {
            match frame {
                HostFrame::HelloRequest => self.send_hello(out),
                HostFrame::Command(cmd) => {
                    self.delay.push(now_ns, cmd);
                }
            }
        }
        // Commands without a delay are due now.
        self.advance_to(now_ns, out);
    }

    /// When the next timed event is due (a step boundary, a sensor frame or
    /// a delayed command).
    pub fn next_event_ns(&self) -> u64 {
        let cmd = self.delay.next_due_ns().unwrap_or(u64::MAX);
        self.next_step_ns.min(self.next_sensor_ns).min(cmd)
    }

    /// When the robot must next act where the outside can see it: its next
    /// sensor frame. Steps, hold expiries and delayed commands in between
    /// fall on the same instants whether [`advance_to`](Self::advance_to)
    /// runs at each of them or once at this wake-up (nothing else can reach
    /// the robot meanwhile: bytes arriving wake the shell, which calls
    /// [`receive`](Self::receive) at their arrival). So the shell sleeps
    /// until this instant or until bytes come, not every step: on this kind
    /// of machine a 1 kHz wake-up alone costs ~10% of a core.
    pub fn next_wake_ns(&self) -> u64 {
        self.next_sensor_ns
    }

    pub fn decoder_stats(&self) -> DecoderStats {
        self.decoder.stats()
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

    fn apply(&mut self, t_ns: u64, cmd: &CommandFrame) {
        self.set_duty(cmd.duty(), t_ns);
        self.hold.refresh(t_ns);
        self.counters.commands_applied += 1;
    }

    fn step_boundary(&mut self, t_ns: u64, out: &mut Outbox) {
        if self.hold.must_zero(t_ns, self.settings.step_ns) && self.duty != [0.0; SMA_COUNT] {
            self.set_duty([0.0; SMA_COUNT], t_ns);
            self.counters.hold_expiries += 1;
        }
        out.rows.push(TruthRow {
            mono_ns: t_ns,
            time_s: self.time_s(t_ns),
            temps_c: self.plant.temps_c(),
            duty: self.plant.applied_duty(),
            angles_deg: self.plant.angles_deg(),
        });
    }

    fn send_sensor_frame(&mut self, t_ns: u64, out: &mut Outbox) {
        let m = self.sensors.measure(&self.plant);
        let mut temps_c = m.temperature_c;
        let t_s = self.time_s(t_ns);
        self.sensor_faults.apply(t_s, &mut temps_c);
        // micros() since boot, wrapping as on the Mega.
        let mcu_time_us = (t_ns.saturating_sub(self.settings.boot_ns) / 1000) as u32;
        let frame = SensorFrame::from_readings(
            self.seq,
            mcu_time_us,
            &temps_c.map(|t| t as f32),
            &m.tip_angle_deg.map(|a| a as f32),
        );
        self.seq = self.seq.wrapping_add(1);
        self.counters.sensor_frames += 1;
        self.send(&RobotFrame::Sensor(frame), out);
    }

    fn send_hello(&mut self, out: &mut Outbox) {
        self.counters.hellos_sent += 1;
        self.send(&RobotFrame::Hello(self.settings.hello), out);
    }

    fn send(&mut self, frame: &RobotFrame, out: &mut Outbox) {
        self.frame.clear();
        frame.write_wire(&mut self.frame);
        self.tx_line.send_frame(&self.frame, &mut out.tx);
    }
}
