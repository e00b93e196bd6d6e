//! Back-pressure: a recorder with a tiny queue under a flood drops records instead of
//! making the caller wait, counts every drop, and says so in the file.

use std::path::PathBuf;

use cfswarm::record::scene::{self, SceneDrone, SceneInput};
use cfswarm::record::{self, EventKind, Record, RecordConfig, Recorder, RunInfo};

#[test]
fn a_flooded_recorder_counts_drops_and_never_makes_the_caller_wait() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("drops");
    let _ = std::fs::remove_dir_all(&dir);
    let config = RecordConfig {
        queue_capacity: 16,
        flush_interval_ms: 50,
        ..Default::default()
    };
    let rec = Recorder::create(&dir, &RunInfo::new("flood", 0), &config).unwrap();
    let sink = rec.sink();
    // Large scene updates: each costs the writer far more than the caller's try_send.
    let drones: Vec<SceneDrone> = (0..10)
        .map(|i| SceneDrone {
            name: format!("cf{i}"),
            position_m: [i as f64, 0.0, 1.0],
            target_m: Some([i as f64, 1.0, 1.0]),
            plan_m: vec![[i as f64, 0.5, 1.0]; 20],
        })
        .collect();
    let mut accepted = 0u64;
    let attempts = 20_000u64;
    for k in 0..attempts {
        let input = SceneInput {
            t_ns: k * 1_000_000,
            drones: drones.clone(),
            ..Default::default()
        };
        let r = Record::Scene(scene::update(&input));
        // Half from the recorder, half from a cloned sink, as planner threads would.
        let ok = if k % 2 == 0 {
            rec.log(k * 1_000_000, r)
        } else {
            sink.log(k * 1_000_000, r)
        };
        accepted += u64::from(ok);
    }
    let dropped = rec.dropped();
    assert_eq!(accepted + dropped, attempts);
    assert!(
        dropped > 0,
        "a 16-record queue cannot absorb a flood of 20000 scene updates"
    );
    assert!(accepted >= 16);

    let report = rec.finish().unwrap();
    assert_eq!(report.dropped, dropped);
    assert_eq!(report.dropped_per_kind.get("scene"), Some(&dropped));
    assert_eq!(report.per_topic["/scene"], accepted);
    // Records sent after finish are dropped and counted, not lost silently or blocking.
    assert!(!sink.log(0, Record::Scene(Default::default())));
    assert_eq!(sink.dropped(), dropped + 1);

    let log = record::open(&report.path).unwrap();
    assert!(log.warnings().is_empty(), "{:?}", log.warnings());
    assert_eq!(log.topic("/scene").count() as u64, accepted);
    let notes: Vec<_> = log
        .events()
        .into_iter()
        .filter(|e| e.kind == Some(EventKind::Recorder))
        .collect();
    assert!(
        !notes.is_empty(),
        "drops are noted in the file as they happen"
    );
    assert!(
        notes
            .last()
            .unwrap()
            .message
            .ends_with(&format!("({dropped} in total)")),
        "{:?}",
        notes.last()
    );
    assert_eq!(log.dropped(), dropped);
    let summary = log.summary();
    assert_eq!(summary.dropped, dropped);
    assert!(
        !summary.per_topic.contains_key("/events"),
        "recorder notes are not flight events"
    );
    println!("{attempts} attempts: {accepted} written, {dropped} dropped");
}
