//! `horton replay LOG.hlog [--config C]`: the log's sensor and pose_cmd
//! samples through the supervisor's gate again (`horton_safety::Supervisor`,
//! the code services/horton-supervisor runs), compared with the recorded
//! safe_cmd and supervisor_state bit for bit; or, with another config, what
//! the bound would have been (a what-if for tuning).
//!
//! What the supervisor's decision depends on, and where replay finds it:
//! - the gate's clock, `now_ns` of each `gate` call: the recorded
//!   `safe_cmd.stamp_ns` (the gate stamps its command with it);
//! - the sample gated: the sensor sample whose `seq` the command names, the
//!   latest one of that seq stamped before the gate (seq restarts with the
//!   driver);
//! - the request: the pairing (services/horton-supervisor/src/pairing.rs)
//!   answers a sample with the first pose_cmd naming it and stamped after it,
//!   or with nothing once `pose_cmd_wait_s` has passed since the sample
//!   reached the supervisor. That arrival time is not logged, so the timeout
//!   is taken from the command's `FAULT_NO_POSE_CMD` bit; otherwise the
//!   request is the first logged pose_cmd that answers the sample (and the
//!   command's `requested` must then equal its duties, bit for bit);
//! - arm and e-stop (arm_state is not logged): from the command's
//!   `FAULT_DISARMED` / `FAULT_ESTOP` bits, the only way the gate uses them;
//! - a supervisor restart (its state starts afresh): safe_cmd's `seq` going
//!   back to 0;
//! - the models and limits: the config the log's session recorded.
//!
//! Replay needs every command the supervisor gated: a log that starts after
//! seq 0 or loses a safe_cmd (a seq gap), or lacks a gated sensor sample or
//! pose_cmd, is reported as not replayable.

use crate::recorded_run::RecordedRun;
use horton_config::Config;
use horton_log::RecordedSafeCommand;
use horton_msgs::{
    FAULT_DISARMED, FAULT_ESTOP, FAULT_NO_POSE_CMD, PoseCommand, SMA_COUNT, SMA_NAMES,
    SensorSample, SupervisorState, fault_wire_bit, limited_bit,
};
use horton_safety::Supervisor;
use std::collections::HashMap;
use std::fmt::Write as _;

/// One call of the supervisor's gate, as the log says it happened.
#[derive(Debug, Clone, Copy)]
pub struct GateInput {
    pub sensor: SensorSample,
    pub request: Option<PoseCommand>,
    pub now_ns: u64,
    pub armed: bool,
    pub estop: bool,
    /// The supervisor (re)started just before this gate.
    pub fresh_supervisor: bool,
}

/// Why a log cannot be replayed exactly.
#[derive(Debug, Clone, PartialEq)]
pub struct NotReplayable {
    /// The safe_cmd (index among the log's safe_cmds) at which replay stops.
    pub index: usize,
    pub reason: String,
}

/// The gate's inputs for every recorded safe_cmd, in order.
pub fn gate_inputs(run: &RecordedRun) -> Result<Vec<GateInput>, NotReplayable> {
    let mut sensors: HashMap<u64, Vec<&SensorSample>> = HashMap::new();
    for s in &run.sensors {
        sensors.entry(s.seq).or_default().push(s);
    }
    let mut answers: HashMap<u64, Vec<&PoseCommand>> = HashMap::new();
    for c in &run.pose_cmds {
        answers.entry(c.sensor_seq).or_default().push(c);
    }
    let mut inputs = Vec::with_capacity(run.safe_cmds.len());
    let mut previous_seq: Option<u64> = None;
    for (index, safe) in run.safe_cmds.iter().enumerate() {
        let stop = |reason: String| NotReplayable { index, reason };
        let fresh_supervisor = match previous_seq {
            None if safe.seq != 0 => {
                return Err(stop(format!(
                    "the log's first safe_cmd is seq {}: what the supervisor gated before it is not logged",
                    safe.seq
                )));
            }
            None => true,
            Some(_) if safe.seq == 0 => true,
            Some(p) if safe.seq != p + 1 => {
                return Err(stop(format!(
                    "safe_cmd seq jumps from {p} to {}: the logger lost commands the supervisor gated",
                    safe.seq
                )));
            }
            Some(_) => false,
        };
        previous_seq = Some(safe.seq);
        let sensor = sensors
            .get(&safe.sensor_seq)
            .and_then(|c| {
                c.iter()
                    .filter(|s| s.stamp_ns <= safe.stamp_ns)
                    .max_by_key(|s| s.stamp_ns)
            })
            .copied()
            .copied()
            .ok_or_else(|| {
                stop(format!(
                    "safe_cmd seq {} gated sensor seq {}, which is not in the log",
                    safe.seq, safe.sensor_seq
                ))
            })?;
        let request = if safe.faults & FAULT_NO_POSE_CMD != 0 {
            None
        } else {
            let answer = answers
                .get(&sensor.seq)
                .and_then(|c| {
                    c.iter()
                        .filter(|p| p.stamp_ns >= sensor.stamp_ns && p.stamp_ns <= safe.stamp_ns)
                        .min_by_key(|p| p.stamp_ns)
                })
                .copied()
                .copied();
            Some(answer.ok_or_else(|| {
                stop(format!(
                    "safe_cmd seq {} answers sensor seq {} with a request, but no pose_cmd for it is in the log",
                    safe.seq, safe.sensor_seq
                ))
            })?)
        };
        inputs.push(GateInput {
            sensor,
            request,
            now_ns: safe.stamp_ns,
            armed: safe.faults & FAULT_DISARMED == 0,
            estop: safe.faults & FAULT_ESTOP != 0,
            fresh_supervisor,
        });
    }
    Ok(inputs)
}

/// Runs the gate over `inputs` with `config`'s models and limits, calling
/// `each` with every command (as the log's type) and the supervisor's state.
pub fn run_gate(
    config: &Config,
    inputs: &[GateInput],
    mut each: impl FnMut(usize, &RecordedSafeCommand, &SupervisorState),
) -> Result<(), String> {
    let mut supervisor: Option<Supervisor> = None;
    for (index, input) in inputs.iter().enumerate() {
        if input.fresh_supervisor || supervisor.is_none() {
            supervisor = Some(
                Supervisor::new(
                    config.thermal_models(),
                    config.supervisor_limits(),
                    config.supervisor.start_armed,
                )
                .map_err(|report| {
                    format!(
                        "the config fails verification: {}",
                        report.failures().join("; ")
                    )
                })?,
            );
        }
        let gate = supervisor.as_mut().expect("made above");
        // As services/horton-supervisor's apply_arm_state does.
        if input.estop {
            gate.estop();
        } else if input.armed {
            gate.arm();
        } else {
            gate.disarm();
        }
        let cmd = gate.gate(&input.sensor, input.request.as_ref(), input.now_ns);
        each(index, &RecordedSafeCommand::from(&cmd), gate.state());
    }
    Ok(())
}

/// The first field where a replayed command or state differs from the log.
#[derive(Debug, Clone, PartialEq)]
pub struct Difference {
    pub index: usize,
    pub topic: &'static str,
    pub field: String,
    pub recorded: String,
    pub replayed: String,
}

/// What an exact replay found.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Every command (and every logged state) bit for bit.
    Identical {
        commands: usize,
        states: usize,
        restarts: usize,
    },
    Differs(Difference),
    NotReplayable(NotReplayable),
}

fn f32s_bits(a: &[f32], b: &[f32]) -> Option<usize> {
    a.iter()
        .zip(b)
        .position(|(x, y)| x.to_bits() != y.to_bits())
}

fn show(v: f32) -> String {
    format!("{v} (bits {:#010x})", v.to_bits())
}

/// The first field of `a` (recorded) and `b` (replayed) that differs.
fn diff_command(
    a: &RecordedSafeCommand,
    b: &RecordedSafeCommand,
) -> Option<(String, String, String)> {
    for (name, x, y) in [
        ("seq", a.seq, b.seq),
        ("stamp_ns", a.stamp_ns, b.stamp_ns),
        ("sensor_seq", a.sensor_seq, b.sensor_seq),
    ] {
        if x != y {
            return Some((name.into(), x.to_string(), y.to_string()));
        }
    }
    for (name, x, y) in [
        ("duty", &a.duty, &b.duty),
        ("u_max", &a.u_max, &b.u_max),
        ("requested", &a.requested, &b.requested),
    ] {
        if let Some(i) = f32s_bits(x, y) {
            return Some((
                format!("{name}[{i}] ({})", SMA_NAMES[i]),
                show(x[i]),
                show(y[i]),
            ));
        }
    }
    for (name, x, y) in [
        ("limited", a.limited, b.limited),
        ("faults", a.faults, b.faults),
    ] {
        if x != y {
            return Some((name.into(), format!("{x:#x}"), format!("{y:#x}")));
        }
    }
    None
}

fn diff_state(a: &SupervisorState, b: &SupervisorState) -> Option<(String, String, String)> {
    for (name, x, y) in [
        ("seq", a.seq, b.seq),
        ("stamp_ns", a.stamp_ns, b.stamp_ns),
        ("sensor_seq", a.sensor_seq, b.sensor_seq),
        ("suspect", a.suspect.into(), b.suspect.into()),
        ("distrusted", a.distrusted.into(), b.distrusted.into()),
    ] {
        if x != y {
            return Some((name.into(), x.to_string(), y.to_string()));
        }
    }
    for (name, x, y) in [
        ("residual_c", &a.residual_c, &b.residual_c),
        ("envelope_lo_c", &a.envelope_lo_c, &b.envelope_lo_c),
        ("envelope_hi_c", &a.envelope_hi_c, &b.envelope_hi_c),
        ("bound_temp_c", &a.bound_temp_c, &b.bound_temp_c),
        ("u_max", &a.u_max, &b.u_max),
    ] {
        if let Some(i) = f32s_bits(x, y) {
            return Some((
                format!("{name}[{i}] ({})", SMA_NAMES[i]),
                show(x[i]),
                show(y[i]),
            ));
        }
    }
    None
}

/// Replays the log with the config it recorded and compares bit for bit.
pub fn replay_exact(run: &RecordedRun, config: &Config) -> Result<Verdict, String> {
    let inputs = match gate_inputs(run) {
        Ok(inputs) => inputs,
        Err(e) => return Ok(Verdict::NotReplayable(e)),
    };
    // The state published after each command has its seq and stamp.
    let states: HashMap<(u64, u64), &SupervisorState> = run
        .states
        .iter()
        .map(|s| ((s.seq, s.stamp_ns), s))
        .collect();
    let mut first: Option<Difference> = None;
    let mut compared_states = 0;
    run_gate(config, &inputs, |index, cmd, state| {
        if first.is_some() {
            return;
        }
        let recorded = &run.safe_cmds[index];
        if let Some((field, a, b)) = diff_command(recorded, cmd) {
            first = Some(Difference {
                index,
                topic: "safe_cmd",
                field,
                recorded: a,
                replayed: b,
            });
            return;
        }
        if let Some(logged) = states.get(&(recorded.seq, recorded.stamp_ns)) {
            compared_states += 1;
            if let Some((field, a, b)) = diff_state(logged, state) {
                first = Some(Difference {
                    index,
                    topic: "supervisor_state",
                    field,
                    recorded: a,
                    replayed: b,
                });
            }
        }
    })?;
    Ok(match first {
        Some(d) => Verdict::Differs(d),
        None => Verdict::Identical {
            commands: inputs.len(),
            states: compared_states,
            restarts: inputs
                .iter()
                .filter(|i| i.fresh_supervisor)
                .count()
                .saturating_sub(1),
        },
    })
}

/// The inputs and the recorded command of gate call `index`, for a report.
pub fn describe_sample(run: &RecordedRun, inputs: Option<&GateInput>, index: usize) -> String {
    let mut out = String::new();
    let safe = &run.safe_cmds[index];
    let t_s = safe.stamp_ns.saturating_sub(run.start_ns()) as f64 / 1e9;
    let _ = writeln!(
        out,
        "  safe_cmd #{index}: seq {}, stamp_ns {} (t = {t_s:.3} s), sensor_seq {}, limited {:#x}, faults {:#x}",
        safe.seq, safe.stamp_ns, safe.sensor_seq, safe.limited, safe.faults
    );
    let _ = writeln!(out, "    duty      {:?}", safe.duty);
    let _ = writeln!(out, "    u_max     {:?}", safe.u_max);
    let _ = writeln!(out, "    requested {:?}", safe.requested);
    if let Some(input) = inputs {
        let s = &input.sensor;
        let _ = writeln!(
            out,
            "  sensor seq {} stamp_ns {} temperature_c {:?} valid {:#x}",
            s.seq, s.stamp_ns, s.temperature_c, s.valid
        );
        match &input.request {
            Some(p) => {
                let _ = writeln!(
                    out,
                    "  pose_cmd seq {} stamp_ns {} duty {:?}",
                    p.seq, p.stamp_ns, p.duty
                );
            }
            None => {
                let _ = writeln!(out, "  no pose_cmd (the supervisor timed out)");
            }
        }
    }
    out
}

/// Per wire: the bound and the time limited, as recorded and under another config.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WireWhatIf {
    pub mean_u_max: [f64; 2],
    pub min_u_max: [f64; 2],
    pub limited_s: [f64; 2],
    /// Gates where the wire was zeroed for its reading (NaN, frozen, distrusted, ...).
    pub zeroed_for_reading: [usize; 2],
}

/// The same inputs under `new`: per wire, old (recorded) vs new.
/// `u_max` is the bound as computed (above 1 when a cool wire could take
/// more than full duty), over the gates where the wire's reading was trusted.
pub fn what_if(
    run: &RecordedRun,
    inputs: &[GateInput],
    period_s: f64,
    new: &Config,
) -> Result<[WireWhatIf; SMA_COUNT], String> {
    let mut sums = [[0.0f64; 2]; SMA_COUNT];
    let mut counts = [[0usize; 2]; SMA_COUNT];
    let mut out = [WireWhatIf {
        min_u_max: [f64::INFINITY; 2],
        ..WireWhatIf::default()
    }; SMA_COUNT];
    let mut add = |which: usize, cmd: &RecordedSafeCommand| {
        for i in 0..SMA_COUNT {
            if cmd.faults & fault_wire_bit(i) != 0 {
                out[i].zeroed_for_reading[which] += 1;
                continue;
            }
            let u = f64::from(cmd.u_max[i]);
            sums[i][which] += u;
            counts[i][which] += 1;
            out[i].min_u_max[which] = out[i].min_u_max[which].min(u);
            if cmd.limited & limited_bit(i) != 0 {
                out[i].limited_s[which] += period_s;
            }
        }
    };
    for cmd in &run.safe_cmds[..inputs.len()] {
        add(0, cmd);
    }
    run_gate(new, inputs, |_, cmd, _| add(1, cmd))?;
    for i in 0..SMA_COUNT {
        for which in 0..2 {
            out[i].mean_u_max[which] = if counts[i][which] == 0 {
                f64::NAN
            } else {
                sums[i][which] / counts[i][which] as f64
            };
            if counts[i][which] == 0 {
                out[i].min_u_max[which] = f64::NAN;
            }
        }
    }
    Ok(out)
}

/// The what-if table.
pub fn render_what_if(rows: &[WireWhatIf; SMA_COUNT]) -> String {
    let mut out = String::from(
        "wire   mean u_max old -> new   min u_max old -> new   limited s old -> new   zeroed for reading old -> new\n",
    );
    for (i, r) in rows.iter().enumerate() {
        let _ = writeln!(
            out,
            "{:<5}  {:>6.3} -> {:>6.3} ({:+6.3})  {:>6.3} -> {:>6.3}      {:>7.2} -> {:>7.2}      {:>6} -> {:>6}",
            SMA_NAMES[i],
            r.mean_u_max[0],
            r.mean_u_max[1],
            r.mean_u_max[1] - r.mean_u_max[0],
            r.min_u_max[0],
            r.min_u_max[1],
            r.limited_s[0],
            r.limited_s[1],
            r.zeroed_for_reading[0],
            r.zeroed_for_reading[1],
        );
    }
    out
}

/// `horton replay`: the exit code (0 identical, 1 differs / not replayable / bad what-if, 2 bad input).
pub fn run(logfile: &std::path::Path, what_if_config: Option<&std::path::Path>) -> u8 {
    let run = match RecordedRun::read(logfile) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("horton replay: {e}");
            return horton_exit::BAD_CONFIG;
        }
    };
    let recorded_config = match run.config() {
        Ok(c) => c,
        Err(e) => {
            eprintln!(
                "horton replay: {}: the recorded config: {e}",
                logfile.display()
            );
            return horton_exit::BAD_CONFIG;
        }
    };
    if let Some(session) = run.sessions.first() {
        println!(
            "{}: written by {}, {} sessions, {} sensor samples, {} pose_cmds, {} safe_cmds",
            logfile.display(),
            session.writer,
            run.sessions.len(),
            run.sensors.len(),
            run.pose_cmds.len(),
            run.safe_cmds.len()
        );
    }
    if let Some(path) = what_if_config {
        let new = match horton_config::load(path) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("horton replay: {e}");
                return horton_exit::BAD_CONFIG;
            }
        };
        let inputs = match gate_inputs(&run) {
            Ok(i) => i,
            Err(e) => {
                eprintln!(
                    "horton replay: not replayable at safe_cmd #{}: {}",
                    e.index, e.reason
                );
                return horton_exit::VERIFY_FAILED;
            }
        };
        return match what_if(&run, &inputs, recorded_config.robot.period_s(), &new) {
            Ok(rows) => {
                println!(
                    "what if {} had gated the same readings and requests ({} gates; open loop: \
                     the temperatures are the recorded ones, not what the new duties would have made):",
                    path.display(),
                    inputs.len()
                );
                print!("{}", render_what_if(&rows));
                horton_exit::OK
            }
            Err(e) => {
                eprintln!("horton replay: {}: {e}", path.display());
                horton_exit::VERIFY_FAILED
            }
        };
    }
    match replay_exact(&run, &recorded_config) {
        Ok(Verdict::Identical {
            commands,
            states,
            restarts,
        }) => {
            println!(
                "identical: {commands} safe_cmds and {states} supervisor states replayed bit for bit \
                 ({restarts} supervisor restart(s))"
            );
            horton_exit::OK
        }
        Ok(Verdict::Differs(d)) => {
            println!(
                "DIFFERS at safe_cmd #{}: {}.{} recorded {} replayed {}",
                d.index, d.topic, d.field, d.recorded, d.replayed
            );
            let inputs = gate_inputs(&run).ok();
            print!(
                "{}",
                describe_sample(&run, inputs.as_ref().map(|i| &i[d.index]), d.index)
            );
            horton_exit::VERIFY_FAILED
        }
        Ok(Verdict::NotReplayable(e)) => {
            println!("NOT REPLAYABLE at safe_cmd #{}: {}", e.index, e.reason);
            horton_exit::VERIFY_FAILED
        }
        Err(e) => {
            eprintln!("horton replay: {e}");
            horton_exit::VERIFY_FAILED
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use horton_msgs::VALID_ALL_TEMPS;

    fn config() -> Config {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/horton.toml");
        horton_config::load(&path).unwrap()
    }

    /// 60 samples 10 ms apart; every 7th unanswered (the supervisor timed
    /// out), disarmed from 40 on; the safe_cmds are what the gate made of them.
    fn synthetic(config: &Config) -> RecordedRun {
        let mut run = RecordedRun::default();
        let mut inputs = Vec::new();
        for k in 0..60u64 {
            let stamp_ns = 1_000_000_000 + k * 10_000_000;
            let sensor = SensorSample {
                seq: k,
                stamp_ns,
                temperature_c: [25.0 + 0.25 * (k % 4) as f32; SMA_COUNT],
                valid: VALID_ALL_TEMPS,
                ..SensorSample::invalid()
            };
            run.sensors.push(sensor);
            let request = (k % 7 != 3).then(|| PoseCommand {
                seq: k,
                stamp_ns: stamp_ns + 1_000_000,
                sensor_seq: k,
                duty: [0.5; SMA_COUNT],
            });
            run.pose_cmds.extend(request);
            inputs.push(GateInput {
                sensor,
                request,
                now_ns: stamp_ns + 2_000_000,
                armed: k < 40,
                estop: false,
                fresh_supervisor: k == 0,
            });
        }
        run_gate(config, &inputs, |_, cmd, state| {
            run.safe_cmds.push(*cmd);
            run.states.push(*state);
        })
        .unwrap();
        run
    }

    #[test]
    fn the_gates_own_output_replays_identically_and_a_change_is_caught() {
        let config = config();
        let run = synthetic(&config);
        assert!(run.safe_cmds[3].faults & FAULT_NO_POSE_CMD != 0);
        assert!(run.safe_cmds[45].faults & FAULT_DISARMED != 0);
        assert_eq!(
            replay_exact(&run, &config).unwrap(),
            Verdict::Identical {
                commands: 60,
                states: 60,
                restarts: 0
            }
        );
        let mut tampered = run.clone();
        tampered.safe_cmds[20].u_max[5] =
            f32::from_bits(tampered.safe_cmds[20].u_max[5].to_bits() + 1);
        match replay_exact(&tampered, &config).unwrap() {
            Verdict::Differs(d) => {
                assert_eq!((d.index, d.topic), (20, "safe_cmd"));
                assert!(d.field.starts_with("u_max[5] (L3-)"), "{}", d.field);
            }
            other => panic!("{other:?}"),
        }
        let mut state_changed = run.clone();
        state_changed.states[30].envelope_hi_c[0] += 1.0;
        assert!(matches!(
            replay_exact(&state_changed, &config).unwrap(),
            Verdict::Differs(Difference {
                index: 30,
                topic: "supervisor_state",
                ..
            })
        ));
    }

    #[test]
    fn a_log_missing_what_was_gated_is_not_replayable() {
        let config = config();
        let run = synthetic(&config);
        let mut lost = run.clone();
        lost.safe_cmds.remove(10);
        match replay_exact(&lost, &config).unwrap() {
            Verdict::NotReplayable(e) => {
                assert_eq!(e.index, 10);
                assert!(e.reason.contains("jumps from 9 to 11"), "{}", e.reason);
            }
            other => panic!("{other:?}"),
        }
        let mut no_pose = run.clone();
        no_pose.pose_cmds.retain(|p| p.sensor_seq != 12);
        assert!(matches!(
            replay_exact(&no_pose, &config).unwrap(),
            Verdict::NotReplayable(NotReplayable { index: 12, .. })
        ));
        let mut late_start = run;
        late_start.safe_cmds.remove(0);
        assert!(matches!(
            replay_exact(&late_start, &config).unwrap(),
            Verdict::NotReplayable(NotReplayable { index: 0, .. })
        ));
    }

    #[test]
    fn a_tighter_model_lowers_the_bound_in_the_what_if() {
        let config = config();
        let run = synthetic(&config);
        let inputs = gate_inputs(&run).unwrap();
        let mut tighter = config.clone();
        for sma in &mut tighter.sma {
            sma.a2 *= 1.25;
        }
        let rows = what_if(&run, &inputs, 0.01, &tighter).unwrap();
        for (i, r) in rows.iter().enumerate() {
            assert!(r.mean_u_max[1] < r.mean_u_max[0], "{}: {r:?}", SMA_NAMES[i]);
        }
        let same = what_if(&run, &inputs, 0.01, &config).unwrap();
        assert!(same.iter().all(|r| r.mean_u_max[0] == r.mean_u_max[1]));
    }
}
