//! Recorder settings (profile section `[record]`) and the module's error type.
//!
//! Units: sizes in KiB, intervals in ms, queue capacity in records.

use std::path::PathBuf;

use serde::Deserialize;

use crate::config::{ConfigProblem, check_range};

/// Chunk compression.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Compression {
    #[default]
    Zstd,
    Lz4,
    None,
}

/// How flights are recorded. Profile section `[record]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RecordConfig {
    /// Record every flight (default true).
    pub enabled: bool,
    /// Directory for `<UTC time>-<profile>.mcap` files (default `logs`).
    pub dir: PathBuf,
    /// Records queued between the console and the writer thread before new ones are dropped
    /// (default 16384: about 8 s of a 10-drone flight at 100 Hz state and setpoints).
    pub queue_capacity: usize,
    /// Target uncompressed chunk size, KiB (default 1024).
    pub chunk_size_kib: u64,
    /// Close the open chunk and flush the file at least this often, ms (default 1000): a
    /// flight killed outright loses at most about this much.
    pub flush_interval_ms: u64,
    /// Chunk compression (default zstd).
    pub compression: Compression,
    /// Also serve every flight live over the Foxglove WebSocket protocol on this address
    /// (`HOST:PORT`, e.g. "127.0.0.1:8765"; default: off, see `cfswarm fly --foxglove`).
    pub foxglove: Option<String>,
}

impl Default for RecordConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            dir: PathBuf::from("logs"),
            queue_capacity: 16_384,
            chunk_size_kib: 1024,
            flush_interval_ms: 1000,
            compression: Compression::Zstd,
            foxglove: None,
        }
    }
}

impl RecordConfig {
    /// Range checks, reported under `prefix` (e.g. `record`).
    pub fn validate(&self, prefix: &str, problems: &mut Vec<ConfigProblem>) {
        if self.dir.as_os_str().is_empty() {
            problems.push(ConfigProblem::new(
                format!("{prefix}.dir"),
                "is empty; give a directory for the recordings (e.g. \"logs\")",
            ));
        }
        check_range(
            problems,
            &format!("{prefix}.queue_capacity"),
            self.queue_capacity as f64,
            16.0,
            1_000_000.0,
            "records",
        );
        check_range(
            problems,
            &format!("{prefix}.chunk_size_kib"),
            self.chunk_size_kib as f64,
            4.0,
            65_536.0,
            "KiB",
        );
        check_range(
            problems,
            &format!("{prefix}.flush_interval_ms"),
            self.flush_interval_ms as f64,
            50.0,
            10_000.0,
            "ms",
        );
        if let Some(addr) = &self.foxglove
            && let Err(e) = super::foxglove_ws::parse_addr(addr)
        {
            problems.push(ConfigProblem::new(
                format!("{prefix}.foxglove"),
                e.to_string(),
            ));
        }
    }
}

/// Broken plumbing or bad input while recording or reading a flight.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{path}: no such file")]
    Missing { path: PathBuf },
    #[error("{path} is empty (0 bytes), not an MCAP file")]
    Empty { path: PathBuf },
    #[error("{path} is not an MCAP file (bad magic)")]
    NotMcap { path: PathBuf },
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot create recording {path}: {source}")]
    Create {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("recording {path}: {source}")]
    Mcap {
        path: PathBuf,
        source: mcap::McapError,
    },
    #[error("recording {path}: cannot encode a {topic} message: {reason}")]
    Encode {
        path: PathBuf,
        topic: String,
        reason: String,
    },
    #[error("recording {path}: injected write failure (a test of the recorder-error exit path)")]
    Injected { path: PathBuf },
    #[error("recording {path}: the writer thread panicked; the file may lack its summary")]
    WriterPanicked { path: PathBuf },
    #[error("cannot write CSV {path}: {source}")]
    Csv {
        path: PathBuf,
        source: std::io::Error,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_name_their_key() {
        let mut p = Vec::new();
        RecordConfig::default().validate("record", &mut p);
        assert!(p.is_empty(), "{p:?}");
        let bad: RecordConfig =
            toml::from_str("flush_interval_ms = 0\nqueue_capacity = 2\ndir = \"\"").unwrap();
        bad.validate("record", &mut p);
        let keys: Vec<&str> = p.iter().map(|x| x.key.as_str()).collect();
        assert_eq!(
            keys,
            [
                "record.dir",
                "record.queue_capacity",
                "record.flush_interval_ms"
            ]
        );
        assert!(toml::from_str::<RecordConfig>("chunk = 1").is_err());
        let c: RecordConfig = toml::from_str("compression = \"lz4\"").unwrap();
        assert_eq!(c.compression, Compression::Lz4);
    }
}
