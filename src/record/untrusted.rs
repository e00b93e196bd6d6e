//! Decoding MCAP records from bytes we do not trust (a damaged or foreign file), with every
//! length checked before the `mcap` crate acts on it.
//!
//! The crate (0.26) trusts some lengths it reads: its chunk reader sizes a buffer from the
//! record length found *inside* the decompressed chunk before the chunk's CRC is checked (a
//! flipped byte there panics with "capacity overflow", or asks for gigabytes), and its
//! attachment parser slices up to four bytes before the record's end without checking that the
//! header fits (a short attachment record panics on a slice index). So here:
//!
//! - a chunk header is checked first: a compression we know, a declared uncompressed size no
//!   larger than [`MAX_CHUNK_BYTES`] nor [`MAX_COMPRESSION_RATIO`] times the compressed size
//!   (a stored chunk must declare exactly its own size);
//! - the chunk is then decoded by the crate's sans-I/O reader with a record length limit of
//!   that size and the CRC checked over the whole chunk *before* any record in it is parsed;
//! - an attachment's header is measured before the crate slices it;
//! - as a last line, every call into the crate runs under [`crate::contain::guarded`], which
//!   turns a panic into an error message (and keeps the panic hook quiet for it), so a bug we
//!   did not foresee costs the damaged chunk, not the process.
//!
//! Sizes in bytes.

use mcap::records::{ChunkHeader, Record as McapRecord, op};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

/// Largest uncompressed chunk we decompress. Our recorder writes chunks of
/// `record.chunk_size_kib` (at most 64 MiB, see [`super::RecordConfig::validate`]); a chunk
/// closes after the record that crosses that size, so allow for one large record on top.
pub const MAX_CHUNK_BYTES: u64 = 256 << 20;

/// Largest plausible compression ratio of a chunk (uncompressed / compressed size). JSON
/// flight records compress 5–20× with zstd; a run of identical records a few hundred times.
/// A header claiming more is corrupt. Chunks under [`SMALL_CHUNK_BYTES`] are exempt (a tiny
/// frame has a fixed overhead that makes ratios meaningless).
pub const MAX_COMPRESSION_RATIO: u64 = 1000;

/// Declared uncompressed sizes up to this are accepted whatever the compressed size.
pub const SMALL_CHUNK_BYTES: u64 = 1 << 20;

/// Compressions this build can decode (the `mcap` crate's default features).
const KNOWN_COMPRESSIONS: [&str; 3] = ["", "zstd", "lz4"];

/// Why a chunk header cannot be trusted, or `None` if it can.
pub fn check_chunk_header(header: &ChunkHeader, compressed_len: usize) -> Option<String> {
    let name = header.compression.as_str();
    if !KNOWN_COMPRESSIONS.contains(&name) {
        return Some(format!(
            "unknown compression `{}`",
            name.escape_debug()
                .to_string()
                .chars()
                .take(40)
                .collect::<String>()
        ));
    }
    let declared = header.uncompressed_size;
    if declared > MAX_CHUNK_BYTES {
        return Some(format!(
            "its header claims {declared} bytes uncompressed, more than the {MAX_CHUNK_BYTES} \
             bytes a chunk may hold"
        ));
    }
    if name.is_empty() {
        if declared != compressed_len as u64 {
            return Some(format!(
                "its header claims {declared} bytes uncompressed but the stored chunk holds \
                 {compressed_len}"
            ));
        }
    } else if declared > SMALL_CHUNK_BYTES
        && declared / MAX_COMPRESSION_RATIO > compressed_len as u64
    {
        return Some(format!(
            "its header claims {declared} bytes uncompressed from {compressed_len} compressed \
             (over {MAX_COMPRESSION_RATIO}:1)"
        ));
    }
    None
}

/// Decode the records of the chunk record `record` (opcode, length and body, as in the file)
/// whose parsed header is `header`. All records or an error: a chunk that fails its CRC or
/// any length check yields nothing.
pub fn chunk_records(
    header: &ChunkHeader,
    compressed_len: usize,
    record: &[u8],
) -> Result<Vec<McapRecord<'static>>, String> {
    if let Some(why) = check_chunk_header(header, compressed_len) {
        return Err(why);
    }
    // Bounded by MAX_CHUNK_BYTES above and by the file (already in memory) for the rest.
    let limit = header
        .uncompressed_size
        .max(compressed_len as u64)
        .saturating_add(64 << 10) as usize;
    guarded(|| {
        let mut reader = LinearReader::new_with_options(
            LinearReaderOptions::default()
                .with_skip_start_magic(true)
                .with_skip_end_magic(true)
                .with_validate_chunk_crcs(true)
                .with_prevalidate_chunk_crcs(true)
                .with_record_length_limit(limit),
        );
        let mut input = record;
        let mut out = Vec::new();
        while let Some(event) = reader.next_event() {
            match event.map_err(|e| e.to_string())? {
                LinearReadEvent::ReadRequest(need) => {
                    let n = need.min(input.len());
                    reader.insert(n).copy_from_slice(&input[..n]);
                    reader.notify_read(n);
                    input = &input[n..];
                }
                LinearReadEvent::Record { data, opcode } => {
                    out.push(parse_record(opcode, data)?.into_owned());
                }
            }
        }
        Ok(out)
    })?
}

/// [`mcap::parse_record`] with the lengths it would trust checked first, panics contained.
pub fn parse_record(opcode: u8, body: &[u8]) -> Result<McapRecord<'_>, String> {
    if opcode == op::ATTACHMENT
        && let Some(why) = attachment_short(body)
    {
        return Err(why);
    }
    guarded(|| mcap::parse_record(opcode, body).map_err(|e| e.to_string()))?
}

/// Why an attachment body is too short for the crate's parser (which slices `body[header ..
/// len - 4]` for the data and CRC), or `None`. A header that runs past the body is left to
/// the crate, which reports it as an error.
fn attachment_short(body: &[u8]) -> Option<String> {
    let u32_at = |at: usize| -> Option<u64> {
        let b = body.get(at..at.checked_add(4)?)?;
        Some(u64::from(u32::from_le_bytes(b.try_into().ok()?)))
    };
    // log_time u64, create_time u64, name (u32 length + bytes), media_type (likewise), data
    // length u64: then the data and a u32 CRC.
    let name_at = 16usize;
    let name_len = u32_at(name_at)? as usize;
    let media_at = name_at.checked_add(4)?.checked_add(name_len)?;
    let media_len = u32_at(media_at)? as usize;
    let header_end = media_at
        .checked_add(4)?
        .checked_add(media_len)?
        .checked_add(8)?;
    if header_end > body.len() {
        return None;
    }
    if body.len() - header_end < 4 {
        return Some(format!(
            "the attachment record ends {} bytes after its header, before its CRC",
            body.len() - header_end
        ));
    }
    None
}

/// CRC-32 (IEEE 802.3, reflected, as MCAP uses), bitwise: for the small summary section.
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

/// [`crate::contain::guarded`], with the panic named as the crate's.
fn guarded<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    crate::contain::guarded(f).map_err(|e| format!("the mcap crate failed on it ({e})"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(compression: &str, uncompressed_size: u64) -> ChunkHeader {
        ChunkHeader {
            message_start_time: 0,
            message_end_time: 0,
            uncompressed_size,
            uncompressed_crc: 0,
            compression: compression.into(),
            compressed_size: 0,
        }
    }

    #[test]
    fn chunk_headers_that_claim_too_much_are_refused() {
        assert_eq!(check_chunk_header(&header("zstd", 4000), 1000), None);
        assert_eq!(
            check_chunk_header(&header("zstd", SMALL_CHUNK_BYTES), 10),
            None
        );
        let absurd = check_chunk_header(&header("zstd", u64::MAX / 2), 1000).unwrap();
        assert!(absurd.contains("more than the"), "{absurd}");
        let ratio = check_chunk_header(&header("lz4", 200 << 20), 1000).unwrap();
        assert!(ratio.contains("over 1000:1"), "{ratio}");
        let stored = check_chunk_header(&header("", 1001), 1000).unwrap();
        assert!(stored.contains("holds 1000"), "{stored}");
        let unknown = check_chunk_header(&header("brotli", 10), 10).unwrap();
        assert_eq!(unknown, "unknown compression `brotli`");
    }

    #[test]
    fn a_short_attachment_is_caught_before_the_crate_slices_it() {
        // Header with empty name and media type, data length 0, and no CRC.
        let mut body = vec![0u8; 16 + 4 + 4 + 8];
        assert!(attachment_short(&body).unwrap().contains("before its CRC"));
        assert!(parse_record(op::ATTACHMENT, &body).is_err());
        // What the check prevents: the crate itself (0.26) panics on this body.
        let crate_alone = crate::contain::guarded(|| mcap::parse_record(op::ATTACHMENT, &body));
        assert!(
            crate_alone.is_err(),
            "mcap::parse_record no longer panics here"
        );
        body.extend_from_slice(&[0; 4]);
        assert_eq!(attachment_short(&body), None);
        assert!(parse_record(op::ATTACHMENT, &body).is_ok());
        // A header that runs past the body is the crate's error, not a panic.
        let e = parse_record(op::ATTACHMENT, &[0xff; 20]).unwrap_err();
        assert!(!e.contains("mcap crate failed"), "{e}");
    }

    #[test]
    fn crc32_matches_the_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn a_panic_becomes_an_error() {
        let r: Result<(), String> = guarded(|| panic!("boom"));
        assert_eq!(r.unwrap_err(), "the mcap crate failed on it (boom)");
        assert_eq!(guarded(|| 7).unwrap(), 7);
    }
}
