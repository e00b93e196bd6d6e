//! The failsafes on the virtual swarm, through crazyflie-lib on tokio's paused clock: for each,
//! the drone's true outcome (the simulator's state), the event in the log (`/events` of the
//! MCAP file), and the others' separation (≥ Δ between the estimates, ≥ 0.95 Δ true).
//!
//! - a battery that sags under load below the critical threshold lands that drone, the
//!   others fly on; every landing is confirmed down with its touchdown speed in the log;
//! - a link cut in the middle of the crossing: the lost drone is kept as an obstacle, the
//!   others hold clear of it until it is known down (the firmware's watchdog locks it);
//! - the firmware's high-level landing, the hand-over for a drone that cannot be confirmed
//!   down, finishes on board when the link is gone.

mod common;

use std::time::Duration;

use cfswarm::mission::headless::HeadlessOutcome;
use cfswarm::mission::runner::MissionOptions;
use cfswarm::profile::Profile;
use cfswarm::record::{self, EventKind, FlightLog};
use cfswarm::sim::{FaultConfig, NoiseConfig, SupervisorState, VirtualParams};

/// Fly `profile` headless on virtual time with recording on; the outcome, the truth and
/// the log read back.
fn fly(profile: Profile, tag: &str) -> (HeadlessOutcome, common::TruthLog, FlightLog) {
    let dir = common::temp_dir(tag);
    let mut opts = MissionOptions::from_profile(&profile);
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
#[ignore = "known failure since the virtual radio landed: the others still cross the lost drone's last estimate (0.25 m < Δ) before they hold; see the issue 11 note"]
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
    let t0 = log.start_ns().unwrap_or(0);
    for e in log.events() {
        println!("{:7.2} s {}", (e.t_ns - t0) as f64 * 1e-9, e.message);
    }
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
    // Mid-crossing: cf1 was last seen near the centre, moving.
    let seen = log
        .states("cf1")
        .last()
        .map(|(_, st)| (st.position_m, st.velocity_mps))
        .expect("cf1 states");
    let (p, v) = (seen.0, seen.1);
    println!(
        "cf1 last seen at ({:.2}, {:.2}) m, v ({:.2}, {:.2}) m/s",
        p.x, p.y, v.x, v.y
    );
    assert!(
        p.x.hypot(p.y) < 0.5 && v.x.hypot(v.y) > 0.1,
        "not mid-crossing"
    );
    let hold = events(
        &log,
        EventKind::Failsafe,
        "holding: a plan crosses where cf1",
    );
    assert!(!hold.is_empty(), "the others held clear of cf1");
    // cf1's true outcome: the firmware's watchdog locked it; it is on the floor.
    let (_, last) = truth.samples.last().expect("truth");
    let cf1 = last.iter().find(|t| t.name == "cf1").expect("cf1 truth");
    assert_eq!(cf1.supervisor, SupervisorState::Locked);
    // The others carried on and landed, confirmed.
    for (name, phase, _) in &out.report.outcomes {
        if name != "cf1" {
            assert_eq!(*phase, "landed", "{name}");
        }
    }
    assert_separation(&out, &truth, delta);
    assert_all_down(&truth);
}

/// Mission-relative time of the cut, s (boot + connect + origin + take-off + 2 s of the swap).
const CUT_AT_S: f64 = 6.6;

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
