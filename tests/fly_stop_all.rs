//! STOP ALL that reaches every drone: ten virtual Crazyflies hover, then every link gets 20 %
//! loss each way plus 5–15 ms of latency, and the operator presses STOP ALL. Every drone's
//! true motors must stop within 100 ms of the action (the stops go out concurrently and
//! repeated, through crazyflie-lib, so one lost packet does not lose a drone's stop). On
//! tokio's paused clock; the mission runs exactly as in the console.
//!
//! And the opt-in emergency-stop watchdog (`flight.emergency_stop_watchdog`): when the
//! console dies mid-air, the firmware cuts the motors 1 s after the last ping; without it the
//! firmware only levels out (and stops at 2 s).

mod common;

use std::time::Duration;

use cfswarm::mission::guard::FleetGuard;
use cfswarm::mission::runner::{self, MissionIo, MissionOptions};
use cfswarm::mission::snapshot::{Action, Phase, Snapshot};
use cfswarm::sim::FaultConfig;
use tokio::sync::{mpsc, watch};

/// The most a STOP ALL may take to reach every motor (issue 11).
const STOP_WITHIN: Duration = Duration::from_millis(100);

async fn wait_phase(snaps: &mut watch::Receiver<Snapshot>, phase: Phase) {
    let limit = tokio::time::Instant::now() + Duration::from_secs(60);
    while snaps.borrow().phase != phase {
        assert!(
            tokio::time::Instant::now() < limit,
            "never reached {phase:?} (at {:?})",
            snaps.borrow().phase
        );
        let _ = tokio::time::timeout(Duration::from_millis(100), snaps.changed()).await;
    }
}

#[test]
fn stop_all_stops_every_motor_within_100_ms_on_lossy_links() {
    let mut profile = common::load("profiles/sim-10.toml");
    profile.formations.clear();
    let names: Vec<String> = profile.drones.iter().map(|d| d.name.clone()).collect();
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
        wait_phase(&mut snaps, Phase::Ready).await;
        action_tx.send(Action::TakeOff).await.unwrap();
        wait_phase(&mut snaps, Phase::Flying).await;
        for (k, n) in names.iter().enumerate() {
            fleet
                .handle(n)
                .expect("virtual drone")
                .set_faults(FaultConfig {
                    uplink_loss: 0.2,
                    downlink_loss: 0.2,
                    latency_ms: 5.0,
                    jitter_ms: 10.0 * (k % 2) as f64,
                    ..FaultConfig::default()
                });
        }
        // Hover on the lossy links for a moment (the console keeps streaming setpoints).
        tokio::time::sleep(Duration::from_millis(500)).await;
        for n in &names {
            let t = fleet.truth(n).unwrap();
            assert!(t.position_m[2] > 0.3 && t.motor_cmd != [0; 4], "{n} hovers");
        }
        let t0 = tokio::time::Instant::now();
        action_tx.send(Action::StopAll).await.unwrap();
        let mut stopped_after: Vec<Option<Duration>> = vec![None; names.len()];
        while stopped_after.iter().any(Option::is_none) && t0.elapsed() < Duration::from_secs(2) {
            for (i, n) in names.iter().enumerate() {
                if stopped_after[i].is_none() && fleet.truth(n).unwrap().motor_cmd == [0; 4] {
                    stopped_after[i] = Some(t0.elapsed());
                }
            }
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
        eprintln!("motor stop after STOP ALL: {stopped_after:?}");
        for (n, s) in names.iter().zip(&stopped_after) {
            let s = s.unwrap_or_else(|| panic!("{n}'s motors never stopped"));
            assert!(
                s <= STOP_WITHIN,
                "{n}'s motors stopped {s:?} after STOP ALL"
            );
        }
        // The log says what pressed it (issue 14: every STOP ALL logged with its source).
        let said = snaps
            .borrow()
            .events
            .iter()
            .any(|e| e.text.starts_with("STOP ALL (the operator's STOP ALL key)"));
        assert!(said, "{:#?}", snaps.borrow().events);
        action_tx.send(Action::Quit).await.unwrap();
        let report = tokio::time::timeout(Duration::from_secs(30), mission)
            .await
            .expect("the mission ends after STOP ALL")
            .expect("no panic");
        assert!(report.all_down);
        for t in &report.truth {
            assert!(t.motors_off && t.supervisor == "Locked", "{t}");
        }
    });
}

/// Three drones hover; the mission task is killed (the console died). With the watchdog on,
/// every drone's motors are off and locked 1.2 s later; with it off they still run (levelling
/// out: the commander watchdog's stop comes at 2 s).
#[test]
fn the_emergency_stop_watchdog_cuts_the_motors_when_the_console_dies() {
    for watchdog in [true, false] {
        let mut profile = common::load("profiles/sim-3.toml");
        profile.formations.clear();
        profile.flight.emergency_stop_watchdog = watchdog;
        let names: Vec<String> = profile.drones.iter().map(|d| d.name.clone()).collect();
        let mut opts = MissionOptions::from_profile(&profile);
        opts.toc_cache = common::toc_cache();
        opts.record = false;
        opts.virtual_time = true;
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .start_paused(true)
            .build()
            .unwrap();
        rt.block_on(async {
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
            wait_phase(&mut snaps, Phase::Ready).await;
            action_tx.send(Action::TakeOff).await.unwrap();
            wait_phase(&mut snaps, Phase::Flying).await;
            tokio::time::sleep(Duration::from_millis(500)).await;
            mission.abort();
            let _ = mission.await;
            tokio::time::sleep(Duration::from_millis(1200)).await;
            for n in &names {
                let t = fleet.truth(n).unwrap();
                if watchdog {
                    assert!(
                        t.motor_cmd == [0; 4]
                            && t.supervisor == cfswarm::sim::SupervisorState::Locked,
                        "{n}: motors {:?}, {:?}",
                        t.motor_cmd,
                        t.supervisor
                    );
                } else {
                    assert_ne!(
                        t.motor_cmd, [0; 4],
                        "{n}: without the watchdog it levels out"
                    );
                }
            }
            fleet.shutdown();
        });
    }
}
