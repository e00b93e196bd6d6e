//! Key tables: which key asks for what, as data. The dispatcher ([`super::UiState`]), the key
//! bar and the `?` overlay all read the same tables, so what the screen says is what the keys
//! do. Live flight uses [`LIVE_KEYS`] (keys → [`Action`]); log review uses [`REVIEW_KEYS`]
//! (keys → [`ReviewAction`]).
//!
//! Nudges are world-frame metres; the map shows world x to the right and y up, so → is +x and
//! ↑ is +y. Lower-case `l` lands (as in other Crazyflie tools), so the vim-style nudge keys are
//! the shifted `H J K L`; a nudge acts only on a selected drone, fleet-wide commands are all
//! lower-case.

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

use crate::mission::snapshot::Action;

pub use super::key_tables::{LIVE_KEYS, REVIEW_KEYS};

/// How far one nudge moves the selected drone's target, m.
pub const NUDGE_STEP_M: f64 = 0.1;

/// What the operator asks of the review driver (which turns a log into snapshots).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ReviewAction {
    /// Play or pause playback.
    TogglePlay,
    /// Play faster (the driver picks the next step, e.g. ×2).
    Faster,
    /// Play slower.
    Slower,
    /// One step (one snapshot of the driver) forward, pausing playback.
    StepForward,
    /// One step back, pausing playback.
    StepBack,
    /// Jump by `delta_s` seconds (negative = back), clamped to the log.
    Seek { delta_s: f64 },
    /// Jump to the next event line.
    NextEvent,
    /// Jump to the previous event line.
    PrevEvent,
    /// Jump to the next separation warning or violation.
    NextAlarm,
    /// Leave the review.
    Quit,
}

/// What a key does before the UI state resolves it (selection, prefixes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum KeyCommand {
    /// Send this action as it is.
    Send(Action),
    /// Send this review action as it is.
    Review(ReviewAction),
    /// Move the selected drone's target by (dx, dy), m, world frame.
    Nudge { dx_m: f64, dy_m: f64 },
    /// The next digit key toggles that drone's exclusion.
    ExcludePrefix,
    /// Select the drone the digit names (`1` = the first drone).
    SelectDigit,
    /// Select the next drone (wraps).
    SelectNext,
    /// Select the previous drone (wraps).
    SelectPrev,
    /// Open or close the key overlay.
    ToggleHelp,
    /// Close the overlay, cancel a pending prefix, clear the selection.
    Cancel,
    /// Ctrl-C: quit (landing first); a second Ctrl-C leaves at once.
    Interrupt,
}

/// One key as matched: the code and the Ctrl/Alt modifiers (Shift is carried by the character
/// itself, so `N` and `+` match whatever the terminal reports for Shift).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct KeySpec {
    pub code: KeyCode,
    pub modifiers: KeyModifiers,
}

impl KeySpec {
    /// The spec a key event matches against.
    pub fn of(event: &KeyEvent) -> Self {
        let modifiers = event.modifiers & (KeyModifiers::CONTROL | KeyModifiers::ALT);
        Self {
            code: event.code,
            modifiers,
        }
    }
}

/// One row of a key table.
#[derive(Clone, Copy, Debug)]
pub struct KeyBinding {
    /// The command's name in the operator's `keys.toml` ([`super::keymap`]).
    pub id: &'static str,
    /// Every key that triggers this binding.
    pub keys: &'static [KeySpec],
    /// How the key is written on screen (`space`, `x 1-9`).
    pub label: &'static str,
    pub command: KeyCommand,
    /// What it does, for the `?` overlay.
    pub help: &'static str,
    /// The key bar entry, (key as shown, short text), in table order; `None` = overlay only.
    pub bar: Option<(&'static str, &'static str)>,
    /// Whether the `?` overlay gives this binding its own row; `false` when the row above
    /// already names its keys and says what they do (the four nudge directions share a row).
    pub in_overlay: bool,
}

/// The table as plain text, one `key  what it does` line per binding (for `--help`).
pub fn help_text(table: &'static [KeyBinding]) -> String {
    let width = table
        .iter()
        .map(|b| b.label.chars().count())
        .max()
        .unwrap_or(0);
    table
        .iter()
        .filter(|b| b.in_overlay)
        .map(|b| format!("  {:<width$}  {}", b.label, b.help))
        .collect::<Vec<_>>()
        .join("\n")
}

/// The binding `event` triggers in `table`, if any.
pub fn lookup(table: &'static [KeyBinding], event: &KeyEvent) -> Option<&'static KeyBinding> {
    let spec = KeySpec::of(event);
    table.iter().find(|b| b.keys.contains(&spec))
}

/// The drone index a digit key names (`1` → 0 … `9` → 8).
pub fn digit_index(event: &KeyEvent) -> Option<usize> {
    match KeySpec::of(event) {
        KeySpec {
            code: KeyCode::Char(c @ '1'..='9'),
            modifiers: KeyModifiers::NONE,
        } => Some(c as usize - '1' as usize),
        _ => None,
    }
}

/// The key table for a live or a review screen.
/// The key table for a live or a review screen: the operator's key map if one is in force
/// ([`super::keymap::install`]), else the built-in table.
pub fn table_for(review: bool) -> &'static [KeyBinding] {
    let t = super::keymap::active();
    if review { t.review } else { t.live }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_key_is_bound_twice_in_a_table() {
        for table in [LIVE_KEYS, REVIEW_KEYS] {
            let all: Vec<KeySpec> = table.iter().flat_map(|b| b.keys.iter().copied()).collect();
            for (i, a) in all.iter().enumerate() {
                assert!(!all[i + 1..].contains(a), "{a:?} is bound more than once");
            }
        }
    }

    #[test]
    fn shift_is_ignored_but_ctrl_is_not() {
        let shifted = KeyEvent::new(KeyCode::Char('N'), KeyModifiers::SHIFT);
        let b = lookup(REVIEW_KEYS, &shifted).map(|b| b.command);
        assert_eq!(b, Some(KeyCommand::Review(ReviewAction::PrevEvent)));
        let ctrl_l = KeyEvent::new(KeyCode::Char('l'), KeyModifiers::CONTROL);
        assert!(lookup(LIVE_KEYS, &ctrl_l).is_none());
    }

    #[test]
    fn digits_name_drones_from_one() {
        let k = |c| KeyEvent::new(KeyCode::Char(c), KeyModifiers::NONE);
        assert_eq!(digit_index(&k('1')), Some(0));
        assert_eq!(digit_index(&k('9')), Some(8));
        assert_eq!(digit_index(&k('0')), None);
        assert_eq!(digit_index(&k('a')), None);
    }
}
