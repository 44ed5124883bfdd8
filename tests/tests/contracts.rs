//! Contracts of docs/ARCHITECTURE.md sections 2 and 8 that make the
//! supervisor a real last hop and the core pure: the driver never names the
//! pose command and does not depend on the pose controller, no code but the
//! supervisor's gate builds a `SafeCommand`, and the pure crates never depend
//! on iceoryx2 or the operating system. Dependencies are judged on cargo's
//! resolved graph (`cargo metadata`), not on Cargo.toml text.

use horton_system_tests::repo_root;
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The crates that must stay pure: no bus, no OS, time passed in.
const PURE_CRATES: [&str; 9] = [
    "horton-msgs",
    "horton-json",
    "horton-calib",
    "horton-driver-core",
    "horton-protocol",
    "horton-safety",
    "horton-control",
    "horton-plant",
    "horton-config",
];

/// Packages that talk to the bus, a serial port or the operating system's
/// process and I/O machinery. (Not `libc` itself: rand's default `os_rng`
/// reaches it through getrandom, for entropy the pure crates do not use;
/// their generators are seeded from the config.)
fn is_impure(package: &str) -> bool {
    package.starts_with("iceoryx2")
        || [
            "horton-bus",
            "serialport",
            "nix",
            "mio",
            "tokio",
            "signal-hook",
        ]
        .contains(&package)
}

/// The host's target triple (`rustc -vV`), to drop other platforms' dependencies.
fn host_triple() -> String {
    let out = Command::new(std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into()))
        .arg("-vV")
        .output()
        .expect("run rustc -vV");
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .find_map(|l| l.strip_prefix("host: "))
        .expect("rustc -vV names the host")
        .to_string()
}

/// `cargo metadata --format-version 1` of the workspace.
fn metadata() -> Value {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .current_dir(repo_root())
        .args([
            "metadata",
            "--format-version",
            "1",
            "--quiet",
            "--filter-platform",
        ])
        .arg(host_triple())
        .output()
        .expect("run cargo metadata");
    assert!(
        out.status.success(),
        "cargo metadata failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("cargo metadata prints JSON")
}

/// The packages one workspace member pulls in as normal (not dev, not
/// build) dependencies, transitively, with the features that it and its
/// dependencies enable. Cargo's `resolve` unifies features over the whole
/// workspace (horton-bus turns on horton-msgs' `iceoryx2` feature), so the
/// walk resolves features itself, starting from the member's defaults, and
/// follows the resolved package ids. Returns package name -> features.
fn normal_closure(meta: &Value, root: &str) -> BTreeMap<String, BTreeSet<String>> {
    let packages: HashMap<&str, &Value> = meta["packages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p["id"].as_str().unwrap(), p))
        .collect();
    let nodes: HashMap<&str, &Value> = meta["resolve"]["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| (n["id"].as_str().unwrap(), n))
        .collect();
    let root_id = packages
        .iter()
        .find(|(_, p)| p["name"] == root && p["source"].is_null())
        .map(|(id, _)| *id)
        .unwrap_or_else(|| panic!("{root} is not a workspace member"));

    let mut enabled: HashMap<&str, BTreeSet<String>> = HashMap::new();
    let mut queue: Vec<(&str, BTreeSet<String>)> = vec![(root_id, ["default".to_string()].into())];
    while let Some((id, requested)) = queue.pop() {
        let pkg = packages[id];
        let have = enabled.entry(id).or_default();
        let before = have.len();
        // Expand the feature table: features enable features, optional
        // dependencies ("dep:x", or an implicit feature "x") and features of
        // dependencies ("x/f" enables x; "x?/f" only if x is on anyway).
        let table = pkg["features"].as_object().unwrap();
        let mut todo: Vec<String> = requested.into_iter().collect();
        let mut seen: BTreeSet<String> = have.clone();
        let mut optional_on: BTreeSet<String> = BTreeSet::new();
        let mut dep_features: Vec<(String, String, bool)> = Vec::new();
        while let Some(f) = todo.pop() {
            if let Some(dep) = f.strip_prefix("dep:") {
                optional_on.insert(dep.to_string());
            } else if let Some((dep, feat)) = f.split_once('/') {
                let weak = dep.ends_with('?');
                let dep = dep.trim_end_matches('?').to_string();
                if !weak {
                    optional_on.insert(dep.clone());
                }
                dep_features.push((dep, feat.to_string(), weak));
            } else if seen.insert(f.clone()) || before == 0 {
                match table.get(&f) {
                    Some(list) => todo.extend(
                        list.as_array()
                            .unwrap()
                            .iter()
                            .map(|v| v.as_str().unwrap().to_string()),
                    ),
                    // Not in the table: "default" of a package without one,
                    // or an optional dependency's implicit feature.
                    None if f != "default" => {
                        optional_on.insert(f.clone());
                    }
                    None => {}
                }
            }
        }
        // Remember which optional dependencies are on, as "dep:x" entries.
        for d in &optional_on {
            seen.insert(format!("dep:{d}"));
        }
        let grew = seen.len() != have.len() || before == 0;
        *have = seen.clone();
        if !grew {
            continue;
        }
        let node = nodes[id];
        for dep in pkg["dependencies"].as_array().unwrap() {
            if !dep["kind"].is_null() {
                continue; // dev and build dependencies are not linked into the crate
            }
            let name = dep["name"].as_str().unwrap();
            let local = dep["rename"].as_str().unwrap_or(name);
            if dep["optional"] == true && !seen.contains(&format!("dep:{local}")) {
                continue;
            }
            // The resolved package of this dependency (a normal edge to a package of that name).
            let Some(child) = node["deps"].as_array().unwrap().iter().find(|d| {
                packages[d["pkg"].as_str().unwrap()]["name"] == name
                    && d["dep_kinds"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .any(|k| k["kind"].is_null())
            }) else {
                // Not resolved: a dependency for another platform.
                continue;
            };
            let mut feats: BTreeSet<String> = dep["features"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_str().unwrap().to_string())
                .collect();
            if dep["uses_default_features"] == true {
                feats.insert("default".into());
            }
            for (d, f, _weak) in &dep_features {
                if d == local {
                    feats.insert(f.clone());
                }
            }
            queue.push((child["pkg"].as_str().unwrap(), feats));
        }
    }
    enabled
        .into_iter()
        .filter(|(id, _)| *id != root_id)
        .map(|(id, f)| {
            (
                packages[id]["name"].as_str().unwrap().to_string(),
                f.into_iter().filter(|f| !f.starts_with("dep:")).collect(),
            )
        })
        .collect()
}

#[test]
fn the_pure_crates_never_depend_on_the_bus_or_the_os() {
    let meta = metadata();
    for krate in PURE_CRATES {
        let closure = normal_closure(&meta, krate);
        println!(
            "{krate}: {} packages: {:?}",
            closure.len(),
            closure.keys().collect::<Vec<_>>()
        );
        let impure: Vec<&String> = closure.keys().filter(|p| is_impure(p)).collect();
        assert!(
            impure.is_empty(),
            "{krate} depends (transitively, as a normal dependency) on {impure:?}"
        );
    }
    // The walk sees what it must: the bus crate does depend on iceoryx2, and
    // horton-msgs with the bus's feature would too.
    let bus = normal_closure(&meta, "horton-bus");
    assert!(
        bus.contains_key("iceoryx2"),
        "the walk missed horton-bus -> iceoryx2"
    );
    assert!(
        bus.get("horton-msgs")
            .is_some_and(|f| f.contains("iceoryx2")),
        "the walk missed horton-bus enabling horton-msgs' iceoryx2 feature"
    );
}

/// The packages a workspace member depends on directly as normal
/// dependencies, as cargo resolved them.
fn direct_normal_deps(meta: &Value, member: &str) -> BTreeSet<String> {
    let name_of = |id: &str| {
        meta["packages"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["id"] == id)
            .map(|p| p["name"].as_str().unwrap().to_string())
            .unwrap()
    };
    let node = meta["resolve"]["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| name_of(n["id"].as_str().unwrap()) == member)
        .unwrap_or_else(|| panic!("{member} is not in the resolved graph"));
    node["deps"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|d| {
            d["dep_kinds"]
                .as_array()
                .unwrap()
                .iter()
                .any(|k| k["kind"].is_null())
        })
        .map(|d| name_of(d["pkg"].as_str().unwrap()))
        .collect()
}

/// The driver (its shell and its pure core) does not use the pose
/// controller's crate. (It reaches it through horton-config, whose domain
/// types build the PIAW gains; the driver's own code never names a pose
/// command, checked below.)
#[test]
fn the_driver_does_not_depend_on_the_pose_controller() {
    let meta = metadata();
    let shell = direct_normal_deps(&meta, "horton-driver");
    let core = direct_normal_deps(&meta, "horton-driver-core");
    assert!(
        shell.contains("horton-driver-core") && shell.contains("horton-msgs"),
        "the driver's resolved dependencies look wrong: {shell:?}"
    );
    assert!(
        core.contains("horton-protocol") && core.contains("horton-msgs"),
        "the driver core's resolved dependencies look wrong: {core:?}"
    );
    for (what, deps) in [("horton-driver", &shell), ("horton-driver-core", &core)] {
        assert!(
            !deps.contains("horton-control"),
            "{what} depends on the pose controller (horton-control)"
        );
    }
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap().flatten() {
        let path = entry.path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// Non-test source files of the project: every `src/` below crates/ and services/.
fn project_sources() -> Vec<PathBuf> {
    let mut files = Vec::new();
    for top in ["crates", "services"] {
        for member in std::fs::read_dir(repo_root().join(top)).unwrap().flatten() {
            let src = member.path().join("src");
            if src.is_dir() {
                rust_files(&src, &mut files);
            }
        }
    }
    files
}

/// The text of a file without its `#[cfg(test)]` module (unit tests may build anything).
fn non_test_text(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    match text.find("#[cfg(test)]") {
        Some(i) => text[..i].to_string(),
        None => text,
    }
}

#[test]
fn the_driver_never_names_the_pose_command() {
    let mut files = Vec::new();
    rust_files(&repo_root().join("services/horton-driver"), &mut files);
    rust_files(&repo_root().join("crates/horton-driver-core"), &mut files);
    assert!(
        files.iter().any(|f| f.ends_with("clock_map.rs")),
        "the driver core's sources were not found"
    );
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        for forbidden in ["PoseCommand", "pose_cmd", "PoseCmd"] {
            assert!(
                !text.contains(forbidden),
                "{} names {forbidden}: the driver must only read safe_cmd",
                f.display()
            );
        }
    }
}

#[test]
fn only_the_gate_builds_a_safe_command() {
    let gate = repo_root().join("crates/horton-safety/src/gate.rs");
    let mut builders = Vec::new();
    for f in project_sources() {
        let text = non_test_text(&f);
        // A struct literal `SafeCommand {` (not `struct SafeCommand {`, not `for SafeCommand {`).
        for (i, _) in text.match_indices("SafeCommand {") {
            // Only the identifier itself, not e.g. `RecordedSafeCommand {`.
            if text[..i]
                .chars()
                .next_back()
                .is_some_and(|c| c.is_alphanumeric() || c == '_')
            {
                continue;
            }
            let before = text[..i].trim_end();
            if before.ends_with("struct") || before.ends_with("for") {
                continue;
            }
            builders.push(f.clone());
        }
    }
    builders.dedup();
    assert_eq!(
        builders,
        vec![gate],
        "only crates/horton-safety/src/gate.rs may build a SafeCommand"
    );
}
