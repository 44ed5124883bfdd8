//! Chaos: 60 s of SIGKILL and SIGSTOP/SIGCONT on random services of a
//! running stack, every 1-3 s, from a seeded generator (the seed is printed;
//! `HORTON_CHAOS_SEED=<n>` repeats a run). Judged from the ground truth, the
//! services' logs, the launcher's exit and what is left on the machine.

use horton_system_tests::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::{Duration, Instant};

const CHAOS_S: f64 = 60.0;
/// The launcher's run: warm-up, the chaos, and time to recover before the clean stop.
const RUN_S: f64 = 80.0;
const RECOVER_S: f64 = 6.0;
/// Every service of the run is a target.
const TARGETS: [&str; 6] = SERVICES;

/// One thing the test did.
struct Injected {
    at_s: f64,
    service: &'static str,
    what: String,
}

fn seed() -> u64 {
    match std::env::var("HORTON_CHAOS_SEED") {
        Ok(s) => s
            .trim()
            .parse()
            .unwrap_or_else(|_| panic!("HORTON_CHAOS_SEED={s}: not a u64")),
        Err(_) => std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(1),
    }
}

/// Sends `sig` to the service's current process, if it is one of this run's
/// (the pid is checked against the namespace, so a reused pid is never hit).
fn signal_if_running(ns: &str, service: &str, sig: i32) -> Result<u32, String> {
    let Some((pid, _, state)) = service_status(ns, service) else {
        return Err("no state file".into());
    };
    let Some(pid) = pid.filter(|_| state == "running") else {
        return Err(format!("not running ({state})"));
    };
    if !processes_in_namespace(ns).contains(&pid) {
        return Err(format!("pid {pid} already gone"));
    }
    if unsafe { libc::kill(pid as i32, sig) } != 0 {
        return Err(format!("kill {pid}: {}", std::io::Error::last_os_error()));
    }
    Ok(pid)
}

#[test]
fn sixty_seconds_of_kills_and_stops_keep_the_robot_safe_and_leave_nothing() {
    let _serial = serial();
    bin_dir();
    let seed = seed();
    println!("chaos seed {seed} (repeat with HORTON_CHAOS_SEED={seed})");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);

    let ns = namespace("chaos");
    let dir = run_dir("chaos");
    let config = write_config(&dir, &ns, |t| t);
    let scenario = Scenario::load(&config);
    let before = Leftovers::snapshot();
    let launched = Instant::now();
    let up = Up::start(&ns, &dir, &config, &["--duration", &RUN_S.to_string()]);
    let log_dir = up.log_dir();
    wait_until(
        Duration::from_secs(30),
        "the robot to be driven (non-zero duty in the ground truth)",
        || last_truth(&log_dir).is_some_and(|r| r.time_s > 6.0 && !all_zero(&r)),
    );

    let chaos_start = Instant::now();
    let chaos_end = chaos_start + Duration::from_secs_f64(CHAOS_S);
    assert!(
        chaos_end + Duration::from_secs_f64(RECOVER_S) < launched + Duration::from_secs_f64(RUN_S),
        "the warm-up took {:?}: no time left to recover before the launcher stops",
        chaos_start - launched
    );
    let chaos_start_ns = monotonic_ns();
    let since = |t: Instant| (t - chaos_start).as_secs_f64();
    let mut log: Vec<Injected> = Vec::new();
    // (due, service, pid) of stopped processes to continue.
    let mut to_continue: Vec<(Instant, &'static str, u32)> = Vec::new();
    let mut next_event = chaos_start + Duration::from_secs_f64(rng.random_range(1.0..=3.0));

    let resume = |log: &mut Vec<Injected>, service: &'static str, pid: u32, now: Instant| {
        // Only the stopped process itself: a restarted service is not stopped.
        let what = match service_status(&ns, service) {
            Some((Some(p), _, _)) if p == pid => {
                let rc = unsafe { libc::kill(pid as i32, libc::SIGCONT) };
                if rc == 0 {
                    format!("SIGCONT pid {pid}")
                } else {
                    // Killed meanwhile, before the state file caught up.
                    format!(
                        "SIGCONT pid {pid} skipped: {}",
                        std::io::Error::last_os_error()
                    )
                }
            }
            _ => format!("SIGCONT skipped: pid {pid} was killed meanwhile"),
        };
        log.push(Injected {
            at_s: since(now),
            service,
            what,
        });
    };

    loop {
        let now = Instant::now();
        let (due, later): (Vec<_>, Vec<_>) = to_continue
            .drain(..)
            .partition(|(at, _, _)| *at <= now || now >= chaos_end);
        to_continue = later;
        for (_, service, pid) in due {
            resume(&mut log, service, pid, now);
        }
        if now >= chaos_end {
            break;
        }
        if now >= next_event {
            // Every draw is made whatever happens, so a seed gives one plan.
            let service = TARGETS[rng.random_range(0..TARGETS.len())];
            let stop = rng.random_bool(0.5);
            let stop_for_s = rng.random_range(0.2..=1.5);
            next_event = now + Duration::from_secs_f64(rng.random_range(1.0..=3.0));
            let sig = if stop { libc::SIGSTOP } else { libc::SIGKILL };
            let name = if stop { "SIGSTOP" } else { "SIGKILL" };
            let what = match signal_if_running(&ns, service, sig) {
                Ok(pid) => {
                    if stop {
                        to_continue.push((now + Duration::from_secs_f64(stop_for_s), service, pid));
                        format!("{name} pid {pid} for {stop_for_s:.2} s")
                    } else {
                        format!("{name} pid {pid}")
                    }
                }
                Err(why) => format!("{name} skipped: {why}"),
            };
            log.push(Injected {
                at_s: since(now),
                service,
                what,
            });
        }
        let wake = to_continue
            .iter()
            .map(|(at, _, _)| *at)
            .chain([next_event, chaos_end])
            .min()
            .unwrap();
        // Paces the injection (the plan's clock), not a synchronisation.
        std::thread::sleep(
            wake.saturating_duration_since(Instant::now())
                .min(Duration::from_millis(20)),
        );
    }
    let chaos_end_ns = monotonic_ns();

    println!("injected faults (s since the chaos began):");
    for e in &log {
        println!("  {:7.3} {:<10} {}", e.at_s, e.service, e.what);
    }
    let kills = log
        .iter()
        .filter(|e| e.what.starts_with("SIGKILL pid"))
        .count();
    let stops = log
        .iter()
        .filter(|e| e.what.starts_with("SIGSTOP pid"))
        .count();
    println!("{kills} SIGKILLs and {stops} SIGSTOPs delivered");
    assert!(
        kills + stops >= 15,
        "only {} faults were delivered in {CHAOS_S} s",
        kills + stops
    );

    // The stack recovers by itself: the robot is driven again.
    let state_now: Vec<_> = TARGETS
        .iter()
        .map(|s| (s, service_status(&ns, s)))
        .collect();
    wait_until(
        Duration::from_secs_f64(RECOVER_S),
        "the robot to be driven again after the chaos",
        || last_truth(&log_dir).is_some_and(|r| r.mono_ns > chaos_end_ns && !all_zero(&r)),
    );
    println!(
        "driven again {:.0} ms after the chaos ended; services then: {state_now:?}",
        last_truth(&log_dir)
            .map(|r| (r.mono_ns.saturating_sub(chaos_end_ns)) as f64 / 1e6)
            .unwrap_or(f64::NAN)
    );

    let output = up.wait(Duration::from_secs(60));
    let text = describe(&output);
    let stdout = String::from_utf8_lossy(&output.stdout).to_string();
    let restarts = summary_restarts(&stdout);
    println!("restarts per service: {restarts:?}");
    let most = restarts.iter().map(|(_, n)| *n).max().unwrap_or(0);
    println!(
        "most restarts of one service: {most} (the launcher's cap: {} within its window)",
        scenario.controller_max_restarts
    );
    assert!(
        output.status.success(),
        "horton up did not exit 0 after the chaos: {text}"
    );

    // Ground truth: T_max throughout (the restarted simulator continues the CSV).
    let rows = truth::read(&log_dir.join(truth::FILE_NAME)).expect("ground truth");
    let during = rows
        .iter()
        .filter(|r| r.mono_ns >= chaos_start_ns && r.mono_ns <= chaos_end_ns)
        .count();
    println!(
        "ground truth: {} rows, {during} during the chaos",
        rows.len()
    );
    assert!(
        during as f64 > CHAOS_S * 1000.0 * 0.5,
        "too little ground truth during the chaos ({during} rows)"
    );
    assert_safe(&rows, &scenario, &format!("chaos (seed {seed})"));

    for entry in std::fs::read_dir(&log_dir).unwrap().flatten() {
        let path = entry.path();
        if path.extension().is_some_and(|e| e == "log") {
            let text = std::fs::read_to_string(&path).unwrap_or_default();
            assert!(
                !text.contains("panicked"),
                "{} shows a panic (seed {seed}):\n{text}",
                path.display()
            );
        }
    }
    assert_clean(&ns, &before);
}
