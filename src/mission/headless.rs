//! Headless flights: the profile's mission script with no screen — take off, fly every
//! formation for its hold time, land — with progress lines on stdout and a summary at the end.
//! This is how scripts and CI fly. The script only sends [`Action`]s and reads [`Snapshot`]s,
//! exactly as the console's operator would.
//!
//! Exit status: failure if separation was lost (a pair closer than Δ), a drone failed or was
//! lost, a drone is not down at the end, or the flight was ended early (a signal, a panic, the
//! recorder or the planner failing: [`super::exits`]). Output never panics on a closed
//! terminal.

use std::sync::Arc;
use std::time::Duration;

use tokio::sync::{mpsc, watch};

use crate::profile::Profile;

use super::exits::{ExitWatch, say, say_out};
use super::guard::FleetGuard;
use super::runner::{self, MissionIo, MissionOptions, MissionReport};
use super::snapshot::{Action, EventLevel, Phase, Snapshot};

/// Extra time allowed per phase before the script gives up and lands, s.
const PHASE_SLACK_S: f64 = 20.0;
/// Without formations, hover this long before landing, s.
const HOVER_ONLY_S: f64 = 5.0;

/// How a headless flight ended.
pub struct HeadlessOutcome {
    pub report: MissionReport,
    /// Reasons the flight counts as failed (empty: success).
    pub failures: Vec<String>,
}

/// Fly `profile` headless. `print` writes progress lines and the summary to stdout.
pub async fn fly(profile: Profile, opts: MissionOptions, print: bool) -> HeadlessOutcome {
    fly_with(profile, opts, print, None).await
}

/// [`fly`], handing the booted virtual drones to `fleet` (tests sample their true states).
pub async fn fly_with(
    profile: Profile,
    opts: MissionOptions,
    print: bool,
    fleet: Option<tokio::sync::oneshot::Sender<super::simfleet::SimFleet>>,
) -> HeadlessOutcome {
    fly_watched(profile, opts, print, fleet, None).await
}

/// [`fly_with`], ending early on the process's exit events (`cfswarm fly --headless`).
pub async fn fly_watched(
    profile: Profile,
    opts: MissionOptions,
    print: bool,
    fleet: Option<tokio::sync::oneshot::Sender<super::simfleet::SimFleet>>,
    exits: Option<Arc<ExitWatch>>,
) -> HeadlessOutcome {
    let (action_tx, action_rx) = mpsc::channel(64);
    let (snap_tx, snap_rx) = watch::channel(Snapshot::default());
    let guard = FleetGuard::new();
    let delta = profile.flight.safety_radius_m;
    let mission = tokio::spawn(runner::run(
        profile.clone(),
        opts,
        MissionIo {
            actions: action_rx,
            snapshots: snap_tx,
            fleet,
            exits: exits.clone(),
        },
        guard.clone(),
    ));
    let script = tokio::spawn(script(profile, snap_rx, action_tx, print));
    let report = match mission.await {
        Ok(r) => r,
        Err(e) => {
            // The mission task died: land what is still flying, then report.
            say(&format!(
                "cfswarm: the mission task failed ({e}); landing every drone"
            ));
            guard.land_all(2.5).await;
            script.abort();
            std::panic::resume_unwind(Box::new(format!("mission task failed: {e}")));
        }
    };
    script.abort();
    let mut failures = Vec::new();
    for (name, reason) in &report.failed {
        failures.push(format!("{name} failed: {reason}"));
    }
    if let Some((t, a, b, d)) = &report.min_separation
        && *d < delta
    {
        failures.push(format!(
            "separation lost: {a}–{b} {d:.3} m < Δ {delta:.2} m at {t:.1} s"
        ));
    }
    if !report.all_down {
        failures.push("a drone was not down at the end".into());
    }
    // A take-off the console refused (radio budget, no drone ready) is a failed flight,
    // not an empty success.
    for e in report
        .summary
        .errors
        .iter()
        .filter(|e| e.kind == crate::record::EventKind::Takeoff.as_str())
    {
        failures.push(e.message.clone());
    }
    if let Some(reason) = &report.fatal {
        failures.push(format!("ended early: {reason}"));
    }
    if print {
        print_report(&report, &failures);
    }
    HeadlessOutcome { report, failures }
}

/// The mission script: act on the snapshots as an operator would. Also the console's
/// autopilot (`cfswarm fly --auto`), with `print` off.
pub(super) async fn script(
    profile: Profile,
    mut snaps: watch::Receiver<Snapshot>,
    actions: mpsc::Sender<Action>,
    print: bool,
) {
    let mut printed = 0.0_f64;
    let mut step = Step::WaitReady;
    let mut step_t0 = 0.0;
    loop {
        if snaps.changed().await.is_err() {
            return;
        }
        let s = snaps.borrow_and_update().clone();
        if print {
            for e in s.events.iter().filter(|e| e.t_s > printed) {
                let lvl = match e.level {
                    EventLevel::Error => "ERROR ",
                    EventLevel::Warning => "WARN  ",
                    _ => "",
                };
                say_out(&format!("[{:7.2} s] {lvl}{}", e.t_s, e.text));
            }
            if let Some(e) = s.events.last() {
                printed = printed.max(e.t_s);
            }
        }
        let t = s.t_s;
        let next = match step {
            Step::WaitReady if s.phase == Phase::Ready => {
                let _ = actions.send(Action::TakeOff).await;
                Some(Step::TakingOff)
            }
            Step::TakingOff if s.phase == Phase::Flying => {
                if profile.formations.is_empty() {
                    Some(Step::Hover)
                } else {
                    let _ = actions.send(Action::NextFormation).await;
                    Some(Step::Formation(0))
                }
            }
            Step::TakingOff
                if matches!(s.phase, Phase::Ready | Phase::Landed)
                    && t - step_t0 > profile.flight.takeoff_s + PHASE_SLACK_S =>
            {
                // Nobody could take off.
                let _ = actions.send(Action::Quit).await;
                Some(Step::Done)
            }
            Step::Hover if t - step_t0 >= HOVER_ONLY_S => {
                let _ = actions.send(Action::Quit).await;
                Some(Step::Done)
            }
            Step::Formation(k) if t - step_t0 >= profile.formations[k].hold_s => {
                if k + 1 < profile.formations.len() {
                    let _ = actions.send(Action::NextFormation).await;
                    Some(Step::Formation(k + 1))
                } else {
                    let _ = actions.send(Action::Quit).await;
                    Some(Step::Done)
                }
            }
            Step::Formation(_) | Step::Hover if s.phase != Phase::Flying => {
                // Something ended the flight (all drones lost or stopped): finish.
                let _ = actions.send(Action::Quit).await;
                Some(Step::Done)
            }
            _ => None,
        };
        if let Some(n) = next {
            step = n;
            step_t0 = t;
        }
        if matches!(step, Step::WaitReady | Step::TakingOff) && t > 600.0 {
            let _ = actions.send(Action::Quit).await;
            step = Step::Done;
        }
        if step == Step::Done {
            // Keep the channel open until the mission ends, re-sending Quit now and then.
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Step {
    WaitReady,
    TakingOff,
    Hover,
    Formation(usize),
    Done,
}

fn print_report(r: &MissionReport, failures: &[String]) {
    say_out("");
    say_out(&r.summary.to_string());
    match &r.min_separation {
        Some((t, a, b, d)) => say_out(&format!(
            "minimum separation: {d:.3} m ({a}–{b} at {t:.1} s), Δ = {:.2} m ({:.0} % of Δ)",
            r.delta_m,
            100.0 * d / r.delta_m
        )),
        None => say_out("minimum separation: - (fewer than two drones flew)"),
    }
    if let Some((t, a, b, d)) = &r.min_to_obstacles {
        say_out(&format!(
            "closest to an obstacle's predicted track: {d:.3} m ({a} to {b} at {t:.1} s)"
        ));
    }
    say_out(&format!(
        "planner: {} calls, solve p50 {:.2} ms, p99 {:.2} ms, {} missed deadlines, {} over budget",
        r.planner_calls, r.planner_p50_ms, r.planner_p99_ms, r.deadline_misses, r.over_budget
    ));
    for t in &r.truth {
        say_out(&format!("truth {t}"));
    }
    match &r.recording {
        Some(Ok(rec)) => say_out(&format!(
            "recording: {} ({} messages, {} dropped)",
            rec.path.display(),
            rec.messages,
            rec.dropped
        )),
        Some(Err(e)) => say_out(&format!("recording: FAILED: {e}")),
        None => say_out("recording: off"),
    }
    if failures.is_empty() {
        say_out("result: ok");
    } else {
        for f in failures {
            say_out(&format!("result: FAILED — {f}"));
        }
    }
}
