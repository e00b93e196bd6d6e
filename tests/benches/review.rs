//! Review benchmarks on a 10-minute, 10-drone synthetic recording (state 100 Hz, setpoints
//! 50 Hz, link / planner / separation / plans 10 Hz): reading the file, indexing it for
//! playback, and what one frame costs — a seek to a random time plus building the snapshot,
//! and that plus drawing it on a 160 × 48 `TestBackend`.
//!
//! Run: `cargo bench --bench review`. The recording is written once into the target dir and
//! reused by later runs.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use ratatui::Terminal;
use ratatui::backend::TestBackend;

use cfswarm::record::synthetic::SyntheticFlight;
use cfswarm::record::{self, RecordConfig, Recorder};
use cfswarm::ui::review::Player;
use cfswarm::ui::{self, UiState};

fn flight() -> SyntheticFlight {
    SyntheticFlight {
        drones: 10,
        duration_s: 600.0,
        state_hz: 100.0,
        setpoint_hz: 50.0,
        link_hz: 10.0,
        planner_hz: 10.0,
        scene_hz: 10.0,
        ladder_hz: 0.0,
        formation_period_s: 20.0,
        ..Default::default()
    }
}

/// The recording, written on first use.
fn recording() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("bench-review");
    let path = dir.join("ten-drones-ten-minutes.mcap");
    if path.exists() {
        return path;
    }
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let f = flight();
    let records = f.records();
    let config = RecordConfig {
        queue_capacity: records.len() + 16,
        ..Default::default()
    };
    let rec = Recorder::create_at(&path, &f.run(0), &config).unwrap();
    for m in records {
        rec.log(m.log_time_ns, m.record);
    }
    let report = rec.finish().unwrap();
    assert_eq!(report.dropped, 0);
    path
}

/// Deterministic pseudo-random times over `[0, end_s]`.
fn times(end_s: f64, n: usize) -> Vec<f64> {
    let mut x = 0x2545_F491_4F6C_DD1Du64;
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 * end_s
        })
        .collect()
}

fn review(c: &mut Criterion) {
    let path = recording();
    let t0 = Instant::now();
    let log = record::open(&path).unwrap();
    let read_s = t0.elapsed().as_secs_f64();
    let messages = log.messages().len();
    let t1 = Instant::now();
    let mut player = Player::new(log);
    let index_s = t1.elapsed().as_secs_f64();
    println!(
        "10 drones, 600 s: {messages} messages, {} bytes; read in {read_s:.2} s, indexed in \
         {index_s:.3} s",
        std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0)
    );
    let end_s = player.playback().end_s();
    let ts = times(end_s, 1024);

    let mut group = c.benchmark_group("review");
    group.measurement_time(Duration::from_secs(5));
    let mut k = 0;
    group.bench_function("seek_and_snapshot", |b| {
        b.iter(|| {
            k = (k + 1) % ts.len();
            player.seek_to(ts[k]);
            player.snapshot()
        })
    });
    let mut terminal = Terminal::new(TestBackend::new(160, 48)).unwrap();
    let state = UiState::default();
    group.bench_function("seek_snapshot_and_draw_160x48", |b| {
        b.iter(|| {
            k = (k + 1) % ts.len();
            player.seek_to(ts[k]);
            let s = player.snapshot();
            terminal.draw(|f| ui::draw(f, &s, &state)).unwrap();
        })
    });
    group.finish();
}

criterion_group!(benches, review);
criterion_main!(benches);
