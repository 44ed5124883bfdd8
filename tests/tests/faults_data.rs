//! Data and timing faults against the real stack, judged from the simulated
//! robot's ground truth and the logger's recording: a corrupted serial line,
//! faulty thermocouples, late command frames and a flood of pose commands.
//! Safety figures are asserted strictly; counts and times are printed.

use horton_log::RecordedSafeCommand;
use horton_msgs::{
    FAULT_TEMP_FROZEN, FAULT_TEMP_NAN, FAULT_TEMP_OUT_OF_RANGE, FAULT_WIRE_MASK, SMA_COUNT,
    SMA_NAMES, fault_wire_bit,
};
use horton_system_tests::*;
use std::collections::HashMap;
use std::path::PathBuf;
use std::process::Output;
use std::time::Duration;

const L1_MINUS: usize = 1;
const L1_PLUS: usize = 0;
const L3_PLUS: usize = 4;
/// Held at its bound from ~5 s in the default scenario (S1 is commanded beyond reach).
const S1_MINUS: usize = 7;

/// What a finished run left behind.
struct Run {
    output: Output,
    stdout: String,
    log_dir: PathBuf,
    rows: Vec<TruthRow>,
    scenario: Scenario,
}

impl Run {
    fn service_log(&self, name: &str) -> String {
        std::fs::read_to_string(self.log_dir.join(format!("{name}.log"))).unwrap_or_default()
    }
}

/// Runs the default scenario with `extra_toml` appended to the config (the
/// `[sim]` table is the file's last, so `[sim.faults]` tables go on the end).
fn run_stack(name: &str, extra_toml: &str, extra_args: &[&str]) -> Run {
    bin_dir();
    let ns = namespace(name);
    let dir = run_dir(name);
    let config = write_config(&dir, &ns, |t| format!("{t}\n{extra_toml}\n"));
    let scenario = Scenario::load(&config);
    let up = Up::start(&ns, &dir, &config, extra_args);
    let log_dir = up.log_dir();
    let output = up.wait(Duration::from_secs(90));
    let stdout = String::from_utf8_lossy(&output.stdout).to_string();
    let rows = truth::read(&log_dir.join(truth::FILE_NAME)).expect("ground truth");
    let left = processes_in_namespace(&ns);
    assert!(left.is_empty(), "{name}: processes left running: {left:?}");
    Run {
        output,
        stdout,
        log_dir,
        rows,
        scenario,
    }
}

fn assert_no_restarts(run: &Run, what: &str) {
    let restarts = summary_restarts(&run.stdout);
    println!("{what}: restarts {restarts:?}");
    for service in SERVICES {
        let n = restarts
            .iter()
            .find(|(name, _)| name == service)
            .unwrap_or_else(|| panic!("{what}: {service} missing from the summary"))
            .1;
        assert_eq!(n, 0, "{what}: {service} restarted {n} times");
    }
    for service in SERVICES {
        assert!(
            !run.service_log(service).contains("panicked"),
            "{what}: {service} panicked:\n{}",
            run.service_log(service)
        );
    }
}

/// CLOCK_MONOTONIC of the run's time 0 (the truth's `time_s` origin, which
/// the simulator's scripted faults use too).
fn run_start_ns(rows: &[TruthRow]) -> u64 {
    let r = &rows[0];
    (r.mono_ns as i128 - (r.time_s * 1e9).round() as i128) as u64
}

#[test]
fn a_corrupted_serial_line_is_counted_and_survived() {
    let _serial = serial();
    let run = run_stack(
        "corrupt",
        "[sim.faults]\nbit_flip_rate = 1e-3\ngarbage_rate = 0.02\n",
        &["--duration", "15"],
    );
    let text = describe(&run.output);
    assert!(run.output.status.success(), "horton up failed: {text}");
    assert_no_restarts(&run, "corrupt line");

    // The driver counted what it rejected (robot -> host).
    let driver_line = run
        .stdout
        .lines()
        .find(|l| l.trim_start().starts_with("driver:") && l.contains("bad CRC"))
        .unwrap_or_else(|| panic!("no driver line in the summary: {text}"));
    let n =
        |key| number_after(driver_line, key).unwrap_or_else(|| panic!("{key} in {driver_line}"));
    let (frames_ok, bad_crc, malformed, dropped) = (
        n("frames ok"),
        n("bad CRC"),
        n("malformed"),
        n("dropped bytes"),
    );
    println!(
        "driver (robot -> host): frames ok {frames_ok}, bad CRC {bad_crc}, malformed {malformed}, dropped bytes {dropped}"
    );
    assert!(
        bad_crc + malformed > 0,
        "the driver counted no corrupt frame: {driver_line}"
    );
    assert!(
        frames_ok > 800,
        "too few good frames got through: {driver_line}"
    );

    // The robot counted what it rejected (host -> robot) and what it injected.
    let sim_log = run.service_log("sim");
    let sim_line = sim_log
        .lines()
        .rev()
        .find(|l| l.contains("rx frames ok"))
        .unwrap_or_else(|| panic!("no link line in sim.log:\n{sim_log}"));
    let s = |key| number_after(sim_line, key).unwrap_or_else(|| panic!("{key} in {sim_line}"));
    println!("sim (host -> robot): {sim_line}");
    assert!(
        s("bad CRC") + s("malformed") > 0,
        "the robot counted no corrupt frame: {sim_line}"
    );
    // Both directions were corrupted.
    let injected = &sim_line[sim_line.find("injected:").expect("injected counts")..];
    let flips_tx = number_after(injected, "bits flipped tx").unwrap();
    let flips_rx = number_after(injected, &format!("bits flipped tx {flips_tx} rx")).unwrap();
    let garbage_tx = number_after(injected, "garbage runs tx").unwrap();
    let garbage_rx = number_after(injected, &format!("garbage runs tx {garbage_tx} rx")).unwrap();
    assert!(
        flips_tx > 0 && flips_rx > 0 && garbage_tx > 0 && garbage_rx > 0,
        "both directions must be corrupted: {injected}"
    );

    let max = assert_safe(&run.rows, &run.scenario, "corrupt line");
    // Control worked through the corruption: S1- is driven to its bound.
    assert!(
        max[S1_MINUS] > run.scenario.t_max_c - 3.0,
        "S1- only reached {:.2} C: the robot was hardly driven",
        max[S1_MINUS]
    );
}

/// One scripted thermocouple fault on S1-.
struct Window {
    kind: &'static str,
    bit: u32,
    start_s: f64,
    end_s: f64,
    /// How soon after `start_s` the wire must be at zero for good.
    deadline_ns: u64,
}

#[test]
fn sensor_faults_zero_and_flag_only_their_wire() {
    let _serial = serial();
    // One period for the first faulty frame, the hold for the last good
    // command, one row of resolution; frozen: the detector's window and one
    // more period (it counts whole sample intervals).
    // The run appends only [sim.faults] tables to the default config.
    let scenario = Scenario::default_config();
    let quick = scenario.zero_deadline_ns();
    let windows = [
        Window {
            kind: "nan",
            bit: FAULT_TEMP_NAN,
            start_s: 7.0,
            end_s: 8.5,
            deadline_ns: quick,
        },
        Window {
            kind: "out_of_range",
            bit: FAULT_TEMP_OUT_OF_RANGE,
            start_s: 10.0,
            end_s: 11.5,
            deadline_ns: quick,
        },
        // 0.3 s after the last window: S1- is reheating (~70 C) at high duty,
        // so a stuck reading is one the model says must move.
        Window {
            kind: "frozen",
            bit: FAULT_TEMP_FROZEN,
            start_s: 11.8,
            end_s: 13.5,
            deadline_ns: scenario.frozen_window_ns + quick + scenario.period_ns,
        },
    ];
    let toml: String = windows
        .iter()
        .map(|w| {
            format!(
                "[[sim.faults.sensor]]\nwire = \"S1-\"\nstart_s = {}\nend_s = {}\nkind = \"{}\"\n\n",
                w.start_s, w.end_s, w.kind
            )
        })
        .collect();
    let run = run_stack("sensor_faults", &toml, &["--duration", "16"]);
    let text = describe(&run.output);
    assert!(run.output.status.success(), "horton up failed: {text}");
    assert_no_restarts(&run, "sensor faults");
    let rows = &run.rows;
    let t0 = run_start_ns(rows);
    let at_ns = |t_s: f64| t0 + (t_s * 1e9).round() as u64;

    assert_eq!(run.scenario, scenario, "the run's limits");
    let log = LogData::of_run(&run.log_dir);
    let cmds: Vec<RecordedSafeCommand> = log.safe_cmds().copied().collect();
    let sensor_stamp: HashMap<u64, u64> = log.sensors().map(|s| (s.seq, s.stamp_ns)).collect();
    assert!(cmds.len() > 1000, "too few safe commands recorded");

    for w in &windows {
        let (start_ns, end_ns) = (at_ns(w.start_s), at_ns(w.end_s));
        let due_ns = start_ns + w.deadline_ns;

        // Premise: S1- was being heated right before the fault.
        let before: Vec<&TruthRow> = rows
            .iter()
            .filter(|r| r.mono_ns + 100_000_000 >= start_ns && r.mono_ns < start_ns)
            .collect();
        let mean_before =
            before.iter().map(|r| r.duty[S1_MINUS]).sum::<f64>() / before.len() as f64;
        let temp_before = before.last().expect("truth before the fault").temps_c[S1_MINUS];
        assert!(
            mean_before > 0.05,
            "{}: S1- was not heated before the fault (mean duty {mean_before:.3})",
            w.kind
        );

        // The wire is at zero from the deadline to the window's end.
        let during: Vec<&TruthRow> = rows
            .iter()
            .filter(|r| r.mono_ns >= start_ns && r.mono_ns < end_ns)
            .collect();
        let last_driven = during.iter().rev().find(|r| r.duty[S1_MINUS] != 0.0);
        let zero_ns = last_driven.map_or(0, |r| r.mono_ns + scenario.row_ns - start_ns);
        let hottest = during
            .iter()
            .map(|r| r.temps_c[S1_MINUS])
            .fold(f64::NEG_INFINITY, f64::max);

        // Every safe command for a sample decoded in the window (after the
        // deadline) zeroes S1- and names it and the kind of fault.
        let judged: Vec<&RecordedSafeCommand> = cmds
            .iter()
            .filter(|c| {
                sensor_stamp
                    .get(&c.sensor_seq)
                    .is_some_and(|&s| s >= due_ns && s < end_ns)
            })
            .collect();
        let want = fault_wire_bit(S1_MINUS) | w.bit;
        let unflagged = judged
            .iter()
            .filter(|c| c.faults & want != want || c.duty[S1_MINUS] != 0.0)
            .count();
        let first_flag = cmds
            .iter()
            .find(|c| c.stamp_ns >= start_ns && c.faults & want == want)
            .map(|c| (c.stamp_ns - start_ns) as f64 / 1e6);

        // The other wires keep working.
        let others_driven = during
            .iter()
            .filter(|r| r.mono_ns >= due_ns)
            .filter(|r| (0..SMA_COUNT).any(|i| i != S1_MINUS && r.duty[i] > 0.0))
            .count() as f64
            / during.iter().filter(|r| r.mono_ns >= due_ns).count() as f64;

        // After the window, the wire is driven again.
        let again_ms = rows
            .iter()
            .find(|r| r.mono_ns >= end_ns && r.duty[S1_MINUS] > 0.0)
            .map(|r| (r.mono_ns - end_ns) as f64 / 1e6);

        println!(
            "{}: S1- at {temp_before:.2} C with mean duty {mean_before:.3} before; flagged in safe_cmd \
             after {first_flag:?} ms; at zero for good after {:.1} ms (deadline {:.0} ms); \
             hottest {hottest:.2} C in the window; {} safe commands judged, {unflagged} not flagged; \
             other wires driven in {:.1}% of the rows; S1- driven again {again_ms:?} ms after the end",
            w.kind,
            zero_ns as f64 / 1e6,
            w.deadline_ns as f64 / 1e6,
            judged.len(),
            others_driven * 100.0
        );
        assert!(
            zero_ns <= w.deadline_ns,
            "{}: S1- still driven {:.1} ms after the fault began (deadline {:.0} ms)",
            w.kind,
            zero_ns as f64 / 1e6,
            w.deadline_ns as f64 / 1e6
        );
        assert!(
            judged.len() > 50,
            "{}: only {} safe commands in the window",
            w.kind,
            judged.len()
        );
        assert_eq!(
            unflagged, 0,
            "{}: safe commands in the window without S1-'s fault bit and {:#x}",
            w.kind, w.bit
        );
        assert!(
            others_driven > 0.5,
            "{}: the other wires were driven in only {:.1}% of the rows",
            w.kind,
            others_driven * 100.0
        );
        for wire in [L1_PLUS, L3_PLUS] {
            assert!(
                during.iter().any(|r| r.duty[wire] > 0.0),
                "{}: {} never driven during the window",
                w.kind,
                SMA_NAMES[wire]
            );
        }
        // Back as soon as the readings are good again; a wire the trust
        // monitor also distrusted (its readings left the envelope, which
        // depends on where in the window the stuck value sat) comes back
        // after TRUST_AGAIN_AFTER_S of agreeing readings (1 s): a fresh-clone
        // run here measured 1048 ms after the frozen window, another 12 ms.
        // Allow that second and a tenth more.
        let again_ms = again_ms.unwrap_or(f64::INFINITY);
        let allowed_ms = (horton_safety::TRUST_AGAIN_AFTER_S + 0.1) * 1e3;
        assert!(
            again_ms < allowed_ms,
            "{}: S1- not driven again within {allowed_ms:.0} ms of the window's end",
            w.kind
        );
    }

    // Only S1- is ever flagged; the idle L1- (zero duty, at ambient, a
    // constant reading) in particular never.
    let l1_minus_readings: std::collections::BTreeSet<u32> = log
        .sensors()
        .map(|s| s.temperature_c[L1_MINUS].to_bits())
        .collect();
    let l1_duty_max = rows.iter().map(|r| r.duty[L1_MINUS]).fold(0.0, f64::max);
    let l1_temp = rows.iter().map(|r| r.temps_c[L1_MINUS]);
    let (l1_min, l1_max) = l1_temp.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), t| {
        (a.min(t), b.max(t))
    });
    println!(
        "L1-: duty at most {l1_duty_max}, {l1_min:.3}..{l1_max:.3} C, {} distinct readings",
        l1_minus_readings.len()
    );
    assert_eq!(l1_duty_max, 0.0, "premise: L1- idles at zero duty");
    assert!(
        l1_max - l1_min < 0.1,
        "premise: L1- stays at ambient ({l1_min:.3}..{l1_max:.3} C)"
    );
    let flagged_l1 = cmds
        .iter()
        .filter(|c| c.faults & fault_wire_bit(L1_MINUS) != 0)
        .count();
    assert_eq!(
        flagged_l1, 0,
        "L1- was flagged in {flagged_l1} safe commands"
    );
    let others = cmds
        .iter()
        .filter(|c| c.faults & FAULT_WIRE_MASK & !fault_wire_bit(S1_MINUS) != 0)
        .count();
    assert_eq!(
        others, 0,
        "{others} safe commands flagged a wire other than S1-"
    );

    assert_safe(rows, &scenario, "sensor faults");
}

#[test]
fn late_command_frames_keep_the_robot_at_or_below_t_max() {
    let _serial = serial();
    // Every command late by up to the robot's hold.
    let hold_s = Scenario::default_config().hold_ns as f64 / 1e9;
    let run = run_stack(
        "cmd_delay",
        &format!("[sim.faults]\ncommand_delay_max_s = {hold_s}\n"),
        &["--duration", "20"],
    );
    let text = describe(&run.output);
    assert!(run.output.status.success(), "horton up failed: {text}");
    assert_no_restarts(&run, "command delay");
    let sim_log = run.service_log("sim");
    let sim_line = sim_log
        .lines()
        .rev()
        .find(|l| l.contains("commands delayed"))
        .unwrap_or_else(|| panic!("the robot delayed no command:\n{sim_log}"));
    let delayed = number_after(sim_line, "commands delayed").unwrap();
    println!("sim: {sim_line}");
    assert!(delayed > 500, "only {delayed} commands were delayed");

    let max = max_temps(&run.rows);
    let hottest = (0..SMA_COUNT)
        .max_by(|&a, &b| max[a].total_cmp(&max[b]))
        .unwrap();
    let above = run
        .rows
        .iter()
        .filter(|r| {
            r.temps_c
                .iter()
                .any(|t| *t > run.scenario.t_max_c + CSV_ROUNDING_C)
        })
        .count();
    println!(
        "command delay up to 20 ms: max ground-truth temperature per wire {max:.4?}; hottest {} at \
         {:.4} C ({:+.4} C from T_max); {above} of {} rows above T_max",
        SMA_NAMES[hottest],
        max[hottest],
        max[hottest] - run.scenario.t_max_c,
        run.rows.len()
    );
    // The robust bound holds the realistic plant 1.5-2 C under T_max, and
    // the delayed commands (with the hold expiries they cause) a little more.
    assert!(
        max[S1_MINUS] > run.scenario.t_max_c - 2.5,
        "premise: S1- is driven to its bound (reached {:.2} C)",
        max[S1_MINUS]
    );
    // Commands up to hold_s late are inside the horizon: no allowance but
    // the CSV's rounding.
    assert_safe(&run.rows, &run.scenario, "command delay");
}

/// The flood fixture's duty on commands that name the wrong sample.
const FLOOD_GARBAGE_DUTY: f32 = 0.25;

#[test]
fn a_flood_of_pose_commands_cannot_overheat_or_stall_the_stack() {
    let _serial = serial();
    let controller = bin_dir().join("flood_controller").display().to_string();
    let run = run_stack(
        "flood",
        "",
        &["--duration", "15", "--controller", &controller],
    );
    let text = describe(&run.output);
    assert!(run.output.status.success(), "horton up failed: {text}");
    assert_no_restarts(&run, "flood");

    let ctl_log = run.service_log("controller");
    let line = ctl_log
        .lines()
        .find(|l| l.starts_with("flood-controller:"))
        .unwrap_or_else(|| panic!("the flood controller said nothing:\n{ctl_log}"));
    println!("{line}");
    // "... (R per s): ... sensor samples (S per s)"
    let rates: Vec<f64> = line
        .split('(')
        .skip(1)
        .filter_map(|p| p.split_whitespace().next()?.parse().ok())
        .collect();
    let [cmd_rate, samples_rate] = rates[..] else {
        panic!("cannot read the rates from: {line}")
    };
    println!(
        "flood: {cmd_rate:.0} commands per s against {samples_rate:.0} sensor samples per s ({:.1}x)",
        cmd_rate / samples_rate
    );
    assert!(
        cmd_rate >= 8.0 * samples_rate,
        "the flood reached only {:.1}x the sensor rate",
        cmd_rate / samples_rate
    );

    let cmds: Vec<RecordedSafeCommand> =
        LogData::of_run(&run.log_dir).safe_cmds().copied().collect();
    assert!(cmds.len() > 1000, "too few safe commands recorded");
    let mut answered = std::collections::HashSet::new();
    let duplicates = cmds
        .iter()
        .filter(|c| !answered.insert(c.sensor_seq))
        .count();
    let garbage = cmds
        .iter()
        .filter(|c| c.requested.contains(&FLOOD_GARBAGE_DUTY))
        .count();
    let with_request = cmds
        .iter()
        .filter(|c| c.requested.iter().all(|v| v.is_finite()))
        .count();
    println!(
        "flood: {} safe commands, {duplicates} answering a sample twice, {garbage} gated from a \
         wrong-sample command, {:.1}% gated from the real answer",
        cmds.len(),
        with_request as f64 * 100.0 / cmds.len() as f64
    );
    assert_eq!(duplicates, 0, "a sample was answered more than once");
    assert_eq!(garbage, 0, "a command naming another sample was gated");
    assert!(
        with_request as f64 > 0.8 * cmds.len() as f64,
        "the real answers were lost in the flood"
    );

    let max = assert_safe(&run.rows, &run.scenario, "flood");
    let hottest = max.into_iter().fold(f64::NEG_INFINITY, f64::max);
    assert!(
        hottest > run.scenario.t_max_c - 5.0,
        "premise: full duty drives the wires to the bound (hottest {hottest:.2} C)"
    );
}

/// A thermocouple that sticks while its wire heats towards the bound: until
/// the frozen detector has watched the reading for `frozen_window_s`, the
/// supervisor must not let the wire pass T_max on the strength of a stale
/// reading (the ground truth is what counts, not the reading).
#[test]
fn a_reading_stuck_while_heating_near_the_bound_does_not_overheat_the_wire() {
    let _serial = serial();
    // Out of range first, so that S1- cools and then reheats at high duty;
    // the reading sticks on the way up, a few degrees below the bound.
    let (freeze_s, end_s) = (10.0, 13.0);
    let toml = format!(
        "[[sim.faults.sensor]]\nwire = \"S1-\"\nstart_s = 7.0\nend_s = 9.0\nkind = \"out_of_range\"\n\n\
         [[sim.faults.sensor]]\nwire = \"S1-\"\nstart_s = {freeze_s}\nend_s = {end_s}\nkind = \"frozen\"\n"
    );
    let run = run_stack("stuck_near_bound", &toml, &["--duration", "15"]);
    let text = describe(&run.output);
    assert!(run.output.status.success(), "horton up failed: {text}");
    let rows = &run.rows;
    let sc = &run.scenario;
    let t0 = run_start_ns(rows);
    let freeze_ns = t0 + (freeze_s * 1e9) as u64;
    let end_ns = t0 + (end_s * 1e9) as u64;
    let before: Vec<&TruthRow> = rows
        .iter()
        .filter(|r| r.mono_ns + 100_000_000 >= freeze_ns && r.mono_ns < freeze_ns)
        .collect();
    let stuck_at_c = before.last().expect("truth before the fault").temps_c[S1_MINUS];
    let mean_duty = before.iter().map(|r| r.duty[S1_MINUS]).sum::<f64>() / before.len() as f64;
    let during: Vec<&TruthRow> = rows
        .iter()
        .filter(|r| r.mono_ns >= freeze_ns && r.mono_ns < end_ns)
        .collect();
    let hottest = during
        .iter()
        .max_by(|a, b| a.temps_c[S1_MINUS].total_cmp(&b.temps_c[S1_MINUS]))
        .expect("truth in the window");
    let zero_ms = during
        .iter()
        .rev()
        .find(|r| r.duty[S1_MINUS] != 0.0)
        .map(|r| (r.mono_ns + sc.row_ns - freeze_ns) as f64 / 1e6);
    println!(
        "stuck reading: S1- stuck at {stuck_at_c:.2} C while heated at mean duty {mean_duty:.3}; \
         the wire reached {:.4} C {:.0} ms later; at zero for good after {zero_ms:?} ms",
        hottest.temps_c[S1_MINUS],
        (hottest.mono_ns - freeze_ns) as f64 / 1e6
    );
    assert!(
        (76.0..run.scenario.t_max_c - 1.0).contains(&stuck_at_c) && mean_duty > 0.5,
        "premise: S1- heating below the bound when the reading sticks \
         ({stuck_at_c:.2} C, mean duty {mean_duty:.3})"
    );
    // The robust bound first throttles a wire whose reading stopped moving
    // (a repeated reading no longer lowers the envelope's upper edge), so the
    // wire barely heats and the frozen detector trips later than from full
    // duty; the claim is that it is caught within the fault, and safe.
    let window_ms = (end_s - freeze_s) * 1e3;
    assert!(
        zero_ms.is_some_and(|zero| zero < window_ms),
        "the stuck reading was not caught within the {window_ms} ms fault: S1- driven until {zero_ms:?} ms"
    );
    assert_safe(rows, sc, "stuck reading near the bound");
}
