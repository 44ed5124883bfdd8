//! Run state shared by the launcher, the tools and the services of one
//! namespace: `<run root>/<namespace>/` holds `services.json`,
//! `control.sock` and `supervisor.pid`. [`run_root`] is the one place that
//! says where the run root is; everything else goes through [`run_dir`].
//!
//! The run root is private to the user (owned by them, mode 0700), because
//! the driver trusts `supervisor.pid` and the tools trust `services.json`:
//! - `$XDG_RUNTIME_DIR/horton` when `XDG_RUNTIME_DIR` is set to an absolute
//!   path (the XDG base directory spec: a relative or empty value is
//!   ignored). `$XDG_RUNTIME_DIR` itself must belong to the user: `su`
//!   keeps the caller's, and that is refused with a message rather than
//!   used.
//! - otherwise `/tmp/horton-run-<uid>` (a fixed `/tmp`, not `$TMPDIR`, so
//!   that two shells of one user agree).
//!
//! Either is created with mode 0700 if missing, and refused if it exists
//! but is a symbolic link, not a directory, owned by another user or open to
//! group or others (another user could have created it first to feed the
//! driver a pid or the tools a state file).
//!
//! `supervisor.pid` names the supervisor the launcher started: the driver
//! obeys `safe_cmd` samples only from a publisher created by that process
//! (see [`crate::Origin`]). The launcher writes it right after each spawn of
//! the supervisor, before the new process can have created its publisher.

use std::ffi::OsStr;
use std::io;
use std::os::unix::fs::{DirBuilderExt, MetadataExt};
use std::path::{Path, PathBuf};

/// The environment variable of the user's runtime directory (XDG base directory spec).
pub const XDG_RUNTIME_DIR: &str = "XDG_RUNTIME_DIR";

/// Where the run root is, before anything is checked on disk.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RootChoice {
    /// `$XDG_RUNTIME_DIR/horton`; `runtime_dir` is `$XDG_RUNTIME_DIR`.
    Xdg { runtime_dir: PathBuf, root: PathBuf },
    /// `/tmp/horton-run-<uid>`.
    Fallback { root: PathBuf },
}

impl RootChoice {
    pub fn root(&self) -> &Path {
        match self {
            RootChoice::Xdg { root, .. } | RootChoice::Fallback { root } => root,
        }
    }
}

/// The run root for `uid` given the value of `$XDG_RUNTIME_DIR` (pure).
pub fn choose_root(xdg_runtime_dir: Option<&OsStr>, uid: u32) -> RootChoice {
    match xdg_runtime_dir.map(Path::new) {
        Some(dir) if dir.is_absolute() => RootChoice::Xdg {
            runtime_dir: dir.to_path_buf(),
            root: dir.join("horton"),
        },
        _ => RootChoice::Fallback {
            root: PathBuf::from(format!("/tmp/horton-run-{uid}")),
        },
    }
}

/// What of a directory's metadata decides whether it is private to a user.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DirFacts {
    pub is_symlink: bool,
    pub is_dir: bool,
    pub owner_uid: u32,
    pub mode: u32,
}

impl DirFacts {
    /// Facts of `path` itself (a symbolic link is not followed).
    pub fn of(path: &Path) -> io::Result<Self> {
        let m = std::fs::symlink_metadata(path)?;
        Ok(Self {
            is_symlink: m.file_type().is_symlink(),
            is_dir: m.is_dir(),
            owner_uid: m.uid(),
            mode: m.mode() & 0o7777,
        })
    }
}

/// Why `path` with `facts` is not a private directory of `uid`, if it is not (pure).
pub fn not_private(path: &Path, facts: DirFacts, uid: u32) -> Option<String> {
    let p = path.display();
    if facts.is_symlink {
        return Some(format!("{p} is a symbolic link, not a directory"));
    }
    if !facts.is_dir {
        return Some(format!("{p} exists and is not a directory"));
    }
    if facts.owner_uid != uid {
        return Some(format!(
            "{p} belongs to uid {}, not to you (uid {uid})",
            facts.owner_uid
        ));
    }
    if facts.mode & 0o077 != 0 {
        return Some(format!(
            "{p} has mode {:04o}: group or others may enter it (it must be 0700)",
            facts.mode
        ));
    }
    None
}

fn refused(path: &Path, why: String) -> io::Error {
    io::Error::new(
        io::ErrorKind::PermissionDenied,
        format!(
            "refusing the run-state directory {}: {why}; remove it or fix its owner and mode",
            path.display()
        ),
    )
}

/// Creates `path` with mode 0700 if missing (its parent must exist), then
/// checks it is a private directory of `uid`.
fn private_dir(path: &Path, uid: u32) -> io::Result<()> {
    match std::fs::DirBuilder::new().mode(0o700).create(path) {
        Ok(()) => {}
        Err(e) if e.kind() == io::ErrorKind::AlreadyExists => {}
        Err(e) => {
            return Err(io::Error::new(
                e.kind(),
                format!(
                    "cannot create the run-state directory {}: {e}",
                    path.display()
                ),
            ));
        }
    }
    let facts = DirFacts::of(path)
        .map_err(|e| io::Error::new(e.kind(), format!("{}: {e}", path.display())))?;
    match not_private(path, facts, uid) {
        Some(why) => Err(refused(path, why)),
        None => Ok(()),
    }
}

/// The effective uid of this process (files it creates belong to it).
pub fn current_uid() -> u32 {
    // SAFETY: geteuid(2) cannot fail.
    unsafe { libc::geteuid() }
}

/// This user's run root, created if missing and checked private (module docs).
pub fn run_root() -> io::Result<PathBuf> {
    let uid = current_uid();
    let choice = choose_root(std::env::var_os(XDG_RUNTIME_DIR).as_deref(), uid);
    if let RootChoice::Xdg { runtime_dir, .. } = &choice {
        let facts = DirFacts::of(runtime_dir).map_err(|e| {
            io::Error::new(
                e.kind(),
                format!(
                    "{XDG_RUNTIME_DIR}={}: {e} (unset it to use /tmp/horton-run-{uid})",
                    runtime_dir.display()
                ),
            )
        })?;
        if facts.is_dir && !facts.is_symlink && facts.owner_uid != uid {
            return Err(io::Error::new(
                io::ErrorKind::PermissionDenied,
                format!(
                    "{XDG_RUNTIME_DIR}={} belongs to uid {}, not to you (uid {uid}): it is another user's (su keeps the caller's); unset it or log in as yourself",
                    runtime_dir.display(),
                    facts.owner_uid
                ),
            ));
        }
    }
    private_dir(choice.root(), uid)?;
    Ok(choice.root().to_path_buf())
}

/// The directory of `namespace`'s run state (the run root is created and
/// checked; the directory itself may not exist: see [`create_run_dir`]).
pub fn run_dir(namespace: &str) -> io::Result<PathBuf> {
    if namespace.is_empty()
        || namespace.contains('/')
        || namespace == "."
        || namespace == ".."
        || namespace.contains('\0')
    {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!(
                "namespace {namespace:?} cannot name a run-state directory (no '/', not . or ..)"
            ),
        ));
    }
    Ok(run_root()?.join(namespace))
}

/// [`run_dir`], created (mode 0700) if missing: for the launcher, which writes there.
pub fn create_run_dir(namespace: &str) -> io::Result<PathBuf> {
    let dir = run_dir(namespace)?;
    private_dir(&dir, current_uid())?;
    Ok(dir)
}

/// Where the launcher records its supervisor's pid.
pub fn supervisor_pid_path(namespace: &str) -> io::Result<PathBuf> {
    Ok(run_dir(namespace)?.join("supervisor.pid"))
}

/// Records `pid` as the supervisor of `namespace` (atomically: a reader
/// sees the old pid or the new one, never half a file).
pub fn write_supervisor_pid(namespace: &str, pid: u32) -> io::Result<()> {
    let path = create_run_dir(namespace)?.join("supervisor.pid");
    let tmp = path.with_extension(format!("pid.{}", std::process::id()));
    std::fs::write(&tmp, format!("{pid}\n"))?;
    std::fs::rename(tmp, path)
}

/// The supervisor pid the launcher recorded, if any (none when the run
/// root is refused: the driver then obeys nobody).
pub fn read_supervisor_pid(namespace: &str) -> Option<u32> {
    std::fs::read_to_string(supervisor_pid_path(namespace).ok()?)
        .ok()?
        .trim()
        .parse()
        .ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xdg_runtime_dir_is_used_when_absolute_and_ignored_otherwise() {
        assert_eq!(
            choose_root(Some(OsStr::new("/run/user/1000")), 1000),
            RootChoice::Xdg {
                runtime_dir: "/run/user/1000".into(),
                root: "/run/user/1000/horton".into()
            }
        );
        for bad in [None, Some(""), Some("relative/dir")] {
            assert_eq!(
                choose_root(bad.map(OsStr::new), 1000).root(),
                Path::new("/tmp/horton-run-1000"),
                "{bad:?}"
            );
        }
    }

    fn facts(owner_uid: u32, mode: u32) -> DirFacts {
        DirFacts {
            is_symlink: false,
            is_dir: true,
            owner_uid,
            mode,
        }
    }

    #[test]
    fn only_a_0700_directory_of_the_user_is_private() {
        let p = Path::new("/tmp/horton-run-1000");
        assert_eq!(not_private(p, facts(1000, 0o700), 1000), None);
        assert!(
            not_private(p, facts(1001, 0o700), 1000)
                .unwrap()
                .contains("belongs to uid 1001")
        );
        assert!(
            not_private(p, facts(1000, 0o750), 1000)
                .unwrap()
                .contains("mode 0750")
        );
        assert!(not_private(p, facts(1000, 0o701), 1000).is_some());
        let link = DirFacts {
            is_symlink: true,
            ..facts(1000, 0o777)
        };
        assert!(
            not_private(p, link, 1000)
                .unwrap()
                .contains("symbolic link")
        );
        let file = DirFacts {
            is_dir: false,
            ..facts(1000, 0o600)
        };
        assert!(
            not_private(p, file, 1000)
                .unwrap()
                .contains("not a directory")
        );
    }

    #[test]
    fn a_directory_open_to_others_is_refused_on_disk() {
        let base =
            std::env::temp_dir().join(format!("horton-run-state-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        std::fs::create_dir_all(&base).unwrap();
        let dir = base.join("root");
        private_dir(&dir, current_uid()).unwrap();
        assert_eq!(DirFacts::of(&dir).unwrap().mode, 0o700);
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o755)).unwrap();
        let err = private_dir(&dir, current_uid()).unwrap_err();
        assert!(err.to_string().contains("mode 0755"), "{err}");
        let link = base.join("link");
        std::os::unix::fs::symlink(&dir, &link).unwrap();
        let err = private_dir(&link, current_uid()).unwrap_err();
        assert!(err.to_string().contains("symbolic link"), "{err}");
        std::fs::remove_dir_all(&base).unwrap();
    }

    #[test]
    fn namespaces_that_would_leave_the_root_are_refused() {
        for ns in ["", "a/b", "..", "."] {
            let err = run_dir(ns).unwrap_err();
            assert_eq!(err.kind(), io::ErrorKind::InvalidInput, "{ns:?}");
        }
    }
}
