//! Process-level exit paths of a flight: SIGINT, SIGTERM, a lost terminal (SIGHUP, or the
//! console finding its terminal hung up: a hang-up on its input, a failed write) and a panic in
//! any thread or task of the process. Each is an *exit event*; the mission polls
//! [`ExitWatch::poll`] every control tick: the first event lands every airborne drone and ends
//! the flight (failed, with the reason), and every further **operator signal** (SIGINT,
//! SIGTERM) stops every drone at once (STOP ALL), as Ctrl-C twice does in the console.
//!
//! Neither a panic nor a lost terminal ever escalates to STOP ALL: one bug must not cut motors
//! in the air, and a closed terminal is one event however many ways it shows (the kernel's
//! SIGHUP, a shell passing SIGHUP on to its jobs, the screen's read and write errors, a panic
//! message that cannot be printed): only the first of them is noted at all.
//!
//! Only the binary listens ([`ExitWatch::install`] registers the process-wide panic hook, and
//! [`ExitWatch::listen`] the signal handlers); library callers and tests pass no watch and
//! keep the default signal behaviour. Messages go to stderr and never panic on a closed
//! terminal ([`say`]).

use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

/// What the mission must do after a [`ExitWatch::poll`].
#[derive(Clone, Debug, PartialEq)]
pub enum ExitRequest {
    /// Land every airborne drone, then end the flight as failed for `reason`.
    LandAndEnd { reason: String },
    /// Stop every drone now (a further signal while landing): `reason` names it.
    StopAll { reason: String },
}

/// What kind of exit event: it decides whether a later one escalates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExitCause {
    /// SIGINT or SIGTERM: the operator (or a supervisor) asks the process to end. A second
    /// one while landing stops every drone.
    Signal,
    /// The terminal is gone (SIGHUP, or the screen found it hung up). Noted once; never
    /// escalates.
    TerminalClosed,
    /// A panic or a fatal fault. Never escalates.
    Fault,
}

#[derive(Debug, Default)]
struct Events {
    /// Every event so far, in order.
    seen: Vec<(ExitCause, String)>,
}

/// Exit events of this process, shared by the signal listener, the panic hook and the
/// mission.
#[derive(Debug, Default)]
pub struct ExitWatch {
    events: Mutex<Events>,
    /// Events the mission has acted on.
    taken: AtomicU32,
    /// Whether [`Self::listen`] should print what it does (headless: yes; console: the
    /// screen's event list shows it).
    quiet: std::sync::atomic::AtomicBool,
}

static PROCESS: OnceLock<Arc<ExitWatch>> = OnceLock::new();

impl ExitWatch {
    /// A watch with no hooks (tests feed it with [`Self::note`]).
    pub fn new() -> Arc<Self> {
        Arc::new(Self::default())
    }

    /// The process's watch, with a panic hook that notes every panic (any thread, any tokio
    /// task) after the previous hook has printed it. Idempotent. For the binary only: a
    /// library must not take over the process's panic hook.
    pub fn install() -> Arc<Self> {
        PROCESS
            .get_or_init(|| {
                let watch = Self::new();
                let w = watch.clone();
                let previous = std::panic::take_hook();
                std::panic::set_hook(Box::new(move |info| {
                    // Noted before anything is printed: printing goes to a terminal that may
                    // be gone, and nothing it does may keep the mission from landing.
                    let thread = std::thread::current()
                        .name()
                        .unwrap_or("unnamed")
                        .to_string();
                    let payload = info
                        .payload()
                        .downcast_ref::<&str>()
                        .map(|s| s.to_string())
                        .or_else(|| info.payload().downcast_ref::<String>().cloned())
                        .unwrap_or_else(|| "(no message)".into());
                    w.note(
                        ExitCause::Fault,
                        match info.location() {
                            Some(at) => format!(
                                "a panic in thread `{thread}` at {}:{}: {payload}",
                                at.file(),
                                at.line()
                            ),
                            None => format!("a panic in thread `{thread}`: {payload}"),
                        },
                    );
                    previous(info);
                }));
                watch
            })
            .clone()
    }

    /// Do not print from the signal listener (the console shows events on its screen).
    pub fn set_quiet(&self, quiet: bool) {
        self.quiet.store(quiet, Ordering::Relaxed);
    }

    /// Record an exit event. A lost terminal is recorded only once (the first way it shows);
    /// returns whether this one was recorded.
    pub fn note(&self, cause: ExitCause, text: String) -> bool {
        let mut e = self.events.lock().unwrap_or_else(|p| p.into_inner());
        if cause == ExitCause::TerminalClosed
            && e.seen.iter().any(|(c, _)| *c == ExitCause::TerminalClosed)
        {
            return false;
        }
        e.seen.push((cause, text));
        true
    }

    /// The console found its terminal gone (`how`: a hang-up on its input, a failed write):
    /// the same event as SIGHUP, noted only if no SIGHUP came first.
    pub fn terminal_closed(&self, how: &str) {
        self.note(
            ExitCause::TerminalClosed,
            format!("the terminal hung up ({how})"),
        );
    }

    /// The first exit event, if any (why the process is ending).
    pub fn reason(&self) -> Option<String> {
        let e = self.events.lock().unwrap_or_else(|p| p.into_inner());
        e.seen.first().map(|(_, t)| t.clone())
    }

    /// What the mission must do about events it has not seen yet (at most one request per
    /// call; call every tick). The first event lands; a later SIGINT/SIGTERM stops all.
    pub fn poll(&self) -> Option<ExitRequest> {
        let e = self.events.lock().unwrap_or_else(|p| p.into_inner());
        let taken = self.taken.load(Ordering::Relaxed) as usize;
        let (k, (cause, text)) = e.seen.iter().enumerate().nth(taken)?;
        self.taken.store(k as u32 + 1, Ordering::Relaxed);
        Some(if k == 0 {
            ExitRequest::LandAndEnd {
                reason: text.clone(),
            }
        } else if *cause == ExitCause::Signal {
            ExitRequest::StopAll {
                reason: text.clone(),
            }
        } else {
            // A further panic, or the terminal closing, while landing: nothing more to do
            // (already ending).
            return None;
        })
    }

    /// Listen for SIGINT, SIGTERM and SIGHUP until the runtime ends, noting each. Must run
    /// inside a tokio runtime (spawn it). The first signal replaces the default action
    /// (terminate) for the rest of the process's life.
    pub async fn listen(self: Arc<Self>) {
        #[cfg(unix)]
        {
            use tokio::signal::unix::{SignalKind, signal};
            let (Ok(mut int), Ok(mut term), Ok(mut hup)) = (
                signal(SignalKind::interrupt()),
                signal(SignalKind::terminate()),
                signal(SignalKind::hangup()),
            ) else {
                say("cfswarm: cannot listen for signals; Ctrl-C and kill end the process at once");
                return;
            };
            loop {
                let (cause, name) = tokio::select! {
                    _ = int.recv() => (ExitCause::Signal, "SIGINT (interrupted)"),
                    _ = term.recv() => (ExitCause::Signal, "SIGTERM (terminated)"),
                    _ = hup.recv() => (ExitCause::TerminalClosed, "SIGHUP (the terminal hung up)"),
                };
                self.signalled(cause, name);
            }
        }
        #[cfg(not(unix))]
        {
            while tokio::signal::ctrl_c().await.is_ok() {
                self.signalled(ExitCause::Signal, "Ctrl-C (interrupted)");
            }
        }
    }

    fn signalled(&self, cause: ExitCause, name: &str) {
        let first = self.reason().is_none();
        if !self.note(cause, name.to_string()) || self.quiet.load(Ordering::Relaxed) {
            return;
        }
        say(&match (first, cause) {
            (true, ExitCause::Signal) => format!(
                "cfswarm: {name}: landing every drone (SIGINT or SIGTERM again stops every motor)"
            ),
            (true, _) => format!("cfswarm: {name}: landing every drone"),
            (false, ExitCause::Signal) => format!("cfswarm: {name} while landing: STOP ALL"),
            (false, _) => format!("cfswarm: {name} while landing: still landing"),
        });
    }
}

/// Write a line to stderr, ignoring errors (a closed terminal must not turn into a panic).
pub fn say(text: &str) {
    use std::io::Write;
    let mut err = std::io::stderr().lock();
    let _ = writeln!(err, "{text}");
}

/// Write a line to stdout, ignoring errors.
pub fn say_out(text: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{text}").and_then(|_| out.flush());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_event_lands_a_second_signal_stops_all_and_panics_never_escalate() {
        let w = ExitWatch::new();
        assert_eq!(w.poll(), None);
        w.note(ExitCause::Fault, "a panic in thread `x`: boom".into());
        assert_eq!(
            w.poll(),
            Some(ExitRequest::LandAndEnd {
                reason: "a panic in thread `x`: boom".into()
            })
        );
        assert_eq!(w.poll(), None, "acted on once");
        w.note(ExitCause::Fault, "another panic".into());
        assert_eq!(w.poll(), None, "a second panic does not stop the motors");
        w.note(ExitCause::Signal, "SIGTERM".into());
        assert_eq!(
            w.poll(),
            Some(ExitRequest::StopAll {
                reason: "SIGTERM".into()
            })
        );
        assert_eq!(w.reason().as_deref(), Some("a panic in thread `x`: boom"));
    }

    #[test]
    fn two_signals_between_polls_are_both_acted_on_in_order() {
        let w = ExitWatch::new();
        w.note(ExitCause::Signal, "SIGINT".into());
        w.note(ExitCause::Signal, "SIGTERM".into());
        assert!(matches!(w.poll(), Some(ExitRequest::LandAndEnd { .. })));
        assert!(matches!(w.poll(), Some(ExitRequest::StopAll { .. })));
        assert_eq!(w.poll(), None);
    }

    /// A closed terminal shows several ways at once (SIGHUP from the kernel and again from a
    /// shell, the screen's read and write errors): one event, whatever shows first, and it
    /// never stops the motors of a landing fleet.
    #[test]
    fn a_closed_terminal_is_one_event_and_never_stops_all() {
        let w = ExitWatch::new();
        w.terminal_closed("its input hung up");
        assert!(!w.note(ExitCause::TerminalClosed, "SIGHUP".into()));
        w.terminal_closed("writing to it failed");
        assert_eq!(
            w.poll(),
            Some(ExitRequest::LandAndEnd {
                reason: "the terminal hung up (its input hung up)".into()
            })
        );
        assert_eq!(w.poll(), None, "the same event, not a second one");
        // The operator's SIGTERM on top still stops every drone.
        w.note(ExitCause::Signal, "SIGTERM".into());
        assert!(matches!(w.poll(), Some(ExitRequest::StopAll { .. })));
    }

    /// A panic first (say, printing to the dead terminal), the kernel's SIGHUP second: still
    /// only a landing.
    #[test]
    fn a_hang_up_after_another_event_does_not_escalate() {
        let w = ExitWatch::new();
        w.note(
            ExitCause::Fault,
            "a panic in thread `ui`: failed printing".into(),
        );
        assert!(matches!(w.poll(), Some(ExitRequest::LandAndEnd { .. })));
        assert!(w.note(ExitCause::TerminalClosed, "SIGHUP".into()));
        assert_eq!(w.poll(), None);
        let w = ExitWatch::new();
        w.note(ExitCause::Signal, "SIGTERM".into());
        w.note(ExitCause::TerminalClosed, "SIGHUP".into());
        assert!(matches!(w.poll(), Some(ExitRequest::LandAndEnd { .. })));
        assert_eq!(w.poll(), None, "SIGHUP after SIGTERM: still landing");
    }
}
