//! The whole stack on the simulated robot, run through `horton up` with the
//! real binaries. Safety (ground truth <= T_max) is asserted strictly; speed
//! figures are printed.

use horton_system_tests::*;
use std::time::Duration;

#[test]
fn full_stack_settles_stays_safe_and_cleans_up() {
    // Alone on the machine: what it leaves behind is judged against a snapshot.
    let _serial = serial();
    bin_dir();
    let ns = namespace("full");
    let dir = run_dir("full");
    let config = write_config(&dir, &ns, |t| t);
    let scenario = Scenario::load(&config);
    let before = Leftovers::snapshot();

    let out = Up::start(&ns, &dir, &config, &["--duration", "35"]);
    let log_dir = out.log_dir();
    let truth_path = log_dir.join(truth::FILE_NAME);
    let output = out.wait(Duration::from_secs(90));
    let text = describe(&output);
    println!("{text}");
    assert!(output.status.success(), "horton up failed: {text}");

    let rows = truth::read(&truth_path).expect("ground truth");
    assert_safe(&rows, &scenario, "default scenario");

    // The supervisor limited at least one wire (S1 is commanded beyond reach).
    let stdout = String::from_utf8_lossy(&output.stdout);
    let limited = stdout
        .lines()
        .find_map(|l| l.trim().strip_prefix("wires limited by the supervisor: "))
        .expect("the summary names the limited wires");
    assert!(
        limited.contains("S1-"),
        "S1- should be held at its bound, limited: {limited}"
    );

    // Reachable limbs (L1, L2, L3, S2) settle on their setpoints over the last 3 s.
    assert_settled(&rows, &scenario, 3.0, 1.5, "default scenario");
    assert_clean(&ns, &before);
}

#[test]
fn unsafe_controllers_cannot_overheat_the_robot() {
    let _untimed = untimed();
    let bin = bin_dir();
    for fixture in ["full_duty_controller", "garbage_controller"] {
        let ns = namespace(fixture);
        let dir = run_dir(fixture);
        let config = write_config(&dir, &ns, |t| t);
        let scenario = Scenario::load(&config);
        let controller = bin.join(fixture).display().to_string();
        let up = Up::start(
            &ns,
            &dir,
            &config,
            &["--duration", "12", "--controller", &controller],
        );
        let truth_path = up.log_dir().join(truth::FILE_NAME);
        let output = up.wait(Duration::from_secs(60));
        let text = describe(&output);
        assert!(output.status.success(), "{fixture}: {text}");
        let rows = truth::read(&truth_path).expect("ground truth");
        let max = assert_safe(&rows, &scenario, fixture);
        if fixture == "full_duty_controller" {
            // Full duty everywhere: the bound must be what holds the wires.
            let hottest = max.into_iter().fold(f64::NEG_INFINITY, f64::max);
            assert!(
                hottest > scenario.t_max_c - 5.0,
                "full duty should drive the wires to the bound, hottest {hottest:.2} C"
            );
        }
    }
}

#[test]
fn a_config_that_fails_verification_starts_nothing() {
    let _untimed = untimed();
    bin_dir();
    let ns = namespace("badgamma");
    let dir = run_dir("badgamma");
    let config = write_config(&dir, &ns, |t| {
        replace_once(&t, "gamma = 0.2", "gamma = 1.5")
    });
    let output = Up::start(&ns, &dir, &config, &["--duration", "5"]).wait(Duration::from_secs(30));
    let text = describe(&output);
    assert_eq!(output.status.code(), Some(1), "{text}");
    assert!(
        String::from_utf8_lossy(&output.stderr).contains("gamma"),
        "{text}"
    );
    assert!(
        !dir.join("run").exists(),
        "nothing may be started: the log dir exists"
    );
    assert!(processes_in_namespace(&ns).is_empty());

    let config = write_config(&dir, &ns, |t| {
        replace_once(&t, "a2 = 0.44925083", "a2 = nan")
    });
    let output = Up::start(&ns, &dir, &config, &["--duration", "5"]).wait(Duration::from_secs(30));
    let text = describe(&output);
    assert_eq!(output.status.code(), Some(2), "{text}");
    assert!(
        String::from_utf8_lossy(&output.stderr).contains("sma[0].a2"),
        "{text}"
    );
    assert!(!dir.join("run").exists());
}
