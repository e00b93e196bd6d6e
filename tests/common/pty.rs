//! A pseudo-terminal driver for the real `cfswarm` binary: spawn it on a pty, feed keys, and
//! read the screen back through a vt100 parser.

#![allow(dead_code)]

use std::io::{Read, Write};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use portable_pty::{CommandBuilder, PtySize, native_pty_system};

/// The binary on a pseudo-terminal.
pub struct Pty {
    pub parser: vt100::Parser,
    output: mpsc::Receiver<Vec<u8>>,
    writer: Option<Box<dyn Write + Send>>,
    master: Option<Box<dyn portable_pty::MasterPty + Send>>,
    /// Tells the reader thread to drop its copy of the master after its next read.
    hang_up: std::sync::Arc<std::sync::atomic::AtomicBool>,
    pub child: Box<dyn portable_pty::Child + Send + Sync>,
}

impl Pty {
    /// Run `cfswarm ARGS` on a `rows` × `cols` terminal.
    pub fn spawn(args: &[&str], rows: u16, cols: u16) -> Self {
        Self::spawn_in(&std::env::current_dir().expect("cwd"), args, rows, cols)
    }

    /// Run `cfswarm ARGS` in directory `cwd` on a `rows` × `cols` terminal.
    pub fn spawn_in(cwd: &std::path::Path, args: &[&str], rows: u16, cols: u16) -> Self {
        let mut cmd = CommandBuilder::new(env!("CARGO_BIN_EXE_cfswarm"));
        cmd.args(args);
        cmd.cwd(cwd);
        Self::spawn_command(cmd, rows, cols)
    }

    /// Run `cfswarm ARGS` with SIGHUP ignored (as `nohup` or `trap '' HUP` leave it): a
    /// closed terminal then shows only through the terminal itself (reads, writes, poll).
    pub fn spawn_ignoring_hangup(args: &[&str], rows: u16, cols: u16) -> Self {
        let mut cmd = CommandBuilder::new("/bin/sh");
        cmd.args(["-c", "trap '' HUP; exec \"$0\" \"$@\""]);
        cmd.arg(env!("CARGO_BIN_EXE_cfswarm"));
        cmd.args(args);
        cmd.cwd(std::env::current_dir().expect("cwd"));
        Self::spawn_command(cmd, rows, cols)
    }

    fn spawn_command(mut cmd: CommandBuilder, rows: u16, cols: u16) -> Self {
        let pair = native_pty_system()
            .openpty(PtySize {
                rows,
                cols,
                pixel_width: 0,
                pixel_height: 0,
            })
            .expect("openpty");
        cmd.env("TERM", "xterm-256color");
        cmd.env(cfswarm::link::toc_cache::ENV, super::toc_cache_dir());
        let child = pair.slave.spawn_command(cmd).expect("spawn");
        drop(pair.slave);
        let mut reader = pair.master.try_clone_reader().expect("reader");
        let writer = pair.master.take_writer().expect("writer");
        let (tx, output) = mpsc::channel();
        let hang_up = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let stop = hang_up.clone();
        std::thread::spawn(move || {
            let mut buf = [0u8; 8192];
            while let Ok(n) = reader.read(&mut buf) {
                if n == 0
                    || stop.load(std::sync::atomic::Ordering::SeqCst)
                    || tx.send(buf[..n].to_vec()).is_err()
                {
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
            writer: Some(writer),
            master: Some(pair.master),
            hang_up,
            child,
        }
    }

    pub fn pump(&mut self, wait: Duration) {
        if let Ok(bytes) = self.output.recv_timeout(wait) {
            self.parser.process(&bytes);
        }
        while let Ok(bytes) = self.output.try_recv() {
            self.parser.process(&bytes);
        }
    }

    pub fn screen(&self) -> String {
        self.parser.screen().contents()
    }

    pub fn wait_for(&mut self, text: &str) {
        self.wait_for_within(text, Duration::from_secs(20));
    }

    /// Wait up to `limit` for `text` to appear on the screen (panics with the screen if not).
    pub fn wait_for_within(&mut self, text: &str, limit: Duration) {
        let deadline = Instant::now() + limit;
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

    pub fn press(&mut self, bytes: &[u8]) {
        let w = self.writer.as_mut().expect("the terminal is open");
        w.write_all(bytes).expect("key");
        w.flush().expect("flush");
    }

    /// Close the terminal, as a killed terminal window does: every copy of the pty master is
    /// closed (the reader thread's after the child's next output), so the kernel hangs up
    /// the child's session (SIGHUP) and its terminal reads and writes fail.
    pub fn hang_up(&mut self) {
        self.hang_up
            .store(true, std::sync::atomic::Ordering::SeqCst);
        self.writer = None;
        self.master = None;
    }

    /// Wait for the child to exit; its success.
    pub fn wait_exit(&mut self) -> bool {
        self.wait_exit_within(Duration::from_secs(10))
    }

    /// Wait up to `limit` for the child to exit; its success.
    pub fn wait_exit_within(&mut self, limit: Duration) -> bool {
        let deadline = Instant::now() + limit;
        while Instant::now() < deadline {
            self.pump(Duration::from_millis(50));
            if let Ok(Some(status)) = self.child.try_wait() {
                self.pump(Duration::from_millis(200));
                return status.success();
            }
        }
        let _ = self.child.kill();
        panic!("cfswarm did not exit; screen:\n{}", self.screen());
    }
}

/// A test that fails (or forgets) leaves no `cfswarm` behind: a child still running when the
/// driver goes is killed and reaped.
impl Drop for Pty {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}
