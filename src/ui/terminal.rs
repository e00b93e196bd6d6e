//! The real terminal: a guard that enters raw mode and the alternate screen and gives the
//! terminal back on drop, on error and on panic (a panic hook restores it before the panic
//! message prints, so the message is readable). Restoring is idempotent: the guard's drop, the
//! panic hook and an explicit [`restore`] may all run, and only the first one writes.
//!
//! Nothing here may panic on a terminal that has gone away (hung up): every write's error is
//! ignored or returned, never printed.
//!
//! This module owns the terminal only; it must not stop drones — a panic's effect on the fleet
//! is the mission's concern.

use std::io::{self, Stdout, Write};
use std::mem::ManuallyDrop;
use std::panic::PanicHookInfo;
use std::sync::Once;
use std::sync::atomic::{AtomicBool, Ordering};

use crossterm::cursor::{Hide, Show};
use crossterm::terminal::{
    Clear, ClearType, EnterAlternateScreen, LeaveAlternateScreen, disable_raw_mode, enable_raw_mode,
};
use ratatui::Terminal;
use ratatui::backend::CrosstermBackend;

/// Whether a session has the terminal, and the one-shot restore of it.
#[derive(Debug, Default)]
pub struct TerminalSession {
    active: AtomicBool,
}

impl TerminalSession {
    pub const fn new() -> Self {
        Self {
            active: AtomicBool::new(false),
        }
    }

    /// Mark the terminal as taken (raw mode and alternate screen about to be entered).
    pub fn begin(&self) {
        self.active.store(true, Ordering::SeqCst);
    }

    pub fn is_active(&self) -> bool {
        self.active.load(Ordering::SeqCst)
    }

    /// Give the terminal back once: leave the alternate screen and show the cursor on `out`,
    /// then leave raw mode with `leave_raw`. Returns `Ok(true)` if this call restored it,
    /// `Ok(false)` if it was not taken (or already given back).
    pub fn restore_to<W: Write>(
        &self,
        out: &mut W,
        leave_raw: impl FnOnce() -> io::Result<()>,
    ) -> io::Result<bool> {
        if !self.active.swap(false, Ordering::SeqCst) {
            return Ok(false);
        }
        // Do every step even when one fails; report the first failure.
        let screen = crossterm::execute!(out, LeaveAlternateScreen, Show);
        let raw = leave_raw();
        screen.and(raw).map(|()| true)
    }
}

/// The process's terminal session (there is one terminal).
static SESSION: TerminalSession = TerminalSession::new();
static HOOK: Once = Once::new();

/// Give the real terminal back (idempotent; safe to call when it was never taken).
pub fn restore() -> io::Result<()> {
    SESSION
        .restore_to(&mut io::stdout(), disable_raw_mode)
        .map(|_| ())
}

/// A panic hook that runs `restore` and then `previous` (which prints the message).
pub fn restoring_hook(
    restore: impl Fn() + Send + Sync + 'static,
    previous: Box<dyn Fn(&PanicHookInfo<'_>) + Send + Sync + 'static>,
) -> Box<dyn Fn(&PanicHookInfo<'_>) + Send + Sync + 'static> {
    Box::new(move |info| {
        restore();
        previous(info);
    })
}

/// Install (once per process) a panic hook that restores the terminal before the default
/// hook prints the panic.
pub fn install_panic_hook() {
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(restoring_hook(
            || {
                let _ = restore();
            },
            previous,
        ));
    });
}

/// Raw mode + alternate screen for as long as it lives.
pub struct TerminalGuard {
    /// Dropped by hand in [`TerminalGuard`]'s drop, and only when the terminal still takes
    /// writes: ratatui's own drop shows the cursor and, when that fails (a hung-up terminal),
    /// `eprintln!`s the failure (ratatui-core 0.1.2, `Terminal`'s `Drop`), which panics with
    /// stderr gone too — in the screen thread, or, while unwinding from another panic, as an
    /// abort of the whole process.
    terminal: ManuallyDrop<Terminal<CrosstermBackend<Stdout>>>,
}

impl TerminalGuard {
    /// Take the terminal: install the panic hook, enter raw mode and the alternate screen, hide
    /// the cursor. On any failure the terminal is given back before the error returns.
    pub fn enter() -> io::Result<Self> {
        install_panic_hook();
        SESSION.begin();
        let entered = (|| {
            enable_raw_mode()?;
            // Clear with crossterm, not `Terminal::clear`: that one asks the terminal for the
            // cursor position, a round trip that stalls on slow links and terminals that
            // never answer.
            crossterm::execute!(
                io::stdout(),
                EnterAlternateScreen,
                Hide,
                Clear(ClearType::All)
            )?;
            Terminal::new(CrosstermBackend::new(io::stdout()))
        })();
        match entered {
            Ok(terminal) => Ok(Self {
                terminal: ManuallyDrop::new(terminal),
            }),
            Err(e) => {
                let _ = restore();
                Err(e)
            }
        }
    }

    pub fn terminal(&mut self) -> &mut Terminal<CrosstermBackend<Stdout>> {
        &mut self.terminal
    }
}

impl Drop for TerminalGuard {
    fn drop(&mut self) {
        let _ = restore();
        if self.terminal.show_cursor().is_ok() {
            // SAFETY: dropped once, here, and never used again.
            unsafe { ManuallyDrop::drop(&mut self.terminal) };
        }
        // Otherwise the terminal is gone: leak its buffers (once per process) rather than
        // let ratatui's drop print to a dead stderr.
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn restore_writes_once_and_only_when_taken() {
        let session = TerminalSession::new();
        let mut out = Vec::new();
        let mut raw_calls = 0;
        assert!(!session.restore_to(&mut out, || Ok(())).unwrap_or(true));
        assert!(out.is_empty(), "nothing to give back before begin()");

        session.begin();
        assert!(session.is_active());
        let done = session.restore_to(&mut out, || {
            raw_calls += 1;
            Ok(())
        });
        assert!(matches!(done, Ok(true)));
        let text = String::from_utf8_lossy(&out).to_string();
        assert!(
            text.contains("\x1b[?1049l"),
            "leaves the alternate screen: {text:?}"
        );
        assert!(text.contains("\x1b[?25h"), "shows the cursor: {text:?}");

        let len = out.len();
        let again = session.restore_to(&mut out, || {
            raw_calls += 1;
            Ok(())
        });
        assert!(matches!(again, Ok(false)));
        assert_eq!(out.len(), len, "second restore writes nothing");
        assert_eq!(raw_calls, 1);
        assert!(!session.is_active());
    }

    #[test]
    fn a_failing_step_does_not_skip_the_others() {
        let session = TerminalSession::new();
        session.begin();
        let mut out = Vec::new();
        let r = session.restore_to(&mut out, || Err(io::Error::other("no tty")));
        assert!(r.is_err());
        assert!(!out.is_empty(), "the screen was still restored");
        assert!(!session.is_active(), "no second attempt");
    }
}
