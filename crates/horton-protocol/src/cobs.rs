//! Consistent Overhead Byte Stuffing, written out here (not a crate) because
//! the firmware needs the same ~30 lines in C and the two should read alike.
//!
//! The encoding is the canonical one (Cheshire & Baker, as on Wikipedia): a
//! final block of 254 non-zero bytes gets no trailing `0x01` code.

/// Longest encoding of `n` bytes. For `n < 254` the encoding is exactly `n + 1`.
pub const fn max_encoded_len(n: usize) -> usize {
    n + n / 254 + 1
}

/// Appends the COBS encoding of `data` (no delimiter) to `out`.
pub fn encode_into(data: &[u8], out: &mut Vec<u8>) {
    let mut code_at = out.len();
    out.push(0); // placeholder for the first code byte
    let mut code: u8 = 1;
    for (i, &byte) in data.iter().enumerate() {
        if byte != 0 {
            out.push(byte);
            code += 1;
        }
        if byte == 0 || code == 0xFF {
            out[code_at] = code;
            code = 1;
            // A full block that ends the input needs no further code byte.
            let more = i + 1 < data.len();
            if byte == 0 || more {
                code_at = out.len();
                out.push(0);
            } else {
                return;
            }
        }
    }
    out[code_at] = code;
}

/// The encoded block structure is inconsistent (a code byte promises more
/// bytes than the frame holds, or a zero byte appears inside a frame).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CobsError;

/// Decodes one COBS frame (without its delimiter), appending to `out`.
pub fn decode_into(encoded: &[u8], out: &mut Vec<u8>) -> Result<(), CobsError> {
    let mut i = 0;
    while i < encoded.len() {
        let code = encoded[i] as usize;
        i += 1;
        if code == 0 || i + code - 1 > encoded.len() {
            return Err(CobsError);
        }
        let block = &encoded[i..i + code - 1];
        if block.contains(&0) {
            return Err(CobsError);
        }
        out.extend_from_slice(block);
        i += code - 1;
        // Every block but a full one stands for "data, then a zero"; the
        // zero after the last block is the virtual one the encoder added.
        if code != 0xFF && i < encoded.len() {
            out.push(0);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::collection::vec;
    use proptest::prelude::*;

    fn enc(data: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        encode_into(data, &mut out);
        out
    }
    fn dec(data: &[u8]) -> Result<Vec<u8>, CobsError> {
        let mut out = Vec::new();
        decode_into(data, &mut out).map(|()| out)
    }

    #[test]
    fn wikipedia_examples() {
        let cases: [(&[u8], &[u8]); 6] = [
            (&[], &[0x01]),
            (&[0x00], &[0x01, 0x01]),
            (&[0x00, 0x00], &[0x01, 0x01, 0x01]),
            (&[0x00, 0x11, 0x00], &[0x01, 0x02, 0x11, 0x01]),
            (&[0x11, 0x22, 0x00, 0x33], &[0x03, 0x11, 0x22, 0x02, 0x33]),
            (&[0x11, 0x00, 0x00, 0x00], &[0x02, 0x11, 0x01, 0x01, 0x01]),
        ];
        for (raw, cobs) in cases {
            assert_eq!(enc(raw), cobs, "encoding {raw:02x?}");
            assert_eq!(dec(cobs).unwrap(), raw, "decoding {cobs:02x?}");
        }
    }

    #[test]
    fn long_runs_follow_the_canonical_form() {
        // 01..=FE (254 bytes) -> FF 01..=FE, no trailing code.
        let raw: Vec<u8> = (1..=0xFE).collect();
        let mut want = vec![0xFF];
        want.extend(&raw);
        assert_eq!(enc(&raw), want);
        assert_eq!(dec(&want).unwrap(), raw);
        // 00 01..=FE (255 bytes) -> 01 FF 01..=FE.
        let mut raw2 = vec![0x00];
        raw2.extend(&raw);
        let mut want2 = vec![0x01, 0xFF];
        want2.extend(&raw);
        assert_eq!(enc(&raw2), want2);
        assert_eq!(dec(&want2).unwrap(), raw2);
        // 01..=FF (255 bytes) -> FF 01..=FE 02 FF.
        let raw3: Vec<u8> = (1..=0xFF).collect();
        let mut want3 = vec![0xFF];
        want3.extend(1..=0xFEu8);
        want3.extend([0x02, 0xFF]);
        assert_eq!(enc(&raw3), want3);
        assert_eq!(dec(&want3).unwrap(), raw3);
    }

    proptest! {
        #[test]
        fn round_trip_leaves_no_zeros(
            data in vec(prop_oneof![any::<u8>(), Just(0u8)], 0..1200)
        ) {
            let e = enc(&data);
            prop_assert!(!e.contains(&0));
            prop_assert!(e.len() <= max_encoded_len(data.len()));
            if data.len() < 254 {
                prop_assert_eq!(e.len(), data.len() + 1);
            }
            prop_assert_eq!(dec(&e).unwrap(), data);
        }
    }

    #[test]
    fn truncated_or_zero_blocks_are_errors() {
        assert_eq!(dec(&[0x03, 0x11]), Err(CobsError));
        assert_eq!(dec(&[0x02, 0x00]), Err(CobsError));
        assert_eq!(dec(&[0x00]), Err(CobsError));
    }
}
