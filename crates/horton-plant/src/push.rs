//! Scripted external pushes: a hand pressing on a limb for a while.

/// While `start_s <= t < end_s`, limb `limb`'s target bend is offset by
/// `size_deg` (negative presses toward -angle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Push {
    pub start_s: f64,
    pub end_s: f64,
    /// Limb index (0 L1, 1 L2, 2 L3, 3 S1, 4 S2).
    pub limb: usize,
    pub size_deg: f64,
}

impl Push {
    /// Active on the half-open interval `[start_s, end_s)`.
    pub fn active(&self, t_s: f64) -> bool {
        self.start_s <= t_s && t_s < self.end_s
    }
}

/// The sum of the pushes active on `limb` at `t_s`.
pub fn push_offset_deg(pushes: &[Push], limb: usize, t_s: f64) -> f64 {
    pushes
        .iter()
        .filter(|p| p.limb == limb && p.active(t_s))
        .map(|p| p.size_deg)
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn active_on_half_open_interval_and_pushes_add() {
        let p = [
            Push {
                start_s: 40.0,
                end_s: 77.0,
                limb: 2,
                size_deg: -20.0,
            },
            Push {
                start_s: 50.0,
                end_s: 60.0,
                limb: 2,
                size_deg: -5.0,
            },
            Push {
                start_s: 0.0,
                end_s: 100.0,
                limb: 1,
                size_deg: 3.0,
            },
        ];
        assert_eq!(push_offset_deg(&p, 2, 39.999), 0.0);
        assert_eq!(push_offset_deg(&p, 2, 40.0), -20.0);
        assert_eq!(push_offset_deg(&p, 2, 55.0), -25.0);
        assert_eq!(push_offset_deg(&p, 2, 76.999), -20.0);
        assert_eq!(push_offset_deg(&p, 2, 77.0), 0.0);
        assert_eq!(push_offset_deg(&p, 1, 55.0), 3.0);
        assert_eq!(push_offset_deg(&p, 0, 55.0), 0.0);
    }
}
