//! Issue 14, connect-time checks, arming and crash recovery, on virtual Crazyflies through
//! crazyflie-lib:
//! - `profiles/sim-3.toml` with cf2 a Crazyflie 2.1 Brushless-like drone (arms only on
//!   request: `faults.requires_arming`) and cf3 on a flat battery (10 %, 3.6 V at rest,
//!   below the profile's critical 3.7 V): cf3 is refused at connect with the reason, cf2 is
//!   armed by the console at take-off and flies with cf1; the checks' lines are `/events`
//!   of kind `preflight` in the MCAP;
//! - the same profile from a file through the binary: the checks are in the headless
//!   output, and `cfswarm check --connect` prints them and fails for cf3;
//! - a drone knocked down in flight crashes (its supervisor cuts the motors); the
//!   crash-recovery action is refused while it lies on its back, and works once it is
//!   upright: the supervisor is ready to fly again, the console resets its estimator where
//!   it was last seen flying, and it takes off, flies and lands again with the other.

mod common;

use std::process::Command;
use std::time::Duration;

use cfswarm::mission::guard::FleetGuard;
use cfswarm::mission::runner::{self, MissionIo, MissionOptions};
use cfswarm::mission::snapshot::{Action, Phase, Snapshot};
use cfswarm::record::{self, EventKind};
use cfswarm::sim::{FaultConfig, SupervisorState};
use tokio::sync::{mpsc, watch};

fn brushless() -> FaultConfig {
    FaultConfig {
        requires_arming: true,
        ..FaultConfig::default()
    }
}

fn flat_battery() -> FaultConfig {
    FaultConfig {
        battery_start_percent: Some(10.0),
        ..FaultConfig::default()
    }
}

#[test]
fn a_brushless_drone_is_armed_and_flies_a_flat_battery_is_refused_the_checks_are_logged() {
    let mut profile = common::load("profiles/sim-3.toml");
    profile.formations.truncate(1);
    for d in &mut profile.drones {
        match d.name.as_str() {
            "cf2" => d.faults = Some(brushless()),
            "cf3" => d.faults = Some(flat_battery()),
            _ => {}
        }
    }
    let dir = common::temp_dir("fly-preflight");
    let mut opts = MissionOptions::from_profile(&profile);
    opts.record = true;
    opts.record_dir = dir.clone();
    let (out, truth) = common::fly_virtual(profile, opts);
    let r = &out.report;

    // cf3 refused, with the reason; the others flew and are down.
    assert_eq!(r.failed.len(), 1, "{:?}", r.failed);
    let (name, why) = &r.failed[0];
    assert_eq!(name, "cf3");
    assert!(
        why.contains("pre-flight check refused take-off: battery 3.")
            && why.contains("below the critical 3.70 V"),
        "{why}"
    );
    assert!(r.all_down);
    let max_z = |n: &str| {
        truth
            .samples
            .iter()
            .flat_map(|(_, s)| s.iter().filter(|t| t.name == n))
            .map(|t| t.position_m[2])
            .fold(0.0, f64::max)
    };
    assert!(max_z("cf1") > 0.4, "cf1 flew: {}", max_z("cf1"));
    assert!(
        max_z("cf2") > 0.4,
        "cf2 (armed by the console) flew: {}",
        max_z("cf2")
    );
    assert!(
        max_z("cf3") < 0.01,
        "cf3 stayed on the floor: {}",
        max_z("cf3")
    );
    // cf2 really needed the arming: it boots disarmed, and lands disarmed again.
    let cf2_states: Vec<SupervisorState> = truth
        .samples
        .iter()
        .flat_map(|(_, s)| s.iter().filter(|t| t.name == "cf2"))
        .map(|t| t.supervisor)
        .collect();
    assert_eq!(
        cf2_states.first(),
        Some(&SupervisorState::PreFlightChecksPassed)
    );
    assert!(cf2_states.contains(&SupervisorState::Flying));
    common::assert_flight_figures(r);

    // The checks' lines in the MCAP, kind `preflight`.
    let rec = r
        .recording
        .as_ref()
        .expect("recording on")
        .as_ref()
        .expect("recording finished");
    let log = record::open(&rec.path).expect("the log opens");
    let pre: Vec<String> = log
        .events()
        .into_iter()
        .filter(|e| e.kind == Some(EventKind::Preflight))
        .map(|e| e.message)
        .collect();
    for l in &pre {
        eprintln!("{l}");
    }
    let has = |prefix: &str, parts: &[&str]| {
        pre.iter()
            .any(|m| m.starts_with(prefix) && parts.iter().all(|p| m.contains(p)))
    };
    assert!(
        has(
            "cf1: pre-flight: ",
            &[
                "fw 2026.08",
                "CRTP 12",
                "Crazyflie 2.1",
                "decks bcFlow2",
                " V"
            ]
        ),
        "{pre:?}"
    );
    assert!(
        has(
            "cf2: pre-flight: ",
            &["Crazyflie 2.1 Brushless", "arm at take-off"]
        ),
        "{pre:?}"
    );
    assert!(has("cf2: armed: ", &["lets it fly"]), "{pre:?}");
    assert!(
        has(
            "cf3: pre-flight refused: ",
            &["battery 3.", "critical 3.70 V"]
        ),
        "{pre:?}"
    );
    assert!(!has("cf1: pre-flight refused", &[]), "{pre:?}");
}

fn bin() -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_cfswarm"));
    cmd.env(cfswarm::link::toc_cache::ENV, common::toc_cache_dir());
    cmd
}

/// `profiles/sim-3.toml` with cf2 needing arming and cf3 on a flat battery, one formation.
fn faulty_profile_file() -> std::path::PathBuf {
    let text = std::fs::read_to_string(common::profile_path("profiles/sim-3.toml")).unwrap();
    let text = text
        .replace(
            "uri = \"sim://cf2\"",
            "uri = \"sim://cf2\"\nfaults = { requires_arming = true }",
        )
        .replace(
            "uri = \"sim://cf3\"",
            "uri = \"sim://cf3\"\nfaults = { battery_start_percent = 10.0 }",
        );
    let text = match text.find("name = \"home\"") {
        // Keep the first formation only.
        Some(k) => text[..text[..k].rfind("[[formation]]").unwrap()].to_string(),
        None => text,
    };
    let dir = common::temp_dir("preflight-profile");
    let path = dir.join("sim-3-checks.toml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn the_checks_are_in_the_headless_output_and_in_check_connect() {
    let path = faulty_profile_file();
    let out = bin()
        .args(["check", "--connect"])
        .arg(&path)
        .output()
        .expect("run cfswarm check");
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!("{stdout}");
    assert_eq!(out.status.code(), Some(1), "cf3 would be refused");
    for want in [
        "cf1 (sim://cf1): fw 2026.08 · CRTP 12 · Crazyflie 2.1 · decks bcFlow2 · ",
        "cf2 (sim://cf2): fw 2026.08 · CRTP 12 · Crazyflie 2.1 Brushless · decks bcFlow2 · ",
        "arm at take-off",
        "pre-flight refused: battery 3.",
        "connect-time checks: 2/3 drones may fly",
    ] {
        assert!(stdout.contains(want), "`{want}` missing:\n{stdout}");
    }
    // Without the flat battery every drone passes.
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("faults = { battery_start_percent = 10.0 }", "");
    std::fs::write(&path, text).unwrap();
    let out = bin()
        .args(["check", "--connect"])
        .arg(&path)
        .output()
        .expect("run cfswarm check");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    assert!(
        stdout.contains("connect-time checks: 3/3 drones may fly"),
        "{stdout}"
    );

    // The headless flight prints every drone's checks before take-off.
    let path = faulty_profile_file();
    let out = bin()
        .args(["fly", "--headless", "--fast", "--no-record"])
        .arg(&path)
        .output()
        .expect("run cfswarm fly");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        !out.status.success(),
        "cf3 failed: the run counts as failed"
    );
    let line = |want: &str| {
        stdout
            .lines()
            .position(|l| l.contains(want))
            .unwrap_or_else(|| panic!("`{want}` missing:\n{stdout}"))
    };
    let takeoff = line("take-off of 2 drones");
    assert!(line("cf1: pre-flight: fw 2026.08") < takeoff);
    assert!(line("cf2: pre-flight: fw 2026.08") < takeoff);
    assert!(line("ERROR cf3: pre-flight refused: battery 3.") < takeoff);
    assert!(line("cf2: armed: the supervisor lets it fly") > takeoff);
}

async fn wait_for(
    snaps: &mut watch::Receiver<Snapshot>,
    what: &str,
    mut ok: impl FnMut(&Snapshot) -> bool,
) {
    let limit = tokio::time::Instant::now() + Duration::from_secs(60);
    while !ok(&snaps.borrow()) {
        assert!(
            tokio::time::Instant::now() < limit,
            "never saw {what} (phase {:?}); events:\n{}",
            snaps.borrow().phase,
            snaps
                .borrow()
                .events
                .iter()
                .map(|e| e.text.clone())
                .collect::<Vec<_>>()
                .join("\n")
        );
        let _ = tokio::time::timeout(Duration::from_millis(100), snaps.changed()).await;
    }
}

fn event_seen(s: &Snapshot, text: &str) -> bool {
    s.events.iter().any(|e| e.text.contains(text))
}

#[test]
fn a_crashed_drone_is_recovered_by_the_action_once_upright() {
    let mut profile = common::load("profiles/sim-3.toml");
    profile.formations.clear();
    profile.drones.truncate(2);
    let mut opts = MissionOptions::from_profile(&profile);
    opts.toc_cache = common::toc_cache();
    opts.record = false;
    opts.virtual_time = true;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .start_paused(true)
        .build()
        .unwrap();
    rt.block_on(async move {
        let (action_tx, action_rx) = mpsc::channel(64);
        let (snap_tx, mut snaps) = watch::channel(Snapshot::default());
        let (fleet_tx, fleet_rx) = tokio::sync::oneshot::channel();
        let mission = tokio::spawn(runner::run(
            profile,
            opts,
            MissionIo {
                actions: action_rx,
                snapshots: snap_tx,
                fleet: Some(fleet_tx),
                exits: None,
            },
            FleetGuard::new(),
        ));
        let fleet = fleet_rx.await.expect("the virtual fleet");
        let cf1 = fleet.handle("cf1").expect("cf1").clone();
        let state = |h: &cfswarm::sim::VirtualHandle| h.truth_now().supervisor;
        wait_for(&mut snaps, "ready", |s| s.phase == Phase::Ready).await;
        action_tx.send(Action::TakeOff).await.unwrap();
        wait_for(&mut snaps, "flying", |s| s.phase == Phase::Flying).await;

        // Knocked down in flight: on its back the supervisor sees it tumbled, calls it a
        // crash and cuts the motors.
        cf1.knock_over();
        let limit = tokio::time::Instant::now() + Duration::from_secs(5);
        while state(&cf1) != SupervisorState::Crashed {
            assert!(tokio::time::Instant::now() < limit, "never crashed");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        tokio::time::sleep(Duration::from_secs(2)).await;
        assert!(cf1.truth_now().position_m[2] < 0.02, "fell to the floor");
        wait_for(&mut snaps, "cf1 crashed on the screen", |s| {
            s.drones[0].supervisor == "crashed"
                && event_seen(s, "cf1: CRASHED: the supervisor saw it tumble")
        })
        .await;
        action_tx.send(Action::Land).await.unwrap();
        wait_for(&mut snaps, "landed", |s| s.phase == Phase::Landed).await;

        // On its back the firmware refuses; the console says why and sends nothing.
        action_tx.send(Action::RecoverCrashed).await.unwrap();
        wait_for(&mut snaps, "the refusal", |s| {
            event_seen(s, "cf1: crash recovery refused: still tumbled")
        })
        .await;
        assert_eq!(state(&cf1), SupervisorState::Crashed);

        // Upright: one action recovers it, and only it.
        cf1.set_upright();
        let limit = tokio::time::Instant::now() + Duration::from_secs(2);
        while cf1.truth_now().supervisor_info & (1 << 5) != 0 {
            assert!(tokio::time::Instant::now() < limit, "still tumbled upright");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        assert_eq!(
            state(&cf1),
            SupervisorState::Crashed,
            "crashed until recovered"
        );

        // Let the status telemetry (100 ms) carry the new bits to the console.
        tokio::time::sleep(Duration::from_millis(300)).await;
        action_tx.send(Action::RecoverCrashed).await.unwrap();
        wait_for(&mut snaps, "the recovery", |s| {
            event_seen(s, "cf1: crash recovery done")
        })
        .await;
        assert!(
            !snaps
                .borrow()
                .events
                .iter()
                .any(|e| e.text.contains("cf2: crash"))
        );
        let limit = tokio::time::Instant::now() + Duration::from_secs(3);
        while state(&cf1) != SupervisorState::ReadyToFly {
            assert!(
                tokio::time::Instant::now() < limit,
                "not ready after the recovery: {:?}",
                state(&cf1)
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        }

        // The recovery resets its estimator where it was last seen flying (the tumble and
        // fall leave the estimate untrustworthy), and then it flies again with cf2.
        wait_for(&mut snaps, "the estimator reset", |s| {
            event_seen(s, "cf1: estimator reset at (") && event_seen(s, "ready to take off")
        })
        .await;
        action_tx.send(Action::TakeOff).await.unwrap();
        wait_for(&mut snaps, "both flying again", |s| {
            s.phase == Phase::Flying && event_seen(s, "take-off of 2 drones")
        })
        .await;
        tokio::time::sleep(Duration::from_secs(2)).await;
        let z = cf1.truth_now().position_m[2];
        let height = snaps.borrow().drones[0].position_m.map(|p| p[2]);
        assert!(
            (z - 0.5).abs() < 0.05,
            "cf1 flies at {z:.3} m true after its recovery (estimate {height:?})"
        );
        action_tx.send(Action::Land).await.unwrap();
        wait_for(&mut snaps, "landed again", |s| s.phase == Phase::Landed).await;
        assert!(cf1.truth_now().position_m[2] < 0.02);
        assert!(
            event_seen(&snaps.borrow(), "cf1: landed (touchdown"),
            "cf1's second landing is confirmed"
        );

        action_tx.send(Action::Quit).await.unwrap();
        tokio::time::timeout(Duration::from_secs(60), mission)
            .await
            .expect("the mission ends")
            .expect("the mission task");
    });
}
