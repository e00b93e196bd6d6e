//! The recordings of real `cfswarm fly --headless` runs (the binary, not the library):
//! - a finished flight's log passes the independent Python reader (`mcap` + `jsonschema`:
//!   schemas on every channel, every message valid, exact `foxglove.*` shapes), and the
//!   summary `cfswarm review --summary` prints from it states the minimum separation the
//!   flight printed;
//! - a flight killed with SIGKILL mid-air leaves a file that reads up to its last complete
//!   chunk, with every drone's states until shortly before the kill.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use cfswarm::record;

fn bin() -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_cfswarm"));
    cmd.env(cfswarm::link::toc_cache::ENV, common::toc_cache_dir());
    cmd
}

fn only_mcap(dir: &Path) -> PathBuf {
    let files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    assert_eq!(
        files.len(),
        1,
        "one recording expected in {}: {files:?}",
        dir.display()
    );
    files[0].clone()
}

/// The figure after `label` on the line that contains it, e.g. "minimum separation: 0.467 m".
fn figure_after(text: &str, label: &str) -> f64 {
    let line = text
        .lines()
        .find(|l| l.contains(label))
        .unwrap_or_else(|| panic!("no `{label}` in:\n{text}"));
    let rest = &line[line.find(label).unwrap() + label.len()..];
    rest.split_whitespace()
        .find_map(|w| w.trim_end_matches(['m', ',']).parse().ok())
        .unwrap_or_else(|| panic!("no number after `{label}` in `{line}`"))
}

#[test]
fn a_finished_flight_log_passes_the_python_reader_and_reviews_to_the_same_figures() {
    let logs = common::temp_dir("fly-log-ok");
    let out = bin()
        .args(["fly", "--fast", "--log-dir"])
        .arg(&logs)
        .output()
        .expect("run cfswarm");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "flight failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("result: ok"), "{stdout}");
    let flown = figure_after(&stdout, "minimum separation:");
    let file = only_mcap(&logs);

    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/check_mcap.py");
    let py = Command::new("python3")
        .arg(&script)
        .arg(&file)
        .output()
        .expect("python3 runs (install Python 3 and `pip install mcap jsonschema`)");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&py.stdout),
        String::from_utf8_lossy(&py.stderr)
    );
    assert_ne!(
        py.status.code(),
        Some(3),
        "run `pip install mcap jsonschema`:\n{text}"
    );
    assert!(
        py.status.success(),
        "the independent reader rejected the log:\n{text}"
    );

    let review = bin()
        .args(["review", "--summary"])
        .arg(&file)
        .output()
        .expect("run cfswarm review");
    let summary = String::from_utf8_lossy(&review.stdout);
    assert!(review.status.success(), "{summary}");
    let reviewed = figure_after(&summary, "Minimum separation");
    // The planner's budget figures, printed by the flight and read back by the review.
    assert!(
        stdout.contains("0 missed deadlines, 0 over budget"),
        "planner figures in the flight's summary:\n{stdout}"
    );
    assert!(
        summary.contains("deadline misses 0; over budget 0"),
        "planner figures in the review summary:\n{summary}"
    );
    assert!(
        (reviewed - flown).abs() < 5e-4,
        "review says {reviewed} m, the flight printed {flown} m\n{summary}"
    );
    let _ = std::fs::remove_dir_all(logs);
}

#[test]
fn a_flight_killed_mid_air_leaves_a_readable_log() {
    let logs = common::temp_dir("fly-log-kill");
    let mut child = bin()
        .args(["fly", "--headless", "--log-dir"])
        .arg(&logs)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn cfswarm");
    // Real time: wait until the drones are flying their first formation, then kill -9.
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        use std::io::BufRead;
        for line in std::io::BufReader::new(stdout)
            .lines()
            .map_while(Result::ok)
        {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let deadline = Instant::now() + Duration::from_secs(40);
    loop {
        let line = rx
            .recv_timeout(deadline.saturating_duration_since(Instant::now()))
            .expect("the flight reaches its first formation");
        if line.contains("formation 1/2") {
            break;
        }
    }
    std::thread::sleep(Duration::from_secs(3));
    child.kill().expect("SIGKILL");
    let _ = child.wait();

    let file = only_mcap(&logs);
    let log = record::open(&file).expect("a killed flight's log still opens");
    assert!(!log.is_complete(), "no footer after SIGKILL");
    assert!(
        log.warnings()
            .iter()
            .any(|w| w.contains("summary and index missing")),
        "{:?}",
        log.warnings()
    );
    // States of every drone, flying, up to within the flush interval (1 s) + a chunk of the kill.
    let events = log.events();
    let formation = events
        .iter()
        .find(|e| e.message.contains("formation 1/2"))
        .expect("the formation event was flushed");
    for d in ["cf1", "cf2", "cf3"] {
        let last = log
            .states(d)
            .last()
            .unwrap_or_else(|| panic!("{d} has states"));
        assert!(
            last.0 > formation.t_ns + 1_000_000_000,
            "{d}: states end {:.2} s before the kill window",
            (formation.t_ns as f64 - last.0 as f64) * 1e-9
        );
        assert!(
            last.1.position_m.z > 0.3,
            "{d} was flying: {:?}",
            last.1.position_m
        );
    }
    let _ = std::fs::remove_dir_all(logs);
}
