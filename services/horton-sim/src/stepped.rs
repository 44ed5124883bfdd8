//! The lockstep loop (`horton up --lockstep`, docs/ARCHITECTURE.md section
//! 11): this simulator owns the run's virtual clock and moves it only when
//! the stack has answered, so a run takes as long as its computation.
//!
//! Each turn: read what the host wrote (whole frames, at the time standing
//! still); while a sensor frame that reached the host awaits its command
//! (or a protocol-2 hello its model frame), wait for it (wall time, at most
//! `ANSWER_GRACE_NS`); then move the clock to the robot's next wake-up (or
//! the run's end), let the participants due by then serve their deadlines
//! (the trajectory player's setpoints carry their own instants, so serving
//! one at the next step publishes what a punctual player would have), and
//! only then hand the robot's bytes to the host. Bytes take their wire time
//! in simulated time; nothing sleeps for it.

use horton_lockstep::{Clock, EPOCH_NS, NO_LIMIT, Readiness, STEP_MAX_NS, real_monotonic_ns};
use horton_protocol::DELIMITER;
use horton_sim::lockstep::Answers;
use horton_sim::{Outbox, Robot};

use crate::Shell;
use crate::shell::pty::Read;
use crate::shell::signals;

/// How long (wall time) the stack may take to answer a sensor frame before
/// the clock moves on without the answer (a stalled or dead service).
const ANSWER_GRACE_NS: u64 = 1_000_000_000;
/// How long the driver may take to ask for the first hello once the run started.
const FIRST_FRAME_GRACE_NS: u64 = 10_000_000_000;
/// How long a participant (the trajectory player) may take to serve a deadline.
const PARTICIPANT_GRACE_NS: u64 = 1_000_000_000;
/// How long the processes may take to become ready before the run starts anyway.
const READY_GRACE_NS: u64 = 30_000_000_000;
/// The slice of wall time a wait sleeps before it looks at signals again.
const SLICE_NS: u64 = 20_000_000;

/// Before the run: waits until every expected participant is ready, then
/// sets the clock to the epoch. The signal's name if stopped first.
pub fn start(clock: &Clock) -> Option<&'static str> {
    let ready = clock.wait_ready(READY_GRACE_NS, SLICE_NS, &|| {
        signals::stop_requested().is_some()
    });
    if ready == Readiness::Stopped {
        return signals::stop_requested();
    }
    if let Some(warning) = ready.late_warning("horton-sim", READY_GRACE_NS) {
        eprintln!("{warning}");
    }
    clock.set_now(EPOCH_NS);
    println!(
        "horton-sim: lockstep: the run starts (simulated time 0 at {} ns); {}",
        EPOCH_NS,
        match clock.until_ns() {
            NO_LIMIT => "no end".to_string(),
            u => format!("ends at {:.3} s", (u - EPOCH_NS) as f64 * 1e-9),
        }
    );
    None
}

/// Runs the robot on the lockstep clock until SIGTERM or SIGINT; why it
/// stopped, and a line of what the waits cost.
pub fn run(
    clock: &Clock,
    robot: &mut Robot,
    sim: &mut Shell,
    out: &mut Outbox,
) -> (String, String) {
    let mut answers = Answers::new(robot.protocol_version());
    let mut rx = Vec::with_capacity(4096);
    let mut buf = [0u8; 4096];
    let wall_start = real_monotonic_ns();
    // The first frame from the host (its hello request) starts the exchange.
    let mut first_pending = true;
    let mut awaiting_since: Option<u64> = None;
    let mut late_answers = 0u64;
    let mut late_participants = 0u64;
    let mut given_up_due = None;
    let mut answer_wait_ns = 0u64;
    let mut steps = 0u64;
    let reason = loop {
        if let Some(sig) = signals::stop_requested() {
            break sig.to_string();
        }
        let now = clock.now_ns();
        read_host(sim, &mut buf, &mut rx, &mut answers);
        feed_whole_frames(now, robot, sim, out, &mut rx, &mut answers);
        first_pending &= answers.host_frames() == 0;

        // 1. The stack owes an answer: wait for it (or give up, loudly).
        if first_pending || answers.awaiting() {
            let since = *awaiting_since.get_or_insert_with(real_monotonic_ns);
            let waited = real_monotonic_ns() - since;
            let grace = if first_pending {
                FIRST_FRAME_GRACE_NS
            } else {
                ANSWER_GRACE_NS
            };
            if waited < grace {
                let _ = sim.pty.wait((grace - waited).min(SLICE_NS), true);
                continue;
            }
            late_answers += 1;
            eprintln!(
                "horton-sim: lockstep: no {} within {:.1} s of wall time at simulated {:.3} s; \
                 moving the clock on without it (a stalled or stopped service)",
                if first_pending {
                    "hello request from the driver"
                } else {
                    answers.owed().describe()
                },
                grace as f64 * 1e-9,
                (now - EPOCH_NS) as f64 * 1e-9
            );
            first_pending = false;
            answers.give_up();
        }
        if let Some(since) = awaiting_since.take() {
            answer_wait_ns += real_monotonic_ns() - since;
        }

        // 2. The end of the run: the time stands still until we are stopped.
        let until = clock.until_ns();
        if now >= until {
            let _ = sim.pty.wait(SLICE_NS, true);
            continue;
        }

        // 3. Move the clock to the robot's next wake-up. While the robot
        //    runs to it, the participants serve their deadlines up to it
        //    (the trajectory player publishes the instants it passed,
        //    stamped as their own); the robot's bytes go out once they have.
        let t = robot
            .next_wake_ns()
            .min(until)
            .min(now + STEP_MAX_NS)
            .max(now);
        clock.set_now(t);
        steps += 1;
        robot.advance_to(t, out);
        let behind_since = real_monotonic_ns();
        loop {
            let seen = clock.ack();
            let due = participant_due(clock, given_up_due);
            if due > t {
                break;
            }
            if real_monotonic_ns() - behind_since >= PARTICIPANT_GRACE_NS {
                late_participants += 1;
                given_up_due = Some(due);
                eprintln!(
                    "horton-sim: lockstep: a participant (the trajectory player) has not served \
                     its deadline at simulated {:.3} s within {:.1} s of wall time; moving on without it",
                    (due - EPOCH_NS) as f64 * 1e-9,
                    PARTICIPANT_GRACE_NS as f64 * 1e-9
                );
                break;
            }
            if signals::stop_requested().is_some() {
                break;
            }
            clock.wait_ack(seen, SLICE_NS);
        }
        answers.on_tx(&out.tx);
        sim.emit(out);
        sim.housekeeping(t, robot);
    };
    let wall_s = (real_monotonic_ns() - wall_start) as f64 * 1e-9;
    let line = format!(
        "{:.3} s simulated in {wall_s:.3} s of wall time, {steps} clock steps, {:.3} s waiting for \
         answers, {late_answers} answers late, {late_participants} participant deadlines late",
        (clock.now_ns() - EPOCH_NS) as f64 * 1e-9,
        answer_wait_ns as f64 * 1e-9
    );
    (reason, line)
}

/// The earliest deadline of a participant, leaving out one given up on
/// (until it reports again).
fn participant_due(clock: &Clock, given_up: Option<u64>) -> u64 {
    match clock.earliest_due_ns() {
        d if Some(d) == given_up => NO_LIMIT,
        d => d,
    }
}

/// Reads whatever the host has written, without waiting.
fn read_host(sim: &mut Shell, buf: &mut [u8], rx: &mut Vec<u8>, answers: &mut Answers) {
    while let Read::Bytes(n) = sim.pty.read(buf) {
        answers.on_rx(&buf[..n]);
        rx.extend_from_slice(&buf[..n]);
    }
}

/// Hands the robot the host's bytes up to the last delimiter, so that a
/// frame read in two pieces takes the same wire time as one read whole
/// (the ground truth must not depend on how the kernel cut the bytes).
fn feed_whole_frames(
    now: u64,
    robot: &mut Robot,
    sim: &mut Shell,
    out: &mut Outbox,
    rx: &mut Vec<u8>,
    answers: &mut Answers,
) {
    let Some(last) = rx.iter().rposition(|&b| b == DELIMITER) else {
        return;
    };
    robot.receive(now, &rx[..=last], out);
    rx.drain(..=last);
    answers.on_tx(&out.tx);
    sim.emit(out);
}
