//! The robot's command hold: every output goes to zero when no valid command
//! came for `hold_ms`, as the firmware does.

/// Checked at each plant step boundary. A boundary zeroes the outputs when
/// the hold would lapse before the next boundary, so the outputs are zero at
/// every instant at or after `last command + hold` (and at most one step
/// earlier): the hold never lasts longer than the robot promised in its hello.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HoldTimer {
    hold_ns: u64,
    last_command_ns: Option<u64>,
}

impl HoldTimer {
    pub fn new(hold_ns: u64) -> Self {
        Self {
            hold_ns,
            last_command_ns: None,
        }
    }

    /// A valid command was applied at `at_ns`.
    pub fn refresh(&mut self, at_ns: u64) {
        self.last_command_ns = Some(at_ns);
    }

    /// Whether the boundary at `boundary_ns`, followed by a step of `step_ns`,
    /// must zero the outputs. Before any command: always.
    pub fn must_zero(&self, boundary_ns: u64, step_ns: u64) -> bool {
        match self.last_command_ns {
            None => true,
            Some(last) => boundary_ns + step_ns > last + self.hold_ns,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn zero_before_any_command() {
        assert!(HoldTimer::new(20 * MS).must_zero(0, MS));
    }

    #[test]
    fn zeroes_at_the_last_boundary_before_the_hold_lapses() {
        let mut h = HoldTimer::new(20 * MS);
        let last = 100 * MS + 300_000; // a command 0.3 ms into a step
        h.refresh(last);
        let first_zero = (100..140)
            .map(|k| k * MS)
            .find(|&t| h.must_zero(t, MS))
            .unwrap();
        // 120.3 ms is the lapse; 120 ms is the last boundary at or before it.
        assert_eq!(first_zero, 120 * MS);
        assert!(first_zero <= last + 20 * MS && first_zero + MS > last + 20 * MS);
        // A command on a boundary holds exactly hold_ms.
        h.refresh(200 * MS);
        assert!(!h.must_zero(219 * MS, MS));
        assert!(h.must_zero(220 * MS, MS));
    }
}
