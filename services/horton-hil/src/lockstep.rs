//! horton-hil on the lockstep clock (`horton up --lockstep` with
//! `robot.port = "simavr"`, docs/ARCHITECTURE.md section 11): the MCU's
//! clock is the run's virtual clock. The harness moves it slice by slice as
//! the MCU runs, never past a participant's deadline it has not served, and
//! while a sensor frame that reached the host awaits its command (or a
//! hello its model frame) it waits (wall time) for it before the MCU runs
//! on. So a run takes as
//! long as its computation, on any machine: a harness that the machine
//! cannot run in real time (a slow or oversubscribed CI machine) still
//! shows what the firmware and the stack do together, with every byte's
//! wire time on the MCU's own UART. What only real time shows (the host's
//! own latency, a harness falling behind) stays with the real-time runs.
//!
//! The rules of horton-sim's (services/horton-sim/src/stepped.rs) for the
//! answers, and the same graces: a stalled service costs at most 1 s of wall
//! time per frame, counted and said. Unlike horton-sim it never runs a slice
//! past a participant's deadline (slices are 0.5 ms), so the trajectory
//! player serves each instant at its time.

use horton_lockstep::{CLOCK_ENV, Clock, EPOCH_NS, NO_LIMIT, Readiness, real_monotonic_ns};
use horton_sim::lockstep::Answers;
use std::path::PathBuf;

/// How long (wall time) the stack may take to answer a sensor frame.
const ANSWER_GRACE_NS: u64 = 1_000_000_000;
/// How long the driver may take to send its first frame once the run started.
const FIRST_FRAME_GRACE_NS: u64 = 10_000_000_000;
/// How long a participant (the trajectory player) may take to serve a deadline.
const PARTICIPANT_GRACE_NS: u64 = 1_000_000_000;
/// How long the processes may take to become ready before the run starts anyway.
const READY_GRACE_NS: u64 = 30_000_000_000;
/// The longest a wait sleeps before it looks at signals again.
pub const WAIT_SLICE_NS: u64 = 20_000_000;

/// The protocol the firmware speaks (firmware/src/protocol.h, HORTON_VERSION;
/// the test at the end checks that they agree).
const FIRMWARE_PROTOCOL: u8 = horton_protocol::PROTOCOL_VERSION;

pub struct Stepper {
    clock: Clock,
    answers: Answers,
    /// No frame from the host yet: its hello request starts the exchange.
    first_pending: bool,
    awaiting_since: Option<u64>,
    given_up_due: Option<u64>,
    late_answers: u64,
    late_participants: u64,
    answer_wait_ns: u64,
    steps: u64,
    wall_start_ns: u64,
}

impl Stepper {
    /// The run's clock when the launcher gave one (`$HORTON_LOCKSTEP_CLOCK`).
    pub fn from_env() -> Result<Option<Stepper>, String> {
        let Some(path) = std::env::var_os(CLOCK_ENV).filter(|p| !p.is_empty()) else {
            return Ok(None);
        };
        let path = PathBuf::from(path);
        let clock = Clock::open(&path)
            .map_err(|e| format!("cannot open the lockstep clock {}: {e}", path.display()))?;
        Ok(Some(Stepper {
            clock,
            answers: Answers::new(FIRMWARE_PROTOCOL),
            first_pending: true,
            awaiting_since: None,
            given_up_due: None,
            late_answers: 0,
            late_participants: 0,
            answer_wait_ns: 0,
            steps: 0,
            wall_start_ns: real_monotonic_ns(),
        }))
    }

    /// Waits until every expected participant is ready (or the grace ran
    /// out), then starts the run: the clock at the epoch, where the MCU
    /// boots. A harness the launcher restarted finds the run going: the MCU
    /// boots at the clock's present time. False when stopped first.
    pub fn start(&mut self, stopped: &dyn Fn() -> bool) -> bool {
        if self.clock.started() {
            self.first_pending = false;
            println!(
                "horton-hil: lockstep: the run is going; the MCU boots at simulated {:.3} s",
                self.clock.now_ns().saturating_sub(EPOCH_NS) as f64 * 1e-9
            );
            return true;
        }
        let ready = self
            .clock
            .wait_ready(READY_GRACE_NS, WAIT_SLICE_NS, stopped);
        if ready == Readiness::Stopped {
            return false;
        }
        if let Some(warning) = ready.late_warning("horton-hil", READY_GRACE_NS) {
            eprintln!("{warning}");
        }
        self.clock.set_now(EPOCH_NS);
        self.wall_start_ns = real_monotonic_ns();
        println!(
            "horton-hil: lockstep: the run starts, the MCU boots at simulated time 0 ({EPOCH_NS} ns); {}",
            match self.clock.until_ns() {
                NO_LIMIT => "no end".to_string(),
                u => format!("ends at {:.3} s", (u - EPOCH_NS) as f64 * 1e-9),
            }
        );
        true
    }

    pub fn now_ns(&self) -> u64 {
        self.clock.now_ns()
    }

    /// The run's end (`--duration`) is reached: the time stands still.
    pub fn ended(&self) -> bool {
        self.clock.now_ns() >= self.clock.until_ns()
    }

    /// How far the next slice may run: a participant's next deadline, or the
    /// run's end.
    pub fn limit_ns(&self) -> u64 {
        self.participant_due().min(self.clock.until_ns())
    }

    /// Moves the clock to `t_ns` (the slice's end); returns once every
    /// participant due by then has served it (or the grace ran out).
    pub fn advance_to(&mut self, t_ns: u64, stopped: &dyn Fn() -> bool) {
        let t = t_ns.max(self.clock.now_ns());
        self.clock.set_now(t);
        self.steps += 1;
        let since = real_monotonic_ns();
        loop {
            let seen = self.clock.ack();
            let due = self.participant_due();
            if due > t || stopped() {
                return;
            }
            if real_monotonic_ns() - since >= PARTICIPANT_GRACE_NS {
                self.late_participants += 1;
                self.given_up_due = Some(due);
                eprintln!(
                    "horton-hil: lockstep: a participant (the trajectory player) has not served its \
                     deadline at simulated {:.3} s within {:.1} s of wall time; moving on without it",
                    (due - EPOCH_NS) as f64 * 1e-9,
                    PARTICIPANT_GRACE_NS as f64 * 1e-9
                );
                return;
            }
            self.clock.wait_ack(seen, WAIT_SLICE_NS);
        }
    }

    /// The board reset (a host opened the port): the exchange starts over
    /// with the next hello; nothing sent before it awaits an answer.
    pub fn on_board_reset(&mut self) {
        self.answers = Answers::new(FIRMWARE_PROTOCOL);
    }

    /// Bytes that reached the host.
    pub fn on_tx(&mut self, bytes: &[u8]) {
        self.answers.on_tx(bytes);
    }

    /// Bytes the host wrote.
    pub fn on_rx(&mut self, bytes: &[u8]) {
        self.answers.on_rx(bytes);
        self.first_pending &= self.answers.host_frames() == 0;
    }

    /// How long to wait for the host before the MCU may run on (`None`: it
    /// may now). After the grace it gives up on the answer, and says so.
    pub fn wait_for_host_ns(&mut self) -> Option<u64> {
        if !(self.first_pending || self.answers.awaiting()) {
            if let Some(since) = self.awaiting_since.take() {
                self.answer_wait_ns += real_monotonic_ns() - since;
            }
            return None;
        }
        let since = *self.awaiting_since.get_or_insert_with(real_monotonic_ns);
        let waited = real_monotonic_ns() - since;
        let grace = if self.first_pending {
            FIRST_FRAME_GRACE_NS
        } else {
            ANSWER_GRACE_NS
        };
        if waited < grace {
            return Some((grace - waited).min(WAIT_SLICE_NS));
        }
        self.late_answers += 1;
        eprintln!(
            "horton-hil: lockstep: no {} within {:.1} s of wall time at simulated {:.3} s; \
             the MCU runs on without it (a stalled or stopped service)",
            if self.first_pending {
                "frame from the driver"
            } else {
                self.answers.owed().describe()
            },
            grace as f64 * 1e-9,
            (self.clock.now_ns().saturating_sub(EPOCH_NS)) as f64 * 1e-9
        );
        self.first_pending = false;
        self.answers.give_up();
        self.answer_wait_ns += waited;
        self.awaiting_since = None;
        None
    }

    /// What the run cost, for the exit line.
    pub fn summary(&self) -> String {
        format!(
            "lockstep: {:.3} s simulated in {:.3} s of wall time, {} clock steps, {:.3} s waiting \
             for answers, {} answers late, {} participant deadlines late",
            self.clock.now_ns().saturating_sub(EPOCH_NS) as f64 * 1e-9,
            (real_monotonic_ns() - self.wall_start_ns) as f64 * 1e-9,
            self.steps,
            self.answer_wait_ns as f64 * 1e-9,
            self.late_answers,
            self.late_participants
        )
    }

    /// The earliest deadline of a participant, leaving out one given up on
    /// (until it reports again).
    fn participant_due(&self) -> u64 {
        match self.clock.earliest_due_ns() {
            d if Some(d) == self.given_up_due => NO_LIMIT,
            d => d,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::FIRMWARE_PROTOCOL;

    #[test]
    fn the_firmware_speaks_the_protocol_the_stepper_decodes() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../firmware/src/protocol.h");
        let header = std::fs::read_to_string(path).expect("firmware/src/protocol.h");
        let version = header
            .lines()
            .find_map(|l| l.trim().strip_prefix("#define HORTON_VERSION"))
            .map(|v| v.trim())
            .unwrap_or_else(|| panic!("{path}: no #define HORTON_VERSION"));
        let version = u8::from_str_radix(version.trim_start_matches("0x"), 16)
            .unwrap_or_else(|e| panic!("{path}: HORTON_VERSION {version}: {e}"));
        assert_eq!(
            version, FIRMWARE_PROTOCOL,
            "{path} speaks protocol {version}; services/horton-hil/src/lockstep.rs decodes {FIRMWARE_PROTOCOL}"
        );
    }
}
