//! # Flight recording and reading: MCAP logs, summaries, CSV export
//!
//! Owns the on-disk record of a flight and everything derived from it; flies nothing.
//!
//! - Writing: the console builds [`Record`]s (plain serde types, builders in [`scene`]) and
//!   hands them to a [`Recorder`] (one MCAP writer on its own OS thread, bounded queue, drops
//!   counted, never blocks) — usually through a [`Logbook`], which also feeds the live
//!   [`FlightStats`]. [`Recorder::add_live`] feeds the same encoded messages to a
//!   [`LiveSink`] (a live Foxglove or Zenoh view) as they are written.
//! - Reading: [`open`] returns a [`FlightLog`] (typed records in log-time order, per-topic
//!   access, events, warnings about anything a damaged file lost); [`FlightLog::summary`]
//!   and [`export_csv`] serve `cfswarm review`.
//!
//! File: `<dir>/<UTC start>-<profile>.mcap`, zstd chunks, JSON messages with a JSON Schema
//! per channel (`foxglove.*` names for the well-known types), the run's metadata
//! (`cfswarm.run`) and the profile as an attachment.
//!
//! Units and frames: SI and radians; world frame x forward, y left, z up. Times: MCAP
//! log time = publish time = ns on the run clock ([`crate::time::RunClock`], 0 at the run's
//! start); message `timestamp`s are the same instant as `{sec, nsec}`; the run's Unix start
//! is in the metadata.
//!
//! Topics (see [`Kind`]): per drone `/<name>/state`, `/setpoint`, `/target`, `/link`,
//! `/status`, `/console`, `/plan` (`foxglove.PosesInFrame`); fleet `/planner`,
//! `/separation`, `/scene` (`foxglove.SceneUpdate`), `/tf` (`foxglove.FrameTransforms`),
//! `/events` (`foxglove.Log`), `/ladder`.

mod config;
mod csv;
mod drone_stats;
pub mod foxglove;
pub mod foxglove_ws;
mod kind;
pub mod live;
mod log;
mod logbook;
mod message;
mod reader;
mod run;
pub mod scene;
mod stats;
mod summary;
pub mod synthetic;
mod thread;
pub mod types;
mod untrusted;
mod writer;

pub use config::{Compression, RecordConfig, RecordError};
pub use csv::{csv_name, export_csv};
pub use live::{LiveMessage, LiveSink};
pub use log::{Attachment, EventEntry, FlightLog, Review};
pub use logbook::Logbook;
pub use message::{EventKind, Kind, Record, Stamped};
pub use reader::{open, read_bytes};
pub use run::{END_METADATA, RUN_METADATA, RunInfo, utc_compact, utc_iso};
pub use stats::{FlightStats, StatsConfig};
pub use summary::{
    DroneSummary, EventNote, FlightSummary, LinkSummary, PlannerSummary, SegmentSummary,
    SeparationSummary,
};
pub use writer::{RecordSink, Recorder, RecordingReport};
