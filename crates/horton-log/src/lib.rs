//! The Horton log: every sample of the stack's topics with its receive time,
//! in one append-only file that survives its writer being killed.
//!
//! Pure: works on `impl Read` / `impl Write` and touches no files, clocks or
//! processes, except [`export_csv`], which creates the CSV files.
//!
//! # File format, version 1
//!
//! All integers are little-endian. A file is a 12-byte preamble followed by
//! records, back to back. The first record is a session record (the config
//! and who wrote the file); each writer that later appends to the file writes
//! another session record first, so a reader sees where recording stopped.
//!
//! ## Preamble (bytes 0..12)
//!
//! | offset | size | type      | content                         |
//! |-------:|-----:|-----------|---------------------------------|
//! | 0      | 8    | `[u8; 8]` | magic `HORTNLOG` ([`FILE_MAGIC`]) |
//! | 8      | 4    | `u32`     | format version ([`FORMAT_VERSION`]) |
//!
//! ## Record frame
//!
//! | offset | size | type      | content                                         |
//! |-------:|-----:|-----------|-------------------------------------------------|
//! | +0     | 4    | `[u8; 4]` | magic `HREC` ([`RECORD_MAGIC`])                   |
//! | +4     | 4    | `u32`     | payload length N (at most [`MAX_PAYLOAD_BYTES`]) |
//! | +8     | 4    | `u32`     | CRC-32/ISO-HDLC (zlib's) of bytes +4..+8 and the payload |
//! | +12    | N    |           | payload                                          |
//!
//! ## Payload
//!
//! | offset | size | type  | content |
//! |-------:|-----:|-------|---------|
//! | 0      | 1    | `u8`  | topic id: 0 session, 1 sensor, 2 setpoint, 3 pose_cmd, 4 safe_cmd, 5 driver_stats, 6 supervisor_state |
//! | 1      | 8    | `u64` | time, CLOCK_MONOTONIC ns: the receive time of a sample, the start of a session |
//! | 9      |      |       | body, bincode 2 with fixed-width little-endian integers: each field in order, `f32` as IEEE 754, fixed arrays without a length, a string as a `u64` byte count and UTF-8 |
//!
//! The bodies hold every field of the sample types in `horton-msgs` except
//! their `_pad` fields (read back as 0). Offsets within the payload:
//!
//! | topic (N) | fields |
//! |-----------|--------|
//! | sensor (101) | 9 `seq` u64, 17 `stamp_ns` u64, 25 `mcu_time_us` u64, 33 `temperature_c` [f32; 10], 73 `angle_deg` [f32; 5], 93 `valid` u32, 97 `mcu_seq` u32 |
//! | setpoint (45) | 9 `seq` u64, 17 `stamp_ns` u64, 25 `angle_deg` [f32; 5] |
//! | pose_cmd (73) | 9 `seq` u64, 17 `stamp_ns` u64, 25 `sensor_seq` u64, 33 `duty` [f32; 10] |
//! | safe_cmd (161) | 9 `seq` u64, 17 `stamp_ns` u64, 25 `sensor_seq` u64, 33 `duty` [f32; 10], 73 `u_max` [f32; 10], 113 `requested` [f32; 10], 153 `limited` u32, 157 `faults` u32 |
//! | driver_stats (125) | 9 `seq`, 17 `stamp_ns`, 25 `window_cycles`, 33 `latency_p50_ns`, 41 `latency_p99_ns`, 49 `latency_p999_ns`, 57 `latency_max_ns`, 65 `cycles_total`, 73 `missed_total`, 81 `frames_ok_total`, 89 `bad_crc_total`, 97 `malformed_total`, 105 `dropped_bytes_total`, 113 `keepalive_total` (all u64), 121 `link_up` u32 |
//! | supervisor_state (241) | 9 `seq` u64, 17 `stamp_ns` u64, 25 `sensor_seq` u64, 33 `residual_c` [f32; 10], 73 `envelope_lo_c` [f32; 10], 113 `envelope_hi_c` [f32; 10], 153 `bound_temp_c` [f32; 10], 193 `u_max` [f32; 10], 233 `suspect` u32, 237 `distrusted` u32 |
//! | session (variable) | 9 `start_unix_ns` u64, 17 `pid` u32, 21 `namespace` string, then `writer` string, then `config_toml` string |
//!
//! ## Damage and appending
//!
//! A killed writer leaves at most one unfinished record at the end: readers
//! report it as a truncated tail ([`Entry::TruncatedTail`]) and keep every
//! record before it. A record whose checksum fails elsewhere is reported with
//! its offset ([`Entry::Damaged`]) and reading resumes at the next magic whose
//! record checks out. A writer that appends first truncates the file to the
//! end of its last whole record ([`plan_append`]), then writes its session
//! record ([`LogWriter::resume`]).
//!
//! Topic id 6 (supervisor_state) is an addition: files without it read as
//! before, and older readers report its records as damage they skip.
//!
//! Any change to these layouts bumps [`FORMAT_VERSION`]; readers refuse other
//! versions and writers never append to them.

mod codec;
mod csv;
mod error;
mod export;
mod frame;
mod gaps;
mod reader;
mod record;
mod summary;
mod writer;

pub use csv::{csv_columns, csv_file_name, write_csv_header, write_csv_row};
pub use error::LogError;
pub use export::{ExportSummary, export_csv, export_csv_with};
pub use frame::{Damage, FRAME_HEADER_LEN, RECORD_MAGIC};
pub use gaps::{GapCounter, SeqEvent, SeqStats, SeqTracker};
pub use reader::{Entry, LogReader};
pub use record::{
    PerTopic, RECORDED_TOPICS, Record, RecordedSafeCommand, Sample, Session, TOPICS, topic_index,
};
pub use summary::{AppendPlan, DamagedSpan, SessionMark, Summary, plan_append, summarize};
pub use writer::LogWriter;

/// The first eight bytes of a log file.
pub const FILE_MAGIC: [u8; 8] = *b"HORTNLOG";
/// The version of the layouts documented above.
pub const FORMAT_VERSION: u32 = 1;
/// Magic and format version.
pub const PREAMBLE_LEN: usize = 12;
/// The largest payload a record may have (a session's config text is the
/// largest thing written); a larger length field is damage.
pub const MAX_PAYLOAD_BYTES: usize = 1 << 20;
