//! Restart policies, counted exactly: a controller that always crashes is
//! restarted `max_restarts` times and then reported failed; `horton up`
//! exits non-zero and the robot stays safe. `horton ps` and `horton kill`
//! work on the running stack.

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
    // Without a controller the supervisor sends zeros: the robot was never driven.
    let rows = truth::read(&truth_path).unwrap();
    assert!(rows.len() > 1000);
    assert!(
        rows.iter().all(all_zero),
        "the robot was driven without a pose controller"
    );
    assert!(processes_in_namespace(&ns).is_empty());
}
