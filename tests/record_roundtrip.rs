//! Round trip: a synthetic multi-drone flight goes through the real `Recorder` (via the
//! `Logbook` the console uses) and comes back from the file with the same records, the same
//! run information and the same `FlightSummary` the live accumulator produced.

use std::path::PathBuf;

use cfswarm::record::synthetic::SyntheticFlight;
use cfswarm::record::{self, EventKind, Kind, Logbook, RecordConfig, Recorder};

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

const START_UNIX_NS: u64 = 1_797_158_712_000_000_000; // 2026-12-13T10:45:12Z

#[test]
fn a_recorded_flight_reads_back_with_the_same_records_and_summary() {
    let dir = scratch("roundtrip");
    let flight = SyntheticFlight {
        drones: 4,
        duration_s: 16.0,
        ..Default::default()
    };
    let run = flight.run(START_UNIX_NS);
    let records = flight.records();
    let recorder = Recorder::create(&dir, &run, &RecordConfig::default()).unwrap();
    assert_eq!(
        recorder.path().file_name().unwrap(),
        "20261213T104512Z-synthetic-4.mcap"
    );
    let mut book = Logbook::new(run.clone(), Some(recorder));
    for m in &records {
        assert!(
            book.log(m.log_time_ns, m.record.clone()),
            "nothing may drop here"
        );
    }
    let (live, report) = book.finish();
    let report = report.unwrap().unwrap();
    assert_eq!(report.messages, records.len() as u64);
    assert_eq!(report.dropped, 0);
    assert!(report.chunks >= 1);
    println!(
        "{} messages, {} chunks, {} bytes ({:.1} bytes/message)",
        report.messages,
        report.chunks,
        report.bytes,
        report.bytes as f64 / report.messages as f64
    );

    let log = record::open(&report.path).unwrap();
    assert!(log.is_complete(), "warnings: {:?}", log.warnings());
    assert!(log.warnings().is_empty(), "{:?}", log.warnings());
    assert_eq!(log.messages().len(), records.len());
    assert_eq!(
        log.messages(),
        &records[..],
        "every record comes back unchanged"
    );

    assert_eq!(log.run(), &run, "metadata and attachment give back the run");
    assert_eq!(log.profile_text(), Some(run.profile_text.as_str()));
    assert_eq!(log.attachments()[0].name, "synthetic-4.toml");

    let from_file = log.summary();
    assert_eq!(from_file, live, "live and file summaries must agree");
    assert_eq!(from_file.per_topic, report.per_topic);
    assert_eq!(from_file.start_utc, "2026-12-13T10:45:12.000Z");
    assert_eq!(from_file.drones.len(), 4);
    let sep = from_file.separation.as_ref().unwrap();
    assert!(
        sep.min_distance_m < 0.3,
        "the synthetic flight routes two drones inside Δ"
    );
    assert!(!from_file.alarms.is_empty());
    assert!(from_file.planner.as_ref().unwrap().calls > 100);
    assert!(from_file.drones.iter().all(|d| d.targets_total >= 3));
    // `cfswarm review FILE --summary --json` prints the review; it parses back.
    let json = serde_json::to_value(log.review()).unwrap();
    assert_eq!(json["complete"], true);
    let parsed: record::FlightSummary = serde_json::from_value(json["summary"].clone()).unwrap();
    assert_eq!(parsed, from_file);
    println!("{}", log.review());
}

#[test]
fn the_flight_log_supports_stepping_through_time() {
    let dir = scratch("stepping");
    let flight = SyntheticFlight {
        drones: 2,
        duration_s: 12.0,
        ..Default::default()
    };
    let run = flight.run(START_UNIX_NS);
    let recorder = Recorder::create(&dir, &run, &RecordConfig::default()).unwrap();
    for m in flight.records() {
        recorder.log(m.log_time_ns, m.record);
    }
    let log = record::open(recorder.finish().unwrap().path).unwrap();

    // Log-time order, and per-topic access.
    assert!(
        log.messages()
            .windows(2)
            .all(|w| w[0].log_time_ns <= w[1].log_time_ns)
    );
    let states: Vec<_> = log.topic("/cf2/state").collect();
    assert_eq!(states.len(), 1201, "100 Hz for 12 s, both ends included");
    assert!(states.iter().all(|m| m.record.kind() == Kind::State));
    assert_eq!(log.drones(), ["cf1", "cf2"]);
    assert_eq!(log.states("cf2").count(), 1201);
    assert_eq!(
        log.targets("cf1").count(),
        3,
        "take-off and two formation changes"
    );
    assert_eq!(log.separations().count(), log.planner_calls().count());

    // The state shown at t = 5.005 s is the one logged at 5.00 s.
    let at = log.latest("/cf2/state", 5_005_000_000).unwrap();
    assert_eq!(at.log_time_ns, 5_000_000_000);
    assert!(log.latest("/cf2/state", 0).is_some());
    let w = log.window(1_000_000_000, 2_000_000_000);
    assert!(
        w.iter()
            .all(|m| (1_000_000_000..2_000_000_000).contains(&m.log_time_ns))
    );
    assert_eq!(log.index_at(u64::MAX), log.messages().len());

    // Events and alarms with their times.
    let events = log.events();
    assert!(events.iter().any(|e| e.kind == Some(EventKind::Takeoff)));
    let alarms = log.alarms();
    assert!(!alarms.is_empty());
    assert!(
        alarms.iter().all(|a| a.t_ns >= 10_000_000_000),
        "the close pass is in formation 2"
    );
}

#[test]
fn csv_export_writes_one_flat_file_per_topic() {
    let dir = scratch("csv");
    let flight = SyntheticFlight {
        drones: 2,
        duration_s: 3.0,
        ..Default::default()
    };
    let run = flight.run(START_UNIX_NS);
    let recorder = Recorder::create(&dir, &run, &RecordConfig::default()).unwrap();
    for m in flight.records() {
        recorder.log(m.log_time_ns, m.record);
    }
    let log = record::open(recorder.finish().unwrap().path).unwrap();
    let out = dir.join("csv");
    let files = record::export_csv(&log, &out).unwrap();
    assert_eq!(files.len(), log.topics().count());

    let state = std::fs::read_to_string(out.join("cf1_state.csv")).unwrap();
    let mut lines = state.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(&header[..2], ["log_time_ns", "t_s"]);
    let x = header.iter().position(|c| *c == "position_m.x").unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), log.topic("/cf1/state").count());
    let first = log.topic("/cf1/state").next().unwrap();
    let cfswarm::record::Record::State { msg, .. } = &first.record else {
        panic!()
    };
    assert_eq!(rows[0][x].parse::<f64>().unwrap(), msg.position_m.x);
    assert!(rows.iter().all(|r| r.len() == header.len()));

    let sep = std::fs::read_to_string(out.join("separation.csv")).unwrap();
    assert!(sep.lines().next().unwrap().contains("pairs[0].distance_m"));
    let planner = std::fs::read_to_string(out.join("planner.csv")).unwrap();
    let header: Vec<&str> = planner.lines().next().unwrap().split(',').collect();
    let res = header
        .iter()
        .position(|c| *c == "admm_primal_residual")
        .unwrap();
    let row1: Vec<&str> = planner.lines().nth(1).unwrap().split(',').collect();
    assert_eq!(
        row1[res].split(' ').count(),
        5,
        "a flat residual array stays in one cell"
    );
}
