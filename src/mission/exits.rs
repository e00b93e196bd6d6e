//! Process-level exit paths of a flight: SIGINT, SIGTERM, SIGHUP (a closed terminal hangs up
//! its session, so a lost terminal arrives here too) and a panic in any thread or task of the
//! process. Each is an *exit event*; the mission polls [`ExitWatch::poll`] every control tick:
//! the first event lands every airborne drone and ends the flight (failed, with the reason),
//! and every further **signal** stops every drone at once (STOP ALL), as Ctrl-C twice does in
//! the console. A panic never escalates to STOP ALL (one bug must not cut motors in the air).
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

#[derive(Debug, Default)]
struct Events {
    /// Every event so far, in order: (signal?, text).
    seen: Vec<(bool, String)>,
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
                    previous(info);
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
                    w.note(false, format!("a panic in thread `{thread}`: {payload}"));
                }));
                watch
            })
            .clone()
    }

    /// Do not print from the signal listener (the console shows events on its screen).
    pub fn set_quiet(&self, quiet: bool) {
        self.quiet.store(quiet, Ordering::Relaxed);
    }

    /// Record an exit event: `signal` (true) or a panic / fatal fault (false).
    pub fn note(&self, signal: bool, text: String) {
        let mut e = self.events.lock().unwrap_or_else(|p| p.into_inner());
        e.seen.push((signal, text));
    }

    /// The first exit event, if any (why the process is ending).
    pub fn reason(&self) -> Option<String> {
        let e = self.events.lock().unwrap_or_else(|p| p.into_inner());
        e.seen.first().map(|(_, t)| t.clone())
    }

    /// What the mission must do about events it has not seen yet (at most one request per
    /// call; call every tick). The first event lands; a later signal stops all.
    pub fn poll(&self) -> Option<ExitRequest> {
        let e = self.events.lock().unwrap_or_else(|p| p.into_inner());
        let taken = self.taken.load(Ordering::Relaxed) as usize;
        let (k, (signal, text)) = e.seen.iter().enumerate().nth(taken)?;
        self.taken.store(k as u32 + 1, Ordering::Relaxed);
        Some(if k == 0 {
            ExitRequest::LandAndEnd {
                reason: text.clone(),
            }
        } else if *signal {
            ExitRequest::StopAll {
                reason: text.clone(),
            }
        } else {
            // A further panic while landing: nothing more to do (already ending).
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
                let name = tokio::select! {
                    _ = int.recv() => "SIGINT (interrupted)",
                    _ = term.recv() => "SIGTERM (terminated)",
                    _ = hup.recv() => "SIGHUP (the terminal hung up)",
                };
                self.signalled(name);
            }
        }
        #[cfg(not(unix))]
        {
            while tokio::signal::ctrl_c().await.is_ok() {
                self.signalled("Ctrl-C (interrupted)");
            }
        }
    }

    fn signalled(&self, name: &str) {
        let first = self.reason().is_none();
        self.note(true, name.to_string());
        if !self.quiet.load(Ordering::Relaxed) {
            say(&if first {
                format!("cfswarm: {name}: landing every drone (a second signal stops every motor)")
            } else {
                format!("cfswarm: {name} again: STOP ALL")
            });
        }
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
        w.note(false, "a panic in thread `x`: boom".into());
        assert_eq!(
            w.poll(),
            Some(ExitRequest::LandAndEnd {
                reason: "a panic in thread `x`: boom".into()
            })
        );
        assert_eq!(w.poll(), None, "acted on once");
        w.note(false, "another panic".into());
        assert_eq!(w.poll(), None, "a second panic does not stop the motors");
        w.note(true, "SIGTERM".into());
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
        w.note(true, "SIGHUP".into());
        w.note(true, "SIGTERM".into());
        assert!(matches!(w.poll(), Some(ExitRequest::LandAndEnd { .. })));
        assert!(matches!(w.poll(), Some(ExitRequest::StopAll { .. })));
        assert_eq!(w.poll(), None);
    }
}
