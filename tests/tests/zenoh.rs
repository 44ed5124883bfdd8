//! The Zenoh bridge (services/horton-zenoh) with a remote pose controller
//! in Python on `eclipse-zenoh` (python/horton_zenoh_controller.py), over
//! loopback, in place of the local controller (`--controller none`):
//! - it drives the default scenario: the limbs move toward their setpoints,
//!   and the ground truth stays <= T_max;
//! - its stalls show as pose_cmd_wait misses (zeros, FAULT_NO_POSE_CMD),
//!   never as an unsafe duty; a safe_cmd it puts on Zenoh never reaches the bus;
//! - killing it, or the bridge, leaves the robot at zero (the ground truth
//!   after the kill); the launcher restarts the bridge and the remote
//!   controller drives again through the new one;
//! - the bytes the bridge publishes are the samples the local bus carried
//!   (the sensor samples received remotely against the logger's recording).
//!
//! It prints the path's latency (sensor stamp to remote receipt, against the
//! logger's local receipt) and the bridge's CPU, for the record.

use horton_msgs::{FAULT_NO_POSE_CMD, LIMB_COUNT, SMA_COUNT, SensorSample, type_names};
use horton_system_tests::*;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// The seq of the full-duty SafeCommand the controller puts on Zenoh with
/// --probe (python/horton_zenoh_controller.py, ROGUE_SEQ), and the seq of
/// the Setpoint it puts (MARKER_SEQ).
const ROGUE_SEQ: u64 = 0x0BAD_5AFE;
const MARKER_SEQ: u64 = 0x5E7_0001;
/// The controller's first run stalls every DELAY_EVERY-th answer by DELAY_S.
const DELAY_EVERY: u64 = 40;
const DELAY_S: f64 = 0.02;
const SENSOR_ENCODING: &str = "application/octet-stream;horton.SensorSample.v1";

/// A free TCP port on loopback (the OS picks it; parallel runs do not collide).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port on 127.0.0.1")
}

/// The remote controller, killed if the test ends early.
struct Remote {
    child: Child,
    log: PathBuf,
    started_ns: u64,
}

impl Remote {
    fn start(
        dir: &Path,
        name: &str,
        config: &Path,
        ns: &str,
        endpoint: &str,
        extra: &[&str],
    ) -> Remote {
        let record = dir.join(format!("{name}.rec"));
        let log = dir.join(format!("{name}.log"));
        let out = std::fs::File::create(&log).unwrap();
        let started_ns = monotonic_ns();
        let child = Command::new(python3())
            .arg(repo_root().join("python/horton_zenoh_controller.py"))
            .arg("--config")
            .arg(config)
            .args(["--ns", ns, "--connect", endpoint])
            .arg("--record")
            .arg(&record)
            .args(extra)
            // Found by processes_in_namespace if it outlived the test.
            .env("HORTON_NS", ns)
            .stdout(Stdio::from(out.try_clone().unwrap()))
            .stderr(Stdio::from(out))
            .spawn()
            .expect("cannot start the Python controller");
        Remote {
            child,
            log,
            started_ns,
        }
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }

    fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Remote {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// [`python3`] must import zenoh (eclipse-zenoh, xtask/requirements.txt).
fn require_python_zenoh() {
    let out = Command::new(python3())
        .args([
            "-c",
            "import importlib.metadata as m, zenoh; print(m.version('eclipse-zenoh'))",
        ])
        .output()
        .expect("python3");
    assert!(
        out.status.success(),
        "{} cannot import zenoh: run `cargo xtask setup` (xtask/requirements.txt has eclipse-zenoh)\n{}",
        python3().display(),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A SensorSample from its contract bytes, read by the offsets of
/// `horton_msgs::layout` (independently of the bridge's own code).
fn sensor_from_contract_bytes(b: &[u8]) -> SensorSample {
    let layout = horton_msgs::layout::describe();
    let (_, size, fields) = layout
        .iter()
        .find(|(name, _, _)| *name == type_names::SENSOR_SAMPLE)
        .unwrap();
    assert_eq!(b.len(), *size, "a SensorSample is {size} bytes");
    let at = |field: &str| fields.iter().find(|(f, _)| *f == field).unwrap().1;
    let u64_at = |o: usize| u64::from_le_bytes(b[o..o + 8].try_into().unwrap());
    let u32_at = |o: usize| u32::from_le_bytes(b[o..o + 4].try_into().unwrap());
    let f32_at = |o: usize| f32::from_bits(u32_at(o));
    SensorSample {
        seq: u64_at(at("seq")),
        stamp_ns: u64_at(at("stamp_ns")),
        mcu_time_us: u64_at(at("mcu_time_us")),
        temperature_c: std::array::from_fn(|i| f32_at(at("temperature_c") + 4 * i)),
        angle_deg: std::array::from_fn(|j| f32_at(at("angle_deg") + 4 * j)),
        valid: u32_at(at("valid")),
        mcu_seq: u32_at(at("mcu_seq")),
        _pad: u32_at(at("_pad")),
    }
}

/// Bit for bit (NaN equals NaN).
fn same_sensor(a: &SensorSample, b: &SensorSample) -> bool {
    let bits = |s: &SensorSample| {
        (
            s.seq,
            s.stamp_ns,
            s.mcu_time_us,
            s.temperature_c.map(f32::to_bits),
            s.angle_deg.map(f32::to_bits),
            s.valid,
            s.mcu_seq,
        )
    };
    bits(a) == bits(b)
}

/// (receive time, encoding, sample) for each line of a --record file.
fn read_record(path: &Path) -> Vec<(u64, String, SensorSample)> {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    text.lines()
        // A SIGKILL may cut the last line short.
        .filter(|l| l.len() > 200)
        .map(|l| {
            let mut words = l.split(' ');
            let recv: u64 = words.next().unwrap().parse().unwrap();
            let encoding = words.next().unwrap().to_string();
            let hex = words.next().unwrap();
            let bytes: Vec<u8> = (0..hex.len() / 2)
                .map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).unwrap())
                .collect();
            (recv, encoding, sensor_from_contract_bytes(&bytes))
        })
        .collect()
}

/// Waits until the ground truth's latest row, at most 50 ms old, is driven:
/// a kill right after it happens while the robot is driven (a remote
/// controller on a loaded machine misses some samples, each a zero).
fn wait_driven_now(log_dir: &Path, what: &str) {
    wait_until(Duration::from_secs(10), what, || {
        last_truth(log_dir)
            .is_some_and(|r| !all_zero(&r) && r.mono_ns + 50_000_000 > monotonic_ns())
    });
}

/// Waits until the ground truth shows the robot driven after `after_ns`.
fn wait_driven_after(log_dir: &Path, after_ns: u64, what: &str) -> u64 {
    let mut at = 0;
    wait_until(Duration::from_secs(20), what, || {
        last_truth(log_dir).is_some_and(|r| {
            at = r.mono_ns;
            r.mono_ns > after_ns && !all_zero(&r)
        })
    });
    at
}

#[test]
fn a_remote_python_controller_drives_through_the_bridge_gated_by_the_local_supervisor() {
    require_python_zenoh();
    let _serial = serial();
    bin_dir();
    let before = Leftovers::snapshot();
    let ns = namespace("zenoh");
    let dir = run_dir("zenoh");
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let config = write_config(&dir, &ns, |t| {
        // A bridge restart waits 1 s, so that the gap is long enough to judge.
        t + &format!(
            "\n[services.zenoh]\nenabled = true\nlisten = [\"{endpoint}\"]\nbackoff_s = 1.0\n"
        )
    });
    let scenario = Scenario::load(&config);
    let up = Up::start(
        &ns,
        &dir,
        &config,
        &["--duration", "40", "--controller", "none"],
    );
    let log_dir = up.log_dir();
    wait_until(Duration::from_secs(30), "the bridge to start", || {
        up.service_log("zenoh").contains("horton-zenoh: namespace")
    });
    let (bridge_pid, _, _) = service_status(&ns, "zenoh").expect("the state file lists zenoh");
    let bridge_pid = bridge_pid.expect("the bridge runs");
    assert!(
        service_status(&ns, "controller").is_none(),
        "--controller none starts no local controller"
    );

    // Run 1: stalls every 40th answer by 20 ms.
    let delay_every = DELAY_EVERY.to_string();
    let delay_s = DELAY_S.to_string();
    let remote1 = Remote::start(
        &dir,
        "remote1",
        &config,
        &ns,
        &endpoint,
        &["--delay-every", &delay_every, "--delay-s", &delay_s],
    );
    let driven_at = wait_driven_after(
        &log_dir,
        remote1.started_ns,
        "the remote controller to drive the robot",
    );
    // Three seconds of driving on the trajectory's ramp.
    wait_truth_past(&log_dir, driven_at + 3_000_000_000, "3 s of remote control");
    let remote1_cpu = cpu_and_age_s(remote1.pid());
    let remote1_text = remote1.log_text();
    wait_driven_now(
        &log_dir,
        "the robot driven just before killing the remote controller",
    );
    let kill_remote_ns = signal(remote1.pid(), libc::SIGKILL, "the remote controller");
    drop(remote1);
    wait_truth_past(
        &log_dir,
        kill_remote_ns + 500_000_000,
        "0.5 s after killing the remote controller",
    );

    // Run 2: a prompt controller that also puts a rogue safe_cmd and a
    // marker setpoint; then the bridge is killed under it.
    let remote2 = Remote::start(&dir, "remote2", &config, &ns, &endpoint, &["--probe"]);
    let driven2_at = wait_driven_after(
        &log_dir,
        remote2.started_ns,
        "the second remote controller to drive",
    );
    wait_truth_past(
        &log_dir,
        driven2_at + 1_000_000_000,
        "1 s of the second controller",
    );
    let bridge_cpu = cpu_and_age_s(bridge_pid);
    wait_driven_now(&log_dir, "the robot driven just before killing the bridge");
    let (_, kill_bridge_ns) = signal_service(&ns, "zenoh", libc::SIGKILL);
    let new_bridge = wait_restarted(&ns, "zenoh", bridge_pid);
    let bridge_back_ns = process_start_mono_ns(new_bridge).expect("the new bridge's start");
    let driven3_at = wait_driven_after(
        &log_dir,
        bridge_back_ns,
        "the remote controller to drive again through the restarted bridge",
    );
    wait_truth_past(
        &log_dir,
        driven3_at + 300_000_000,
        "0.3 s through the new bridge",
    );
    signal(remote2.pid(), libc::SIGTERM, "the second remote controller");
    let mut remote2 = remote2;
    let status = remote2.child.wait().unwrap();
    let remote2_text = remote2.log_text();
    println!("remote1:\n{remote1_text}\nremote2:\n{remote2_text}");
    assert!(
        status.success(),
        "the remote controller exits 0 on SIGTERM: {status:?}"
    );
    assert!(!remote1_text.contains("Traceback") && !remote2_text.contains("Traceback"));
    assert!(
        remote2_text.contains(", 0 marker setpoints echoed"),
        "the bridge sent the remote's own setpoints back to it: {remote2_text}"
    );

    let output = up.interrupt(Duration::from_secs(30));
    let text = describe(&output);
    println!("{text}");
    println!(
        "zenoh.log:\n{}",
        std::fs::read_to_string(log_dir.join("zenoh.log")).unwrap_or_default()
    );
    assert!(output.status.success(), "horton up failed: {text}");
    let restarts = summary_restarts(&String::from_utf8_lossy(&output.stdout));
    assert!(
        restarts.contains(&("zenoh".to_string(), 1)),
        "the summary shows the bridge restarted once: {restarts:?}"
    );

    let rows = truth::read(&log_dir.join(truth::FILE_NAME)).expect("ground truth");
    assert_safe(&rows, &scenario, "remote controller over zenoh");

    // Killing the remote controller, then the bridge: zero until it is back.
    let deadline = scenario.zero_deadline_ns();
    assert_zero_between(
        &rows,
        &scenario,
        (kill_remote_ns + deadline, remote2.started_ns),
        kill_remote_ns,
        "after SIGKILL of the remote controller",
    );
    assert!(
        driven_before(&rows, kill_bridge_ns),
        "driven before the bridge was killed"
    );
    assert_zero_between(
        &rows,
        &scenario,
        (kill_bridge_ns + deadline, bridge_back_ns),
        kill_bridge_ns,
        "after SIGKILL of the bridge",
    );

    // The remote controller drove each limb far from its setpoint toward
    // it: the wire that bends it that way got more duty than its antagonist
    // (wire 2j bends limb j positive, 2j+1 negative). A few seconds are too
    // short for the SMA to reach its transformation and move the limbs
    // themselves (a local controller's run shows the same), so the duties
    // are what is judged, on the ground truth.
    let setpoint_at = |t_s: f64| -> [f64; LIMB_COUNT] {
        let share = (t_s / scenario.setpoint_time_s).min(1.0);
        std::array::from_fn(|j| scenario.setpoint_deg[j] * share)
    };
    let window: Vec<&TruthRow> = rows
        .iter()
        .filter(|r| r.mono_ns <= kill_remote_ns && r.mono_ns + 1_000_000_000 > kill_remote_ns)
        .collect();
    let t_s = window.last().expect("rows before the kill").time_s;
    let sp = setpoint_at(t_s);
    let mean = |f: &dyn Fn(&TruthRow) -> f64| {
        window.iter().map(|r| f(r)).sum::<f64>() / window.len() as f64
    };
    let mut judged = 0;
    for limb in REACHABLE_LIMBS {
        let angle = mean(&|r| r.angles_deg[limb]);
        let error = sp[limb] - angle;
        let (toward, away) = if error > 0.0 {
            (2 * limb, 2 * limb + 1)
        } else {
            (2 * limb + 1, 2 * limb)
        };
        let (duty_toward, duty_away) = (mean(&|r| r.duty[toward]), mean(&|r| r.duty[away]));
        println!(
            "limb {limb}: over the 1 s before t = {t_s:.2} s mean angle {angle:.2} deg, setpoint {:.2}; \
             mean duty toward it {duty_toward:.3}, away {duty_away:.3}",
            sp[limb]
        );
        if error.abs() > 2.0 {
            judged += 1;
            assert!(
                duty_toward > duty_away,
                "limb {limb}, {error:.2} deg from its setpoint, was not driven toward it: \
                 wire {toward} mean duty {duty_toward:.3}, wire {away} {duty_away:.3}"
            );
        }
    }
    assert!(judged >= 1, "no limb far enough from its setpoint to judge");

    // What the local bus carried (the logger's recording).
    let log = LogData::of_run(&log_dir);
    let cmds: Vec<_> = log.safe_cmds().collect();
    for c in &cmds {
        assert_ne!(c.seq, ROGUE_SEQ, "a safe_cmd put on Zenoh reached the bus");
        for i in 0..SMA_COUNT {
            let (d, u) = (c.duty[i], c.u_max[i]);
            assert!(
                d == 0.0 || (d > 0.0 && d <= u && d <= 1.0),
                "safe_cmd {} wire {i}: duty {d} against u_max {u}",
                c.seq
            );
        }
    }
    let markers = log.setpoints().filter(|p| p.seq == MARKER_SEQ).count();
    println!("{markers} remote marker setpoints reached the local bus");
    assert!(
        markers >= 5,
        "the bridge carried only {markers} remote setpoints onto the bus"
    );
    // Each stalled answer (pose_cmd seq 39, 79, ... of run 1) came after the
    // supervisor's wait: its sample was answered with zeros.
    let safe_by_sensor: HashMap<u64, _> = cmds
        .iter()
        .filter(|c| c.stamp_ns < kill_remote_ns)
        .map(|c| (c.sensor_seq, *c))
        .collect();
    let pose_cmds: Vec<_> = log
        .samples
        .iter()
        .filter_map(|(recv, s)| match s {
            horton_log::Sample::PoseCmd(p) if *recv < kill_remote_ns => Some(*p),
            _ => None,
        })
        .collect();
    assert!(
        pose_cmds.len() > 200,
        "the remote controller's commands reached the bus ({})",
        pose_cmds.len()
    );
    let delayed: Vec<_> = pose_cmds
        .iter()
        .filter(|p| p.seq % DELAY_EVERY == DELAY_EVERY - 1)
        .collect();
    let missed = delayed
        .iter()
        .filter(|p| {
            safe_by_sensor.get(&p.sensor_seq).is_some_and(|c| {
                c.faults & FAULT_NO_POSE_CMD != 0 && c.duty.iter().all(|d| *d == 0.0)
            })
        })
        .count();
    let misses_total = cmds
        .iter()
        .filter(|c| c.stamp_ns > driven_at && c.stamp_ns < kill_remote_ns)
        .filter(|c| c.faults & FAULT_NO_POSE_CMD != 0)
        .count();
    println!(
        "run 1: {} pose commands on the bus, {} stalled by {DELAY_S} s, {missed} of them answered with zeros \
         (FAULT_NO_POSE_CMD); {misses_total} pose_cmd_wait misses in all while it drove",
        pose_cmds.len(),
        delayed.len()
    );
    assert!(
        delayed.len() >= 5,
        "too few stalled answers to judge ({})",
        delayed.len()
    );
    assert!(
        missed * 10 >= delayed.len() * 8,
        "only {missed} of {} stalled answers show as pose_cmd_wait misses",
        delayed.len()
    );

    // The bridge's bytes are the bus's samples, and how late they arrive.
    let logged: HashMap<(u64, u64), (u64, &SensorSample)> = log
        .samples
        .iter()
        .filter_map(|(recv, s)| match s {
            horton_log::Sample::Sensor(v) => Some(((v.seq, v.stamp_ns), (*recv, v))),
            _ => None,
        })
        .collect();
    let mut remote_ns = Vec::new();
    let mut local_ns = Vec::new();
    for path in [dir.join("remote1.rec"), dir.join("remote2.rec")] {
        let received = read_record(&path);
        assert!(
            received.len() > 100,
            "{}: only {} samples",
            path.display(),
            received.len()
        );
        for (recv, encoding, s) in &received {
            assert_eq!(encoding, SENSOR_ENCODING, "{}", path.display());
            let (logger_recv, bus) = logged.get(&(s.seq, s.stamp_ns)).unwrap_or_else(|| {
                panic!(
                    "{}: sensor sample {} received remotely is not in the log",
                    path.display(),
                    s.seq
                )
            });
            assert!(
                same_sensor(s, bus),
                "sample {} differs: remote {s:?}, bus {bus:?}",
                s.seq
            );
            remote_ns.push(recv.saturating_sub(s.stamp_ns));
            local_ns.push(logger_recv.saturating_sub(s.stamp_ns));
        }
    }
    // Per sample, the remote receipt against the logger's local one.
    println!(
        "{}",
        remote_latency_line("remote (bridge + zenoh + python)", &remote_ns, &local_ns)
    );
    if let Some((cpu, age)) = bridge_cpu {
        println!(
            "bridge CPU: {cpu:.2} s in {age:.1} s ({:.1} % of one core); load {}",
            100.0 * cpu / age,
            std::fs::read_to_string("/proc/loadavg")
                .unwrap_or_default()
                .trim()
        );
    }
    if let Some((cpu, age)) = remote1_cpu {
        println!(
            "remote python controller CPU: {cpu:.2} s in {age:.1} s ({:.1} %)",
            100.0 * cpu / age
        );
    }
    assert_clean(&ns, &before);
}
