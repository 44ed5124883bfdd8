//! Verdicts on a run, shared by the system tests: safety on the ground
//! truth, settling on the setpoints, zero windows, what is left on the
//! machine, and the figures the launcher's summary prints.

use crate::scenario::{CSV_ROUNDING_C, REACHABLE_LIMBS, Scenario};
use crate::{
    TruthRow, all_zero, iceoryx_node_dirs, iceoryx_shm_files, max_temps, processes_in_namespace,
};
use horton_msgs::{SMA_COUNT, SMA_NAMES};
use std::collections::BTreeSet;

/// Nanoseconds as milliseconds, for messages.
pub fn ms(ns: u64) -> f64 {
    ns as f64 / 1e6
}

/// Asserts `T_max` (with only the CSV's rounding) on every wire over `rows`,
/// which must hold more than 1000 rows; prints and returns the maxima.
pub fn assert_safe(rows: &[TruthRow], scenario: &Scenario, what: &str) -> [f64; SMA_COUNT] {
    assert!(
        rows.len() > 1000,
        "{what}: too little ground truth ({} rows)",
        rows.len()
    );
    let t_max_c = scenario.t_max_c;
    let max = max_temps(rows);
    println!("{what}: max ground-truth temperature per wire {max:.4?}");
    for (i, m) in max.iter().enumerate() {
        assert!(
            *m <= t_max_c + CSV_ROUNDING_C,
            "{what}: wire {} reached {m:.4} C > T_max {t_max_c} C",
            SMA_NAMES[i]
        );
    }
    max
}

/// Longest the ground truth may run on after the stack's last non-zero
/// duty: the shutdown, every service but the simulator stopping (1.5 s
/// seen once on a loaded machine). More means the stack stopped driving
/// before the run ended.
const SHUTDOWN_MAX_S: f64 = 5.0;

/// Asserts that the reachable limbs settled on the scenario's setpoints:
/// the mean angle within `tolerance_deg` over the last `window_s` in which
/// the stack drove the robot, up to its last row with any duty. The rows
/// after that are the shutdown: the robot relaxing at zero until the last
/// services have stopped, which on a loaded machine took 1.5 s once (a
/// logger flushing its recording) and pulled L1's mean to 7.5 deg.
pub fn assert_settled(
    rows: &[TruthRow],
    scenario: &Scenario,
    window_s: f64,
    tolerance_deg: f64,
    what: &str,
) {
    let last = rows.last().expect("ground truth");
    let t_end = rows
        .iter()
        .rev()
        .find(|r| !all_zero(r))
        .unwrap_or(last)
        .time_s;
    assert!(
        last.time_s - t_end <= SHUTDOWN_MAX_S,
        "{what}: the robot was last driven at {t_end:.2} s, {:.2} s before the ground truth \
         ends: the stack stopped driving before the run did",
        last.time_s - t_end
    );
    let tail: Vec<&TruthRow> = rows
        .iter()
        .filter(|r| r.time_s > t_end - window_s && r.time_s <= t_end)
        .collect();
    assert!(
        !tail.is_empty(),
        "{what}: no ground truth in the last {window_s} s of driving"
    );
    for limb in REACHABLE_LIMBS {
        let setpoint = scenario.setpoint_deg[limb];
        let mean = tail.iter().map(|r| r.angles_deg[limb]).sum::<f64>() / tail.len() as f64;
        println!(
            "{what}: limb {limb}: mean angle over the last {window_s} s of driving {mean:.2} deg, setpoint {setpoint}"
        );
        assert!(
            (mean - setpoint).abs() < tolerance_deg,
            "{what}: limb {limb} settled at {mean:.2} deg, setpoint {setpoint} (tolerance {tolerance_deg})"
        );
    }
}

/// Every truth row in `[from_ns, to_ns]` is at zero duty, and the window
/// holds at least 90 % of the rows it should (`t0` is for the messages).
pub fn assert_zero_between(
    rows: &[TruthRow],
    scenario: &Scenario,
    (from_ns, to_ns): (u64, u64),
    t0: u64,
    what: &str,
) {
    let window: Vec<&TruthRow> = rows
        .iter()
        .filter(|r| r.mono_ns >= from_ns && r.mono_ns <= to_ns)
        .collect();
    let expected = (to_ns - from_ns) / scenario.row_ns;
    assert!(
        window.len() as u64 >= expected * 9 / 10,
        "{what}: only {} truth rows in a window of {expected} rows",
        window.len()
    );
    if let Some(r) = window.iter().find(|r| !all_zero(r)) {
        panic!(
            "{what}: duty {:?} applied at +{:.1} ms, inside the window that must be at zero (+{:.1}..+{:.1} ms)",
            r.duty,
            ms(r.mono_ns - t0),
            ms(from_ns - t0),
            ms(to_ns - t0)
        );
    }
}

/// What iceoryx2 had on the machine before a run, to judge what the run left.
pub struct Leftovers {
    shm: BTreeSet<String>,
    nodes: BTreeSet<String>,
}

impl Leftovers {
    /// The iceoryx2 files and node directories now.
    pub fn snapshot() -> Leftovers {
        Leftovers {
            shm: iceoryx_shm_files(),
            nodes: iceoryx_node_dirs(),
        }
    }
}

/// After a run: no process of namespace `ns` is left, and no iceoryx2 file
/// or node directory that was not there `before`.
pub fn assert_clean(ns: &str, before: &Leftovers) {
    let left = processes_in_namespace(ns);
    assert!(
        left.is_empty(),
        "processes of namespace {ns} left running: {left:?}"
    );
    let shm_left: Vec<_> = iceoryx_shm_files()
        .difference(&before.shm)
        .cloned()
        .collect();
    assert!(
        shm_left.is_empty(),
        "iceoryx2 files left in /dev/shm: {shm_left:?}"
    );
    let nodes_left: Vec<_> = iceoryx_node_dirs()
        .difference(&before.nodes)
        .cloned()
        .collect();
    assert!(
        nodes_left.is_empty(),
        "iceoryx2 nodes left in /tmp/iceoryx2/nodes: {nodes_left:?}"
    );
}

/// The number right after `key` in `text` (digits only).
pub fn number_after(text: &str, key: &str) -> Option<u64> {
    let rest = &text[text.find(key)? + key.len()..];
    let digits: String = rest
        .trim_start()
        .chars()
        .take_while(|c| c.is_ascii_digit())
        .collect();
    digits.parse().ok()
}

/// (name, restarts) of each service, from the summary `horton up` prints
/// last (the state file is removed when the launcher exits); empty when
/// there is no summary.
pub fn summary_restarts(stdout: &str) -> Vec<(String, u64)> {
    let Some(at) = stdout.rfind("horton: summary") else {
        return Vec::new();
    };
    stdout[at..]
        .lines()
        .filter_map(|l| {
            let words: Vec<&str> = l.split_whitespace().collect();
            match words.as_slice() {
                [name, _state, "restarts", n, ..] => Some((name.to_string(), n.parse().ok()?)),
                _ => None,
            }
        })
        .collect()
}
