//! The writer thread behind [`super::Recorder`]: receives records from the bounded queue,
//! registers schemas and channels on first use, writes JSON messages into zstd chunks,
//! closes the chunk and flushes the file every `flush_interval_ms` (OS clock: durability,
//! not flight time), notes drops on `/events`, and finishes the file (summary, index,
//! footer) when told to or when every sender is gone.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};

use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, McapResult, WriteOptions, Writer};

use super::config::{Compression, RecordConfig, RecordError};
use super::foxglove::LogLevel;
use super::live::{LiveMessage, LiveSink};
use super::message::{EventKind, Kind, Record, Stamped};
use super::run::{END_METADATA, RUN_METADATA, RunInfo};
use super::writer::RecordingReport;
use crate::time::Nanos;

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

// The message is the channel's payload: boxing it would allocate once per record.
#[allow(clippy::large_enum_variant)]
pub(super) enum Cmd {
    Msg(Stamped),
    /// Start feeding a live sink (see [`super::live`]).
    AddLive(Box<dyn LiveSink>),
    /// Fail as on a write error (test-only fault injection).
    InjectFailure,
    Finish,
}

pub(super) struct Shared {
    pub(super) dropped: [AtomicU64; 18],
    pub(super) failed: AtomicBool,
}

impl Shared {
    pub(super) fn new() -> Self {
        Self {
            dropped: Default::default(),
            failed: AtomicBool::new(false),
        }
    }

    pub(super) fn dropped_total(&self) -> u64 {
        self.dropped.iter().map(|d| d.load(Ordering::Relaxed)).sum()
    }
}

pub(super) type FileWriter = Writer<BufWriter<File>>;

/// Open the MCAP writer on `file`: options from `config`, then the run metadata and the
/// profile attachment, flushed so they reach the disk before any flight data.
pub(super) fn open_writer(
    file: File,
    run: &RunInfo,
    config: &RecordConfig,
) -> McapResult<FileWriter> {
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
    let mut w = options.create(BufWriter::new(file))?;
    w.write_metadata(&Metadata {
        name: RUN_METADATA.into(),
        metadata: run.to_metadata(),
    })?;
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
        })?;
    }
    // The header, run metadata and profile reach the disk before any flight data.
    w.flush()?;

    Ok(w)
}

pub(super) struct WriterState {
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
    live: Vec<Box<dyn LiveSink>>,
}

impl WriterState {
    /// `writer` is `None` for a live-only recorder ([`super::Recorder::live_only`]).
    pub(super) fn new(path: PathBuf, writer: Option<FileWriter>, shared: Arc<Shared>) -> Self {
        Self {
            path,
            writer,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            per_topic: BTreeMap::new(),
            messages: 0,
            first: None,
            last: None,
            drops_reported: 0,
            error: None,
            shared,
            live: Vec::new(),
        }
    }

    pub(super) fn run(
        mut self,
        rx: Receiver<Cmd>,
        flush_every: std::time::Duration,
    ) -> Result<RecordingReport, RecordError> {
        let mut last_flush = std::time::Instant::now();
        loop {
            let wait = flush_every.saturating_sub(last_flush.elapsed());
            match rx.recv_timeout(wait) {
                Ok(Cmd::Msg(m)) => self.write(&m),
                Ok(Cmd::AddLive(sink)) => self.live.push(sink),
                Ok(Cmd::InjectFailure) => {
                    let path = self.path.clone();
                    self.fail(RecordError::Injected { path });
                }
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
        if self.error.is_some() && self.live.is_empty() {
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
        let kind = m.record.kind();
        let live = LiveMessage {
            topic: &topic,
            kind,
            log_time_ns: m.log_time_ns,
            json: &data,
        };
        for sink in &mut self.live {
            sink.publish(&live);
        }
        if self.error.is_some() {
            self.shared.dropped[kind.index()].fetch_add(1, Ordering::Relaxed);
            return;
        }
        let Some(w) = self.writer.as_mut() else {
            return;
        };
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
        for sink in &mut self.live {
            sink.finish();
        }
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
