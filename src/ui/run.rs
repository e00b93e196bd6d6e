//! The frame loop: redraw the newest snapshot at a steady frame rate (independent of the
//! control rate), read terminal events between frames, turn keys into actions through the key
//! tables and send them. The loop runs on its own OS thread (tokio's blocking pool), so a slow
//! terminal (SSH) never stalls an async worker; it takes each snapshot by cloning it out of
//! the `watch` channel, so the mission never waits on the screen.
//!
//! Frame pacing uses the wall clock: the screen is for a human on a real terminal, and nothing
//! on it feeds back into control. [`run_loop`] is generic over the backend and the event
//! source so tests drive it with a `TestBackend` and scripted keys.
//!
//! A terminal that goes away (its window closed, the SSH session dropped: the kernel hangs it
//! up) ends the loop with [`TerminalLost`], found either by our own poll(2) of the terminal
//! before every read (a hang-up) or by a failed write while drawing. After that the loop
//! neither reads nor draws: crossterm's reader, asked to read a hung-up terminal, loops for
//! ever on its end-of-file (crossterm 0.29, `event/source/unix/mio.rs`, `try_read`), so it is
//! only asked once our poll has seen input and no hang-up.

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

/// The terminal is gone: it hung up (its window was closed) or can no longer be written. The
/// screen loop ends with this error; the caller treats it as the SIGHUP it is (land and end).
#[derive(Debug, thiserror::Error)]
#[error("the terminal hung up ({how})")]
pub struct TerminalLost {
    /// How it showed: a hang-up on its input, a failed read or write.
    pub how: &'static str,
}

impl TerminalLost {
    /// The error an event source returns for a hung-up terminal.
    pub fn io(how: &'static str) -> io::Error {
        io::Error::new(io::ErrorKind::BrokenPipe, Self { how })
    }

    /// Whether `e` says the terminal is gone: our own hang-up error, or the errors a
    /// hung-up or closed terminal gives (EIO on a hung-up tty, EPIPE, ENXIO, EBADF).
    pub fn from_io(e: &io::Error, how: &'static str) -> Option<Self> {
        if let Some(lost) = e.get_ref().and_then(|inner| inner.downcast_ref::<Self>()) {
            return Some(Self { how: lost.how });
        }
        let gone = e.kind() == io::ErrorKind::BrokenPipe
            || matches!(e.raw_os_error(), Some(code) if is_gone_errno(code));
        gone.then_some(Self { how })
    }
}

#[cfg(unix)]
fn is_gone_errno(code: i32) -> bool {
    matches!(code, libc::EIO | libc::ENXIO | libc::EBADF | libc::EPIPE)
}

#[cfg(not(unix))]
fn is_gone_errno(_code: i32) -> bool {
    false
}

/// Events from the real terminal: our own poll(2) of it for the wait (it sees a hang-up),
/// crossterm's poll/read only for input that is there (or already buffered by crossterm).
pub struct CrosstermEvents;

impl EventSource for CrosstermEvents {
    fn next_event(&mut self, timeout: Duration) -> io::Result<Option<Event>> {
        // A hang-up first: crossterm's own poll would read the dead terminal and spin.
        terminal_ready(Duration::ZERO)?;
        // Events crossterm already holds (a paste or fast typing gives several per read).
        if event::poll(Duration::ZERO)? {
            return event::read().map(Some);
        }
        if !terminal_ready(timeout)? {
            return Ok(None);
        }
        if event::poll(Duration::ZERO)? {
            event::read().map(Some)
        } else {
            Ok(None) // a partial escape sequence: the rest comes with the next poll
        }
    }
}

/// Wait up to `timeout` for input on the terminal crossterm reads (standard input when it is
/// a terminal, as crossterm 0.29's `tty_fd` chooses; otherwise `/dev/tty`, which we do not
/// poll and crossterm's poll waits for). `Ok(true)`: input is there; an error once the
/// terminal has hung up or is gone.
#[cfg(unix)]
fn terminal_ready(timeout: Duration) -> io::Result<bool> {
    // SAFETY: isatty only inspects the descriptor.
    if unsafe { libc::isatty(libc::STDIN_FILENO) } != 1 {
        return event::poll(timeout);
    }
    let mut fds = libc::pollfd {
        fd: libc::STDIN_FILENO,
        events: libc::POLLIN,
        revents: 0,
    };
    let ms = timeout.as_millis().min(i32::MAX as u128) as i32;
    // SAFETY: one valid pollfd, its count, and a bounded timeout.
    let r = unsafe { libc::poll(&mut fds, 1, ms) };
    if r < 0 {
        let e = io::Error::last_os_error();
        return if e.kind() == io::ErrorKind::Interrupted {
            Ok(false) // a signal (SIGWINCH, SIGHUP): the caller polls again
        } else {
            Err(e)
        };
    }
    // A hung-up tty polls as POLLHUP (Linux `hung_up_tty_poll`); a closed one as POLLNVAL.
    if fds.revents & (libc::POLLHUP | libc::POLLERR | libc::POLLNVAL) != 0 {
        return Err(TerminalLost::io("a hang-up on its input"));
    }
    Ok(r > 0)
}

#[cfg(not(unix))]
fn terminal_ready(timeout: Duration) -> io::Result<bool> {
    event::poll(timeout)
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
        if let Err(e) = terminal.draw(|frame| super::draw(frame, &snapshot, &ui)) {
            let lost = (&e as &(dyn std::error::Error + 'static))
                .downcast_ref::<io::Error>()
                .and_then(|io| TerminalLost::from_io(io, "writing to it failed"));
            return Err(match lost {
                Some(lost) => lost.into(),
                None => anyhow::Error::new(e).context("drawing the console"),
            });
        }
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
            let ev = match events.next_event(timeout) {
                Ok(Some(ev)) => ev,
                Ok(None) => break,
                Err(e) => {
                    return Err(match TerminalLost::from_io(&e, "reading it failed") {
                        Some(lost) => lost.into(),
                        None => anyhow::Error::new(e).context("reading the terminal"),
                    });
                }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dead_terminal_is_told_apart_from_other_errors() {
        let ours = TerminalLost::io("a hang-up on its input");
        assert_eq!(
            TerminalLost::from_io(&ours, "reading it failed").map(|l| l.how),
            Some("a hang-up on its input"),
            "our own hang-up keeps its description"
        );
        #[cfg(unix)]
        {
            let eio = io::Error::from_raw_os_error(libc::EIO);
            assert_eq!(
                TerminalLost::from_io(&eio, "writing to it failed").map(|l| l.how),
                Some("writing to it failed"),
                "EIO is what a hung-up tty gives"
            );
        }
        let other = io::Error::new(io::ErrorKind::InvalidData, "bad bytes");
        assert!(TerminalLost::from_io(&other, "reading it failed").is_none());
    }
}
