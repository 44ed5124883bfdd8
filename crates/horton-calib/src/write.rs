//! The input config with the new `[[sma]]` models and
//! `[supervisor.uncertainty]`, every other line, comment and key order
//! kept (toml_edit edits the document in place).

use horton_safety::ThermalModel;
use toml_edit::{DocumentMut, Item, Table, TableLike, Value};

use crate::uncertainty::BoxNeed;

/// A number as written: ten decimals (a1 near 1 needs them: tau to 1e-6).
fn number(x: f64, decimals: usize) -> Value {
    let rounded: f64 = format!("{x:.decimals$}").parse().unwrap_or(x);
    Value::from(rounded)
}

/// Sets `table[key] = v`, keeping the old value's comments and spacing and
/// the key's own (the comment lines above a key belong to it: an insert
/// would drop them).
fn set_keeping_decor(table: &mut (impl TableLike + ?Sized), key: &str, mut v: Value) {
    match table.get_mut(key) {
        Some(Item::Value(old)) => {
            *v.decor_mut() = old.decor().clone();
            *old = v;
        }
        _ => {
            table.insert(key, Item::Value(v));
        }
    }
}

/// `text` with wire `w`'s `[[sma]]` a1, a2, a3 and dt_s replaced for each
/// `(w, model)`, and the uncertainty's a2_rel, tau_rel and ambient_c set.
/// The error names what is missing (the file is not one `horton-config`
/// reads, or a wire's table has another name).
pub fn updated_config(
    text: &str,
    models: &[(usize, ThermalModel)],
    uncertainty: BoxNeed,
) -> Result<String, String> {
    let mut doc: DocumentMut = text.parse().map_err(|e| format!("not TOML: {e}"))?;
    {
        let sma = doc
            .get_mut("sma")
            .and_then(Item::as_array_of_tables_mut)
            .ok_or("no [[sma]] tables")?;
        for (w, m) in models {
            let name = horton_msgs::SMA_NAMES[*w];
            let table = sma
                .get_mut(*w)
                .ok_or_else(|| format!("no [[sma]] table {} for wire {name}", w + 1))?;
            let found = table.get("name").and_then(Item::as_str).unwrap_or("");
            if found != name {
                return Err(format!(
                    "[[sma]] table {} is named {found:?}, expected {name:?}",
                    w + 1
                ));
            }
            set_keeping_decor(table, "a1", number(m.a1, 10));
            set_keeping_decor(table, "a2", number(m.a2, 10));
            set_keeping_decor(table, "a3", number(m.a3, 10));
            set_keeping_decor(table, "dt_s", number(m.dt_s, 6));
        }
    }
    let supervisor = doc
        .get_mut("supervisor")
        .and_then(Item::as_table_mut)
        .ok_or("no [supervisor] table")?;
    if supervisor.get("uncertainty").is_none() {
        supervisor.insert("uncertainty", Item::Table(Table::new()));
    }
    let u = supervisor
        .get_mut("uncertainty")
        .and_then(Item::as_table_mut)
        .ok_or("[supervisor] uncertainty is not a table")?;
    set_keeping_decor(u, "a2_rel", number(uncertainty.a2_rel, 3));
    set_keeping_decor(u, "tau_rel", number(uncertainty.tau_rel, 3));
    set_keeping_decor(u, "ambient_c", number(uncertainty.ambient_c, 2));
    Ok(doc.to_string())
}

/// The simulated robot's true wires against the written models: per wire
/// in wire order, `[sim]`'s a2_mismatch, tau_mismatch and ambient_offset_c.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimMismatch {
    pub a2: [f64; horton_msgs::SMA_COUNT],
    pub tau: [f64; horton_msgs::SMA_COUNT],
    pub ambient_c: [f64; horton_msgs::SMA_COUNT],
}

/// `text` with `[sim]`'s per-wire mismatch set to `mismatch`, as lists of
/// ten. The simulator's true wire is its config's model off by that
/// mismatch, so a config whose models were recalibrated on the simulator
/// needs the mismatch restated to describe the same robot.
pub fn restated_sim(text: &str, mismatch: &SimMismatch) -> Result<String, String> {
    let mut doc: DocumentMut = text.parse().map_err(|e| format!("not TOML: {e}"))?;
    // [sim] is optional (its defaults are an exact robot): add it if missing.
    if doc.get("sim").is_none() {
        doc.insert("sim", Item::Table(Table::new()));
    }
    let sim = doc
        .get_mut("sim")
        .and_then(Item::as_table_like_mut)
        .ok_or("`sim` is not a table")?;
    let list = |values: &[f64], decimals: usize| {
        Value::Array(values.iter().map(|&x| number(x, decimals)).collect())
    };
    set_keeping_decor(sim, "a2_mismatch", list(&mismatch.a2, 6));
    set_keeping_decor(sim, "tau_mismatch", list(&mismatch.tau, 6));
    set_keeping_decor(sim, "ambient_offset_c", list(&mismatch.ambient_c, 4));
    Ok(doc.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn default_config() -> String {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/horton.toml");
        std::fs::read_to_string(path).unwrap()
    }

    #[test]
    fn only_the_calibrated_wires_and_the_box_change_and_comments_stay() {
        let text = default_config();
        let m = ThermalModel::from_physical(3.3, 27.0, 150.0, 0.01);
        let need = BoxNeed {
            a2_rel: 0.021,
            tau_rel: 0.034,
            ambient_c: 0.83,
        };
        let out = updated_config(&text, &[(4, m)], need).unwrap();
        let before = horton_config::parse(&text, "in.toml".as_ref()).unwrap();
        let after = horton_config::parse(&out, "out.toml".as_ref()).unwrap();
        for w in 0..10 {
            if w == 4 {
                assert!((after.sma[w].a1 - m.a1).abs() < 1e-10);
                assert!((after.sma[w].a2 - m.a2).abs() < 1e-10);
                assert!((after.sma[w].a3 - m.a3).abs() < 1e-10);
            } else {
                assert_eq!(after.sma[w], before.sma[w], "wire {w}");
            }
        }
        let u = after.supervisor.uncertainty;
        assert_eq!((u.a2_rel, u.tau_rel, u.ambient_c), (0.021, 0.034, 0.83));
        assert_eq!(u.reading_c, before.supervisor.uncertainty.reading_c);
        assert_eq!(after.sim, before.sim);
        assert_eq!(after.trajectory, before.trajectory);
        // Every comment line survives.
        for line in text.lines().filter(|l| l.trim_start().starts_with('#')) {
            assert!(out.contains(line), "lost: {line}");
        }
        assert!(out.contains("a2_rel = 0.021"), "{out}");
    }

    #[test]
    fn the_sim_mismatch_is_restated_and_nothing_else_changes() {
        let text = default_config();
        let mismatch = SimMismatch {
            a2: std::array::from_fn(|w| 0.001 * w as f64),
            tau: std::array::from_fn(|w| -0.002 * w as f64),
            ambient_c: std::array::from_fn(|w| 0.1 * w as f64 - 0.3),
        };
        let out = restated_sim(&text, &mismatch).unwrap();
        let before = horton_config::parse(&text, "in.toml".as_ref()).unwrap();
        let after = horton_config::parse(&out, "out.toml".as_ref()).unwrap();
        for w in 0..10 {
            assert!((after.sim.a2_mismatch.get(w) - mismatch.a2[w]).abs() < 1e-12);
            assert!((after.sim.tau_mismatch.get(w) - mismatch.tau[w]).abs() < 1e-12);
            assert!((after.sim.ambient_offset_c.get(w) - mismatch.ambient_c[w]).abs() < 1e-12);
        }
        let mut unchanged = after.sim.clone();
        unchanged.a2_mismatch = before.sim.a2_mismatch.clone();
        unchanged.tau_mismatch = before.sim.tau_mismatch.clone();
        unchanged.ambient_offset_c = before.sim.ambient_offset_c.clone();
        assert_eq!(unchanged, before.sim);
        assert_eq!(after.sma, before.sma);
        assert_eq!(after.supervisor, before.supervisor);
        for line in text.lines().filter(|l| l.trim_start().starts_with('#')) {
            assert!(out.contains(line), "lost: {line}");
        }
        // A config without [sim] (an exact robot) gets one; an inline one is
        // set in place.
        for text in ["[robot]\nport = \"sim\"\n", "sim = { step_s = 0.001 }\n"] {
            let out = restated_sim(text, &mismatch).unwrap();
            let doc: DocumentMut = out.parse().unwrap();
            let a2 = doc["sim"]["a2_mismatch"].as_array().expect("a list");
            assert_eq!(a2.len(), 10, "{out}");
            assert_eq!(a2.get(3).and_then(Value::as_float), Some(0.003), "{out}");
        }
        let err = restated_sim("sim = 3\n", &mismatch).unwrap_err();
        assert!(err.contains("`sim`"), "{err}");
    }

    #[test]
    fn a_table_under_another_name_is_refused_by_name() {
        let text = default_config().replace("name = \"L3+\"", "name = \"X\"");
        let m = ThermalModel::from_physical(3.3, 27.0, 150.0, 0.01);
        let need = BoxNeed {
            a2_rel: 0.02,
            tau_rel: 0.03,
            ambient_c: 0.8,
        };
        let err = updated_config(&text, &[(4, m)], need).unwrap_err();
        assert!(err.contains("\"L3+\""), "{err}");
    }
}
