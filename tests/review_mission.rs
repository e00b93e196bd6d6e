//! Review of a real console recording: `cfswarm fly --fast` flies the embedded sim-3 profile
//! (three virtual drones, simulated time) and records it; the player must read the console's
//! own events back into the phases, links, mode and header the live screen showed.

mod review_support;

use std::process::{Command, Stdio};

use cfswarm::mission::snapshot::{LinkState, Phase};
use cfswarm::profile::FlightMode;
use cfswarm::record::{self, EventKind};
use cfswarm::ui::ReviewAction;
use cfswarm::ui::review::Player;
use review_support::scratch;

#[test]
fn a_flown_recording_replays_its_phases_links_and_header() {
    let dir = scratch("review_mission");
    let out = Command::new(env!("CARGO_BIN_EXE_cfswarm"))
        .args(["fly", "--fast", "--log-dir"])
        .arg(&dir)
        .env(cfswarm::link::toc_cache::ENV, "off")
        .stdin(Stdio::null())
        .output()
        .expect("running cfswarm fly --fast");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let path = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .expect("a recording");
    let log = record::open(&path).unwrap();
    assert!(log.warnings().is_empty(), "{:?}", log.warnings());
    let events = log.events();
    let first = |kind: EventKind, starts: &str| {
        events
            .iter()
            .find(|e| e.kind == Some(kind) && e.message.starts_with(starts))
            .map(|e| e.t_ns as f64 * 1e-9)
            .unwrap_or_else(|| panic!("no {kind:?} event `{starts}…`"))
    };
    let connected = first(EventKind::Connect, "cf1: connected");
    let take_off = first(EventKind::Takeoff, "take-off");
    let airborne = first(EventKind::Takeoff, "airborne");
    let landing = first(EventKind::Land, "landing");

    let mut p = Player::new(log);
    let at = |p: &Player, t: f64| p.snapshot_at(t);
    let s = at(&p, 0.0);
    assert_eq!(s.phase, Phase::Connecting);
    assert!(matches!(s.drones[0].link, LinkState::Connecting(_)));
    assert_eq!(at(&p, connected).drones[0].link, LinkState::Connected);
    assert_eq!(at(&p, take_off).phase, Phase::TakingOff);
    assert_eq!(at(&p, (take_off + airborne) / 2.0).phase, Phase::TakingOff);
    assert_eq!(at(&p, airborne).phase, Phase::Flying);
    assert_eq!(at(&p, landing).phase, Phase::Landing);
    let end = at(&p, p.playback().end_s());
    assert_eq!(end.phase, Phase::Landed);

    let mid = at(&p, (airborne + landing) / 2.0);
    assert_eq!(mid.profile_name, "sim-3");
    assert_eq!(mid.mode, FlightMode::Onboard);
    assert_eq!(mid.solver, "centralised");
    assert!(mid.arena.is_some());
    assert_eq!(mid.flight_height_m, 0.5);
    assert_eq!(mid.delta_m, 0.33);
    assert_eq!(mid.drones[0].uri, "sim://cf1");
    assert!(mid.planner.running && mid.planner.calls > 0);
    for d in &mid.drones {
        assert_eq!(d.link, LinkState::Connected, "{}", d.name);
        assert!(
            d.position_m.is_some() && !d.trail_m.is_empty(),
            "{}",
            d.name
        );
        assert!(!d.command.is_empty(), "{}", d.name);
        assert!(d.note.is_empty(), "{}: {}", d.name, d.note);
    }
    // `a` jumps to the first separation alarm the flight logged (a pass within the warning
    // margin above Δ is one), or stays put when there is none; sim-3 never loses Δ.
    let first_alarm = events
        .iter()
        .find(|e| e.kind == Some(EventKind::Alarm))
        .map(|e| e.t_ns as f64 * 1e-9);
    p.seek_to(0.0);
    p.apply(ReviewAction::NextAlarm);
    match first_alarm {
        Some(t) => assert!(
            (p.t_s() - t).abs() <= 0.1,
            "jumped to {:.2} s, the first alarm was logged at {t:.2} s",
            p.t_s()
        ),
        None => assert_eq!(p.t_s(), 0.0),
    }
    assert!(mid.separations.min_so_far_m.is_some_and(|m| m > 0.33));
}
