//! The one line the excitation writes for `horton calibrate`'s progress bar.

use std::path::Path;

#[derive(Debug, Clone, PartialEq)]
pub struct Progress {
    pub wires_done: usize,
    pub wires_total: usize,
    /// Where the current wire is: 0 rest, 1.. the steps, then cool-down.
    pub phase_index: usize,
    pub phases: usize,
    pub wire: Option<usize>,
    pub phase: String,
    pub reading_c: f64,
    pub done: bool,
}

impl Progress {
    pub fn to_line(&self) -> String {
        format!(
            "{} {} {} {} {} {} {} {}\n",
            self.wires_done,
            self.wires_total,
            self.phase_index,
            self.phases,
            self.wire.map_or(-1, |w| w as i64),
            self.reading_c,
            u8::from(self.done),
            self.phase
        )
    }

    pub fn parse(line: &str) -> Option<Progress> {
        let mut it = line.trim_end().splitn(8, ' ');
        let mut next = || it.next();
        let wires_done = next()?.parse().ok()?;
        let wires_total = next()?.parse().ok()?;
        let phase_index = next()?.parse().ok()?;
        let phases = next()?.parse().ok()?;
        let wire: i64 = next()?.parse().ok()?;
        let reading_c = next()?.parse().ok()?;
        let done = next()? == "1";
        let phase = next()?.to_string();
        Some(Progress {
            wires_done,
            wires_total,
            phase_index,
            phases,
            wire: usize::try_from(wire).ok(),
            phase,
            reading_c,
            done,
        })
    }

    /// Progress through the whole excitation, in [0, 1].
    pub fn fraction(&self) -> f64 {
        if self.done || self.wires_total == 0 {
            return 1.0;
        }
        let within = self.phase_index as f64 / self.phases.max(1) as f64;
        ((self.wires_done as f64 + within) / self.wires_total as f64).clamp(0.0, 1.0)
    }
}

/// Writes `text` to `path` through a temporary file and a rename, so a
/// reader never sees half of it.
pub fn write_atomically(path: &Path, text: &str) -> std::io::Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text)?;
    std::fs::rename(&tmp, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_round_trips() {
        let p = Progress {
            wires_done: 1,
            wires_total: 3,
            phase_index: 2,
            phases: 5,
            wire: Some(7),
            phase: "step 2".into(),
            reading_c: 41.25,
            done: false,
        };
        assert_eq!(Progress::parse(&p.to_line()), Some(p.clone()));
        assert!((p.fraction() - (1.4 / 3.0)).abs() < 1e-12);
        assert_eq!(Progress::parse("garbage"), None);
    }
}
