//! Key tables: which key asks for what, as data. The dispatcher ([`super::UiState`]), the key
//! bar and the `?` overlay all read the same tables, so what the screen says is what the keys
//! do. Live flight uses [`LIVE_KEYS`] (keys → [`Action`]); log review uses [`REVIEW_KEYS`]
//! (keys → [`ReviewAction`]).
//!
//! Nudges are world-frame metres; the map shows world x to the right and y up, so → is +x and
//! ↑ is +y. Lower-case `l` lands (as in other Crazyflie tools), so the vim-style nudge keys are
//! the shifted `H J K L`: a slipped Shift turns a nudge into a landing, never the reverse.

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

use crate::mission::snapshot::Action;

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

const fn key(c: char) -> KeySpec {
    KeySpec {
        code: KeyCode::Char(c),
        modifiers: KeyModifiers::NONE,
    }
}

const fn ctrl(c: char) -> KeySpec {
    KeySpec {
        code: KeyCode::Char(c),
        modifiers: KeyModifiers::CONTROL,
    }
}

const fn code(code: KeyCode) -> KeySpec {
    KeySpec {
        code,
        modifiers: KeyModifiers::NONE,
    }
}

/// One row of a key table.
#[derive(Clone, Copy, Debug)]
pub struct KeyBinding {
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

const DIGITS: &[KeySpec] = &[
    key('1'),
    key('2'),
    key('3'),
    key('4'),
    key('5'),
    key('6'),
    key('7'),
    key('8'),
    key('9'),
];

const fn bind(
    keys: &'static [KeySpec],
    label: &'static str,
    command: KeyCommand,
    help: &'static str,
    bar: Option<(&'static str, &'static str)>,
) -> KeyBinding {
    KeyBinding {
        keys,
        label,
        command,
        help,
        bar,
        in_overlay: true,
    }
}

/// A binding the row above describes in the overlay.
const fn covered(b: KeyBinding) -> KeyBinding {
    KeyBinding {
        in_overlay: false,
        ..b
    }
}

/// Keys while flying (or getting ready to).
pub static LIVE_KEYS: &[KeyBinding] = &[
    bind(
        &[key(' ')],
        "space",
        KeyCommand::Send(Action::StopAll),
        "STOP ALL: cut every drone's motors now (emergency)",
        Some(("space", "STOP ALL")),
    ),
    bind(
        &[key('t')],
        "t",
        KeyCommand::Send(Action::TakeOff),
        "take off to the flight height",
        Some(("t", "take off")),
    ),
    bind(
        &[key('l')],
        "l",
        KeyCommand::Send(Action::Land),
        "land every drone",
        Some(("l", "land")),
    ),
    bind(
        &[key('p')],
        "p",
        KeyCommand::Send(Action::TogglePlanner),
        "start / stop the MPC planner",
        Some(("p", "planner")),
    ),
    bind(
        &[key('n')],
        "n",
        KeyCommand::Send(Action::NextFormation),
        "fly the next formation",
        Some(("n", "next")),
    ),
    bind(
        &[key('m')],
        "m",
        KeyCommand::Send(Action::ToggleMode),
        "switch on-board / off-board (on the floor only)",
        Some(("m", "mode")),
    ),
    bind(
        &[key('s')],
        "s",
        KeyCommand::Send(Action::ToggleSolver),
        "switch centralised / distributed solver",
        Some(("s", "solver")),
    ),
    bind(
        &[key('c')],
        "c",
        KeyCommand::Send(Action::RetryFailed),
        "retry connecting failed or lost drones",
        Some(("c", "retry")),
    ),
    bind(
        &[key('x')],
        "x 1-9",
        KeyCommand::ExcludePrefix,
        "leave drone N out of the flight (or take it back)",
        Some(("x N", "exclude")),
    ),
    bind(
        DIGITS,
        "1-9",
        KeyCommand::SelectDigit,
        "select drone N (for nudges)",
        Some(("1-9 Tab", "select")),
    ),
    bind(
        &[code(KeyCode::Tab)],
        "Tab S-Tab",
        KeyCommand::SelectNext,
        "select the next / previous drone",
        None,
    ),
    covered(bind(
        &[code(KeyCode::BackTab)],
        "S-Tab",
        KeyCommand::SelectPrev,
        "select the previous drone",
        None,
    )),
    bind(
        &[code(KeyCode::Up), key('K')],
        "←↑↓→ HJKL",
        KeyCommand::Nudge {
            dx_m: 0.0,
            dy_m: NUDGE_STEP_M,
        },
        "nudge the selected drone's target 0.1 m (→ +x, ↑ +y)",
        Some(("←↑↓→", "nudge")),
    ),
    covered(bind(
        &[code(KeyCode::Down), key('J')],
        "↓ J",
        KeyCommand::Nudge {
            dx_m: 0.0,
            dy_m: -NUDGE_STEP_M,
        },
        "nudge the selected drone's target -0.1 m in y",
        None,
    )),
    covered(bind(
        &[code(KeyCode::Left), key('H')],
        "← H",
        KeyCommand::Nudge {
            dx_m: -NUDGE_STEP_M,
            dy_m: 0.0,
        },
        "nudge the selected drone's target -0.1 m in x",
        None,
    )),
    covered(bind(
        &[code(KeyCode::Right), key('L')],
        "→ L",
        KeyCommand::Nudge {
            dx_m: NUDGE_STEP_M,
            dy_m: 0.0,
        },
        "nudge the selected drone's target +0.1 m in x",
        None,
    )),
    bind(
        &[key('?')],
        "?",
        KeyCommand::ToggleHelp,
        "show / hide this list",
        Some(("?", "help")),
    ),
    bind(
        &[code(KeyCode::Esc)],
        "Esc",
        KeyCommand::Cancel,
        "close this list, cancel x, clear the selection",
        None,
    ),
    bind(
        &[key('q')],
        "q",
        KeyCommand::Send(Action::Quit),
        "quit (lands first if flying)",
        Some(("q", "quit")),
    ),
    bind(
        &[ctrl('c'), ctrl('C')],
        "Ctrl-C",
        KeyCommand::Interrupt,
        "quit (lands first); press twice to leave at once",
        None,
    ),
];

/// Keys while reviewing a log.
pub static REVIEW_KEYS: &[KeyBinding] = &[
    bind(
        &[key(' ')],
        "space",
        KeyCommand::Review(ReviewAction::TogglePlay),
        "play / pause",
        Some(("space", "play/pause")),
    ),
    bind(
        &[key('+'), key('=')],
        "+",
        KeyCommand::Review(ReviewAction::Faster),
        "play faster",
        Some(("+", "faster")),
    ),
    bind(
        &[key('-'), key('_')],
        "-",
        KeyCommand::Review(ReviewAction::Slower),
        "play slower",
        Some(("-", "slower")),
    ),
    bind(
        &[code(KeyCode::Right)],
        "→",
        KeyCommand::Review(ReviewAction::StepForward),
        "step forward (pauses)",
        Some(("←→", "step")),
    ),
    bind(
        &[code(KeyCode::Left)],
        "←",
        KeyCommand::Review(ReviewAction::StepBack),
        "step back (pauses)",
        None,
    ),
    bind(
        &[key(']')],
        "]",
        KeyCommand::Review(ReviewAction::Seek { delta_s: 10.0 }),
        "seek forward 10 s",
        Some(("]", "+10 s")),
    ),
    bind(
        &[key('[')],
        "[",
        KeyCommand::Review(ReviewAction::Seek { delta_s: -10.0 }),
        "seek back 10 s",
        Some(("[", "-10 s")),
    ),
    bind(
        &[key('n')],
        "n",
        KeyCommand::Review(ReviewAction::NextEvent),
        "next event",
        Some(("n", "next event")),
    ),
    bind(
        &[key('N')],
        "N",
        KeyCommand::Review(ReviewAction::PrevEvent),
        "previous event",
        None,
    ),
    bind(
        &[key('a')],
        "a",
        KeyCommand::Review(ReviewAction::NextAlarm),
        "next separation alarm",
        Some(("a", "next alarm")),
    ),
    bind(
        &[key('?')],
        "?",
        KeyCommand::ToggleHelp,
        "show / hide this list",
        Some(("?", "help")),
    ),
    bind(
        &[code(KeyCode::Esc)],
        "Esc",
        KeyCommand::Cancel,
        "close this list",
        None,
    ),
    bind(
        &[key('q')],
        "q",
        KeyCommand::Review(ReviewAction::Quit),
        "leave the review",
        Some(("q", "quit")),
    ),
    bind(
        &[ctrl('c'), ctrl('C')],
        "Ctrl-C",
        KeyCommand::Interrupt,
        "leave the review",
        None,
    ),
];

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
pub fn table_for(review: bool) -> &'static [KeyBinding] {
    if review { REVIEW_KEYS } else { LIVE_KEYS }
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
