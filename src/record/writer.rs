//! The flight recorder: one MCAP writer on its own OS thread, fed through a bounded queue.
//!
//! - [`Recorder::log`] / [`RecordSink::log`] never block: a full queue drops the record and
//!   counts it (per kind); the writer notes drops as `/events` warnings when it next flushes.
//! - Chunks are zstd-compressed, built in memory and written whole; the open chunk is closed
//!   and the file flushed at least every `flush_interval_ms`, so a process killed outright
//!   leaves a file readable up to its last complete chunk.
//! - [`Recorder::finish`] writes the summary, index and footer; `Drop` does the same as a
//!   safety net (e.g. while a panic unwinds through the owner). Both wait for the writer
//!   thread to drain the queue (milliseconds), so from async code call them where blocking
//!   is allowed (`spawn_blocking`, or after the runtime's tasks are done).
//!
//! The writer thread measures its flush interval on the OS clock (it is about durability on
//! disk, not flight time); log times are whatever the caller passes (run-clock ns).

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::sync::mpsc::{SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;

use super::config::{RecordConfig, RecordError};
use super::live::LiveSink;
use super::message::{Record, Stamped};
use super::run::{RunInfo, file_safe, utc_compact};
use super::thread::{Cmd, Shared, WriterState, open_writer};
use crate::time::Nanos;

/// What a finished recording contains.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RecordingReport {
    pub path: PathBuf,
    /// Messages written, all topics.
    pub messages: u64,
    pub per_topic: BTreeMap<String, u64>,
    /// Records dropped because the queue was full (or the writer had failed).
    pub dropped: u64,
    /// Drops by record kind (`state`, `scene`, …), only kinds with drops.
    pub dropped_per_kind: BTreeMap<String, u64>,
    /// File size after finishing, bytes.
    pub bytes: u64,
    pub chunks: u32,
    /// Log time of the first and last message written, ns.
    pub first_log_time_ns: Option<Nanos>,
    pub last_log_time_ns: Option<Nanos>,
}

/// A cloneable, `Send` handle for logging from other tasks or threads (planner, links).
#[derive(Clone)]
pub struct RecordSink {
    tx: SyncSender<Cmd>,
    shared: Arc<Shared>,
}

impl RecordSink {
    /// Queue `record` at `log_time_ns` without blocking. Returns false if it was dropped
    /// (queue full, writer failed or finished); drops are counted and reported.
    pub fn log(&self, log_time_ns: Nanos, record: Record) -> bool {
        let kind = record.kind().index();
        if !self.shared.failed.load(Ordering::Relaxed) {
            match self
                .tx
                .try_send(Cmd::Msg(Stamped::new(log_time_ns, record)))
            {
                Ok(()) => return true,
                Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {}
            }
        }
        self.shared.dropped[kind].fetch_add(1, Ordering::Relaxed);
        false
    }

    /// Records dropped so far.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped_total()
    }

    /// True once the writer has hit an error (disk full, …); later records are dropped.
    pub fn failed(&self) -> bool {
        self.shared.failed.load(Ordering::Relaxed)
    }
}

/// An open recording. See the module docs.
pub struct Recorder {
    sink: RecordSink,
    path: PathBuf,
    thread: Option<JoinHandle<Result<RecordingReport, RecordError>>>,
}

impl Recorder {
    /// Start recording into `dir/<UTC start>-<profile>.mcap` (e.g.
    /// `logs/20261213T104512Z-sim-3.mcap`; `-2`, `-3`, … are appended if that exists).
    pub fn create(dir: &Path, run: &RunInfo, config: &RecordConfig) -> Result<Self, RecordError> {
        std::fs::create_dir_all(dir).map_err(|source| RecordError::Create {
            path: dir.to_path_buf(),
            source,
        })?;
        let stem = format!(
            "{}-{}",
            utc_compact(run.start_unix_ns),
            file_safe(&run.profile_name)
        );
        let mut n = 1;
        loop {
            let name = if n == 1 {
                format!("{stem}.mcap")
            } else {
                format!("{stem}-{n}.mcap")
            };
            let path = dir.join(name);
            match OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(file) => return Self::start(path, file, run, config),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && n < 1000 => n += 1,
                Err(source) => return Err(RecordError::Create { path, source }),
            }
        }
    }

    /// Start recording into exactly `path` (created or truncated).
    pub fn create_at(
        path: &Path,
        run: &RunInfo,
        config: &RecordConfig,
    ) -> Result<Self, RecordError> {
        let file = File::create(path).map_err(|source| RecordError::Create {
            path: path.to_path_buf(),
            source,
        })?;
        Self::start(path.to_path_buf(), file, run, config)
    }

    fn start(
        path: PathBuf,
        file: File,
        run: &RunInfo,
        config: &RecordConfig,
    ) -> Result<Self, RecordError> {
        let mcap_err = |source| RecordError::Mcap {
            path: path.clone(),
            source,
        };
        let w = open_writer(file, run, config).map_err(mcap_err)?;
        Self::spawn(path, Some(w), config)
    }

    /// A recorder that writes no file and only feeds its live sinks ([`Self::add_live`]):
    /// a `--no-record` flight watched live. Its [`Self::path`] is empty and its report
    /// counts no messages.
    pub fn live_only(config: &RecordConfig) -> Result<Self, RecordError> {
        Self::spawn(PathBuf::new(), None, config)
    }

    fn spawn(
        path: PathBuf,
        w: Option<super::thread::FileWriter>,
        config: &RecordConfig,
    ) -> Result<Self, RecordError> {
        let (tx, rx) = sync_channel(config.queue_capacity.max(1));
        let shared = Arc::new(Shared::new());
        let state = WriterState::new(path.clone(), w, shared.clone());
        let flush_every = std::time::Duration::from_millis(config.flush_interval_ms.max(1));
        let thread = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || state.run(rx, flush_every))
            .map_err(|source| RecordError::Create {
                path: path.clone(),
                source,
            })?;
        Ok(Self {
            sink: RecordSink { tx, shared },
            path,
            thread: Some(thread),
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Queue a record; never blocks (see [`RecordSink::log`]).
    pub fn log(&self, log_time_ns: Nanos, record: Record) -> bool {
        self.sink.log(log_time_ns, record)
    }

    /// A handle for logging from elsewhere; records it sends after [`Self::finish`] are dropped.
    pub fn sink(&self) -> RecordSink {
        self.sink.clone()
    }

    /// Records dropped so far.
    pub fn dropped(&self) -> u64 {
        self.sink.dropped()
    }

    /// True once the writer has hit an error; later records are dropped.
    pub fn failed(&self) -> bool {
        self.sink.failed()
    }

    /// Feed every record from now on to `sink` too (a live view: Foxglove WebSocket, Zenoh;
    /// see [`super::live`]). Blocks until the command is queued (milliseconds).
    pub fn add_live(&self, sink: Box<dyn LiveSink>) {
        let _ = self.sink.tx.send(Cmd::AddLive(sink));
    }

    /// Make the writer fail as on a write error (test-only fault injection,
    /// `CFSWARM_INJECT_FAULT=recorder-error@…`). Blocks until the command is queued.
    pub fn inject_failure(&self) {
        let _ = self.sink.tx.send(Cmd::InjectFailure);
    }

    /// Write everything queued, then the summary, index and footer; wait for the writer.
    pub fn finish(mut self) -> Result<RecordingReport, RecordError> {
        self.finish_inner()
    }

    fn finish_inner(&mut self) -> Result<RecordingReport, RecordError> {
        let Some(thread) = self.thread.take() else {
            return Err(RecordError::WriterPanicked {
                path: self.path.clone(),
            });
        };
        // A blocking send: the writer drains the queue, so this waits at most for the
        // records already queued. It fails only if the writer thread is gone.
        let _ = self.sink.tx.send(Cmd::Finish);
        match thread.join() {
            Ok(r) => r,
            Err(_) => Err(RecordError::WriterPanicked {
                path: self.path.clone(),
            }),
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if self.thread.is_some() {
            let _ = self.finish_inner();
        }
    }
}
