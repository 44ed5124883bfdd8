//! Command frames held back by a random transport delay before the robot
//! applies them, in the order they came (a late frame never overtakes).

use std::collections::VecDeque;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use horton_protocol::CommandFrame;

#[derive(Debug, Clone)]
pub struct CommandDelay {
    max_ns: u64,
    rng: ChaCha8Rng,
    queue: VecDeque<(u64, CommandFrame)>,
    last_due_ns: u64,
    delayed: u64,
}

impl CommandDelay {
    /// Each command waits a uniform random time in `[0, max_ns]`; 0 applies
    /// every command when it arrives.
    pub fn new(max_ns: u64, seed: u64, stream: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        Self {
            max_ns,
            rng,
            queue: VecDeque::new(),
            last_due_ns: 0,
            delayed: 0,
        }
    }

    /// Queues a command received at `received_ns`; returns when it is due:
    /// `received + delay`, but never before the one queued before it.
    pub fn push(&mut self, received_ns: u64, cmd: CommandFrame) -> u64 {
        let delay_ns = if self.max_ns > 0 {
            self.rng.random_range(0..=self.max_ns)
        } else {
            0
        };
        let due = (received_ns + delay_ns).max(self.last_due_ns);
        if due > received_ns {
            self.delayed += 1;
        }
        self.last_due_ns = due;
        self.queue.push_back((due, cmd));
        due
    }

    pub fn next_due_ns(&self) -> Option<u64> {
        self.queue.front().map(|&(due, _)| due)
    }

    /// The oldest command due at or before `now_ns`, with its due time.
    pub fn pop_due(&mut self, now_ns: u64) -> Option<(u64, CommandFrame)> {
        match self.queue.front() {
            Some(&(due, _)) if due <= now_ns => self.queue.pop_front(),
            _ => None,
        }
    }

    /// Commands applied later than they arrived, so far.
    pub fn delayed(&self) -> u64 {
        self.delayed
    }

    pub fn pending(&self) -> usize {
        self.queue.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_delay_is_due_at_once() {
        let mut d = CommandDelay::new(0, 1, 3);
        assert_eq!(d.push(100, CommandFrame::zero(1)), 100);
        assert_eq!(d.pop_due(99), None);
        assert_eq!(d.pop_due(100), Some((100, CommandFrame::zero(1))));
        assert_eq!(d.delayed(), 0);
        assert_eq!(d.next_due_ns(), None);
    }

    #[test]
    fn delays_are_bounded_and_order_is_kept() {
        let max = 20_000_000;
        let mut d = CommandDelay::new(max, 9, 3);
        let mut prev_due = 0;
        let mut spread = (u64::MAX, 0);
        for k in 0..1000u32 {
            let at = k as u64 * 10_000_000;
            let due = d.push(at, CommandFrame::zero(k));
            assert!(due >= at && due >= prev_due);
            assert!(due <= (at + max).max(prev_due), "delay above the maximum");
            spread = (spread.0.min(due - at), spread.1.max(due - at));
            prev_due = due;
        }
        assert!(spread.0 < 1_000_000 && spread.1 > 19_000_000, "{spread:?}");
        let mut seqs = Vec::new();
        while let Some((_, c)) = d.pop_due(u64::MAX) {
            seqs.push(c.seq);
        }
        assert_eq!(seqs, (0..1000).collect::<Vec<_>>());
    }
}
