//! The real logger binary against samples published from the test: exact
//! counts after SIGTERM, a readable file after SIGKILL, and a restarted
//! logger that appends a new session. Every wait polls for a condition with a
//! deadline and fails with the logger's own output.

use horton_bus::{AllTopics, Bus, BusPublisher};
use horton_log::{Entry, LogReader, Record, Summary, TOPICS, csv_columns, export_csv, summarize};
use horton_msgs::{
    DriverStats, PoseCommand, SafeCommand, SensorSample, Setpoint, SupervisorState, Topic,
};
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

const DEADLINE: Duration = Duration::from_secs(20);

fn config_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/horton.toml")
}

/// One test's namespace, log directory and logger process.
struct Run {
    ns: String,
    dir: PathBuf,
    child: Option<Child>,
    starts: u32,
}

impl Run {
    fn new(tag: &str) -> Self {
        let ns = format!("lgt_{tag}_{}", std::process::id());
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(&ns);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Self {
            ns,
            dir,
            child: None,
            starts: 0,
        }
    }

    fn log_path(&self) -> PathBuf {
        self.dir.join("horton.hlog")
    }

    /// Starts the logger; `via_env` passes the log directory as the launcher's
    /// environment variable only, else as `--log-dir`.
    fn start(&mut self, via_env: bool) {
        self.starts += 1;
        let out = File::create(self.dir.join(format!("logger-{}.log", self.starts))).unwrap();
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_horton-logger"));
        cmd.env("HORTON_NS", &self.ns)
            .env("HORTON_CONFIG", config_path())
            .stdin(Stdio::null())
            .stderr(out.try_clone().unwrap())
            .stdout(out);
        if via_env {
            cmd.env("HORTON_LOG_DIR", &self.dir);
        } else {
            cmd.env_remove("HORTON_LOG_DIR")
                .arg("--log-dir")
                .arg(&self.dir);
        }
        self.child = Some(cmd.spawn().expect("cannot start horton-logger"));
    }

    /// Everything the logger processes of this run printed.
    fn output(&self) -> String {
        (1..=self.starts)
            .map(|n| {
                std::fs::read_to_string(self.dir.join(format!("logger-{n}.log")))
                    .unwrap_or_default()
            })
            .collect::<Vec<_>>()
            .join("---- restart ----\n")
    }

    fn summary(&self) -> Option<Summary> {
        summarize(File::open(self.log_path()).ok()?).ok()
    }

    /// Polls until `cond` gives a value; fails after the deadline, saying `what`.
    fn wait_for<T>(&mut self, what: &str, mut cond: impl FnMut(&mut Self) -> Option<T>) -> T {
        let start = Instant::now();
        loop {
            if let Some(v) = cond(self) {
                return v;
            }
            if let Some(child) = self.child.as_mut()
                && let Ok(Some(status)) = child.try_wait()
            {
                panic!(
                    "waiting for {what}: the logger exited ({status})\n{}",
                    self.output()
                );
            }
            assert!(
                start.elapsed() < DEADLINE,
                "waiting for {what}: not after {DEADLINE:?}; summary {:?}\nlogger output:\n{}",
                self.summary(),
                self.output()
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Waits until the file holds `sessions` sessions: the logger is subscribed.
    fn wait_ready(&mut self, sessions: usize) {
        self.wait_for(&format!("session {sessions} in the log"), |r| {
            r.summary()
                .filter(|s| s.sessions.len() == sessions)
                .map(|_| ())
        });
    }

    fn wait_records(&mut self, topic: Topic, n: u64) -> Summary {
        self.wait_for(&format!("{n} {} records", topic.suffix()), |r| {
            r.summary().filter(|s| s.records(topic) >= n)
        })
    }

    /// CPU time (user + system) the running logger has used, from /proc.
    fn cpu_s(&self) -> f64 {
        let pid = self.child.as_ref().expect("logger running").id();
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
        // Fields after the command name, which is in parentheses.
        let fields: Vec<&str> = stat[stat.rfind(')').unwrap() + 2..].split(' ').collect();
        let ticks: f64 = fields[11].parse::<f64>().unwrap() + fields[12].parse::<f64>().unwrap();
        // SAFETY: sysconf has no preconditions.
        ticks / unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64
    }

    fn signal(&self, sig: libc::c_int) {
        let pid = self.child.as_ref().expect("logger running").id() as libc::pid_t;
        // SAFETY: signalling our own child, which we have not reaped yet.
        assert_eq!(unsafe { libc::kill(pid, sig) }, 0);
    }

    /// Waits for the logger to exit (and reaps it).
    fn wait_exit(&mut self) -> ExitStatus {
        let mut child = self.child.take().expect("logger running");
        let start = Instant::now();
        loop {
            if let Some(status) = child.try_wait().unwrap() {
                return status;
            }
            if start.elapsed() > DEADLINE {
                let _ = child.kill();
                let _ = child.wait();
                panic!(
                    "the logger did not exit within {DEADLINE:?}\n{}",
                    self.output()
                );
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        // A failed test must not leave a logger behind.
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
        // Keep the files of a failed test for a look.
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// Publishers on every topic of the run's namespace; the services are
/// created first, as the launcher does.
struct Publishers {
    _topics: AllTopics,
    sensor: BusPublisher<SensorSample>,
    setpoint: BusPublisher<Setpoint>,
    pose_cmd: BusPublisher<PoseCommand>,
    safe_cmd: BusPublisher<SafeCommand>,
    driver_stats: BusPublisher<DriverStats>,
    supervisor_state: BusPublisher<SupervisorState>,
    _bus: Bus,
}

impl Publishers {
    fn new(ns: &str) -> Self {
        let bus = Bus::join("logger-test", ns).unwrap();
        let topics = bus.create_all().unwrap();
        Self {
            sensor: bus.publisher().unwrap(),
            setpoint: bus.publisher().unwrap(),
            pose_cmd: bus.publisher().unwrap(),
            safe_cmd: bus.publisher().unwrap(),
            driver_stats: bus.publisher().unwrap(),
            supervisor_state: bus.publisher().unwrap(),
            _topics: topics,
            _bus: bus,
        }
    }

    fn send(&self, topic: Topic, seq: u64) {
        match topic {
            Topic::Sensor => self.sensor.send(sensor(seq)),
            Topic::Setpoint => self.setpoint.send(Setpoint {
                seq,
                stamp_ns: seq,
                angle_deg: [seq as f32; 5],
                _pad: 0,
            }),
            Topic::PoseCmd => self.pose_cmd.send(PoseCommand {
                seq,
                stamp_ns: seq,
                sensor_seq: seq,
                duty: [0.25; 10],
            }),
            Topic::SafeCmd => self.safe_cmd.send(SafeCommand {
                seq,
                stamp_ns: seq,
                sensor_seq: seq,
                duty: [0.0; 10],
                u_max: [0.5; 10],
                requested: [f32::NAN; 10],
                limited: 0,
                faults: 1 << 16,
            }),
            Topic::DriverStats => self.driver_stats.send(DriverStats {
                seq,
                window_cycles: 100,
                ..DriverStats::default()
            }),
            Topic::SupervisorState => self.supervisor_state.send(SupervisorState {
                seq,
                stamp_ns: seq,
                sensor_seq: seq,
                ..SupervisorState::empty()
            }),
            Topic::ArmState => unreachable!("not a recorded topic"),
        }
        .unwrap();
    }
}

fn sensor(seq: u64) -> SensorSample {
    let mut s = SensorSample::invalid();
    s.seq = seq;
    s.stamp_ns = 1_000 + seq;
    s.temperature_c = std::array::from_fn(|i| 25.0 + i as f32);
    s.temperature_c[9] = f32::NAN;
    s.angle_deg = [seq as f32; 5];
    s.valid = 0x1f_01ff;
    s
}

fn sensor_seqs(path: &Path) -> Vec<u64> {
    LogReader::new(File::open(path).unwrap())
        .unwrap()
        .filter_map(|e| match e.unwrap() {
            Entry::Record {
                record: Record::Sample { sample, .. },
                ..
            } if sample.topic() == Topic::Sensor => Some(sample.seq()),
            _ => None,
        })
        .collect()
}

#[test]
fn sigterm_flushes_and_the_export_has_every_sample() {
    let mut run = Run::new("term");
    let pubs = Publishers::new(&run.ns);
    run.start(false);
    run.wait_ready(1);

    // Rounds smaller than the logger's buffer (256), each waited for, so
    // that nothing may be lost and the counts must be exact.
    let total = [
        (Topic::Sensor, 600u64),
        (Topic::Setpoint, 60),
        (Topic::PoseCmd, 600),
        (Topic::SafeCmd, 600),
        (Topic::DriverStats, 6),
        (Topic::SupervisorState, 600),
    ];
    let per_round = 100;
    let mut sent = [0u64; 6];
    while sent.iter().zip(&total).any(|(s, (_, n))| s < n) {
        for (i, (topic, n)) in total.iter().enumerate() {
            let upto = (sent[i] + per_round).min(*n);
            for seq in sent[i]..upto {
                pubs.send(*topic, seq);
            }
            sent[i] = upto;
        }
        let want = sent;
        run.wait_for(&format!("{want:?} records"), |r| {
            r.summary()
                .filter(|s| TOPICS.iter().zip(&want).all(|(t, n)| s.records(*t) >= *n))
        });
    }

    run.signal(libc::SIGTERM);
    let status = run.wait_exit();
    assert!(status.success(), "logger exit: {status}\n{}", run.output());
    let output = run.output();
    assert!(output.contains("recording to"), "{output}");
    assert!(output.contains("stopped after"), "{output}");
    assert!(
        !output.contains("logger: lost"),
        "nothing may be lost: {output}"
    );

    let csv_dir = run.dir.join("csv");
    let export = export_csv(File::open(run.log_path()).unwrap(), &csv_dir).unwrap();
    assert_eq!(export.log.sessions.len(), 1);
    assert_eq!(export.log.sessions[0].session.namespace, run.ns);
    assert!(
        export.log.sessions[0]
            .session
            .config_toml
            .contains("[supervisor]")
    );
    assert!(export.log.damaged.is_empty(), "{}", export.log);
    assert_eq!(
        export.log.truncated_tail, None,
        "a clean stop leaves no torn tail"
    );
    for (topic, n) in total {
        assert_eq!(*export.rows.get(topic), n, "{topic:?}: {}", export.log);
        let stats = export.log.topics.get(topic);
        assert_eq!(
            (stats.gaps, stats.lost, stats.restarts),
            (0, 0, 0),
            "{topic:?}"
        );
        let text =
            std::fs::read_to_string(csv_dir.join(format!("{}.csv", topic.suffix()))).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next().unwrap(), csv_columns(topic).join(","));
        assert_eq!(lines.count() as u64, n, "{topic:?} rows");
    }

    // The sensor rows are the samples sent, in order, NaN as NaN.
    let text = std::fs::read_to_string(csv_dir.join("sensor.csv")).unwrap();
    let cols = csv_columns(Topic::Sensor);
    let col = |name: &str| cols.iter().position(|c| c == name).unwrap();
    let rows: Vec<Vec<&str>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    let seqs: Vec<u64> = rows
        .iter()
        .map(|r| r[col("seq")].parse().unwrap())
        .collect();
    assert_eq!(seqs, (0..600).collect::<Vec<_>>());
    assert!(rows.iter().all(|r| r[col("temperature_c_9")] == "NaN"));
    assert!(rows.iter().all(|r| r[col("temperature_c_3")] == "28"));
    let recv: Vec<u64> = rows
        .iter()
        .map(|r| r[col("recv_ns")].parse().unwrap())
        .collect();
    assert!(
        recv.windows(2).all(|w| w[0] <= w[1]),
        "receive times go forward"
    );
    assert!(recv[0] >= export.log.sessions[0].session.start_mono_ns);
}

#[test]
fn sigkill_leaves_a_readable_log_and_a_restart_appends_a_session() {
    let mut run = Run::new("kill");
    let pubs = Publishers::new(&run.ns);
    run.start(true);
    run.wait_ready(1);

    // Stream sensor samples at about 2 kHz, so that the logger's 256-sample
    // queue covers a scheduling stall of 100 ms (seen on a loaded 2-core
    // machine) without loss, and kill it while the stream goes on.
    let mut seq = 0u64;
    let mut killed = false;
    while !killed || seq < 2_000 {
        pubs.send(Topic::Sensor, seq);
        seq += 1;
        if seq.is_multiple_of(2) {
            std::thread::sleep(Duration::from_millis(1));
        }
        if !killed
            && seq.is_multiple_of(50)
            && run
                .summary()
                .is_some_and(|s| s.records(Topic::Sensor) >= 300)
        {
            run.signal(libc::SIGKILL);
            let status = run.wait_exit();
            assert_eq!(status.code(), None, "killed by a signal: {status}");
            killed = true;
        }
        assert!(
            seq < 200_000,
            "the logger never recorded 300 samples\n{}",
            run.output()
        );
    }
    let published_while_first_ran_or_down = seq;

    // Readable up to the last whole record: no damage, at most a torn tail,
    // and the recorded samples are the first ones sent, in order.
    let after_kill = run.summary().expect("the killed logger's file reads");
    assert!(after_kill.damaged.is_empty(), "{after_kill}");
    let kept = after_kill.records(Topic::Sensor);
    assert!(kept >= 300, "{after_kill}");
    if let Some((offset, len)) = after_kill.truncated_tail {
        assert_eq!(offset, after_kill.end_of_last_record);
        assert!(len < 12 + 200, "a tail is at most one record");
    }
    assert_eq!(sensor_seqs(&run.log_path()), (0..kept).collect::<Vec<_>>());

    // The restarted logger cuts any torn tail, appends a session and records on.
    run.start(true);
    run.wait_ready(2);
    let more = 500;
    for _ in 0..more {
        pubs.send(Topic::Sensor, seq);
        seq += 1;
        if seq.is_multiple_of(2) {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    run.wait_records(Topic::Sensor, kept + more);
    run.signal(libc::SIGTERM);
    let status = run.wait_exit();
    assert!(status.success(), "{status}\n{}", run.output());
    assert!(run.output().contains("appending after"), "{}", run.output());

    let summary = run.summary().unwrap();
    assert_eq!(summary.sessions.len(), 2, "{summary}");
    assert!(
        summary.damaged.is_empty() && summary.truncated_tail.is_none(),
        "{summary}"
    );
    let s = summary.topics.get(Topic::Sensor);
    assert_eq!(s.samples, kept + more, "{summary}");
    assert_eq!((s.gaps, s.lost, s.restarts), (0, 0, 0), "{summary}");
    // The gap shows: everything sent between the last recorded sample and the
    // restart is counted as published while the logger was down.
    assert_eq!(
        s.missed_while_stopped,
        published_while_first_ran_or_down - kept,
        "{summary}"
    );
    let seqs = sensor_seqs(&run.log_path());
    let expected: Vec<u64> = (0..kept)
        .chain(published_while_first_ran_or_down..published_while_first_ran_or_down + more)
        .collect();
    assert_eq!(seqs, expected);
}

#[test]
fn a_second_logger_on_the_same_file_is_refused() {
    let mut run = Run::new("twice");
    let _pubs = Publishers::new(&run.ns);
    run.start(false);
    run.wait_ready(1);
    let first = run.child.take();
    run.start(false);
    let status = run.wait_exit();
    assert!(!status.success());
    assert!(
        run.output().contains("another logger is writing it"),
        "{}",
        run.output()
    );
    run.child = first;
    run.signal(libc::SIGTERM);
    assert!(run.wait_exit().success(), "{}", run.output());
    assert_eq!(
        run.summary().unwrap().sessions.len(),
        1,
        "the refused logger wrote nothing"
    );
}

#[test]
fn a_file_it_cannot_append_to_is_moved_aside_not_overwritten() {
    let mut run = Run::new("foreign");
    let _pubs = Publishers::new(&run.ns);
    std::fs::write(run.log_path(), b"somebody else's data\n").unwrap();
    run.start(false);
    run.wait_ready(1);
    run.signal(libc::SIGTERM);
    assert!(run.wait_exit().success(), "{}", run.output());
    let aside = run.dir.join("horton.hlog.old-1");
    assert_eq!(
        std::fs::read(&aside).unwrap(),
        b"somebody else's data\n",
        "{}",
        run.output()
    );
    assert!(
        run.output().contains("not a Horton log"),
        "{}",
        run.output()
    );
}

/// Throughput and CPU per record, printed:
/// `cargo test -p horton-logger --test process -- --ignored --nocapture measure`.
#[test]
#[ignore = "a measurement, not a check"]
fn measure_throughput() {
    let mut run = Run::new("rate");
    let pubs = Publishers::new(&run.ns);
    run.start(false);
    run.wait_ready(1);
    let mut seq = 0u64;
    let mut recorded = 0u64;

    // Settles once the record count stops growing.
    let settle = |run: &mut Run| {
        let mut last = u64::MAX;
        run.wait_for("the logger to catch up", |r| {
            std::thread::sleep(Duration::from_millis(250));
            let now = r.summary()?.records(Topic::Sensor);
            let done = now == last;
            last = now;
            done.then_some(now)
        })
    };

    // Paced at fixed rates for 2 s each: the highest rate without loss is
    // what the logger sustains.
    for rate in [1_000u64, 10_000, 50_000, 100_000, 200_000] {
        let cpu_before = run.cpu_s();
        let start = Instant::now();
        let mut sent = 0u64;
        while start.elapsed() < Duration::from_secs(2) {
            let due = (start.elapsed().as_secs_f64() * rate as f64) as u64;
            while sent < due {
                pubs.send(Topic::Sensor, seq);
                seq += 1;
                sent += 1;
            }
            std::thread::sleep(Duration::from_micros(500));
        }
        let now = settle(&mut run);
        let cpu_s = run.cpu_s() - cpu_before;
        println!(
            "paced {rate}/s: sent {sent}, recorded {}, lost {}; logger CPU {:.2} s = {:.2} us per record",
            now - recorded,
            sent - (now - recorded),
            cpu_s,
            cpu_s * 1e6 / (now - recorded) as f64
        );
        recorded = now;
    }
    // Flat out: the publisher outruns the logger; what the logger records
    // over the burst is its ceiling.
    let n = 300_000u64;
    let cpu_before = run.cpu_s();
    let start = Instant::now();
    for _ in 0..n {
        pubs.send(Topic::Sensor, seq);
        seq += 1;
    }
    let burst = start.elapsed().as_secs_f64();
    let now = settle(&mut run);
    let cpu_s = run.cpu_s() - cpu_before;
    println!(
        "flat out: published {n} sensor samples in {burst:.3} s ({:.0}/s); recorded {} ({:.0}/s), lost {}; logger CPU {cpu_s:.2} s",
        n as f64 / burst,
        now - recorded,
        (now - recorded) as f64 / burst,
        n - (now - recorded)
    );

    run.signal(libc::SIGTERM);
    assert!(run.wait_exit().success());
    println!("{}", run.output());
}
