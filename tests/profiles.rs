//! Profiles: every shipped profile loads; each malformed profile in `tests/profiles/` gives
//! an error that names the file, the key and the reason.

use std::path::Path;

use cfswarm::profile::{self, LinkUri, ProfileError};

fn load_bad(name: &str) -> (ProfileError, String) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/profiles")
        .join(name);
    let err = profile::load_file(&path).expect_err("a bad profile must not load");
    let text = err.to_string();
    assert!(
        text.contains(name),
        "the error must name the file {name}: {text}"
    );
    (err, text)
}

#[test]
fn every_shipped_profile_loads() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("profiles");
    let mut count = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml")
            && !path
                .file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("scenario-")
        {
            let p = profile::load_file(&path)
                .unwrap_or_else(|e| panic!("shipped profile does not load:\n{e}"));
            assert!(!p.drones.is_empty(), "{} has no drones", path.display());
            count += 1;
        }
    }
    assert!(count >= 1, "no profiles found in {}", dir.display());
}

#[test]
fn embedded_default_is_three_virtual_drones() {
    let p = profile::Profile::embedded_default().unwrap();
    assert_eq!(p.name, "sim-3");
    assert_eq!(p.drones.len(), 3);
    assert!(p.drones.iter().all(|d| d.uri.is_sim()));
    assert!(!p.formations.is_empty());
}

#[test]
fn unknown_key_is_named_with_its_line() {
    let (err, text) = load_bad("bad-unknown-key.toml");
    assert!(text.contains("flight"), "{text}");
    assert!(text.contains("unknown field `safety_radius`"), "{text}");
    assert!(text.contains(":3:"), "line 3 expected: {text}");
    assert_eq!(err.keys(), vec!["flight.safety_radius".to_string()]);
}

#[test]
fn duplicate_uri_is_rejected() {
    let (err, text) = load_bad("bad-duplicate-uri.toml");
    assert!(err.keys().contains(&"drone[1].uri".to_string()), "{text}");
    assert!(text.contains("also the URI"), "{text}");
}

#[test]
fn missing_start_is_named() {
    let (_, text) = load_bad("bad-missing-start.toml");
    assert!(text.contains("drone[1]"), "{text}");
    assert!(text.contains("missing field `start`"), "{text}");
}

#[test]
fn wrong_type_is_named() {
    let (err, text) = load_bad("bad-wrong-type.toml");
    assert_eq!(err.keys(), vec!["flight.height_m".to_string()], "{text}");
    assert!(text.contains("invalid type"), "{text}");
    assert!(text.contains(":3:"), "line 3 expected: {text}");
}

#[test]
fn cross_field_rules_are_checked() {
    let (err, text) = load_bad("bad-starts-too-close.toml");
    let keys = err.keys();
    assert!(keys.contains(&"drone[1].start".to_string()), "{text}");
    assert!(
        keys.contains(&"formation[0].targets.cf3".to_string()),
        "{text}"
    );
    assert!(text.contains("at least Δ"), "{text}");
}

#[test]
fn a_planner_with_its_own_margin_plans_with_it_and_the_others_with_the_flights() {
    use cfswarm::plan::SolverKind;
    let p = profile::load_str(
        "[flight]\nplan_margin_m = 0.08\n[flight.plan_margin_by_solver]\ncentralised = 0.12\n\
         [[drone]]\nname='a'\nuri='sim://a'\nstart=[0,0]\n",
        "inline.toml",
        None,
    )
    .unwrap();
    assert_eq!(p.flight.plan_margin_for(SolverKind::Centralised), 0.12);
    assert_eq!(p.flight.plan_margin_for(SolverKind::Corridors), 0.08);
    assert_eq!(p.flight.plan_margin_for(SolverKind::Distributed), 0.08);
    // sim-25 flies each planner with the margin measured for it (README, "Planning at scale").
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("profiles");
    let sim25 = profile::load_file(&dir.join("sim-25.toml")).unwrap();
    assert!(
        sim25.flight.plan_margin_for(SolverKind::Centralised)
            > sim25.flight.plan_margin_for(SolverKind::Corridors)
    );
}

#[test]
fn uris_parse_in_profiles() {
    let p = profile::load_str(
        "[[drone]]\nname='a'\nuri='udp://127.0.0.1:19850'\nstart=[0,0]\n",
        "inline.toml",
        None,
    )
    .unwrap();
    assert_eq!(
        p.drones[0].uri,
        LinkUri::Udp {
            host: "127.0.0.1".into(),
            port: 19850
        }
    );
    assert_eq!(p.drones[0].start_m, [0.0, 0.0, 0.0]);
}

/// One problem a fixture expects, from its `# expect` comments: the key, a fragment of the
/// reason and the line it must be reported at (`None`: a key the file cannot point at).
#[derive(Debug)]
struct Expected {
    line: Option<usize>,
    key: String,
    fragment: String,
}

/// The `# expect` comments of a fixture: `… # expect: KEY: FRAGMENT` at the end of a line
/// (several may follow each other), or a comment line `# expect next line: KEY: FRAGMENT` or
/// `# expect no line: KEY: FRAGMENT`.
fn expectations(text: &str) -> Vec<Expected> {
    let parse = |line: Option<usize>, s: &str| {
        let (key, fragment) = s
            .split_once(": ")
            .unwrap_or_else(|| panic!("expectation `{s}` is not KEY: FRAGMENT"));
        Expected {
            line,
            key: key.trim().to_string(),
            fragment: fragment.trim().to_string(),
        }
    };
    let mut out = Vec::new();
    for (i, l) in text.lines().enumerate() {
        let n = i + 1;
        if let Some(s) = l.trim().strip_prefix("# expect next line:") {
            out.push(parse(Some(n + 1), s));
        } else if let Some(s) = l.trim().strip_prefix("# expect no line:") {
            out.push(parse(None, s));
        } else {
            out.extend(l.split("# expect: ").skip(1).map(|s| parse(Some(n), s)));
        }
    }
    out
}

/// A problem as `cfswarm check` printed it: `FILE[:LINE:COL]: KEY: REASON`, alone (TOML
/// errors) or as an item under `FILE: N problems in the profile:`.
#[derive(Debug)]
struct Reported {
    line: Option<usize>,
    key: String,
    reason: String,
}

fn reported(stderr: &str, file: &str) -> Vec<Reported> {
    let mut out = Vec::new();
    for l in stderr.lines() {
        let l = l.strip_prefix("  - ").unwrap_or(l);
        let Some(rest) = l.strip_prefix(file).and_then(|r| r.strip_prefix(':')) else {
            continue;
        };
        let (line, rest) = match rest.split_once(':') {
            Some((n, r)) if n.parse::<usize>().is_ok() => {
                let (col, r) = r.split_once(':').expect("FILE:LINE:COL");
                assert!(col.parse::<usize>().is_ok(), "column in `{l}`");
                (n.parse().ok(), r)
            }
            _ => (None, rest),
        };
        let rest = rest.trim_start();
        if rest.ends_with("in the profile:") {
            continue; // the header of a problem list
        }
        let (key, reason) = rest.split_once(": ").expect("KEY: REASON");
        out.push(Reported {
            line,
            key: key.to_string(),
            reason: reason.to_string(),
        });
    }
    out
}

/// Every validation rule has a fixture `tests/profiles/bad-*.toml` whose comments say which
/// problems it must raise. One `cfswarm check` on all of them: each problem must be reported
/// with the file, the line of its key, the key and the reason, and nothing else is.
#[test]
fn every_bad_fixture_is_reported_by_check_with_file_line_key_and_reason() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/profiles");
    let mut fixtures: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("bad-"))
        })
        .collect();
    fixtures.sort();
    assert!(fixtures.len() >= 20, "{} fixtures", fixtures.len());
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_cfswarm"))
        .arg("check")
        .args(&fixtures)
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(out.stdout.is_empty(), "no fixture may pass");
    assert!(!stderr.contains("panicked"), "{stderr}");
    let mut failures = Vec::new();
    let mut checked = 0;
    for path in &fixtures {
        let file = path.display().to_string();
        let expected = expectations(&std::fs::read_to_string(path).unwrap());
        assert!(!expected.is_empty(), "{file} has no `# expect` comment");
        let got = reported(&stderr, &file);
        for e in &expected {
            let hit = got
                .iter()
                .any(|r| r.key == e.key && r.line == e.line && r.reason.contains(&e.fragment));
            if !hit {
                failures.push(format!("{file}: expected {e:?}; reported {got:#?}"));
            }
        }
        if got.len() != expected.len() {
            failures.push(format!(
                "{file}: {} problems expected, {} reported: {got:#?}",
                expected.len(),
                got.len()
            ));
        }
        checked += expected.len();
    }
    assert!(
        failures.is_empty(),
        "{}\n\nstderr:\n{stderr}",
        failures.join("\n")
    );
    assert!(checked >= 100, "only {checked} rules checked");
}

/// `enabled = false` keeps a drone on the shelf: checked, but not flown, and the formation
/// targets written for it do not count; `cfswarm check` says which drones stay down.
#[test]
fn a_drone_on_the_shelf_is_checked_but_not_flown() {
    let text = r#"
[[drone]]
name = "cf1"
uri = "sim://cf1"
start = [0.0, 0.0]

[[drone]]
name = "cf2"
uri = "sim://cf2"
start = [0.1, 0.0]      # closer than Δ to cf1: fine, cf2 stays down
enabled = false

[[formation]]
name = "swap"
hold_s = 2.0
targets = { cf1 = [1.0, 0.0], cf2 = [0.0, 0.0] }
"#;
    let dir = std::env::temp_dir().join(format!("cfswarm-shelf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("shelf.toml");
    std::fs::write(&path, text).unwrap();
    let p = profile::load_file(&path).expect("a shelved drone is no error");
    assert_eq!(p.drones.len(), 1);
    assert_eq!(p.drones[0].name, "cf1");
    assert_eq!(p.shelved, vec!["cf2".to_string()]);
    assert_eq!(p.formations[0].targets_m, vec![[1.0, 0.0]]);

    // Its fields are still checked: a typo in a shelved drone is an error.
    std::fs::write(
        &path,
        text.replace("enabled = false", "enabled = false\nstrat = [0, 0]"),
    )
    .unwrap();
    let e = profile::load_file(&path).unwrap_err().to_string();
    assert!(e.contains("unknown field `strat`"), "{e}");

    std::fs::write(&path, text).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_cfswarm"))
        .arg("check")
        .arg(&path)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    assert!(stdout.contains("1 drone,"), "{stdout}");
    assert!(
        stdout.contains("on the shelf (enabled = false, not flown): cf2"),
        "{stdout}"
    );
}

/// `sim-25` spreads its 25 drones over virtual radios as a lab would (at most four a radio),
/// every radio's budget fits at the profile's telemetry rate, and its first formation is the
/// ring swap: every target is the opposite point, neighbours start at least 2Δ apart.
#[test]
fn sim_25_spreads_its_swarm_over_radios_that_fit() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("profiles/sim-25.toml");
    let p = profile::load_file(&path).expect("sim-25 loads");
    assert_eq!(p.drones.len(), 25);
    let budgets = cfswarm::link::budget::budgets(&p);
    assert!(budgets.len() >= 7, "{} radios", budgets.len());
    for b in &budgets {
        assert!(b.drones.len() <= 4, "{:?}", b.drones);
        assert!(b.fits(), "{}", b.describe(p.flight.telemetry_period_ms));
    }
    let delta = p.flight.safety_radius_m;
    let swap = &p.formations[0];
    for (i, d) in p.drones.iter().enumerate() {
        let (s, t) = (d.start_m, swap.targets_m[i]);
        assert!(
            (s[0] + t[0]).abs() < 1e-3 && (s[1] + t[1]).abs() < 1e-3,
            "{}",
            d.name
        );
        for e in &p.drones[i + 1..] {
            let gap = (s[0] - e.start_m[0]).hypot(s[1] - e.start_m[1]);
            assert!(
                gap >= 2.0 * delta - 2e-3,
                "{}–{}: {gap:.3} m",
                d.name,
                e.name
            );
        }
    }
}
