//! Issue 10's goals judged on this run, each beside the floor the same run
//! measured for it: the bare iceoryx2 chain (three processes, the same
//! samples and event-driven waits, no work, normal scheduling, at the goal
//! rate). A goal below its floor cannot be met at the host's speed of that
//! run by any stack that keeps those three processes in the loop, which the
//! design's isolation requires (docs/ARCHITECTURE.md); a shared host's
//! speed changes by the hour, so one run's verdict is not the host's.

use crate::peers::{PeerResult, Role, Transport};
use crate::stack::StackResult;
use serde::Serialize;

/// The rate the goals are set at.
pub const GOAL_RATE_HZ: u32 = 100;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Goal {
    /// sensor.stamp_ns to the answering safe_cmd.stamp_ns, p99.
    OutsideP99,
    /// The same, p99.9.
    OutsideP999,
    /// Every process of the stack but the simulator, % of one core.
    CpuWithoutSim,
    /// The simulator alone, % of one core.
    CpuSim,
}

impl Goal {
    pub const ALL: [Goal; 4] = [
        Goal::OutsideP99,
        Goal::OutsideP999,
        Goal::CpuWithoutSim,
        Goal::CpuSim,
    ];

    /// The goal's bound (us for latencies, % of one core for CPU).
    pub fn target(self) -> f64 {
        match self {
            Goal::OutsideP99 => 300.0,
            Goal::OutsideP999 => 1000.0,
            Goal::CpuWithoutSim => 3.0,
            Goal::CpuSim => 1.0,
        }
    }

    pub fn describe(self) -> &'static str {
        match self {
            Goal::OutsideP99 => "outside p99, us",
            Goal::OutsideP999 => "outside p99.9, us",
            Goal::CpuWithoutSim => "CPU, stack without the simulator, % of one core",
            Goal::CpuSim => "CPU, simulator, % of one core",
        }
    }

    /// What this run measured for the goal.
    fn measured(self, run: &StackResult) -> Option<f64> {
        match self {
            Goal::OutsideP99 => run.outside.map(|o| o.p99_us),
            Goal::OutsideP999 => run.outside.map(|o| o.p999_us),
            // Set only when every process of the stack was measured.
            Goal::CpuWithoutSim => run.cpu_without_sim_percent,
            Goal::CpuSim => run.cpu_percent.get("sim").copied(),
        }
    }

    /// The bare iceoryx2 chain's figure for the same quantity. Latency: a
    /// sample's stamp to the supervisor's answer stamp, the controller's
    /// and the supervisor's wake-ups, which the outside latency passes too
    /// (after the driver's wake-up on the port, which the chain has not).
    /// CPU: its three processes' (all three measured), what the stack's
    /// loop costs before any work. The simulator has no counterpart.
    fn floor(self, chain: &PeerResult) -> Option<f64> {
        match self {
            Goal::OutsideP99 => chain.to_last_hop.map(|r| r.p99_us),
            Goal::OutsideP999 => chain.to_last_hop.map(|r| r.p999_us),
            Goal::CpuWithoutSim => Role::ALL
                .iter()
                .map(|role| chain.cpu_percent.get(role.name()))
                .sum::<Option<f64>>(),
            Goal::CpuSim => None,
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct GoalCheck {
    /// The stack run judged (its label, e.g. "100hz" or "100hz-rt").
    pub run: String,
    pub goal: Goal,
    pub target: f64,
    pub measured: Option<f64>,
    /// `measured <= target`; `None` when nothing was measured.
    pub met: Option<bool>,
    /// The bare iceoryx2 chain's figure in this benchmark, if it ran at
    /// the goal rate; none for a run with real-time scheduling (the chain
    /// runs without it, so it is no floor for such a run).
    pub floor: Option<f64>,
    /// `floor > target`: the goal is out of reach at the host's speed
    /// during this run.
    pub out_of_reach: Option<bool>,
}

/// Every goal for every run at [`GOAL_RATE_HZ`], in run order; the chain
/// ran one round trip every `chain_period_us`.
pub fn judge(stack: &[StackResult], peers: &[PeerResult], chain_period_us: u64) -> Vec<GoalCheck> {
    let chain = peers
        .iter()
        .find(|p| p.transport == Transport::Iceoryx2)
        .filter(|_| chain_period_us * u64::from(GOAL_RATE_HZ) == 1_000_000);
    let mut checks = Vec::new();
    for run in stack.iter().filter(|r| r.rate_hz == GOAL_RATE_HZ) {
        for goal in Goal::ALL {
            let target = goal.target();
            let measured = goal.measured(run);
            let floor = chain.filter(|_| !run.rt).and_then(|c| goal.floor(c));
            checks.push(GoalCheck {
                run: run.label.clone(),
                goal,
                target,
                measured,
                met: measured.map(|m| m <= target),
                floor,
                out_of_reach: floor.map(|f| f > target),
            });
        }
    }
    checks
}

/// The sensor stamp's declared drift allowance, us: the clock map dates a
/// frame early by up to `clock_drift_max_ppm` over its window
/// (crates/horton-driver-core/src/clock_map.rs, point 3), so the outside
/// latency holds that much on a robot clock without drift.
pub fn drift_allowance_us(clock_drift_max_ppm: f64) -> f64 {
    clock_drift_max_ppm * 1e-6 * horton_driver_core::clock_map::WINDOW_NS as f64 / 1000.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stack::{SERVICES, cpu_totals};
    use crate::stats::Percentiles;
    use std::collections::BTreeMap;

    fn pct(p99_us: f64, p999_us: f64) -> Percentiles {
        Percentiles {
            count: 1000,
            p50_us: p99_us / 2.0,
            p99_us,
            p999_us,
            max_us: p999_us,
        }
    }

    /// Every process at 0.5 % but those given.
    fn all_services(given: &[(&str, f64)]) -> Vec<(String, f64)> {
        SERVICES
            .iter()
            .chain(&["launcher"])
            .map(|name| {
                let v = given.iter().find(|(n, _)| n == name).map_or(0.5, |g| g.1);
                (name.to_string(), v)
            })
            .collect()
    }

    fn stack_run(
        rate_hz: u32,
        outside: Option<Percentiles>,
        cpu: Vec<(String, f64)>,
    ) -> StackResult {
        let cpu_percent: BTreeMap<String, f64> = cpu.into_iter().collect();
        let (total, without_sim) = cpu_totals(&cpu_percent);
        StackResult {
            label: format!("{rate_hz}hz"),
            rate_hz,
            period_ms: 1000 / rate_hz,
            baud: 115_200,
            sensor_frame_wire_ms: 4.17,
            rt: false,
            sched_policy: BTreeMap::new(),
            measured_s: 20.0,
            inside: None,
            outside,
            cycles: 2000,
            missed_periods: 0,
            cycles_clean: 2000,
            missed_periods_clean: 0,
            unanswered_clean: 0,
            cpu_total_percent: total,
            cpu_without_sim_percent: without_sim,
            cpu_percent,
            wakeups_per_period: BTreeMap::new(),
            cpu_us_per_wakeup: BTreeMap::new(),
            kills: Vec::new(),
            zero_ms: None,
            control_again_ms: None,
            log_dir: String::new(),
        }
    }

    fn chain(to_last_hop: Option<Percentiles>, cpu: &[(&str, f64)]) -> PeerResult {
        PeerResult {
            transport: Transport::Iceoryx2,
            round_trip: to_last_hop.map(|p| pct(p.p99_us * 1.5, p.p999_us * 1.5)),
            to_last_hop,
            lost: 0,
            cpu_percent: cpu.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
            wakeups_per_period: BTreeMap::new(),
            cpu_us_per_wakeup: BTreeMap::new(),
            connect_ms: Some(1.0),
            p50_ratio: Some(1.0),
            p99_ratio: Some(1.0),
            error: None,
        }
    }

    const CHAIN_CPU: [(&str, f64); 3] = [("driver", 1.4), ("controller", 1.0), ("supervisor", 0.7)];

    fn check(checks: &[GoalCheck], goal: Goal) -> &GoalCheck {
        checks.iter().find(|c| c.goal == goal).unwrap()
    }

    #[test]
    fn each_goal_is_judged_on_its_own_figure_against_its_bound() {
        // Without the simulator: 1.5 + 0.5 + 4 x 0.5 (controller, logger,
        // trajectory, launcher) = 4.0 %.
        let run = stack_run(
            100,
            Some(pct(250.0, 1200.0)),
            all_services(&[("driver", 1.5), ("supervisor", 0.5), ("sim", 0.8)]),
        );
        let checks = judge(&[run], &[], 10_000);
        assert_eq!(checks.len(), 4);
        let p99 = check(&checks, Goal::OutsideP99);
        assert_eq!((p99.measured, p99.met), (Some(250.0), Some(true)));
        let p999 = check(&checks, Goal::OutsideP999);
        assert_eq!((p999.measured, p999.met), (Some(1200.0), Some(false)));
        let cpu = check(&checks, Goal::CpuWithoutSim);
        assert_eq!(cpu.met, Some(false));
        assert!(
            (cpu.measured.unwrap() - 4.0).abs() < 1e-9,
            "{:?}",
            cpu.measured
        );
        let sim = check(&checks, Goal::CpuSim);
        assert_eq!((sim.measured, sim.met), (Some(0.8), Some(true)));
        // No chain ran: no floor is claimed.
        assert!(
            checks
                .iter()
                .all(|c| c.floor.is_none() && c.out_of_reach.is_none())
        );
    }

    #[test]
    fn a_goal_is_out_of_reach_only_when_the_bare_chain_exceeds_it() {
        let run = stack_run(100, Some(pct(2900.0, 5000.0)), all_services(&[]));
        let bare = chain(Some(pct(443.0, 554.0)), &CHAIN_CPU);
        let checks = judge(&[run], &[bare], 10_000);
        let p99 = check(&checks, Goal::OutsideP99);
        // The floor is the stamp-to-last-hop figure, not the round trip.
        assert_eq!((p99.floor, p99.out_of_reach), (Some(443.0), Some(true)));
        let p999 = check(&checks, Goal::OutsideP999);
        assert_eq!((p999.floor, p999.out_of_reach), (Some(554.0), Some(false)));
        let cpu = check(&checks, Goal::CpuWithoutSim);
        let floor = cpu.floor.unwrap();
        assert!((floor - 3.1).abs() < 1e-9, "floor {floor}");
        assert_eq!(cpu.out_of_reach, Some(true));
        assert_eq!(check(&checks, Goal::CpuSim).floor, None);
    }

    #[test]
    fn no_floor_from_a_chain_unlike_the_run_or_measured_in_part() {
        let bare = || chain(Some(pct(443.0, 554.0)), &CHAIN_CPU);
        // A real-time run: the chain ran without real-time scheduling.
        let mut rt = stack_run(100, Some(pct(2900.0, 5000.0)), all_services(&[]));
        rt.rt = true;
        let checks = judge(&[rt], &[bare()], 10_000);
        assert!(checks.iter().all(|c| c.floor.is_none()), "{checks:?}");
        // A chain at another period than the goal rate's.
        let run = || stack_run(100, Some(pct(2900.0, 5000.0)), all_services(&[]));
        let checks = judge(&[run()], &[bare()], 1_000);
        assert!(checks.iter().all(|c| c.floor.is_none()), "{checks:?}");
        // A chain whose supervisor left no CPU figure: no two-process floor.
        let partial = chain(Some(pct(443.0, 554.0)), &CHAIN_CPU[..2]);
        let checks = judge(&[run()], &[partial], 10_000);
        assert_eq!(check(&checks, Goal::CpuWithoutSim).floor, None);
        assert_eq!(check(&checks, Goal::OutsideP99).floor, Some(443.0));
    }

    #[test]
    fn only_runs_at_the_goal_rate_are_judged_and_missing_figures_stay_missing() {
        let fast = stack_run(1000, Some(pct(100.0, 200.0)), all_services(&[]));
        let mut cpu = all_services(&[("sim", 0.8)]);
        cpu.retain(|(name, _)| name != "logger");
        let slow = stack_run(100, None, cpu);
        let unmeasured_chain = chain(None, &[]);
        let checks = judge(&[fast, slow], &[unmeasured_chain], 10_000);
        assert_eq!(checks.len(), 4);
        assert!(checks.iter().all(|c| c.run == "100hz"));
        let p99 = check(&checks, Goal::OutsideP99);
        assert_eq!((p99.measured, p99.met, p99.floor), (None, None, None));
        // The logger never measured: no stack total; the simulator's own stands.
        let cpu = check(&checks, Goal::CpuWithoutSim);
        assert_eq!((cpu.measured, cpu.met, cpu.floor), (None, None, None));
        assert_eq!(check(&checks, Goal::CpuSim).measured, Some(0.8));
    }

    #[test]
    fn the_drift_allowance_is_the_declared_rate_over_the_window() {
        // 5000 ppm over 0.5 s: 2.5 ms.
        assert!((drift_allowance_us(5000.0) - 2500.0).abs() < 1e-9);
        assert_eq!(drift_allowance_us(0.0), 0.0);
    }
}
