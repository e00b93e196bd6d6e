//! Reading a recording back: [`open`] walks the file record by record, decodes every
//! message into a typed [`Record`], and keeps going as far as the bytes are valid.
//!
//! Robustness: a file cut short (a flight killed outright, a copy taken while recording)
//! yields everything in its complete chunks plus a warning that says where it ends and
//! what is missing; a chunk that fails to decompress or fails its CRC is skipped whole (with
//! a warning) and reading goes on after it. A missing file, an empty file or one without the
//! MCAP magic is an error. Nothing here panics on bad bytes: every length the `mcap` crate
//! would trust is checked first ([`super::untrusted`]), and a chunk or record the crate still
//! fails on costs that chunk or record, with a warning.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use mcap::records::{Record as McapRecord, Statistics, op};

use super::config::RecordError;
use super::log::{Attachment, FlightLog, LogParts};
use super::message::{Record, Stamped};
use super::run::{END_METADATA, RUN_METADATA, RunInfo};
use super::untrusted;

/// Read the recording at `path`.
pub fn open(path: impl AsRef<Path>) -> Result<FlightLog, RecordError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| match source.kind() {
        std::io::ErrorKind::NotFound => RecordError::Missing {
            path: path.to_path_buf(),
        },
        _ => RecordError::Read {
            path: path.to_path_buf(),
            source,
        },
    })?;
    read_bytes(path, &bytes)
}

/// Read a recording already in memory (`path` is only used in messages).
pub fn read_bytes(path: &Path, bytes: &[u8]) -> Result<FlightLog, RecordError> {
    if bytes.is_empty() {
        return Err(RecordError::Empty {
            path: path.to_path_buf(),
        });
    }
    let magic = mcap::MAGIC;
    let head = &bytes[..bytes.len().min(magic.len())];
    if head != &magic[..head.len()] {
        return Err(RecordError::NotMcap {
            path: path.to_path_buf(),
        });
    }
    let mut scan = Scan::default();
    if bytes.len() < magic.len() {
        scan.warnings.push(format!(
            "file ends inside the MCAP magic ({} bytes); nothing recorded",
            bytes.len()
        ));
    } else {
        scan.summary_names(bytes);
        scan.walk(bytes);
    }
    Ok(scan.into_log(path, bytes.len() as u64))
}

#[derive(Default)]
struct Scan {
    schemas: HashMap<u16, String>,
    channels: HashMap<u16, (String, u16, String)>,
    messages: Vec<Stamped>,
    undecoded: BTreeMap<String, (u64, String)>,
    unknown_channel: u64,
    metadata: Vec<(String, BTreeMap<String, String>)>,
    attachments: Vec<Attachment>,
    statistics: Option<Statistics>,
    data_end: bool,
    footer: bool,
    complete: bool,
    warnings: Vec<String>,
}

fn what(opcode: u8) -> &'static str {
    match opcode {
        op::CHUNK => "a chunk",
        op::ATTACHMENT => "an attachment",
        op::METADATA => "a metadata record",
        op::MESSAGE => "a message",
        op::SCHEMA => "a schema",
        op::CHANNEL => "a channel",
        op::FOOTER => "the footer",
        _ => "a record",
    }
}

impl Scan {
    fn walk(&mut self, bytes: &[u8]) {
        let len = bytes.len();
        let mut pos = mcap::MAGIC.len();
        loop {
            let m = self.messages.len();
            if pos == len {
                self.ended_early(pos, m);
                return;
            }
            if self.footer {
                if bytes[pos..].starts_with(mcap::MAGIC) {
                    self.complete = true;
                } else {
                    self.warnings.push(format!(
                        "file ends after the footer at byte {pos} without the closing magic"
                    ));
                }
                return;
            }
            let opcode = bytes[pos];
            let body_len = bytes
                .get(pos + 1..pos + 9)
                .and_then(|b| b.try_into().ok())
                .map(u64::from_le_bytes);
            let end = body_len
                .and_then(|l| usize::try_from(l).ok())
                .and_then(|l| l.checked_add(pos + 9));
            let Some(end) = end.filter(|e| *e <= len) else {
                self.truncated(opcode, pos, len, m);
                return;
            };
            if opcode == 0 || (opcode > op::DATA_END && opcode < 0x80) {
                self.warnings.push(format!(
                    "unexpected record opcode {opcode:#04x} at byte {pos}: the file is corrupt \
                     from here; stopped reading with {m} messages recovered"
                ));
                return;
            }
            let body = &bytes[pos + 9..end];
            match untrusted::parse_record(opcode, body) {
                Ok(McapRecord::Chunk { header, data }) => {
                    self.chunk(pos, &header, data.len(), &bytes[pos..end])
                }
                Ok(rec) => self.record(rec),
                Err(e) => self.warnings.push(format!(
                    "{} at byte {pos} is corrupt ({e}); skipped",
                    what(opcode)
                )),
            }
            pos = end;
        }
    }

    /// Schemas and channels from the summary section of a complete file whose summary passes
    /// its CRC: then the messages after a lost chunk (which may have held their channel's
    /// first definition) still decode. A file without a valid footer has only its data.
    fn summary_names(&mut self, bytes: &[u8]) {
        let len = bytes.len();
        // Footer record: opcode, length 20, summary_start u64, summary_offset_start u64,
        // summary_crc u32; then the closing magic (MCAP spec, "Footer").
        let magic = mcap::MAGIC.len();
        let Some(footer_at) = len.checked_sub(magic + 9 + 20) else {
            return;
        };
        if !bytes[len - magic..].starts_with(mcap::MAGIC)
            || bytes[footer_at] != op::FOOTER
            || bytes[footer_at + 1..footer_at + 9] != 20u64.to_le_bytes()
        {
            return;
        }
        let field = |at: usize| u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap_or([0; 8]));
        let start = field(footer_at + 9) as usize;
        let saved_crc = u32::from_le_bytes(
            bytes[footer_at + 25..footer_at + 29]
                .try_into()
                .unwrap_or([0; 4]),
        );
        if start < magic || start >= footer_at || saved_crc == 0 {
            return;
        }
        // The CRC covers the summary up to and including summary_offset_start.
        if untrusted::crc32(&bytes[start..footer_at + 25]) != saved_crc {
            return;
        }
        let mut pos = start;
        while pos + 9 <= footer_at {
            let opcode = bytes[pos];
            let body_len = field(pos + 1) as usize;
            let Some(end) = body_len.checked_add(pos + 9).filter(|e| *e <= footer_at) else {
                return;
            };
            match untrusted::parse_record(opcode, &bytes[pos + 9..end]) {
                Ok(McapRecord::Schema { header, .. }) => {
                    self.schemas.insert(header.id, header.name);
                }
                Ok(McapRecord::Channel(c)) => {
                    self.channels
                        .insert(c.id, (c.topic, c.schema_id, c.message_encoding));
                }
                _ => {}
            }
            pos = end;
        }
    }

    fn ended_early(&mut self, pos: usize, m: usize) {
        if self.data_end {
            self.warnings.push(format!(
                "file ends inside the summary section at byte {pos} (no footer); the index is \
                 incomplete, but all {m} messages were recovered"
            ));
        } else {
            self.warnings.push(format!(
                "file ends at byte {pos} before the end of the data section (the writer did not \
                 finish); summary and index missing; {m} messages recovered"
            ));
        }
    }

    fn truncated(&mut self, opcode: u8, pos: usize, len: usize, m: usize) {
        if self.data_end {
            self.warnings.push(format!(
                "file ends inside the summary section at byte {pos} ({len} bytes in the file); \
                 the index is incomplete, but all {m} messages were recovered"
            ));
        } else {
            self.warnings.push(format!(
                "file ends inside {} at byte {pos} ({len} bytes in the file); summary and index \
                 missing; {m} messages recovered",
                what(opcode)
            ));
        }
    }

    /// Decode a whole chunk first; only a chunk whose header is plausible and that
    /// decompresses and passes its CRC counts. `record` is the whole chunk record.
    fn chunk(
        &mut self,
        pos: usize,
        header: &mcap::records::ChunkHeader,
        compressed_len: usize,
        record: &[u8],
    ) {
        match untrusted::chunk_records(header, compressed_len, record) {
            Ok(records) => records.into_iter().for_each(|r| self.record(r)),
            Err(e) => self.warnings.push(format!(
                "chunk at byte {pos} is corrupt ({e}); its messages are lost"
            )),
        }
    }

    fn record(&mut self, rec: McapRecord<'_>) {
        match rec {
            McapRecord::Schema { header, .. } => {
                self.schemas.insert(header.id, header.name);
            }
            McapRecord::Channel(c) => {
                self.channels
                    .insert(c.id, (c.topic, c.schema_id, c.message_encoding));
            }
            McapRecord::Message { header, data } => self.message(header, &data),
            McapRecord::Attachment { header, data, .. } => self.attachments.push(Attachment {
                name: header.name,
                media_type: header.media_type,
                log_time_ns: header.log_time,
                create_time_ns: header.create_time,
                data: data.into_owned(),
            }),
            McapRecord::Metadata(m) => self.metadata.push((m.name, m.metadata)),
            McapRecord::Statistics(s) => self.statistics = Some(s),
            McapRecord::DataEnd(_) => self.data_end = true,
            McapRecord::Footer(_) => self.footer = true,
            _ => {}
        }
    }

    fn message(&mut self, header: mcap::records::MessageHeader, data: &[u8]) {
        let Some((topic, schema_id, encoding)) = self.channels.get(&header.channel_id) else {
            self.unknown_channel += 1;
            return;
        };
        let schema = self.schemas.get(schema_id).map_or("", String::as_str);
        let decoded = if encoding == "json" {
            Record::decode(topic, schema, data)
        } else {
            Err(format!("message encoding `{encoding}` is not json"))
        };
        let record = decoded.unwrap_or_else(|e| {
            let entry = self.undecoded.entry(topic.clone()).or_insert((0, e));
            entry.0 += 1;
            Record::Other {
                topic: topic.clone(),
                schema_name: schema.to_string(),
                json: serde_json::from_slice(data).unwrap_or(serde_json::Value::Null),
            }
        });
        self.messages.push(Stamped::new(header.log_time, record));
    }

    fn into_log(mut self, path: &Path, file_bytes: u64) -> FlightLog {
        if self.unknown_channel > 0 {
            self.warnings.push(format!(
                "{} messages refer to channels never defined; skipped",
                self.unknown_channel
            ));
        }
        for (topic, (n, first)) in &self.undecoded {
            self.warnings.push(format!(
                "{n} messages on {topic} could not be decoded (first: {first}); kept as raw JSON"
            ));
        }
        if let Some(s) = &self.statistics
            && self.complete
            && s.message_count != self.messages.len() as u64
        {
            self.warnings.push(format!(
                "the summary counts {} messages but {} were read",
                s.message_count,
                self.messages.len()
            ));
        }
        let find = |name: &str| {
            self.metadata
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, m)| m)
        };
        let mut run = find(RUN_METADATA)
            .map(RunInfo::from_metadata)
            .unwrap_or_default();
        if let Some(a) = self
            .attachments
            .iter()
            .find(|a| a.name == run.profile_file || a.media_type == "application/toml")
        {
            run.profile_text = String::from_utf8_lossy(&a.data).into_owned();
        }
        let recorder_dropped = find(END_METADATA)
            .and_then(|m| m.get("dropped"))
            .and_then(|d| d.parse().ok());
        FlightLog::from_parts(LogParts {
            path: path.to_path_buf(),
            run,
            metadata: self.metadata,
            attachments: self.attachments,
            messages: self.messages,
            warnings: self.warnings,
            complete: self.complete,
            file_bytes,
            recorder_dropped,
        })
    }
}
