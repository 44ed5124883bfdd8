//! When the trajectory player publishes: at the instants `start + k period`
//! of the run's start (any integer k), one setpoint per instant, stamped
//! with that instant and holding the trajectory at it. What the player
//! publishes thus does not depend on how late it woke: in a lockstep run it
//! serves its instants at the simulator's next step, which may come a period
//! after one of them (docs/ARCHITECTURE.md section 11), and a restarted
//! player keeps the run's phase.

/// How far back a wake-up still publishes every instant it passed. A
/// lockstep step spans at most 50 ms (`STEP_MAX_NS` in
/// services/horton-sim/src/stepped.rs), so a step never loses one; after a
/// longer stall only the instants of its last 100 ms go out.
pub const CATCH_UP_NS: u64 = 100_000_000;

/// The instants of one player, and the next one it has not published.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PublishGrid {
    /// The earliest instant at or after 0 ns.
    phase_ns: u64,
    period_ns: u64,
    next_ns: u64,
}

impl PublishGrid {
    /// The grid of `start_ns` with `period_ns` between instants (at least
    /// 1 ns); the first call of [`due`](Self::due) at `now_ns` publishes
    /// the latest instant at or before it.
    pub fn new(start_ns: u64, period_ns: u64, now_ns: u64) -> Self {
        let period_ns = period_ns.max(1);
        let mut grid = Self {
            phase_ns: start_ns % period_ns,
            period_ns,
            next_ns: 0,
        };
        grid.next_ns = grid.latest_at_or_before(now_ns);
        grid
    }

    /// The next instant not yet published.
    pub fn next_ns(&self) -> u64 {
        self.next_ns
    }

    /// The instants to publish at `now_ns`, oldest first: every one since
    /// the last call that lies within [`CATCH_UP_NS`] of the latest, which
    /// always goes out. None before the next instant.
    pub fn due(&mut self, now_ns: u64) -> impl Iterator<Item = u64> + use<> {
        let period_ns = self.period_ns;
        let (first, count) = if now_ns < self.next_ns {
            (self.next_ns, 0)
        } else {
            let latest = self.latest_at_or_before(now_ns);
            let kept_back_ns = CATCH_UP_NS / period_ns * period_ns;
            let first = self.next_ns.max(latest.saturating_sub(kept_back_ns));
            self.next_ns = latest + period_ns;
            (first, (latest - first) / period_ns + 1)
        };
        (0..count).map(move |k| first + k * period_ns)
    }

    /// The latest instant at or before `t_ns` (the first instant on a
    /// clock younger than one period, which no running host has).
    fn latest_at_or_before(&self, t_ns: u64) -> u64 {
        let t_ns = t_ns.max(self.phase_ns);
        t_ns - (t_ns - self.phase_ns) % self.period_ns
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn due(grid: &mut PublishGrid, now_ns: u64) -> Vec<u64> {
        grid.due(now_ns).collect()
    }

    #[test]
    fn a_punctual_player_publishes_each_instant_once_at_its_time() {
        let mut grid = PublishGrid::new(1000 * MS, 20 * MS, 1000 * MS);
        assert_eq!(due(&mut grid, 1000 * MS), vec![1000 * MS]);
        assert_eq!(due(&mut grid, 1000 * MS), Vec::<u64>::new());
        assert_eq!(due(&mut grid, 1019 * MS), Vec::<u64>::new());
        assert_eq!(due(&mut grid, 1020 * MS), vec![1020 * MS]);
        assert_eq!(grid.next_ns(), 1040 * MS);
    }

    #[test]
    fn a_late_wake_up_publishes_the_instant_it_missed_stamped_with_that_instant() {
        let mut grid = PublishGrid::new(1000 * MS, 20 * MS, 1000 * MS);
        due(&mut grid, 1000 * MS);
        // A lockstep step to 1027 ms serves the instant at 1020 ms.
        assert_eq!(due(&mut grid, 1027 * MS), vec![1020 * MS]);
        assert_eq!(grid.next_ns(), 1040 * MS);
        // Two instants in one step both go out, in order.
        assert_eq!(due(&mut grid, 1065 * MS), vec![1040 * MS, 1060 * MS]);
    }

    #[test]
    fn after_a_long_stall_only_the_last_100_ms_of_instants_go_out() {
        let mut grid = PublishGrid::new(0, 20 * MS, 0);
        due(&mut grid, 0);
        let after_stall = due(&mut grid, 5003 * MS);
        let last_100_ms: Vec<u64> = (4900..=5000).step_by(20).map(|t| t * MS).collect();
        assert_eq!(after_stall, last_100_ms);
        // A period longer than the catch-up: only the latest.
        let mut slow = PublishGrid::new(0, 1000 * MS, 0);
        due(&mut slow, 0);
        assert_eq!(due(&mut slow, 3500 * MS), vec![3000 * MS]);
    }

    #[test]
    fn a_player_started_mid_run_keeps_the_run_s_phase() {
        let mut grid = PublishGrid::new(1000 * MS, 20 * MS, 1234 * MS);
        assert_eq!(due(&mut grid, 1234 * MS), vec![1220 * MS]);
        assert_eq!(due(&mut grid, 1240 * MS), vec![1240 * MS]);
    }

    #[test]
    fn before_the_start_the_instants_lie_whole_periods_back() {
        let mut grid = PublishGrid::new(1000 * MS, 20 * MS, 955 * MS);
        assert_eq!(due(&mut grid, 955 * MS), vec![940 * MS]);
        // A clock younger than one period: the first instant, when it comes.
        let mut young = PublishGrid::new(1000 * MS, 300 * MS, 50 * MS);
        assert_eq!(due(&mut young, 50 * MS), Vec::<u64>::new());
        assert_eq!(due(&mut young, 100 * MS), vec![100 * MS]);
        assert_eq!(due(&mut young, 400 * MS), vec![400 * MS]);
    }
}
