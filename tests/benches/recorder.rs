//! Recorder benchmarks: how many messages per second the writer thread sustains (JSON
//! encoding, zstd chunks, file writes, from the first `log` to a finished file), and how many
//! bytes a drone-minute of flight costs on disk.
//!
//! Run: `cargo bench --bench recorder`.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput, criterion_group, criterion_main};

use cfswarm::record::synthetic::SyntheticFlight;
use cfswarm::record::{RecordConfig, Recorder, Stamped};

fn scratch() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("bench-recorder");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Record `records` with a queue large enough that nothing drops; (elapsed, file bytes).
fn record(records: &[Stamped], flight: &SyntheticFlight, dir: &std::path::Path) -> (Duration, u64) {
    let config = RecordConfig {
        queue_capacity: records.len() + 16,
        ..Default::default()
    };
    let rec = Recorder::create(dir, &flight.run(0), &config).unwrap();
    let start = Instant::now();
    for m in records {
        rec.log(m.log_time_ns, m.record.clone());
    }
    let report = rec.finish().unwrap();
    let elapsed = start.elapsed();
    assert_eq!(report.dropped, 0);
    std::fs::remove_file(&report.path).unwrap();
    (elapsed, report.bytes)
}

/// The brief's 10-drone flight: state at 100 Hz; setpoints, link and planner at 10 Hz.
fn ten_drones(setpoint_hz: f64, scene_hz: f64) -> SyntheticFlight {
    SyntheticFlight {
        drones: 10,
        duration_s: 60.0,
        state_hz: 100.0,
        setpoint_hz,
        link_hz: 10.0,
        planner_hz: 10.0,
        scene_hz,
        ladder_hz: 0.0,
        ..Default::default()
    }
}

fn bytes_per_drone_minute(dir: &std::path::Path) {
    for (label, flight) in [
        (
            "state 100 Hz + setpoint/link/planner 10 Hz",
            ten_drones(10.0, 0.0),
        ),
        (
            "… + setpoints 100 Hz, scene/tf/plan 10 Hz",
            ten_drones(100.0, 10.0),
        ),
    ] {
        let records = flight.records();
        let (elapsed, bytes) = record(&records, &flight, dir);
        let drone_minutes = flight.drones as f64 * flight.duration_s / 60.0;
        println!(
            "10 drones, 60 s, {label}: {} messages, {bytes} bytes = {:.0} bytes/drone-minute \
             ({:.1} KiB), {:.1} bytes/message, written in {:.2} s",
            records.len(),
            bytes as f64 / drone_minutes,
            bytes as f64 / drone_minutes / 1024.0,
            bytes as f64 / records.len() as f64,
            elapsed.as_secs_f64()
        );
    }
}

fn writer_throughput(c: &mut Criterion) {
    let dir = scratch();
    bytes_per_drone_minute(&dir);

    let mut group = c.benchmark_group("recorder");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(10));
    for (name, flight) in [
        ("telemetry_mix", ten_drones(10.0, 0.0)),
        ("with_scene", ten_drones(100.0, 10.0)),
    ] {
        let flight = SyntheticFlight {
            duration_s: 10.0,
            ..flight
        };
        let records = flight.records();
        group.throughput(Throughput::Elements(records.len() as u64));
        group.bench_function(name, |b| {
            b.iter_custom(|iters| (0..iters).map(|_| record(&records, &flight, &dir).0).sum())
        });
    }
    group.finish();
}

criterion_group!(benches, writer_throughput);
criterion_main!(benches);
