//! Damaged recordings: files cut short at many offsets, a corrupt chunk, files that are not
//! MCAP at all, a copy taken while recording, a recorder process killed with SIGKILL, and a
//! panic unwinding through the recorder's owner. Expected counts come from the `mcap` crate's
//! own reader over the intact file, not from our reader.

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
