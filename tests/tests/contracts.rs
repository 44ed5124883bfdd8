//! Source-level contracts of DESIGN.md section 2 that make the supervisor a
//! real last hop: the driver never names the pose command, and no code but
//! the supervisor's gate builds a `SafeCommand`.

use horton_system_tests::repo_root;
use std::path::{Path, PathBuf};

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
    assert!(!files.is_empty(), "no driver sources found");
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
    let manifest =
        std::fs::read_to_string(repo_root().join("services/horton-driver/Cargo.toml")).unwrap();
    assert!(
        !manifest.contains("horton-control"),
        "the driver must not depend on the pose controller"
    );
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
