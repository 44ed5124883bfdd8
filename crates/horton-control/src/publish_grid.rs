//! When the trajectory player publishes: at the instants `start + k period`
//! of the run's start (any integer k), one setpoint per instant, stamped
//! with that instant and holding the trajectory at it. What the player
//! publishes thus does not depend on how late it woke: in a lockstep run it
//! serves its instants at the simulator's next step, up to a period after
//! one (docs/ARCHITECTURE.md section 11); in real time a player stopped for
//! a while (a stall, SIGSTOP) sends the instants of the last
//! [`CATCH_UP_NS`] back to back when it runs again, so the recording keeps
//! each and the controller reads the newest; and a restarted player keeps
//! the run's phase.

/// How far back a wake-up still publishes every instant it passed; older
/// ones are skipped (a stall shows as a gap in the recording). At least the
/// longest lockstep step (`horton_lockstep::STEP_MAX_NS`, asserted in
/// services/horton-trajectory/src/main.rs), so that a step loses none.
pub const CATCH_UP_NS: u64 = 100_000_000;

/// The instants of one player, and the next one it has not published.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PublishGrid {
    start_ns: u64,
    period_ns: u64,
    next_ns: u64,
}

impl PublishGrid {
    /// The grid of `start_ns` with `period_ns` between instants (at least
    /// 1 ns). The first call of [`due`](Self::due) at `now_ns` or later
    /// publishes the latest instant at or before it (on a clock younger
    /// than one period, the first instant, once it comes).
    pub fn new(start_ns: u64, period_ns: u64, now_ns: u64) -> Self {
        let mut grid = Self {
            start_ns,
            period_ns: period_ns.max(1),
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
    /// always goes out, and none before the start once the start has come
    /// (a clock that jumped to the start, as a lockstep run's does, passed
    /// none of them). None before the next instant.
    pub fn due(&mut self, now_ns: u64) -> impl Iterator<Item = u64> + use<> {
        let period_ns = self.period_ns;
        let (first, count) = if now_ns < self.next_ns {
            (self.next_ns, 0)
        } else {
            let latest = self.latest_at_or_before(now_ns);
            let kept_back_ns = CATCH_UP_NS / period_ns * period_ns;
            let mut first = self.next_ns.max(latest.saturating_sub(kept_back_ns));
            if latest >= self.start_ns {
                first = first.max(self.start_ns);
            }
            self.next_ns = latest.saturating_add(period_ns);
            (first, (latest - first) / period_ns + 1)
        };
        (0..count).map(move |k| first + k * period_ns)
    }

    /// The latest instant at or before `t_ns` (the first instant on a
    /// clock younger than one period, which no running host has).
    fn latest_at_or_before(&self, t_ns: u64) -> u64 {
        // The earliest instant at or after 0 ns.
        let phase_ns = self.start_ns % self.period_ns;
        let t_ns = t_ns.max(phase_ns);
        t_ns - (t_ns - phase_ns) % self.period_ns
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
        let mut grid = PublishGrid::new(1005 * MS, 20 * MS, 1005 * MS);
        assert_eq!(due(&mut grid, 1005 * MS), vec![1005 * MS]);
        assert_eq!(due(&mut grid, 1005 * MS), Vec::<u64>::new());
        assert_eq!(due(&mut grid, 1024 * MS), Vec::<u64>::new());
        assert_eq!(due(&mut grid, 1025 * MS), vec![1025 * MS]);
        assert_eq!(grid.next_ns(), 1045 * MS);
    }

    #[test]
    fn a_late_wake_up_publishes_the_instant_it_missed_stamped_with_that_instant() {
        let mut grid = PublishGrid::new(1005 * MS, 20 * MS, 1005 * MS);
        due(&mut grid, 1005 * MS);
        // A lockstep step to 1032 ms serves the instant at 1025 ms.
        assert_eq!(due(&mut grid, 1032 * MS), vec![1025 * MS]);
        assert_eq!(grid.next_ns(), 1045 * MS);
        // Two instants in one step both go out, in order.
        assert_eq!(due(&mut grid, 1070 * MS), vec![1045 * MS, 1065 * MS]);
    }

    #[test]
    fn after_a_long_stall_only_the_last_100_ms_of_instants_go_out() {
        let mut grid = PublishGrid::new(7 * MS, 20 * MS, 7 * MS);
        due(&mut grid, 7 * MS);
        let after_stall = due(&mut grid, 5010 * MS);
        let last_100_ms: Vec<u64> = (4907..=5007).step_by(20).map(|t| t * MS).collect();
        assert_eq!(after_stall, last_100_ms);
        // A period longer than the catch-up: only the latest.
        let mut slow = PublishGrid::new(0, 1000 * MS, 0);
        due(&mut slow, 0);
        assert_eq!(due(&mut slow, 3500 * MS), vec![3000 * MS]);
    }

    #[test]
    fn a_player_started_mid_run_keeps_the_run_s_phase() {
        let mut grid = PublishGrid::new(1005 * MS, 20 * MS, 1234 * MS);
        assert_eq!(due(&mut grid, 1234 * MS), vec![1225 * MS]);
        assert_eq!(due(&mut grid, 1240 * MS), Vec::<u64>::new());
        assert_eq!(due(&mut grid, 1245 * MS), vec![1245 * MS]);
    }

    #[test]
    fn a_clock_that_jumps_to_the_start_publishes_no_instant_before_it() {
        // A lockstep pre-run runs far below the start, then jumps to it.
        let mut grid = PublishGrid::new(10_000_000 * MS, 20 * MS, 9_000_000 * MS);
        assert_eq!(due(&mut grid, 9_000_000 * MS), vec![9_000_000 * MS]);
        assert_eq!(due(&mut grid, 9_000_031 * MS), vec![9_000_020 * MS]);
        assert_eq!(due(&mut grid, 10_000_000 * MS), vec![10_000_000 * MS]);
        assert_eq!(
            due(&mut grid, 10_000_045 * MS),
            vec![10_000_020 * MS, 10_000_040 * MS]
        );
    }

    #[test]
    fn before_the_start_the_instants_lie_whole_periods_back() {
        let mut grid = PublishGrid::new(1005 * MS, 20 * MS, 955 * MS);
        assert_eq!(due(&mut grid, 955 * MS), vec![945 * MS]);
        // A clock younger than one period: the first instant, when it comes.
        let mut young = PublishGrid::new(1000 * MS, 300 * MS, 50 * MS);
        assert_eq!(due(&mut young, 50 * MS), Vec::<u64>::new());
        assert_eq!(due(&mut young, 100 * MS), vec![100 * MS]);
        assert_eq!(due(&mut young, 400 * MS), vec![400 * MS]);
    }
}
