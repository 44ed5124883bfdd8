//! Whether a driver is talking to the robot, judged from the line: the
//! simulator keeps its own end of the pseudo-terminal open (so its poll never
//! sees a hang-up), and a live driver sends a frame at least every keep-alive
//! period. Reports only changes, so that the log gets one line per change.

/// A driver is taken as gone after this long without a valid frame.
pub const LINK_TIMEOUT_NS: u64 = 500_000_000;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkChange {
    Connected,
    Lost,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkMonitor {
    frames_seen: u64,
    last_frame_ns: u64,
    up: bool,
}

impl LinkMonitor {
    /// `frames_ok` is the decoder's count of valid frames so far, at `now_ns`.
    pub fn update(&mut self, now_ns: u64, frames_ok: u64) -> Option<LinkChange> {
        if frames_ok > self.frames_seen {
            self.frames_seen = frames_ok;
            self.last_frame_ns = now_ns;
            if !self.up {
                self.up = true;
                return Some(LinkChange::Connected);
            }
        } else if self.up && now_ns.saturating_sub(self.last_frame_ns) > LINK_TIMEOUT_NS {
            self.up = false;
            return Some(LinkChange::Lost);
        }
        None
    }

    pub fn is_up(&self) -> bool {
        self.up
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_change_per_state_change() {
        let mut m = LinkMonitor::default();
        assert_eq!(m.update(0, 0), None);
        assert_eq!(
            m.update(10, 0),
            None,
            "silence before any frame is not a loss"
        );
        assert_eq!(m.update(20, 1), Some(LinkChange::Connected));
        assert_eq!(m.update(30, 5), None);
        assert_eq!(m.update(30 + LINK_TIMEOUT_NS, 5), None);
        assert_eq!(m.update(31 + LINK_TIMEOUT_NS, 5), Some(LinkChange::Lost));
        assert_eq!(m.update(10 * LINK_TIMEOUT_NS, 5), None, "said once");
        assert!(!m.is_up());
        assert_eq!(
            m.update(11 * LINK_TIMEOUT_NS, 6),
            Some(LinkChange::Connected)
        );
        assert!(m.is_up());
    }
}
