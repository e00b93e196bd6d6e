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
