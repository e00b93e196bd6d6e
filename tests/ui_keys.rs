//! Keys: every documented key asks for its action, unknown keys do nothing, and the frame loop
//! (on a `TestBackend` with scripted keys) sends actions and leaves only when the flight is over.

mod ui_support;

use std::collections::VecDeque;
use std::io;
use std::time::Duration;

use cfswarm::mission::snapshot::{Action, Phase, ReviewView, Snapshot};
use cfswarm::ui::{
    EventSource, KeyOutcome, KeySpec, LIVE_KEYS, NUDGE_STEP_M, Output, REVIEW_KEYS, ReviewAction,
    UiState, run_loop,
};
use crossterm::event::{Event, KeyCode, KeyEvent, KeyEventKind, KeyModifiers};
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use tokio::sync::watch;
use ui_support::*;

fn ch(c: char) -> KeyEvent {
    let mods = if c.is_ascii_uppercase() {
        KeyModifiers::SHIFT
    } else {
        KeyModifiers::NONE
    };
    KeyEvent::new(KeyCode::Char(c), mods)
}

fn code(c: KeyCode) -> KeyEvent {
    KeyEvent::new(c, KeyModifiers::NONE)
}

fn ctrl(c: char) -> KeyEvent {
    KeyEvent::new(KeyCode::Char(c), KeyModifiers::CONTROL)
}

fn review_sample() -> Snapshot {
    let mut s = sample();
    s.review = Some(ReviewView {
        file: "flight.mcap".into(),
        duration_s: 60.0,
        playing: true,
        speed: 1.0,
    });
    s
}

fn nudge(drone: usize, dx_m: f64, dy_m: f64) -> KeyOutcome {
    KeyOutcome::Send(Action::NudgeTarget { drone, dx_m, dy_m })
}

/// (keys pressed in order on a fresh state with drone 2 selected, outcome of the last key).
fn live_expectations() -> Vec<(Vec<KeyEvent>, KeyOutcome)> {
    let d = NUDGE_STEP_M;
    vec![
        (vec![ch(' ')], KeyOutcome::Send(Action::StopAll)),
        (vec![ch('c')], KeyOutcome::Send(Action::RetryFailed)),
        (vec![ch('r')], KeyOutcome::Send(Action::RecoverCrashed)),
        (vec![ch('t')], KeyOutcome::Send(Action::TakeOff)),
        (vec![ch('p')], KeyOutcome::Send(Action::TogglePlanner)),
        (vec![ch('n')], KeyOutcome::Send(Action::NextFormation)),
        (vec![ch('m')], KeyOutcome::Send(Action::ToggleMode)),
        (vec![ch('s')], KeyOutcome::Send(Action::ToggleSolver)),
        (vec![ch('l')], KeyOutcome::Send(Action::Land)),
        (vec![ch('q')], KeyOutcome::Send(Action::Quit)),
        (vec![ctrl('c')], KeyOutcome::Send(Action::Quit)),
        (
            vec![ch('x'), ch('3')],
            KeyOutcome::Send(Action::ToggleExclude(2)),
        ),
        (vec![code(KeyCode::Up)], nudge(1, 0.0, d)),
        (vec![code(KeyCode::Down)], nudge(1, 0.0, -d)),
        (vec![code(KeyCode::Left)], nudge(1, -d, 0.0)),
        (vec![code(KeyCode::Right)], nudge(1, d, 0.0)),
        (vec![ch('K')], nudge(1, 0.0, d)),
        (vec![ch('J')], nudge(1, 0.0, -d)),
        (vec![ch('H')], nudge(1, -d, 0.0)),
        (vec![ch('L')], nudge(1, d, 0.0)),
        (vec![ch('1'), code(KeyCode::Up)], nudge(0, 0.0, d)),
        (vec![ch('3'), code(KeyCode::Right)], nudge(2, d, 0.0)),
        (
            vec![code(KeyCode::Tab), code(KeyCode::Up)],
            nudge(2, 0.0, d),
        ),
        (
            vec![code(KeyCode::BackTab), code(KeyCode::Up)],
            nudge(0, 0.0, d),
        ),
        (vec![ch('?')], KeyOutcome::Nothing),
        (vec![code(KeyCode::Esc)], KeyOutcome::Nothing),
    ]
}

fn press(keys: &[KeyEvent], s: &Snapshot, ui: &mut UiState) -> KeyOutcome {
    let mut last = KeyOutcome::Nothing;
    for k in keys {
        last = ui.handle_key(k, s);
    }
    last
}

fn selected(i: usize) -> UiState {
    UiState {
        selected: Some(i),
        ..UiState::default()
    }
}

#[test]
fn every_live_key_maps_to_its_action() {
    let s = sample();
    let mut exercised: Vec<KeySpec> = Vec::new();
    for (keys, want) in live_expectations() {
        let mut ui = selected(1);
        assert_eq!(press(&keys, &s, &mut ui), want, "keys {keys:?}");
        exercised.extend(keys.iter().map(KeySpec::of));
    }
    exercised.extend("12456789".chars().map(|c| KeySpec::of(&ch(c))));
    for b in LIVE_KEYS {
        for k in b.keys {
            let tried = exercised.contains(k)
                || matches!(k.code, KeyCode::Char('C')) && k.modifiers == KeyModifiers::CONTROL;
            assert!(
                tried,
                "binding {:?} ({}) has no expectation here",
                k, b.label
            );
        }
    }
}

#[test]
fn every_review_key_maps_to_its_action() {
    let s = review_sample();
    let want = [
        (ch(' '), ReviewAction::TogglePlay),
        (ch('+'), ReviewAction::Faster),
        (ch('='), ReviewAction::Faster),
        (ch('-'), ReviewAction::Slower),
        (ch('_'), ReviewAction::Slower),
        (code(KeyCode::Right), ReviewAction::StepForward),
        (code(KeyCode::Left), ReviewAction::StepBack),
        (ch(']'), ReviewAction::Seek { delta_s: 10.0 }),
        (ch('['), ReviewAction::Seek { delta_s: -10.0 }),
        (ch('n'), ReviewAction::NextEvent),
        (ch('N'), ReviewAction::PrevEvent),
        (ch('a'), ReviewAction::NextAlarm),
        (ch('q'), ReviewAction::Quit),
        (ctrl('c'), ReviewAction::Quit),
    ];
    for (key, action) in want {
        let mut ui = UiState::default();
        assert_eq!(
            ui.handle_key(&key, &s),
            KeyOutcome::Review(action),
            "{key:?}"
        );
    }
    let tried: Vec<KeySpec> = want.iter().map(|(k, _)| KeySpec::of(k)).collect();
    for b in REVIEW_KEYS {
        for k in b.keys {
            let ok = tried.contains(k) || matches!(k.code, KeyCode::Esc | KeyCode::Char('?' | 'C'));
            assert!(ok, "review binding {k:?} untested");
        }
    }
    // Live keys do nothing in review: t does not take off.
    let mut ui = UiState::default();
    assert_eq!(ui.handle_key(&ch('t'), &s), KeyOutcome::Nothing);
}

#[test]
fn unknown_keys_do_nothing() {
    let s = sample();
    let unknown = [
        ch('z'),
        ch('Z'),
        ch('0'),
        ch('T'),
        code(KeyCode::F(5)),
        code(KeyCode::Home),
        ctrl('t'),
        KeyEvent::new(KeyCode::Char('t'), KeyModifiers::ALT),
    ];
    for key in unknown {
        let mut ui = selected(0);
        let before = ui.clone();
        assert_eq!(ui.handle_key(&key, &s), KeyOutcome::Nothing, "{key:?}");
        assert_eq!(ui, before, "{key:?} changed the UI state");
    }
}

#[test]
fn releases_are_ignored_and_repeats_act() {
    let s = sample();
    let mut ui = UiState::default();
    let mut release = ch(' ');
    release.kind = KeyEventKind::Release;
    assert_eq!(ui.handle_key(&release, &s), KeyOutcome::Nothing);
    let mut repeat = code(KeyCode::Up);
    repeat.kind = KeyEventKind::Repeat;
    let mut ui = selected(0);
    assert_eq!(ui.handle_key(&repeat, &s), nudge(0, 0.0, NUDGE_STEP_M));
}

#[test]
fn nudges_need_a_selected_drone() {
    let s = sample();
    let mut ui = UiState::default();
    assert_eq!(ui.handle_key(&code(KeyCode::Up), &s), KeyOutcome::Nothing);
    assert!(
        ui.hint
            .as_deref()
            .is_some_and(|h| h.contains("select a drone"))
    );
    // Digits past the fleet do not select.
    assert_eq!(ui.handle_key(&ch('7'), &s), KeyOutcome::Nothing);
    assert_eq!(ui.selected, None);
    assert_eq!(ui.handle_key(&ch('2'), &s), KeyOutcome::Nothing);
    assert_eq!(ui.selected, Some(1));
    assert_eq!(ui.handle_key(&code(KeyCode::Esc), &s), KeyOutcome::Nothing);
    assert_eq!(ui.selected, None, "Esc clears the selection");
}

#[test]
fn the_exclude_prefix_takes_one_digit_and_any_other_key_cancels_it() {
    let s = sample();
    let mut ui = UiState::default();
    assert_eq!(ui.handle_key(&ch('x'), &s), KeyOutcome::Nothing);
    assert!(ui.pending_exclude);
    let buf = render(&s, &ui, 80, 24);
    assert!(lines(&buf)[23].contains("x: press the drone's number"));
    // A key that is not a digit cancels the prefix and still does its own job.
    assert_eq!(
        ui.handle_key(&ch(' '), &s),
        KeyOutcome::Send(Action::StopAll)
    );
    assert!(!ui.pending_exclude);
    // x then a digit past the fleet: nothing, and the prefix is gone.
    ui.handle_key(&ch('x'), &s);
    assert_eq!(ui.handle_key(&ch('9'), &s), KeyOutcome::Nothing);
    assert!(!ui.pending_exclude);
    assert_eq!(
        ui.handle_key(&ch('1'), &s),
        KeyOutcome::Nothing,
        "plain digit selects"
    );
    assert_eq!(ui.selected, Some(0));
}

#[test]
fn the_overlay_closes_on_q_without_quitting_and_stop_still_works() {
    let s = sample();
    let mut ui = UiState::default();
    ui.handle_key(&ch('?'), &s);
    assert!(ui.help_open);
    assert_eq!(
        ui.handle_key(&ch(' '), &s),
        KeyOutcome::Send(Action::StopAll)
    );
    assert!(ui.help_open);
    assert_eq!(ui.handle_key(&ch('q'), &s), KeyOutcome::Nothing);
    assert!(!ui.help_open && !ui.quitting);
    assert_eq!(ui.handle_key(&ch('q'), &s), KeyOutcome::Send(Action::Quit));
    assert!(ui.quitting);
}

#[test]
fn quitting_waits_for_the_flight_to_end_and_ctrl_c_twice_leaves() {
    let mut s = sample();
    let mut ui = UiState::default();
    assert_eq!(
        ui.handle_key(&ctrl('c'), &s),
        KeyOutcome::Send(Action::Quit)
    );
    for phase in [Phase::Flying, Phase::TakingOff, Phase::Landing] {
        s.phase = phase;
        assert!(!ui.should_exit(&s), "{phase:?}");
    }
    for phase in [
        Phase::Landed,
        Phase::Stopped,
        Phase::Ready,
        Phase::Connecting,
    ] {
        s.phase = phase;
        assert!(ui.should_exit(&s), "{phase:?}");
    }
    s.phase = Phase::Flying;
    let buf = render(&s, &ui, 80, 24);
    assert!(
        lines(&buf)[23].contains("quitting (flying)"),
        "{}",
        lines(&buf)[23]
    );
    assert_eq!(ui.handle_key(&ctrl('c'), &s), KeyOutcome::LeaveNow);
    assert!(!UiState::default().should_exit(&s), "no quit asked");
}

/// Scripted terminal events: keys, snapshot changes, or closing the snapshot channel.
enum Step {
    Key(KeyEvent),
    Resize,
    Set(Box<dyn FnOnce(&mut Snapshot)>),
    Close,
    HangUp,
}

struct Script {
    steps: VecDeque<Step>,
    tx: Option<watch::Sender<Snapshot>>,
    idle_polls: usize,
}

impl Script {
    fn new(tx: watch::Sender<Snapshot>, steps: Vec<Step>) -> Self {
        Self {
            steps: steps.into(),
            tx: Some(tx),
            idle_polls: 0,
        }
    }
}

impl EventSource for Script {
    fn next_event(&mut self, timeout: Duration) -> io::Result<Option<Event>> {
        match self.steps.pop_front() {
            Some(Step::Key(k)) => Ok(Some(Event::Key(k))),
            Some(Step::Resize) => Ok(Some(Event::Resize(100, 30))),
            Some(Step::Set(f)) => {
                if let Some(tx) = &self.tx {
                    tx.send_modify(f);
                }
                Ok(None)
            }
            Some(Step::Close) => {
                self.tx = None;
                Ok(None)
            }
            Some(Step::HangUp) => Err(cfswarm::ui::TerminalLost::io("a hang-up on its input")),
            None => {
                self.idle_polls += 1;
                if self.idle_polls > 200 {
                    return Err(io::Error::other("script ran out: the loop did not end"));
                }
                std::thread::sleep(timeout.min(Duration::from_millis(1)));
                Ok(None)
            }
        }
    }
}

fn run_script(start: Snapshot, steps: Vec<Step>) -> (anyhow::Result<()>, Vec<Output>, String) {
    let (tx, mut rx) = watch::channel(start);
    let mut script = Script::new(tx, steps);
    let mut terminal = Terminal::new(TestBackend::new(80, 24)).expect("test backend");
    let mut sent = Vec::new();
    let result = run_loop(
        &mut terminal,
        &mut script,
        &mut rx,
        Duration::from_millis(1),
        |out| {
            sent.push(out);
            true
        },
    );
    let text = terminal.backend().to_string();
    (result, sent, text)
}

#[test]
fn loop_sends_actions_and_leaves_after_landing() {
    let (result, sent, text) = run_script(
        sample(),
        vec![
            Step::Key(ch('2')),
            Step::Key(code(KeyCode::Right)),
            Step::Resize,
            Step::Key(ch('q')),
            Step::Set(Box::new(|s| s.phase = Phase::Landing)),
            Step::Set(Box::new(|s| s.phase = Phase::Landed)),
        ],
    );
    assert!(result.is_ok(), "{result:?}");
    assert_eq!(
        sent,
        vec![
            Output::Live(Action::NudgeTarget {
                drone: 1,
                dx_m: NUDGE_STEP_M,
                dy_m: 0.0
            }),
            Output::Live(Action::Quit),
        ]
    );
    assert!(
        text.contains("quitting (landing)"),
        "last frame drawn while landing:\n{text}"
    );
}

#[test]
fn loop_leaves_on_a_second_ctrl_c_while_flying() {
    let (result, sent, _) = run_script(sample(), vec![Step::Key(ctrl('c')), Step::Key(ctrl('c'))]);
    assert!(result.is_ok(), "{result:?}");
    assert_eq!(sent, vec![Output::Live(Action::Quit)]);
}

#[test]
fn loop_leaves_when_the_mission_closes_the_snapshots() {
    let (result, sent, _) = run_script(sample(), vec![Step::Key(ch('t')), Step::Close]);
    assert!(result.is_ok(), "{result:?}");
    assert_eq!(sent, vec![Output::Live(Action::TakeOff)]);
}

/// A hung-up terminal ends the loop with [`cfswarm::ui::TerminalLost`] (the console lands for it as
/// for SIGHUP), not with an unnamed error, and nothing more is read or sent.
#[test]
fn loop_ends_with_terminal_lost_on_a_hang_up() {
    let (result, sent, _) = run_script(
        sample(),
        vec![Step::Key(ch('t')), Step::HangUp, Step::Key(ch('l'))],
    );
    let err = result.expect_err("the loop ends on the hang-up");
    assert!(
        err.downcast_ref::<cfswarm::ui::TerminalLost>().is_some(),
        "a TerminalLost: {err:#}"
    );
    assert_eq!(sent, vec![Output::Live(Action::TakeOff)]);
}

#[test]
fn loop_leaves_a_review_on_q() {
    let (result, sent, _) = run_script(
        review_sample(),
        vec![Step::Key(ch(' ')), Step::Key(ch(']')), Step::Key(ch('q'))],
    );
    assert!(result.is_ok(), "{result:?}");
    assert_eq!(
        sent,
        vec![
            Output::Review(ReviewAction::TogglePlay),
            Output::Review(ReviewAction::Seek { delta_s: 10.0 }),
            Output::Review(ReviewAction::Quit),
        ]
    );
}

#[test]
fn loop_leaves_when_nobody_takes_the_actions() {
    let (tx, mut rx) = watch::channel(sample());
    let mut script = Script::new(tx, vec![Step::Key(ch('t')), Step::Key(ch('l'))]);
    let mut terminal = Terminal::new(TestBackend::new(80, 24)).expect("test backend");
    let mut calls = 0;
    let result = run_loop(
        &mut terminal,
        &mut script,
        &mut rx,
        Duration::from_millis(1),
        |_| {
            calls += 1;
            false
        },
    );
    assert!(result.is_ok());
    assert_eq!(calls, 1, "stops at the first undeliverable action");
}
