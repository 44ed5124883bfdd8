//! Config errors: each names the file and the key, and the wire for `[[sma]]`.

use std::fmt;
use std::path::PathBuf;

#[derive(Debug, Clone, PartialEq)]
pub enum ConfigError {
    Io {
        file: PathBuf,
        message: String,
    },
    Syntax {
        file: PathBuf,
        line: Option<usize>,
        message: String,
    },
    Key {
        file: PathBuf,
        line: Option<usize>,
        key: String,
        message: String,
    },
}

impl ConfigError {
    /// The dotted key the error is about, if any (e.g. `sma[3].a1`).
    pub fn key(&self) -> Option<&str> {
        match self {
            ConfigError::Key { key, .. } => Some(key),
            _ => None,
        }
    }
}

/// `sma[3]...` names wire 3: say which wire that is.
fn wire_suffix(key: &str) -> String {
    let index = key
        .strip_prefix("sma[")
        .and_then(|rest| rest.split(']').next())
        .and_then(|i| i.parse::<usize>().ok());
    match index {
        Some(i) if i < horton_msgs::SMA_COUNT => format!(" (wire {})", horton_msgs::SMA_NAMES[i]),
        _ => String::new(),
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let at = |line: &Option<usize>| line.map(|l| format!(":{l}")).unwrap_or_default();
        match self {
            ConfigError::Io { file, message } => {
                write!(f, "{}: cannot read config: {message}", file.display())
            }
            ConfigError::Syntax {
                file,
                line,
                message,
            } => {
                write!(
                    f,
                    "{}{}: TOML syntax error: {}",
                    file.display(),
                    at(line),
                    message.trim()
                )
            }
            ConfigError::Key {
                file,
                line,
                key,
                message,
            } => write!(
                f,
                "{}{}: key `{key}`{}: {}",
                file.display(),
                at(line),
                wire_suffix(key),
                message.trim()
            ),
        }
    }
}

impl std::error::Error for ConfigError {}
