//! `cfswarm review` as a user runs it: the real binary on synthetic recordings written by
//! the real recorder — complete, cut short in the middle of a chunk, not MCAP, missing —
//! with `--summary`, `--json`, `--csv DIR` and with stdout not a terminal — and damaged in
//! every region, with absurd chunk headers and a chunk the `mcap` crate itself panics on, in
//! every output mode.

mod damage_support;
mod review_support;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use cfswarm::record::synthetic::SyntheticFlight;
use cfswarm::record::{self, RecordConfig};
use review_support::{scratch, write_flight, write_records};

fn cfswarm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cfswarm"))
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("running cfswarm")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// A 6 s flight in 32 KiB chunks, cut in the middle of its fourth chunk. Returns the cut
/// file, the chunk's start offset and how many messages the complete chunks before it hold.
fn cut_flight(dir: &Path) -> (PathBuf, u64, usize) {
    let flight = SyntheticFlight {
        duration_s: 6.0,
        ..Default::default()
    };
    let records = flight.records();
    let config = RecordConfig {
        chunk_size_kib: 32,
        queue_capacity: records.len() + 16,
        ..Default::default()
    };
    let full = write_records(dir, &flight, &records, &config);
    let bytes = std::fs::read(&full).unwrap();
    // Chunk boundaries and message counts from the mcap crate's own reader.
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let chunks = &summary.chunk_indexes;
    assert!(
        chunks.len() >= 6,
        "want several chunks, got {}",
        chunks.len()
    );
    // Messages per chunk, in file order (the order of the chunk index).
    let per_chunk: Vec<usize> = mcap::read::LinearReader::new(&bytes)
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
    assert_eq!(per_chunk.len(), chunks.len());
    let messages_before: usize = per_chunk[..3].iter().sum();
    let c = &chunks[3];
    let cut = (c.chunk_start_offset + c.chunk_length / 2) as usize;
    let path = dir.join("cut.mcap");
    std::fs::write(&path, &bytes[..cut]).unwrap();
    (path, c.chunk_start_offset, messages_before)
}

#[test]
fn a_truncated_file_is_summarised_with_the_loss_on_stderr_first() {
    let dir = scratch("review_cli_cut");
    let (path, chunk_start, recovered) = cut_flight(&dir);
    let out = cfswarm(&["review", s(&path), "--summary"]);
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains(&format!("file ends inside a chunk at byte {chunk_start}")),
        "{stderr}"
    );
    assert!(
        stderr.contains(&format!("{recovered} messages recovered")),
        "{stderr}"
    );
    assert!(stderr.contains("is lost"), "{stderr}");
    assert!(stdout.contains("incomplete"), "{stdout}");
    assert!(stdout.contains("Flight: profile synthetic-3"), "{stdout}");
    assert!(
        stdout.contains(&format!("{recovered} messages")),
        "{stdout}"
    );

    // Both streams into one file: the warnings come before anything else.
    let both = dir.join("both.txt");
    let f = std::fs::File::create(&both).unwrap();
    let status = Command::new(env!("CARGO_BIN_EXE_cfswarm"))
        .args(["review", s(&path), "--summary"])
        .stdout(f.try_clone().unwrap())
        .stderr(f)
        .status()
        .unwrap();
    assert!(status.success());
    let merged = std::fs::read_to_string(&both).unwrap();
    assert!(merged.starts_with("warning: "), "{merged}");
}

#[test]
fn files_that_cannot_be_reviewed_exit_1_with_a_clear_message() {
    let dir = scratch("review_cli_bad");
    let not_mcap = dir.join("notes.mcap");
    std::fs::write(&not_mcap, "flight notes, not a recording\n").unwrap();
    let out = cfswarm(&["review", s(&not_mcap), "--summary"]);
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(err.contains("is not an MCAP file"), "{err}");
    assert!(err.contains("notes.mcap"), "{err}");
    assert!(out.stdout.is_empty());

    let missing = dir.join("nowhere.mcap");
    let out = cfswarm(&["review", s(&missing)]);
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(err.contains("nowhere.mcap: no such file"), "{err}");

    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, "").unwrap();
    let out = cfswarm(&["review", s(&empty), "--json"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("is empty"));

    let out = cfswarm(&["review", s(&missing), "--json", "--summary"]);
    assert_eq!(out.status.code(), Some(2), "usage errors are clap's 2");
}

#[test]
fn json_csv_and_a_pipe_without_flags() {
    let dir = scratch("review_cli_ok");
    let flight = SyntheticFlight {
        duration_s: 6.0,
        ..Default::default()
    };
    let (path, records) = write_flight(&dir, &flight);

    let out = cfswarm(&["review", s(&path), "--json"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("--json is JSON");
    assert_eq!(v["complete"], true);
    assert_eq!(v["summary"]["messages"], records.len());
    assert_eq!(v["summary"]["drones"].as_array().map(Vec::len), Some(3));
    assert!(out.stderr.is_empty(), "{}", text(&out.stderr));

    let csv = dir.join("csv");
    let out = cfswarm(&["review", s(&path), "--csv", s(&csv)]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let said = text(&out.stdout);
    let log = record::open(&path).unwrap();
    let topics: Vec<(String, usize)> = log.topics().map(|(t, n)| (t.to_string(), n)).collect();
    assert!(
        said.starts_with(&format!("wrote {} CSV files", topics.len())),
        "{said}"
    );
    for (topic, n) in &topics {
        let name = record::csv_name(topic);
        assert!(said.contains(&name), "{said}");
        let rows = std::fs::read_to_string(csv.join(&name))
            .unwrap()
            .lines()
            .count();
        assert_eq!(rows, n + 1, "{name}: a header and a row per message");
    }

    // --csv with --json: stdout stays JSON, the CSV report goes to stderr.
    let out = cfswarm(&["review", s(&path), "--json", "--csv", s(&dir.join("csv2"))]);
    assert!(out.status.success());
    serde_json::from_slice::<serde_json::Value>(&out.stdout).expect("still JSON");
    assert!(text(&out.stderr).contains("wrote"));

    // No flag and stdout is a pipe: say so, print the summary, succeed.
    let out = cfswarm(&["review", s(&path)]);
    assert!(out.status.success());
    assert!(
        text(&out.stderr).contains("not a terminal"),
        "{}",
        text(&out.stderr)
    );
    assert!(text(&out.stdout).contains("Flight: profile synthetic-3"));
}

/// Damaged copies of a recording through `review --summary`, `--json` and `--csv`: a file with
/// its magic intact exits 0 with what it lost on stderr (first) and the rest reviewed; one
/// without is refused with exit 1 and a clear message; never a panic.
#[test]
fn damaged_files_in_every_output_mode_warn_and_exit_sensibly_never_panic() {
    use damage_support::{Layout, hostile_chunk, with_chunk_size, with_record_before_first_chunk};
    let dir = scratch("review_cli_damaged");
    let (_, bytes, _) = damage_support::small_flight(&dir);
    let l = Layout::of(&bytes);
    let (c1, c1_len, _) = l.chunks[1];
    let mut flipped = bytes.clone();
    for b in &mut flipped[c1 + c1_len / 2..c1 + c1_len / 2 + 4] {
        *b ^= 0xA5;
    }
    let mut no_magic = bytes.clone();
    no_magic[1] = b'X';
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "cut-header",
            bytes[..20].to_vec(),
            "file ends inside a record at byte 8",
        ),
        (
            "cut-chunk",
            bytes[..c1 + c1_len / 2].to_vec(),
            "file ends inside a chunk",
        ),
        (
            "cut-summary",
            bytes[..l.summary_start + 3].to_vec(),
            "inside the summary section",
        ),
        (
            "cut-footer",
            bytes[..l.footer_at + 12].to_vec(),
            "inside the summary section",
        ),
        ("flipped", flipped, "is corrupt"),
        (
            "absurd-size",
            with_chunk_size(&bytes, &l, u64::MAX - 1),
            "bytes a chunk may hold",
        ),
        (
            "inner-length",
            with_record_before_first_chunk(&bytes, &l, &hostile_chunk(0x7FFF_FFFF_FFFF_FF00, true)),
            "is corrupt",
        ),
        ("no-magic", no_magic, "is not an MCAP file (bad magic)"),
    ];
    for (name, damaged, says) in &cases {
        let path = dir.join(format!("{name}.mcap"));
        std::fs::write(&path, damaged).unwrap();
        let csv = dir.join(format!("{name}-csv"));
        for mode in [vec!["--summary"], vec!["--json"], vec!["--csv", s(&csv)]] {
            let mut args = vec!["review", s(&path)];
            args.extend(&mode);
            let out = cfswarm(&args);
            let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
            let what = format!("{name} {mode:?}: exit {:?}\n{stderr}", out.status.code());
            assert!(!stderr.contains("panicked"), "{what}");
            assert!(stderr.contains(says), "{what}");
            assert!(
                stderr.contains(&format!("{name}.mcap")),
                "names the file: {what}"
            );
            if *name == "no-magic" {
                assert_eq!(out.status.code(), Some(1), "{what}");
                assert!(stdout.is_empty(), "{what}");
                continue;
            }
            assert_eq!(out.status.code(), Some(0), "{what}");
            assert!(stderr.starts_with("warning: "), "{what}");
            match mode[0] {
                "--json" => {
                    let v: serde_json::Value = serde_json::from_str(&stdout)
                        .unwrap_or_else(|e| panic!("{what}: --json is not JSON: {e}"));
                    assert!(
                        v["warnings"].as_array().is_some_and(|w| !w.is_empty()),
                        "{what}"
                    );
                }
                "--summary" => assert!(stdout.contains("Flight: "), "{what}\n{stdout}"),
                _ => assert!(stdout.starts_with("wrote "), "{what}\n{stdout}"),
            }
        }
    }
}
