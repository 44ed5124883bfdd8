//! Corruption of the serial line, both directions: bits flipped with a
//! probability per byte, and runs of random bytes inserted with a probability
//! per frame. The decoder on the far side must count and survive both.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use horton_protocol::DELIMITER;

/// Longest run of garbage one insertion adds.
pub const GARBAGE_MAX_BYTES: usize = 8;

/// What was injected so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LineFaultCounts {
    pub bits_flipped: u64,
    pub garbage_runs: u64,
    pub garbage_bytes: u64,
}

/// One direction of the line. Deterministic for a seed and stream.
#[derive(Debug, Clone)]
pub struct LineFaults {
    bit_flip_rate: f64,
    garbage_rate: f64,
    rng: ChaCha8Rng,
    counts: LineFaultCounts,
}

impl LineFaults {
    /// Rates are probabilities (the config checks they are in [0, 1]);
    /// `stream` separates the directions' random sequences under one seed.
    pub fn new(bit_flip_rate: f64, garbage_rate: f64, seed: u64, stream: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        Self {
            bit_flip_rate,
            garbage_rate,
            rng,
            counts: LineFaultCounts::default(),
        }
    }

    pub fn is_active(&self) -> bool {
        self.bit_flip_rate > 0.0 || self.garbage_rate > 0.0
    }

    pub fn counts(&self) -> LineFaultCounts {
        self.counts
    }

    /// Puts one outgoing frame (delimiter included) on the line: maybe a run
    /// of garbage in front of it, then bit flips over everything.
    pub fn send_frame(&mut self, frame: &[u8], line: &mut Vec<u8>) {
        let from = line.len();
        if self.chance(self.garbage_rate) {
            self.push_garbage(line);
        }
        line.extend_from_slice(frame);
        self.flip_bits(&mut line[from..]);
    }

    /// Received bytes as the decoder gets them: bit flips, then maybe a run
    /// of garbage after each delimiter (in front of the next frame: one
    /// chance per frame, as on the sending side).
    pub fn receive(&mut self, bytes: &[u8], out: &mut Vec<u8>) {
        if !self.is_active() {
            out.extend_from_slice(bytes);
            return;
        }
        for &b in bytes {
            let b = self.flip_byte(b);
            out.push(b);
            if b == DELIMITER && self.chance(self.garbage_rate) {
                self.push_garbage(out);
            }
        }
    }

    fn chance(&mut self, p: f64) -> bool {
        // `random::<f64>()` is in [0, 1): p = 0 never fires, p = 1 always.
        p > 0.0 && self.rng.random::<f64>() < p
    }

    fn push_garbage(&mut self, out: &mut Vec<u8>) {
        let n = self.rng.random_range(1..=GARBAGE_MAX_BYTES);
        for _ in 0..n {
            out.push(self.rng.random());
        }
        self.counts.garbage_runs += 1;
        self.counts.garbage_bytes += n as u64;
    }

    fn flip_bits(&mut self, bytes: &mut [u8]) {
        if self.bit_flip_rate > 0.0 {
            for b in bytes {
                *b = self.flip_byte(*b);
            }
        }
    }

    fn flip_byte(&mut self, b: u8) -> u8 {
        if self.chance(self.bit_flip_rate) {
            self.counts.bits_flipped += 1;
            b ^ (1 << self.rng.random_range(0..8))
        } else {
            b
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inactive_line_is_transparent() {
        let mut l = LineFaults::new(0.0, 0.0, 7, 1);
        let frame = [5u8, 1, 2, 3, 4, 0];
        let mut line = Vec::new();
        l.send_frame(&frame, &mut line);
        let mut rx = Vec::new();
        l.receive(&frame, &mut rx);
        assert_eq!(line, frame);
        assert_eq!(rx, frame);
        assert_eq!(l.counts(), LineFaultCounts::default());
    }

    #[test]
    fn every_byte_flipped_at_rate_one_by_exactly_one_bit() {
        let mut l = LineFaults::new(1.0, 0.0, 7, 1);
        let frame: Vec<u8> = (0..=255).collect();
        let mut line = Vec::new();
        l.send_frame(&frame, &mut line);
        assert_eq!(line.len(), frame.len());
        for (a, b) in frame.iter().zip(&line) {
            assert_eq!((a ^ b).count_ones(), 1);
        }
        assert_eq!(l.counts().bits_flipped, 256);
    }

    #[test]
    fn flip_rate_is_per_byte_on_average() {
        let mut l = LineFaults::new(0.01, 0.0, 3, 2);
        let data = vec![0xAAu8; 100_000];
        let mut rx = Vec::new();
        l.receive(&data, &mut rx);
        let changed = data.iter().zip(&rx).filter(|(a, b)| a != b).count();
        // 1000 expected, sd ~31.
        assert!((850..1150).contains(&changed), "{changed}");
        assert_eq!(changed as u64, l.counts().bits_flipped);
    }

    #[test]
    fn garbage_goes_in_front_of_frames_and_keeps_them_intact() {
        let mut l = LineFaults::new(0.0, 1.0, 11, 1);
        let frame = [3u8, 9, 9, 0];
        let mut line = Vec::new();
        l.send_frame(&frame, &mut line);
        let extra = line.len() - frame.len();
        assert!((1..=GARBAGE_MAX_BYTES).contains(&extra));
        assert_eq!(&line[extra..], frame);
        assert_eq!(l.counts().garbage_runs, 1);
        assert_eq!(l.counts().garbage_bytes, extra as u64);

        // Receiving: one run after each delimiter, none elsewhere.
        let mut l = LineFaults::new(0.0, 1.0, 11, 2);
        let mut rx = Vec::new();
        l.receive(&[1, 2, 0, 3, 0], &mut rx);
        assert_eq!(l.counts().garbage_runs, 2);
        assert_eq!(&rx[..3], [1, 2, 0]);
        assert_eq!(rx.len(), 5 + l.counts().garbage_bytes as usize);
    }

    #[test]
    fn same_seed_same_faults_other_stream_other_faults() {
        let run = |stream| {
            let mut l = LineFaults::new(0.05, 0.2, 42, stream);
            let mut line = Vec::new();
            for _ in 0..100 {
                l.send_frame(&[7u8; 47], &mut line);
            }
            line
        };
        assert_eq!(run(1), run(1));
        assert_ne!(run(1), run(2));
    }
}
