//! Shared helpers for the `link_*` tests: free UDP ports on localhost, a `cfswarm sim`
//! child process that is killed when its guard drops (also when a test fails), and scratch
//! directories. These tests run on real time: the server is a separate process.

#![allow(dead_code)]

use std::io::{BufRead, BufReader, Read};
use std::net::UdpSocket;
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// The cflib scan range (`udpdriver.py`: 19850 + 0..9).
pub const CFLIB_SCAN_PORTS: RangeInclusive<u16> = 19850..=19859;

/// Ports the tests pick from when any port will do (away from the cflib/CrazySim defaults,
/// which a developer's own `cfswarm sim` may be using).
pub const TEST_PORTS: RangeInclusive<u16> = 30000..=59000;

/// A base port `p` such that `p .. p + count` are all free for UDP on 127.0.0.1 right now,
/// drawn from `range`, starting at a per-process offset so parallel test binaries spread out.
pub fn free_ports(count: u16, range: RangeInclusive<u16>) -> Option<u16> {
    let (lo, hi) = (*range.start(), *range.end());
    let span = (hi - lo + 1).checked_sub(count)? + 1;
    let seed = std::process::id() as u64 * 7919
        + std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.subsec_nanos() as u64)
            .unwrap_or(0);
    for k in 0..span as u64 {
        let base = lo + ((seed + k) % span as u64) as u16;
        let held: Vec<_> = (0..count)
            .map_while(|i| UdpSocket::bind(("127.0.0.1", base + i)).ok())
            .collect();
        if held.len() == count as usize {
            return Some(base);
        }
    }
    None
}

/// The TOC cache the tests' `cfswarm` processes use instead of the user's
/// (`CFSWARM_TOC_CACHE`, set by [`run_bounded`] and [`Running::spawn`]): under the target
/// dir, the same path as `common::toc_cache_dir`.
pub fn toc_cache_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("toc-cache")
}

/// A link environment for in-process connects: no virtual fleet, the tests' TOC cache.
pub fn link_env() -> cfswarm::link::LinkEnv {
    cfswarm::link::LinkEnv::default()
        .with_toc_cache(cfswarm::link::DiskTocCache::at(toc_cache_dir()))
}

/// A localhost UDP port with nothing listening on it (bound by the OS, then released).
pub fn closed_port() -> u16 {
    let s = UdpSocket::bind("127.0.0.1:0").expect("bind an ephemeral port");
    s.local_addr().expect("local address").port()
}

/// A running `cfswarm sim`. Dropping it kills the process.
pub struct SimProcess {
    child: Child,
    pub base_port: u16,
    /// `(name, uri)` for every served drone, as printed by the server.
    pub drones: Vec<(String, String)>,
    /// Seconds from spawn to the "serving" line.
    pub startup_s: f64,
    stderr: mpsc::Receiver<String>,
}

impl SimProcess {
    /// Start `cfswarm sim --count N` on free ports from `range` (retrying on a port race),
    /// with `profile` if given, and wait for its "serving" line.
    pub fn start(count: u16, profile: Option<&Path>, range: RangeInclusive<u16>) -> Self {
        let mut last_err = String::new();
        for _attempt in 0..5 {
            let base = free_ports(count, range.clone())
                .unwrap_or_else(|| panic!("no {count} free UDP ports in {range:?}"));
            match Self::try_start(count, base, profile) {
                Ok(p) => return p,
                Err(e) => last_err = e,
            }
        }
        panic!("cfswarm sim did not start: {last_err}");
    }

    fn try_start(count: u16, base: u16, profile: Option<&Path>) -> Result<Self, String> {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_cfswarm"));
        cmd.args(["sim", "--count", &count.to_string()])
            .args(["--base-port", &base.to_string()])
            .args(["--host", "127.0.0.1"]);
        if let Some(p) = profile {
            cmd.arg("--profile").arg(p);
        }
        let t0 = Instant::now();
        let mut child = cmd
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| format!("cannot spawn cfswarm: {e}"))?;
        let stdout = child.stdout.take().ok_or("no stdout")?;
        let mut stderr = child.stderr.take().ok_or("no stderr")?;
        let (err_tx, err_rx) = mpsc::channel();
        std::thread::spawn(move || {
            let mut s = String::new();
            let _ = stderr.read_to_string(&mut s);
            let _ = err_tx.send(s);
        });
        let (line_tx, line_rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if line_tx.send(line).is_err() {
                    break;
                }
            }
        });
        let mut this = Self {
            child,
            base_port: base,
            drones: Vec::new(),
            startup_s: 0.0,
            stderr: err_rx,
        };
        let deadline = t0 + Duration::from_secs(30);
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match line_rx.recv_timeout(left) {
                Ok(line) if line.starts_with("serving ") => break,
                Ok(line) => {
                    // `cf1: udp://127.0.0.1:30000  start (0.00, 0.80) m`
                    if let Some((name, rest)) = line.split_once(": ")
                        && let Some(uri) = rest.split_whitespace().next()
                    {
                        this.drones.push((name.to_string(), uri.to_string()));
                    }
                }
                Err(_) => {
                    let _ = this.child.kill();
                    let _ = this.child.wait();
                    let err = this.stderr.recv_timeout(Duration::from_secs(2));
                    return Err(format!(
                        "no `serving` line from cfswarm sim on port {base}: {}",
                        err.unwrap_or_default().trim()
                    ));
                }
            }
        }
        this.startup_s = t0.elapsed().as_secs_f64();
        // Keep draining stdout so the server never blocks on a full pipe.
        std::thread::spawn(move || while line_rx.recv().is_ok() {});
        if this.drones.len() != count as usize {
            return Err(format!("expected {count} drones, got {:?}", this.drones));
        }
        Ok(this)
    }

    /// `udp://127.0.0.1:PORT` of drone `i`.
    pub fn uri(&self, i: usize) -> String {
        self.drones[i].1.clone()
    }

    pub fn port(&self, i: usize) -> u16 {
        self.base_port + i as u16
    }

    /// Whether the server process is still running.
    pub fn is_running(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }

    /// Freeze (`SIGSTOP`) or thaw (`SIGCONT`) the server: a hung simulator keeps its port
    /// open, so no ICMP tells the client anything.
    pub fn signal(&self, sig: &str) {
        let ok = Command::new("kill")
            .arg(format!("-{sig}"))
            .arg(self.child.id().to_string())
            .status()
            .is_ok_and(|s| s.success());
        assert!(ok, "kill -{sig} {}", self.child.id());
    }

    /// Kill the server now (a vanished simulator, as a crash would leave it).
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// The server's stderr, once it has exited.
    pub fn stderr_after_exit(&self) -> String {
        self.stderr
            .recv_timeout(Duration::from_secs(2))
            .unwrap_or_default()
    }
}

impl Drop for SimProcess {
    fn drop(&mut self) {
        self.kill();
    }
}

/// What a bounded run of a command left.
pub struct Finished {
    /// `None`: killed at the time limit.
    pub status: Option<ExitStatus>,
    pub stdout: String,
    pub stderr: String,
    pub elapsed_s: f64,
}

/// Kills the child if the test unwinds while it runs.
struct KillOnDrop(Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        if matches!(self.0.try_wait(), Ok(None)) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// Run `cmd` to completion, capturing its output; killed after `limit`.
pub fn run_bounded(cmd: &mut Command, limit: Duration) -> Finished {
    let t0 = Instant::now();
    let child = cmd
        .env(cfswarm::link::toc_cache::ENV, toc_cache_dir())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot spawn {cmd:?}: {e}"));
    let mut child = KillOnDrop(child);
    let reader = |pipe: Option<Box<dyn Read + Send>>| {
        std::thread::spawn(move || {
            let mut s = String::new();
            if let Some(mut p) = pipe {
                let _ = p.read_to_string(&mut s);
            }
            s
        })
    };
    let out = reader(child.0.stdout.take().map(|p| Box::new(p) as _));
    let err = reader(child.0.stderr.take().map(|p| Box::new(p) as _));
    let status = loop {
        match child.0.try_wait() {
            Ok(Some(st)) => break Some(st),
            Ok(None) if t0.elapsed() > limit => {
                let _ = child.0.kill();
                let _ = child.0.wait();
                break None;
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(50)),
            Err(e) => panic!("waiting for {cmd:?}: {e}"),
        }
    };
    Finished {
        status,
        stdout: out.join().unwrap_or_default(),
        stderr: err.join().unwrap_or_default(),
        elapsed_s: t0.elapsed().as_secs_f64(),
    }
}

/// A fresh scratch directory under the target dir (left for inspection after a failure).
pub fn temp_dir(tag: &str) -> PathBuf {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("{tag}-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&d).expect("create scratch dir");
    d
}

/// A repository file's path.
pub fn repo_path(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// A running child whose output is read line by line as it comes (for tests that act on
/// what it prints: send it a signal once it says something). Killed when dropped.
pub struct Running {
    child: KillOnDrop,
    t0: Instant,
    lines: mpsc::Receiver<(bool, String)>,
    /// Every line so far: (from stderr?, text).
    pub seen: Vec<(bool, String)>,
}

impl Running {
    /// Spawn `cmd` with piped stdout and stderr.
    pub fn spawn(cmd: &mut Command) -> Self {
        let mut child = cmd
            .env(cfswarm::link::toc_cache::ENV, toc_cache_dir())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot spawn {cmd:?}: {e}"));
        let (tx, lines) = mpsc::channel();
        let pump = |pipe: Box<dyn Read + Send>, is_err: bool, tx: mpsc::Sender<(bool, String)>| {
            std::thread::spawn(move || {
                for line in BufReader::new(pipe).lines() {
                    let Ok(line) = line else { break };
                    if tx.send((is_err, line)).is_err() {
                        break;
                    }
                }
            });
        };
        if let Some(out) = child.stdout.take() {
            pump(Box::new(out), false, tx.clone());
        }
        if let Some(err) = child.stderr.take() {
            pump(Box::new(err), true, tx);
        }
        Self {
            child: KillOnDrop(child),
            t0: Instant::now(),
            lines,
            seen: Vec::new(),
        }
    }

    pub fn pid(&self) -> u32 {
        self.child.0.id()
    }

    /// Seconds since spawn.
    pub fn elapsed_s(&self) -> f64 {
        self.t0.elapsed().as_secs_f64()
    }

    /// Wait up to `limit` for a line containing `text` (either stream); panics with the
    /// output so far if none came.
    pub fn wait_line(&mut self, text: &str, limit: Duration) {
        let deadline = Instant::now() + limit;
        loop {
            if self.seen.iter().any(|(_, l)| l.contains(text)) {
                return;
            }
            let left = deadline.saturating_duration_since(Instant::now());
            match self
                .lines
                .recv_timeout(left.min(Duration::from_millis(100)))
            {
                Ok(l) => self.seen.push(l),
                Err(_) if Instant::now() >= deadline => {
                    panic!("{text:?} never printed; output:\n{}", self.output())
                }
                Err(_) => {}
            }
        }
    }

    /// Send `kill -SIG` (e.g. `TERM`, `HUP`, `INT`).
    pub fn signal(&self, sig: &str) {
        let ok = Command::new("kill")
            .arg(format!("-{sig}"))
            .arg(self.pid().to_string())
            .status()
            .is_ok_and(|s| s.success());
        assert!(ok, "kill -{sig} {}", self.pid());
    }

    /// Wait up to `limit` for the exit (killed at the limit: `None`), collecting the rest of
    /// the output.
    pub fn wait(&mut self, limit: Duration) -> Option<ExitStatus> {
        let deadline = Instant::now() + limit;
        let status = loop {
            match self.child.0.try_wait() {
                Ok(Some(st)) => break Some(st),
                Ok(None) if Instant::now() > deadline => {
                    let _ = self.child.0.kill();
                    let _ = self.child.0.wait();
                    break None;
                }
                Ok(None) => {
                    while let Ok(l) = self.lines.try_recv() {
                        self.seen.push(l);
                    }
                    std::thread::sleep(Duration::from_millis(20));
                }
                Err(e) => panic!("waiting for the child: {e}"),
            }
        };
        // The pipes close with the process: drain what is left.
        while let Ok(l) = self.lines.recv_timeout(Duration::from_millis(500)) {
            self.seen.push(l);
        }
        status
    }

    /// Everything printed so far, stderr lines marked `E|`.
    pub fn output(&self) -> String {
        self.seen
            .iter()
            .map(|(e, l)| format!("{}{l}\n", if *e { "E| " } else { "" }))
            .collect()
    }
}
