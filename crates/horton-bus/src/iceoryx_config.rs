//! Which iceoryx2 files a user's stack uses, so that two users' stacks on
//! one machine never collide (docs/ARCHITECTURE.md section 6).
//!
//! iceoryx2 0.10 keeps its node and service files under one root path
//! (`/tmp/iceoryx2/` by default, created 0750 by whoever runs first, so no
//! other user can add a node there) and names its shared memory
//! `/dev/shm/<prefix><hash of the service name>` (`iox2_` by default, so
//! the same namespace of two users is the same segment). Hence:
//! - root keeps iceoryx2's defaults (or its own iceoryx2 config file), so
//!   that programs that know only iceoryx2's defaults see root's stack as
//!   before;
//! - any other user gets the root path `<run root>/iceoryx2/` (private,
//!   `crate::run_state`) and the prefix `iox2_u<uid>_`.
//!
//! Every node of the stack is made with [`iceoryx_config`]; a program that
//! joins the stack (the Python controller) must load the same config: the launcher
//! writes it to `<run dir>/iceoryx2.toml` and gives every child its path in
//! [`ICEORYX_CONFIG_ENV`].

use crate::BusError;
use iceoryx2::prelude::*;
use std::path::PathBuf;

/// The environment variable through which the launcher tells its children
/// (and a Python controller) which iceoryx2 config file to load.
pub const ICEORYX_CONFIG_ENV: &str = "HORTON_ICEORYX2_CONFIG";

/// The iceoryx2 root path and prefix for `uid` whose run root is `run_root`
/// (`None`: iceoryx2's own, for root). Pure.
pub fn private_locations(uid: u32, run_root: &std::path::Path) -> Option<(PathBuf, String)> {
    if uid == 0 {
        return None;
    }
    Some((run_root.join("iceoryx2"), format!("iox2_u{uid}_")))
}

/// The iceoryx2 config every node of this user's stack is made with.
pub fn iceoryx_config() -> Result<Config, BusError> {
    crate::quiet_iceoryx_logging();
    let mut config = Config::global_config().clone();
    let uid = crate::run_state::current_uid();
    if uid == 0 {
        return Ok(config);
    }
    let run_root = crate::run_state::run_root().map_err(|e| BusError::new(e.to_string()))?;
    if let Some((root, prefix)) = private_locations(uid, &run_root) {
        // iceoryx2's own default ends in '/'; it joins entries onto it.
        let text = format!("{}/", root.display());
        let path = Path::new(text.as_bytes()).map_err(|e| {
            BusError::new(format!(
                "iceoryx2 cannot use {text} as its root path: {e:?}"
            ))
        })?;
        config.global.set_root_path(&path);
        config.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| {
            BusError::new(format!("iceoryx2 cannot use {prefix} as its prefix: {e:?}"))
        })?;
    }
    Ok(config)
}

/// Where iceoryx2 keeps its node directories for this user (for tests that
/// check a killed process's leftovers are cleaned up).
pub fn iceoryx_node_dir() -> Result<PathBuf, BusError> {
    let config = iceoryx_config()?;
    Ok(PathBuf::from(config.global.node_dir().to_string()))
}

/// The prefix of this user's iceoryx2 files in /dev/shm.
pub fn iceoryx_prefix() -> Result<String, BusError> {
    Ok(iceoryx_config()?.global.prefix.to_string())
}

/// Writes this user's iceoryx2 config to `path` (TOML, iceoryx2's own
/// format), for programs that load it from [`ICEORYX_CONFIG_ENV`].
pub fn write_iceoryx_config(path: &std::path::Path) -> Result<(), BusError> {
    let config = iceoryx_config()?;
    let text = toml::to_string(&config)
        .map_err(|e| BusError::new(format!("cannot write the iceoryx2 config: {e}")))?;
    let tmp = path.with_extension(format!("toml.{}", std::process::id()));
    std::fs::write(&tmp, text)
        .and_then(|()| std::fs::rename(&tmp, path))
        .map_err(|e| BusError::new(format!("cannot write {}: {e}", path.display())))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn root_keeps_the_defaults_and_others_are_private() {
        let run_root = std::path::Path::new("/run/user/1000/horton");
        assert_eq!(private_locations(0, run_root), None);
        assert_eq!(
            private_locations(1000, run_root),
            Some((
                "/run/user/1000/horton/iceoryx2".into(),
                "iox2_u1000_".into()
            ))
        );
    }

    #[test]
    fn the_written_config_reads_back_as_the_same_config() {
        let dir = std::env::temp_dir().join(format!("horton-iox-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("iceoryx2.toml");
        write_iceoryx_config(&path).unwrap();
        let file = FilePath::new(path.display().to_string().as_bytes()).unwrap();
        let read = Config::from_file(&file).unwrap();
        assert_eq!(read, iceoryx_config().unwrap());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
