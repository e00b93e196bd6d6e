//! The flight recorder: one MCAP writer on its own OS thread, fed through a bounded queue.
//!
//! - [`Recorder::log`] / [`RecordSink::log`] never block: a full queue drops the record and
//!   counts it (per kind); the writer notes drops as `/events` warnings when it next flushes.
//! - Chunks are zstd-compressed, built in memory and written whole; the open chunk is closed
//!   and the file flushed at least every `flush_interval_ms`, so a process killed outright
//!   leaves a file readable up to its last complete chunk.
//! - [`Recorder::finish`] writes the summary, index and footer; `Drop` does the same as a
//!   safety net (e.g. while a panic unwinds through the owner).
//!
//! The writer thread measures its flush interval on the OS clock (it is about durability on
//! disk, not flight time); log times are whatever the caller passes (run-clock ns).

use std::collections::{BTreeMap, HashMap};
use std::fs::{File, OpenOptions};
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;

use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, WriteOptions, Writer};

use super::config::{Compression, RecordConfig, RecordError};
use super::foxglove::LogLevel;
use super::message::{EventKind, Kind, Record, Stamped};
use super::run::{END_METADATA, RUN_METADATA, RunInfo, file_safe, utc_compact};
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

/// The `/events` text noting drops (the reader parses the total back with
/// [`parse_drop_total`] when the file has no final metadata).
pub(super) fn drop_event_text(new: u64, total: u64) -> String {
    format!("recorder queue full: {new} records dropped since the last report ({total} in total)")
}

/// The running total in a [`drop_event_text`].
pub(super) fn parse_drop_total(text: &str) -> Option<u64> {
    let (_, rest) = text.rsplit_once('(')?;
    rest.strip_suffix(" in total)")?.parse().ok()
}

enum Cmd {
    Msg(Stamped),
    Finish,
}

struct Shared {
    dropped: [AtomicU64; 14],
    failed: AtomicBool,
}

impl Shared {
    fn dropped_total(&self) -> u64 {
        self.dropped.iter().map(|d| d.load(Ordering::Relaxed)).sum()
    }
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

type FileWriter = Writer<BufWriter<File>>;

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
        let compression = match config.compression {
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::Lz4 => Some(mcap::Compression::Lz4),
            Compression::None => None,
        };
        let options = WriteOptions::new()
            .compression(compression)
            .chunk_size(Some(config.chunk_size_kib.max(1) * 1024))
            .disable_seeking(true)
            .compression_threads(0)
            .library(format!("cfswarm {}", env!("CARGO_PKG_VERSION")));
        let mut w = options.create(BufWriter::new(file)).map_err(mcap_err)?;
        w.write_metadata(&Metadata {
            name: RUN_METADATA.into(),
            metadata: run.to_metadata(),
        })
        .map_err(mcap_err)?;
        if !run.profile_text.is_empty() {
            let name = if run.profile_file.is_empty() {
                format!("{}.toml", run.profile_name)
            } else {
                run.profile_file.clone()
            };
            w.attach(&Attachment {
                log_time: 0,
                create_time: run.start_unix_ns,
                name,
                media_type: "application/toml".into(),
                data: run.profile_text.as_bytes().into(),
            })
            .map_err(mcap_err)?;
        }
        // The header, run metadata and profile reach the disk before any flight data.
        w.flush().map_err(mcap_err)?;

        let (tx, rx) = sync_channel(config.queue_capacity.max(1));
        let shared = Arc::new(Shared {
            dropped: Default::default(),
            failed: AtomicBool::new(false),
        });
        let state = WriterState {
            path: path.clone(),
            writer: Some(w),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            per_topic: BTreeMap::new(),
            messages: 0,
            first: None,
            last: None,
            drops_reported: 0,
            error: None,
            shared: shared.clone(),
        };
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

struct WriterState {
    path: PathBuf,
    writer: Option<FileWriter>,
    schemas: HashMap<Kind, u16>,
    channels: HashMap<String, (u16, u32)>,
    per_topic: BTreeMap<String, u64>,
    messages: u64,
    first: Option<Nanos>,
    last: Option<Nanos>,
    drops_reported: u64,
    error: Option<RecordError>,
    shared: Arc<Shared>,
}

impl WriterState {
    fn run(
        mut self,
        rx: Receiver<Cmd>,
        flush_every: std::time::Duration,
    ) -> Result<RecordingReport, RecordError> {
        let mut last_flush = std::time::Instant::now();
        loop {
            let wait = flush_every.saturating_sub(last_flush.elapsed());
            match rx.recv_timeout(wait) {
                Ok(Cmd::Msg(m)) => self.write(&m),
                Ok(Cmd::Finish) | Err(RecvTimeoutError::Disconnected) => break,
                Err(RecvTimeoutError::Timeout) => {}
            }
            if last_flush.elapsed() >= flush_every {
                self.report_drops();
                self.flush();
                last_flush = std::time::Instant::now();
            }
        }
        self.finish()
    }

    fn fail(&mut self, e: RecordError) {
        self.shared.failed.store(true, Ordering::Relaxed);
        if self.error.is_none() {
            self.error = Some(e);
        }
    }

    fn mcap(&mut self, r: mcap::McapResult<()>) {
        if let Err(source) = r {
            let path = self.path.clone();
            self.fail(RecordError::Mcap { path, source });
        }
    }

    fn write(&mut self, m: &Stamped) {
        if self.error.is_some() {
            self.shared.dropped[m.record.kind().index()].fetch_add(1, Ordering::Relaxed);
            return;
        }
        let topic = m.record.topic();
        let data = match m.record.to_json() {
            Ok(d) => d,
            Err(e) => {
                let (path, reason) = (self.path.clone(), e.to_string());
                return self.fail(RecordError::Encode {
                    path,
                    topic,
                    reason,
                });
            }
        };
        let Some(w) = self.writer.as_mut() else {
            return;
        };
        let kind = m.record.kind();
        let channel = match self.channels.get_mut(&topic) {
            Some(c) => c,
            None => {
                let schema_id = match self.schemas.get(&kind) {
                    Some(id) => Ok(*id),
                    None if kind == Kind::Other => Ok(0),
                    None => w.add_schema(kind.schema_name(), "jsonschema", &kind.schema_json()),
                };
                let id = schema_id.and_then(|s| {
                    self.schemas.insert(kind, s);
                    w.add_channel(s, &topic, "json", &BTreeMap::new())
                });
                match id {
                    Ok(id) => self.channels.entry(topic.clone()).or_insert((id, 0)),
                    Err(e) => return self.mcap(Err(e)),
                }
            }
        };
        channel.1 = channel.1.wrapping_add(1);
        let header = MessageHeader {
            channel_id: channel.0,
            sequence: channel.1,
            log_time: m.log_time_ns,
            publish_time: m.log_time_ns,
        };
        let r = w.write_to_known_channel(&header, &data);
        if r.is_ok() {
            self.messages += 1;
            *self.per_topic.entry(topic).or_insert(0) += 1;
            self.first.get_or_insert(m.log_time_ns);
            self.last = Some(self.last.map_or(m.log_time_ns, |l| l.max(m.log_time_ns)));
        }
        self.mcap(r);
    }

    /// Note new drops in the file itself, as a warning on `/events`.
    fn report_drops(&mut self) {
        let total = self.shared.dropped_total();
        if total > self.drops_reported {
            let new = total - self.drops_reported;
            self.drops_reported = total;
            let t = self.last.unwrap_or(0);
            let text = drop_event_text(new, total);
            self.write(&Stamped::new(
                t,
                Record::event(t, LogLevel::Warning, EventKind::Recorder, None, text),
            ));
        }
    }

    fn flush(&mut self) {
        if self.error.is_none()
            && let Some(w) = self.writer.as_mut()
        {
            let r = w.flush();
            self.mcap(r);
        }
    }

    fn finish(mut self) -> Result<RecordingReport, RecordError> {
        self.report_drops();
        let dropped = self.shared.dropped_total();
        let mut chunks = 0;
        if let Some(mut w) = self.writer.take() {
            if self.error.is_none() {
                let end = BTreeMap::from([
                    ("dropped".to_string(), dropped.to_string()),
                    ("messages".to_string(), self.messages.to_string()),
                ]);
                let r = w.write_metadata(&Metadata {
                    name: END_METADATA.into(),
                    metadata: end,
                });
                self.mcap(r);
            }
            match w.finish() {
                Ok(summary) => chunks = summary.stats.map_or(0, |s| s.chunk_count),
                Err(e) => self.mcap(Err(e)),
            }
            let file = w.into_inner();
            if let Err(e) = file.into_inner().map_err(|e| e.into_error()) {
                let path = self.path.clone();
                self.fail(RecordError::Create { path, source: e });
            }
        }
        if let Some(e) = self.error {
            return Err(e);
        }
        let dropped_per_kind = Kind::TYPED
            .iter()
            .chain([Kind::Other].iter())
            .filter_map(|k| {
                let n = self.shared.dropped[k.index()].load(Ordering::Relaxed);
                (n > 0).then(|| (format!("{k:?}").to_lowercase(), n))
            })
            .collect();
        Ok(RecordingReport {
            bytes: std::fs::metadata(&self.path).map_or(0, |m| m.len()),
            path: self.path,
            messages: self.messages,
            per_topic: self.per_topic,
            dropped,
            dropped_per_kind,
            chunks,
            first_log_time_ns: self.first,
            last_log_time_ns: self.last,
        })
    }
}
