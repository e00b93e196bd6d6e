//! Damaged recordings: files cut short at many offsets and in every region (header, chunk,
//! summary, footer, end magic), a corrupt chunk, chunk headers and inner records claiming
//! absurd sizes (the `mcap` crate's own chunk reader panics on the latter), wrong schemas and
//! wrong JSON on known topics, seeded random damage, files that are not MCAP at all, a copy
//! taken while recording, a recorder process killed with SIGKILL, and a panic unwinding
//! through the recorder's owner. Expected counts come from the `mcap` crate's own reader over
//! the intact file, not from our reader.

mod damage_support;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use cfswarm::record::synthetic::SyntheticFlight;
use cfswarm::record::types::DroneState;
use cfswarm::record::{self, Record, RecordConfig, Recorder, RunInfo, Stamped};

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A complete recording with many small chunks, and the records written into it.
fn small_chunk_flight(dir: &Path) -> (PathBuf, Vec<Stamped>) {
    let flight = SyntheticFlight {
        drones: 3,
        duration_s: 6.0,
        ..Default::default()
    };
    let config = RecordConfig {
        chunk_size_kib: 32,
        ..Default::default()
    };
    let records = flight.records();
    let rec = Recorder::create(dir, &flight.run(0), &config).unwrap();
    for m in &records {
        assert!(rec.log(m.log_time_ns, m.record.clone()));
    }
    (rec.finish().unwrap().path, records)
}

/// (start offset, length, messages) of every chunk, from the mcap crate's reader.
fn chunks(bytes: &[u8]) -> Vec<(u64, u64, usize)> {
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
    assert_eq!(counts.len(), summary.chunk_indexes.len());
    summary
        .chunk_indexes
        .iter()
        .zip(counts)
        .map(|(c, n)| (c.chunk_start_offset, c.chunk_length, n))
        .collect()
}

#[test]
fn a_file_cut_short_is_read_up_to_its_last_complete_chunk() {
    let dir = scratch("truncated");
    let (path, records) = small_chunk_flight(&dir);
    let bytes = std::fs::read(&path).unwrap();
    let chunks = chunks(&bytes);
    assert!(chunks.len() >= 8, "want many chunks, got {}", chunks.len());
    let data_end = chunks.last().map(|(s, l, _)| s + l).unwrap() as usize;

    let mut cuts = vec![5, 20, chunks[0].0 as usize];
    for (start, len, _) in chunks.iter().step_by(3) {
        cuts.push((start + len / 2) as usize); // inside a chunk
        cuts.push((start + 5) as usize); // inside a chunk's record header
        cuts.push((start + len) as usize); // right after a chunk
    }
    cuts.extend([data_end + 4, bytes.len() - 40, bytes.len() - 3]);

    for cut in cuts {
        let log = record::read_bytes(&path, &bytes[..cut]).unwrap();
        let complete: usize = chunks
            .iter()
            .filter(|(s, l, _)| (s + l) as usize <= cut)
            .map(|(_, _, n)| n)
            .sum();
        assert_eq!(log.messages().len(), complete, "cut at {cut}");
        assert_eq!(
            log.messages(),
            &records[..complete],
            "cut at {cut}: a clean prefix"
        );
        assert!(!log.is_complete());
        let w = log.warnings().join(" | ");
        assert_eq!(log.warnings().len(), 1, "cut at {cut}: {w}");
        if let Some((start, _, _)) = chunks
            .iter()
            .find(|(s, l, _)| (*s as usize) < cut && cut < (s + l) as usize)
        {
            let expected = format!(
                "file ends inside a chunk at byte {start} ({cut} bytes in the file); summary and \
                 index missing; {complete} messages recovered"
            );
            assert_eq!(w, expected);
        } else if cut < 8 {
            assert!(w.contains("inside the MCAP magic"), "{w}");
        } else if cut > data_end {
            assert_eq!(complete, records.len());
            assert!(
                w.contains(&format!("{complete} messages")) || w.contains("footer"),
                "{w}"
            );
        } else {
            assert!(w.contains("summary and index missing"), "cut at {cut}: {w}");
            assert!(w.contains(&format!("{complete} messages recovered")), "{w}");
        }
    }
    // What `cfswarm review` shows for a cut file.
    let cut = (chunks[3].0 + chunks[3].1 / 2) as usize;
    let review = record::read_bytes(&path, &bytes[..cut])
        .unwrap()
        .review()
        .to_string();
    assert!(
        review.lines().next().unwrap().ends_with(", incomplete)"),
        "{review}"
    );
    assert!(
        review.contains("warning: file ends inside a chunk at byte"),
        "{review}"
    );
    // Run metadata and the profile precede every chunk, so they survive any cut past them.
    let log = record::read_bytes(&path, &bytes[..chunks[0].0 as usize]).unwrap();
    assert_eq!(log.run().drones, ["cf1", "cf2", "cf3"]);
    assert!(log.profile_text().is_some());
}

#[test]
fn a_corrupt_chunk_is_skipped_and_reading_goes_on() {
    let dir = scratch("corrupt");
    let (path, records) = small_chunk_flight(&dir);
    let mut bytes = std::fs::read(&path).unwrap();
    let chunks = chunks(&bytes);
    let (start, len, lost) = chunks[2];
    for b in &mut bytes[(start + len / 2) as usize..(start + len / 2 + 8) as usize] {
        *b ^= 0x5a;
    }
    let log = record::read_bytes(&path, &bytes).unwrap();
    assert_eq!(log.messages().len(), records.len() - lost);
    assert_eq!(log.warnings().len(), 2, "{:?}", log.warnings());
    assert!(
        log.warnings()[0].starts_with(&format!("chunk at byte {start} is corrupt")),
        "{:?}",
        log.warnings()
    );
    assert!(log.warnings()[1].contains(&format!("{} were read", records.len() - lost)));
    assert!(
        log.is_complete(),
        "the footer after the bad chunk is still read"
    );
}

#[test]
fn files_that_are_not_recordings_give_clear_errors() {
    let dir = scratch("not-mcap");
    let text = dir.join("notes.mcap");
    std::fs::write(&text, "lab notes, not a recording\n").unwrap();
    let e = record::open(&text).unwrap_err().to_string();
    assert_eq!(
        e,
        format!("{} is not an MCAP file (bad magic)", text.display())
    );

    let missing = dir.join("missing.mcap");
    let e = record::open(&missing).unwrap_err().to_string();
    assert_eq!(e, format!("{}: no such file", missing.display()));

    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let e = record::open(&empty).unwrap_err().to_string();
    assert_eq!(
        e,
        format!("{} is empty (0 bytes), not an MCAP file", empty.display())
    );
}

fn state(i: u32) -> Record {
    Record::State {
        drone: "cf1".into(),
        msg: DroneState {
            cf_time_ms: i,
            ..Default::default()
        },
    }
}

fn counters(log: &record::FlightLog) -> Vec<u32> {
    log.topic("/cf1/state")
        .map(|m| match &m.record {
            Record::State { msg, .. } => msg.cf_time_ms,
            _ => u32::MAX,
        })
        .collect()
}

#[test]
fn a_copy_taken_while_recording_holds_everything_flushed() {
    let dir = scratch("copy");
    let config = RecordConfig {
        flush_interval_ms: 100,
        ..Default::default()
    };
    let rec = Recorder::create(&dir, &RunInfo::new("copy", 0), &config).unwrap();
    for i in 0..2000 {
        assert!(rec.log(i as u64 * 1_000_000, state(i)));
    }
    // Real time for the writer thread to pass a flush deadline (no flight clock involved).
    std::thread::sleep(std::time::Duration::from_millis(600));
    let copy = dir.join("copy.mcap");
    std::fs::copy(rec.path(), &copy).unwrap();
    for i in 2000..2500 {
        rec.log(i as u64 * 1_000_000, state(i));
    }

    let log = record::open(&copy).unwrap();
    assert_eq!(counters(&log), (0..2000).collect::<Vec<_>>());
    assert!(!log.is_complete());
    let w = log.warnings().join(" | ");
    assert!(
        w.contains("summary and index missing; 2000 messages recovered"),
        "{w}"
    );

    let report = rec.finish().unwrap();
    let full = record::open(&report.path).unwrap();
    assert!(full.is_complete() && full.warnings().is_empty());
    assert_eq!(counters(&full).len(), 2500);
}

const CHILD_ENV: &str = "CFSWARM_RECORD_KILL_CHILD";

/// The child side of the SIGKILL test: record paced state messages until killed (or 30 s).
fn run_as_child(path: &str) {
    let rec = Recorder::create_at(
        Path::new(path),
        &RunInfo::new("killed", 0),
        &RecordConfig::default(),
    )
    .unwrap();
    println!("READY");
    let start = std::time::Instant::now();
    let mut i = 0u32;
    while start.elapsed() < std::time::Duration::from_secs(30) {
        rec.log(start.elapsed().as_nanos() as u64, state(i));
        i += 1;
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
}

#[test]
fn a_recorder_killed_with_sigkill_leaves_a_readable_file() {
    if let Ok(path) = std::env::var(CHILD_ENV) {
        return run_as_child(&path);
    }
    let dir = scratch("killed");
    let path = dir.join("killed.mcap");
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "a_recorder_killed_with_sigkill_leaves_a_readable_file",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_ENV, &path)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    // libtest may print "test … ... " on the same line before the child's own output.
    assert!(
        lines.any(|l| l.is_ok_and(|l| l.trim_end().ends_with("READY"))),
        "child never got ready"
    );
    let ready = std::time::Instant::now();
    std::thread::sleep(std::time::Duration::from_millis(3200));
    child.kill().unwrap(); // SIGKILL on Unix: no destructor, no finish()
    let killed_after_s = ready.elapsed().as_secs_f64();
    child.wait().unwrap();

    let log = record::open(&path).unwrap();
    assert!(!log.is_complete());
    let w = log.warnings().join(" | ");
    assert!(w.contains("summary and index missing"), "{w}");
    let got = counters(&log);
    assert!(got.len() >= 1000, "only {} messages recovered", got.len());
    assert_eq!(
        got,
        (0..got.len() as u32).collect::<Vec<_>>(),
        "a gap-free prefix"
    );
    // With the default 1 MiB chunks a chunk would take ~5 s to fill at this rate; the
    // 1 s flush interval is what bounds the loss.
    let last_s = log.end_ns().unwrap() as f64 * 1e-9;
    assert!(
        last_s >= killed_after_s - 2.2,
        "last record at {last_s:.2} s, killed at {killed_after_s:.2} s"
    );
    println!(
        "killed at {killed_after_s:.2} s; recovered {} messages up to {last_s:.2} s",
        got.len()
    );
}

#[test]
fn a_panic_unwinding_through_the_owner_still_finishes_the_file() {
    let dir = scratch("panic");
    let path = dir.join("panic.mcap");
    let result = std::panic::catch_unwind(|| {
        let rec = Recorder::create_at(&path, &RunInfo::new("panic", 0), &RecordConfig::default())
            .unwrap();
        for i in 0..500 {
            rec.log(i as u64 * 1_000_000, state(i));
        }
        panic!("the console crashed mid-flight");
    });
    assert!(result.is_err());
    let log = record::open(&path).unwrap();
    assert!(log.is_complete(), "{:?}", log.warnings());
    assert!(log.warnings().is_empty());
    assert_eq!(counters(&log), (0..500).collect::<Vec<_>>());
}

/// Everything `cfswarm review` derives from a log, so a damaged file exercises it all.
fn derive_all(log: &record::FlightLog) -> (String, String) {
    let review = log.review();
    let text = review.to_string();
    let json = serde_json::to_string(&review).expect("the review encodes as JSON");
    (text, json)
}

/// No warning may come from a contained panic: the checks must catch bad bytes before the
/// crate does.
fn assert_no_contained_panic(log: &record::FlightLog, what: &str) {
    for w in log.warnings() {
        assert!(!w.contains("mcap crate failed"), "{what}: {w}");
    }
}

#[test]
fn a_cut_in_every_region_reads_a_clean_prefix_and_says_where() {
    use damage_support::Layout;
    let dir = damage_support::scratch("damage_regions");
    let (path, bytes, records) = damage_support::small_flight(&dir);
    let l = Layout::of(&bytes);
    assert!(
        l.chunks.len() >= 4,
        "want several chunks, got {}",
        l.chunks.len()
    );
    let header_end = l.records[0].at + 9 + l.records[0].len;
    let (c0, c0_len, _) = l.chunks[0];
    let all = records.len();
    // (cut, what the one warning must say)
    let cases: Vec<(usize, String)> = vec![
        (12, "file ends inside a record at byte 8".into()),
        (header_end - 3, "file ends inside a record at byte 8".into()),
        (c0 + 20, format!("file ends inside a chunk at byte {c0}")),
        (
            c0 + c0_len - 1,
            format!("file ends inside a chunk at byte {c0}"),
        ),
        (
            l.data_end_at + 5,
            format!("file ends inside a record at byte {}", l.data_end_at),
        ),
        (
            l.summary_start + 1,
            format!("inside the summary section at byte {}", l.summary_start),
        ),
        (
            (l.summary_start + l.footer_at) / 2,
            format!("the index is incomplete, but all {all} messages were recovered"),
        ),
        (
            l.footer_at + 10,
            format!(
                "file ends inside the summary section at byte {}",
                l.footer_at
            ),
        ),
        (
            l.len - 3,
            format!(
                "file ends after the footer at byte {} without the closing magic",
                l.len - 8
            ),
        ),
    ];
    for (cut, says) in cases {
        let log = record::read_bytes(&path, &bytes[..cut]).unwrap();
        let complete = if cut > l.data_end_at {
            all
        } else {
            l.messages_before(cut)
        };
        assert_eq!(
            log.messages(),
            &records[..complete],
            "cut at {cut}: a clean prefix"
        );
        assert!(!log.is_complete(), "cut at {cut}");
        assert_eq!(
            log.warnings().len(),
            1,
            "cut at {cut}: {:?}",
            log.warnings()
        );
        assert!(
            log.warnings()[0].contains(&says),
            "cut at {cut}: {:?}",
            log.warnings()
        );
        derive_all(&log);
    }
}

#[test]
fn chunk_headers_that_claim_absurd_sizes_cost_only_their_chunk() {
    use damage_support::{Layout, with_chunk_size};
    let dir = damage_support::scratch("damage_chunk_size");
    let (path, bytes, records) = damage_support::small_flight(&dir);
    let l = Layout::of(&bytes);
    let (c0, _, lost) = l.chunks[0];
    for (size, says) in [
        (
            u64::MAX,
            "more than the 268435456 bytes a chunk may hold".to_string(),
        ),
        (
            1 << 40,
            "more than the 268435456 bytes a chunk may hold".to_string(),
        ),
        (200 << 20, "(over 1000:1)".to_string()),
        (1, "is corrupt".to_string()),
    ] {
        let log = record::read_bytes(&path, &with_chunk_size(&bytes, &l, size)).unwrap();
        assert_eq!(log.messages(), &records[lost..], "size {size}");
        let w = &log.warnings()[0];
        assert!(
            w.starts_with(&format!("chunk at byte {c0} is corrupt")),
            "{w}"
        );
        assert!(w.contains(&says), "size {size}: {w}");
        assert!(w.ends_with("its messages are lost"), "{w}");
        assert!(log.is_complete(), "the rest of the file is read");
        assert_no_contained_panic(&log, &format!("size {size}"));
    }
}

/// The `mcap` crate (0.26) sizes a buffer from the length of a record inside a decompressed
/// chunk before checking anything: "capacity overflow" for a length near 2^63, an allocation
/// of the claimed size otherwise. Our reader bounds it by the chunk's declared size first.
#[test]
fn an_inner_record_claiming_an_absurd_length_is_refused_before_the_crate_allocates() {
    use damage_support::{Layout, hostile_chunk, with_record_before_first_chunk};
    let dir = damage_support::scratch("damage_inner_len");
    let (path, bytes, records) = damage_support::small_flight(&dir);
    let l = Layout::of(&bytes);
    let at = l.chunks[0].0;
    for (inner_len, with_crc) in [
        (0x7FFF_FFFF_FFFF_FF00u64, true),
        (0x7FFF_FFFF_FFFF_FF00, false),
        (u64::MAX - 4, true),
        (1 << 36, false), // 64 GiB: an allocation the crate would attempt
    ] {
        let damaged =
            with_record_before_first_chunk(&bytes, &l, &hostile_chunk(inner_len, with_crc));
        let log = record::read_bytes(&path, &damaged).unwrap();
        assert_eq!(
            log.messages(),
            &records[..],
            "every real chunk is still read"
        );
        let w = &log.warnings()[0];
        assert!(
            w.starts_with(&format!("chunk at byte {at} is corrupt")),
            "{w}"
        );
        assert!(
            w.contains("too large") || w.contains("record"),
            "{inner_len}: {w}"
        );
        assert_no_contained_panic(&log, &format!("inner length {inner_len}"));
        derive_all(&log);
    }
}

/// The upstream reproducer (kept so an `mcap` upgrade that fixes it shows here): the crate's
/// own `ChunkReader` on the hostile chunk above panics with "capacity overflow" for a length
/// of 2^63 or more. (Below that it tries to allocate the claimed size: for 2^63 − 256 the
/// process aborts with "memory allocation of … bytes failed", which no `catch_unwind` stops;
/// that is why our reader checks first.)
#[test]
fn the_mcap_crates_own_chunk_reader_panics_on_that_chunk() {
    let record = damage_support::hostile_chunk(1 << 63, true);
    let Ok(mcap::records::Record::Chunk { header, data }) =
        mcap::parse_record(record[0], &record[9..])
    else {
        panic!("the hostile chunk parses as a chunk record");
    };
    let result = std::panic::catch_unwind(|| {
        mcap::read::ChunkReader::new(header, &data)
            .map(|r| r.count())
            .ok()
    });
    let panic = result.expect_err("mcap 0.26's ChunkReader panics here");
    let message = panic
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_default();
    assert!(message.contains("capacity overflow"), "{message}");
}

#[test]
fn wrong_schemas_and_wrong_json_on_known_topics_are_kept_raw_with_a_warning() {
    let dir = damage_support::scratch("damage_json");
    let path = dir.join("wrong.mcap");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(&path).unwrap(),
    ))
    .unwrap();
    let good = w.add_schema("foxglove.Log", "jsonschema", b"{}").unwrap();
    let wrong = w.add_schema("not.TheSchema", "jsonschema", b"{}").unwrap();
    let state = w
        .add_channel(wrong, "/cf1/state", "json", &Default::default())
        .unwrap();
    let events = w
        .add_channel(good, "/events", "json", &Default::default())
        .unwrap();
    let status_schema = w
        .add_schema("cfswarm.DroneStatus", "jsonschema", b"{}")
        .unwrap();
    let status = w
        .add_channel(status_schema, "/cf2/status", "json", &Default::default())
        .unwrap();
    let cbor = w
        .add_channel(status_schema, "/cf3/status", "cbor", &Default::default())
        .unwrap();
    let mut n = 0;
    let mut send = |w: &mut mcap::Writer<_>, channel: u16, data: &[u8]| {
        n += 1;
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: n,
            log_time: u64::from(n) * 1_000_000,
            publish_time: u64::from(n) * 1_000_000,
        };
        w.write_to_known_channel(&header, data).unwrap();
    };
    send(&mut w, state, br#"{"cf_time_ms": 1}"#); // wrong schema name
    send(&mut w, events, br#"{"level": "loud", "message": 7}"#); // wrong JSON types
    send(&mut w, events, b"\xff\xfe not json at all");
    send(&mut w, status, br#"{"battery_v": 1e999}"#); // a number JSON cannot hold
    send(&mut w, cbor, b"\xa1\x61a\x01");
    w.finish().unwrap();
    drop(w);

    let log = record::open(&path).unwrap();
    assert!(log.is_complete());
    assert_eq!(log.messages().len(), 5, "every message is kept");
    assert!(
        log.messages()
            .iter()
            .all(|m| matches!(m.record, Record::Other { .. }))
    );
    let warnings = log.warnings().join("\n");
    for (topic, why) in [
        ("/cf1/state", "schema `not.TheSchema` where `"),
        ("/events", "2 messages on /events could not be decoded"),
        ("/cf2/status", "could not be decoded"),
        ("/cf3/status", "message encoding `cbor` is not json"),
    ] {
        assert!(
            warnings
                .lines()
                .any(|l| l.contains(topic) && l.contains(why)),
            "{topic}: {warnings}"
        );
    }
    derive_all(&log);
}

/// Seeded random damage, a few hundred cases: every case reads (or is refused with a clear
/// error if the magic itself is gone), loses records but never invents or alters one, and
/// everything `review` derives from it works.
#[test]
fn seeded_random_damage_never_panics_and_never_invents_a_record() {
    use damage_support::{Layout, is_subsequence, random_damage};
    use rand::SeedableRng;
    let dir = damage_support::scratch("damage_random");
    let (path, bytes, records) = damage_support::small_flight(&dir);
    let l = Layout::of(&bytes);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x0DA3_A6ED);
    let (mut lossy, mut warned) = (0, 0);
    for case in 0..300 {
        let (what, damaged) = random_damage(&mut rng, &bytes, &l);
        let result = std::panic::catch_unwind(|| {
            let log = record::read_bytes(&path, &damaged)
                .unwrap_or_else(|e| panic!("a file with its magic intact is read: {e}"));
            derive_all(&log);
            if case % 30 == 0 {
                let out = dir.join(format!("csv-{case}"));
                record::export_csv(&log, &out).expect("CSV export of what was read");
            }
            log
        });
        let log = result.unwrap_or_else(|_| panic!("case {case} ({what}) panicked"));
        assert!(
            is_subsequence(log.messages(), &records),
            "case {case} ({what}): a record was invented or altered"
        );
        assert_no_contained_panic(&log, &format!("case {case} ({what})"));
        let lost = log.messages().len() < records.len();
        assert!(
            !lost || !log.warnings().is_empty(),
            "case {case} ({what}): messages lost without a warning"
        );
        lossy += usize::from(lost);
        warned += usize::from(!log.warnings().is_empty());
    }
    // The damage must be real: many cases lose messages, and every one of those says so.
    println!("300 damaged copies: {lossy} lost messages, {warned} warned");
    assert!(lossy > 100, "only {lossy} of 300 cases lost anything");
}
