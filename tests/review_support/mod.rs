//! Shared fixtures of the review tests: synthetic recordings written through the real
//! recorder, and a TestBackend renderer.
#![allow(dead_code)] // each test file uses its own subset

use std::path::{Path, PathBuf};

use cfswarm::mission::snapshot::Snapshot;
use cfswarm::record::synthetic::SyntheticFlight;
use cfswarm::record::{RecordConfig, Recorder, Stamped};
use cfswarm::ui::{self, UiState};
use ratatui::Terminal;
use ratatui::backend::TestBackend;

/// A fresh scratch directory under the target dir.
pub fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// Write `records` of `flight` as a recording in `dir`; returns its path.
pub fn write_records(
    dir: &Path,
    flight: &SyntheticFlight,
    records: &[Stamped],
    config: &RecordConfig,
) -> PathBuf {
    let rec =
        Recorder::create(dir, &flight.run(1_700_000_000_000_000_000), config).expect("recorder");
    for m in records {
        assert!(rec.log(m.log_time_ns, m.record.clone()), "queue full");
    }
    rec.finish().expect("finish").path
}

/// Write the synthetic `flight` in `dir`; returns the path and the records written.
pub fn write_flight(dir: &Path, flight: &SyntheticFlight) -> (PathBuf, Vec<Stamped>) {
    let records = flight.records();
    let config = RecordConfig {
        queue_capacity: records.len() + 16,
        ..Default::default()
    };
    (write_records(dir, flight, &records, &config), records)
}

/// The screen for `s` on a `w × h` test terminal, one string per row.
pub fn render(s: &Snapshot, w: u16, h: u16) -> Vec<String> {
    let mut terminal = Terminal::new(TestBackend::new(w, h)).expect("test backend");
    terminal
        .draw(|f| ui::draw(f, s, &UiState::default()))
        .expect("drawing on a test backend");
    let buf = terminal.backend().buffer().clone();
    (0..buf.area.height)
        .map(|y| {
            (0..buf.area.width)
                .map(|x| buf[(x, y)].symbol().to_string())
                .collect::<String>()
        })
        .collect()
}
