//! The log tools on one real short stack run (shared by every test here):
//! `horton log export --mcap` read back with Python's `mcap` and checked
//! against the CSV export, `horton replay` (identical; a tampered log is
//! caught; a tighter model changes the bound), `horton plot` (PNG and SVG)
//! and `horton paper`.
//!
//! The run is in lockstep (`horton up --lockstep`, docs/ARCHITECTURE.md
//! section 11): its 4 robot seconds take a fraction of that in wall time.

use horton_log::{Entry, LogReader, LogWriter, Record, Sample};
use horton_system_tests::*;
use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::OnceLock;
use std::time::Duration;

/// Robot seconds of the shared run: enough for several thousand samples and
/// for the setpoints to start moving.
const RUN_S: &str = "4";

/// The shared run's log directory (the stack ran once, through `horton up`).
fn shared_run() -> PathBuf {
    static RUN: OnceLock<PathBuf> = OnceLock::new();
    RUN.get_or_init(|| {
        let _untimed = untimed();
        bin_dir();
        let ns = namespace("logtools");
        let dir = run_dir("logtools");
        let config = write_config(&dir, &ns, |t| t);
        let up = Up::start(&ns, &dir, &config, &["--lockstep", "--duration", RUN_S]);
        let log_dir = up.log_dir();
        let out = up.wait(Duration::from_secs(60));
        assert!(out.status.success(), "horton up failed: {}", describe(&out));
        assert!(log_dir.join(LOG_FILE).exists(), "no recording");
        log_dir
    })
    .clone()
}

fn horton(args: &[&str]) -> Output {
    horton_system_tests::launcher::horton_output(args)
}

fn text(out: &Output) -> String {
    describe(out)
}

fn log_path() -> PathBuf {
    shared_run().join(LOG_FILE)
}

#[test]
fn mcap_export_reads_back_in_python_like_the_csv_export() {
    let log = log_path();
    let dir = shared_run().join("export");
    let csv_dir = dir.join("csv");
    let mcap = dir.join("run.mcap");
    std::fs::create_dir_all(&dir).unwrap();
    let out = horton(&[
        "log",
        "export",
        "--csv",
        csv_dir.to_str().unwrap(),
        log.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "CSV export: {}", text(&out));
    let out = horton(&[
        "log",
        "export",
        "--mcap",
        mcap.to_str().unwrap(),
        log.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "MCAP export: {}", text(&out));

    let python = python3();
    let check = repo_root().join("tests/python/check_mcap.py");
    let out = std::process::Command::new(&python)
        .arg(&check)
        .arg(&mcap)
        .arg(&csv_dir)
        .output()
        .expect("cannot run python");
    assert!(
        out.status.success(),
        "{} {}: {} (run `cargo xtask setup` for the venv with mcap and jsonschema)",
        python.display(),
        check.display(),
        text(&out)
    );
    let counts: serde_json::Value =
        serde_json::from_slice(out.stdout.trim_ascii()).expect("one JSON line of counts");
    println!("MCAP messages per topic: {counts}");
    // The counts are the log's, and the run had real traffic on every loop topic.
    let data = LogData::read(&log);
    for topic in [
        "sensor",
        "pose_cmd",
        "safe_cmd",
        "supervisor_state",
        "setpoint",
    ] {
        let in_log = data
            .samples
            .iter()
            .filter(|(_, s)| s.topic().suffix() == topic)
            .count() as u64;
        assert_eq!(counts[topic].as_u64(), Some(in_log), "{topic}");
        assert!(
            in_log > 100,
            "{topic}: only {in_log} samples in a {RUN_S}-s run"
        );
    }
}

#[test]
fn replay_of_a_real_run_is_bit_for_bit_identical() {
    let out = horton(&["replay", log_path().to_str().unwrap()]);
    let t = text(&out);
    println!("{t}");
    assert_eq!(out.status.code(), Some(0), "{t}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout
        .lines()
        .find(|l| l.starts_with("identical: "))
        .unwrap_or_else(|| panic!("no verdict: {t}"));
    let commands: u64 = line["identical: ".len()..]
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(commands > 100, "{line}");
    assert!(
        line.contains(&format!("and {commands} supervisor states")),
        "every state compared: {line}"
    );
}

/// Rewrites `from` to `to` with one safe_cmd's duty changed; returns that
/// command's index among the safe_cmds and its seq.
fn tamper(from: &Path, to: &Path) -> (usize, u64) {
    let reader =
        LogReader::new(std::io::BufReader::new(std::fs::File::open(from).unwrap())).unwrap();
    let mut writer: Option<LogWriter<std::fs::File>> = None;
    let mut safe_index = 0;
    let mut changed = None;
    for entry in reader {
        let Entry::Record { record, .. } = entry.unwrap() else {
            continue;
        };
        let record = match record {
            Record::Sample {
                recv_ns,
                sample: Sample::SafeCmd(mut cmd),
            } => {
                if changed.is_none() && safe_index >= 150 {
                    cmd.duty[3] = if cmd.duty[3] == 0.0 { 0.01 } else { 0.0 };
                    changed = Some((safe_index, cmd.seq));
                }
                safe_index += 1;
                Record::Sample {
                    recv_ns,
                    sample: Sample::SafeCmd(cmd),
                }
            }
            other => other,
        };
        match (&mut writer, &record) {
            (None, Record::Session(s)) => {
                writer = Some(LogWriter::create(std::fs::File::create(to).unwrap(), s).unwrap())
            }
            (Some(w), r) => w.write(r).unwrap(),
            (None, _) => panic!("the log does not start with a session"),
        }
    }
    writer.unwrap().flush().unwrap();
    changed.expect("the run has more than 150 safe_cmds")
}

#[test]
fn replay_catches_a_tampered_duty_and_prints_the_sample() {
    let tampered = shared_run().join("tampered.hlog");
    let (index, seq) = tamper(&log_path(), &tampered);
    let out = horton(&["replay", tampered.to_str().unwrap()]);
    let t = text(&out);
    println!("{t}");
    assert_eq!(out.status.code(), Some(1), "{t}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains(&format!(
            "DIFFERS at safe_cmd #{index}: safe_cmd.duty[3] (L2-)"
        )),
        "names the command and the field: {t}"
    );
    assert!(
        stdout.contains(&format!("seq {seq},")),
        "prints the sample: {t}"
    );
    assert!(
        stdout.contains("temperature_c"),
        "prints the gated sensor sample: {t}"
    );
}

/// The what-if table's `mean u_max old -> new` per wire.
fn mean_u_max(stdout: &str) -> Vec<(String, f64, f64)> {
    stdout
        .lines()
        .filter_map(|l| {
            let mut words = l.split_whitespace();
            let wire = words.next()?;
            if !horton_msgs::SMA_NAMES.contains(&wire) {
                return None;
            }
            let old: f64 = words.next()?.parse().ok()?;
            words.next()?; // ->
            let new: f64 = words.next()?.parse().ok()?;
            Some((wire.to_string(), old, new))
        })
        .collect()
}

#[test]
fn replay_with_a_tighter_model_lowers_every_bound() {
    let log = log_path();
    let recorded = horton_system_tests::LogData::read(&log).sessions[0]
        .1
        .config_toml
        .clone();
    let mut config = horton_config::parse(&recorded, Path::new("recorded")).unwrap();
    // Heats 25 % faster: the bound (u_max ~ 1/a2) must come down on every wire.
    for sma in &mut config.sma {
        sma.a2 *= 1.25;
    }
    let path = shared_run().join("tighter.toml");
    std::fs::write(&path, config.to_toml()).unwrap();

    let out = horton(&[
        "replay",
        log.to_str().unwrap(),
        "--config",
        path.to_str().unwrap(),
    ]);
    let t = text(&out);
    println!("{t}");
    assert_eq!(out.status.code(), Some(0), "{t}");
    let rows = mean_u_max(&String::from_utf8_lossy(&out.stdout));
    assert_eq!(rows.len(), 10, "a row per wire: {t}");
    for (wire, old, new) in rows {
        assert!(
            new < old,
            "{wire}: mean u_max {old} -> {new} should fall: {t}"
        );
    }

    // The recorded config itself changes nothing.
    let same = shared_run().join("same.toml");
    std::fs::write(
        &same,
        horton_config::parse(&recorded, Path::new("r"))
            .unwrap()
            .to_toml(),
    )
    .unwrap();
    let out = horton(&[
        "replay",
        log.to_str().unwrap(),
        "--config",
        same.to_str().unwrap(),
    ]);
    for (wire, old, new) in mean_u_max(&String::from_utf8_lossy(&out.stdout)) {
        assert_eq!(
            old, new,
            "{wire}: the recorded config replays its own bound"
        );
    }
}

#[test]
fn plot_writes_a_png_and_an_svg_with_names_and_units() {
    let log = log_path();
    let png = shared_run().join("fig4.png");
    let svg = shared_run().join("fig4.svg");
    let out = horton(&[
        "plot",
        log.to_str().unwrap(),
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out));
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "a PNG");
    let width = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let height = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    assert_eq!((width, height), (1600, 1500));
    assert!(
        bytes.len() > 30_000,
        "a drawn figure, not a blank one: {} bytes",
        bytes.len()
    );

    let out = horton(&[
        "plot",
        log.to_str().unwrap(),
        "--out",
        svg.to_str().unwrap(),
        "--svg",
    ]);
    assert!(out.status.success(), "{}", text(&out));
    let svg_text = std::fs::read_to_string(&svg).unwrap();
    assert!(svg_text.starts_with("<svg"), "an SVG");
    for needle in horton_msgs::SMA_NAMES
        .iter()
        .chain(horton_msgs::LIMB_NAMES.iter())
        .copied()
        .chain([
            "time (s)",
            "temperature (°C)",
            "duty (%)",
            "bending angle θ (deg)",
            "T_max 90 °C",
        ])
    {
        assert!(svg_text.contains(needle), "the SVG names {needle:?}");
    }
    assert!(
        svg_text.len() < 5_000_000,
        "thinned: {} bytes",
        svg_text.len()
    );
}

#[test]
fn paper_writes_the_outcomes_beside_the_papers() {
    let dir = shared_run();
    let out = horton(&["paper", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out));
    let md = std::fs::read_to_string(dir.join("paper.md")).unwrap();
    println!("{md}");
    for row in [
        "| S1- held at its bound |",
        "| L3+ at its bound during the push |",
        "| L1 converges |",
        "| L2 converges |",
        "| S2 converges |",
        "| peak temperature vs T_max |",
    ] {
        assert!(md.contains(row), "paper.md has {row}");
    }
    // A 4-s run never reaches the push: L3+ is reported as not at its bound.
    assert!(md.contains("40-77 s"), "the paper's window");
    let wires = md
        .lines()
        .filter(|l| {
            horton_msgs::SMA_NAMES
                .iter()
                .any(|w| l.starts_with(&format!("| {w} |")))
        })
        .count();
    assert_eq!(wires, 10, "a row per wire");
}
