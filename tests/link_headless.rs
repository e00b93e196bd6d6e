//! A whole headless flight over UDP, as an operator runs it in two terminals:
//! `cfswarm sim --count 3 --profile udp-3` and `cfswarm fly udp-3 --headless`, each its own
//! process, on free ports (a temporary copy of `profiles/udp-3.toml` points at them) and on
//! real time. The formations' hold times are shortened to keep the flight near 20 s.

mod link_support;

use std::io::Read;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use link_support::{SimProcess, TEST_PORTS, repo_path, temp_dir};

/// Hold time per formation in the test copy of the profile, s (the profile says 9 s).
const HOLD_S: f64 = 6.0;
/// The flight process is killed after this long (it should take ~25 s).
const FLIGHT_LIMIT: Duration = Duration::from_secs(120);

/// `profiles/udp-3.toml` with drone i on `base + i` and shorter holds.
fn udp3_on(base: u16) -> String {
    let text = std::fs::read_to_string(repo_path("profiles/udp-3.toml")).expect("udp-3");
    let mut out = text;
    for i in 0..3u16 {
        let from = format!("udp://127.0.0.1:{}\"", 19850 + i);
        assert!(out.contains(&from), "udp-3 names {from}");
        out = out.replace(&from, &format!("udp://127.0.0.1:{}\"", base + i));
    }
    assert_eq!(out.matches("hold_s = 9.0").count(), 2, "two formations");
    out.replace("hold_s = 9.0", &format!("hold_s = {HOLD_S:.1}"))
}

#[test]
fn headless_udp3_flight_against_cfswarm_sim_in_another_process() {
    let server = SimProcess::start(3, Some(&repo_path("profiles/udp-3.toml")), TEST_PORTS);
    let dir = temp_dir("udp3-headless");
    let profile = dir.join("udp-3-test.toml");
    std::fs::write(&profile, udp3_on(server.base_port)).expect("write profile");
    let log_dir = dir.join("logs");

    let t0 = Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_cfswarm"))
        .arg("fly")
        .arg(&profile)
        .arg("--headless")
        .arg("--log-dir")
        .arg(&log_dir)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn cfswarm fly");
    let mut stdout = child.stdout.take().expect("stdout");
    let mut stderr = child.stderr.take().expect("stderr");
    let out_thread = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stdout.read_to_string(&mut s);
        s
    });
    let err_thread = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stderr.read_to_string(&mut s);
        s
    });
    let status = loop {
        if let Some(st) = child.try_wait().expect("wait") {
            break Some(st);
        }
        if t0.elapsed() > FLIGHT_LIMIT {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let flight_s = t0.elapsed().as_secs_f64();
    let out = out_thread.join().unwrap_or_default();
    let err = err_thread.join().unwrap_or_default();
    let status = status.unwrap_or_else(|| {
        panic!("cfswarm fly still running after {FLIGHT_LIMIT:?}:\n{out}\n{err}")
    });
    println!("--- cfswarm fly (took {flight_s:.1} s) ---\n{out}");
    if !err.is_empty() {
        println!("--- stderr ---\n{err}");
    }
    let mut server = server;
    assert!(server.is_running(), "the sim server is still serving");

    assert!(status.success(), "exit status {status}");
    assert!(out.contains("3 of 3 drones connected and ready"), "{out}");
    assert!(
        out.lines().any(|l| l.trim() == "result: ok"),
        "summary says result: ok"
    );
    for name in ["cf1", "cf2", "cf3"] {
        assert!(out.contains(name), "{name} in the summary");
    }
    // The recording the summary names exists and is not empty.
    let line = out
        .lines()
        .find(|l| l.starts_with("recording: "))
        .expect("a recording line");
    let path = line
        .trim_start_matches("recording: ")
        .split(" (")
        .next()
        .expect("path");
    let path = std::path::Path::new(path);
    assert!(
        path.starts_with(&log_dir),
        "{} in the log dir",
        path.display()
    );
    let size = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    println!("log {} ({size} bytes)", path.display());
    assert!(size > 10_000, "log file {} is {size} bytes", path.display());
    let _ = std::fs::remove_dir_all(dir);
}
