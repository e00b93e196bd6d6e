//! The review screen on ratatui's `TestBackend`: a synthetic flight recorded through the
//! real recorder and read back with `record::open`, whose cf1 is routed within Δ of cf2 once.
//! `NextAlarm` must land on the first separation sample that raised the alarm (found here
//! from the records written, not from the player), and the screen must show it.

mod review_support;

use cfswarm::mission::snapshot::AlarmLevel;
use cfswarm::record::synthetic::SyntheticFlight;
use cfswarm::record::{self, Record};
use cfswarm::ui::ReviewAction;
use cfswarm::ui::review::Player;
use review_support::{render, scratch, write_flight};

/// (time s, pair a, pair b, distance m) of the first alarmed separation sample, and of the
/// first one below Δ.
fn first_alarm(records: &[record::Stamped]) -> ((f64, String, String, f64), f64) {
    let mut alarm = None;
    let mut violation = None;
    for m in records {
        if let Record::Separation(s) = &m.record {
            let d = s.min_distance_m.unwrap_or(f64::NAN);
            if s.alarm && alarm.is_none() {
                alarm = Some((m.t_s(), s.min_a.clone(), s.min_b.clone(), d));
            }
            if d < s.delta_m && violation.is_none() {
                violation = Some(m.t_s());
            }
        }
    }
    (
        alarm.expect("the synthetic flight has an alarm"),
        violation.expect("and a violation"),
    )
}

#[test]
fn next_alarm_shows_the_alarm_its_pair_distance_and_time() {
    let dir = scratch("review_screen_alarm");
    let flight = SyntheticFlight::default();
    let (path, records) = write_flight(&dir, &flight);
    let ((t_alarm, a, b, d), t_violation) = first_alarm(&records);
    assert!(
        t_alarm > 1.0 && t_violation > t_alarm,
        "{t_alarm} {t_violation}"
    );

    let mut player = Player::new(record::open(&path).unwrap());
    // Half a second before the alarm: the banner is clear.
    player.seek_to(t_alarm - 0.5);
    let before = player.snapshot();
    assert_eq!(before.separations.alarm, AlarmLevel::Clear);
    let screen = render(&before, 120, 40);
    assert!(
        screen[2].contains("separation ok"),
        "banner before the alarm:\n{}",
        screen.join("\n")
    );
    assert!(!screen.join("\n").contains("SEPARATION"));

    player.apply(ReviewAction::NextAlarm);
    assert!(
        (player.t_s() - t_alarm).abs() < 1e-9,
        "{} vs {t_alarm}",
        player.t_s()
    );
    assert!(!player.playback().playing(), "a jump to an alarm pauses");
    let at = player.snapshot();
    assert_ne!(at.separations.alarm, AlarmLevel::Clear);
    let screen = render(&at, 120, 40);
    let text = screen.join("\n");
    let banner = &screen[2];
    let level = if d < flight.delta_m {
        "SEPARATION VIOLATION"
    } else {
        "SEPARATION WARNING"
    };
    assert!(banner.contains(level), "banner: {banner}");
    assert!(
        banner.contains(&format!("{a}–{b} {d:.2} m")),
        "banner: {banner}"
    );
    // The header shows the playback position, paused.
    let clock = cfswarm_clock(t_alarm);
    assert!(
        screen[0].contains(&format!("t {clock}")),
        "header: {}",
        screen[0]
    );
    assert!(screen[1].contains("paused"), "{}", screen[1]);
    assert!(screen[1].contains(&format!("{clock} / ")), "{}", screen[1]);
    // The event log shows the alarm event.
    assert!(text.contains(&format!("{a}–{b} at {d:.3} m")), "{text}");

    // On to the violation: the banner turns to a violation with the distance below Δ.
    player.seek_to(t_violation);
    let v = player.snapshot();
    assert_eq!(v.separations.alarm, AlarmLevel::Violation);
    let banner = render(&v, 120, 40)[2].clone();
    assert!(banner.contains("SEPARATION VIOLATION"), "{banner}");
    assert!(
        banner.contains(&format!("< Δ {:.2} m", flight.delta_m)),
        "{banner}"
    );
}

/// `mm:ss.s` as the console prints it.
fn cfswarm_clock(t_s: f64) -> String {
    let tenths = (t_s * 10.0).floor() as u64;
    format!(
        "{:02}:{:02}.{}",
        tenths / 600,
        (tenths % 600) / 10,
        tenths % 10
    )
}

#[test]
fn frames_show_drones_commands_links_and_planner_figures() {
    let dir = scratch("review_screen_frame");
    let flight = SyntheticFlight {
        duration_s: 8.0,
        ..Default::default()
    };
    let (path, _) = write_flight(&dir, &flight);
    let mut player = Player::new(record::open(&path).unwrap());
    player.seek_to(6.0);
    let s = player.snapshot();
    assert_eq!(s.drones.len(), 3);
    assert_eq!(s.profile_name, "synthetic-3");
    assert_eq!(s.solver, "admm");
    for d in &s.drones {
        assert!(d.position_m.is_some() && d.target_m.is_some(), "{}", d.name);
        assert_eq!(d.plan_m.len(), 10);
        assert!(d.trail_m.len() > 10, "{}", d.trail_m.len());
        assert!(d.command.starts_with("v ("), "{}", d.command);
        assert!(d.command.ends_with("m/s"), "{}", d.command);
        assert!(d.ack_rate.is_some_and(|r| r > 0.9));
        assert!(d.battery_v.is_some());
    }
    assert_eq!(s.planner.calls, 61, "calls at 0.0, 0.1, … 6.0 s");
    assert!(s.planner.running);
    assert!(s.planner.p50_ms > 2.0 && s.planner.p99_ms >= s.planner.p50_ms);
    let text = render(&s, 160, 48).join("\n");
    assert!(text.contains("cfswarm review"), "{text}");
    assert!(text.contains("3/3 connected"), "{text}");
    assert!(text.contains("RUNNING"), "{text}");
    assert!(text.contains("formation 1"), "{text}");
}
