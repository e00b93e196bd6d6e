//! `cfswarm fly` with the screen: the mission task and the ratatui console side by side. The
//! console renders snapshots and sends actions; when it ends — quit, error or panic — the
//! mission lands every drone before the process exits, and the terminal is restored first.
//! Signals (SIGINT/SIGTERM sent with `kill`, which raw mode does not swallow, and SIGHUP from
//! a closed terminal) and panics reach the mission through the [`ExitWatch`]: the first lands
//! every drone and ends the flight, a second signal stops every drone. A terminal that hangs
//! up ends the screen ([`crate::ui::TerminalLost`]) and is noted as the same one event as its
//! SIGHUP, never a second: the mission lands headless, then the process exits non-zero with
//! the reason in the log. Nothing printed after the terminal is gone may panic.

use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use tokio::sync::{mpsc, watch};

use crate::profile::Profile;

use super::exits::{ExitWatch, say, say_out};
use super::guard::FleetGuard;
use super::runner::{self, MissionIo, MissionOptions};
use super::snapshot::{Action, Snapshot};

/// Console frame rate, Hz (drawing is separate from the 100 Hz control loop).
pub const FRAME_RATE_HZ: f64 = 20.0;

/// How long the screen may take to close once the mission has ended (it sees the closed
/// snapshot channel within a frame), s, on the runtime's clock. Past it the process goes on
/// without the screen: a screen thread stuck on a dead terminal must not keep it alive.
const SCREEN_CLOSE_S: f64 = 2.0;

/// Fly `profile` with the console until the operator quits and every drone is down. With
/// `auto`, the profile's mission script flies itself (take off, formations, land) while the
/// operator watches; every key still works (space stops all, `l` lands, `q` quits). `exits`:
/// the process's exit events (`None`: signals keep their default action).
pub async fn fly(
    profile: Profile,
    opts: MissionOptions,
    auto: bool,
    exits: Option<Arc<ExitWatch>>,
) -> anyhow::Result<ExitCode> {
    let (action_tx, action_rx) = mpsc::channel(64);
    let (snap_tx, snap_rx) = watch::channel(Snapshot::default());
    let guard = FleetGuard::new();
    let land_s = profile.flight.land_s;
    let profile_for_script = profile.clone();
    if let Some(x) = &exits {
        x.set_quiet(true); // the screen's event list says it
    }
    let mission = tokio::spawn(runner::run(
        profile,
        opts,
        MissionIo {
            actions: action_rx,
            snapshots: snap_tx,
            fleet: None,
            exits: exits.clone(),
        },
        guard.clone(),
    ));
    let autopilot = auto.then(|| {
        tokio::spawn(super::headless::script(
            profile_for_script,
            snap_rx.clone(),
            action_tx.clone(),
            false,
        ))
    });
    let quit_tx = action_tx.clone();
    let screen = crate::ui::run(snap_rx, action_tx, FRAME_RATE_HZ);
    tokio::pin!(screen);
    let mut mission = mission;
    let mut ended = None;
    let ui = tokio::select! {
        ui = &mut screen => ui,
        report = &mut mission => {
            ended = Some(report);
            tokio::time::timeout(Duration::from_secs_f64(SCREEN_CLOSE_S), &mut screen)
                .await
                .unwrap_or_else(|_| Err(anyhow::anyhow!("the screen did not close")))
        }
    };
    // The screen is gone (and the terminal restored): make sure the mission lands and ends.
    // A lost terminal is the SIGHUP event (noted once, whichever shows first), so the
    // flight ends for it and nothing escalates.
    if let (Err(e), Some(x)) = (&ui, &exits)
        && let Some(lost) = e.downcast_ref::<crate::ui::TerminalLost>()
    {
        x.terminal_closed(lost.how);
    }
    if let Some(x) = &exits {
        x.set_quiet(false);
    }
    let _ = quit_tx.send(Action::Quit).await;
    drop(quit_tx);
    if let Some(a) = autopilot {
        a.abort();
    }
    if let Err(e) = &ui {
        say(&format!("cfswarm: the console stopped: {e:#}"));
    }
    if guard.airborne() > 0 {
        say("cfswarm: landing every drone before exiting…");
    }
    let joined = match ended {
        Some(r) => r,
        None => mission.await,
    };
    let report = match joined {
        Ok(r) => r,
        Err(e) => {
            say(&format!(
                "cfswarm: the mission task failed ({e}); landing every drone"
            ));
            let n = guard.land_all(land_s).await;
            say(&format!("cfswarm: {n} drone(s) landed by the guard"));
            return Ok(ExitCode::FAILURE);
        }
    };
    say_out(&report.summary.to_string());
    if let Some(Ok(rec)) = &report.recording {
        say_out(&format!("recording: {}", rec.path.display()));
    }
    for t in &report.truth {
        say_out(&format!("truth {t}"));
    }
    if let Some(reason) = &report.fatal {
        say(&format!("cfswarm: the flight was ended early: {reason}"));
    }
    Ok(
        if ui.is_ok() && report.failed.is_empty() && report.fatal.is_none() {
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        },
    )
}
