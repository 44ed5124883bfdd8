//! The stack's configuration: one TOML file, read through serde with unknown
//! keys refused. Every error names the file and the key (and the wire, for an
//! SMA model); non-finite numbers are refused (TOML accepts `nan` and `inf`).

mod domain;
mod error;
mod schema;
mod validate;

pub use error::ConfigError;
pub use schema::*;

use std::path::{Path, PathBuf};

/// The default config file, relative to the repository root.
pub const DEFAULT_CONFIG_PATH: &str = "config/horton.toml";
/// The environment variable through which the launcher passes the config path.
pub const CONFIG_ENV: &str = "HORTON_CONFIG";
/// The environment variable through which the launcher passes the namespace.
pub const NAMESPACE_ENV: &str = "HORTON_NS";

/// Reads, parses and validates the config file at `path`.
pub fn load(path: &Path) -> Result<Config, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Io {
        file: path.to_path_buf(),
        message: e.to_string(),
    })?;
    parse(&text, path)
}

/// Parses and validates config text; `file` is only used in error messages.
pub fn parse(text: &str, file: &Path) -> Result<Config, ConfigError> {
    let file = file.to_path_buf();
    // Refuse nan and inf first, wherever they are, with the key that holds them.
    let raw: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| ConfigError::Syntax {
            file: file.clone(),
            line: line_of(text, e.span()),
            message: e.message().to_string(),
        })?;
    validate::refuse_non_finite(&raw, &file)?;

    let deserializer = toml::Deserializer::parse(text).map_err(|e| ConfigError::Syntax {
        file: file.clone(),
        line: line_of(text, e.span()),
        message: e.message().to_string(),
    })?;
    let config: Config = serde_path_to_error::deserialize(deserializer).map_err(|e| {
        let key = key_of(&e.path().to_string(), e.inner().message());
        ConfigError::Key {
            file: file.clone(),
            line: line_of(text, e.inner().span()),
            key,
            message: e.inner().message().to_string(),
        }
    })?;
    validate::check(&config, &file)?;
    Ok(config)
}

/// What a service starts from: its config, where it came from, and the
/// namespace to join.
#[derive(Debug, Clone)]
pub struct ServiceConfig {
    pub path: PathBuf,
    pub config: Config,
    pub namespace: String,
}

/// Loads the config a service was given (`--config`, else `$HORTON_CONFIG`,
/// else the default) and resolves its namespace (`$HORTON_NS`, else the config's).
pub fn load_for_service(cli: Option<&Path>) -> Result<ServiceConfig, ConfigError> {
    let path = resolve_path(cli);
    let config = load(&path)?;
    let namespace = resolve_namespace(&config);
    Ok(ServiceConfig {
        path,
        config,
        namespace,
    })
}

/// Where a config comes from: `--config`, else `$HORTON_CONFIG`, else the default.
pub fn resolve_path(cli: Option<&Path>) -> PathBuf {
    if let Some(p) = cli {
        return p.to_path_buf();
    }
    match std::env::var_os(CONFIG_ENV) {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => PathBuf::from(DEFAULT_CONFIG_PATH),
    }
}

/// The namespace: `$HORTON_NS` when the launcher set it, else the config's.
pub fn resolve_namespace(config: &Config) -> String {
    match std::env::var(NAMESPACE_ENV) {
        Ok(ns) if !ns.is_empty() => ns,
        _ => config.bus.namespace.clone(),
    }
}

impl Config {
    /// The whole config as TOML, e.g. for a log file's header.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a parsed config always serialises")
    }

    /// The index of a limb by name (L1, L2, L3, S1, S2).
    pub fn limb_index(name: &str) -> Option<usize> {
        horton_msgs::LIMB_NAMES.iter().position(|n| *n == name)
    }

    /// The index of a wire by name (L1+, ... S2-).
    pub fn wire_index(name: &str) -> Option<usize> {
        horton_msgs::SMA_NAMES.iter().position(|n| *n == name)
    }
}

fn line_of(text: &str, span: Option<std::ops::Range<usize>>) -> Option<usize> {
    span.map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1)
}

/// The dotted key an error is about: serde names a missing field in its
/// message and the table in the path, so join them.
fn key_of(path: &str, message: &str) -> String {
    let missing = message
        .strip_prefix("missing field `")
        .and_then(|rest| rest.split('`').next());
    match (path, missing) {
        (".", Some(field)) | ("", Some(field)) => field.to_string(),
        (p, Some(field)) => format!("{p}.{field}"),
        (p, None) => p.to_string(),
    }
}
