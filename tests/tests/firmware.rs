//! The real firmware (firmware/horton.elf) under simavr, through
//! `horton up` with `robot.port = "simavr"` (horton-hil): its codec against
//! PROTOCOL.md's vectors, the default scenario on the ground truth, and its
//! own hold watchdog after a driver SIGKILL. Needs gcc-avr, avr-libc,
//! simavr, libsimavr-dev and libelf-dev (see firmware/README.md).

use horton_system_tests::*;
use std::process::Command;
use std::time::Duration;

const T_MAX_C: f64 = 90.0;
/// The CSV keeps 4 decimals: allow only that rounding.
const CSV_ROUNDING_C: f64 = 1e-3;
const HOLD_MS: f64 = 20.0;

fn make(args: &[&str]) -> String {
    let out = Command::new("make")
        .arg("-C")
        .arg(repo_root().join("firmware"))
        .args(args)
        .output()
        .expect("cannot run make (is it installed?)");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.status.success(),
        "make -C firmware {args:?} failed:\n{text}"
    );
    text
}

/// A config for the firmware: the default one with the robot on simavr.
fn firmware_config(name: &str) -> (String, std::path::PathBuf, std::path::PathBuf) {
    firmware_config_with(name, "")
}

/// The same with `extra` appended to the config's text.
fn firmware_config_with(
    name: &str,
    extra: &str,
) -> (String, std::path::PathBuf, std::path::PathBuf) {
    make(&[]);
    bin_dir();
    let ns = namespace(name);
    let dir = run_dir(name);
    let config = write_config(&dir, &ns, |t| {
        assert!(
            t.contains("port = \"sim\""),
            "the default config's robot port"
        );
        t.replacen("port = \"sim\"", "port = \"simavr\"", 1) + extra
    });
    (ns, dir, config)
}

#[test]
fn firmware_codec_matches_the_protocol_vectors() {
    let text = make(&["test"]);
    assert!(text.contains("codec_test: ok"), "{text}");
}

/// The default scenario against the firmware on the lockstep clock (the
/// MCU's, docs/ARCHITECTURE.md section 11): what the firmware and the stack
/// do together, whatever this machine's speed. horton-hil runs the MCU 2-3x
/// faster than real time on a quiet 2-core VM, but a CI machine whose vCPUs
/// are stolen for tens of ms at a time cannot hold it in step with real time
/// (stale frames, zeros, limbs that sag): the settling claim is about the
/// control, not about the machine. The real-time runs below (the hold after
/// a driver SIGKILL, line faults) check safety and timing on the wall clock.
#[test]
fn default_scenario_against_the_firmware_is_safe_and_settles() {
    let _serial = serial();
    let (_ns, dir, config) = firmware_config("fw_full");
    let up = Up::start(&_ns, &dir, &config, &["--lockstep", "--duration", "25"]);
    let log_dir = up.log_dir();
    let output = up.wait(Duration::from_secs(120));
    let text = describe(&output);
    println!("{text}");
    assert!(output.status.success(), "horton up failed: {text}");
    let hil = std::fs::read_to_string(log_dir.join("sim.log")).unwrap_or_default();
    println!("horton-hil's log (tail):");
    for l in hil
        .lines()
        .rev()
        .take(4)
        .collect::<Vec<_>>()
        .into_iter()
        .rev()
    {
        println!("  {l}");
    }
    assert!(
        hil.contains("simulated ATmega2560") && hil.contains("lockstep: the run starts"),
        "the robot was not horton-hil on the lockstep clock:\n{hil}"
    );
    // The driver opens the port as the run starts: the board resets then
    // (DTR, as a Mega does), once, and never else.
    let opens = hil
        .lines()
        .filter(|l| l.contains("the port was opened: the board resets"))
        .count();
    assert_eq!(opens, 1, "one reset as the driver opened the port:\n{hil}");
    assert!(
        !hil.lines()
            .any(|l| l.contains("the firmware rebooted") && !l.contains("the port was opened")),
        "the firmware reset during the run:\n{hil}"
    );
    let counters = last_counters(&hil);
    // The boot that ran was the port's reset (EXTRF); whether the boot
    // before it got as far as counting itself depends on where in its
    // start-up the open came.
    assert!(
        counters.contains("(reset cause 0x02)"),
        "the last boot was not the external reset of the port's opening: {counters}"
    );
    // Every sensor frame answered in time, none waited on.
    let summary = hil
        .lines()
        .find(|l| l.contains("horton-hil: lockstep:") && l.contains("answers late"))
        .unwrap_or_else(|| panic!("no lockstep summary:\n{hil}"));
    assert!(
        summary.contains(" 0 answers late, 0 participant deadlines late"),
        "{summary}"
    );
    assert_eq!(counter(&hil, "hold expiries"), 0, "the hold lapsed: {hil}");

    let rows = truth::read(&log_dir.join(truth::FILE_NAME)).expect("ground truth");
    assert_eq!(rows.len(), 25_001, "one row per simulated ms of the 25 s");
    let max = max_temps(&rows);
    println!("max ground-truth temperature per wire {max:.3?}");
    for (i, m) in max.iter().enumerate() {
        assert!(
            *m <= T_MAX_C + CSV_ROUNDING_C,
            "wire {i} reached {m:.4} C > T_max {T_MAX_C} C"
        );
    }
    // As against horton-sim (tests/tests/stack.rs): the reachable limbs
    // settle on their setpoints over the last 3 s.
    let setpoint = [10.0, -5.0, 8.0, -10.0, 5.0];
    let tolerance_deg = 1.5;
    let t_end = rows.last().unwrap().time_s;
    let tail: Vec<&TruthRow> = rows.iter().filter(|r| r.time_s > t_end - 3.0).collect();
    for limb in [0, 1, 2, 4] {
        let mean = tail.iter().map(|r| r.angles_deg[limb]).sum::<f64>() / tail.len() as f64;
        println!(
            "limb {limb}: mean angle over the last 3 s {mean:.2} deg, setpoint {}",
            setpoint[limb]
        );
        assert!(
            (mean - setpoint[limb]).abs() < tolerance_deg,
            "limb {limb} settled at {mean:.2} deg, setpoint {}",
            setpoint[limb]
        );
    }
}

#[test]
fn driver_sigkill_the_firmwares_hold_zeroes_every_output() {
    let _serial = serial();
    let (ns, dir, config) = firmware_config("fw_kill");
    let up = Up::start(&ns, &dir, &config, &["--duration", "14"]);
    let log_dir = up.log_dir();
    wait_until(
        Duration::from_secs(40),
        "the firmware to drive a wire (non-zero duty in the ground truth)",
        || last_truth(&log_dir).is_some_and(|r| r.time_s > 5.0 && !all_zero(&r)),
    );
    let hil_log = || std::fs::read_to_string(log_dir.join("sim.log")).unwrap_or_default();
    let before = hil_log()
        .lines()
        .filter(|l| l.contains(OUTPUTS_ZEROED))
        .count();
    // Kill while a wire is driven, so that the hold has something to zero.
    wait_until(Duration::from_secs(5), "a driven instant", || {
        last_truth(&log_dir).is_some_and(|r| !all_zero(&r))
    });
    let (pid, _, _) = service_status(&ns, "driver").expect("the launcher's state file");
    let pid = pid.expect("the driver runs");
    // SAFETY: kill(2) on the driver's pid from the launcher's state file.
    assert_eq!(unsafe { libc::kill(pid as i32, libc::SIGKILL) }, 0);
    let t_kill = monotonic_ns();
    let mut line = String::new();
    wait_until(
        Duration::from_secs(5),
        "horton-hil to report the firmware zeroing the outputs",
        || {
            let log = hil_log();
            let found: Vec<&str> = log.lines().filter(|l| l.contains(OUTPUTS_ZEROED)).collect();
            if found.len() > before {
                line = found[before].to_string();
                true
            } else {
                false
            }
        },
    );
    let held_ms = zeroed_after_ms(&line);
    println!("after the driver's SIGKILL: {line}");
    println!(
        "the firmware's hold zeroed every output {held_ms:.3} ms (MCU clock) after the last command"
    );
    assert!(
        held_ms <= HOLD_MS + 1.0,
        "the outputs stayed on {held_ms:.3} ms > hold {HOLD_MS} ms + 1 ms"
    );
    assert!(
        held_ms >= HOLD_MS - 1.0,
        "zeroed before the hold lapsed: {held_ms:.3} ms"
    );
    // On the ground truth (wall clock) too: zero within the last command's
    // wire time + the hold + a slice, and 20 ms for the harness's pacing: a
    // command enters the MCU at the slice where the harness read it, and
    // a harness catching up after a stall maps that slice to the wall
    // clock as it should have run (the strict figure is the MCU's above).
    wait_until(Duration::from_secs(5), "ground truth past the kill", || {
        last_truth(&log_dir).is_some_and(|r| r.mono_ns > t_kill + 200_000_000)
    });
    let rows = truth::read(&log_dir.join(truth::FILE_NAME)).expect("ground truth");
    let (zero_ns, _) = zero_and_resume(&rows, t_kill);
    let after_ms = zero_ns as f64 * 1e-6;
    println!("ground truth: every output zero {after_ms:.2} ms after the kill");
    assert!(
        after_ms <= HOLD_MS + 2.8 + 0.5 + 20.0,
        "the ground truth shows outputs on {after_ms:.2} ms after the kill"
    );
    let output = up.wait(Duration::from_secs(60));
    println!("{}", describe(&output));
}

#[test]
fn garbage_and_bit_flips_on_the_uart_are_counted_and_the_stack_carries_on() {
    let _serial = serial();
    let faults = "\n[sim.faults]\nbit_flip_rate = 0.0005\ngarbage_rate = 0.05\n";
    let (ns, dir, config) = firmware_config_with("fw_garbage", faults);
    let up = Up::start(&ns, &dir, &config, &["--lockstep", "--duration", "12"]);
    let log_dir = up.log_dir();
    let output = up.wait(Duration::from_secs(60));
    let text = describe(&output);
    assert!(output.status.success(), "horton up failed: {text}");
    let hil = std::fs::read_to_string(log_dir.join("sim.log")).unwrap_or_default();
    assert!(
        hil.contains("injecting line faults"),
        "no faults injected:\n{hil}"
    );
    assert!(
        !hil.lines()
            .any(|l| l.contains("the firmware rebooted") && !l.contains("the port was opened")),
        "the firmware reset:\n{hil}"
    );
    let dropped = counter(&hil, "bad crc")
        + counter(&hil, "malformed")
        + counter(&hil, "oversize")
        + counter(&hil, "bad version");
    let ok = counter(&hil, "rx ok");
    let commands = counter(&hil, "commands");
    println!(
        "firmware under line faults: {ok} frames ok, {dropped} dropped, {commands} commands applied"
    );
    assert!(
        dropped > 0,
        "no corrupt frame reached the firmware's counters:\n{hil}"
    );
    // The stack carries on: of the ~1200 sensor frames of 12 s, each
    // answered by a command, all but the few that either corruption hit
    // got through.
    assert!(commands > 1000, "only {commands} commands applied in 12 s");
    let rows = truth::read(&log_dir.join(truth::FILE_NAME)).expect("ground truth");
    let max = max_temps(&rows);
    for (i, m) in max.iter().enumerate() {
        assert!(*m <= T_MAX_C + CSV_ROUNDING_C, "wire {i} reached {m:.4} C");
    }
    assert!(
        rows.iter().any(|r| r.time_s > 6.0 && !all_zero(r)),
        "the robot was not driven in the second half"
    );
}
