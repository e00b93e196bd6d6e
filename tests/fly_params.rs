//! Firmware parameters in the profile (issue 14): `[firmware_params]` for every drone and a
//! drone's own on top are written at connect through crazyflie-lib and read back from the
//! virtual firmware's TOC; a name the TOC lacks (with its near names) or a value the
//! parameter's type cannot hold fails that drone only, and the others fly.

mod common;

use cfswarm::mission::runner::MissionOptions;
use cfswarm::profile::{self, Profile};
use cfswarm::record::{self, EventKind};

/// sim-3 with `extra` appended to its TOML (no formations: take off, hover, land).
fn sim3_with(extra: &str) -> Profile {
    let text = std::fs::read_to_string(common::profile_path("profiles/sim-3.toml")).unwrap();
    let mut p = profile::load_str(&format!("{text}\n{extra}"), "sim-3 + params", None)
        .unwrap_or_else(|e| panic!("{e}"));
    p.formations.clear();
    p
}

fn fly(profile: Profile, tag: &str) -> (cfswarm::mission::headless::HeadlessOutcome, Vec<String>) {
    let dir = common::temp_dir(tag);
    let mut opts = MissionOptions::from_profile(&profile);
    opts.record = true;
    opts.record_dir = dir.clone();
    let (out, _truth) = common::fly_virtual(profile, opts);
    common::assert_flight_figures(&out.report);
    let rec = out.report.recording.as_ref().unwrap().as_ref().unwrap();
    let log = record::open(&rec.path).expect("the log opens");
    let events = log
        .events()
        .into_iter()
        .filter(|e| e.kind == Some(EventKind::Info) || e.kind == Some(EventKind::Error))
        .map(|e| e.message)
        .collect();
    let _ = std::fs::remove_dir_all(dir);
    (out, events)
}

#[test]
fn profile_parameters_are_written_read_back_and_logged_per_drone() {
    let p =
        sim3_with("[firmware_params]\n\"led.bitmask\" = 5\n[firmware_params.ring]\neffect = 7\n");
    let mut p = p;
    let i = p.drone_index("cf2").unwrap();
    p.drones[i].firmware_params.push(profile::FirmwareParam {
        name: "led.bitmask".into(),
        value: 9.0,
    });
    let (out, events) = fly(p, "params-ok");
    assert!(out.failures.is_empty(), "{:?}", out.failures);
    assert!(out.report.all_down);
    for (name, bitmask) in [("cf1", 5), ("cf2", 9), ("cf3", 5)] {
        let line = events
            .iter()
            .find(|m| m.contains(name) && m.contains("firmware parameters set and read back"))
            .unwrap_or_else(|| panic!("{name}: no parameter event in {events:#?}"));
        assert!(line.contains(&format!("led.bitmask = {bitmask}")), "{line}");
        assert!(line.contains("ring.effect = 7"), "{line}");
    }
}

#[test]
fn an_unknown_or_unfitting_parameter_fails_that_drone_and_the_others_fly() {
    let mut p = sim3_with("");
    let cf2 = p.drone_index("cf2").unwrap();
    p.drones[cf2].firmware_params = vec![profile::FirmwareParam {
        name: "stabilizer.estimatr".into(),
        value: 2.0,
    }];
    let cf3 = p.drone_index("cf3").unwrap();
    p.drones[cf3].firmware_params = vec![profile::FirmwareParam {
        name: "led.bitmask".into(),
        value: 2.5,
    }];
    let (out, _events) = fly(p, "params-bad");
    let failed = &out.report.failed;
    let reason = |n: &str| {
        failed
            .iter()
            .find(|(name, _)| name == n)
            .map(|(_, r)| r.clone())
            .unwrap_or_else(|| panic!("{n} should have failed: {failed:?}"))
    };
    let r2 = reason("cf2");
    assert!(
        r2.contains("`stabilizer.estimatr` is not in this drone's TOC")
            && r2.contains("did you mean `stabilizer.estimator`"),
        "{r2}"
    );
    let r3 = reason("cf3");
    assert!(
        r3.contains("`led.bitmask`: wrote 2.5, reads back 2"),
        "{r3}"
    );
    assert!(!failed.iter().any(|(n, _)| n == "cf1"), "{failed:?}");
    let cf1 = out
        .report
        .outcomes
        .iter()
        .find(|(n, _, _)| n == "cf1")
        .expect("cf1's outcome");
    assert_eq!(cf1.1, "landed", "{:?}", out.report.outcomes);
}

/// `[firmware_logging]` (and a drone's own `firmware_logging`): the variables are logged by
/// the virtual firmware through crazyflie-lib's log blocks, land in `/<drone>/log` with the
/// drone's values, and the review screen's fleet panel shows them; a name the log TOC lacks
/// fails that drone with the near names.
#[test]
fn extra_log_variables_are_recorded_and_shown_in_review() {
    let mut p = sim3_with(
        "[firmware_logging]\nperiod_ms = 50\nvariables = [\"pm.vbat\", \"stateEstimate.z\"]\n",
    );
    let cf1 = p.drone_index("cf1").unwrap();
    p.drones[cf1].log_variables.push("motor.m1".into());
    let cf3 = p.drone_index("cf3").unwrap();
    p.drones[cf3].log_variables.push("pm.vbatt".into());
    let dir = common::temp_dir("log-vars");
    let mut opts = MissionOptions::from_profile(&p);
    opts.record = true;
    opts.record_dir = dir.clone();
    let (out, _truth) = common::fly_virtual(p, opts);
    let failed = &out.report.failed;
    let r3 = &failed
        .iter()
        .find(|(n, _)| n == "cf3")
        .unwrap_or_else(|| panic!("cf3 should have failed: {failed:?}"))
        .1;
    assert!(
        r3.contains("log variable `pm.vbatt` is not in this drone's TOC")
            && r3.contains("`pm.vbat`"),
        "{r3}"
    );
    let rec = out.report.recording.as_ref().unwrap().as_ref().unwrap();
    let log = record::open(&rec.path).expect("the log opens");
    for (drone, names) in [
        ("cf1", vec!["motor.m1", "pm.vbat", "stateEstimate.z"]),
        ("cf2", vec!["pm.vbat", "stateEstimate.z"]),
    ] {
        let samples: Vec<_> = log
            .messages()
            .iter()
            .filter_map(|m| match &m.record {
                record::Record::Vars { drone: d, msg } if d == drone => Some(msg.clone()),
                _ => None,
            })
            .collect();
        // A 50 ms period over a flight of several seconds.
        assert!(samples.len() > 40, "{drone}: {} samples", samples.len());
        let mut seen: Vec<&str> = samples
            .iter()
            .flat_map(|s| s.variables.iter().map(|v| v.name.as_str()))
            .collect();
        seen.sort();
        seen.dedup();
        assert_eq!(seen, names, "{drone}");
        let value = |name: &str| {
            samples
                .iter()
                .flat_map(|s| s.variables.iter())
                .filter(|v| v.name == name)
                .map(|v| v.value)
                .collect::<Vec<f64>>()
        };
        assert!(
            value("pm.vbat").iter().all(|v| (3.0..=4.3).contains(v)),
            "{drone} vbat"
        );
        let z_max = value("stateEstimate.z")
            .into_iter()
            .fold(f64::MIN, f64::max);
        assert!(z_max > 0.4, "{drone} flew: z max {z_max}");
        if drone == "cf1" {
            assert!(
                value("motor.m1").iter().any(|m| *m > 10_000.0),
                "motors ran"
            );
        }
    }
    // The review screen shows the values in the fleet panel mid-flight.
    let player = cfswarm::ui::review::Player::new(log);
    let mid = (player.playback().start_s() + player.playback().end_s()) / 2.0;
    let snap = player.snapshot_at(mid);
    let cf1_view = snap.drones.iter().find(|d| d.name == "cf1").unwrap();
    assert!(
        cf1_view.note.contains("pm.vbat 4.") || cf1_view.note.contains("pm.vbat 3."),
        "{}",
        cf1_view.note
    );
    assert!(
        cf1_view.note.contains("motor.m1 ") && cf1_view.note.contains("stateEstimate.z 0."),
        "{}",
        cf1_view.note
    );
    let _ = std::fs::remove_dir_all(dir);
}
