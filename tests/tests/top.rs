//! `horton top` against a running stack, driven under tmux like a user at
//! a terminal: the screen (tmux capture-pane) shows every wire's reading as
//! the driver published it, and its keys e-stop and arm the stack.

use horton_bus::Bus;
use horton_msgs::{SMA_COUNT, SMA_NAMES, SensorSample};
use horton_system_tests::*;
use std::process::Command;
use std::time::{Duration, Instant};

/// A tmux server of this test alone (`tmux -L <socket>`), killed on drop.
struct Tmux {
    socket: String,
}

impl Tmux {
    fn run(&self, args: &[&str]) -> std::process::Output {
        Command::new("tmux")
            // UTF-8 whatever the locale: the tables' borders are box-drawing characters.
            .arg("-u")
            .arg("-L")
            .arg(&self.socket)
            .args(args)
            .output()
            .unwrap_or_else(|e| {
                panic!("cannot run tmux ({e}): install it (xtask/apt-packages.txt lists it)")
            })
    }

    fn start(socket: &str, command: &str) -> Tmux {
        let tmux = Tmux {
            socket: socket.to_string(),
        };
        let out = tmux.run(&[
            "new-session",
            "-d",
            "-s",
            "top",
            "-x",
            "200",
            "-y",
            "50",
            command,
        ]);
        assert!(
            out.status.success(),
            "tmux new-session failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        tmux
    }

    fn screen(&self) -> String {
        let out = self.run(&["capture-pane", "-p", "-t", "top"]);
        assert!(
            out.status.success(),
            "tmux capture-pane failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    fn keys(&self, keys: &str) {
        let out = self.run(&["send-keys", "-t", "top", keys]);
        assert!(out.status.success(), "tmux send-keys {keys} failed");
    }

    /// Waits for the screen to satisfy `ok`; the last screen on failure.
    fn wait_for(&self, timeout: Duration, what: &str, ok: impl Fn(&str) -> bool) -> String {
        let deadline = Instant::now() + timeout;
        loop {
            let screen = self.screen();
            if ok(&screen) {
                return screen;
            }
            assert!(
                Instant::now() < deadline,
                "timed out after {timeout:?} waiting for horton top to show {what}; the screen:\n{screen}"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = self.run(&["kill-server"]);
    }
}

/// The temperature column of each wire's row, as the screen shows it.
fn wire_temps(screen: &str) -> Option<[String; SMA_COUNT]> {
    let mut temps: [String; SMA_COUNT] = Default::default();
    for (i, name) in SMA_NAMES.iter().enumerate() {
        let row = screen.lines().find_map(|line| {
            let mut words = line
                .trim_start_matches(|c: char| !c.is_alphanumeric())
                .split_whitespace();
            (words.next() == Some(name)).then(|| words.next().map(str::to_string))
        })??;
        row.parse::<f32>().ok()?;
        temps[i] = row;
    }
    Some(temps)
}

/// The header's arm word ("DISARMED" contains "ARMED": match the separators).
fn shows(screen: &str, arm_word: &str) -> bool {
    screen.contains(&format!("| {arm_word} |"))
}

/// The loop rate in the header ("loop 99.0 Hz").
fn loop_rate(screen: &str) -> Option<f64> {
    let after = screen.split("loop ").nth(1)?;
    after.split_whitespace().next()?.parse().ok()
}

#[test]
fn top_shows_the_wires_as_published_and_its_keys_estop_and_arm() {
    let _lock = untimed();
    let tmux_version = Command::new("tmux").arg("-V").output();
    assert!(
        tmux_version.is_ok_and(|o| o.status.success()),
        "this test drives horton top under tmux: install tmux (listed in xtask/apt-packages.txt; `cargo xtask test` installs it as root)"
    );
    let bin = bin_dir();
    let ns = namespace("top");
    let dir = run_dir("top");
    let config = write_config(&dir, &ns, |t| t);
    let scenario = Scenario::load(&config);
    let up = Up::start(&ns, &dir, &config, &["--duration", "20"]);
    wait_until(
        Duration::from_secs(20),
        "the launcher's state file to show the driver running",
        || service_status(&ns, "driver").is_some_and(|(_, _, state)| state == "running"),
    );
    // What the driver publishes, to compare the screen with.
    let bus = Bus::join("test-top", &ns).expect("join the test's namespace");
    let sensor = bus
        .subscriber::<SensorSample>(1024)
        .expect("subscribe to sensor");

    let exit_file = dir.join("top.exit");
    let command = format!(
        "{} top --ns {ns} 2>{}; echo \"horton top exited $?\" >{}; sleep 60",
        bin.join("horton").display(),
        dir.join("top.stderr").display(),
        exit_file.display()
    );
    let tmux = Tmux::start(&ns, &command);
    let top_err = || std::fs::read_to_string(dir.join("top.stderr")).unwrap_or_default();

    let screen = tmux.wait_for(
        Duration::from_secs(15),
        "every wire's temperature and the armed state",
        |s| wire_temps(s).is_some() && shows(s, "ARMED") && loop_rate(s).is_some_and(|r| r > 0.0),
    );
    let mut samples = Vec::new();
    let _ = sensor.drain(|s| samples.push(s));
    let shown = wire_temps(&screen).unwrap();
    // One screen is drawn from one sample: some recent sample must give all
    // ten readings exactly as shown, at the screen's 2 decimals.
    let matching = samples
        .iter()
        .rev()
        .take(300)
        .find(|s| (0..SMA_COUNT).all(|i| format!("{:.2}", s.temperature_c[i]) == shown[i]));
    assert!(
        matching.is_some(),
        "no sensor sample of the last {} has the temperatures the screen shows {shown:?}; the latest: {:?}\nscreen:\n{screen}\nhorton top stderr: {}",
        samples.len().min(300),
        samples.last().map(|s| s.temperature_c),
        top_err()
    );
    // Readings move (noise, heating): the screen follows them.
    let later = tmux.wait_for(Duration::from_secs(5), "temperatures that change", |s| {
        wire_temps(s).is_some_and(|t| t != shown)
    });
    println!("horton top, a screen:\n{later}");
    assert!(
        screen.contains(&format!("T_max {:.2} C", scenario.t_max_c)),
        "{screen}"
    );
    for service in SERVICES {
        assert!(
            screen
                .lines()
                .any(|l| l.contains(service) && l.contains("running")),
            "the services table shows {service} running:\n{screen}"
        );
    }
    for limb in horton_msgs::LIMB_NAMES {
        assert!(
            screen.lines().any(|l| l
                .trim_start_matches(|c: char| !c.is_alphanumeric())
                .starts_with(limb)),
            "limb {limb}:\n{screen}"
        );
    }

    // a asks first; n answers no, and nothing changes.
    tmux.keys("a");
    tmux.wait_for(Duration::from_secs(5), "the arm question", |s| {
        s.contains("Arm? (y/n)")
    });
    tmux.keys("n");
    tmux.wait_for(Duration::from_secs(5), "no question, still armed", |s| {
        !s.contains("Arm? (y/n)") && shows(s, "ARMED")
    });

    // e stops at once: the launcher's arm state flips, the robot goes to
    // zero and stays there until armed again (judged on the ground truth).
    let log_dir = up.log_dir();
    wait_until(
        Duration::from_secs(10),
        "the robot to be driven before the e-stop (ground truth)",
        || last_truth(&log_dir).is_some_and(|r| !all_zero(&r)),
    );
    tmux.keys("e");
    let t_estop = monotonic_ns();
    tmux.wait_for(Duration::from_secs(5), "E-STOP", |s| shows(s, "E-STOP"));
    let zero_from = t_estop + scenario.zero_deadline_ns();
    wait_truth_past(
        &log_dir,
        zero_from + 500_000_000,
        "0.5 s at zero after the e-stop",
    );

    // a, y arms again, and the robot is driven again.
    tmux.keys("a");
    let t_ask = monotonic_ns();
    tmux.wait_for(Duration::from_secs(5), "the arm question", |s| {
        s.contains("Arm? (y/n)")
    });
    tmux.keys("y");
    tmux.wait_for(Duration::from_secs(5), "ARMED after y", |s| {
        shows(s, "ARMED")
    });
    wait_until(
        Duration::from_secs(10),
        "the robot to be driven again after arming (ground truth)",
        || last_truth(&log_dir).is_some_and(|r| r.mono_ns > t_ask && !all_zero(&r)),
    );

    tmux.keys("q");
    wait_until(Duration::from_secs(5), "horton top to quit on q", || {
        exit_file.exists()
    });
    let exit = std::fs::read_to_string(&exit_file).unwrap();
    assert_eq!(exit.trim(), "horton top exited 0", "stderr: {}", top_err());

    let out = up.interrupt(Duration::from_secs(15));
    assert!(out.status.success(), "{}", describe(&out));
    let rows = truth::read(&log_dir.join(truth::FILE_NAME)).expect("sim_truth.csv");
    assert_safe(&rows, &scenario, "horton top run");
    assert!(driven_before(&rows, t_estop), "driven before the e-stop");
    assert_zero_between(
        &rows,
        &scenario,
        (zero_from, t_ask),
        t_estop,
        "after the e-stop key, until armed again",
    );
}
