//! The streaming decoder against noise, corruption and arbitrary chunking.
//!
//! A rejected run is accepted by mistake only if it passes a CRC-32 (and the
//! version, type and length checks), about 2^-32 per run; the exact
//! assertions below rest on that.

mod common;

use std::fmt::Debug;

use common::{decode_in_chunks, noisy_byte, terminated_runs};
use horton_protocol::{HostFrame, RobotFrame, WireFrame};
use proptest::collection::vec;
use proptest::prelude::*;

/// One element of a test stream: noise before it, then the frame, possibly
/// with one byte (never the delimiter) XORed by a non-zero value.
#[derive(Debug, Clone)]
struct Item<F> {
    noise: Vec<u8>,
    frame: F,
    corrupt: Option<(usize, u8)>,
}

fn items<F: Debug + Clone>(frame: impl Strategy<Value = F>) -> impl Strategy<Value = Vec<Item<F>>> {
    let noise = prop_oneof![2 => Just(Vec::new()), 1 => vec(noisy_byte(), 1..60)];
    let corrupt = prop_oneof![3 => Just(None), 1 => (any::<usize>(), 1u8..=255).prop_map(Some)];
    vec(
        (noise, frame, corrupt).prop_map(|(noise, frame, corrupt)| Item {
            noise,
            frame,
            corrupt,
        }),
        1..24,
    )
}

fn check_stream<F: WireFrame + PartialEq + Debug + Clone>(
    items: &[Item<F>],
    chunk_sizes: &[usize],
) -> Result<(), TestCaseError> {
    let mut stream = Vec::new();
    let mut clean = Vec::new();
    let mut clean_bytes = 0;
    for item in items {
        stream.extend(&item.noise);
        let after_delimiter = stream.last().is_none_or(|&b| b == 0);
        let mut wire = item.frame.to_wire();
        if let Some((at, xor)) = item.corrupt {
            let at = at % (wire.len() - 1);
            wire[at] ^= xor;
        }
        if item.corrupt.is_none() && after_delimiter {
            clean.push(item.frame.clone());
            clean_bytes += wire.len() - 1;
        }
        stream.extend(&wire);
    }
    let unclean = items.len() - clean.len();
    let runs: Vec<&[u8]> = terminated_runs(&stream)
        .into_iter()
        .filter(|r| !r.is_empty())
        .collect();
    let run_bytes: usize = runs.iter().map(|r| r.len()).sum();

    let (got, stats, pending) = decode_in_chunks::<F>(&stream, chunk_sizes);

    // Every clean frame comes out, in order, and nothing else does.
    prop_assert_eq!(&got, &clean);
    prop_assert_eq!(stats.frames_ok, clean.len() as u64);
    // Every other run is counted once, as one kind of rejection...
    prop_assert_eq!(stats.rejected(), (runs.len() - clean.len()) as u64);
    // ...which covers every corrupted or noise-joined frame (each ends at
    // its own, untouched delimiter, so each ends a run of its own)...
    prop_assert!(stats.rejected() >= unclean as u64);
    // ...and its bytes are the dropped bytes.
    prop_assert_eq!(stats.dropped_bytes, (run_bytes - clean_bytes) as u64);
    // A bad version needs a good CRC: never from a flip or noise.
    prop_assert_eq!(stats.bad_version, 0);
    prop_assert_eq!(pending, 0);

    // The cut points do not matter.
    let (whole, whole_stats, _) = decode_in_chunks::<F>(&stream, &[stream.len()]);
    prop_assert_eq!(whole, got);
    prop_assert_eq!(whole_stats, stats);
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn robot_frames_in_noise_and_chunks(
        items in items(common::robot_frame()),
        chunks in vec(1usize..70, 1..40),
    ) {
        check_stream(&items, &chunks)?;
    }

    #[test]
    fn host_frames_in_noise_and_chunks(
        items in items(common::host_frame()),
        chunks in vec(1usize..70, 1..40),
    ) {
        check_stream(&items, &chunks)?;
    }

    #[test]
    fn random_bytes_never_panic_and_are_all_accounted(
        bytes in vec(noisy_byte(), 0..3000),
        chunks in vec(1usize..300, 1..20),
    ) {
        for_direction::<RobotFrame>(&bytes, &chunks)?;
        for_direction::<HostFrame>(&bytes, &chunks)?;
    }
}

fn for_direction<F: WireFrame + Debug>(
    bytes: &[u8],
    chunks: &[usize],
) -> Result<(), TestCaseError> {
    let (got, stats, pending) = decode_in_chunks::<F>(bytes, chunks);
    let runs = terminated_runs(bytes);
    let nonempty = runs.iter().filter(|r| !r.is_empty()).count() as u64;
    let run_bytes: usize = runs.iter().map(|r| r.len()).sum();
    // An accepted run is the frame's canonical encoding (frames are too short
    // for COBS to have a second form), so its length is known.
    let ok_bytes: usize = got.iter().map(|f| f.to_wire().len() - 1).sum();
    prop_assert_eq!(stats.frames_ok, got.len() as u64);
    prop_assert_eq!(stats.frames_ok + stats.rejected(), nonempty);
    prop_assert_eq!(stats.dropped_bytes, (run_bytes - ok_bytes) as u64);
    let tail = bytes.len() - bytes.iter().rposition(|&b| b == 0).map_or(0, |i| i + 1);
    prop_assert_eq!(pending, tail);
    Ok(())
}
