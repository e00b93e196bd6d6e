//! `cfswarm review FILE` on a pseudo-terminal: the real binary opens the review screen,
//! answers the review keys (next alarm, play), and leaves the terminal as it found it on `q`;
//! a terminal closed under it ends it instead of leaving it spinning on the dead terminal.
//! The screen is read back through a vt100 parser.

mod common;
mod review_support;

use cfswarm::record::Record;
use cfswarm::record::synthetic::SyntheticFlight;
use common::pty::Pty;
use review_support::{scratch, write_flight};

#[test]
fn the_review_screen_jumps_to_the_alarm_plays_and_quits_cleanly() {
    let dir = scratch("review_pty");
    let (path, records) = write_flight(&dir, &SyntheticFlight::default());
    // When the alarm came on, from the records written.
    let t_alarm = records
        .iter()
        .find(|m| matches!(&m.record, Record::Separation(s) if s.alarm))
        .map(|m| m.t_s())
        .expect("the synthetic flight has an alarm");
    let tenths = (t_alarm * 10.0).floor() as u64;
    let clock = format!(
        "{:02}:{:02}.{}",
        tenths / 600,
        (tenths % 600) / 10,
        tenths % 10
    );
    let path = path.to_str().expect("utf-8 path").to_string();
    let mut pty = Pty::spawn(&["review", &path], 40, 120);
    pty.wait_for("cfswarm review");
    pty.wait_for("separation ok");
    assert!(pty.parser.screen().alternate_screen());
    assert!(pty.screen().contains("paused"), "{}", pty.screen());

    pty.press(b"a");
    pty.wait_for("SEPARATION WARNING");
    assert!(
        pty.screen().contains(&format!("{clock} / 00:20.0")),
        "{clock}; screen:\n{}",
        pty.screen()
    );

    pty.press(b" ");
    pty.wait_for("playing");
    pty.press(b"q");
    assert!(pty.wait_exit(), "exit status; screen:\n{}", pty.screen());
    let screen = pty.parser.screen();
    assert!(!screen.alternate_screen(), "alternate screen left");
    assert!(!screen.hide_cursor(), "cursor shown again");
}

/// The terminal closes under a playing review whose SIGHUP is ignored (`nohup`, `trap '' HUP`):
/// the screen finds the hang-up itself and the process exits (non-zero: the screen did not
/// end on `q`) instead of spinning in crossterm's reader on the dead terminal.
#[test]
fn a_closed_terminal_ends_the_review() {
    let dir = scratch("review_pty_hangup");
    let (path, _) = write_flight(&dir, &SyntheticFlight::default());
    let path = path.to_str().expect("utf-8 path").to_string();
    let mut pty = Pty::spawn_ignoring_hangup(&["review", &path], 40, 120);
    pty.wait_for("cfswarm review");
    pty.press(b" ");
    pty.wait_for("playing");
    pty.hang_up();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    let status = loop {
        if let Ok(Some(s)) = pty.child.try_wait() {
            break s;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "cfswarm review still running 10 s after its terminal closed"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    assert_eq!(status.signal(), None, "ended by itself, not by a signal");
    assert!(!status.success(), "non-zero exit after the hang-up");
}
