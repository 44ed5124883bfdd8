//! Restart policies, counted exactly: a controller that always crashes is
//! restarted `max_restarts` times and then reported failed; `horton up`
//! exits non-zero and the robot stays safe. `horton ps` and `horton kill`
//! work on the running stack, and ps shows a SIGSTOPped service as sigstopped.

use horton_system_tests::*;
use std::process::Command;
use std::time::Duration;

#[test]
fn a_controller_that_always_crashes_hits_its_restart_cap() {
    let _untimed = untimed();
    let bin = bin_dir();
    let ns = namespace("crashy");
    let dir = run_dir("crashy");
    let config = write_config(&dir, &ns, |t| {
        format!(
            "{t}\n[services.controller]\nrestart = \"on-failure\"\nbackoff_s = 0.05\nbackoff_max_s = 0.2\nmax_restarts = 3\nwindow_s = 60.0\n"
        )
    });
    let controller = bin.join("crash_controller").display().to_string();
    let up = Up::start(
        &ns,
        &dir,
        &config,
        &["--duration", "8", "--controller", &controller],
    );
    wait_until(
        Duration::from_secs(20),
        "the controller to be reported failed",
        || service_status(&ns, "controller").is_some_and(|(_, _, state)| state == "failed"),
    );
    let (_, restarts, _) = service_status(&ns, "controller").unwrap();
    assert_eq!(
        restarts, 3,
        "exactly max_restarts restarts before giving up"
    );

    // `horton ps` shows it; `horton kill` reaches a live service.
    let ps = Command::new(bin.join("horton"))
        .args(["ps", "--ns", &ns])
        .output()
        .unwrap();
    let ps_text = String::from_utf8_lossy(&ps.stdout);
    assert!(ps.status.success(), "{}", describe(&ps));
    assert!(
        ps_text
            .lines()
            .any(|l| l.starts_with("controller") && l.contains("failed")),
        "{ps_text}"
    );
    // A service stopped by a signal shows as sigstopped, not running.
    let stop = launcher::horton_output(&["kill", "trajectory", "--signal", "STOP", "--ns", &ns]);
    assert!(stop.status.success(), "{}", describe(&stop));
    wait_until(
        Duration::from_secs(5),
        "horton ps to show the SIGSTOPped trajectory player as sigstopped",
        || {
            String::from_utf8_lossy(&launcher::horton_output(&["ps", "--ns", &ns]).stdout)
                .lines()
                .any(|l| l.starts_with("trajectory") && l.contains(" sigstopped "))
        },
    );
    let kill = Command::new(bin.join("horton"))
        .args(["kill", "trajectory", "--signal", "KILL", "--ns", &ns])
        .output()
        .unwrap();
    assert!(kill.status.success(), "{}", describe(&kill));
    wait_until(
        Duration::from_secs(10),
        "the trajectory player's restart",
        || service_status(&ns, "trajectory").is_some_and(|(_, r, s)| r == 1 && s == "running"),
    );

    let truth_path = up.log_dir().join(truth::FILE_NAME);
    let up_log_dir = up.log_dir();
    let output = up.wait(Duration::from_secs(60));
    let text = describe(&output);
    assert_eq!(
        output.status.code(),
        Some(3),
        "a service that hit its cap makes horton up fail: {text}"
    );
    assert!(
        String::from_utf8_lossy(&output.stdout)
            .contains("controller ended (exit code 1) after 3 restarts"),
        "{text}"
    );
    // The doubling backoff, from the launcher's words and from the fixture's
    // own start times: 50, 100, 200 ms (backoff_max_s 0.2 caps the next).
    let stdout = String::from_utf8_lossy(&output.stdout);
    let said: Vec<&str> = stdout
        .lines()
        .filter(|l| l.starts_with("horton: controller ended"))
        .filter_map(|l| l.split("restarting in ").nth(1))
        .collect();
    assert_eq!(said, ["50 ms", "100 ms", "200 ms"], "{text}");
    let starts = horton_system_tests::launcher::crash_controller_starts(&up_log_dir);
    assert_eq!(starts.len(), 4, "one start and 3 restarts: {starts:?}");
    let gaps_ms: Vec<f64> = starts
        .windows(2)
        .map(|w| (w[1] - w[0]) as f64 / 1e6)
        .collect();
    println!("crash_controller: starts {gaps_ms:.1?} ms apart (backoff 50, 100, 200 ms)");
    for (gap, backoff) in gaps_ms.iter().zip([50.0, 100.0, 200.0]) {
        // At least the backoff; the rest is the crash itself, two 20-ms ticks and
        // a process start on a loaded machine.
        assert!(
            *gap >= backoff && *gap < backoff + 250.0,
            "restart {gap:.1} ms after the previous start, backoff {backoff} ms: {gaps_ms:?}"
        );
    }
    // Without a controller the supervisor sends zeros: the robot was never driven.
    let rows = truth::read(&truth_path).unwrap();
    assert!(rows.len() > 1000);
    assert!(
        rows.iter().all(all_zero),
        "the robot was driven without a pose controller"
    );
    assert!(processes_in_namespace(&ns).is_empty());
}
