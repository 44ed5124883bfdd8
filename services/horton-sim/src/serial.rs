//! Time on the serial link, one direction: a UART that sends 10 bits per
//! byte at the configured baud, bytes queued behind each other, then a USB
//! adapter that may hold each chunk back by a random delay (seeded) without
//! reordering. Pure: times are passed in (the lead's interface 3 of this
//! round: a frame's last byte reaches the far end one wire time after the
//! first could start, plus the latency).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use horton_protocol::UART_BITS_PER_BYTE;

/// How the link takes time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LinkTiming {
    /// The UART's baud; `None`: bytes take no time on the wire.
    pub baud: Option<u32>,
    /// Each chunk is delivered after a uniform random delay in
    /// `[0, latency_max_ns]` beyond its wire time; 0 for none.
    pub latency_max_ns: u64,
}

impl LinkTiming {
    /// The time `bytes` bytes take on the wire, rounded up to whole ns (so
    /// that a frame never arrives sooner than the baud allows).
    pub fn wire_ns(&self, bytes: usize) -> u64 {
        match self.baud {
            Some(baud) if baud > 0 => {
                let bits = bytes as u128 * u128::from(UART_BITS_PER_BYTE) * 1_000_000_000;
                bits.div_ceil(u128::from(baud)) as u64
            }
            _ => 0,
        }
    }
}

/// One direction of the link.
#[derive(Debug, Clone)]
pub struct SerialLine {
    timing: LinkTiming,
    rng: ChaCha8Rng,
    /// The UART is sending until then.
    busy_until_ns: u64,
    last_delivery_ns: u64,
    delayed: u64,
}

impl SerialLine {
    pub fn new(timing: LinkTiming, seed: u64, stream: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        Self {
            timing,
            rng,
            busy_until_ns: 0,
            last_delivery_ns: 0,
            delayed: 0,
        }
    }

    pub fn timing(&self) -> LinkTiming {
        self.timing
    }

    /// `bytes` bytes become ready to send at `ready_ns`: they start when the
    /// UART is free, and the returned instant is when the last of them is
    /// delivered at the far end (never before a chunk queued earlier).
    pub fn deliver_at(&mut self, ready_ns: u64, bytes: usize) -> u64 {
        let start = ready_ns.max(self.busy_until_ns);
        let wire_end = start + self.timing.wire_ns(bytes);
        self.busy_until_ns = wire_end;
        let latency = if self.timing.latency_max_ns > 0 {
            self.rng.random_range(0..=self.timing.latency_max_ns)
        } else {
            0
        };
        self.delayed += u64::from(latency > 0);
        let due = (wire_end + latency).max(self.last_delivery_ns);
        self.last_delivery_ns = due;
        due
    }

    /// Until when the UART is sending what it was given.
    pub fn busy_until_ns(&self) -> u64 {
        self.busy_until_ns
    }

    /// Chunks that drew a non-zero latency so far.
    pub fn delayed(&self) -> u64 {
        self.delayed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn line(baud: Option<u32>, latency_max_ns: u64) -> SerialLine {
        SerialLine::new(
            LinkTiming {
                baud,
                latency_max_ns,
            },
            7,
            4,
        )
    }

    #[test]
    fn a_frame_takes_ten_bits_per_byte_at_the_baud() {
        let t = LinkTiming {
            baud: Some(115_200),
            latency_max_ns: 0,
        };
        // The interface's numbers: a 48-byte sensor frame 4.17 ms, a 32-byte
        // command 2.78 ms, at 115200 baud.
        assert_eq!(t.wire_ns(48), 4_166_667);
        assert_eq!(t.wire_ns(32), 2_777_778);
        assert_eq!(t.wire_ns(1), 86_806);
        assert_eq!(LinkTiming::default().wire_ns(48), 0);
        let mut l = line(Some(115_200), 0);
        assert_eq!(l.deliver_at(10 * MS, 48), 10 * MS + 4_166_667);
    }

    #[test]
    fn bytes_queue_behind_each_other_and_never_arrive_sooner_than_the_baud() {
        let mut l = line(Some(9600), 0);
        let byte_ns = 1_041_667; // 10 bits at 9600 baud, rounded up
        // Three chunks handed over at once: each ends a whole wire time after
        // the previous one.
        let a = l.deliver_at(0, 10);
        let b = l.deliver_at(0, 5);
        let c = l.deliver_at(1, 1);
        assert!(a >= 10 * byte_ns - 10 && a <= 10 * byte_ns);
        assert!(b - a >= 5 * byte_ns - 1);
        assert!(c - b >= byte_ns - 1);
        // However chunks are cut, n bytes since the line went idle take at
        // least n byte times.
        let mut l = line(Some(115_200), 0);
        let mut sent = 0usize;
        let mut last = 0;
        for k in 0..1000u64 {
            let n = (k % 7 + 1) as usize;
            sent += n;
            last = l.deliver_at(k * 100_000, n);
            let floor = (sent as f64 * 10.0 / 115_200.0 * 1e9) as u64;
            assert!(last >= floor, "{sent} bytes by {last} ns < {floor}");
        }
        // An idle line starts the next chunk when it is ready.
        let later = last + 50 * MS;
        assert_eq!(l.deliver_at(later, 1), later + 86_806);
    }

    #[test]
    fn latency_is_bounded_seeded_and_keeps_the_order() {
        let max = 5 * MS;
        let mut l = line(Some(115_200), max);
        let mut prev = 0;
        let (mut lo, mut hi) = (u64::MAX, 0);
        for k in 0..2000u64 {
            let ready = k * 10 * MS;
            let due = l.deliver_at(ready, 48);
            let extra = due - ready - 4_166_667;
            assert!(due >= prev, "reordered");
            assert!(
                due <= (ready + 4_166_667 + max).max(prev),
                "beyond the maximum"
            );
            // Delivery times never go back, and each is its own latency
            // unless it had to wait for the one before.
            lo = lo.min(extra);
            hi = hi.max(extra);
            prev = due;
        }
        assert!(lo < MS / 10 && hi > max - MS / 10, "{lo} {hi}");
        assert!(l.delayed() > 1900);
        let run = |seed| {
            let mut l = SerialLine::new(
                LinkTiming {
                    baud: None,
                    latency_max_ns: max,
                },
                seed,
                4,
            );
            (0..50).map(|k| l.deliver_at(k * MS, 1)).collect::<Vec<_>>()
        };
        assert_eq!(run(1), run(1));
        assert_ne!(run(1), run(2));
        // Back-to-back chunks: a short draw behind a long one waits.
        let mut l = line(None, max);
        let dues: Vec<u64> = (0..1000).map(|_| l.deliver_at(0, 1)).collect();
        assert!(dues.windows(2).all(|w| w[1] >= w[0]));
    }

    #[test]
    fn no_timing_no_latency_is_instant() {
        let mut l = line(None, 0);
        assert_eq!(l.deliver_at(123, 48), 123);
        assert_eq!(l.deliver_at(123, 4800), 123);
        assert_eq!(l.delayed(), 0);
    }
}
