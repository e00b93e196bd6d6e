//! The failsafes on the virtual swarm, through crazyflie-lib on tokio's paused clock: for each,
//! the drone's true outcome (the simulator's state), the event in the log (`/events` of the
//! MCAP file), and the others' separation (≥ Δ between the estimates, ≥ 0.95 Δ true).
//!
//! - a battery that sags under load below the critical threshold lands that drone, the
//!   others fly on; every landing is confirmed down with its touchdown speed in the log;
//! - a link cut in the middle of the crossing: the lost drone is kept in the plan as an
//!   obstacle at its last estimate, grown by how far it can drift; the others plan around it
//!   (no hold beyond the moment their old plans are replaced) and keep Δ from where it was
//!   last seen; the firmware's watchdog locks it;
//! - a drone that leaves the geofence lands, the others fly on;
//! - a drone whose telemetry stops while its link stays up is held and then handed to the
//!   firmware's landing, the others plan around it;
//! - a planner whose results come back late for seconds (30 slowed solves in the middle of
//!   the crossing, three horizons' worth): the last plan's checked continuation is flown for
//!   those periods (to its end, then slowing down along its paths to rest), each counted as
//!   a missed deadline, the event logged with how long it carries the swarm, Δ kept;
//! - a planner whose thread dies mid-crossing: the last plan's continuation brings the swarm
//!   to rest, then every drone lands;
//! - the firmware's high-level landing, the hand-over for a drone that cannot be confirmed
//!   down, finishes on board when the link is gone.

mod common;

use std::time::Duration;

use cfswarm::mission::headless::HeadlessOutcome;
use cfswarm::mission::inject::{FaultKind, InjectedFault};
use cfswarm::mission::runner::MissionOptions;
use cfswarm::profile::Profile;
use cfswarm::record::{self, EventKind, FlightLog};
use cfswarm::sim::{FaultConfig, NoiseConfig, SupervisorState, VirtualParams};

/// Fly `profile` headless on virtual time with recording on; the outcome, the truth and
/// the log read back.
fn fly(profile: Profile, tag: &str) -> (HeadlessOutcome, common::TruthLog, FlightLog) {
    fly_with(profile, tag, None)
}

/// [`fly`] with a test-only injected fault.
fn fly_with(
    profile: Profile,
    tag: &str,
    inject: Option<InjectedFault>,
) -> (HeadlessOutcome, common::TruthLog, FlightLog) {
    let dir = common::temp_dir(tag);
    let mut opts = MissionOptions::from_profile(&profile);
    opts.inject = inject;
    opts.record = true;
    opts.record_dir = dir.clone();
    let (out, truth) = common::fly_virtual(profile, opts);
    let rec = out
        .report
        .recording
        .as_ref()
        .expect("recording on")
        .as_ref()
        .expect("recording finished");
    let log = record::open(&rec.path).expect("the log opens");
    assert!(log.is_complete(), "warnings: {:?}", log.warnings());
    let _ = std::fs::remove_dir_all(dir);
    (out, truth, log)
}

fn with_faults(profile: &mut Profile, drone: &str, faults: FaultConfig) {
    let i = profile.drone_index(drone).expect("drone in profile");
    profile.drones[i].faults = Some(faults);
}

/// The `/events` entries of `kind` whose message contains `needle`: (t s, message).
fn events(log: &FlightLog, kind: EventKind, needle: &str) -> Vec<(f64, String)> {
    let t0 = log.start_ns().unwrap_or(0);
    log.events()
        .into_iter()
        .filter(|e| e.kind == Some(kind) && e.message.contains(needle))
        .map(|e| ((e.t_ns - t0) as f64 * 1e-9, e.message))
        .collect()
}

/// The estimated separation (the console's, between connected drones) ≥ Δ and the true one
/// (every pair, lost drones included) ≥ 0.95 Δ.
fn assert_separation(out: &HeadlessOutcome, truth: &common::TruthLog, delta: f64) {
    let (t, a, b, est) = out.report.min_separation.clone().expect("pairs flew");
    assert!(
        est >= delta,
        "estimated {est:.3} m ({a}–{b} at {t:.1} s) < Δ {delta:.3} m"
    );
    assert!(
        truth.min_separation_m >= 0.95 * delta,
        "true separation {:.3} m < 0.95 Δ",
        truth.min_separation_m
    );
    println!(
        "separation: estimated {est:.3} m ({a}–{b}), true {:.3} m, Δ {delta:.2} m",
        truth.min_separation_m
    );
}

/// Print the flight's events, mission time first.
fn print_events(log: &FlightLog) {
    let t0 = log.start_ns().unwrap_or(0);
    for e in log.events() {
        println!("{:7.2} s {}", (e.t_ns - t0) as f64 * 1e-9, e.message);
    }
}

/// The closest the estimates of `others` came to `point` (3-D, m) from mission time `from_s`
/// on: (distance m, drone, t s).
fn closest_estimate_to(
    log: &FlightLog,
    others: &[&str],
    point: [f64; 3],
    from_s: f64,
) -> (f64, String, f64) {
    let t0 = log.start_ns().unwrap_or(0);
    let mut best = (f64::INFINITY, String::new(), 0.0);
    for d in others {
        for (t, st) in log.states(d) {
            let t = (t - t0) as f64 * 1e-9;
            let p = st.position_m;
            let dist =
                ((p.x - point[0]).powi(2) + (p.y - point[1]).powi(2) + (p.z - point[2]).powi(2))
                    .sqrt();
            if t >= from_s && dist < best.0 {
                best = (dist, d.to_string(), t);
            }
        }
    }
    best
}

/// How far `drone`'s estimate travelled (horizontally) after mission time `from_s`, m.
fn flown_after(log: &FlightLog, drone: &str, from_s: f64) -> f64 {
    let t0 = log.start_ns().unwrap_or(0);
    let pts: Vec<[f64; 2]> = log
        .states(drone)
        .filter(|(t, _)| (*t - t0) as f64 * 1e-9 > from_s)
        .map(|(_, st)| [st.position_m.x, st.position_m.y])
        .collect();
    pts.windows(2)
        .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
        .sum()
}

/// Every drone's true state at the end: on the floor, motors off.
fn assert_all_down(truth: &common::TruthLog) {
    let (_, last) = truth.samples.last().expect("truth samples");
    for t in last {
        assert!(
            t.on_ground,
            "{} not on the floor: {:?}",
            t.name, t.position_m
        );
        assert_eq!(t.motor_cmd, [0; 4], "{} motors still commanded", t.name);
    }
}

/// Fastest true descent of `name` in its last 10 cm above the floor, m/s.
fn true_touchdown_speed(truth: &common::TruthLog, name: &str) -> f64 {
    truth
        .samples
        .iter()
        .flat_map(|(_, s)| s.iter().filter(|t| t.name == name))
        .filter(|t| t.position_m[2] < 0.1)
        .map(|t| -t.velocity_mps[2])
        .fold(0.0, f64::max)
}

#[test]
fn critical_battery_lands_that_drone_and_the_others_fly_on() {
    let mut p = common::load("profiles/sim-3.toml");
    let delta = p.flight.safety_radius_m;
    // cf1's worn battery: ~3.72 V at hover at the start, below 3.7 V as it drains and
    // manoeuvres.
    with_faults(
        &mut p,
        "cf1",
        FaultConfig {
            battery_sag_ohm: 0.22,
            ..FaultConfig::default()
        },
    );
    let (out, truth, log) = fly(p, "fs-battery");
    assert!(out.failures.is_empty(), "{:?}", out.failures);
    let crit = events(&log, EventKind::Failsafe, "cf1: battery CRITICAL");
    assert_eq!(crit.len(), 1, "{:?}", log.alarms());
    assert!(
        events(&log, EventKind::Failsafe, "battery")
            .iter()
            .all(|(_, m)| m.starts_with("cf1")),
        "only cf1's battery is worn"
    );
    let t_crit = crit[0].0;
    // cf1 landed on its own, confirmed, before the others.
    let landed = |d: &str| events(&log, EventKind::Land, &format!("{d}: landed"));
    let cf1 = landed("cf1");
    assert_eq!(cf1.len(), 1);
    assert!(cf1[0].0 > t_crit);
    for d in ["cf2", "cf3"] {
        let l = landed(d);
        assert_eq!(l.len(), 1, "{d}");
        assert!(l[0].0 > cf1[0].0 + 3.0, "{d} flew on after cf1 landed");
    }
    // The others flew their formations after cf1 was down.
    let summary = log.summary();
    for d in summary.drones.iter().filter(|d| d.name != "cf1") {
        assert!(d.targets_reached >= 1, "{}: {:?}", d.name, d.segments);
    }
    // Touchdown speeds: logged per drone, and the true ones soft.
    for d in &summary.drones {
        let logged = d.touchdown_speed_mps.expect("touchdown speed in the log");
        let real = true_touchdown_speed(&truth, &d.name);
        println!(
            "{}: touchdown {logged:.2} m/s logged, {real:.2} m/s true",
            d.name
        );
        assert!(logged <= 0.5 && real <= 0.5, "{}", d.name);
    }
    for (name, phase, _) in &out.report.outcomes {
        assert_eq!(*phase, "landed", "{name}");
    }
    assert_separation(&out, &truth, delta);
    assert_all_down(&truth);
}

#[test]
fn a_link_cut_mid_crossing_keeps_the_lost_drone_as_an_obstacle() {
    let mut p = common::load("profiles/sim-3.toml");
    let delta = p.flight.safety_radius_m;
    // The swap starts about 9 s after boot; cut cf1 while all three head for the centre.
    with_faults(
        &mut p,
        "cf1",
        FaultConfig {
            cut_at_s: Some(CUT_AT_S),
            ..FaultConfig::default()
        },
    );
    let (out, truth, log) = fly(p, "fs-cut");
    print_events(&log);
    assert_eq!(out.failures.len(), 1, "{:?}", out.failures);
    assert!(
        out.failures[0].starts_with("cf1 failed"),
        "{:?}",
        out.failures
    );
    let lost = events(&log, EventKind::Disconnect, "cf1: link lost in flight");
    assert_eq!(
        lost.len(),
        1,
        "{:?}",
        log.events().iter().map(|e| &e.message).collect::<Vec<_>>()
    );
    assert!(
        lost[0].1.contains("the others plan around it"),
        "{}",
        lost[0].1
    );
    // Mid-crossing: cf1 was last seen near the centre, moving.
    let t0 = log.start_ns().unwrap_or(0);
    let seen = log
        .states("cf1")
        .last()
        .map(|(t, st)| (st.position_m, st.velocity_mps, (t - t0) as f64 * 1e-9))
        .expect("cf1 states");
    let (p, v, seen_s) = (seen.0, seen.1, seen.2);
    println!(
        "cf1 last seen at ({:.2}, {:.2}) m, v ({:.2}, {:.2}) m/s",
        p.x, p.y, v.x, v.y
    );
    assert!(
        p.x.hypot(p.y) < 0.5 && v.x.hypot(v.y) > 0.1,
        "not mid-crossing"
    );
    // The others kept Δ from where cf1 was last seen (its obstacle's centre), every estimate
    // from then on.
    let (d, who, at) = closest_estimate_to(&log, &["cf2", "cf3"], [p.x, p.y, p.z], seen_s);
    println!("closest to cf1's last estimate: {who} {d:.3} m at {at:.2} s");
    assert!(
        d >= delta,
        "{who} came {d:.3} m from cf1's last estimate at {at:.2} s"
    );
    // They planned around it: any hold (old plans made before cf1 was unseen) ends within
    // two planner periods, and the others did not stand still afterwards.
    let holds = events(&log, EventKind::Failsafe, "holding: a plan made before cf1");
    let on = events(&log, EventKind::Failsafe, "flying on");
    for (t, _) in &holds {
        let resumed = on.iter().find(|(u, _)| u >= t).map(|(u, _)| u - t);
        println!("held at {t:.2} s for {resumed:?} s");
        assert!(
            resumed.is_some_and(|r| r <= 0.25),
            "held at {t:.2} s: {resumed:?}"
        );
    }
    for d in ["cf2", "cf3"] {
        let m = flown_after(&log, d, seen_s + 0.5);
        println!("{d} flew {m:.2} m after the cut");
        assert!(m > 0.3, "{d} flew on around cf1: {m:.2} m");
    }
    // cf1's true outcome: the firmware's watchdog locked it; it is on the floor.
    let (_, last) = truth.samples.last().expect("truth");
    let cf1 = last.iter().find(|t| t.name == "cf1").expect("cf1 truth");
    assert_eq!(cf1.supervisor, SupervisorState::Locked);
    // The others carried on and landed, confirmed. At the quit they were still closing on
    // each other, blocked from home by cf1's kept-clear area: the landing keeps them planned
    // (the planner's separation rows) until they are down, instead of leaving each to brake
    // on its own (which came to 0.279 m here), and is prompt.
    for (name, phase, _) in &out.report.outcomes {
        if name != "cf1" {
            assert_eq!(*phase, "landed", "{name}");
        }
    }
    let planned = events(&log, EventKind::Land, "the planner stops 2 where they are");
    assert_eq!(
        planned.len(),
        1,
        "{:?}",
        log.events().iter().map(|e| &e.message).collect::<Vec<_>>()
    );
    let descent = events(&log, EventKind::Land, "descending, planned to the floor");
    assert_eq!(descent.len(), 1);
    let waited = descent[0].0 - planned[0].0;
    println!(
        "landing: descent {waited:.2} s after the quit ({})",
        descent[0].1
    );
    assert!(waited <= 1.0 + 0.05, "prompt: {waited:.2} s");
    for d in ["cf2", "cf3"] {
        let real = true_touchdown_speed(&truth, d);
        println!("{d}: touchdown {real:.2} m/s true");
        assert!(real <= 0.5, "{d} touched down at {real:.2} m/s");
    }
    assert_separation(&out, &truth, delta);
    assert_all_down(&truth);
}

/// Mission-relative time of the cut, s (boot + connect + origin + take-off + 2 s of the swap,
/// with the tests' TOC cache warm: a cold first connect shifts the mission by ~3 s): cf1 is
/// near the centre, heading out at 0.4 m/s, its neighbours passing it. Other instants:
/// [`cut_at`] (6.2–7.4 s). cf1 is not at its frozen estimate after the cut (it flies on its
/// last setpoint): [`cut_at`] prints the distance to that point and judges the truth; at this
/// instant the others also keep Δ from the frozen estimate.
const CUT_AT_S: f64 = 7.0;

#[test]
fn a_drone_past_the_geofence_lands_and_the_others_fly_on() {
    let mut p = common::load("profiles/sim-3.toml");
    let delta = p.flight.safety_radius_m;
    // The planner keeps the whole room (3 m × 3 m) while the fence ends at y = −0.5 m, and
    // cf1 is sent to y = −1.2 m: it crosses the fence's slack (0.3 m) at y = −0.8 m.
    p.mpc.arena = Some(cfswarm::plan::ArenaBounds {
        x_m: [-1.5, 1.5],
        y_m: [-1.5, 1.5],
    });
    if let Some(a) = p.arena.as_mut() {
        a.y_m = [-0.5, 1.5];
    }
    let cf1 = p.drone_index("cf1").expect("cf1");
    p.formations[0].targets_m[cf1] = [0.0, -1.2];
    let (out, truth, log) = fly(p, "fs-fence");
    print_events(&log);
    assert!(out.failures.is_empty(), "{:?}", out.failures);
    let left = events(&log, EventKind::Failsafe, "cf1: left the arena");
    assert_eq!(left.len(), 1, "{:?}", log.alarms());
    assert!(
        events(&log, EventKind::Failsafe, "left the arena")
            .iter()
            .all(|(_, m)| m.starts_with("cf1")),
        "only cf1 left"
    );
    let t_left = left[0].0;
    let landed = |d: &str| events(&log, EventKind::Land, &format!("{d}: landed"));
    let cf1_down = landed("cf1");
    assert_eq!(cf1_down.len(), 1);
    assert!(cf1_down[0].0 > t_left);
    // cf1's true outcome: it landed where it crossed, past the fence's slack, softly.
    let (_, last) = truth.samples.last().expect("truth");
    let t1 = last.iter().find(|t| t.name == "cf1").expect("cf1 truth");
    println!(
        "cf1 down at ({:.2}, {:.2}) m",
        t1.position_m[0], t1.position_m[1]
    );
    assert!(t1.position_m[1] < -0.75, "{:?}", t1.position_m);
    let summary = log.summary();
    for d in &summary.drones {
        let logged = d.touchdown_speed_mps.expect("touchdown speed in the log");
        let real = true_touchdown_speed(&truth, &d.name);
        println!(
            "{}: touchdown {logged:.2} m/s logged, {real:.2} m/s true",
            d.name
        );
        assert!(logged <= 0.5 && real <= 0.5, "{}", d.name);
    }
    // The others flew on after cf1 was down, their formations reached.
    for d in ["cf2", "cf3"] {
        let l = landed(d);
        assert_eq!(l.len(), 1, "{d}");
        assert!(l[0].0 > cf1_down[0].0 + 3.0, "{d} flew on");
    }
    for d in summary.drones.iter().filter(|d| d.name != "cf1") {
        assert!(d.targets_reached >= 1, "{}: {:?}", d.name, d.segments);
    }
    for (name, phase, _) in &out.report.outcomes {
        assert_eq!(*phase, "landed", "{name}");
    }
    assert_separation(&out, &truth, delta);
    assert_all_down(&truth);
}

#[test]
fn stale_telemetry_with_the_link_up_hands_that_drone_to_the_firmware_and_the_others_fly_on() {
    let mut p = common::load("profiles/sim-3.toml");
    let delta = p.flight.safety_radius_m;
    // cf1's log task stops during the swap; its link, commands and acks go on.
    with_faults(
        &mut p,
        "cf1",
        FaultConfig {
            log_stop_at_s: Some(CUT_AT_S),
            ..FaultConfig::default()
        },
    );
    let stale_land_s = p.failsafe.stale_land_s;
    let (out, truth, log) = fly(p, "fs-stale");
    print_events(&log);
    let stale = events(&log, EventKind::Failsafe, "cf1: telemetry stale (");
    assert_eq!(stale.len(), 1, "{:?}", log.alarms());
    assert!(
        stale[0].1.contains("the others plan around it"),
        "{}",
        stale[0].1
    );
    let handed = events(&log, EventKind::Failsafe, "cf1: telemetry stale for");
    assert_eq!(handed.len(), 1, "{:?}", log.alarms());
    assert!(
        handed[0].1.contains("firmware's landing"),
        "{}",
        handed[0].1
    );
    assert!(handed[0].0 >= stale[0].0 + stale_land_s - 0.3);
    assert!(
        events(&log, EventKind::Disconnect, "cf1").is_empty(),
        "the link stayed up"
    );
    // Nobody claims cf1 landed: no telemetry shows it down.
    assert!(events(&log, EventKind::Land, "cf1: landed").is_empty());
    // Where it was last seen: the others kept Δ from it.
    let t0 = log.start_ns().unwrap_or(0);
    let (seen_p, seen_s) = log
        .states("cf1")
        .last()
        .map(|(t, st)| (st.position_m, (t - t0) as f64 * 1e-9))
        .expect("cf1 states");
    let (d, who, at) = closest_estimate_to(
        &log,
        &["cf2", "cf3"],
        [seen_p.x, seen_p.y, seen_p.z],
        seen_s,
    );
    println!("closest to cf1's last estimate: {who} {d:.3} m at {at:.2} s");
    assert!(
        d >= delta,
        "{who} came {d:.3} m from cf1's last estimate at {at:.2} s"
    );
    // cf1's true outcome: the firmware's landing put it down softly (not the watchdog).
    let (_, last) = truth.samples.last().expect("truth");
    let t1 = last.iter().find(|t| t.name == "cf1").expect("cf1 truth");
    assert!(t1.on_ground && t1.motor_cmd == [0; 4], "{t1:?}");
    assert_ne!(t1.supervisor, SupervisorState::Locked);
    let real = true_touchdown_speed(&truth, "cf1");
    println!("cf1: true touchdown {real:.2} m/s, {:?}", t1.supervisor);
    assert!(real <= 0.5);
    // The others flew on and landed, confirmed.
    for (name, phase, _) in &out.report.outcomes {
        println!("{name}: {phase}");
        if name != "cf1" {
            assert_eq!(*phase, "landed", "{name}");
        }
    }
    // They flew on around cf1's reach (targets inside it cannot be reached).
    for d in ["cf2", "cf3"] {
        let m = flown_after(&log, d, seen_s + 0.5);
        println!("{d} flew {m:.2} m after cf1 went unseen");
        assert!(m > 0.3, "{d} flew on around cf1: {m:.2} m");
    }
    assert_separation(&out, &truth, delta);
    assert_all_down(&truth);
}

#[test]
fn a_late_planner_is_flown_as_its_fallback_counted_and_logged() {
    let p = common::load("profiles/sim-3.toml");
    let delta = p.flight.safety_radius_m;
    // 1.5 s into the swap (the take-off ramp is 2.5 s, the swap starts after it).
    let inject = InjectedFault {
        kind: FaultKind::PlannerLate,
        after_takeoff_s: 5.0,
    };
    let (out, truth, log) = fly_with(p, "fs-late", Some(inject));
    print_events(&log);
    assert!(out.failures.is_empty(), "{:?}", out.failures);
    assert!(!events(&log, EventKind::Info, "injected fault: the planner's next").is_empty());
    let late = events(&log, EventKind::Failsafe, "planner missed its");
    assert!(!late.is_empty(), "{:?}", log.alarms());
    // What is flown is the last plan's continuation, checked to rest: it carries the swarm
    // for as long as the planner is late, and no drone lands for it.
    assert!(
        late.iter()
            .all(|(_, m)| m.contains("flying the last plan") && m.contains("keeps Δ to rest")),
        "{late:#?}"
    );
    let longest = late
        .iter()
        .filter_map(|(_, m)| {
            let at = m.find(" period(s) without a plan")?;
            m[..at].rsplit(' ').next()?.parse::<u32>().ok()
        })
        .max()
        .unwrap_or(0);
    println!("longest run without a plan: {longest} periods");
    assert!(
        longest as u64 >= cfswarm::mission::inject::LATE_SOLVES as u64,
        "a run of {longest} late periods"
    );
    // Each late result is a missed deadline: the fallback flown, counted.
    let r = &out.report;
    println!(
        "planner: {} calls, {} missed deadlines, {} over budget",
        r.planner_calls, r.deadline_misses, r.over_budget
    );
    let injected = cfswarm::mission::inject::LATE_SOLVES as u64;
    // Each slowed solve misses, and keeps the solver busy into the next period (the virtual
    // clock charges its time), so a few more follow it.
    assert!(
        r.deadline_misses >= injected && r.deadline_misses <= 2 * injected,
        "{} misses for {injected} slowed solves",
        r.deadline_misses
    );
    assert!(r.over_budget <= injected, "{}", r.over_budget);
    let summary = log.summary();
    println!("summary: {:?}", summary.planner);
    // The flight went on once the planner was back: every drone reached home and landed
    // (the swap's 9 s hold lost the seconds the swarm stood still).
    for d in &summary.drones {
        let home = d
            .segments
            .iter()
            .rfind(|s| s.source == "formation")
            .expect("formation segments");
        assert!(home.reached, "{}: {:?}", d.name, d.segments);
        let real = true_touchdown_speed(&truth, &d.name);
        println!("{}: true touchdown {real:.2} m/s", d.name);
        assert!(real <= 0.5);
    }
    for (name, phase, _) in &out.report.outcomes {
        assert_eq!(*phase, "landed", "{name}");
    }
    assert_separation(&out, &truth, delta);
    assert_all_down(&truth);
}

#[test]
fn a_dead_planner_flies_its_last_plan_to_rest_then_lands_every_drone() {
    let p = common::load("profiles/sim-3.toml");
    let delta = p.flight.safety_radius_m;
    // The planner's thread panics in the middle of the swap (as above, 1.5 s into it).
    let inject = InjectedFault {
        kind: FaultKind::PlannerPanic,
        after_takeoff_s: 5.0,
    };
    let (out, truth, log) = fly_with(p, "fs-dead", Some(inject));
    print_events(&log);
    let died = events(
        &log,
        EventKind::Failsafe,
        "the planner thread panicked; flying",
    );
    assert_eq!(died.len(), 1, "{:?}", log.alarms());
    assert!(died[0].1.contains("keeps Δ to rest"), "{died:?}");
    // It lands the swarm once the continuation has it at rest, not at once in mid-crossing.
    let end = events(
        &log,
        EventKind::Failsafe,
        "landing 3 drone(s) and ending the flight",
    );
    assert_eq!(end.len(), 1, "{:?}", log.alarms());
    let waited_s = end[0].0 - died[0].0;
    println!("landing {waited_s:.1} s after the planner died");
    assert!(waited_s > 0.3, "{died:?} {end:?}");
    assert_eq!(
        out.report.fatal.as_deref(),
        Some("the planner thread panicked")
    );
    for (name, phase, _) in &out.report.outcomes {
        assert_eq!(*phase, "landed", "{name}");
        let real = true_touchdown_speed(&truth, name);
        assert!(real <= 0.5, "{name}: {real:.2} m/s");
    }
    assert_separation(&out, &truth, delta);
    assert_all_down(&truth);
}

#[tokio::test(start_paused = true)]
async fn the_firmware_landing_finishes_on_board_without_the_link() {
    let mut params = VirtualParams::new("hl", [0.0; 3], 0.0);
    params.sim.noise = NoiseConfig::zero();
    let (cf, h) = cfswarm::link::sim::connect(params).await.expect("connect");
    // Climb to 0.5 m on hover setpoints, as the mission does.
    for k in 0..400 {
        let z = (0.25 * k as f32 * 0.01).min(0.5);
        cf.commander
            .setpoint_hover(0.0, 0.0, 0.0, z)
            .await
            .expect("hover");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    assert!(h.truth_now().position_m[2] > 0.45);
    // The hand-over the mission makes, then the link goes.
    cf.commander.notify_setpoint_stop(0).await.expect("notify");
    cf.high_level_commander
        .land(0.0, None, 2.0, None)
        .await
        .expect("land");
    tokio::time::sleep(Duration::from_millis(50)).await;
    drop(cf);
    let mut fastest = 0.0_f64;
    for _ in 0..400 {
        tokio::time::sleep(Duration::from_millis(10)).await;
        let t = h.truth_now();
        if t.position_m[2] < 0.1 {
            fastest = fastest.max(-t.velocity_mps[2]);
        }
    }
    let t = h.truth_now();
    println!(
        "down: z {:.3} m, touchdown {fastest:.2} m/s, {:?}",
        t.position_m[2], t.supervisor
    );
    assert!(t.on_ground && t.motor_cmd == [0; 4], "{t:?}");
    assert!(fastest <= 0.5, "soft: {fastest}");
    assert_ne!(
        t.supervisor,
        SupervisorState::Locked,
        "landed, not cut by the watchdog"
    );
}

/// One cut of cf1's link at `cut_at_s` (mission-relative, see [`CUT_AT_S`]) in sim-3's
/// crossing, judged as a lab would: the others keep Δ between their (fresh) estimates, ≥
/// 0.95 Δ true from every drone including the lost one, and come home and land; printed with
/// the distance from their estimates to where cf1 was predicted to be (its obstacle's track)
/// and to where it was last seen (its frozen estimate, for comparison: it is not there).
/// `need_home`: also require the others to land at home (where cf1 may not lie).
fn cut_at(cut_at_s: f64, need_home: bool) {
    let mut p = common::load("profiles/sim-3.toml");
    let delta = p.flight.safety_radius_m;
    let homes: Vec<(String, [f64; 3])> = p
        .drones
        .iter()
        .map(|d| (d.name.clone(), d.start_m))
        .collect();
    with_faults(
        &mut p,
        "cf1",
        FaultConfig {
            cut_at_s: Some(cut_at_s),
            ..FaultConfig::default()
        },
    );
    let margin = p.flight.plan_margin_m;
    let (out, truth, log) = fly(p, &format!("fs-cut-{cut_at_s}"));
    let t0 = log.start_ns().unwrap_or(0);
    let (seen_p, seen_s) = log
        .states("cf1")
        .last()
        .map(|(t, st)| (st.position_m, (t - t0) as f64 * 1e-9))
        .expect("cf1 states");
    let (frozen, who, at) = closest_estimate_to(
        &log,
        &["cf2", "cf3"],
        [seen_p.x, seen_p.y, seen_p.z],
        seen_s,
    );
    let (est_t, a, b, est) = out.report.min_separation.clone().expect("pairs flew");
    let track = out.report.min_to_obstacles.clone();
    println!(
        "cut at {cut_at_s:.1} s: estimated {est:.3} m ({a}–{b} at {est_t:.1} s), true {:.3} m, \
         to cf1's predicted track {}, to its frozen estimate {frozen:.3} m ({who} at {at:.2} s); Δ {delta:.2} m",
        truth.min_separation_m,
        track.as_ref().map_or("-".into(), |(t, a, b, d)| format!(
            "{d:.3} m ({a} to {b} at {t:.1} s)"
        )),
    );
    assert!(
        out.failures.len() == 1 && out.failures[0].starts_with("cf1 failed"),
        "cut at {cut_at_s}: {:?}",
        out.failures
    );
    assert!(
        events(&log, EventKind::Disconnect, "cf1: link lost in flight").len() == 1,
        "cut at {cut_at_s}: the loss is an event"
    );
    assert!(
        est >= delta,
        "cut at {cut_at_s}: estimated {est:.3} m ({a}–{b} at {est_t:.1} s) < Δ {delta:.3} m"
    );
    assert!(
        truth.min_separation_m >= 0.95 * delta,
        "cut at {cut_at_s}: true separation {:.3} m < 0.95 Δ",
        truth.min_separation_m
    );
    // The others landed, confirmed, at home; cf1 was locked by its watchdog.
    let (_, last) = truth.samples.last().expect("truth");
    for (name, phase, _) in &out.report.outcomes {
        if name != "cf1" {
            assert_eq!(*phase, "landed", "cut at {cut_at_s}: {name}");
        }
    }
    // Home, unless home lies where cf1 may have come down (within Δ + the planning margin of
    // its final track): nobody may land there; or unless a drone so blocked was kept at rest
    // within Δ + margin + 0.15 m of it (the planner keeps the pair apart to the floor).
    let (_, lost) = out.report.lost_where.first().expect("cf1's track");
    let home_of = |name: &str| homes.iter().find(|h| h.0 == name).expect("home").1;
    let blocked_home = |name: &str| {
        let home = home_of(name);
        lost.distance_m([home[0], home[1]]) < lost.radius_m + delta + margin
    };
    let mut away = Vec::new();
    for t in last {
        assert!(
            t.on_ground && t.motor_cmd == [0; 4],
            "cut at {cut_at_s}: {t:?}"
        );
        if t.name == "cf1" {
            assert_eq!(t.supervisor, SupervisorState::Locked);
            continue;
        }
        let home = home_of(&t.name);
        let off = (t.position_m[0] - home[0]).hypot(t.position_m[1] - home[1]);
        let blocked = blocked_home(&t.name);
        let crowded = last.iter().find(|u| {
            u.name != t.name
                && u.name != "cf1"
                && blocked_home(&u.name)
                && (u.position_m[0] - home[0]).hypot(u.position_m[1] - home[1])
                    < delta + margin + 0.15
        });
        println!(
            "{}: down {off:.2} m from home{}",
            t.name,
            if blocked {
                " (home is within cf1's reach + Δ + margin)".to_string()
            } else if let Some(u) = crowded {
                format!(
                    " ({} is blocked from its home and landed next to it)",
                    u.name
                )
            } else {
                String::new()
            }
        );
        if need_home && off >= 0.15 && !blocked && crowded.is_none() {
            away.push(format!("{} landed {off:.2} m from home", t.name));
        }
    }
    assert!(away.is_empty(), "cut at {cut_at_s}: {away:?}");
}

/// A link can be cut at any instant: cuts through sim-3's crossing, 6.2 s to 7.4 s (6.6 s is
/// the worst moment: cf2 passes cf1 0.38 m apart, closing). At 6.2 s, 6.6 s and 7.4 s cf2 is not
/// required home: it stops 0.22–0.36 m short of it, stuck behind cf1's obstacle when the
/// home formation's 9 s run out (README, Known limits); separation and landing hold. At 6.8 s
/// neither: it is home at the quit, but the landing keeps the drones planned to the floor, and
/// the planner then pushes cf3 (blocked, at the edge of cf1's kept-clear area) out of it at full
/// effort and cf2 out of cf3's way: cf2 lands 0.27 m from home, Δ kept (README, Known limits).
macro_rules! cut_tests {
    ($($name:ident: $at:expr, $home:expr;)*) => {$(
        #[test]
        fn $name() {
            cut_at($at, $home);
        }
    )*};
}

cut_tests! {
    a_link_cut_at_6_2_s_of_the_crossing: 6.2, false;
    a_link_cut_at_6_4_s_of_the_crossing: 6.4, true;
    a_link_cut_at_6_6_s_of_the_crossing: 6.6, false;
    a_link_cut_at_6_8_s_of_the_crossing: 6.8, false;
    a_link_cut_at_7_2_s_of_the_crossing: 7.2, true;
    a_link_cut_at_7_4_s_of_the_crossing: 7.4, false;
}
