//! What a review frame says at time t, for logs edited to contain what the synthetic flight
//! lacks: a drone whose link drops (a `disconnect` event, no telemetry after it), a planner
//! call that missed its deadline, and an emergency stop (every drone sent `stop`). Expected
//! figures are computed here from the records written, not by the player.

mod review_support;

use cfswarm::mission::snapshot::{LinkState, Phase};
use cfswarm::record::foxglove::LogLevel;
use cfswarm::record::synthetic::SyntheticFlight;
use cfswarm::record::types::{Setpoint, SetpointCommand};
use cfswarm::record::{self, EventKind, Record, RecordConfig, Stamped};
use cfswarm::ui::review::Player;
use review_support::{render, scratch, write_records};

const S: u64 = 1_000_000_000;

fn nearest_rank(samples: &[f64], q: f64) -> f64 {
    let mut v = samples.to_vec();
    v.sort_by(f64::total_cmp);
    let rank = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
    v[rank - 1]
}

/// The 8 s synthetic flight with: cf2's link lost at 3 s (nothing from cf2 after it), the
/// planner call at 2 s late, and every drone sent `stop` at 6 s.
fn edited_flight(name: &str) -> (Player, Vec<Stamped>) {
    let flight = SyntheticFlight {
        duration_s: 8.0,
        ..Default::default()
    };
    let mut records: Vec<Stamped> = flight
        .records()
        .into_iter()
        .filter(|m| !(m.record.drone() == Some("cf2") && m.log_time_ns > 3 * S))
        .filter(|m| !(matches!(m.record, Record::Setpoint { .. }) && m.log_time_ns >= 6 * S))
        .map(|mut m| {
            if let Record::Planner(p) = &mut m.record
                && m.log_time_ns == 2 * S
            {
                p.deadline_missed = true;
                p.solve_ms = 150.0;
            }
            m
        })
        .collect();
    let at = |r: &[Stamped], t| r.partition_point(|m| m.log_time_ns <= t);
    let k = at(&records, 3 * S);
    records.insert(
        k,
        Stamped::new(
            3 * S,
            Record::event(
                3 * S,
                LogLevel::Error,
                EventKind::Disconnect,
                Some("cf2"),
                "link lost: no acks for 0.5 s",
            ),
        ),
    );
    let k = at(&records, 6 * S);
    for d in ["cf1", "cf3"] {
        records.insert(
            k,
            Stamped::new(
                6 * S,
                Record::Setpoint {
                    drone: d.into(),
                    msg: Setpoint {
                        timestamp: Default::default(),
                        command: SetpointCommand::Stop,
                    },
                },
            ),
        );
    }
    let dir = scratch(name);
    let config = RecordConfig {
        queue_capacity: records.len() + 16,
        ..Default::default()
    };
    let path = write_records(&dir, &flight, &records, &config);
    (Player::new(record::open(&path).unwrap()), records)
}

#[test]
fn a_lost_link_shows_from_its_event_on_with_the_reason() {
    let (mut p, _) = edited_flight("review_frames_link");
    p.seek_to(2.9);
    let s = p.snapshot();
    assert_eq!(s.drones[1].link, LinkState::Connected);
    p.seek_to(4.0);
    let s = p.snapshot();
    assert_eq!(
        s.drones[1].link,
        LinkState::Lost("link lost: no acks for 0.5 s".into())
    );
    assert_eq!(s.drones[0].link, LinkState::Connected);
    let screen = render(&s, 120, 40).join("\n");
    assert!(screen.contains("2/3 connected"), "{screen}");
    assert!(screen.contains("LOST"), "{screen}");
    assert!(screen.contains("link lost: no acks for 0.5 s"), "{screen}");
}

#[test]
fn planner_figures_cover_the_calls_up_to_t() {
    let (mut p, records) = edited_flight("review_frames_planner");
    let solves_up_to = |t_ns: u64| -> Vec<f64> {
        records
            .iter()
            .filter_map(|m| match &m.record {
                Record::Planner(c) if m.log_time_ns <= t_ns => Some(c.solve_ms),
                _ => None,
            })
            .collect()
    };
    p.seek_to(1.95);
    let before = p.snapshot().planner;
    assert_eq!(before.deadline_misses, 0);
    assert_eq!(before.status, "solved");
    p.seek_to(2.0);
    let at = p.snapshot().planner;
    assert_eq!((at.deadline_misses, at.calls), (1, 21));
    assert_eq!(at.status, "late (holding)");
    assert!(at.holding);
    assert_eq!(at.last_ms, 150.0);
    let solves = solves_up_to(2 * S);
    assert_eq!(at.p50_ms, nearest_rank(&solves, 0.5));
    assert_eq!(at.p99_ms, nearest_rank(&solves, 0.99));
    assert_eq!(at.p99_ms, 150.0, "the late call is the slowest so far");
    p.seek_to(5.0);
    let later = p.snapshot().planner;
    assert_eq!(later.status, "solved");
    assert_eq!(
        later.deadline_misses, 1,
        "misses count the whole flight so far"
    );
    let solves = solves_up_to(5 * S);
    assert_eq!(later.p50_ms, nearest_rank(&solves, 0.5));
    assert_eq!(later.p99_ms, nearest_rank(&solves, 0.99));
    assert_eq!(later.period_ms, 100.0);
}

#[test]
fn an_all_stop_in_the_air_is_shown_as_stopped() {
    let (mut p, _) = edited_flight("review_frames_stop");
    p.seek_to(5.9);
    assert_eq!(p.snapshot().phase, Phase::Flying);
    p.seek_to(6.0);
    let s = p.snapshot();
    assert_eq!(s.phase, Phase::Stopped);
    assert_eq!(s.drones[0].command, "stop (motors off)");
    p.seek_to(7.5);
    let s = p.snapshot();
    assert!(
        s.drones[2].command.starts_with("stop (motors off) ("),
        "an old setpoint says how old: {}",
        s.drones[2].command
    );
    let header = render(&s, 120, 40)[0].clone();
    assert!(header.contains("STOPPED"), "{header}");
}
