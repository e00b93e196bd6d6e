//! The real console on a pseudo-terminal: `cfswarm fly profiles/sim-3.toml` connects three
//! virtual Crazyflies, takes off on `t`, flies a formation change on `n`, and on `q` lands
//! every drone, restores the terminal and exits cleanly. The recording proves the landings.
//! Real time (~20 s): the console and its drones run as they would for an operator.

mod common;

use std::time::Duration;

use cfswarm::record;
use common::pty::Pty;

#[test]
fn fly_takeoff_formation_quit_lands_and_restores_the_terminal() {
    let logs = common::temp_dir("fly-pty");
    let profile = common::profile_path("profiles/sim-3.toml");
    let mut pty = Pty::spawn(
        &[
            "fly",
            profile.to_str().unwrap(),
            "--log-dir",
            logs.to_str().unwrap(),
        ],
        40,
        140,
    );
    pty.wait_for("READY");
    assert!(
        pty.parser.screen().alternate_screen(),
        "the console uses the alternate screen"
    );
    assert!(
        pty.screen().contains("ON-BOARD"),
        "mode shown:\n{}",
        pty.screen()
    );
    pty.press(b"t");
    pty.wait_for_within("FLYING", Duration::from_secs(30));
    pty.press(b"n");
    pty.wait_for("formation 1/2");
    std::thread::sleep(Duration::from_secs(4));
    pty.press(b"q");
    assert!(
        pty.wait_exit_within(Duration::from_secs(30)),
        "exit status; screen:\n{}",
        pty.screen()
    );
    let screen = pty.parser.screen();
    assert!(!screen.alternate_screen(), "the alternate screen is left");
    assert!(!screen.hide_cursor(), "the cursor is shown again");

    // The log: each drone landed with its motors off, nobody was emergency-stopped.
    let file = std::fs::read_dir(&logs)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .expect("a recording");
    let log = record::open(&file).expect("the recording opens");
    assert!(log.is_complete(), "finished file: {:?}", log.warnings());
    let texts: Vec<String> = log.events().iter().map(|e| e.message.clone()).collect();
    for d in ["cf1", "cf2", "cf3"] {
        assert!(
            texts
                .iter()
                .any(|t| t.starts_with(&format!("{d}: landed (touchdown "))
                    && t.ends_with("; motors off")),
            "{d} landing missing from {texts:#?}"
        );
    }
    assert!(
        texts.iter().any(|t| t.contains("formation 1/2")),
        "{texts:#?}"
    );
    assert!(!texts.iter().any(|t| t.contains("STOP ALL")), "{texts:#?}");
    let _ = std::fs::remove_dir_all(logs);
}

/// `cfswarm` with no arguments (what `cargo run --release` runs) is the demo: the console
/// flies the embedded three-drone profile by itself — take off, swap, home, land — and exits
/// when everyone is down.
#[test]
fn the_default_command_flies_the_embedded_swarm_by_itself() {
    let dir = common::temp_dir("fly-pty-auto");
    // Like a checkout (which keeps `logs/`): the recording goes there, not to the user's
    // data directory (`tests/ui_conventions.rs` covers that case).
    std::fs::create_dir_all(dir.join("logs")).unwrap();
    let mut pty = Pty::spawn_in(&dir, &[], 40, 140);
    pty.wait_for("READY");
    pty.wait_for_within("FLYING", Duration::from_secs(30));
    pty.wait_for_within("formation 2/2", Duration::from_secs(30));
    assert!(
        pty.wait_exit_within(Duration::from_secs(40)),
        "exit status; screen:\n{}",
        pty.screen()
    );
    assert!(!pty.parser.screen().alternate_screen(), "terminal restored");
    // It recorded into ./logs of its working directory (a checkout's), as documented.
    let logs = dir.join("logs");
    let file = std::fs::read_dir(&logs)
        .expect("a logs directory")
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .expect("a recording");
    let summary = record::open(&file).expect("opens").summary();
    for d in &summary.drones {
        assert_eq!(
            (d.targets_reached, d.targets_total),
            (2, 2),
            "{} reached both formations: {:?}",
            d.name,
            d.segments
        );
    }
    let _ = std::fs::remove_dir_all(dir);
}
