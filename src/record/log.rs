//! `FlightLog`: a recording read back into typed records, laid out for a review screen:
//! all messages in log-time order, per-topic indices, time lookups, the event list, the run
//! info and profile, and the warnings about anything the file lost.
//!
//! Times are run-clock ns (MCAP log time); `start_ns`/`end_ns` bound the messages.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::foxglove::LogLevel;
use super::message::{EventKind, Record, Stamped};
use super::run::RunInfo;
use super::stats::{FlightStats, StatsConfig};
use super::summary::FlightSummary;
use super::thread::parse_drop_total;
use super::types::{DroneState, PlannerCall, Separation, Target};
use crate::time::Nanos;

/// An attachment stored in the file (the profile, normally).
#[derive(Clone, Debug, PartialEq)]
pub struct Attachment {
    pub name: String,
    pub media_type: String,
    pub log_time_ns: Nanos,
    pub create_time_ns: u64,
    pub data: Vec<u8>,
}

/// One `/events` entry.
#[derive(Clone, Debug, PartialEq)]
pub struct EventEntry {
    pub t_ns: Nanos,
    pub level: LogLevel,
    /// Our category, if the `name` is one of ours.
    pub kind: Option<EventKind>,
    pub name: String,
    pub message: String,
}

pub(super) struct LogParts {
    pub path: PathBuf,
    pub run: RunInfo,
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    pub attachments: Vec<Attachment>,
    pub messages: Vec<Stamped>,
    pub warnings: Vec<String>,
    pub complete: bool,
    pub file_bytes: u64,
    pub recorder_dropped: Option<u64>,
}

/// A recording read back. See the module docs.
#[derive(Clone, Debug)]
pub struct FlightLog {
    path: PathBuf,
    run: RunInfo,
    metadata: Vec<(String, BTreeMap<String, String>)>,
    attachments: Vec<Attachment>,
    messages: Vec<Stamped>,
    /// Indices into `messages` in the order they were stored, when that is not time order.
    file_order: Option<Vec<u32>>,
    by_topic: BTreeMap<String, Vec<u32>>,
    warnings: Vec<String>,
    complete: bool,
    file_bytes: u64,
    dropped: u64,
}

impl FlightLog {
    pub(super) fn from_parts(p: LogParts) -> Self {
        let mut messages = p.messages;
        let in_order = messages
            .windows(2)
            .all(|w| w[0].log_time_ns <= w[1].log_time_ns);
        let file_order = if in_order {
            None
        } else {
            let mut idx: Vec<u32> = (0..messages.len() as u32).collect();
            idx.sort_by_key(|&i| messages[i as usize].log_time_ns);
            // idx[k] = file position of the k-th message in time order; invert it.
            let mut inverse = vec![0u32; idx.len()];
            for (k, &i) in idx.iter().enumerate() {
                inverse[i as usize] = k as u32;
            }
            let mut slots: Vec<Option<Stamped>> = messages.into_iter().map(Some).collect();
            messages = idx
                .iter()
                .filter_map(|&i| slots[i as usize].take())
                .collect();
            Some(inverse)
        };
        let mut by_topic: BTreeMap<String, Vec<u32>> = BTreeMap::new();
        for (i, m) in messages.iter().enumerate() {
            by_topic.entry(m.record.topic()).or_default().push(i as u32);
        }
        let dropped = p.recorder_dropped.unwrap_or_else(|| {
            messages
                .iter()
                .filter_map(|m| match &m.record {
                    Record::Event(l) if l.name == EventKind::Recorder.as_str() => {
                        parse_drop_total(&l.message)
                    }
                    _ => None,
                })
                .max()
                .unwrap_or(0)
        });
        Self {
            path: p.path,
            run: p.run,
            metadata: p.metadata,
            attachments: p.attachments,
            messages,
            file_order,
            by_topic,
            warnings: p.warnings,
            complete: p.complete,
            file_bytes: p.file_bytes,
            dropped,
        }
    }

    /// A log of records that came live rather than from a file (`cfswarm watch`):
    /// `complete` once the flight is over.
    pub fn live(
        path: PathBuf,
        run: RunInfo,
        messages: Vec<Stamped>,
        warnings: Vec<String>,
        complete: bool,
    ) -> Self {
        Self::from_parts(LogParts {
            path,
            run,
            metadata: Vec::new(),
            attachments: Vec::new(),
            messages,
            warnings,
            complete,
            file_bytes: 0,
            recorder_dropped: None,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The run as stored in the file's metadata (empty fields if it had none).
    pub fn run(&self) -> &RunInfo {
        &self.run
    }

    /// What the file lost (truncation, corrupt chunks, undecodable messages); empty if none.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// True if the file ended with its footer and closing magic.
    pub fn is_complete(&self) -> bool {
        self.complete
    }

    pub fn file_bytes(&self) -> u64 {
        self.file_bytes
    }

    /// Records the recorder dropped (from its final metadata, or its drop warnings).
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    pub fn metadata(&self) -> &[(String, BTreeMap<String, String>)] {
        &self.metadata
    }

    pub fn attachments(&self) -> &[Attachment] {
        &self.attachments
    }

    /// The profile's TOML text, if it was attached.
    pub fn profile_text(&self) -> Option<&str> {
        (!self.run.profile_text.is_empty()).then_some(self.run.profile_text.as_str())
    }

    /// Every message, in log-time order (ties keep file order).
    pub fn messages(&self) -> &[Stamped] {
        &self.messages
    }

    /// Every message in the order it was stored (the order the console logged it).
    pub fn in_file_order(&self) -> Box<dyn Iterator<Item = &Stamped> + '_> {
        match &self.file_order {
            None => Box::new(self.messages.iter()),
            Some(order) => Box::new(order.iter().map(|&i| &self.messages[i as usize])),
        }
    }

    /// Topics and their message counts.
    pub fn topics(&self) -> impl Iterator<Item = (&str, usize)> {
        self.by_topic.iter().map(|(t, v)| (t.as_str(), v.len()))
    }

    /// The messages of one topic, in log-time order.
    pub fn topic<'a>(&'a self, topic: &str) -> impl Iterator<Item = &'a Stamped> + use<'a> {
        self.by_topic
            .get(topic)
            .map(|v| v.as_slice())
            .unwrap_or(&[])
            .iter()
            .map(|&i| &self.messages[i as usize])
    }

    /// A drone's state estimates with their log times.
    pub fn states<'a>(
        &'a self,
        drone: &str,
    ) -> impl Iterator<Item = (Nanos, &'a DroneState)> + use<'a> {
        self.topic(&format!("/{drone}/state"))
            .filter_map(|m| match &m.record {
                Record::State { msg, .. } => Some((m.log_time_ns, msg)),
                _ => None,
            })
    }

    /// A drone's targets with their log times.
    pub fn targets<'a>(
        &'a self,
        drone: &str,
    ) -> impl Iterator<Item = (Nanos, &'a Target)> + use<'a> {
        self.topic(&format!("/{drone}/target"))
            .filter_map(|m| match &m.record {
                Record::Target { msg, .. } => Some((m.log_time_ns, msg)),
                _ => None,
            })
    }

    /// Every `/separation` message with its log time.
    pub fn separations(&self) -> impl Iterator<Item = (Nanos, &Separation)> {
        self.topic("/separation").filter_map(|m| match &m.record {
            Record::Separation(s) => Some((m.log_time_ns, s)),
            _ => None,
        })
    }

    /// Every planner call with its log time.
    pub fn planner_calls(&self) -> impl Iterator<Item = (Nanos, &PlannerCall)> {
        self.topic("/planner").filter_map(|m| match &m.record {
            Record::Planner(p) => Some((m.log_time_ns, p)),
            _ => None,
        })
    }

    /// Drone names: the run's list, then any others seen in per-drone topics.
    pub fn drones(&self) -> Vec<String> {
        let mut names = self.run.drones.clone();
        for m in &self.messages {
            if let Some(d) = m.record.drone()
                && !m.record.is_radio_link()
                && !names.iter().any(|n| n == d)
            {
                names.push(d.to_string());
            }
        }
        names
    }

    pub fn start_ns(&self) -> Option<Nanos> {
        self.messages.first().map(|m| m.log_time_ns)
    }

    pub fn end_ns(&self) -> Option<Nanos> {
        self.messages.last().map(|m| m.log_time_ns)
    }

    /// Index of the first message at or after `t_ns` (`messages().len()` if none).
    pub fn index_at(&self, t_ns: Nanos) -> usize {
        self.messages.partition_point(|m| m.log_time_ns < t_ns)
    }

    /// Messages with `t0_ns <= log time < t1_ns`.
    pub fn window(&self, t0_ns: Nanos, t1_ns: Nanos) -> &[Stamped] {
        let a = self.index_at(t0_ns);
        let b = self.index_at(t1_ns).max(a);
        &self.messages[a..b]
    }

    /// The last message on `topic` at or before `t_ns` (what a review screen shows at `t_ns`).
    pub fn latest(&self, topic: &str, t_ns: Nanos) -> Option<&Stamped> {
        let idx = self.by_topic.get(topic)?;
        let k = idx.partition_point(|&i| self.messages[i as usize].log_time_ns <= t_ns);
        k.checked_sub(1).map(|k| &self.messages[idx[k] as usize])
    }

    /// Every `/events` entry, in time order.
    pub fn events(&self) -> Vec<EventEntry> {
        self.topic("/events")
            .filter_map(|m| match &m.record {
                Record::Event(l) => Some(EventEntry {
                    t_ns: m.log_time_ns,
                    level: l.level,
                    kind: EventKind::parse(&l.name),
                    name: l.name.clone(),
                    message: l.message.clone(),
                }),
                _ => None,
            })
            .collect()
    }

    /// Alarms and failsafes, in time order.
    pub fn alarms(&self) -> Vec<EventEntry> {
        self.events()
            .into_iter()
            .filter(|e| matches!(e.kind, Some(EventKind::Alarm | EventKind::Failsafe)))
            .collect()
    }

    /// The flight summary with default statistics settings (as the console computes it).
    pub fn summary(&self) -> FlightSummary {
        self.summary_with(StatsConfig::default())
    }

    /// The flight summary: the file's records fed to [`FlightStats`] in stored order.
    pub fn summary_with(&self, config: StatsConfig) -> FlightSummary {
        let mut stats = FlightStats::new(self.run.clone(), config);
        for m in self.in_file_order() {
            stats.observe(m.log_time_ns, &m.record);
        }
        stats.set_dropped(self.dropped);
        stats.summary()
    }

    /// What `cfswarm review FILE --summary` prints: the file's state and the summary.
    pub fn review(&self) -> Review {
        Review {
            path: self.path.display().to_string(),
            complete: self.complete,
            file_bytes: self.file_bytes,
            warnings: self.warnings.clone(),
            summary: self.summary(),
        }
    }
}

/// A review report: the file, its warnings and the flight summary (`--json` serialises it).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Review {
    pub path: String,
    pub complete: bool,
    pub file_bytes: u64,
    pub warnings: Vec<String>,
    pub summary: FlightSummary,
}

impl std::fmt::Display for Review {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} ({} bytes{})",
            self.path,
            self.file_bytes,
            if self.complete { "" } else { ", incomplete" }
        )?;
        for w in &self.warnings {
            writeln!(f, "warning: {w}")?;
        }
        write!(f, "{}", self.summary)
    }
}
