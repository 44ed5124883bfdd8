//! The streaming decoder: arbitrary chunks in, whole frames out.

use std::collections::VecDeque;

use crate::frames::PROTOCOL_VERSION;
use crate::wire::{DELIMITER, FrameError, WireFrame, decode_frame_versioned};

/// What the decoder has seen. Every run of bytes that ends at a delimiter
/// and is not empty lands in exactly one of `frames_ok`, `bad_crc`,
/// `bad_version`, `malformed`, `oversize`; empty runs (repeated 0x00) are
/// idle line and count nowhere.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecoderStats {
    /// Frames decoded and handed out.
    pub frames_ok: u64,
    /// Bytes thrown away, delimiters not included: the bytes of every
    /// rejected run, and those skipped by [`Decoder::resync`].
    pub dropped_bytes: u64,
    /// Runs whose CRC did not match.
    pub bad_crc: u64,
    /// Runs with a good CRC but another protocol version.
    pub bad_version: u64,
    /// Runs with bad COBS, a wrong length, an unknown type or an
    /// out-of-range field.
    pub malformed: u64,
    /// Runs longer than the longest frame of this direction.
    pub oversize: u64,
    /// The version byte of the last `bad_version` frame, so that a driver can
    /// say which version the robot speaks.
    pub last_bad_version: Option<u8>,
}

impl DecoderStats {
    /// Runs that were not frames (every category but `frames_ok`).
    pub fn rejected(&self) -> u64 {
        self.bad_crc + self.bad_version + self.malformed + self.oversize
    }
}

/// Why the decoder is discarding bytes until the next delimiter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Skip {
    Oversize,
    Resync,
}

/// Decodes a byte stream of one direction: `Decoder<RobotFrame>` on the host,
/// `Decoder<HostFrame>` in a simulator or firmware model.
///
/// It holds at most `F::MAX_ENCODED_BYTES` of a partial frame; a longer run
/// is discarded as it arrives and counted as oversize at its delimiter. It
/// resynchronises at every 0x00, so garbage costs at most the frame it
/// touches.
///
/// ```
/// use horton_protocol::{Decoder, Hello, RobotFrame, WireFrame};
/// let wire = RobotFrame::Hello(Hello::new(20, 10)).to_wire();
/// let mut decoder = Decoder::<RobotFrame>::new();
/// let mut got = Vec::new();
/// decoder.feed(&wire[..3], |f| got.push(f)); // a partial frame: nothing yet
/// decoder.feed(&wire[3..], |f| got.push(f));
/// assert_eq!(got, [RobotFrame::Hello(Hello::new(20, 10))]);
/// assert_eq!(decoder.stats().frames_ok, 1);
/// ```
#[derive(Debug)]
pub struct Decoder<F: WireFrame> {
    run: Vec<u8>,
    skip: Option<Skip>,
    skipped: usize,
    scratch: Vec<u8>,
    ready: VecDeque<F>,
    stats: DecoderStats,
    /// The version byte a frame must carry (others are `bad_version`).
    version: u8,
}

impl<F: WireFrame> Default for Decoder<F> {
    fn default() -> Self {
        Self::new()
    }
}

impl<F: WireFrame> Decoder<F> {
    /// A decoder that takes the first byte it sees as the start of a frame.
    pub fn new() -> Self {
        Self::with_version(PROTOCOL_VERSION)
    }

    /// [`Decoder::new`] for frames of protocol `version` (1 or 2, see
    /// PROTOCOL.md "Versions").
    pub fn with_version(version: u8) -> Self {
        Self {
            version,
            run: Vec::with_capacity(F::MAX_ENCODED_BYTES),
            skip: None,
            skipped: 0,
            scratch: Vec::with_capacity(F::MAX_ENCODED_BYTES),
            ready: VecDeque::new(),
            stats: DecoderStats::default(),
        }
    }

    /// Takes a chunk of any size. Decoded frames wait for
    /// [`next_frame`](Self::next_frame); the stats are up to date at once.
    pub fn push(&mut self, bytes: &[u8]) {
        let mut rest = bytes;
        while let Some(at) = rest.iter().position(|&b| b == DELIMITER) {
            self.take(&rest[..at]);
            self.end_run();
            rest = &rest[at + 1..];
        }
        self.take(rest);
    }

    /// The oldest decoded frame not yet handed out.
    pub fn next_frame(&mut self) -> Option<F> {
        self.ready.pop_front()
    }

    /// [`push`](Self::push), then hands every frame ready to `on_frame`.
    pub fn feed(&mut self, bytes: &[u8], mut on_frame: impl FnMut(F)) {
        self.push(bytes);
        while let Some(frame) = self.next_frame() {
            on_frame(frame);
        }
    }

    pub fn stats(&self) -> DecoderStats {
        self.stats
    }

    /// Bytes since the last delimiter (held or being discarded); they are in
    /// no count yet.
    pub fn pending_len(&self) -> usize {
        self.run.len() + self.skipped
    }

    /// Discards the partial frame and every byte up to the next delimiter,
    /// counting them as dropped bytes only (no error count). For a port just
    /// opened in the middle of a stream, whose first run is a frame's tail.
    pub fn resync(&mut self) {
        self.skipped += self.run.len();
        self.run.clear();
        self.skip.get_or_insert(Skip::Resync);
    }

    fn take(&mut self, part: &[u8]) {
        if self.skip.is_some() {
            self.skipped += part.len();
        } else if self.run.len() + part.len() > F::MAX_ENCODED_BYTES {
            self.skip = Some(Skip::Oversize);
            self.skipped = self.run.len() + part.len();
            self.run.clear();
        } else {
            self.run.extend_from_slice(part);
        }
    }

    fn end_run(&mut self) {
        match self.skip.take() {
            Some(Skip::Oversize) => self.reject(FrameError::Oversize, self.skipped),
            Some(Skip::Resync) => self.stats.dropped_bytes += self.skipped as u64,
            None if self.run.is_empty() => {}
            None => match decode_frame_versioned::<F>(&self.run, self.version, &mut self.scratch) {
                Ok(frame) => {
                    self.stats.frames_ok += 1;
                    self.ready.push_back(frame);
                }
                Err(e) => self.reject(e, self.run.len()),
            },
        }
        self.skipped = 0;
        self.run.clear();
    }

    fn reject(&mut self, error: FrameError, bytes: usize) {
        self.stats.dropped_bytes += bytes as u64;
        match error {
            FrameError::Oversize => self.stats.oversize += 1,
            FrameError::Malformed => self.stats.malformed += 1,
            FrameError::BadCrc => self.stats.bad_crc += 1,
            FrameError::BadVersion(v) => {
                self.stats.bad_version += 1;
                self.stats.last_bad_version = Some(v);
            }
        }
    }
}
