//! The console on a real (pseudo) terminal: this test binary runs itself as a child inside a
//! pty and reads the child's screen through a vt100 parser.
//!
//! - `live`: the child runs `ui::run` against a tiny stand-in mission that lands on Quit; the
//!   parent waits for the screen, presses `t` then `q`, and checks that the console drew,
//!   delivered both actions, left the alternate screen, showed the cursor and left raw mode.
//! - `panic`: the child takes the terminal and panics; the panic message must land on the
//!   normal screen, readable, with the terminal restored.
//!
//! No harness (`harness = false` in Cargo.toml): `main` is both parent and child.

mod ui_support;

use std::io::{Read, Write};
use std::process::ExitCode;
use std::sync::mpsc as std_mpsc;
use std::time::{Duration, Instant};

use cfswarm::mission::snapshot::{Action, Phase};
use cfswarm::ui;
use portable_pty::{CommandBuilder, PtySize, native_pty_system};
use tokio::sync::{mpsc, watch};

const CHILD_ENV: &str = "CFSWARM_UI_PTY_CHILD";
const ROWS: u16 = 30;
const COLS: u16 = 100;

fn main() -> ExitCode {
    match std::env::var(CHILD_ENV).as_deref() {
        Ok("live") => child_live(),
        Ok("panic") => child_panic(),
        _ => parent(),
    }
}

// ---------------------------------------------------------------- child side

fn child_live() -> ExitCode {
    let Ok(rt) = tokio::runtime::Runtime::new() else {
        return ExitCode::from(3);
    };
    let outcome = rt.block_on(async {
        let (snap_tx, snap_rx) = watch::channel(ui_support::sample());
        let (act_tx, mut act_rx) = mpsc::channel::<Action>(16);
        // A stand-in mission: records actions, lands at once on Quit.
        let mission = tokio::spawn(async move {
            let mut seen = Vec::new();
            while let Some(a) = act_rx.recv().await {
                if a == Action::Quit {
                    snap_tx.send_modify(|s| s.phase = Phase::Landed);
                }
                seen.push(a);
            }
            seen
        });
        let ran = ui::run(snap_rx, act_tx, 30.0).await;
        let seen = mission.await.unwrap_or_default();
        (ran, seen)
    });
    let raw = crossterm::terminal::is_raw_mode_enabled().unwrap_or(true);
    match outcome {
        (Ok(()), seen) => {
            println!("console closed; raw mode {raw}; actions {seen:?}");
            ExitCode::SUCCESS
        }
        (Err(e), _) => {
            println!("console failed: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn child_panic() -> ExitCode {
    let caught = std::panic::catch_unwind(|| {
        let mut guard = match ui::terminal::TerminalGuard::enter() {
            Ok(g) => g,
            Err(e) => {
                println!("could not take the terminal: {e}");
                return;
            }
        };
        let snapshot = ui_support::sample();
        let _ = guard
            .terminal()
            .draw(|f| ui::draw(f, &snapshot, &ui::UiState::default()));
        std::thread::sleep(Duration::from_millis(300));
        panic!("deliberate panic while the console is up");
    });
    let raw = crossterm::terminal::is_raw_mode_enabled().unwrap_or(true);
    println!(
        "after the panic: caught {}; raw mode {raw}",
        caught.is_err()
    );
    ExitCode::SUCCESS
}

// ---------------------------------------------------------------- parent side

struct Session {
    parser: vt100::Parser,
    output: std_mpsc::Receiver<Vec<u8>>,
    writer: Box<dyn Write + Send>,
    /// Kept open for the reader and writer.
    _master: Box<dyn portable_pty::MasterPty + Send>,
    child: Box<dyn portable_pty::Child + Send + Sync>,
}

impl Session {
    fn start(mode: &str) -> Result<Self, String> {
        let pty = native_pty_system();
        let pair = pty
            .openpty(PtySize {
                rows: ROWS,
                cols: COLS,
                pixel_width: 0,
                pixel_height: 0,
            })
            .map_err(|e| format!("openpty: {e}"))?;
        let exe = std::env::current_exe().map_err(|e| format!("current_exe: {e}"))?;
        let mut cmd = CommandBuilder::new(exe);
        cmd.env(CHILD_ENV, mode);
        cmd.env("TERM", "xterm-256color");
        let child = pair
            .slave
            .spawn_command(cmd)
            .map_err(|e| format!("spawn: {e}"))?;
        drop(pair.slave);
        let mut reader = pair
            .master
            .try_clone_reader()
            .map_err(|e| format!("reader: {e}"))?;
        let writer = pair
            .master
            .take_writer()
            .map_err(|e| format!("writer: {e}"))?;
        let (tx, output) = std_mpsc::channel();
        std::thread::spawn(move || {
            let mut buf = [0u8; 8192];
            while let Ok(n) = reader.read(&mut buf) {
                if n == 0 || tx.send(buf[..n].to_vec()).is_err() {
                    break;
                }
            }
        });
        let rows = std::num::NonZeroU16::new(ROWS).ok_or("rows")?;
        let cols = std::num::NonZeroU16::new(COLS).ok_or("cols")?;
        Ok(Self {
            parser: vt100::Parser::new(rows, cols, 0),
            output,
            writer,
            _master: pair.master,
            child,
        })
    }

    fn pump(&mut self, wait: Duration) {
        if let Ok(bytes) = self.output.recv_timeout(wait) {
            self.parser.process(&bytes);
        }
        while let Ok(bytes) = self.output.try_recv() {
            self.parser.process(&bytes);
        }
    }

    fn wait_for(&mut self, text: &str, timeout: Duration) -> Result<(), String> {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            self.pump(Duration::from_millis(50));
            if self.parser.screen().contents().contains(text) {
                return Ok(());
            }
        }
        Err(format!(
            "{text:?} never appeared; screen:\n{}",
            self.parser.screen().contents()
        ))
    }

    fn press(&mut self, bytes: &[u8]) -> Result<(), String> {
        self.writer
            .write_all(bytes)
            .and_then(|()| self.writer.flush())
            .map_err(|e| format!("write: {e}"))
    }

    fn wait_exit(&mut self, timeout: Duration) -> Result<bool, String> {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            self.pump(Duration::from_millis(50));
            match self.child.try_wait() {
                Ok(Some(status)) => {
                    self.pump(Duration::from_millis(200));
                    return Ok(status.success());
                }
                Ok(None) => {}
                Err(e) => return Err(format!("wait: {e}")),
            }
        }
        let _ = self.child.kill();
        Err(format!(
            "child did not exit; screen:\n{}",
            self.parser.screen().contents()
        ))
    }
}

fn check(cond: bool, what: &str, screen: &vt100::Screen) -> Result<(), String> {
    if cond {
        Ok(())
    } else {
        Err(format!("{what}; screen:\n{}", screen.contents()))
    }
}

fn live_console_draws_sends_and_restores() -> Result<(), String> {
    let mut s = Session::start("live")?;
    // The key bar is the last row drawn.
    s.wait_for("STOP ALL", Duration::from_secs(20))?;
    let screen = s.parser.screen();
    check(
        screen.alternate_screen(),
        "console on the alternate screen",
        screen,
    )?;
    check(screen.hide_cursor(), "cursor hidden while drawing", screen)?;
    check(
        screen.contents().contains("ON-BOARD"),
        "header drawn",
        screen,
    )?;
    s.press(b"t")?;
    std::thread::sleep(Duration::from_millis(100));
    s.press(b"q")?;
    let ok = s.wait_exit(Duration::from_secs(10))?;
    let screen = s.parser.screen();
    check(ok, "child exited cleanly", screen)?;
    check(!screen.alternate_screen(), "alternate screen left", screen)?;
    check(!screen.hide_cursor(), "cursor shown again", screen)?;
    let text = screen.contents();
    check(text.contains("raw mode false"), "raw mode left", screen)?;
    check(
        text.contains("actions [TakeOff, Quit]"),
        "both actions delivered in order",
        screen,
    )
}

fn panic_message_lands_on_a_restored_terminal() -> Result<(), String> {
    let mut s = Session::start("panic")?;
    s.wait_for("ON-BOARD", Duration::from_secs(20))?;
    let ok = s.wait_exit(Duration::from_secs(10))?;
    let screen = s.parser.screen();
    check(ok, "child exited cleanly", screen)?;
    check(!screen.alternate_screen(), "alternate screen left", screen)?;
    check(!screen.hide_cursor(), "cursor shown again", screen)?;
    let text = screen.contents();
    check(
        text.contains("deliberate panic while the console is up"),
        "panic message readable on the normal screen",
        screen,
    )?;
    check(
        text.contains("caught true; raw mode false"),
        "raw mode left",
        screen,
    )
}

/// One pty test: `Err` says what went wrong and shows the screen.
type PtyTest = fn() -> Result<(), String>;

fn parent() -> ExitCode {
    let tests: [(&str, PtyTest); 2] = [
        (
            "live_console_draws_sends_and_restores",
            live_console_draws_sends_and_restores,
        ),
        (
            "panic_message_lands_on_a_restored_terminal",
            panic_message_lands_on_a_restored_terminal,
        ),
    ];
    let filter: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let mut failed = 0;
    for (name, test) in tests {
        if !filter.is_empty() && !filter.iter().any(|f| name.contains(f.as_str())) {
            continue;
        }
        match test() {
            Ok(()) => println!("test {name} ... ok"),
            Err(e) => {
                failed += 1;
                println!("test {name} ... FAILED\n{e}");
            }
        }
    }
    if failed == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}
