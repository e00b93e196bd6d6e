//! Independent reader: Python's `mcap` and `jsonschema` packages check a recording
//! (`tests/python/check_mcap.py`): schemas on every channel, every message valid against its
//! schema, exact Foxglove schema names and field shapes on the well-known topics.
//! Needs `python3` with `pip install mcap jsonschema`; fails saying so if they are missing.

use std::path::{Path, PathBuf};
use std::process::Command;

use cfswarm::record::synthetic::SyntheticFlight;
use cfswarm::record::{Record, RecordConfig, Recorder};

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Run the checker on `file`: (exit code, stdout + stderr).
fn check(file: &Path) -> (i32, String) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/check_mcap.py");
    let out = match Command::new("python3").arg(&script).arg(file).output() {
        Ok(out) => out,
        Err(e) => {
            panic!("cannot run python3 ({e}): install Python 3, then `pip install mcap jsonschema`")
        }
    };
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let code = out.status.code().unwrap_or(-1);
    assert_ne!(
        code, 3,
        "the Python checker needs packages: run `pip install mcap jsonschema`\n{text}"
    );
    (code, text)
}

fn record_flight(dir: &Path, extra: Option<Record>) -> PathBuf {
    let flight = SyntheticFlight {
        drones: 3,
        duration_s: 11.0,
        ..Default::default()
    };
    let rec = Recorder::create(
        dir,
        &flight.run(1_797_158_712_000_000_000),
        &RecordConfig::default(),
    )
    .unwrap();
    for m in flight.records() {
        rec.log(m.log_time_ns, m.record);
    }
    if let Some(r) = extra {
        rec.log(1, r);
    }
    rec.finish().unwrap().path
}

#[test]
fn python_mcap_and_jsonschema_accept_every_channel_and_message() {
    let dir = scratch("python-ok");
    let file = record_flight(&dir, None);
    let (code, text) = check(&file);
    println!("{text}");
    assert_eq!(code, 0, "{text}");
    assert!(text.starts_with("OK: "), "{text}");
}

#[test]
fn the_python_checker_rejects_a_channel_without_a_schema() {
    let dir = scratch("python-bad");
    let foreign = Record::Other {
        topic: "/foreign".into(),
        schema_name: String::new(),
        json: serde_json::json!({"x": 1}),
    };
    let file = record_flight(&dir, Some(foreign));
    let (code, text) = check(&file);
    assert_eq!(code, 1, "{text}");
    assert!(text.contains("channel /foreign: has no schema"), "{text}");
}
