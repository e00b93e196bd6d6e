//! `cfswarm fly` with the screen: the mission task and the ratatui console side by side. The
//! console renders snapshots and sends actions; when it ends — quit, error or panic — the
//! mission lands every drone before the process exits, and the terminal is restored first.
//! SIGINT/SIGTERM (which raw mode does not swallow when sent with `kill`) count as quit.

use std::process::ExitCode;

use tokio::sync::{mpsc, watch};

use crate::profile::Profile;

use super::guard::FleetGuard;
use super::runner::{self, MissionIo, MissionOptions};
use super::snapshot::{Action, Snapshot};

/// Console frame rate, Hz (drawing is separate from the 100 Hz control loop).
pub const FRAME_RATE_HZ: f64 = 20.0;

/// Fly `profile` with the console until the operator quits and every drone is down. With
/// `auto`, the profile's mission script flies itself (take off, formations, land) while the
/// operator watches; every key still works (space stops all, `l` lands, `q` quits).
pub async fn fly(profile: Profile, opts: MissionOptions, auto: bool) -> anyhow::Result<ExitCode> {
    let (action_tx, action_rx) = mpsc::channel(64);
    let (snap_tx, snap_rx) = watch::channel(Snapshot::default());
    let guard = FleetGuard::new();
    let land_s = profile.flight.land_s;
    let profile_for_script = profile.clone();
    let mission = tokio::spawn(runner::run(
        profile,
        opts,
        MissionIo {
            actions: action_rx,
            snapshots: snap_tx,
            fleet: None,
        },
        guard.clone(),
    ));
    let signals = tokio::spawn(quit_on_signals(action_tx.clone()));
    let autopilot = auto.then(|| {
        tokio::spawn(super::headless::script(
            profile_for_script,
            snap_rx.clone(),
            action_tx.clone(),
            false,
        ))
    });
    let quit_tx = action_tx.clone();
    let ui = crate::ui::run(snap_rx, action_tx, FRAME_RATE_HZ).await;
    // The screen is gone (and the terminal restored): make sure the mission lands and ends.
    let _ = quit_tx.send(Action::Quit).await;
    drop(quit_tx);
    signals.abort();
    if let Some(a) = autopilot {
        a.abort();
    }
    if let Err(e) = &ui {
        eprintln!("cfswarm: the console stopped: {e:#}");
    }
    if guard.airborne() > 0 {
        eprintln!("cfswarm: landing every drone before exiting…");
    }
    let report = match mission.await {
        Ok(r) => r,
        Err(e) => {
            eprintln!("cfswarm: the mission task failed ({e}); landing every drone");
            let n = guard.land_all(land_s).await;
            eprintln!("cfswarm: {n} drone(s) landed by the guard");
            return Ok(ExitCode::FAILURE);
        }
    };
    println!("{}", report.summary);
    if let Some(Ok(rec)) = &report.recording {
        println!("recording: {}", rec.path.display());
    }
    Ok(if ui.is_ok() && report.failed.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

async fn quit_on_signals(actions: mpsc::Sender<Action>) {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        let (Ok(mut int), Ok(mut term)) = (
            signal(SignalKind::interrupt()),
            signal(SignalKind::terminate()),
        ) else {
            return;
        };
        loop {
            tokio::select! {
                _ = int.recv() => {}
                _ = term.recv() => {}
            }
            if actions.send(Action::Quit).await.is_err() {
                return;
            }
        }
    }
    #[cfg(not(unix))]
    {
        while tokio::signal::ctrl_c().await.is_ok() {
            if actions.send(Action::Quit).await.is_err() {
                return;
            }
        }
    }
}
