//! `horton calibrate --config C --out FILE [--wires L1+,S1-] [--ceiling-c 70]`:
//! fits each wire's model on the robot the config drives, with the real
//! stack in the loop, and writes the config with the new `[[sma]]` models
//! and the `[supervisor.uncertainty]` the fits support.
//!
//! The shell around `crates/horton-calib`: it runs `horton up` with the
//! excitation (`excite.rs`, the hidden `horton calibrate-excite`) as the
//! pose controller, so the supervisor gates every duty with the prior
//! model; draws the progress bar from the excitation's progress file; stops
//! the stack once every wire is done and cooled down; fits each wire from
//! the recording (`recording.rs`: the readings and the duties the
//! supervisor applied); refuses a result that fails `horton verify`.

pub mod excite;
pub mod progress;
pub mod recording;
pub mod table;

use crate::build_siblings::ensure_built;
use horton_calib::{BoxNeed, ExcitationPlan, FitOptions, fit_wire, updated_config};
use horton_exit::{BAD_CONFIG, OK, SERVICE_FAILED, VERIFY_FAILED};
use horton_msgs::{SMA_COUNT, SMA_NAMES};
use indicatif::{ProgressBar, ProgressStyle};
use progress::Progress;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub struct CalibrateArgs {
    pub config: Option<PathBuf>,
    pub out: PathBuf,
    pub wires: Option<Vec<String>>,
    pub ceiling_c: f64,
    pub log_dir: Option<PathBuf>,
    /// Run in real time even where lockstep is available.
    pub real_time: bool,
    /// Whether this build's `horton up` has `--lockstep`.
    pub lockstep_available: bool,
}

/// The progress file and the spans file, in the run's log directory.
pub const PROGRESS_FILE: &str = "calibrate.progress";
pub const SPANS_FILE: &str = "calibrate.spans";

/// Wire names to indices; the error names the unknown one.
pub fn parse_wires(names: &[String]) -> Result<Vec<usize>, String> {
    let mut out = Vec::new();
    for n in names {
        let n = n.trim();
        let w = horton_config::Config::wire_index(n).ok_or_else(|| {
            format!(
                "--wires: unknown wire {n:?} (one of {})",
                SMA_NAMES.join(", ")
            )
        })?;
        if out.contains(&w) {
            return Err(format!("--wires: {n} is listed twice"));
        }
        out.push(w);
    }
    if out.is_empty() {
        return Err("--wires: no wire given".into());
    }
    Ok(out)
}

fn absolute(p: &Path) -> PathBuf {
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        std::env::current_dir().unwrap_or_default().join(p)
    }
}

pub fn run(args: CalibrateArgs) -> u8 {
    let config_path = absolute(&horton_config::resolve_path(args.config.as_deref()));
    let config = match crate::up::load_verified(&config_path) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let text = match std::fs::read_to_string(&config_path) {
        Ok(t) => t,
        Err(e) => {
            eprintln!(
                "horton calibrate: cannot read {}: {e}",
                config_path.display()
            );
            return BAD_CONFIG;
        }
    };
    let wires = match &args.wires {
        Some(names) => match parse_wires(names) {
            Ok(w) => w,
            Err(e) => {
                eprintln!("horton calibrate: {e}");
                return BAD_CONFIG;
            }
        },
        None => (0..SMA_COUNT).collect(),
    };
    let plan = ExcitationPlan::standard(wires.clone(), args.ceiling_c);
    let problems = plan.problems(config.supervisor.t_max_c);
    if !problems.is_empty() {
        eprintln!("horton calibrate: {}", problems.join("; "));
        return BAD_CONFIG;
    }
    if let Err(e) = ensure_built() {
        eprintln!("horton calibrate: {e}");
        return SERVICE_FAILED;
    }
    let log_dir = absolute(&args.log_dir.clone().unwrap_or_else(|| {
        let secs = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0);
        PathBuf::from("runs").join(format!("calibrate-{secs}"))
    }));
    if let Err(e) = std::fs::create_dir_all(&log_dir) {
        eprintln!("horton calibrate: cannot create {}: {e}", log_dir.display());
        return SERVICE_FAILED;
    }
    let lockstep = config.robot.is_sim() && args.lockstep_available && !args.real_time;
    println!(
        "horton calibrate: {} wire(s) {} on {}, ceiling {} C, {}; logs in {}",
        wires.len(),
        wires
            .iter()
            .map(|&w| SMA_NAMES[w])
            .collect::<Vec<_>>()
            .join(","),
        config.robot.port,
        args.ceiling_c,
        if lockstep { "lockstep" } else { "real time" },
        log_dir.display()
    );

    if let Err(e) = excite_on_the_stack(&config_path, &log_dir, &plan, lockstep) {
        eprintln!("horton calibrate: {e}");
        return SERVICE_FAILED;
    }

    // The fit, from what the supervisor applied.
    let spans = match recording::read_spans(&log_dir.join(SPANS_FILE)) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("horton calibrate: {e}");
            return SERVICE_FAILED;
        }
    };
    let all = match recording::series(&log_dir.join("horton.hlog"), &spans) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("horton calibrate: {e}");
            return SERVICE_FAILED;
        }
    };
    let options = FitOptions::for_robot(
        config.robot.period_s(),
        config.supervisor.uncertainty.sensor_lag_s,
    );
    let old_models = config.thermal_models();
    let reading_c = config.supervisor.uncertainty.reading_c;
    let mut models = Vec::new();
    let mut needs = Vec::new();
    let mut failed = false;
    for rec in &all {
        let (w, series) = (&rec.wire, &rec.series);
        match fit_wire(series, &options) {
            Ok(fit) => {
                let need = BoxNeed::of(&fit, reading_c);
                print!("{}", table::wire(*w, &old_models[*w], &fit, &need));
                models.push((*w, fit.model));
                needs.push(need);
            }
            Err(e) => {
                eprintln!("horton calibrate: wire {}: {e}", SMA_NAMES[*w]);
                if rec.distrusted_samples > 0 {
                    // The usual cause on a robot whose ambients differ per
                    // wire: the rest check (crates/horton-safety/src/rest.rs).
                    eprintln!(
                        "horton calibrate: wire {}: the supervisor distrusted its thermocouple \
                         (temp_implausible) on {} of {} samples and held it at zero; if its \
                         reading at rest is right, widen [supervisor.uncertainty] rest_spread_c \
                         (now {}) to cover the wires' spread of ambients",
                        SMA_NAMES[*w],
                        rec.distrusted_samples,
                        series.len(),
                        config
                            .supervisor
                            .uncertainty
                            .rest_spread_c
                            .map_or("unset".to_string(), |c| format!("{c} C"))
                    );
                }
                failed = true;
            }
        }
    }
    if failed {
        eprintln!("horton calibrate: nothing written");
        return VERIFY_FAILED;
    }
    let u = &config.supervisor.uncertainty;
    let old_box = BoxNeed {
        a2_rel: u.a2_rel,
        tau_rel: u.tau_rel,
        ambient_c: u.ambient_c,
    };
    let every_wire = (0..SMA_COUNT).all(|w| models.iter().any(|(m, _)| *m == w));
    let declared = horton_calib::declared(&needs, old_box, every_wire);
    println!(
        "uncertainty: a2_rel {:.3} -> {:.3}, tau_rel {:.3} -> {:.3}, ambient_c {:.2} -> {:.2}{}",
        old_box.a2_rel,
        declared.a2_rel,
        old_box.tau_rel,
        declared.tau_rel,
        old_box.ambient_c,
        declared.ambient_c,
        if every_wire {
            ""
        } else {
            " (not below the old box: some wires keep their old models)"
        }
    );
    let new_text = match updated_config(&text, &models, declared) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("horton calibrate: {}: {e}", config_path.display());
            return BAD_CONFIG;
        }
    };
    // On a simulated robot (horton-sim, or horton-hil's plant under
    // simavr) the [sim] mismatch is stated against the old models: unchanged, the written config would simulate another robot,
    // off the new models by about what calibration just removed.
    let new_text = if crate::up::simulated_robot(&config.robot.port).is_some() {
        match same_simulated_robot(&config, &models).and_then(|m| {
            println!("{}", table::sim_restated(&m));
            horton_calib::restated_sim(&new_text, &m)
        }) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("horton calibrate: {}: {e}", config_path.display());
                return BAD_CONFIG;
            }
        }
    } else {
        new_text
    };
    match check_and_write(&new_text, &args.out) {
        Ok(()) => {
            println!("horton calibrate: wrote {}", args.out.display());
            OK
        }
        Err((code, message)) => {
            eprintln!("horton calibrate: {message}");
            code
        }
    }
}

/// The `[sim]` mismatch that keeps `config`'s simulated robot the same
/// against the calibrated `models` (the other wires keep theirs).
fn same_simulated_robot(
    config: &horton_config::Config,
    models: &[(usize, horton_safety::ThermalModel)],
) -> Result<horton_calib::SimMismatch, String> {
    let robot = horton_sim::plant_params(config);
    let wire = |w: usize| robot.wires[w];
    let mut m = horton_calib::SimMismatch {
        a2: std::array::from_fn(|w| wire(w).a2_mismatch),
        tau: std::array::from_fn(|w| wire(w).tau_mismatch),
        ambient_c: std::array::from_fn(|w| wire(w).ambient_offset_c),
    };
    for &(w, model) in models {
        let restated = wire(w)
            .restated_against(model.into())
            .ok_or_else(|| format!("wire {}: cannot restate its [sim] mismatch against a model without a time constant", SMA_NAMES[w]))?;
        m.a2[w] = restated.a2_mismatch;
        m.tau[w] = restated.tau_mismatch;
        m.ambient_c[w] = restated.ambient_offset_c;
    }
    Ok(m)
}

/// Writes the new config only if it passes every check of `horton verify`.
fn check_and_write(text: &str, out: &Path) -> Result<(), (u8, String)> {
    let config = horton_config::parse(text, out).map_err(|e| {
        (
            BAD_CONFIG,
            format!("the new config does not load: {e}; nothing written"),
        )
    })?;
    // A fit whose error exceeds its own box leaves the simulated robot
    // outside it: written (verify passes), but said.
    if config.robot.is_sim() {
        for line in crate::verify::sim_against_box(&config)
            .iter()
            .filter(|l| l.ends_with("OUTSIDE"))
        {
            eprintln!("horton calibrate: warning: the simulated robot against the new box: {line}");
        }
    }
    let report = config.verify();
    let cost = config.conservatism();
    let failures = crate::verify::failures(&report, cost.as_deref());
    if !failures.is_empty() {
        return Err((
            VERIFY_FAILED,
            format!(
                "the new config fails verification; nothing written:\n  {}",
                failures.join("\n  ")
            ),
        ));
    }
    progress::write_atomically(out, text).map_err(|e| {
        (
            SERVICE_FAILED,
            format!("cannot write {}: {e}", out.display()),
        )
    })
}

/// Runs `horton up` with the excitation as its controller until every wire
/// is done, with a progress bar, then stops it.
fn excite_on_the_stack(
    config_path: &Path,
    log_dir: &Path,
    plan: &ExcitationPlan,
    lockstep: bool,
) -> Result<(), String> {
    let exe = std::env::current_exe().map_err(|e| format!("cannot find this executable: {e}"))?;
    let progress_path = log_dir.join(PROGRESS_FILE);
    let spans_path = log_dir.join(SPANS_FILE);
    let _ = std::fs::remove_file(&progress_path);
    let _ = std::fs::remove_file(&spans_path);
    let quote = |p: &Path| {
        shlex::try_quote(&p.display().to_string())
            .map(|q| q.into_owned())
            .map_err(|e| format!("{}: {e}", p.display()))
    };
    let wires = plan
        .wires
        .iter()
        .map(|w| SMA_NAMES[*w])
        .collect::<Vec<_>>()
        .join(",");
    let controller = format!(
        "{} calibrate-excite --wires {} --ceiling-c {} --progress {} --spans {}",
        quote(&exe)?,
        quote(Path::new(&wires))?,
        plan.ceiling_c,
        quote(&progress_path)?,
        quote(&spans_path)?
    );
    let up_log = std::fs::File::create(log_dir.join("up.log"))
        .map_err(|e| format!("cannot create {}: {e}", log_dir.join("up.log").display()))?;
    let mut cmd = Command::new(&exe);
    cmd.arg("up")
        .arg("--config")
        .arg(config_path)
        .arg("--log-dir")
        .arg(log_dir)
        .arg("--controller")
        .arg(&controller);
    if lockstep {
        cmd.arg("--lockstep");
    }
    let mut child = cmd
        .env_remove("CARGO_PKG_NAME") // built already: the launcher must not call cargo
        .stdin(Stdio::null())
        .stdout(up_log.try_clone().map_err(|e| e.to_string())?)
        .stderr(up_log)
        .spawn()
        .map_err(|e| format!("cannot start horton up: {e}"))?;

    let bar = ProgressBar::new(1000);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {percent:>3}% {elapsed_precise} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    // Wall-clock bound: the plan's longest, plus start-up and slack.
    let deadline = Instant::now() + Duration::from_secs_f64(plan.longest_s() * 1.5 + 60.0);
    let result = loop {
        if let Some(status) = child.try_wait().map_err(|e| e.to_string())? {
            break Err(format!(
                "horton up exited ({status}) before the excitation finished; see {}",
                log_dir.join("up.log").display()
            ));
        }
        if let Some(p) = std::fs::read_to_string(&progress_path)
            .ok()
            .and_then(|l| Progress::parse(&l))
        {
            bar.set_position((p.fraction() * 1000.0) as u64);
            bar.set_message(format!(
                "{}/{} wires done | {} {} {:.1} C",
                p.wires_done,
                p.wires_total,
                p.wire.map_or("-", |w| SMA_NAMES[w]),
                p.phase,
                p.reading_c
            ));
            if p.done {
                break Ok(());
            }
        }
        if Instant::now() >= deadline {
            break Err(format!(
                "the excitation did not finish within {:.0} s; see {}",
                plan.longest_s() * 1.5 + 60.0,
                log_dir.join("controller.log").display()
            ));
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    bar.finish();
    stop(&mut child);
    result
}

/// SIGTERM to the `horton up` we started (it stops the stack in its safe
/// order), SIGKILL after 15 s.
fn stop(child: &mut Child) {
    // SAFETY: kill(2) on the pid of our own child, which we have not reaped.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let deadline = Instant::now() + Duration::from_secs(15);
    while Instant::now() < deadline {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = child.kill();
    let _ = child.wait();
}
