//! The frame check: CRC-32/ISO-HDLC (the zlib / Ethernet CRC-32).
//!
//! Chosen over a CRC-16 because a command frame that slips through with a
//! wrong duty could heat a wire: after a COBS desync the damage is not a
//! short burst, so the miss rate is about 2^-width, and 2^-32 per bad frame
//! is negligible at 100 frames/s where 2^-16 is not.

use crc::{CRC_32_ISO_HDLC, Crc};

/// Width of the CRC on the wire, in bytes (stored little-endian).
pub const CRC_BYTES: usize = 4;

const CRC32: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);

/// CRC-32/ISO-HDLC: poly 0x04C11DB7 (reflected 0xEDB88320), init
/// 0xFFFFFFFF, reflected in and out, final xor 0xFFFFFFFF.
pub fn crc32(bytes: &[u8]) -> u32 {
    CRC32.checksum(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn catalogue_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }

    /// The bitwise loop that PROTOCOL.md gives the firmware, in Rust.
    fn crc32_bitwise(bytes: &[u8]) -> u32 {
        let mut crc = 0xFFFF_FFFFu32;
        for &b in bytes {
            crc ^= b as u32;
            for _ in 0..8 {
                crc = (crc >> 1) ^ (0xEDB8_8320 & (crc & 1).wrapping_neg());
            }
        }
        !crc
    }

    #[test]
    fn documented_bitwise_loop_agrees() {
        for len in 0..64u8 {
            let data: Vec<u8> = (0..len).map(|i| i.wrapping_mul(37) ^ 0x5A).collect();
            assert_eq!(crc32(&data), crc32_bitwise(&data), "len {len}");
        }
    }
}
