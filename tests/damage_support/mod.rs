//! Damaged recordings for the reader and `cfswarm review` tests: a small real recording
//! (written by the real recorder), where its regions lie (from the `mcap` crate's own reader
//! of the intact file), and ways to damage it — cuts, flipped bytes, absurd chunk headers, a
//! chunk whose inner record claims an absurd length, seeded random damage.
#![allow(dead_code)] // each test file uses its own subset

use std::path::{Path, PathBuf};

use cfswarm::record::synthetic::SyntheticFlight;
use cfswarm::record::{Record, RecordConfig, Recorder, Stamped};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// MCAP opcodes used here (MCAP spec, "Records").
pub const OP_CHUNK: u8 = 0x06;
pub const OP_MESSAGE: u8 = 0x05;
pub const OP_DATA_END: u8 = 0x0F;
pub const OP_FOOTER: u8 = 0x02;

/// A fresh scratch directory under the target dir.
pub fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// A complete 1 s, 3-drone recording (about 100 KB) in 8 KiB chunks: its path, bytes and
/// records.
pub fn small_flight(dir: &Path) -> (PathBuf, Vec<u8>, Vec<Stamped>) {
    let flight = SyntheticFlight {
        drones: 3,
        duration_s: 1.0,
        ..Default::default()
    };
    let records = flight.records();
    let config = RecordConfig {
        chunk_size_kib: 8,
        queue_capacity: records.len() + 16,
        ..Default::default()
    };
    let rec = Recorder::create(dir, &flight.run(0), &config).expect("recorder");
    for m in &records {
        assert!(rec.log(m.log_time_ns, m.record.clone()), "queue full");
    }
    let path = rec.finish().expect("finish").path;
    let bytes = std::fs::read(&path).unwrap();
    (path, bytes, records)
}

/// One top-level record: its offset, opcode and body length.
#[derive(Clone, Copy, Debug)]
pub struct RecordAt {
    pub at: usize,
    pub opcode: u8,
    pub len: usize,
}

/// Where the regions of an intact recording are, bytes.
#[derive(Clone, Debug)]
pub struct Layout {
    pub records: Vec<RecordAt>,
    /// (start, length, messages) of every chunk, from the crate's chunk index and reader.
    pub chunks: Vec<(usize, usize, usize)>,
    pub data_end_at: usize,
    pub summary_start: usize,
    pub footer_at: usize,
    pub len: usize,
}

impl Layout {
    pub fn of(bytes: &[u8]) -> Self {
        let mut records = Vec::new();
        let mut at = 8;
        while at + 9 <= bytes.len() - 8 {
            let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
            records.push(RecordAt {
                at,
                opcode: bytes[at],
                len,
            });
            at += 9 + len;
        }
        assert_eq!(
            at,
            bytes.len() - 8,
            "records tile the file up to the end magic"
        );
        let summary = mcap::Summary::read(bytes).unwrap().unwrap();
        let counts: Vec<usize> = mcap::read::LinearReader::new(bytes)
            .unwrap()
            .filter_map(|r| match r.unwrap() {
                mcap::records::Record::Chunk { header, data } => Some(
                    mcap::read::ChunkReader::new(header, &data)
                        .unwrap()
                        .filter(|r| matches!(r, Ok(mcap::records::Record::Message { .. })))
                        .count(),
                ),
                _ => None,
            })
            .collect();
        let chunks: Vec<_> = summary
            .chunk_indexes
            .iter()
            .zip(counts)
            .map(|(c, n)| (c.chunk_start_offset as usize, c.chunk_length as usize, n))
            .collect();
        let find = |op: u8| records.iter().find(|r| r.opcode == op).unwrap().at;
        let footer_at = find(OP_FOOTER);
        let summary_start =
            u64::from_le_bytes(bytes[footer_at + 9..footer_at + 17].try_into().unwrap()) as usize;
        Self {
            data_end_at: find(OP_DATA_END),
            summary_start,
            footer_at,
            len: bytes.len(),
            records,
            chunks,
        }
    }

    /// Messages in the chunks that end at or before `cut`.
    pub fn messages_before(&self, cut: usize) -> usize {
        self.chunks
            .iter()
            .filter(|(s, l, _)| s + l <= cut)
            .map(|(_, _, n)| n)
            .sum()
    }
}

/// Offset of the `uncompressed_size` field in the chunk record at `chunk_at` (after the
/// record's opcode and length and the chunk's two timestamps).
pub fn uncompressed_size_at(chunk_at: usize) -> usize {
    chunk_at + 9 + 16
}

/// `bytes` with the first chunk's header claiming `size` bytes uncompressed.
pub fn with_chunk_size(bytes: &[u8], layout: &Layout, size: u64) -> Vec<u8> {
    let mut b = bytes.to_vec();
    let at = uncompressed_size_at(layout.chunks[0].0);
    b[at..at + 8].copy_from_slice(&size.to_le_bytes());
    b
}

/// CRC-32 (IEEE, as MCAP uses), bitwise.
pub fn crc32(data: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &byte in data {
        crc ^= u32::from(byte);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// A zstd frame holding `data` (at most 255 bytes) in one raw block (RFC 8878 §3.1.1:
/// single-segment frame, 1-byte content size, last raw block).
pub fn zstd_raw_frame(data: &[u8]) -> Vec<u8> {
    assert!(data.len() <= 255);
    let mut f = vec![0x28, 0xB5, 0x2F, 0xFD, 0x20, data.len() as u8];
    let block = 1u32 | ((data.len() as u32) << 3);
    f.extend_from_slice(&block.to_le_bytes()[..3]);
    f.extend_from_slice(data);
    f
}

/// A zstd chunk record whose only inner record is a message claiming `inner_len` bytes
/// (followed by 32 bytes that are all it really has); with the chunk CRC right or zero.
pub fn hostile_chunk(inner_len: u64, with_crc: bool) -> Vec<u8> {
    let mut inner = vec![OP_MESSAGE];
    inner.extend_from_slice(&inner_len.to_le_bytes());
    inner.extend_from_slice(&[0x11; 32]);
    let frame = zstd_raw_frame(&inner);
    let mut body = Vec::new();
    body.extend_from_slice(&0u64.to_le_bytes()); // message_start_time
    body.extend_from_slice(&0u64.to_le_bytes()); // message_end_time
    body.extend_from_slice(&(inner.len() as u64).to_le_bytes());
    let crc = if with_crc { crc32(&inner) } else { 0 };
    body.extend_from_slice(&crc.to_le_bytes());
    body.extend_from_slice(&4u32.to_le_bytes());
    body.extend_from_slice(b"zstd");
    body.extend_from_slice(&(frame.len() as u64).to_le_bytes());
    body.extend_from_slice(&frame);
    let mut record = vec![OP_CHUNK];
    record.extend_from_slice(&(body.len() as u64).to_le_bytes());
    record.extend_from_slice(&body);
    record
}

/// `bytes` with `record` inserted before the first chunk.
pub fn with_record_before_first_chunk(bytes: &[u8], layout: &Layout, record: &[u8]) -> Vec<u8> {
    let at = layout.chunks[0].0;
    let mut b = bytes[..at].to_vec();
    b.extend_from_slice(record);
    b.extend_from_slice(&bytes[at..]);
    b
}

/// One seeded random damage of `bytes`: what was done, and the damaged bytes.
pub fn random_damage(rng: &mut ChaCha8Rng, bytes: &[u8], layout: &Layout) -> (String, Vec<u8>) {
    let mut b = bytes.to_vec();
    let n = b.len();
    let at = rng.random_range(8..n);
    let run = rng.random_range(1..64usize).min(n - at);
    let what = match rng.random_range(0..8u32) {
        0 => {
            b.truncate(at);
            format!("cut at {at}")
        }
        1 => {
            let flips = rng.random_range(1..=4);
            let mut at_all = Vec::new();
            for _ in 0..flips {
                let i = rng.random_range(8..n);
                b[i] ^= 1 << rng.random_range(0..8);
                at_all.push(i);
            }
            format!("bits flipped at {at_all:?}")
        }
        2 => {
            for x in &mut b[at..at + run] {
                *x = rng.random();
            }
            format!("{run} random bytes at {at}")
        }
        3 => {
            b[at..at + run].fill(0);
            format!("{run} zero bytes at {at}")
        }
        4 => {
            b.drain(at..at + run);
            format!("{run} bytes deleted at {at}")
        }
        5 => {
            let copy = b[at..at + run].to_vec();
            b.splice(at..at, copy);
            format!("{run} bytes at {at} doubled")
        }
        6 => {
            // A record's length, or a chunk's uncompressed size, set to a random large value.
            let r = layout.records[rng.random_range(0..layout.records.len())];
            let value: u64 = rng.random::<u64>() >> rng.random_range(0..40);
            let field = if r.opcode == OP_CHUNK && rng.random() {
                uncompressed_size_at(r.at)
            } else {
                r.at + 1
            };
            b[field..field + 8].copy_from_slice(&value.to_le_bytes());
            format!(
                "field at {field} (record {:#04x} at {}) set to {value}",
                r.opcode, r.at
            )
        }
        _ => {
            // A byte in a chunk's header or first compressed bytes.
            let (start, _, _) = layout.chunks[rng.random_range(0..layout.chunks.len())];
            let i = start + rng.random_range(0..64);
            b[i] = rng.random();
            format!("byte {i} of the chunk at {start} set to {:#04x}", b[i])
        }
    };
    (what, b)
}

/// True if `got` is `all` with some records left out (order kept), where a record may also
/// come back as raw JSON on its own topic at its own time (its schema was in a lost chunk):
/// damage may lose records or their typing, never invent or alter one.
pub fn is_subsequence(got: &[Stamped], all: &[Stamped]) -> bool {
    let same = |g: &Stamped, a: &Stamped| {
        g == a
            || (matches!(g.record, Record::Other { .. })
                && g.log_time_ns == a.log_time_ns
                && g.record.topic() == a.record.topic())
    };
    let mut it = all.iter();
    got.iter().all(|g| it.any(|a| same(g, a)))
}
