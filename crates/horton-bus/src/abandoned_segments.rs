//! Removes shared-memory segments that a process killed while creating them
//! left behind empty, before they hang every later start on the machine.
//!
//! iceoryx2 0.10 makes a segment in three steps: `shm_open` with mode 0200
//! (write-only means "being created"), `ftruncate` to its size, and a
//! `chmod` to its final mode once it is initialised. A process killed between
//! the first two leaves a file of size 0 and mode 0200. When a later process
//! creates a node, iceoryx2 cleans up the dead node's ports and opens that
//! segment; a size of 0 makes it retry the open with no timeout, forever
//! (a segment killed after the `ftruncate` is handled: iceoryx2 gives up on
//! it and removes it). Only root opens a write-only file, so only root
//! hangs; anyone else's open fails at once and iceoryx2 removes the file.
//! Seen in CI (root) on 2026-12-25 after a memory-reclaim stall: every
//! `horton up` afterwards hung at start-up, in any namespace. iceoryx2 runs
//! that cleanup when a node is created or dropped and when a service is
//! opened; `Bus` sweeps before each.
//!
//! A live creator holds the empty state for microseconds, so a segment that
//! stays empty and write-only for [`ABANDONED_AFTER`] is taken as abandoned
//! and removed, as iceoryx2 itself removes a dead port's unfinished segment.
//! The judging is pure ([`is_half_made`], [`still_to_wait`]); the sweep is
//! the shell around it.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

/// Where Linux keeps `shm_open` segments.
pub const SHM_DIR: &str = "/dev/shm";
/// How long a segment may stay empty and write-only before it is taken as
/// abandoned: far beyond the microseconds a live creator needs, short enough
/// that a start right after the kill waits little.
pub const ABANDONED_AFTER: Duration = Duration::from_secs(5);
/// How often a young half-made segment is looked at again while waiting.
const RECHECK: Duration = Duration::from_millis(10);
/// iceoryx2's mode for a segment being created (`INIT_PERMISSIONS`, owner write only).
const MODE_BEING_CREATED: u32 = 0o200;

/// What the sweep needs to know of one file in [`SHM_DIR`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SegmentFacts {
    pub name: String,
    pub size_bytes: u64,
    /// Permission bits only (`mode & 0o7777`).
    pub mode: u32,
    pub owner_uid: u32,
    /// Since its last change; `None` when its time is in the future.
    pub age: Option<Duration>,
}

/// Whether `facts` is a segment of this user's iceoryx2 (`prefix`, `uid`)
/// in the state a creator killed before sizing it leaves. Pure.
pub fn is_half_made(facts: &SegmentFacts, prefix: &str, uid: u32) -> bool {
    facts.name.starts_with(prefix)
        && facts.owner_uid == uid
        && facts.size_bytes == 0
        && facts.mode == MODE_BEING_CREATED
}

/// How much longer to wait before the half-made segments `ages` may be taken
/// as abandoned: until the youngest is [`ABANDONED_AFTER`] old (a time in
/// the future counts as just made). Pure.
pub fn still_to_wait(ages: &[Option<Duration>]) -> Duration {
    ages.iter()
        .map(|age| ABANDONED_AFTER.saturating_sub(age.unwrap_or(Duration::ZERO)))
        .max()
        .unwrap_or(Duration::ZERO)
}

/// Removes this user's abandoned half-made segments and returns their paths.
/// Waits (at most [`ABANDONED_AFTER`]) only while a half-made segment is
/// younger than that; one that a live creator finishes meanwhile is kept.
pub fn remove_abandoned_segments(prefix: &str, uid: u32) -> Vec<PathBuf> {
    let dir = Path::new(SHM_DIR);
    let first: Vec<SegmentFacts> = list(dir)
        .into_iter()
        .filter(|f| is_half_made(f, prefix, uid))
        .collect();
    if first.is_empty() {
        return Vec::new();
    }
    // Only what was half-made at the first look has waited; a segment that
    // appears later is the next sweep's.
    let seen_first: BTreeSet<String> = first.iter().map(|f| f.name.clone()).collect();
    let still_half_made = || -> Vec<SegmentFacts> {
        list(dir)
            .into_iter()
            .filter(|f| is_half_made(f, prefix, uid) && seen_first.contains(&f.name))
            .collect()
    };
    let deadline = Instant::now() + still_to_wait(&ages(&first));
    let mut now = first;
    while !now.is_empty()
        && Instant::now() < deadline
        && still_to_wait(&ages(&now)) > Duration::ZERO
    {
        std::thread::sleep(RECHECK.min(deadline.saturating_duration_since(Instant::now())));
        now = still_half_made();
    }
    let mut removed = Vec::new();
    for facts in still_half_made() {
        let path = dir.join(&facts.name);
        if std::fs::remove_file(&path).is_ok() {
            removed.push(path);
        }
    }
    removed
}

fn ages(facts: &[SegmentFacts]) -> Vec<Option<Duration>> {
    facts.iter().map(|f| f.age).collect()
}

/// Every file of `dir` with its facts; unreadable entries are skipped.
fn list(dir: &Path) -> Vec<SegmentFacts> {
    use std::os::unix::fs::MetadataExt;
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let now = SystemTime::now();
    entries
        .filter_map(|e| e.ok())
        .filter_map(|entry| {
            let meta = entry.metadata().ok()?;
            meta.is_file().then(|| SegmentFacts {
                name: entry.file_name().to_string_lossy().into_owned(),
                size_bytes: meta.len(),
                mode: meta.mode() & 0o7777,
                owner_uid: meta.uid(),
                age: meta
                    .modified()
                    .ok()
                    .and_then(|t| now.duration_since(t).ok()),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn facts(name: &str, size_bytes: u64, mode: u32, owner_uid: u32) -> SegmentFacts {
        SegmentFacts {
            name: name.into(),
            size_bytes,
            mode,
            owner_uid,
            age: Some(Duration::from_secs(60)),
        }
    }

    #[test]
    fn only_this_users_empty_write_only_segments_are_half_made() {
        let prefix = "iox2_u1000_";
        assert!(is_half_made(
            &facts("iox2_u1000_ab_cd.connection", 0, 0o200, 1000),
            prefix,
            1000
        ));
        // Sized, or initialised, or someone else's, or not iceoryx2's.
        for other in [
            facts("iox2_u1000_ab_cd.connection", 4096, 0o200, 1000),
            facts("iox2_u1000_ab_cd.connection", 0, 0o600, 1000),
            facts("iox2_u1000_ab_cd.connection", 0, 0o200, 1001),
            facts("iox2_ab_cd.connection", 0, 0o200, 1000),
            facts("postgres.dsm", 0, 0o200, 1000),
        ] {
            assert!(!is_half_made(&other, prefix, 1000), "{other:?}");
        }
    }

    #[test]
    fn the_wait_lasts_until_the_youngest_is_old_enough_and_a_future_time_counts_as_new() {
        assert_eq!(still_to_wait(&[]), Duration::ZERO);
        assert_eq!(still_to_wait(&[Some(ABANDONED_AFTER * 2)]), Duration::ZERO);
        assert_eq!(
            still_to_wait(&[Some(Duration::from_secs(4)), Some(Duration::from_secs(1))]),
            ABANDONED_AFTER - Duration::from_secs(1)
        );
        assert_eq!(
            still_to_wait(&[Some(ABANDONED_AFTER), None]),
            ABANDONED_AFTER
        );
    }
}
