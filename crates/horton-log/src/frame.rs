//! Record framing: magic, payload length and CRC-32 in front of each payload,
//! so a reader can tell a whole record from a torn or damaged one and find
//! the next record after damage.

use crc::{CRC_32_ISO_HDLC, Crc};

/// The first four bytes of every record.
pub const RECORD_MAGIC: [u8; 4] = *b"HREC";
/// Magic (4) + payload length (u32) + CRC-32 (u32).
pub const FRAME_HEADER_LEN: usize = 12;

const CRC32: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);

/// CRC-32 (ISO-HDLC, as zlib) over the length field and the payload: a
/// damaged length is caught too.
pub(crate) fn checksum(len_bytes: &[u8; 4], payload: &[u8]) -> u32 {
    let mut digest = CRC32.digest();
    digest.update(len_bytes);
    digest.update(payload);
    digest.finalize()
}

/// Fills the first [`FRAME_HEADER_LEN`] bytes of `frame`, whose payload follows them.
pub(crate) fn seal(frame: &mut [u8]) {
    let len = u32::try_from(frame.len() - FRAME_HEADER_LEN).expect("payload length checked");
    let len_bytes = len.to_le_bytes();
    let crc = checksum(&len_bytes, &frame[FRAME_HEADER_LEN..]);
    frame[0..4].copy_from_slice(&RECORD_MAGIC);
    frame[4..8].copy_from_slice(&len_bytes);
    frame[8..12].copy_from_slice(&crc.to_le_bytes());
}

/// What the bytes at some position are.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Probe {
    /// A whole record with a good checksum, `total` bytes long with its header.
    Whole { total: usize },
    /// The bytes end before the record does, and what there is looks like the
    /// start of a record (`len` once the length field is there).
    Short { len: Option<u32> },
    /// Not a record.
    Bad(Damage),
}

/// Why bytes are not a record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Damage {
    /// The record magic is not there.
    BadMagic,
    /// The length field is larger than any record can be, or runs past the
    /// next whole record.
    BadLength(u32),
    /// The checksum does not match.
    BadChecksum,
    /// The checksum matches but the payload does not decode (a writer bug).
    Undecodable(String),
}

impl std::fmt::Display for Damage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Damage::BadMagic => f.write_str("no record magic"),
            Damage::BadLength(len) => write!(f, "implausible length {len}"),
            Damage::BadChecksum => f.write_str("bad checksum"),
            Damage::Undecodable(why) => write!(f, "undecodable payload: {why}"),
        }
    }
}

/// Looks at `bytes`, which hold everything up to the end of the file or at
/// least `FRAME_HEADER_LEN + len` bytes.
pub(crate) fn probe(bytes: &[u8]) -> Probe {
    let n = bytes.len();
    if n < 4 {
        return if bytes == &RECORD_MAGIC[..n] {
            Probe::Short { len: None }
        } else {
            Probe::Bad(Damage::BadMagic)
        };
    }
    if bytes[0..4] != RECORD_MAGIC {
        return Probe::Bad(Damage::BadMagic);
    }
    if n < 8 {
        return Probe::Short { len: None };
    }
    let len_bytes: [u8; 4] = bytes[4..8].try_into().expect("4 bytes");
    let len = u32::from_le_bytes(len_bytes);
    if len as usize > crate::MAX_PAYLOAD_BYTES {
        return Probe::Bad(Damage::BadLength(len));
    }
    let total = FRAME_HEADER_LEN + len as usize;
    if n < total {
        return Probe::Short { len: Some(len) };
    }
    let stored = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if checksum(&len_bytes, &bytes[FRAME_HEADER_LEN..total]) != stored {
        return Probe::Bad(Damage::BadChecksum);
    }
    Probe::Whole { total }
}
