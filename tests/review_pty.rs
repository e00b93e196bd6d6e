//! `cfswarm review FILE` on a pseudo-terminal: the real binary opens the review screen,
//! answers the review keys (next alarm, play), and leaves the terminal as it found it on `q`.
//! The screen is read back through a vt100 parser.

mod review_support;

use std::io::{Read, Write};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use cfswarm::record::Record;
use cfswarm::record::synthetic::SyntheticFlight;
use portable_pty::{CommandBuilder, PtySize, native_pty_system};
use review_support::{scratch, write_flight};

struct Pty {
    parser: vt100::Parser,
    output: mpsc::Receiver<Vec<u8>>,
    writer: Box<dyn Write + Send>,
    _master: Box<dyn portable_pty::MasterPty + Send>,
    child: Box<dyn portable_pty::Child + Send + Sync>,
}

impl Pty {
    fn spawn(args: &[&str], rows: u16, cols: u16) -> Self {
        let pair = native_pty_system()
            .openpty(PtySize {
                rows,
                cols,
                pixel_width: 0,
                pixel_height: 0,
            })
            .expect("openpty");
        let mut cmd = CommandBuilder::new(env!("CARGO_BIN_EXE_cfswarm"));
        cmd.args(args);
        cmd.env("TERM", "xterm-256color");
        let child = pair.slave.spawn_command(cmd).expect("spawn");
        drop(pair.slave);
        let mut reader = pair.master.try_clone_reader().expect("reader");
        let writer = pair.master.take_writer().expect("writer");
        let (tx, output) = mpsc::channel();
        std::thread::spawn(move || {
            let mut buf = [0u8; 8192];
            while let Ok(n) = reader.read(&mut buf) {
                if n == 0 || tx.send(buf[..n].to_vec()).is_err() {
                    break;
                }
            }
        });
        Self {
            parser: vt100::Parser::new(
                std::num::NonZeroU16::new(rows).expect("rows"),
                std::num::NonZeroU16::new(cols).expect("cols"),
                0,
            ),
            output,
            writer,
            _master: pair.master,
            child,
        }
    }

    fn pump(&mut self, wait: Duration) {
        if let Ok(bytes) = self.output.recv_timeout(wait) {
            self.parser.process(&bytes);
        }
        while let Ok(bytes) = self.output.try_recv() {
            self.parser.process(&bytes);
        }
    }

    fn screen(&self) -> String {
        self.parser.screen().contents()
    }

    fn wait_for(&mut self, text: &str) {
        let deadline = Instant::now() + Duration::from_secs(20);
        while Instant::now() < deadline {
            self.pump(Duration::from_millis(50));
            if self.screen().contains(text) {
                return;
            }
        }
        let screen = self.screen();
        let _ = self.child.kill();
        panic!("{text:?} never appeared; screen:\n{screen}");
    }

    fn press(&mut self, bytes: &[u8]) {
        self.writer.write_all(bytes).expect("key");
        self.writer.flush().expect("flush");
    }

    /// Wait for the child to exit; its success.
    fn wait_exit(&mut self) -> bool {
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline {
            self.pump(Duration::from_millis(50));
            if let Ok(Some(status)) = self.child.try_wait() {
                self.pump(Duration::from_millis(200));
                return status.success();
            }
        }
        let _ = self.child.kill();
        panic!("cfswarm review did not exit; screen:\n{}", self.screen());
    }
}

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
