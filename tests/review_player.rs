//! Playback semantics on the player itself (positions after actions), event and alarm jumps,
//! and the driver task on tokio's paused clock (virtual time): what it publishes, and how far
//! playback moves per second of time at each speed.

mod review_support;

use cfswarm::record::synthetic::SyntheticFlight;
use cfswarm::record::{self, Record};
use cfswarm::ui::ReviewAction;
use cfswarm::ui::review::{Player, STEP_S, drive};
use review_support::{scratch, write_flight};
use tokio::sync::{mpsc, watch};

fn player(name: &str, duration_s: f64) -> (Player, Vec<record::Stamped>) {
    let dir = scratch(name);
    let flight = SyntheticFlight {
        duration_s,
        ..Default::default()
    };
    let (path, records) = write_flight(&dir, &flight);
    (Player::new(record::open(&path).unwrap()), records)
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-9
}

#[test]
fn play_pause_speed_step_and_seek_move_the_position_as_asked() {
    let (mut p, _) = player("review_player_semantics", 20.0);
    assert_eq!(
        (p.t_s(), p.playback().playing()),
        (0.0, false),
        "starts paused at 0"
    );
    assert_eq!(p.playback().end_s(), 20.0);

    p.apply(ReviewAction::TogglePlay);
    assert!(p.playback().playing());
    p.advance(1.5);
    assert!(close(p.t_s(), 1.5), "{}", p.t_s());
    p.apply(ReviewAction::Faster);
    p.apply(ReviewAction::Faster);
    assert_eq!(p.playback().speed(), 4.0);
    p.advance(0.5);
    assert!(close(p.t_s(), 3.5), "{}", p.t_s());
    p.apply(ReviewAction::Slower);
    p.apply(ReviewAction::Slower);
    p.apply(ReviewAction::Slower);
    p.apply(ReviewAction::Slower);
    assert_eq!(p.playback().speed(), 0.25);
    p.advance(2.0);
    assert!(close(p.t_s(), 4.0), "{}", p.t_s());
    p.apply(ReviewAction::TogglePlay);
    p.advance(5.0);
    assert!(close(p.t_s(), 4.0), "paused: no movement");

    // Steps pause and move by one step.
    p.apply(ReviewAction::TogglePlay);
    p.apply(ReviewAction::StepForward);
    assert!(!p.playback().playing());
    assert!(close(p.t_s(), 4.0 + STEP_S));
    p.apply(ReviewAction::StepBack);
    p.apply(ReviewAction::StepBack);
    assert!(close(p.t_s(), 4.0 - STEP_S));

    // Seeks keep the play state and clamp to the log.
    p.apply(ReviewAction::Seek { delta_s: 10.0 });
    assert!(close(p.t_s(), 13.9));
    p.apply(ReviewAction::Seek { delta_s: 10.0 });
    assert_eq!(p.t_s(), 20.0);
    p.apply(ReviewAction::Seek { delta_s: -100.0 });
    assert_eq!(p.t_s(), 0.0);
    p.apply(ReviewAction::StepBack);
    assert_eq!(p.t_s(), 0.0);

    // Playing into the end stops there; play again restarts.
    p.seek_to(19.0);
    for _ in 0..8 {
        p.apply(ReviewAction::Faster);
    }
    assert_eq!(p.playback().speed(), 16.0);
    p.apply(ReviewAction::TogglePlay);
    p.advance(1.0);
    assert_eq!((p.t_s(), p.playback().playing()), (20.0, false));
    p.apply(ReviewAction::TogglePlay);
    assert_eq!((p.t_s(), p.playback().playing()), (0.0, true));
    assert!(
        !p.apply(ReviewAction::Quit),
        "quit tells the driver to stop"
    );
}

#[test]
fn event_jumps_visit_every_distinct_event_time_both_ways() {
    let (mut p, records) = player("review_player_events", 20.0);
    let mut times: Vec<f64> = records
        .iter()
        .filter(|m| matches!(m.record, Record::Event(_)))
        .map(|m| m.t_s())
        .collect();
    times.dedup();
    assert!(times.len() >= 5, "{times:?}");
    assert_eq!(times[0], 0.0);
    // From 0 (an event time itself) forward through the rest.
    let mut seen = vec![p.t_s()];
    loop {
        let before = p.t_s();
        p.apply(ReviewAction::NextEvent);
        if p.t_s() == before {
            break;
        }
        seen.push(p.t_s());
    }
    assert_eq!(seen, times);
    // And back again.
    let mut back = vec![p.t_s()];
    loop {
        let before = p.t_s();
        p.apply(ReviewAction::PrevEvent);
        if p.t_s() == before {
            break;
        }
        back.push(p.t_s());
    }
    back.reverse();
    assert_eq!(back, times);
    // Between events, the jumps go to the neighbours; the event list shows what happened so far.
    p.seek_to(7.3);
    let shown = p.snapshot().events.len();
    assert_eq!(shown, records_before(&records, 7.3));
    p.apply(ReviewAction::PrevEvent);
    assert_eq!(p.t_s(), 5.0, "formation 1 at 5 s");
    p.seek_to(7.3);
    p.apply(ReviewAction::NextEvent);
    assert_eq!(p.t_s(), 10.0, "formation 2 at 10 s");
}

fn records_before(records: &[record::Stamped], t_s: f64) -> usize {
    records
        .iter()
        .filter(|m| matches!(m.record, Record::Event(_)) && m.t_s() <= t_s)
        .count()
}

#[test]
fn next_alarm_finds_each_onset_once_and_stays_put_after_the_last() {
    let (mut p, _) = player("review_player_alarms", 20.0);
    p.apply(ReviewAction::TogglePlay);
    p.apply(ReviewAction::NextAlarm);
    let first = p.t_s();
    assert!(first > 10.0 && first < 15.0, "{first}");
    assert!(!p.playback().playing());
    p.apply(ReviewAction::NextAlarm);
    assert_eq!(p.t_s(), first, "the synthetic flight has one alarm episode");
    let s = p.snapshot();
    assert!(s.separations.min_so_far_m.is_some());
}

#[tokio::test(start_paused = true)]
async fn the_driver_plays_in_time_and_publishes_after_every_action() {
    let (p, _) = player("review_player_driver", 20.0);
    let (snap_tx, mut snap_rx) = watch::channel(Default::default());
    let (tx, rx) = mpsc::channel(8);
    let task = tokio::spawn(drive(p, rx, snap_tx, 30.0));
    snap_rx.changed().await.unwrap();
    assert_eq!(snap_rx.borrow_and_update().t_s, 0.0);

    tx.send(ReviewAction::Faster).await.unwrap(); // ×2
    tx.send(ReviewAction::TogglePlay).await.unwrap();
    tokio::time::sleep(std::time::Duration::from_secs(3)).await;
    let t = snap_rx.borrow_and_update().t_s;
    assert!((t - 6.0).abs() < 0.1, "3 s at ×2: {t}");
    assert!(snap_rx.borrow().review.as_ref().unwrap().playing);

    tx.send(ReviewAction::TogglePlay).await.unwrap();
    tokio::time::sleep(std::time::Duration::from_secs(5)).await;
    let paused_at = snap_rx.borrow_and_update().t_s;
    assert!((paused_at - 6.0).abs() < 0.1, "{paused_at}");
    assert!(!snap_rx.borrow().review.as_ref().unwrap().playing);

    tx.send(ReviewAction::Seek { delta_s: -10.0 })
        .await
        .unwrap();
    snap_rx.changed().await.unwrap();
    assert_eq!(snap_rx.borrow_and_update().t_s, 0.0);
    tx.send(ReviewAction::Quit).await.unwrap();
    let p = task.await.unwrap();
    assert_eq!(p.t_s(), 0.0);
}
