//! Errors that stop reading or writing a log. Damage inside a log is not an
//! error: the reader reports it as an entry and goes on.

/// A log cannot be read or written.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("I/O error: {0}")]
    Io(#[from] std::io::Error),
    /// The file is shorter than the preamble (a writer died while creating it).
    #[error(
        "the log ends inside its {}-byte preamble ({len} bytes)",
        crate::PREAMBLE_LEN
    )]
    TruncatedPreamble { len: usize },
    #[error(
        "not a Horton log (it starts with \"{}\", not \"{}\")",
        found.escape_ascii(),
        crate::FILE_MAGIC.escape_ascii()
    )]
    NotAHortonLog { found: Vec<u8> },
    #[error(
        "log format version {found} is not supported (this build reads version {})",
        crate::FORMAT_VERSION
    )]
    UnsupportedVersion { found: u32 },
    #[error("cannot encode a record: {0}")]
    Encode(String),
    #[error(
        "a record of {len} bytes is larger than the format allows ({} bytes)",
        crate::MAX_PAYLOAD_BYTES
    )]
    RecordTooLarge { len: usize },
}
