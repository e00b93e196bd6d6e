//! The key tables themselves (data only): [`LIVE_KEYS`] for flying, [`REVIEW_KEYS`] for log
//! review. Order matters: it is the order of the key bar and the `?` overlay. Types and the
//! matching rules are in [`super::keys`].

use crossterm::event::{KeyCode, KeyModifiers};

use super::keys::{KeyBinding, KeyCommand, KeySpec, NUDGE_STEP_M, ReviewAction};
use crate::mission::snapshot::Action;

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
    id: &'static str,
    keys: &'static [KeySpec],
    label: &'static str,
    command: KeyCommand,
    help: &'static str,
    bar: Option<(&'static str, &'static str)>,
) -> KeyBinding {
    KeyBinding {
        id,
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
        "stop_all",
        &[key(' ')],
        "space",
        KeyCommand::Send(Action::StopAll),
        "STOP ALL: cut every drone's motors now (emergency)",
        Some(("space", "STOP ALL")),
    ),
    bind(
        "take_off",
        &[key('t')],
        "t",
        KeyCommand::Send(Action::TakeOff),
        "take off to the flight height",
        Some(("t", "take off")),
    ),
    bind(
        "land",
        &[key('l')],
        "l",
        KeyCommand::Send(Action::Land),
        "land every drone",
        Some(("l", "land")),
    ),
    bind(
        "planner",
        &[key('p')],
        "p",
        KeyCommand::Send(Action::TogglePlanner),
        "start / stop the MPC planner",
        Some(("p", "planner")),
    ),
    bind(
        "next_formation",
        &[key('n')],
        "n",
        KeyCommand::Send(Action::NextFormation),
        "fly the next formation",
        Some(("n", "next")),
    ),
    bind(
        "mode",
        &[key('m')],
        "m",
        KeyCommand::Send(Action::ToggleMode),
        "switch on-board / off-board (on the floor only)",
        Some(("m", "mode")),
    ),
    bind(
        "solver",
        &[key('s')],
        "s",
        KeyCommand::Send(Action::ToggleSolver),
        "next solver: centralised → distributed → corridors",
        Some(("s", "solver")),
    ),
    bind(
        "retry",
        &[key('c')],
        "c",
        KeyCommand::Send(Action::RetryFailed),
        "retry connecting failed or lost drones",
        Some(("c", "retry")),
    ),
    bind(
        "recover",
        &[key('r')],
        "r",
        KeyCommand::Send(Action::RecoverCrashed),
        "crash recovery of every crashed drone set back upright",
        None,
    ),
    bind(
        "exclude",
        &[key('x')],
        "x 1-9",
        KeyCommand::ExcludePrefix,
        "leave drone N out of the flight (or take it back)",
        Some(("x N", "exclude")),
    ),
    bind(
        "select",
        DIGITS,
        "1-9",
        KeyCommand::SelectDigit,
        "select drone N (for nudges)",
        Some(("1-9 Tab", "select")),
    ),
    bind(
        "select_next",
        &[code(KeyCode::Tab)],
        "Tab S-Tab",
        KeyCommand::SelectNext,
        "select the next / previous drone",
        None,
    ),
    covered(bind(
        "select_prev",
        &[code(KeyCode::BackTab)],
        "S-Tab",
        KeyCommand::SelectPrev,
        "select the previous drone",
        None,
    )),
    bind(
        "nudge_up",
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
        "nudge_down",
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
        "nudge_left",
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
        "nudge_right",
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
        "help",
        &[key('?')],
        "?",
        KeyCommand::ToggleHelp,
        "show / hide this list",
        Some(("?", "help")),
    ),
    bind(
        "cancel",
        &[code(KeyCode::Esc)],
        "Esc",
        KeyCommand::Cancel,
        "close this list, cancel x, clear the selection",
        None,
    ),
    bind(
        "quit",
        &[key('q')],
        "q",
        KeyCommand::Send(Action::Quit),
        "quit (lands first if flying)",
        Some(("q", "quit")),
    ),
    bind(
        "interrupt",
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
        "play",
        &[key(' ')],
        "space",
        KeyCommand::Review(ReviewAction::TogglePlay),
        "play / pause",
        Some(("space", "play/pause")),
    ),
    bind(
        "faster",
        &[key('+'), key('=')],
        "+",
        KeyCommand::Review(ReviewAction::Faster),
        "play faster",
        Some(("+", "faster")),
    ),
    bind(
        "slower",
        &[key('-'), key('_')],
        "-",
        KeyCommand::Review(ReviewAction::Slower),
        "play slower",
        Some(("-", "slower")),
    ),
    bind(
        "step_forward",
        &[code(KeyCode::Right)],
        "→",
        KeyCommand::Review(ReviewAction::StepForward),
        "step forward (pauses)",
        Some(("←→", "step")),
    ),
    bind(
        "step_back",
        &[code(KeyCode::Left)],
        "←",
        KeyCommand::Review(ReviewAction::StepBack),
        "step back (pauses)",
        None,
    ),
    bind(
        "seek_forward",
        &[key(']')],
        "]",
        KeyCommand::Review(ReviewAction::Seek { delta_s: 10.0 }),
        "seek forward 10 s",
        Some(("]", "+10 s")),
    ),
    bind(
        "seek_back",
        &[key('[')],
        "[",
        KeyCommand::Review(ReviewAction::Seek { delta_s: -10.0 }),
        "seek back 10 s",
        Some(("[", "-10 s")),
    ),
    bind(
        "next_event",
        &[key('n')],
        "n",
        KeyCommand::Review(ReviewAction::NextEvent),
        "next event",
        Some(("n", "next event")),
    ),
    bind(
        "prev_event",
        &[key('N')],
        "N",
        KeyCommand::Review(ReviewAction::PrevEvent),
        "previous event",
        None,
    ),
    bind(
        "next_alarm",
        &[key('a')],
        "a",
        KeyCommand::Review(ReviewAction::NextAlarm),
        "next separation alarm",
        Some(("a", "next alarm")),
    ),
    bind(
        "help",
        &[key('?')],
        "?",
        KeyCommand::ToggleHelp,
        "show / hide this list",
        Some(("?", "help")),
    ),
    bind(
        "cancel",
        &[code(KeyCode::Esc)],
        "Esc",
        KeyCommand::Cancel,
        "close this list",
        None,
    ),
    bind(
        "quit",
        &[key('q')],
        "q",
        KeyCommand::Review(ReviewAction::Quit),
        "leave the review",
        Some(("q", "quit")),
    ),
    bind(
        "interrupt",
        &[ctrl('c'), ctrl('C')],
        "Ctrl-C",
        KeyCommand::Interrupt,
        "leave the review",
        None,
    ),
];
