//! The ground-truth CSV, `sim_truth.csv`: one row per plant step with the
//! true temperatures, the duty the plant holds and the true bending angles.
//!
//! Format (fixed; system tests and tools read it):
//! `mono_ns,time_s,temp_c_0..temp_c_9,duty_0..duty_9,angle_deg_0..angle_deg_4`,
//! the header once at the top. `mono_ns` is the CLOCK_MONOTONIC instant the
//! row describes; `time_s` the same instant on the run's timeline;
//! `temp_c_i` is the TRUE wire temperature (the plant's, not what its
//! thermocouple reads: no lag, noise, quantisation or sensor fault);
//! `duty_i` is what the plant holds from that instant on (after any command
//! or hold expiry at it); `angle_deg_j` is the true bending angle theta.
//!
//! Rounding: temperatures are printed to 4 decimals, rounded to nearest, so
//! a value read back is within [`TEMP_ROUNDING_C`] (0.00005 C) of the
//! simulated one; a test judging `T <= T_max` on this file may allow that
//! much and no more. Duties are printed exactly (they are counts of 1/10000).
//!
//! A simulator killed mid-write can leave a torn last row. A restarted one
//! appends after a newline ([`append_start`]), so the torn row stays one line,
//! and [`parse`] skips it: it skips every line that is not a whole row,
//! including a last line with no newline.

use std::fmt::Write as _;
use std::io::{self, Read, Seek, SeekFrom};
use std::path::Path;

use horton_msgs::{LIMB_COUNT, SMA_COUNT};

use crate::fixed::push_fixed;

/// The file's name in the run's log directory.
pub const FILE_NAME: &str = "sim_truth.csv";
/// Fields per row.
pub const COLUMNS: usize = 2 + 2 * SMA_COUNT + LIMB_COUNT;

/// The most a temperature read back from the file can differ from the
/// simulated one: half the last printed decimal.
pub const TEMP_ROUNDING_C: f64 = 0.5e-4;
// The charter allows a safety test at most 0.005 C of CSV rounding.
const _: () = assert!(TEMP_ROUNDING_C <= 0.005);

// Decimals the writer prints. The reader requires exactly ANGLE_DECIMALS in
// the last field: a row torn inside its last number would otherwise parse,
// with a wrong value.
const TIME_DECIMALS: usize = 6;
const TEMP_DECIMALS: usize = 4;
const DUTY_DECIMALS: usize = 4;
const ANGLE_DECIMALS: usize = 4;

/// One row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthRow {
    pub mono_ns: u64,
    pub time_s: f64,
    pub temps_c: [f64; SMA_COUNT],
    pub duty: [f64; SMA_COUNT],
    pub angles_deg: [f64; LIMB_COUNT],
}

/// The header line, without its newline.
pub fn header() -> String {
    let mut h = String::from("mono_ns,time_s");
    for i in 0..SMA_COUNT {
        let _ = write!(h, ",temp_c_{i}");
    }
    for i in 0..SMA_COUNT {
        let _ = write!(h, ",duty_{i}");
    }
    for j in 0..LIMB_COUNT {
        let _ = write!(h, ",angle_deg_{j}");
    }
    h
}

/// Appends `row` and its newline to `out`.
pub fn format_row(row: &TruthRow, out: &mut String) {
    // push_fixed prints exactly what `{:.N}` would (crate::fixed), faster.
    let _ = write!(out, "{},", row.mono_ns);
    push_fixed(out, row.time_s, TIME_DECIMALS);
    for t in row.temps_c {
        out.push(',');
        push_fixed(out, t, TEMP_DECIMALS);
    }
    for u in row.duty {
        out.push(',');
        push_fixed(out, u, DUTY_DECIMALS);
    }
    for a in row.angles_deg {
        out.push(',');
        push_fixed(out, a, ANGLE_DECIMALS);
    }
    out.push('\n');
}

/// One line (without its newline) as a row; `None` for the header, a torn
/// row or anything else that is not a whole row.
pub fn parse_row(line: &str) -> Option<TruthRow> {
    let mut fields = line.split(',');
    let mono_ns = fields.next()?.parse().ok()?;
    let mut values = [0.0f64; COLUMNS - 1];
    let mut last = "";
    for v in values.iter_mut() {
        last = fields.next()?;
        *v = last.parse().ok()?;
    }
    if fields.next().is_some() {
        return None;
    }
    let decimals = last.split_once('.').map(|(_, d)| d)?;
    if decimals.len() != ANGLE_DECIMALS || !decimals.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let take = |from: usize| -> [f64; SMA_COUNT] { std::array::from_fn(|i| values[from + i]) };
    Some(TruthRow {
        mono_ns,
        time_s: values[0],
        temps_c: take(1),
        duty: take(1 + SMA_COUNT),
        angles_deg: std::array::from_fn(|j| values[1 + 2 * SMA_COUNT + j]),
    })
}

/// Every whole row of a file's text, in file order. Skips the header, lines
/// that do not parse, and a last line without a newline (a row being written
/// or torn).
pub fn parse(text: &str) -> Vec<TruthRow> {
    let complete = match text.rfind('\n') {
        Some(end) => &text[..end],
        None => "",
    };
    complete.lines().filter_map(parse_row).collect()
}

/// [`parse`] of the file at `path`. Bytes that are not UTF-8 (a torn write
/// cannot produce them, but a foreign file could) make their lines unparseable.
pub fn read(path: &Path) -> io::Result<Vec<TruthRow>> {
    let bytes = std::fs::read(path)?;
    Ok(parse(&String::from_utf8_lossy(&bytes)))
}

/// The last whole row of the file at `path`, reading only its tail (a long
/// run's file holds hundreds of thousands of rows). `Ok(None)` for a missing
/// or empty file or one without a whole row in its last 64 KiB.
pub fn read_last_row(path: &Path) -> io::Result<Option<TruthRow>> {
    const TAIL_BYTES: u64 = 64 * 1024;
    let mut file = match std::fs::File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e),
    };
    let len = file.metadata()?.len();
    let start = len.saturating_sub(TAIL_BYTES);
    file.seek(SeekFrom::Start(start))?;
    let mut tail = Vec::with_capacity((len - start) as usize);
    file.read_to_end(&mut tail)?;
    let text = String::from_utf8_lossy(&tail);
    // A tail cut from the middle starts inside a line: drop that fragment.
    let text = if start > 0 {
        text.split_once('\n').map(|(_, rest)| rest).unwrap_or("")
    } else {
        &text
    };
    Ok(parse(text).pop())
}

/// What a writer must put in front of its first row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AppendStart {
    /// A new or empty file: the header line.
    Header,
    /// The file ends in a torn row: a newline, so that the torn row stays
    /// one (unparseable) line instead of gluing onto the first new row.
    NewLine,
    /// The file ends with a newline: nothing.
    Continue,
}

/// Decides [`AppendStart`] from the file's last byte (`None`: empty or new).
pub fn append_start(last_byte: Option<u8>) -> AppendStart {
    match last_byte {
        None => AppendStart::Header,
        Some(b'\n') => AppendStart::Continue,
        Some(_) => AppendStart::NewLine,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(k: u64) -> TruthRow {
        TruthRow {
            mono_ns: 1_000_000_000 + k * 1_000_000,
            time_s: k as f64 * 0.001,
            temps_c: std::array::from_fn(|i| 25.0 + i as f64 + k as f64 * 0.125),
            duty: std::array::from_fn(|i| if i == 0 { 1.0 } else { i as f64 / 10_000.0 }),
            angles_deg: std::array::from_fn(|j| -3.25 + j as f64),
        }
    }

    #[test]
    fn header_names_every_column_in_order() {
        let h = header();
        let cols: Vec<&str> = h.split(',').collect();
        assert_eq!(cols.len(), COLUMNS);
        assert_eq!(&cols[..3], ["mono_ns", "time_s", "temp_c_0"]);
        assert_eq!(cols[11], "temp_c_9");
        assert_eq!(cols[12], "duty_0");
        assert_eq!(cols[21], "duty_9");
        assert_eq!(cols[22], "angle_deg_0");
        assert_eq!(cols[26], "angle_deg_4");
        assert!(parse_row(&h).is_none(), "the header is not a row");
    }

    #[test]
    fn rows_round_trip_at_the_printed_precision() {
        let mut text = header();
        text.push('\n');
        for k in 0..3 {
            format_row(&row(k), &mut text);
        }
        let rows = parse(&text);
        assert_eq!(rows.len(), 3);
        for (k, r) in rows.iter().enumerate() {
            let want = row(k as u64);
            assert_eq!(r.mono_ns, want.mono_ns);
            assert!((r.time_s - want.time_s).abs() < 1e-6);
            for i in 0..SMA_COUNT {
                assert!((r.temps_c[i] - want.temps_c[i]).abs() <= TEMP_ROUNDING_C + 1e-12);
                // Duties are counts of 1/10000: printed exactly.
                assert_eq!(r.duty[i], want.duty[i]);
            }
            for j in 0..LIMB_COUNT {
                assert!((r.angles_deg[j] - want.angles_deg[j]).abs() < 1e-4);
            }
        }
    }

    #[test]
    fn the_stated_temperature_rounding_holds_and_is_within_the_charters_limit() {
        assert_eq!(TEMP_ROUNDING_C, 0.5 * 10f64.powi(-(TEMP_DECIMALS as i32)));
        let mut worst: f64 = 0.0;
        for k in 0..20_000u64 {
            let t = 20.0 + k as f64 * 0.003_717_3;
            let r = TruthRow {
                temps_c: [t; SMA_COUNT],
                ..row(0)
            };
            let mut text = String::new();
            format_row(&r, &mut text);
            let back = parse_row(text.trim_end()).unwrap();
            let e = (back.temps_c[0] - t).abs();
            assert!(e <= TEMP_ROUNDING_C + 1e-12, "{t}: {e}");
            worst = worst.max(e);
        }
        assert!(worst > 0.9 * TEMP_ROUNDING_C, "{worst}");
    }

    #[test]
    fn every_tear_of_the_last_row_is_skipped() {
        let mut whole = header();
        whole.push('\n');
        format_row(&row(0), &mut whole);
        let mut last = String::new();
        format_row(&row(1), &mut last);
        // Cut the last row at every byte: with no newline the fragment is
        // never a row, whatever it looks like.
        for cut in 0..last.len() {
            let text = format!("{whole}{}", &last[..cut]);
            assert_eq!(parse(&text), vec![row_parsed(&whole)], "cut at {cut}");
        }
        assert_eq!(parse(&format!("{whole}{last}")).len(), 2);
    }

    fn row_parsed(text: &str) -> TruthRow {
        parse(text)[0]
    }

    #[test]
    fn a_torn_row_closed_by_a_restart_newline_is_skipped_too() {
        // A restarted writer puts a newline after the torn row; the fragment
        // is then a whole line, and must still not parse, wherever it was cut.
        let mut last = String::new();
        format_row(&row(1), &mut last);
        let last = last.trim_end_matches('\n');
        for cut in 1..last.len() {
            let fragment = &last[..cut];
            assert!(
                parse_row(fragment).is_none(),
                "fragment {fragment:?} parsed"
            );
        }
        assert!(parse_row(last).is_some());
    }

    #[test]
    fn foreign_lines_are_skipped() {
        let mut good = String::new();
        format_row(&row(2), &mut good);
        let text = format!("garbage\n{}\n,,,\n{good}1,2,3\n", header());
        let rows = parse(&text);
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].mono_ns, row(2).mono_ns);
        let extra = format!("{},9.0000\n", good.trim_end());
        assert!(parse(&extra).is_empty(), "a row with an extra field");
    }

    #[test]
    fn append_start_follows_the_last_byte() {
        assert_eq!(append_start(None), AppendStart::Header);
        assert_eq!(append_start(Some(b'\n')), AppendStart::Continue);
        assert_eq!(append_start(Some(b'3')), AppendStart::NewLine);
    }
}
