//! bench.json (everything measured) and bench.md (the tables), under
//! `runs/<run>/bench/`.

use crate::goals::{GoalCheck, drift_allowance_us};
use crate::machine::Machine;
use crate::peers::PeerResult;
use crate::stack::StackResult;
use serde::Serialize;
use std::fmt::Write;

#[derive(Serialize)]
pub struct Settings {
    pub seconds: f64,
    pub rates_hz: Vec<u32>,
    pub rt_modes: Vec<bool>,
    pub peer_seconds: f64,
    pub peer_period_us: u64,
    pub base_config: String,
}

#[derive(Serialize)]
pub struct Report {
    pub run: String,
    pub started_utc: String,
    pub machine: Machine,
    pub settings: Settings,
    pub stack: Vec<StackResult>,
    pub peers: Vec<PeerResult>,
    /// Issue 10's goals at 100 Hz, each with the bare chain's floor.
    pub goals: Vec<GoalCheck>,
    /// The base config's `driver.clock_drift_max_ppm`: the sensor stamp's
    /// declared drift allowance, which the outside latency holds.
    pub clock_drift_max_ppm: f64,
    /// Runs that failed, with why: nothing is filled in for them.
    pub failures: Vec<String>,
}

fn f1(v: f64) -> String {
    format!("{v:.1}")
}

fn opt<T>(v: Option<T>, f: impl Fn(T) -> String) -> String {
    v.map(f).unwrap_or_else(|| "n/a".into())
}

pub fn markdown(r: &Report) -> String {
    let m = &r.machine;
    let mut s = String::new();
    let _ = writeln!(s, "# horton-bench {}\n", r.run);
    let _ = writeln!(
        s,
        "Machine: {} cores ({}), Linux {}, {}; load average (1/5/15 min) {:.2} {:.2} {:.2} at the start, {:.2} {:.2} {:.2} at the end. Started {} UTC.\n",
        m.cores,
        m.cpu_model,
        m.kernel,
        if m.user_is_root { "root" } else { "not root" },
        m.load_start[0],
        m.load_start[1],
        m.load_start[2],
        m.load_end[0],
        m.load_end[1],
        m.load_end[2],
        r.started_utc
    );
    let _ = writeln!(
        s,
        "Release build, horton-sim with the base config's plant, sensors and link; {} s per stack run; latencies in microseconds. \
         Inside: the driver's DriverStats (sensor frame decoded to command frame written), the median of the 1-s windows' p50/p99/p99.9 \
         with the worst window's in brackets, and the largest. Outside: sensor.stamp_ns to the answering safe_cmd.stamp_ns, seen by the \
         benchmark's own subscriber. Latency and the clean missed count leave out 1 s after each supervisor SIGKILL; zero/control again \
         are from the ground truth (sim_truth.csv).\n",
        r.settings.seconds
    );
    let _ = writeln!(
        s,
        "| run | baud | sched | inside p50 | inside p99 | inside p99.9 | inside max | outside p50 | outside p99 | outside p99.9 | outside max | missed (clean / all) of cycles | CPU stack (no sim) % | kills | to zero ms (median, max) | to control ms (median, max) |"
    );
    let _ = writeln!(
        s,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for x in &r.stack {
        let (i50, i99, i999, imax) = match &x.inside {
            Some(i) => (
                format!("{} [{}]", f1(i.p50_us_median), f1(i.p50_us_worst)),
                format!("{} [{}]", f1(i.p99_us_median), f1(i.p99_us_worst)),
                format!("{} [{}]", f1(i.p999_us_median), f1(i.p999_us_worst)),
                f1(i.max_us),
            ),
            None => ("n/a".into(), "n/a".into(), "n/a".into(), "n/a".into()),
        };
        let o = x.outside;
        let sched: Vec<String> = x
            .sched_policy
            .iter()
            .map(|(k, p)| format!("{k}:{}", if *p == 1 { "FIFO" } else { "other" }))
            .collect();
        let _ = writeln!(
            s,
            "| {} Hz{} | {} | {} | {i50} | {i99} | {i999} | {imax} | {} | {} | {} | {} | {} / {} of {} | {} ({}) | {} | {} | {} |",
            x.rate_hz,
            if x.rt { " RT" } else { "" },
            x.baud,
            sched.join(" "),
            opt(o, |o| f1(o.p50_us)),
            opt(o, |o| f1(o.p99_us)),
            opt(o, |o| f1(o.p999_us)),
            opt(o, |o| f1(o.max_us)),
            x.missed_periods_clean,
            x.missed_periods,
            x.cycles,
            opt(x.cpu_total_percent, f1),
            opt(x.cpu_without_sim_percent, f1),
            x.kills.iter().filter(|k| k.driven_before).count(),
            opt(x.zero_ms.as_ref(), |z| format!(
                "{}, {}",
                f1(z.median),
                f1(z.max)
            )),
            opt(x.control_again_ms.as_ref(), |z| format!(
                "{}, {}",
                f1(z.median),
                f1(z.max)
            )),
        );
    }
    let mut names: Vec<&String> = r.stack.iter().flat_map(|x| x.cpu_percent.keys()).collect();
    names.sort();
    names.dedup();
    if !names.is_empty() {
        let _ = writeln!(
            s,
            "\nCPU, percent of one core (utime + stime from /proc/<pid>/stat over the run):\n"
        );
        let header: Vec<&str> = names.iter().map(|n| n.as_str()).collect();
        let _ = writeln!(s, "| run | {} | total |", header.join(" | "));
        let _ = writeln!(s, "|---|{}---|", "---|".repeat(names.len()));
        for x in &r.stack {
            let cells: Vec<String> = names
                .iter()
                .map(|n| opt(x.cpu_percent.get(*n).copied(), |v| format!("{v:.2}")))
                .collect();
            let _ = writeln!(
                s,
                "| {} | {} | {} |",
                x.label,
                cells.join(" | "),
                opt(x.cpu_total_percent, |v| format!("{v:.2}"))
            );
        }
        let _ = writeln!(
            s,
            "\nWake-ups per loop period (voluntary context switches of every thread, /proc/<pid>/task/*/status for the stack, getrusage \
             for the bare chains) and CPU per wake-up in us, per process over the same span. The stack's CPU comes from /proc in \
             clock ticks (10 ms at USER_HZ 100), so its CPU per wake-up is within one tick over the run's wake-ups (25 us for 4 s \
             of 100 wake-ups a second, under 2 us over 60 s):\n"
        );
        let _ = writeln!(s, "| run | {} |", header.join(" | "));
        let _ = writeln!(s, "|---|{}", "---|".repeat(names.len()));
        for x in &r.stack {
            let cells: Vec<String> = names
                .iter()
                .map(|n| wakeup_cell(&x.wakeups_per_period, &x.cpu_us_per_wakeup, n))
                .collect();
            let _ = writeln!(s, "| {} | {} |", x.label, cells.join(" | "));
        }
        for p in r.peers.iter().filter(|p| !p.wakeups_per_period.is_empty()) {
            let cells: Vec<String> = names
                .iter()
                .map(|n| {
                    // Only the chain's roles have a figure; the rest stay blank.
                    if crate::peers::Role::ALL
                        .iter()
                        .any(|r| r.name() == n.as_str())
                    {
                        wakeup_cell(&p.wakeups_per_period, &p.cpu_us_per_wakeup, n)
                    } else {
                        String::new()
                    }
                })
                .collect();
            let _ = writeln!(
                s,
                "| bare chain, {} (getrusage) | {} |",
                p.transport.name(),
                cells.join(" | ")
            );
        }
    }
    if !r.peers.is_empty() {
        let _ = writeln!(
            s,
            "\nThe same chain with nothing but the transport (driver -> controller -> supervisor -> driver, three processes, \
             96/64/152-byte samples, event-driven waits), one round trip every {} us for {} s after the chain first answers and 1 s of warm-up; \
             round trip in microseconds, ratios to iceoryx2 in this run, and each peer's CPU (% of one core, every thread, per second of its counted span):\n",
            r.settings.peer_period_us, r.settings.peer_seconds
        );
        let _ = writeln!(
            s,
            "| transport | p50 | p99 | p99.9 | max | lost | p50 / iceoryx2 | p99 / iceoryx2 | stamp to the supervisor's answer p50 / p99 / p99.9 | CPU % driver / controller / supervisor (sum) |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
        for p in &r.peers {
            let rt = p.round_trip;
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                p.transport.name(),
                opt(rt, |x| f1(x.p50_us)),
                opt(rt, |x| f1(x.p99_us)),
                opt(rt, |x| f1(x.p999_us)),
                opt(rt, |x| f1(x.max_us)),
                p.lost,
                opt(p.p50_ratio, |v| format!("{v:.2}")),
                opt(p.p99_ratio, |v| format!("{v:.2}")),
                opt(p.to_last_hop, |x| format!(
                    "{} / {} / {}",
                    f1(x.p50_us),
                    f1(x.p99_us),
                    f1(x.p999_us)
                )),
                peer_cpu(&p.cpu_percent),
            );
        }
    }
    goals_section(&mut s, r);
    if !r.failures.is_empty() {
        let _ = writeln!(s, "\nFailed:\n");
        for f in &r.failures {
            let _ = writeln!(s, "- {f}");
        }
    }
    s
}

/// The goals table, and the outside latency less the stamp's declared
/// drift allowance (a constant of the config, not a measurement).
fn goals_section(s: &mut String, r: &Report) {
    if r.goals.is_empty() {
        return;
    }
    let _ = writeln!(
        s,
        "\nIssue 10's goals at {} Hz, judged on this run. The floor is the bare iceoryx2 chain above, in this benchmark, for runs \
         without real-time scheduling (the chain has none): for latency its sample's stamp to the supervisor's answer stamp, the \
         controller's and the supervisor's wake-ups, which the outside latency passes too after the driver's own on the port; for CPU \
         its three processes' with no work. A goal below its floor is out of reach at the host's speed during this run for any stack \
         with those three processes in the loop (the speed of a shared host changes by the hour: judge over several runs). The stack's CPU is over the whole span, with the supervisor's restarts after the kills; its latency \
         leaves out 1 s after each kill:\n",
        crate::goals::GOAL_RATE_HZ
    );
    let _ = writeln!(
        s,
        "| run | goal | target | this run | met | floor (bare iceoryx2 chain) | out of reach in this run (target below the floor) |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    let yes_no = |b: bool| if b { "yes" } else { "no" }.to_string();
    for g in &r.goals {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} |",
            g.run,
            g.goal.describe(),
            f1(g.target),
            opt(g.measured, |v| format!("{v:.2}")),
            opt(g.met, yes_no),
            opt(g.floor, |v| format!("{v:.2}")),
            opt(g.out_of_reach, yes_no),
        );
    }
    let allowance_us = drift_allowance_us(r.clock_drift_max_ppm);
    let less: Vec<String> = r
        .stack
        .iter()
        .filter(|x| x.rate_hz == crate::goals::GOAL_RATE_HZ)
        .filter_map(|x| {
            x.outside.map(|o| {
                format!(
                    "{} {} / {} / {}",
                    x.label,
                    f1(o.p50_us - allowance_us),
                    f1(o.p99_us - allowance_us),
                    f1(o.p999_us - allowance_us)
                )
            })
        })
        .collect();
    let _ = writeln!(
        s,
        "\nThe outside latency holds the sensor stamp's declared drift allowance: driver.clock_drift_max_ppm {} over the clock map's \
         {}-s window dates every frame up to {} us early (crates/horton-driver-core/src/clock_map.rs, point 3; on the simulator, \
         whose clock does not drift, all of it but the gap to the window's least delayed frame). Outside less that constant \
         (a config value, not a measurement), p50 / p99 / p99.9 us: {}.",
        r.clock_drift_max_ppm,
        horton_driver_core::clock_map::WINDOW_NS as f64 / 1e9,
        f1(allowance_us),
        if less.is_empty() {
            "n/a".to_string()
        } else {
            less.join("; ")
        }
    );
}

/// "wake-ups per period / us per wake-up" of one process, or "n/a".
fn wakeup_cell(
    per_period: &std::collections::BTreeMap<String, f64>,
    us_per_wakeup: &std::collections::BTreeMap<String, f64>,
    name: &str,
) -> String {
    match per_period.get(name) {
        Some(n) => format!(
            "{n:.2} / {}",
            opt(us_per_wakeup.get(name).copied(), |v| format!("{v:.0}"))
        ),
        None => "n/a".into(),
    }
}

/// "d / c / s (sum)" of a chain's CPU per role, or "-" if not measured.
fn peer_cpu(cpu: &std::collections::BTreeMap<String, f64>) -> String {
    use crate::peers::Role;
    let values: Option<Vec<f64>> = Role::ALL
        .iter()
        .map(|r| cpu.get(r.name()).copied())
        .collect();
    match values {
        Some(v) => format!(
            "{:.2} / {:.2} / {:.2} ({:.2})",
            v[0],
            v[1],
            v[2],
            v.iter().sum::<f64>()
        ),
        None => "-".into(),
    }
}
