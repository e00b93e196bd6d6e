//! Every way a flight can end early, on the real binary: SIGTERM, SIGHUP, SIGINT sent with
//! `kill` to `cfswarm fly --headless`, the console's terminal closed under it (pty hangup), a
//! panic injected into the planner thread and a recorder error injected into the MCAP writer
//! (`CFSWARM_INJECT_FAULT`, `--fast`). Each must land every airborne drone — judged on the
//! virtual drones' *true* states, which the binary records into `/<drone>/truth` — finish
//! the MCAP file (summary and index present) and exit non-zero naming the reason. A second
//! signal during the landing stops every drone at once.
//!
//! The signal tests fly in real time (signals arrive on the wall clock), a few seconds each.

mod common;
mod link_support;

use std::process::Command;
use std::sync::Mutex;
use std::time::Duration;

use cfswarm::record::{self, Record};
use link_support::Running;

/// Highest acceptable touchdown vertical speed, m/s (issue 11).
const TOUCHDOWN_MAX_MPS: f64 = 0.5;

/// The one MCAP file in `dir`.
fn the_recording(dir: &std::path::Path) -> std::path::PathBuf {
    let files: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    assert_eq!(
        files.len(),
        1,
        "one recording in {}: {files:?}",
        dir.display()
    );
    files[0].clone()
}

/// The file is finished: the reader finds the footer, and the summary section holds the
/// statistics and a chunk index for every chunk (mcap crate's own summary reader).
fn assert_finished(path: &std::path::Path) -> record::FlightLog {
    let bytes = std::fs::read(path).expect("read the recording");
    let summary = mcap::Summary::read(&bytes)
        .expect("the summary section parses")
        .expect("the file has a summary section");
    assert!(
        !summary.chunk_indexes.is_empty(),
        "the summary indexes the chunks"
    );
    assert!(summary.stats.is_some(), "the summary has statistics");
    let log = record::open(path).expect("the recording opens");
    assert!(log.is_complete(), "finished file: {:?}", log.warnings());
    log
}

/// Per drone, from `/<drone>/truth`: (highest true z over the flight, largest touchdown
/// vertical speed, last sample on the floor with motors off, last supervisor state).
fn truth_of(log: &record::FlightLog, drone: &str) -> (f64, f64, bool, String) {
    let samples: Vec<_> = log
        .topic(&format!("/{drone}/truth"))
        .filter_map(|m| match &m.record {
            Record::Truth { msg, .. } => Some(msg.clone()),
            _ => None,
        })
        .collect();
    assert!(
        samples.len() > 100,
        "{drone}: {} truth samples",
        samples.len()
    );
    let top = samples
        .iter()
        .map(|s| s.position_m.z)
        .fold(f64::NEG_INFINITY, f64::max);
    let touchdown = samples
        .windows(2)
        .filter(|w| !w[0].on_ground && w[1].on_ground)
        .map(|w| w[0].velocity_mps.z.abs().max(w[1].velocity_mps.z.abs()))
        .fold(0.0, f64::max);
    let last = samples.last().expect("samples");
    (
        top,
        touchdown,
        last.on_ground && last.motors_off,
        last.supervisor_state.clone(),
    )
}

/// Every drone flew, and is now on the floor with its motors off after a soft touchdown.
fn assert_landed_softly(log: &record::FlightLog) {
    let drones = log.run().drones.clone();
    assert!(!drones.is_empty());
    for d in &drones {
        let (top, touchdown, down, sup) = truth_of(log, d);
        eprintln!("{d}: top {top:.3} m, touchdown {touchdown:.3} m/s, down {down}, {sup}");
        assert!(
            top > 0.3,
            "{d} was airborne when the flight ended (top {top:.3} m)"
        );
        assert!(down, "{d}: true final state on the floor with motors off");
        assert!(
            touchdown <= TOUCHDOWN_MAX_MPS,
            "{d} touched down at {touchdown:.2} m/s"
        );
    }
    // The estimated separation kept Δ to the end, the landing included.
    if let Some(sep) = &log.summary().separation {
        assert!(
            sep.min_distance_m >= sep.delta_m,
            "estimated separation {:.3} m ({}–{} at {:.1} s) below Δ = {:.3} m",
            sep.min_distance_m,
            sep.a,
            sep.b,
            sep.t_s,
            sep.delta_m
        );
    }
}

/// The planner's budget figure of a flight whose planner was not made to fail: up to 2 % of
/// its calls late or over budget, as every flight test allows (`common::assert_flight_figures`).
fn assert_planner_in_time(log: &record::FlightLog) {
    let planner = log.summary().planner.expect("the planner ran");
    let bad = planner.deadline_misses + planner.over_budget;
    eprintln!(
        "planner: {} calls, {} missed deadlines, {} over budget",
        planner.calls, planner.deadline_misses, planner.over_budget
    );
    assert!(
        bad * 50 <= planner.calls,
        "planner: {} missed deadlines and {} over budget in {} calls",
        planner.deadline_misses,
        planner.over_budget,
        planner.calls
    );
}

fn fly_headless(dir: &std::path::Path, extra: &[&str]) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_cfswarm"));
    cmd.arg("fly")
        .arg(common::profile_path("profiles/sim-3.toml"))
        .arg("--headless")
        .arg("--log-dir")
        .arg(dir)
        .args(extra)
        .env_remove("CFSWARM_INJECT_FAULT");
    cmd
}

/// `kill -SIG` a flying headless flight: it lands, finishes the file, exits non-zero.
fn signal_lands_every_drone(sig: &str, name: &str) {
    let dir = common::temp_dir(&format!("exit-{sig}"));
    let mut run = Running::spawn(&mut fly_headless(&dir, &[]));
    run.wait_line("airborne and holding", Duration::from_secs(30));
    std::thread::sleep(Duration::from_millis(500));
    run.signal(sig);
    let status = run.wait(Duration::from_secs(30));
    let out = run.output();
    eprintln!("{out}");
    let status = status.unwrap_or_else(|| panic!("still running after {sig}:\n{out}"));
    assert!(!status.success(), "non-zero exit after {sig}");
    assert!(out.contains(name), "the reason ({name}) is printed:\n{out}");
    assert!(
        out.lines()
            .any(|l| l.starts_with("result: FAILED") && l.contains(name)),
        "the result names the reason:\n{out}"
    );
    let log = assert_finished(&the_recording(&dir));
    assert_landed_softly(&log);
    assert_planner_in_time(&log);
    let _ = std::fs::remove_dir_all(dir);
}

/// These tests fly the real binary in real time and judge timing (touchdown speed, exit
/// within a bound): one at a time, so that on two cores they do not starve each other.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner())
}

#[test]
fn sigterm_lands_every_drone_and_finishes_the_log() {
    let _serial = serial();
    signal_lands_every_drone("TERM", "SIGTERM");
}

#[test]
fn sighup_lands_every_drone_and_finishes_the_log() {
    let _serial = serial();
    signal_lands_every_drone("HUP", "SIGHUP");
}

#[test]
fn sigint_lands_every_drone_and_finishes_the_log() {
    let _serial = serial();
    signal_lands_every_drone("INT", "SIGINT");
}

/// A second signal while landing: every drone's motors stop at once (STOP ALL), the file
/// is still finished.
#[test]
fn a_second_signal_stops_every_drone_at_once() {
    let _serial = serial();
    let dir = common::temp_dir("exit-twice");
    let mut run = Running::spawn(&mut fly_headless(&dir, &[]));
    run.wait_line("airborne and holding", Duration::from_secs(30));
    run.signal("TERM");
    run.wait_line("landing every drone", Duration::from_secs(5));
    std::thread::sleep(Duration::from_millis(300));
    run.signal("TERM");
    let status = run.wait(Duration::from_secs(20));
    let out = run.output();
    eprintln!("{out}");
    assert!(!status.expect("exited").success());
    assert!(out.contains("STOP ALL"), "{out}");
    let log = assert_finished(&the_recording(&dir));
    for d in log.run().drones.clone() {
        let (top, _, down, sup) = truth_of(&log, &d);
        assert!(top > 0.3, "{d} flew");
        assert!(down, "{d}: on the floor, motors off");
        assert_eq!(sup, "Locked", "{d}: emergency-stopped");
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// The console's terminal is closed under a flying `cfswarm fly --auto` (a killed terminal
/// window): the kernel hangs up the session; every drone lands, the file is finished, and
/// the process exits non-zero.
#[test]
fn closing_the_terminal_lands_every_drone() {
    let _serial = serial();
    let dir = common::temp_dir("exit-pty");
    let profile = common::profile_path("profiles/sim-3.toml");
    let mut pty = common::pty::Pty::spawn(
        &[
            "fly",
            profile.to_str().unwrap(),
            "--auto",
            "--log-dir",
            dir.to_str().unwrap(),
        ],
        40,
        140,
    );
    pty.wait_for_within("FLYING", Duration::from_secs(30));
    std::thread::sleep(Duration::from_millis(500));
    pty.hang_up();
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    let status = loop {
        if let Ok(Some(s)) = pty.child.try_wait() {
            break s;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "cfswarm still running 30 s after its terminal closed"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(!status.success(), "non-zero exit after the hangup");
    let log = assert_finished(&the_recording(&dir));
    let events: Vec<String> = log.events().iter().map(|e| e.message.clone()).collect();
    eprintln!("events: {events:#?}");
    // One exit event (SIGHUP, or the screen's hang-up, whichever showed first), never a
    // second one that stops the motors.
    assert!(
        events.iter().any(|e| e.contains("hung up")),
        "the log names the hangup: {events:#?}"
    );
    assert!(
        !events
            .iter()
            .any(|e| e.contains("STOP ALL") || e.contains("stopping every drone")),
        "nothing escalated to STOP ALL: {events:#?}"
    );
    // Nothing panicked on the dead terminal (ratatui's drop printing to it did, once).
    assert!(
        !events.iter().any(|e| e.contains("panic")),
        "no panic on the dead terminal: {events:#?}"
    );
    assert_landed_softly(&log);
    let _ = std::fs::remove_dir_all(dir);
}

/// An injected fault in a `--fast` flight: lands, finishes the file, exits non-zero naming it.
fn injected_fault_lands_every_drone(fault: &str, reason: &str) -> record::FlightLog {
    let dir = common::temp_dir(&format!("exit-{fault}"));
    let mut cmd = fly_headless(&dir, &["--fast"]);
    cmd.env("CFSWARM_INJECT_FAULT", format!("{fault}@6s"));
    let run = link_support::run_bounded(&mut cmd, Duration::from_secs(60));
    let out = format!("{}\nE| {}", run.stdout, run.stderr);
    eprintln!("{out}");
    let status = run.status.expect("exits");
    assert!(!status.success(), "non-zero exit after {fault}");
    assert!(
        run.stdout
            .lines()
            .any(|l| l.starts_with("result: FAILED") && l.contains(reason)),
        "the result names the reason ({reason}):\n{out}"
    );
    // Truth also printed (the recorder-error flight's log misses its end).
    for d in ["cf1", "cf2", "cf3"] {
        let line = run
            .stdout
            .lines()
            .find(|l| l.starts_with(&format!("truth {d}:")))
            .unwrap_or_else(|| panic!("a truth line for {d}:\n{out}"));
        assert!(
            line.contains("on the floor") && line.contains("motors off"),
            "{line}"
        );
        let v: f64 = line
            .rsplit_once("touchdown ")
            .and_then(|(_, v)| v.strip_suffix(" m/s"))
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("touchdown speed in {line:?}"));
        assert!(v <= TOUCHDOWN_MAX_MPS, "{line}");
    }
    let log = assert_finished(&the_recording(&dir));
    let _ = std::fs::remove_dir_all(dir);
    log
}

#[test]
fn a_panic_in_the_planner_thread_lands_every_drone() {
    let _serial = serial();
    let log = injected_fault_lands_every_drone("planner-panic", "panic");
    assert_landed_softly(&log);
}

#[test]
fn a_recorder_error_lands_every_drone_and_still_finishes_the_file() {
    let _serial = serial();
    let log = injected_fault_lands_every_drone("recorder-error", "the recorder failed");
    // The file stops at the failure (so no truth of the landing in it), but it is finished
    // and shows the drones airborne when it stopped.
    for d in log.run().drones.clone() {
        let top = log
            .topic(&format!("/{d}/truth"))
            .filter_map(|m| match &m.record {
                Record::Truth { msg, .. } => Some(msg.position_m.z),
                _ => None,
            })
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(top > 0.3, "{d} was flying before the recorder failed");
    }
}

/// `cfswarm ladder` flies too: SIGTERM mid-ladder lands the drone, finishes the file and
/// fails the run naming the signal.
#[test]
fn sigterm_lands_the_ladder_drone() {
    let _serial = serial();
    let dir = common::temp_dir("exit-ladder");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_cfswarm"));
    cmd.args(["ladder", "--headless", "--log-dir"])
        .arg(&dir)
        .env_remove("CFSWARM_INJECT_FAULT");
    let mut run = Running::spawn(&mut cmd);
    run.wait_line("step 1:", Duration::from_secs(30));
    std::thread::sleep(Duration::from_millis(500));
    run.signal("TERM");
    let status = run.wait(Duration::from_secs(30));
    let out = run.output();
    eprintln!("{out}");
    assert!(!status.expect("exits").success(), "non-zero exit");
    assert!(out.contains("ended early: SIGTERM"), "{out}");
    let log = assert_finished(&the_recording(&dir));
    assert_landed_softly(&log);
    let _ = std::fs::remove_dir_all(dir);
}
