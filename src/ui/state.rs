//! The console's own small state — selected drone, overlay open, a pending `x` prefix, quitting
//! — and the key dispatcher that resolves a key through the tables in [`super::keys`] against
//! that state. Everything else on screen comes from the snapshot.

use crossterm::event::{KeyCode, KeyEvent, KeyEventKind};

use super::keys::{self, KeyCommand, ReviewAction};
use crate::mission::snapshot::{Action, Phase, Snapshot};

/// What the UI remembers between frames.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UiState {
    /// The drone arrows/`HJKL` nudge (index into `Snapshot::drones`).
    pub selected: Option<usize>,
    /// The `?` overlay is open.
    pub help_open: bool,
    /// `x` was pressed: the next digit toggles that drone's exclusion.
    pub pending_exclude: bool,
    /// Quit was sent: the console leaves once the flight is over.
    pub quitting: bool,
    /// Ctrl-C presses so far.
    pub interrupts: u8,
    /// A short line for the key bar answering the last key ("select a drone first").
    pub hint: Option<String>,
}

/// What a key press resolved to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum KeyOutcome {
    /// Nothing to send (unknown key, or a UI-only key such as `?` or a selection).
    Nothing,
    /// Send this to the mission.
    Send(Action),
    /// Send this to the review driver.
    Review(ReviewAction),
    /// Leave the console now (second Ctrl-C).
    LeaveNow,
}

impl UiState {
    /// Resolve one key event. Key releases do nothing; repeats act like presses.
    pub fn handle_key(&mut self, event: &KeyEvent, snapshot: &Snapshot) -> KeyOutcome {
        if event.kind == KeyEventKind::Release {
            return KeyOutcome::Nothing;
        }
        let review = snapshot.review.is_some();
        let n = snapshot.drones.len();
        if self.pending_exclude && !review {
            self.pending_exclude = false;
            self.hint = None;
            if let Some(i) = keys::digit_index(event) {
                if i < n {
                    return KeyOutcome::Send(Action::ToggleExclude(i));
                }
                self.hint = Some(format!("no drone {}", i + 1));
                return KeyOutcome::Nothing;
            }
            // Any other key cancels the prefix and then acts as itself.
        }
        if self.help_open && matches!(event.code, KeyCode::Char('q') | KeyCode::Esc) {
            self.help_open = false;
            return KeyOutcome::Nothing;
        }
        let Some(binding) = keys::lookup(keys::table_for(review), event) else {
            return KeyOutcome::Nothing;
        };
        self.hint = None;
        match binding.command {
            KeyCommand::Send(action) => {
                if action == Action::Quit {
                    self.quitting = true;
                }
                KeyOutcome::Send(action)
            }
            KeyCommand::Review(action) => {
                if action == ReviewAction::Quit {
                    self.quitting = true;
                }
                KeyOutcome::Review(action)
            }
            KeyCommand::Nudge { dx_m, dy_m } => match self.selected {
                Some(drone) if drone < n => {
                    KeyOutcome::Send(Action::NudgeTarget { drone, dx_m, dy_m })
                }
                _ => {
                    self.hint = Some("select a drone first (1-9, Tab)".into());
                    KeyOutcome::Nothing
                }
            },
            KeyCommand::ExcludePrefix => {
                self.pending_exclude = true;
                self.hint = Some("exclude: press the drone's number".into());
                KeyOutcome::Nothing
            }
            KeyCommand::SelectDigit => {
                match keys::digit_index(event) {
                    Some(i) if i < n => self.selected = Some(i),
                    Some(i) => self.hint = Some(format!("no drone {}", i + 1)),
                    None => {}
                }
                KeyOutcome::Nothing
            }
            KeyCommand::SelectNext => {
                self.selected = cycle(self.selected, n, true);
                KeyOutcome::Nothing
            }
            KeyCommand::SelectPrev => {
                self.selected = cycle(self.selected, n, false);
                KeyOutcome::Nothing
            }
            KeyCommand::ToggleHelp => {
                self.help_open = !self.help_open;
                KeyOutcome::Nothing
            }
            KeyCommand::Cancel => {
                if self.help_open {
                    self.help_open = false;
                } else {
                    self.selected = None;
                }
                KeyOutcome::Nothing
            }
            KeyCommand::Interrupt => {
                self.interrupts = self.interrupts.saturating_add(1);
                if self.interrupts >= 2 {
                    return KeyOutcome::LeaveNow;
                }
                self.quitting = true;
                if review {
                    KeyOutcome::Review(ReviewAction::Quit)
                } else {
                    self.hint = Some("quitting: Ctrl-C again to leave at once".into());
                    KeyOutcome::Send(Action::Quit)
                }
            }
        }
    }

    /// True when the console should close: quit was asked for and nothing is in the air
    /// (landed, stopped, or never took off), or the review was left.
    pub fn should_exit(&self, snapshot: &Snapshot) -> bool {
        self.quitting
            && (snapshot.review.is_some()
                || matches!(
                    snapshot.phase,
                    Phase::Connecting | Phase::Ready | Phase::Landed | Phase::Stopped
                ))
    }
}

/// The next (or previous) selection among `n` drones, wrapping; none selected starts at the
/// first (or last).
fn cycle(selected: Option<usize>, n: usize, forward: bool) -> Option<usize> {
    if n == 0 {
        return None;
    }
    Some(match (selected, forward) {
        (None, true) => 0,
        (None, false) => n - 1,
        (Some(i), true) => (i + 1) % n,
        (Some(i), false) => (i + n - 1) % n.max(1),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selection_wraps_both_ways() {
        assert_eq!(cycle(None, 3, true), Some(0));
        assert_eq!(cycle(Some(2), 3, true), Some(0));
        assert_eq!(cycle(Some(0), 3, false), Some(2));
        assert_eq!(cycle(None, 3, false), Some(2));
        assert_eq!(cycle(Some(1), 0, true), None);
    }
}
