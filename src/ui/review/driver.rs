//! The review driver: the task that owns the [`Player`], applies the screen's
//! [`ReviewAction`]s and publishes a [`Snapshot`] on a `watch` channel — at once after an
//! action, and every frame while playing (paused, nothing changes, nothing is rebuilt).
//!
//! Time is `tokio::time`, so tests run it on tokio's paused clock: playing for 10 s of
//! virtual time at ×2 moves the position by 20 s of log time.

use tokio::sync::{mpsc, watch};
use tokio::time::{Instant, MissedTickBehavior};

use crate::mission::snapshot::Snapshot;
use crate::ui::keys::ReviewAction;

use super::player::Player;

/// The frame period for a rate, clamped to 1–120 Hz (30 Hz for a non-finite rate).
fn frame_period(frame_rate_hz: f64) -> std::time::Duration {
    let hz = if frame_rate_hz.is_finite() {
        frame_rate_hz.clamp(1.0, 120.0)
    } else {
        30.0
    };
    std::time::Duration::from_secs_f64(1.0 / hz)
}

/// Drive `player` until a [`ReviewAction::Quit`], until the action channel closes, or until
/// nobody watches the snapshots any more. Publishes the first frame at once. Returns the
/// player as it ended (for tests and for a summary of where the operator stopped).
pub async fn drive(
    mut player: Player,
    mut actions: mpsc::Receiver<ReviewAction>,
    snapshots: watch::Sender<Snapshot>,
    frame_rate_hz: f64,
) -> Player {
    snapshots.send_replace(player.snapshot());
    let mut ticks = tokio::time::interval(frame_period(frame_rate_hz));
    ticks.set_missed_tick_behavior(MissedTickBehavior::Delay);
    let mut last = Instant::now();
    loop {
        tokio::select! {
            action = actions.recv() => {
                let now = Instant::now();
                // Time played before the action counts at the speed it was played at.
                player.advance((now - last).as_secs_f64());
                last = now;
                match action {
                    Some(a) if player.apply(a) => {}
                    _ => return player,
                }
                snapshots.send_replace(player.snapshot());
            }
            _ = ticks.tick() => {
                let now = Instant::now();
                let moved = player.advance((now - last).as_secs_f64());
                last = now;
                if moved {
                    snapshots.send_replace(player.snapshot());
                }
            }
        }
        if snapshots.is_closed() {
            return player;
        }
    }
}

/// [`drive`] for a live flight (`cfswarm watch`): as [`drive`], and every `refresh_s` the
/// player takes the newest log from `latest` ([`Player::refresh`]; `None`: nothing new).
pub async fn drive_live(
    mut player: Player,
    mut actions: mpsc::Receiver<ReviewAction>,
    snapshots: watch::Sender<Snapshot>,
    frame_rate_hz: f64,
    refresh_s: f64,
    mut latest: impl FnMut() -> Option<crate::record::FlightLog> + Send,
) -> Player {
    snapshots.send_replace(player.snapshot());
    let mut ticks = tokio::time::interval(frame_period(frame_rate_hz));
    ticks.set_missed_tick_behavior(MissedTickBehavior::Delay);
    let mut refresh =
        tokio::time::interval(std::time::Duration::from_secs_f64(refresh_s.max(0.05)));
    refresh.set_missed_tick_behavior(MissedTickBehavior::Delay);
    let mut last = Instant::now();
    loop {
        tokio::select! {
            action = actions.recv() => {
                let now = Instant::now();
                player.advance((now - last).as_secs_f64());
                last = now;
                match action {
                    Some(a) if player.apply(a) => {}
                    _ => return player,
                }
                snapshots.send_replace(player.snapshot());
            }
            _ = refresh.tick() => {
                if let Some(log) = latest() {
                    player.refresh(log);
                    snapshots.send_replace(player.snapshot());
                }
            }
            _ = ticks.tick() => {
                let now = Instant::now();
                let moved = player.advance((now - last).as_secs_f64());
                last = now;
                if moved {
                    snapshots.send_replace(player.snapshot());
                }
            }
        }
        if snapshots.is_closed() {
            return player;
        }
    }
}
