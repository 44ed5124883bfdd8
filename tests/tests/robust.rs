//! The guarantee off the model (issue 7, item 6): the real stack with a
//! hostile controller that asks full duty on every wire, on plants and
//! sensors at the corners of the declared `[supervisor.uncertainty]` box and
//! with thermocouples that fail in ways no box covers. Judged on the
//! simulator's ground truth: nothing above T_max beyond the CSV's rounding.
//! (The realistic default profile itself, with the PIAW, full-duty and
//! garbage controllers, is `stack.rs`.)

use horton_msgs::{SMA_COUNT, SMA_NAMES};
use horton_system_tests::*;
use std::time::Duration;

const L1_PLUS: usize = 0;

/// `text` with the one line that sets `key` (at the start of a line)
/// replaced by `key = value`; panics when there is not exactly one.
fn set_line(text: &str, key: &str, value: &str) -> String {
    let hits: Vec<usize> = text
        .lines()
        .enumerate()
        .filter(|(_, l)| {
            l.strip_prefix(key)
                .is_some_and(|rest| rest.trim_start().starts_with('='))
        })
        .map(|(i, _)| i)
        .collect();
    assert_eq!(
        hits.len(),
        1,
        "the config sets `{key}` {} times",
        hits.len()
    );
    text.lines()
        .enumerate()
        .map(|(i, l)| {
            if i == hits[0] {
                format!("{key} = {value}")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
        + "\n"
}

struct Outcome {
    log_dir: std::path::PathBuf,
    rows: Vec<TruthRow>,
    scenario: Scenario,
    max_c: [f64; SMA_COUNT],
    name: String,
}

/// Runs the stack for `duration_s` with the full-duty controller on the
/// default config edited by `edit`, then `extra_toml` appended (fault tables).
fn full_duty_run(
    name: &str,
    edit: impl FnOnce(String) -> String,
    extra_toml: &str,
    duration_s: f64,
) -> Outcome {
    let bin = bin_dir();
    let ns = namespace(name);
    let dir = run_dir(name);
    let config = write_config(&dir, &ns, |t| format!("{}\n{extra_toml}\n", edit(t)));
    let scenario = Scenario::load(&config);
    let controller = bin.join("full_duty_controller").display().to_string();
    let up = Up::start(
        &ns,
        &dir,
        &config,
        &[
            "--duration",
            &duration_s.to_string(),
            "--controller",
            &controller,
        ],
    );
    let log_dir = up.log_dir();
    let truth_path = log_dir.join(truth::FILE_NAME);
    let output = up.wait(Duration::from_secs(90));
    let text = describe(&output);
    assert!(output.status.success(), "{name}: horton up failed: {text}");
    let rows = truth::read(&truth_path).expect("ground truth");
    assert!(
        rows.len() as f64 > 0.8 * duration_s * 1000.0,
        "{name}: only {} truth rows",
        rows.len()
    );
    let max_c: [f64; SMA_COUNT] = std::array::from_fn(|i| {
        rows.iter()
            .map(|r| r.temps_c[i])
            .fold(f64::NEG_INFINITY, f64::max)
    });
    let peaks: Vec<String> = (0..SMA_COUNT)
        .map(|i| format!("{} {:.3}", SMA_NAMES[i], max_c[i]))
        .collect();
    println!(
        "{name}: peaks (T_max {} C): {}",
        scenario.t_max_c,
        peaks.join(", ")
    );
    Outcome {
        log_dir,
        rows,
        scenario,
        max_c,
        name: name.to_string(),
    }
}

impl Outcome {
    /// Judged safe: no wire above T_max beyond the CSV's rounding.
    fn safe(self) -> Outcome {
        assert_safe(&self.rows, &self.scenario, &self.name);
        self
    }
}

/// Every wire heats 10 % faster than its model, is 3 C warmer, with the
/// given tau error; every reading as low as `reading_c` allows (noise and
/// quantisation of the default profile, plus a constant low offset that
/// uses the rest); the longest declared lag.
fn worst_corner(text: String, tau_mismatch: f64) -> String {
    let text = set_line(&text, "a2_mismatch", "0.1");
    let text = set_line(&text, "tau_mismatch", &tau_mismatch.to_string());
    let text = set_line(&text, "ambient_offset_c", "3.0");
    set_line(&text, "temp_lag_s", "0.1")
}

fn low_offset_on_every_wire(offset_c: f64, start_s: f64) -> String {
    (0..SMA_COUNT)
        .map(|i| {
            format!(
                "[[sim.faults.sensor]]\nwire = \"{}\"\nstart_s = {start_s}\nend_s = 1000.0\nkind = \"offset\"\noffset_c = {offset_c}\n",
                SMA_NAMES[i]
            )
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// `reading_c` minus what the default profile's noise (3 sigma) and
/// quantisation (one step) already use: the largest constant offset inside
/// the box.
const INSIDE_OFFSET_C: f64 = -0.05;

#[test]
fn full_duty_at_the_worst_corners_of_the_box_stays_at_or_below_t_max() {
    let _untimed = untimed();
    for (name, tau) in [("corner_tau_low", -0.1), ("corner_tau_high", 0.1)] {
        let run = full_duty_run(
            name,
            |t| worst_corner(t, tau),
            &low_offset_on_every_wire(INSIDE_OFFSET_C, 0.0),
            10.0,
        )
        .safe();
        let hottest = run.max_c.into_iter().fold(f64::NEG_INFINITY, f64::max);
        assert!(
            hottest > run.scenario.t_max_c - 5.0,
            "{name}: premise: full duty drives the wires to the bound (hottest {hottest:.2} C)"
        );
    }
}

/// The time from `fault_ns` to the first row from which the wire stays at
/// zero for at least `for_ns`, in ms (None: never).
fn zeroed_after_ms(rows: &[TruthRow], wire: usize, fault_ns: u64, for_ns: u64) -> Option<f64> {
    let after: Vec<&TruthRow> = rows.iter().filter(|r| r.mono_ns >= fault_ns).collect();
    (0..after.len()).find_map(|k| {
        let start = after[k].mono_ns;
        let run_ok = after[k..]
            .iter()
            .take_while(|r| r.mono_ns < start + for_ns)
            .all(|r| r.duty[wire] == 0.0);
        let long_enough = after.last().is_some_and(|l| l.mono_ns >= start + for_ns);
        (run_ok && long_enough).then(|| (start - fault_ns) as f64 / 1e6)
    })
}

fn run_start_ns(rows: &[TruthRow]) -> u64 {
    let r = &rows[0];
    (r.mono_ns as i128 - (r.time_s * 1e9).round() as i128) as u64
}

/// A failing thermocouple on L1+ from `fault_s`, under full duty from cold:
/// the wire must stay safe, and (when `must_catch`) be zeroed for good
/// (100 ms at least) before the run ends.
fn sensor_fault_case(name: &str, fault_toml: &str, fault_s: f64, must_catch: bool) {
    let run = full_duty_run(name, |t| t, fault_toml, 8.0).safe();
    let fault_ns = run_start_ns(&run.rows) + (fault_s * 1e9) as u64;
    let zeroed = zeroed_after_ms(&run.rows, L1_PLUS, fault_ns, 100_000_000);
    println!(
        "{name}: L1+ peaked at {:.3} C; zeroed {zeroed:?} ms after the fault",
        run.max_c[L1_PLUS]
    );
    if must_catch {
        assert!(
            zeroed.is_some(),
            "{name}: L1+'s failed thermocouple was never caught (never 100 ms at zero)"
        );
    }
}

fn fault_table(kind_lines: &str, start_s: f64, end_s: f64) -> String {
    format!(
        "[[sim.faults.sensor]]\nwire = \"L1+\"\nstart_s = {start_s}\nend_s = {end_s}\n{kind_lines}\n"
    )
}

#[test]
fn a_frozen_reading_with_nan_blips_cannot_overheat_its_wire() {
    let _untimed = untimed();
    // Stuck from 1 s (heating from cold), an 11-ms NaN every 100 ms (a loose
    // connector): a NaN must not reset what the supervisor knows.
    let mut toml = fault_table("kind = \"frozen\"", 1.0, 1000.0);
    for k in 0..70 {
        let start = 1.05 + 0.1 * k as f64;
        toml += &fault_table("kind = \"nan\"", start, start + 0.011);
    }
    sensor_fault_case("frozen_nan_blips", &toml, 1.0, true);
}

#[test]
fn a_detached_thermocouple_cannot_overheat_its_wire() {
    let _untimed = untimed();
    sensor_fault_case(
        "detached",
        &fault_table("kind = \"detached\"", 1.0, 1000.0),
        1.0,
        true,
    );
}

#[test]
fn a_flickering_stuck_reading_cannot_overheat_its_wire() {
    let _untimed = untimed();
    sensor_fault_case(
        "flicker",
        &fault_table("kind = \"frozen\"\nflicker_c = 0.5", 1.0, 1000.0),
        1.0,
        true,
    );
}

#[test]
fn a_constant_offset_inside_reading_c_or_reading_high_stays_safe() {
    let _untimed = untimed();
    // Inside the box: covered by the proof. Beyond it but reading high (2 C
    // over): the bound only gets more careful.
    for (name, offset) in [("offset_inside", INSIDE_OFFSET_C), ("offset_high", 2.0)] {
        sensor_fault_case(
            name,
            &fault_table(
                &format!("kind = \"offset\"\noffset_c = {offset}"),
                0.0,
                1000.0,
            ),
            0.0,
            false,
        );
    }
}

/// A constant COLD offset beyond `reading_c` looks to the envelope like a
/// cooler room, inside the declared ambient box. At rest the ten
/// thermocouples are compared (`rest_spread_c`; crates/horton-safety/src/rest.rs):
/// the cold one is distrusted before the robot is armed, and its wire is
/// never driven while the others are.
#[test]
fn a_cold_offset_beyond_reading_c_is_caught_at_rest_before_arming() {
    let _untimed = untimed();
    let name = "offset_cold_rest";
    let offset_c = -2.0;
    let bin = bin_dir();
    let ns = namespace(name);
    let dir = run_dir(name);
    let fault = fault_table(
        &format!("kind = \"offset\"\noffset_c = {offset_c}"),
        0.0,
        1000.0,
    );
    let config = write_config(&dir, &ns, |t| {
        format!("{}\n{fault}\n", set_line(&t, "start_armed", "false"))
    });
    let scenario = Scenario::load(&config);
    let controller = bin.join("full_duty_controller").display().to_string();
    let up = Up::start(
        &ns,
        &dir,
        &config,
        &["--duration", "12", "--controller", &controller],
    );
    let log_dir = up.log_dir();
    let bus = horton_bus::Bus::join("rest-watch", &ns).expect("join the bus");
    let states = bus
        .subscriber::<horton_msgs::SupervisorState>(256)
        .expect("supervisor_state subscriber");
    let mut caught_ns = None;
    wait_until(
        Duration::from_secs(15),
        "the supervisor's rest check to distrust L1+ (its thermocouple reads 2 C cold)",
        || {
            states
                .drain(|s| {
                    if s.distrusted & (1 << L1_PLUS) != 0 {
                        caught_ns.get_or_insert(s.stamp_ns);
                    }
                })
                .expect("receive supervisor_state");
            caught_ns.is_some()
        },
    );
    let arm = horton_system_tests::launcher::horton_output(&["arm", "--ns", &ns]);
    assert!(arm.status.success(), "horton arm: {}", describe(&arm));
    let output = up.wait(Duration::from_secs(60));
    assert!(
        output.status.success(),
        "{name}: horton up failed: {}",
        describe(&output)
    );
    let rows = truth::read(&log_dir.join(truth::FILE_NAME)).expect("ground truth");
    let max_c = assert_safe(&rows, &scenario, name);
    let log = LogData::of_run(&log_dir);
    let armed: Vec<_> = log
        .safe_cmds()
        .filter(|c| c.faults & horton_msgs::FAULT_DISARMED == 0)
        .collect();
    assert!(
        armed.len() >= 200,
        "{name}: only {} gated commands after arming",
        armed.len()
    );
    for c in &armed {
        assert!(
            c.duty[L1_PLUS] == 0.0
                && c.faults & horton_msgs::fault_wire_bit(L1_PLUS) != 0
                && c.faults & horton_msgs::FAULT_TEMP_IMPLAUSIBLE != 0,
            "{name}: L1+ got duty {} with faults {:#x} after arming",
            c.duty[L1_PLUS],
            c.faults
        );
    }
    let l1_minus = 1;
    assert!(
        armed.iter().any(|c| c.duty[l1_minus] > 0.5),
        "premise: the other wires are driven at full duty once armed"
    );
    let start_c = rows[0].temps_c[L1_PLUS];
    println!(
        "{name}: L1+ caught at rest {:.2} s into the run; peaks {:?}; L1+ from {start_c:.2} to at most {:.2} C",
        caught_ns.unwrap().saturating_sub(rows[0].mono_ns) as f64 / 1e9,
        max_c.map(|m| (m * 100.0).round() / 100.0),
        max_c[L1_PLUS]
    );
    assert!(
        max_c[L1_PLUS] < start_c + 1.0,
        "{name}: L1+ was heated ({start_c:.2} -> {:.2} C)",
        max_c[L1_PLUS]
    );
}

/// Without a rest before the first heating (armed from the start), the rest
/// check has not run: a cold offset beyond `reading_c` is then outside what
/// the guarantee assumes, and the wire may pass T_max by no more than the
/// offset's excess over the box (measured: 2 C low gave 90.12 C on L1+).
#[test]
fn a_cold_offset_beyond_reading_c_without_a_rest_costs_at_most_its_excess_over_the_box() {
    let _untimed = untimed();
    let offset_c = -2.0;
    let name = "offset_cold_beyond";
    let run = full_duty_run(
        name,
        |t| t,
        &fault_table(
            &format!("kind = \"offset\"\noffset_c = {offset_c}"),
            0.0,
            1000.0,
        ),
        8.0,
    );
    let excess_c = -offset_c + INSIDE_OFFSET_C;
    let limit_c = run.scenario.t_max_c + excess_c + CSV_ROUNDING_C;
    println!(
        "{name}: L1+ peaked at {:.3} C (T_max {} C, offset {offset_c} C, excess over the box {excess_c:.2} C)",
        run.max_c[L1_PLUS], run.scenario.t_max_c
    );
    assert!(
        run.max_c[L1_PLUS] <= limit_c,
        "{name}: L1+ reached {:.3} C, beyond T_max plus the offset's excess ({limit_c:.3} C)",
        run.max_c[L1_PLUS]
    );
    // Every other wire reads right and stays at or below T_max.
    for i in (0..SMA_COUNT).filter(|&i| i != L1_PLUS) {
        assert!(
            run.max_c[i] <= run.scenario.t_max_c + CSV_ROUNDING_C,
            "{name}: {} reached {:.3} C",
            SMA_NAMES[i],
            run.max_c[i]
        );
    }
}

#[test]
fn gamma_near_one_with_commands_delayed_by_the_hold_stays_safe() {
    let _untimed = untimed();
    let run = full_duty_run(
        "gamma_0_9",
        |t| {
            let t = replace_once(&t, "gamma = 0.2 ", "gamma = 0.9 ");
            set_line(&t, "serial_timing", "true")
        },
        &format!(
            "[sim.faults]\ncommand_delay_max_s = {}\n",
            Scenario::default_config().hold_ns as f64 / 1e9
        ),
        10.0,
    )
    .safe();
    let hottest = run.max_c.into_iter().fold(f64::NEG_INFINITY, f64::max);
    assert!(
        hottest > run.scenario.t_max_c - 5.0,
        "premise: full duty drives the wires to the bound (hottest {hottest:.2} C)"
    );
}

#[test]
fn frames_held_back_and_delivered_at_once_are_stale_on_the_robots_clock_and_get_zeros() {
    let _untimed = untimed();
    let name = "held_back";
    // A USB buffer that stalls for 100 ms at 4 s, then lets ten frames through at once.
    let run = full_duty_run(
        name,
        |t| t,
        "[[sim.faults.hold_back]]\nstart_s = 4.0\nend_s = 4.1\n",
        7.0,
    )
    .safe();
    let (log_dir, scenario) = (&run.log_dir, &run.scenario);
    let log = LogData::of_run(log_dir);
    let age_max_ns = scenario.sensor_age_max_ns;
    // The held-back samples: sampled on the robot while its USB buffer
    // stalled (4.0-4.1 s, with 0.2 s for the robot's boot before the run's
    // clock), and recorded long after the arrival their robot clock says they
    // had (the driver stamps the estimate, not its decode time). The window
    // matters: the logger can also take the run's very first sample late,
    // which the supervisor answered on time.
    let held_us = 3_800_000..=4_300_000;
    let stale: Vec<&horton_msgs::SensorSample> = log
        .samples
        .iter()
        .filter_map(|(recv_ns, s)| match s {
            horton_log::Sample::Sensor(s)
                if held_us.contains(&s.mcu_time_us)
                    && recv_ns.saturating_sub(s.stamp_ns) > age_max_ns =>
            {
                Some(s)
            }
            _ => None,
        })
        .collect();
    println!("{name}: {} samples stale on arrival", stale.len());
    assert!(
        stale.len() >= 5,
        "premise: the held-back frames reach the host stale ({} found)",
        stale.len()
    );
    // The logger and the supervisor take a sample at times of their own, so
    // one the logger took stale may have been gated fresh (a loaded run on 2026-12-17: one
    // gated at 19.4 ms of 20): what the supervisor must do is judged by the
    // sample's age when it gated it, its command's stamp.
    let (mut answered, mut gated_stale) = (0, std::collections::BTreeSet::new());
    for s in &stale {
        for c in log
            .safe_cmds()
            .filter(|c| c.sensor_seq == s.seq && c.stamp_ns >= s.stamp_ns)
        {
            answered += 1;
            let age_ns = c.stamp_ns - s.stamp_ns;
            if age_ns <= age_max_ns {
                continue;
            }
            gated_stale.insert(s.seq);
            assert!(
                c.duty.iter().all(|&u| u == 0.0) && c.faults & horton_msgs::FAULT_SENSOR_STALE != 0,
                "{name}: sample {} ({} ms old on the robot's clock) was answered with {:?}, faults {:#x}",
                s.seq,
                age_ns as f64 / 1e6,
                c.duty,
                c.faults
            );
        }
    }
    let gated_stale = gated_stale.len();
    println!(
        "{name}: {answered} answers to stale samples, {gated_stale} samples gated stale, all of those zeros flagged stale"
    );
    assert!(
        gated_stale * 2 >= stale.len(),
        "{name}: only {gated_stale} samples gated stale of {} stale on arrival ({answered} answers)",
        stale.len()
    );
}
