//! The frame loop: redraw the newest snapshot at a steady frame rate (independent of the
//! control rate), read terminal events between frames, turn keys into actions through the key
//! tables and send them. The loop runs on its own OS thread (tokio's blocking pool), so a slow
//! terminal (SSH) never stalls an async worker; it takes each snapshot by cloning it out of
//! the `watch` channel, so the mission never waits on the screen.
//!
//! Frame pacing uses the wall clock: the screen is for a human on a real terminal, and nothing
//! on it feeds back into control. [`run_loop`] is generic over the backend and the event
//! source so tests drive it with a `TestBackend` and scripted keys.

use std::io;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use crossterm::event::{self, Event};
use ratatui::Terminal;
use ratatui::backend::Backend;
use tokio::sync::{mpsc, watch};

use super::keys::ReviewAction;
use super::state::{KeyOutcome, UiState};
use super::terminal::TerminalGuard;
use crate::mission::snapshot::{Action, Snapshot};

/// Where terminal events come from.
pub trait EventSource {
    /// The next event, waiting at most `timeout`; `None` if none came in time.
    fn next_event(&mut self, timeout: Duration) -> io::Result<Option<Event>>;
}

/// Events from the real terminal (crossterm's poll/read).
pub struct CrosstermEvents;

impl EventSource for CrosstermEvents {
    fn next_event(&mut self, timeout: Duration) -> io::Result<Option<Event>> {
        if event::poll(timeout)? {
            event::read().map(Some)
        } else {
            Ok(None)
        }
    }
}

/// What the loop hands to its sink.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Output {
    Live(Action),
    Review(ReviewAction),
}

/// The frame period for a rate, clamped to 1–120 Hz (a bad rate never spins or stalls).
fn frame_period(frame_rate_hz: f64) -> Duration {
    let hz = if frame_rate_hz.is_finite() {
        frame_rate_hz.clamp(1.0, 120.0)
    } else {
        30.0
    };
    Duration::from_secs_f64(1.0 / hz)
}

/// Fly screen: draw `snapshots` on the real terminal and send the operator's actions until a
/// quit has been asked for and the flight is over (landed, stopped, never took off), on a second
/// Ctrl-C, or when the mission closes either channel. The terminal is restored on every exit.
pub async fn run(
    snapshots: watch::Receiver<Snapshot>,
    actions: mpsc::Sender<Action>,
    frame_rate_hz: f64,
) -> anyhow::Result<()> {
    tokio::task::spawn_blocking(move || {
        on_terminal(snapshots, frame_rate_hz, |out| match out {
            Output::Live(a) => actions.blocking_send(a).is_ok(),
            Output::Review(_) => true,
        })
    })
    .await
    .context("console thread")?
}

/// Review screen: as [`run`], sending [`ReviewAction`]s; returns once `q` (or Ctrl-C) is sent.
pub async fn run_review(
    snapshots: watch::Receiver<Snapshot>,
    actions: mpsc::Sender<ReviewAction>,
    frame_rate_hz: f64,
) -> anyhow::Result<()> {
    tokio::task::spawn_blocking(move || {
        on_terminal(snapshots, frame_rate_hz, |out| match out {
            Output::Review(a) => actions.blocking_send(a).is_ok(),
            Output::Live(_) => true,
        })
    })
    .await
    .context("console thread")?
}

fn on_terminal(
    mut snapshots: watch::Receiver<Snapshot>,
    frame_rate_hz: f64,
    send: impl FnMut(Output) -> bool,
) -> anyhow::Result<()> {
    let mut guard = TerminalGuard::enter().context("taking the terminal")?;
    let result = run_loop(
        guard.terminal(),
        &mut CrosstermEvents,
        &mut snapshots,
        frame_period(frame_rate_hz),
        send,
    );
    drop(guard);
    result
}

/// The loop itself. `send` delivers one output and returns false when nobody listens any more
/// (the loop then ends). Returns when [`UiState::should_exit`] says so, on a second Ctrl-C, or
/// when the snapshot channel closes.
pub fn run_loop<B, E>(
    terminal: &mut Terminal<B>,
    events: &mut E,
    snapshots: &mut watch::Receiver<Snapshot>,
    frame_period: Duration,
    mut send: impl FnMut(Output) -> bool,
) -> anyhow::Result<()>
where
    B: Backend,
    B::Error: Send + Sync + 'static,
    E: EventSource,
{
    let mut ui = UiState::default();
    let mut next_frame = Instant::now();
    loop {
        if snapshots.has_changed().is_err() {
            return Ok(()); // the mission is gone
        }
        let snapshot = snapshots.borrow_and_update().clone();
        if ui.should_exit(&snapshot) {
            return Ok(());
        }
        terminal
            .draw(|frame| super::draw(frame, &snapshot, &ui))
            .context("drawing the console")?;
        // Scheduled frames advance the schedule; a redraw after a key does not.
        let now = Instant::now();
        if now >= next_frame {
            next_frame += frame_period;
            if next_frame < now {
                next_frame = now + frame_period; // late: skip, do not catch up
            }
        }
        // Handle input until the next frame is due; a key redraws at once.
        loop {
            let timeout = next_frame.saturating_duration_since(Instant::now());
            let Some(ev) = events.next_event(timeout).context("reading the terminal")? else {
                break;
            };
            let Event::Key(key) = ev else {
                if matches!(ev, Event::Resize(..)) {
                    break;
                }
                continue;
            };
            let out = match ui.handle_key(&key, &snapshot) {
                KeyOutcome::Nothing => None,
                KeyOutcome::Send(a) => Some(Output::Live(a)),
                KeyOutcome::Review(a) => Some(Output::Review(a)),
                KeyOutcome::LeaveNow => return Ok(()),
            };
            if let Some(out) = out
                && !send(out)
            {
                return Ok(()); // nobody listens to the keys any more
            }
            break;
        }
    }
}
