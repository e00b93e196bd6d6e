//! A whole headless flight over UDP, as an operator runs it in two terminals:
//! `cfswarm sim --count 3 --profile udp-3` and `cfswarm fly udp-3 --headless`, each its own
//! process, on free ports (a temporary copy of `profiles/udp-3.toml` points at them) and on
//! real time. The formations' hold times are shortened to keep the flight near 20 s.

mod link_support;

use std::process::Command;
use std::time::Duration;

use link_support::{SimProcess, TEST_PORTS, repo_path, run_bounded, temp_dir};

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

    let run = run_bounded(
        Command::new(env!("CARGO_BIN_EXE_cfswarm"))
            .arg("fly")
            .arg(&profile)
            .arg("--headless")
            .arg("--log-dir")
            .arg(&log_dir),
        FLIGHT_LIMIT,
    );
    let (out, err, flight_s) = (run.stdout, run.stderr, run.elapsed_s);
    let status = run.status.unwrap_or_else(|| {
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
