//! The conventions of terminal tools: the operator's own key map (loaded, dispatched, shown
//! in `?`, checked by `cfswarm keys`), shell completions for bash, zsh and fish, and the
//! manual page, all generated from the clap definitions of the real binary.
//!
//! This binary installs a key map for its whole process (the console does so once at start),
//! so it has its own test file.

mod ui_support;

use std::path::PathBuf;
use std::process::{Command, Output};

use cfswarm::mission::snapshot::Action;
use cfswarm::ui::{KeyOutcome, UiState, keymap};
use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use ui_support::*;

const MAP: &str = "\
# my lab's keys
[live]
take_off = \"T\"
land = [\"l\", \"End\"]
nudge_left = \"a\"
[review]
play = \"p\"
";

fn bin(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cfswarm"))
        .args(args)
        .stdin(std::process::Stdio::null())
        .env(
            "XDG_CONFIG_HOME",
            std::env::temp_dir().join("cfswarm-no-config"),
        )
        .output()
        .expect("run cfswarm")
}

fn temp_file(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cfswarm-conventions-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// The key column of the overlay row whose help text is `help`.
fn label_of(buf: &ratatui::buffer::Buffer, help: &str) -> String {
    let row = row_with(buf, help).unwrap_or_else(|| panic!("no row `{help}`:\n{}", screen(buf)));
    let before = &row[..row.find(help).unwrap()];
    before.rsplit('│').next().unwrap_or("").trim().to_string()
}

fn press(ui: &mut UiState, code: KeyCode) -> KeyOutcome {
    ui.handle_key(&KeyEvent::new(code, KeyModifiers::NONE), &sample())
}

#[test]
fn a_user_key_map_drives_the_keys_and_is_shown_in_the_overlay() {
    let path = temp_file("keys.toml", MAP);
    keymap::install(keymap::load(&path).expect("the map loads"));

    let mut ui = UiState::default();
    assert_eq!(
        press(&mut ui, KeyCode::Char('T')),
        KeyOutcome::Send(Action::TakeOff)
    );
    assert_eq!(
        press(&mut ui, KeyCode::Char('t')),
        KeyOutcome::Nothing,
        "the old key no longer takes off"
    );
    assert_eq!(press(&mut ui, KeyCode::End), KeyOutcome::Send(Action::Land));
    assert_eq!(
        press(&mut ui, KeyCode::Char(' ')),
        KeyOutcome::Send(Action::StopAll),
        "STOP ALL keeps its key"
    );

    let ui = UiState {
        help_open: true,
        ..UiState::default()
    };
    let buf = render(&sample(), &ui, 100, 40);
    let text = screen(&buf);
    assert!(
        text.contains("keys: live flight · your map keys.toml"),
        "{text}"
    );
    assert_eq!(label_of(&buf, "take off to the flight height"), "T");
    assert_eq!(label_of(&buf, "land every drone"), "l End");
    assert_eq!(label_of(&buf, "STOP ALL"), "space");
    // The nudge group is split: each direction its own row with its own keys.
    assert_eq!(
        label_of(&buf, "nudge the selected drone's target -0.1 m in x"),
        "a"
    );
    assert_eq!(
        label_of(&buf, "nudge the selected drone's target +0.1 m in y"),
        "↑ K"
    );
    // The key bar follows the map.
    let bar = lines(&buf).last().cloned().unwrap_or_default();
    assert!(bar.contains("T take off"), "{bar}");
}

#[test]
fn cfswarm_keys_prints_the_map_in_force_and_rejects_a_bad_one() {
    let good = temp_file("good.toml", MAP);
    let out = bin(&["keys", "--keys", good.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    assert!(stdout.contains("key map: ") && stdout.contains("good.toml"));
    assert!(
        stdout
            .lines()
            .any(|l| l.trim_start().starts_with("T ") && l.contains("take off")),
        "{stdout}"
    );
    assert!(
        stdout.lines().any(|l| l.trim_start().starts_with("p ")),
        "{stdout}"
    );

    let out = bin(&["keys"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("built in"));

    let bad = temp_file("bad.toml", "[live]\ntake_of = \"T\"\nstop_all = \"l\"\n");
    for args in [
        vec!["keys", "--keys", bad.to_str().unwrap()],
        vec!["fly", "--headless", "--keys", bad.to_str().unwrap()],
    ] {
        let out = bin(&args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(
            stderr.contains(
                "bad.toml: line 2: live.take_of: unknown command; did you mean `take_off`?"
            ),
            "{stderr}"
        );
        assert!(
            stderr.contains("line 3: live.stop_all: `l` is bound to both stop_all and land"),
            "{stderr}"
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
    let out = bin(&["keys", "--keys", "no-such-keys.toml"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no-such-keys.toml: cannot read"));
}

#[test]
fn completions_for_bash_zsh_and_fish_name_every_subcommand() {
    let subcommands = [
        "fly",
        "ladder",
        "sim",
        "model",
        "review",
        "plan",
        "soak",
        "keys",
        "completions",
        "man",
        "check",
    ];
    for (shell, marker, checker) in [
        ("bash", "complete -F _cfswarm", &["bash", "-n"][..]),
        ("zsh", "#compdef cfswarm", &["zsh", "-n"][..]),
        ("fish", "complete -c cfswarm", &["fish", "--no-execute"][..]),
    ] {
        let out = bin(&["completions", shell]);
        let script = String::from_utf8_lossy(&out.stdout).to_string();
        assert!(out.status.success(), "{shell}");
        assert!(script.contains(marker), "{shell}: {marker} missing");
        for sub in subcommands {
            assert!(script.contains(sub), "{shell} completion lacks `{sub}`");
        }
        assert!(script.contains("headless"), "{shell}: flags of fly");
        // Where the shell is installed (`.ci/run` installs zsh and fish), it must parse the
        // script without running it.
        let path = temp_file(&format!("completion.{shell}"), &script);
        match Command::new(checker[0])
            .args(&checker[1..])
            .arg(&path)
            .output()
        {
            Ok(o) => assert!(
                o.status.success(),
                "{shell} rejects its completion script: {}",
                String::from_utf8_lossy(&o.stderr)
            ),
            Err(e) => eprintln!("{shell} not installed ({e}); its script was checked as text only"),
        }
    }
    let out = bin(&["completions", "tcsh"]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "an unknown shell is a usage error"
    );
}

#[test]
fn the_manual_page_renders_with_every_subcommand() {
    let out = bin(&["man"]);
    assert!(out.status.success());
    let roff = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        roff.starts_with(".ie") || roff.contains(".TH cfswarm"),
        "{roff}"
    );
    for sub in ["fly", "review", "plan", "keys", "check"] {
        assert!(roff.contains(sub), "man page lacks `{sub}`");
    }
    let path = temp_file("cfswarm.1", &roff);
    if let Ok(o) = Command::new("groff")
        .args(["-k", "-man", "-Tutf8", "-ww"])
        .arg(&path)
        .output()
    {
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success());
        assert!(text.contains("cfswarm"), "{text}");
        assert!(
            !String::from_utf8_lossy(&o.stderr).contains("warning"),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}

/// The XDG base directories: a bare profile name is found among the user's profiles, and a
/// flight started outside a project checkout logs to the user's data directory, not `./logs`.
#[test]
fn user_profiles_and_logs_follow_the_xdg_directories() {
    let home = std::env::temp_dir().join(format!("cfswarm-xdg-{}", std::process::id()));
    let config = home.join("config");
    let data = home.join("data");
    let work = home.join("work");
    for d in [config.join("cfswarm/profiles"), data.clone(), work.clone()] {
        std::fs::create_dir_all(d).unwrap();
    }
    let sim3 = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/profiles/sim-3.toml"))
        .unwrap();
    std::fs::write(config.join("cfswarm/profiles/lab-a.toml"), &sim3).unwrap();
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_cfswarm"))
            .args(args)
            .current_dir(&work)
            .env("XDG_CONFIG_HOME", &config)
            .env("XDG_DATA_HOME", &data)
            .stdin(std::process::Stdio::null())
            .output()
            .unwrap()
    };
    let out = run(&["check", "lab-a"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("cfswarm/profiles/lab-a.toml: ok"),
        "{stdout}"
    );
    let out = run(&["check", "lab-b"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr.contains("lab-b") && stderr.contains("cfswarm/profiles/lab-b.toml"),
        "{stderr}"
    );

    let out = run(&["fly", "--fast", "--headless"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!work.join("logs").exists(), "no ./logs outside a checkout");
    let logs: Vec<_> = std::fs::read_dir(data.join("cfswarm/logs"))
        .expect("the user's log directory")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    assert_eq!(logs.len(), 1, "{logs:?}");
    let summary = run(&["review", "--summary", logs[0].to_str().unwrap()]);
    assert!(summary.status.success());
}
