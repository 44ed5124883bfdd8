//! The Debian packages the tests need: checked with dpkg-query, installed
//! with apt-get when we are root, otherwise named in the exact command to run.

use std::path::Path;
use std::process::Command;

/// The package names in `list` (one a line, `#` starts a comment).
pub fn read_list(text: &str) -> Vec<&str> {
    text.lines()
        .map(|l| l.split('#').next().unwrap_or("").trim())
        .filter(|l| !l.is_empty())
        .collect()
}

fn installed(package: &str) -> bool {
    Command::new("dpkg-query")
        .args(["-W", "-f=${Status}", package])
        .output()
        .is_ok_and(|o| o.status.success() && o.stdout.ends_with(b" installed"))
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| o.status.success() && o.stdout.trim_ascii() == b"0")
}

fn run(args: &[&str]) -> Result<(), String> {
    println!("xtask: {}", args.join(" "));
    let status = Command::new(args[0])
        .args(&args[1..])
        .env("DEBIAN_FRONTEND", "noninteractive")
        .status()
        .map_err(|e| format!("cannot run {}: {e}", args[0]))?;
    if status.success() {
        Ok(())
    } else {
        Err(format!("`{}` failed ({status})", args.join(" ")))
    }
}

/// Makes sure every package of `list_path` is installed.
pub fn ensure(list_path: &Path) -> Result<(), String> {
    let text = std::fs::read_to_string(list_path)
        .map_err(|e| format!("cannot read {}: {e}", list_path.display()))?;
    let wanted = read_list(&text);
    if Command::new("dpkg-query")
        .arg("--version")
        .output()
        .is_err()
    {
        println!(
            "xtask: not a Debian system (no dpkg-query); the tests expect these packages or their equivalents: {}",
            wanted.join(" ")
        );
        return Ok(());
    }
    let missing: Vec<&str> = wanted.into_iter().filter(|p| !installed(p)).collect();
    if missing.is_empty() {
        return Ok(());
    }
    let install = [
        &["apt-get", "install", "-y", "--no-install-recommends"][..],
        &missing[..],
    ]
    .concat();
    if !is_root() {
        return Err(format!(
            "missing Debian packages ({}, from {}): run\n  sudo apt-get update && sudo {}\nthen `cargo xtask test` again",
            missing.join(", "),
            list_path.display(),
            install.join(" ")
        ));
    }
    run(&["apt-get", "update"])?;
    run(&install)?;
    let still: Vec<&str> = missing.into_iter().filter(|p| !installed(p)).collect();
    if still.is_empty() {
        Ok(())
    } else {
        Err(format!("apt-get did not install {}", still.join(", ")))
    }
}

#[cfg(test)]
mod tests {
    use super::read_list;

    #[test]
    fn the_list_skips_comments_and_blank_lines() {
        let text = "# header\n\npython3\ngcc-avr   # the firmware tests\n  \n#simavr\n";
        assert_eq!(read_list(text), vec!["python3", "gcc-avr"]);
    }

    #[test]
    fn the_repository_list_names_the_python_and_firmware_packages() {
        let text = include_str!("../apt-packages.txt");
        let list = read_list(text);
        for p in [
            "python3-venv",
            "gcc-avr",
            "avr-libc",
            "simavr",
            "libsimavr-dev",
            "libelf-dev",
        ] {
            assert!(list.contains(&p), "{p} missing from xtask/apt-packages.txt");
        }
    }
}
