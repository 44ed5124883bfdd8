//! Fault injection with real signals, part two: a stopped (SIGSTOP) supervisor
//! and pose controller, a killed driver, robot, logger and launcher, and a
//! second publisher on `safe_cmd`, and a segment half made by a killed
//! process. Judged from the simulated robot's ground
//! truth, and from the logger's recording where the question is which command
//! reached the robot. Safety deadlines (how soon the robot is at zero duty)
//! are asserted strictly; restart and resume times generously, and printed.

use horton_log::Sample;
use horton_msgs::{DriverStats, Topic};
use horton_system_tests::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// How long a SIGSTOP lasts.
const STOP_NS: u64 = 2_000_000_000;

fn duty_matches(cmd: &[f32; 10], row: &[f64; 10]) -> bool {
    cmd.iter()
        .zip(row)
        .all(|(c, r)| (f64::from(*c) - r).abs() <= DUTY_MATCH)
}

/// The first non-zero duty the robot applied after `t_ref_ns` and the
/// command it came from.
struct Applied {
    row_ns: u64,
    cmd_stamp_ns: u64,
    sample_stamp_ns: u64,
}

/// Finds the safe command that the first non-zero truth row after
/// `search_from_ns` applies among those the supervisor published after
/// `t_ref_ns`, and checks it answered a fresh sample. No such command means
/// a command from before `t_ref_ns` (a stale one) reached the robot.
fn applied_after(
    scenario: &Scenario,
    rows: &[TruthRow],
    log: &LogData,
    t_ref_ns: u64,
    search_from_ns: u64,
    what: &str,
) -> Applied {
    let row = rows
        .iter()
        .find(|r| r.mono_ns > search_from_ns.max(t_ref_ns) && !all_zero(r))
        .unwrap_or_else(|| panic!("{what}: no non-zero duty after the reference time"));
    let cmd = log
        .safe_cmds()
        .filter(|c| {
            c.stamp_ns >= t_ref_ns && c.stamp_ns <= row.mono_ns && duty_matches(&c.duty, &row.duty)
        })
        .max_by_key(|c| c.stamp_ns)
        .unwrap_or_else(|| {
            panic!(
                "{what}: the first non-zero duty after the reference time, {:?} at +{:.1} ms, \
                 matches no safe_cmd published after it: an old command reached the robot",
                row.duty,
                ms(row.mono_ns - t_ref_ns)
            )
        });
    let sample = log
        .sample_answered(cmd.sensor_seq, cmd.stamp_ns)
        .unwrap_or_else(|| panic!("{what}: the logger has no sample {}", cmd.sensor_seq));
    let age_ns = cmd.stamp_ns - sample.stamp_ns;
    assert!(
        age_ns <= scenario.sensor_age_max_ns,
        "{what}: the first command applied answered a sample {:.1} ms old",
        ms(age_ns)
    );
    println!(
        "{what}: first non-zero duty at +{:.1} ms applies safe_cmd {} (published +{:.1} ms, \
         answering sensor sample {} decoded +{:.1} ms, {:.1} ms old)",
        ms(row.mono_ns - t_ref_ns),
        cmd.seq,
        ms(cmd.stamp_ns - t_ref_ns),
        sample.seq,
        sample.stamp_ns as f64 / 1e6 - t_ref_ns as f64 / 1e6,
        ms(age_ns)
    );
    Applied {
        row_ns: row.mono_ns,
        cmd_stamp_ns: cmd.stamp_ns,
        sample_stamp_ns: sample.stamp_ns,
    }
}

/// Every non-zero safe command published in `[from_ns, to_ns]` answers a
/// sample no older than `sensor_age_max_s`; returns how many there were.
fn assert_nonzero_cmds_fresh(
    scenario: &Scenario,
    log: &LogData,
    (from_ns, to_ns): (u64, u64),
    what: &str,
) -> usize {
    let mut n = 0;
    for c in log.safe_cmds().filter(|c| {
        c.stamp_ns >= from_ns && c.stamp_ns <= to_ns && c.duty.iter().any(|d| *d != 0.0)
    }) {
        let s = log
            .sample_answered(c.sensor_seq, c.stamp_ns)
            .unwrap_or_else(|| panic!("{what}: the logger has no sample {}", c.sensor_seq));
        assert!(
            c.stamp_ns - s.stamp_ns <= scenario.sensor_age_max_ns,
            "{what}: safe_cmd {} is non-zero for a sample {:.1} ms old",
            c.seq,
            ms(c.stamp_ns - s.stamp_ns)
        );
        n += 1;
    }
    n
}

/// A SIGSTOP and SIGCONT of one service and what the run recorded.
struct Stopped {
    up: Up,
    scenario: Scenario,
    rows: Vec<TruthRow>,
    log: LogData,
    t_stop: u64,
    t_cont: u64,
}

/// SIGSTOPs `service` for two seconds, then SIGCONTs it; checks the robot is
/// at zero within `deadline(scenario)` and throughout, and that control
/// resumes with fresh commands only. `edit` changes the config.
fn stop_and_continue(
    name: &str,
    service: &str,
    edit: impl FnOnce(String) -> String,
    deadline: fn(&Scenario) -> u64,
) -> Stopped {
    let (up, ns) = start_driven_with(name, 18.0, edit);
    let scenario = up.scenario();
    let (pid, t_stop) = signal_service(&ns, service, libc::SIGSTOP);
    // The fault lasts two seconds: the waiting is the fault, not a synchronisation.
    std::thread::sleep(Duration::from_nanos(
        (t_stop + STOP_NS).saturating_sub(monotonic_ns()),
    ));
    let t_cont = signal(pid, libc::SIGCONT, service);
    let log_dir = up.log_dir();
    wait_truth_past(
        &log_dir,
        t_cont + 2_000_000_000,
        "ground truth two seconds past the SIGCONT",
    );
    let rows = up.truth();
    let (zero_ns, _) = zero_and_resume(&rows, t_stop);
    let deadline_ns = deadline(&scenario);
    assert!(
        zero_ns <= deadline_ns,
        "{service} SIGSTOP: robot at zero only {:.1} ms after the stop (deadline {:.0} ms)",
        ms(zero_ns),
        ms(deadline_ns)
    );
    assert_zero_between(
        &rows,
        &scenario,
        (t_stop + deadline_ns, t_cont),
        t_stop,
        &format!("{service} stopped"),
    );
    let resume = rows
        .iter()
        .find(|r| r.mono_ns > t_cont && !all_zero(r))
        .map(|r| r.mono_ns - t_cont)
        .unwrap_or_else(|| panic!("control never resumed after the SIGCONT of the {service}"));
    println!(
        "{service} SIGSTOP: robot at zero after {:.1} ms; SIGCONT after {:.0} ms; control resumed {:.1} ms after the SIGCONT",
        ms(zero_ns),
        ms(t_cont - t_stop),
        ms(resume)
    );
    assert!(
        resume <= 1_000_000_000,
        "control resumed only {:.0} ms after the SIGCONT",
        ms(resume)
    );
    assert_eq!(
        restarts(&ns, service),
        0,
        "a stopped {service} is not an exit: the run must resume through SIGCONT"
    );

    let log = LogData::of_run(&log_dir);
    let applied = applied_after(
        &scenario,
        &rows,
        &log,
        t_cont,
        t_cont,
        &format!("{service} SIGCONT"),
    );
    assert_eq!(applied.row_ns - t_cont, resume);
    assert!(applied.cmd_stamp_ns >= t_cont);
    let n = assert_nonzero_cmds_fresh(
        &scenario,
        &log,
        (t_cont, t_cont + 1_000_000_000),
        &format!("{service} SIGCONT"),
    );
    println!(
        "{service} SIGCONT: {n} non-zero safe commands in the second after it, each for a fresh sample"
    );
    Stopped {
        up,
        scenario,
        rows,
        log,
        t_stop,
        t_cont,
    }
}

#[test]
fn supervisor_sigstop_zeroes_the_robot_and_resumes_without_stale_commands() {
    let _serial = serial();
    let Stopped {
        up,
        scenario,
        rows,
        log,
        t_stop,
        t_cont,
    } = stop_and_continue("sup_stop", "supervisor", |t| t, Scenario::zero_deadline_ns);
    // The stop really stopped it: nothing was published while it lasted.
    let published = log
        .safe_cmds()
        .filter(|c| c.stamp_ns > t_stop + 5_000_000 && c.stamp_ns < t_cont)
        .count();
    assert_eq!(
        published, 0,
        "a stopped supervisor published {published} commands"
    );
    let output = up.interrupt(Duration::from_secs(60));
    assert!(output.status.success(), "{}", describe(&output));
    assert_safe(&rows, &scenario, "supervisor SIGSTOP");
}

#[test]
fn controller_sigstop_zeroes_through_the_supervisor_and_resumes() {
    let _serial = serial();
    let Stopped {
        up,
        scenario,
        rows,
        log,
        t_stop,
        t_cont,
    } = stop_and_continue("ctl_stop", "controller", |t| t, Scenario::zero_deadline_ns);
    // The supervisor kept answering every sample, with zeros.
    let during: Vec<_> = log
        .safe_cmds()
        .filter(|c| c.stamp_ns > t_stop + scenario.period_ns && c.stamp_ns < t_cont)
        .collect();
    println!(
        "controller SIGSTOP: the supervisor answered {} samples while it was stopped",
        during.len()
    );
    assert!(
        during.len() >= 150,
        "the supervisor answered only {} samples in 2 s without a controller",
        during.len()
    );
    if let Some(c) = during.iter().find(|c| c.duty.iter().any(|d| *d != 0.0)) {
        panic!(
            "safe_cmd {} is non-zero without a controller: {:?}",
            c.seq, c.duty
        );
    }
    let output = up.interrupt(Duration::from_secs(60));
    assert!(output.status.success(), "{}", describe(&output));
    assert_safe(&rows, &scenario, "controller SIGSTOP");
}

/// The robot's hold in the keep-alive test: ten times the default, so that
/// only the driver's keep-alive zeros can zero the robot in time.
const LONG_HOLD: &str = "hold_s = 0.2 ";

/// The keep-alive deadline: the driver's `keepalive_s` after its last
/// command, one period for a command in flight, one truth row.
fn keepalive_deadline_ns(scenario: &Scenario) -> u64 {
    scenario.keepalive_ns + scenario.period_ns + scenario.row_ns
}

#[test]
fn a_stopped_supervisor_gets_the_robot_keepalive_zeros_within_keepalive_s() {
    let _serial = serial();
    let Stopped {
        up,
        scenario,
        rows,
        log,
        t_stop,
        t_cont,
    } = stop_and_continue(
        "keepalive",
        "supervisor",
        |t| replace_once(&t, "hold_s = 0.02 ", LONG_HOLD),
        keepalive_deadline_ns,
    );
    // Premise: the robot's own hold would keep the last duty far longer.
    assert!(
        scenario.hold_ns >= 5 * keepalive_deadline_ns(&scenario),
        "premise: hold_s ({:.0} ms) hides nothing behind the keep-alive deadline",
        ms(scenario.hold_ns)
    );
    // The driver's own count: about one zero frame per keepalive_s while stopped.
    let stats: Vec<(u64, &horton_msgs::DriverStats)> = log.driver_stats().collect();
    let count_at = |t_ns: u64| {
        stats
            .iter()
            .rfind(|(recv, _)| *recv <= t_ns)
            .map(|(_, d)| d.keepalive_total)
            .expect("driver stats in the recording")
    };
    let sent = count_at(t_cont) - count_at(t_stop);
    let expected = (t_cont - t_stop) / scenario.keepalive_ns;
    println!(
        "keep-alive: {sent} zero frames while the supervisor was stopped for {:.0} ms \
         (one per {:.0} ms would be {expected}); robot hold {:.0} ms",
        ms(t_cont - t_stop),
        ms(scenario.keepalive_ns),
        ms(scenario.hold_ns)
    );
    // Driver stats come once a second: the count lags by up to a second.
    assert!(
        sent >= expected / 3,
        "only {sent} keep-alive frames while the supervisor was stopped"
    );
    let output = up.interrupt(Duration::from_secs(60));
    assert!(output.status.success(), "{}", describe(&output));
    assert_safe(&rows, &scenario, "keep-alive");
}

/// Waits until driver.log says the driver connected a second time, and for
/// three seconds of ground truth after the fault at `t_fault`.
fn wait_reconnected(up: &Up, t_fault: u64) {
    wait_until(
        Duration::from_secs(10),
        "driver.log to say the driver connected to the robot again",
        || {
            up.service_log("driver")
                .matches("connected to the robot")
                .count()
                >= 2
        },
    );
    wait_truth_past(
        &up.log_dir(),
        t_fault + 3_000_000_000,
        "ground truth three seconds past the fault",
    );
}

#[test]
fn driver_sigkill_zeroes_the_robot_and_the_restarted_driver_resumes_control() {
    let _serial = serial();
    let (up, ns) = start_driven("drv_kill", 18.0);
    let scenario = up.scenario();
    let (old_pid, t_kill) = signal_service(&ns, "driver", libc::SIGKILL);
    let new_pid = wait_restarted(&ns, "driver", old_pid);
    let t_restart = process_start_mono_ns(new_pid);
    wait_reconnected(&up, t_kill);
    let log_dir = up.log_dir();
    let rows = up.truth();
    let (zero_ns, resume_ns) = zero_and_resume(&rows, t_kill);
    // Nothing writes commands any more: the robot's own hold zeroes it.
    assert!(
        zero_ns <= scenario.hold_deadline_ns(),
        "driver SIGKILL: robot at zero only {:.1} ms after the kill (deadline {:.2} ms: the last \
         command's time on the wire, the robot's hold, one truth row)",
        ms(zero_ns),
        ms(scenario.hold_deadline_ns())
    );
    let resume_ns = resume_ns.expect("control never resumed after the driver restart");
    let restart_ns = t_restart.map(|t| t.saturating_sub(t_kill));
    println!(
        "driver SIGKILL: robot at zero after {:.1} ms; driver restarted after {:?} ms (process start, 10 ms ticks); \
         control resumed {:.0} ms after the kill, {:?} ms after the restart",
        ms(zero_ns),
        restart_ns.map(ms),
        ms(resume_ns),
        restart_ns.map(|r| ms(resume_ns.saturating_sub(r)))
    );
    assert!(
        resume_ns <= 5_000_000_000,
        "control resumed only {:.0} ms after the kill",
        ms(resume_ns)
    );
    assert_eq!(restarts(&ns, "supervisor"), 0);
    let output = up.interrupt(Duration::from_secs(60));
    assert!(output.status.success(), "{}", describe(&output));
    // What resumed control answers a sample of the new connection.
    let log = LogData::of_run(&log_dir);
    // The robot holds the last command for hold_s after the kill: look after the zero.
    let applied = applied_after(
        &scenario,
        &rows,
        &log,
        t_kill,
        t_kill + zero_ns,
        "driver SIGKILL",
    );
    assert!(
        applied.sample_stamp_ns > t_kill,
        "control resumed on a sample from before the kill"
    );
    assert_safe(&rows, &scenario, "driver SIGKILL");
}

#[test]
fn robot_sigkill_is_reported_once_and_control_resumes_on_the_restarted_robot() {
    let _serial = serial();
    let (up, ns) = start_driven("sim_kill", 18.0);
    let scenario = up.scenario();
    let (old_pid, t_kill) = signal_service(&ns, "sim", libc::SIGKILL);
    wait_restarted(&ns, "sim", old_pid);
    wait_reconnected(&up, t_kill);
    let log_dir = up.log_dir();
    let rows = up.truth();
    let split = rows
        .iter()
        .position(|r| r.mono_ns > t_kill)
        .expect("ground truth from the restarted robot");
    let (old, new) = rows.split_at(split);
    let old_end = old.last().expect("ground truth before the kill");
    // A killed robot loses at most its last unwritten chunk of rows (~50 ms).
    let lost_ns = t_kill - old_end.mono_ns;
    assert!(
        lost_ns <= 500_000_000,
        "the killed robot's truth ends {:.0} ms before the kill",
        ms(lost_ns)
    );
    assert!(
        driven_before(old, old_end.mono_ns),
        "the robot must be driven in the 100 ms before it was killed, or the test proves nothing"
    );
    let first = &new[0];
    assert!(
        all_zero(first),
        "the restarted robot starts at duty {:?}",
        first.duty
    );
    let resumed = new
        .iter()
        .find(|r| !all_zero(r))
        .expect("control never resumed on the restarted robot");
    println!(
        "robot SIGKILL: old truth ends {:.1} ms before the kill; the restarted robot's first row {:.0} ms after it (at zero); \
         control resumed {:.0} ms after the kill, {:.0} ms after the robot came back",
        ms(lost_ns),
        ms(first.mono_ns - t_kill),
        ms(resumed.mono_ns - t_kill),
        ms(resumed.mono_ns - first.mono_ns)
    );
    assert!(
        resumed.mono_ns - t_kill <= 10_000_000_000,
        "control resumed only {:.0} ms after the kill",
        ms(resumed.mono_ns - t_kill)
    );
    assert_eq!(
        restarts(&ns, "driver"),
        0,
        "the driver reconnects, it does not die"
    );
    assert_eq!(restarts(&ns, "supervisor"), 0);
    let output = up.interrupt(Duration::from_secs(60));
    assert!(output.status.success(), "{}", describe(&output));

    let driver_log = up_log(&log_dir, "driver");
    let lost_lines = driver_log.matches("lost the link").count();
    assert_eq!(
        lost_lines, 1,
        "the driver must report the lost link once:\n{driver_log}"
    );

    // Without a live robot no fresh sample came: nothing non-zero was published
    // until the restarted robot's samples arrived, and what resumed control
    // answers one of those.
    let log = LogData::read(&log_dir.join(LOG_FILE));
    let first_new_sample = log
        .sensors()
        .filter(|s| s.stamp_ns > t_kill)
        .map(|s| s.stamp_ns)
        .min()
        .expect("sensor samples from the restarted robot");
    let stale_nonzero = log
        .safe_cmds()
        .filter(|c| {
            c.stamp_ns > t_kill + scenario.sensor_age_max_ns
                && c.stamp_ns < first_new_sample
                && c.duty.iter().any(|d| *d != 0.0)
        })
        .count();
    assert_eq!(
        stale_nonzero, 0,
        "non-zero commands while the robot was gone"
    );
    let applied = applied_after(
        &scenario,
        &rows,
        &log,
        first.mono_ns,
        first.mono_ns,
        "robot restart",
    );
    assert!(applied.sample_stamp_ns > first.mono_ns);
    assert_safe(&rows, &scenario, "robot SIGKILL");
}

/// A service's log after the launcher has gone (and `Up` with it).
fn up_log(log_dir: &Path, service: &str) -> String {
    std::fs::read_to_string(log_dir.join(format!("{service}.log"))).unwrap_or_default()
}

#[test]
fn logger_sigkill_costs_no_control_period_and_the_gap_shows_in_the_log() {
    let _serial = serial();
    let (up, ns) = start_driven("log_kill", 18.0);
    let scenario = up.scenario();
    let log_dir = up.log_dir();
    let log_path = log_dir.join(LOG_FILE);
    let (old_pid, t_kill) = signal_service(&ns, "logger", libc::SIGKILL);
    let new_pid = wait_restarted(&ns, "logger", old_pid);
    let t_restart = process_start_mono_ns(new_pid).expect("the new logger's start time");
    // The run stops early (SIGINT) once the restarted logger has had the
    // four seconds of recording judged below, and a second to spare.
    wait_truth_past(
        &log_dir,
        t_restart.max(t_kill) + 5_000_000_000,
        "ground truth five seconds past the logger's restart",
    );
    assert_eq!(restarts(&ns, "driver"), 0);
    assert_eq!(restarts(&ns, "supervisor"), 0);
    let rows = up.truth();
    let output = up.interrupt(Duration::from_secs(60));
    let text = describe(&output);
    assert!(output.status.success(), "{text}");
    let summary_missed = String::from_utf8_lossy(&output.stdout)
        .lines()
        .find_map(|l| {
            l.trim()
                .strip_prefix("driver: ")
                .and_then(|r| r.split(" missed their period").next())
                .and_then(|r| r.rsplit(' ').next())
                .and_then(|n| n.parse::<u64>().ok())
        })
        .unwrap_or_else(|| panic!("the summary's missed periods: {text}"));

    let log = LogData::read(&log_path);
    assert_eq!(log.damaged, 0, "damaged records in the log");
    assert!(!log.truncated_tail, "the log ends in a torn record");
    assert_eq!(
        log.sessions.len(),
        2,
        "one session per logger: {:?}",
        log.sessions.iter().map(|(_, s)| s.pid).collect::<Vec<_>>()
    );
    let (second_at, second) = &log.sessions[1];
    assert_eq!(second.pid, new_pid);
    // Readable up to the kill: the first session reaches (close to) it.
    let last_before = log.samples[..*second_at]
        .last()
        .expect("records from the first logger")
        .0;
    assert!(
        last_before <= t_kill && t_kill - last_before <= 300_000_000,
        "the first logger's records end {:.0} ms before the kill",
        (t_kill as f64 - last_before as f64) / 1e6
    );
    println!(
        "logger SIGKILL: first session's last record {:.1} ms before the kill; new logger started {:.0} ms after it, \
         its session {:.0} ms after it",
        ms(t_kill - last_before),
        ms(t_restart.saturating_sub(t_kill)),
        ms(second.start_mono_ns.saturating_sub(t_kill))
    );

    // The gap shows: samples published while no logger ran.
    let summary = horton_log::summarize(std::io::BufReader::new(
        std::fs::File::open(&log_path).unwrap(),
    ))
    .unwrap();
    for (topic, s) in summary.topics.iter() {
        println!(
            "  {}: {} records, {} missed while the logger was down, {} lost",
            topic.suffix(),
            s.samples,
            s.missed_while_stopped,
            s.lost
        );
    }
    for topic in [Topic::Sensor, Topic::SafeCmd] {
        assert!(
            summary.topics.get(topic).missed_while_stopped > 0,
            "the log does not show the {} samples missed while the logger was down",
            topic.suffix()
        );
    }
    // The restarted logger keeps recording: about one sensor sample per period.
    let second_sensors: Vec<u64> = log.samples[*second_at..]
        .iter()
        .filter(|(_, s)| matches!(s, Sample::Sensor(_)))
        .map(|(recv, _)| *recv)
        .collect();
    let span_ns = second_sensors.last().unwrap() - second_sensors[0];
    assert!(
        span_ns >= 4_000_000_000
            && second_sensors.len() as u64 >= span_ns / scenario.period_ns * 9 / 10,
        "the restarted logger recorded {} sensor samples over {:.1} s",
        second_sensors.len(),
        span_ns as f64 / 1e9
    );

    // No control period missed because of it: the driver's running count,
    // as recorded before the kill and a second after the restart.
    let stats: Vec<(u64, &DriverStats)> = log.driver_stats().collect();
    let (_, first) = stats[0];
    let (_, before) = *stats
        .iter()
        .rfind(|(recv, _)| *recv <= t_kill)
        .expect("driver stats before the kill");
    let (_, after) = *stats
        .iter()
        .find(|(recv, _)| *recv >= t_restart + 1_000_000_000)
        .expect("driver stats a second after the restart");
    let across = after.missed_total - before.missed_total;
    let worst_ns = stats
        .iter()
        .filter(|(_, d)| d.stamp_ns > before.stamp_ns && d.stamp_ns <= after.stamp_ns)
        .map(|(_, d)| d.latency_max_ns)
        .max()
        .unwrap_or(0);
    println!(
        "logger SIGKILL: the driver's worst loop latency across the kill {:.2} ms",
        ms(worst_ns)
    );
    println!(
        "logger SIGKILL: driver missed periods: {} at the first stats, {} before the kill, {} after the restart ({} across the kill, \
         {:.1} s apart), {} at the end",
        first.missed_total,
        before.missed_total,
        after.missed_total,
        across,
        (after.stamp_ns - before.stamp_ns) as f64 / 1e9,
        summary_missed
    );
    // Generous: this machine stalls processes for up to ~150 ms now and then;
    // a driver blocked by the dead logger would miss every period.
    assert!(
        across <= 10,
        "{across} control periods missed across the logger's kill and restart"
    );
    assert!(
        after.cycles_total > before.cycles_total,
        "the driver's cycle count did not grow"
    );

    // `horton log export` reads it all.
    let out_dir = log_dir.join("export");
    let export = Command::new(bin_dir().join("horton"))
        .args(["log", "export", "--csv"])
        .arg(&out_dir)
        .arg(&log_path)
        .output()
        .expect("run horton log export");
    assert!(export.status.success(), "{}", describe(&export));
    let csv_rows = std::fs::read_to_string(out_dir.join("sensor.csv"))
        .expect("sensor.csv")
        .lines()
        .count()
        - 1;
    assert_eq!(csv_rows as u64, summary.records(Topic::Sensor));
    assert!(
        String::from_utf8_lossy(&export.stdout).contains("2 sessions"),
        "{}",
        describe(&export)
    );
    assert_safe(&rows, &scenario, "logger SIGKILL");
}

/// A process the test started itself; SIGKILLed if the test panics first.
struct Standalone(Option<Child>);

impl Standalone {
    fn stop(mut self, timeout: Duration) -> std::process::ExitStatus {
        let mut child = self.0.take().unwrap();
        signal(child.id(), libc::SIGTERM, "the standalone robot");
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = child.try_wait().unwrap() {
                return status;
            }
            assert!(
                Instant::now() < deadline,
                "the standalone robot did not stop within {timeout:?}"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Standalone {
    fn drop(&mut self) {
        if let Some(mut child) = self.0.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

#[test]
fn launcher_sigkill_leaves_no_service_running_and_the_robot_zeroes() {
    let _serial = serial();
    let bin = bin_dir();
    let ns = namespace("up_kill");
    let dir = run_dir("up_kill");
    let config = write_config(&dir, &ns, |t| t);
    let scenario = Scenario::load(&config);
    let robot_dir = dir.join("robot");
    std::fs::create_dir_all(&robot_dir).unwrap();
    let sim_log = std::fs::File::create(dir.join("sim.log")).unwrap();
    // The robot on its own, as hardware would be: not a child of the stack,
    // not in its namespace.
    let sim = Standalone(Some(
        Command::new(bin.join("horton-sim"))
            .arg("--log-dir")
            .arg(&robot_dir)
            .env("HORTON_CONFIG", &config)
            .env_remove("HORTON_NS")
            .env_remove("HORTON_LOG_DIR")
            .env_remove(horton_bus::RUN_START_ENV)
            .stdin(Stdio::null())
            .stdout(sim_log.try_clone().unwrap())
            .stderr(sim_log)
            .spawn()
            .expect("start horton-sim"),
    ));
    let sim_pid = sim.0.as_ref().unwrap().id();
    let pty: PathBuf = robot_dir.join("robot.pty");
    wait_until(Duration::from_secs(10), "the robot's robot.pty", || {
        pty.exists()
    });
    let shm_before = iceoryx_shm_files();
    let up = Up::start(
        &ns,
        &dir,
        &config,
        &["--duration", "60", "--port", pty.to_str().unwrap()],
    );
    let t_up = monotonic_ns();
    wait_until(
        Duration::from_secs(30),
        "the standalone robot to be driven",
        || {
            last_truth(&robot_dir)
                .is_some_and(|r| r.mono_ns > t_up + 5_000_000_000 && !all_zero(&r))
        },
    );
    let children = processes_in_namespace(&ns);
    println!("launcher SIGKILL: services running before the kill: {children:?}");
    assert!(children.len() >= 5, "the stack's services: {children:?}");
    assert!(!children.contains(&sim_pid));

    let t_kill = signal(up.pid(), libc::SIGKILL, "horton up");
    wait_until(
        Duration::from_secs(10),
        "every service of the namespace to stop with the launcher",
        || processes_in_namespace(&ns).is_empty(),
    );
    let all_gone_ms = ms(monotonic_ns() - t_kill);
    let output = up.wait(Duration::from_secs(10));
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(
        output.status.signal(),
        Some(libc::SIGKILL),
        "{}",
        describe(&output)
    );

    wait_truth_past(
        &robot_dir,
        t_kill + 1_000_000_000,
        "the robot's truth a second past the kill",
    );
    let rows = truth::read(&robot_dir.join(truth::FILE_NAME)).expect("the robot's truth");
    let end = rows.last().unwrap().mono_ns;
    // At zero for good: nothing drove it afterwards, to the end of the truth.
    let zero_ns = zero_for_good_after(&rows, t_kill, end)
        .expect("the robot was still driven at the end of its truth");
    println!(
        "launcher SIGKILL: no service left after {all_gone_ms:.0} ms; robot at zero for good after {:.1} ms",
        ms(zero_ns)
    );
    assert!(
        zero_ns <= scenario.hold_deadline_ns(),
        "launcher SIGKILL: robot at zero only {:.1} ms after the kill (deadline {:.2} ms: the last \
         command's time on the wire, the robot's hold, one truth row)",
        ms(zero_ns),
        ms(scenario.hold_deadline_ns())
    );
    // And the truth covers that span (a robot that stopped writing it would
    // show nothing driven).
    assert_zero_between(
        &rows,
        &scenario,
        (t_kill + zero_ns, end),
        t_kill,
        "after the launcher's kill",
    );

    let status = sim.stop(Duration::from_secs(10));
    assert!(
        status.success(),
        "the standalone robot exited with {status:?}"
    );
    assert_safe(&rows, &scenario, "launcher SIGKILL");

    let shm_left: Vec<_> = iceoryx_shm_files()
        .difference(&shm_before)
        .cloned()
        .collect();
    println!(
        "launcher SIGKILL: iceoryx2 files of the run left in /dev/shm: {}",
        shm_left.len()
    );
    // A SIGKILLed launcher cannot remove its state file; `horton ps` says it is gone.
    if let Ok(dir) = horton_bus::run_state::run_dir(&ns) {
        let _ = std::fs::remove_dir_all(dir);
    }
}

#[test]
fn a_second_supervisor_is_refused_and_the_stack_runs_on() {
    let _serial = serial();
    let (up, ns) = start_driven("second_sup", 18.0);
    let scenario = up.scenario();
    let (sup_pid, sup_restarts, _) = service_status(&ns, "supervisor").unwrap();
    assert_eq!(sup_restarts, 0);
    let t_spawn = monotonic_ns();
    let started = Instant::now();
    let mut second = Command::new(bin_dir().join("horton-supervisor"))
        .env("HORTON_NS", &ns)
        .env("HORTON_CONFIG", &up.config)
        .env("IOX2_LOG_LEVEL", "Error")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start a second horton-supervisor");
    wait_until(
        Duration::from_secs(10),
        "the second supervisor to exit",
        || second.try_wait().unwrap().is_some(),
    );
    let took = started.elapsed();
    let t_exit = monotonic_ns();
    let out = second.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!(
        "second supervisor: exited after {:.0} ms with {:?}: {}",
        took.as_secs_f64() * 1e3,
        out.status.code(),
        stderr.trim()
    );
    assert!(!out.status.success(), "{}", describe(&out));
    assert!(stderr.contains("safe_cmd"), "{}", describe(&out));
    assert!(
        took <= Duration::from_secs(5),
        "the second supervisor took {took:?} to give up"
    );

    // The running stack did not notice.
    let log_dir = up.log_dir();
    wait_truth_past(
        &log_dir,
        t_exit + 2_000_000_000,
        "ground truth two seconds past the second supervisor",
    );
    let rows = up.truth();
    // This machine stalls every process now and then for up to ~150 ms
    // (the robot skips frames and its hold zeroes it): judge the share of
    // driven rows, not single zero runs.
    let window: Vec<&TruthRow> = rows
        .iter()
        .filter(|r| r.mono_ns >= t_spawn && r.mono_ns <= t_exit + 2_000_000_000)
        .collect();
    let mut longest_zero = 0;
    let mut run = 0;
    for r in &window {
        run = if all_zero(r) { run + 1 } else { 0 };
        longest_zero = longest_zero.max(run);
    }
    let driven = window.iter().filter(|r| !all_zero(r)).count() as f64 / window.len() as f64;
    println!(
        "second supervisor: {} truth rows while it ran and 2 s after, {:.1} % driven, longest run at zero duty {longest_zero} ms",
        window.len(),
        driven * 100.0
    );
    assert!(window.len() > 1500);
    assert!(
        driven >= 0.6,
        "the robot was driven in only {:.1} % of the rows: the stack was disturbed",
        driven * 100.0
    );
    let (pid, restarts, state) = service_status(&ns, "supervisor").unwrap();
    assert_eq!(
        (pid, restarts, state.as_str()),
        (sup_pid, 0, "running"),
        "the running supervisor"
    );
    let output = up.interrupt(Duration::from_secs(60));
    assert!(output.status.success(), "{}", describe(&output));
    // Nobody else published on safe_cmd: one unbroken sequence.
    let summary = horton_log::summarize(std::io::BufReader::new(
        std::fs::File::open(log_dir.join(LOG_FILE)).unwrap(),
    ))
    .unwrap();
    let safe = summary.topics.get(Topic::SafeCmd);
    assert_eq!(
        (safe.restarts, safe.gaps),
        (0, 0),
        "safe_cmd's sequence in the log"
    );
    assert_safe(&rows, &scenario, "second supervisor");
}

/// Removes a file when dropped (if it is still there).
struct RemoveOnDrop(PathBuf);

impl Drop for RemoveOnDrop {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// A process killed between creating a shared-memory segment and sizing it
/// leaves the segment empty and write-only; iceoryx2 0.10, cleaning up the
/// dead node when any later node is created, retries opening it forever.
/// The segment is made here from a real connection of a real SIGKILLed node
/// (the kill cannot be timed into the microseconds of the creation); a
/// launch in another namespace right after must remove it and run.
#[test]
fn a_segment_half_made_by_a_killed_process_is_removed_and_the_next_launch_runs() {
    // Alone on the machine: while the segment is broken, any other node's
    // creation would wait on it.
    let _serial = serial();
    let shm_before = iceoryx_shm_files();
    let dead_ns = namespace("half_made_dead");
    let mut node = Standalone(Some(
        Command::new(bin_dir().join("connected_node"))
            .env("HORTON_NS", &dead_ns)
            .env("IOX2_LOG_LEVEL", "Error")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start connected_node"),
    ));
    let child = node.0.as_mut().unwrap();
    let mut line = String::new();
    use std::io::BufRead;
    std::io::BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert_eq!(line.trim(), "connected_node: connected");
    signal(child.id(), libc::SIGKILL, "connected_node");
    let status = node.0.take().unwrap().wait().unwrap();
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(status.signal(), Some(libc::SIGKILL));

    let left: Vec<String> = iceoryx_shm_files()
        .difference(&shm_before)
        .cloned()
        .collect();
    let connection = left
        .iter()
        .find(|n| n.ends_with(".connection"))
        .unwrap_or_else(|| panic!("the killed node left no connection segment: {left:?}"));
    let shm_dir = Path::new(horton_bus::abandoned_segments::SHM_DIR);
    let path = shm_dir.join(connection);
    // Should the test fail, the broken segment must not hang the tests after it.
    let _remove_on_failure = RemoveOnDrop(path.clone());
    // The state the killed creator leaves: size 0, mode 0200.
    std::fs::OpenOptions::new()
        .write(true)
        .open(&path)
        .unwrap()
        .set_len(0)
        .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o200)).unwrap();

    let ns = namespace("half_made_next");
    let dir = run_dir("half_made_next");
    let config = write_config(&dir, &ns, |t| t);
    let t_up = Instant::now();
    let output = Up::start(&ns, &dir, &config, &["--duration", "2"]).wait(Duration::from_secs(60));
    let took = t_up.elapsed();
    println!("half-made segment: the next launch ran for 2 s and exited after {took:?}");
    assert!(output.status.success(), "{}", describe(&output));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains(&format!("removed {}", path.display())),
        "the launcher does not say it removed {}: {}",
        path.display(),
        describe(&output)
    );
    assert!(!path.exists(), "{} is still there", path.display());
    // With the segment gone, iceoryx2 cleaned up the dead node's other files.
    let still: Vec<&String> = left.iter().filter(|n| shm_dir.join(n).exists()).collect();
    assert!(
        still.is_empty(),
        "the killed node's files left in /dev/shm: {still:?}"
    );
}
