//! Positioning besides the Flow Deck, flown headless through crazyflie-lib on virtual
//! Crazyflies (virtual time, `tests/common`):
//!
//! - `profiles/sim-lighthouse.toml`: Lighthouse decks and two virtual base stations. No
//!   origin is written; the estimate is absolute and does not drift, so the true final error
//!   stays within the tracking error (tighter than the Flow Deck flights' 10 cm).
//! - `profiles/sim-mocap.toml`: markers only; the console forwards a virtual mocap's poses
//!   (true pose + noise) with external pose packets and records them to `/<drone>/mocap`.
//!
//! Each flight gets the Flow Deck flights' checks (`tests/fly_swarm.rs`): every formation
//! target reached, Δ kept (estimated and true), down with the motors off, the MCAP complete.
//! And the failures: base stations not seen, a drone placed on the wrong spot (Lighthouse and
//! mocap) — each fails its drone by name with the reason, and the others fly. And the UDP
//! pose source's datagrams reaching the feed.

mod common;

use cfswarm::mission::headless::HeadlessOutcome;
use cfswarm::mission::runner::MissionOptions;
use cfswarm::profile::{PositioningSystem, Profile};
use cfswarm::record::{self, Record};

/// Load `profiles/NAME` after replacing `from` by `to` in its text (checked to occur once).
fn edited(name: &str, edits: &[(&str, &str)], tag: &str) -> Profile {
    let mut text = std::fs::read_to_string(common::profile_path(name)).expect("profile");
    for (from, to) in edits {
        assert_eq!(text.matches(from).count(), 1, "`{from}` once in {name}");
        text = text.replace(from, to);
    }
    let path = common::temp_dir(tag).join("profile.toml");
    std::fs::write(&path, text).unwrap();
    cfswarm::profile::load_file(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn fly(profile: Profile, tag: &str) -> (HeadlessOutcome, common::TruthLog) {
    let mut opts = MissionOptions::from_profile(&profile);
    opts.record = true;
    opts.record_dir = common::temp_dir(tag);
    common::fly_virtual(profile, opts)
}

/// The Flow Deck flights' checks; returns the log's path.
fn check_flight(
    profile: &Profile,
    out: &HeadlessOutcome,
    truth: &common::TruthLog,
    max_true_error_m: f64,
) -> std::path::PathBuf {
    let report = &out.report;
    assert!(out.failures.is_empty(), "flight failed: {:?}", out.failures);
    let delta = profile.flight.safety_radius_m;
    common::assert_flight_figures(report);
    assert!(
        truth.min_separation_m >= 0.95 * delta,
        "true separation {:.3} m below 0.95 Δ",
        truth.min_separation_m
    );
    for d in &report.summary.drones {
        let goals: Vec<_> = d
            .segments
            .iter()
            .filter(|s| s.source == "formation")
            .collect();
        assert_eq!(goals.len(), profile.formations.len(), "{}", d.name);
        for (k, s) in goals.iter().enumerate() {
            let e = s.final_error_m.expect("state samples in the segment");
            assert!(e <= 0.05, "{} missed formation {k} by {e:.3} m", d.name);
        }
    }
    let (_, last) = truth.samples.last().expect("truth samples");
    for t in last {
        assert!(t.on_ground, "{} is not on the floor", t.name);
        assert_eq!(t.motor_cmd, [0; 4], "{} motors still commanded", t.name);
    }
    let rec = report
        .recording
        .as_ref()
        .expect("recording on")
        .as_ref()
        .expect("recording finished");
    assert_eq!(rec.dropped, 0);
    let log = record::open(&rec.path).expect("the log opens");
    assert!(log.is_complete(), "warnings: {:?}", log.warnings());
    let summary = log.summary();
    let est = summary
        .separation
        .as_ref()
        .expect("separation")
        .min_distance_m;
    let true_min = summary.true_min_separation_m.expect("virtual drones");
    for d in &summary.drones {
        let e = d.worst_true_final_error_m.expect("truth logged");
        eprintln!(
            "{}: true final error {e:.3} m; minimum separation estimated {est:.3} m, true {true_min:.3} m",
            d.name
        );
        assert!(
            e <= max_true_error_m,
            "{}: true final error {e:.3} m",
            d.name
        );
    }
    rec.path.clone()
}

#[test]
fn lighthouse_swarm_flies_the_swap_without_an_origin() {
    let profile = common::load("profiles/sim-lighthouse.toml");
    assert!(
        profile
            .drones
            .iter()
            .all(|d| d.positioning == PositioningSystem::Lighthouse)
    );
    let (out, truth) = fly(profile.clone(), "lighthouse");
    // An absolute estimate: the true error is the tracking error, no drift on top.
    let path = check_flight(&profile, &out, &truth, 0.05);
    let events = record::open(&path).expect("the log opens").events();
    let infos: Vec<_> = events
        .iter()
        .filter(|e| e.message.contains("Lighthouse: 2 base station(s) active"))
        .collect();
    assert_eq!(infos.len(), 3, "{events:?}");
    assert!(
        infos
            .iter()
            .all(|e| e.message.contains("no origin written")),
        "{infos:?}"
    );
}

#[test]
fn mocap_swarm_flies_the_swap_on_forwarded_poses() {
    let profile = common::load("profiles/sim-mocap.toml");
    let (out, truth) = fly(profile.clone(), "mocap");
    let path = check_flight(&profile, &out, &truth, 0.05);

    // The forwarded poses are in the log, one channel per drone, valid against the schema
    // the file carries, at about the forwarding rate.
    let log = record::open(&path).expect("the log opens");
    for d in &profile.drones {
        let topic = format!("/{}/mocap", d.name);
        let poses: Vec<_> = log
            .topic(&topic)
            .filter_map(|m| match &m.record {
                Record::Mocap { drone, msg } if *drone == d.name => Some(msg.clone()),
                _ => None,
            })
            .collect();
        let times: Vec<u64> = log.topic(&topic).map(|m| m.log_time_ns).collect();
        let span_s = (times[times.len() - 1] - times[0]) as f64 * 1e-9;
        let rate = (poses.len() - 1) as f64 / span_s;
        eprintln!(
            "{topic}: {} poses in {span_s:.1} s ({rate:.1} Hz)",
            poses.len()
        );
        assert!(span_s > 20.0, "{topic}: forwarded from bring-up to landing");
        assert!(
            rate > 0.8 * profile.positioning.mocap.rate_hz,
            "{topic}: {rate:.1} Hz"
        );
        assert!(poses.iter().all(|p| p.rigid_body == d.name));
        assert!(
            poses.iter().all(|p| p.orientation.is_some()),
            "external pose"
        );
        assert!(poses.iter().all(|p| p.age_s <= 0.25));
        let schema: serde_json::Value =
            serde_json::from_slice(&record::Kind::Mocap.schema_json()).expect("schema JSON");
        let validator = jsonschema::validator_for(&schema).expect("a valid JSON Schema");
        for m in log.topic(&topic).take(50) {
            let v = m.record.to_value();
            assert!(validator.is_valid(&v), "{topic}: {v}");
        }
    }
}

/// cf2 fails with `reason_has`, by name; cf1 and cf3 fly their formations.
fn check_cf2_failed_others_flew(out: &HeadlessOutcome, reason_has: &str) {
    let report = &out.report;
    assert_eq!(report.failed.len(), 1, "{:?}", report.failed);
    let (name, reason) = &report.failed[0];
    assert_eq!(name, "cf2");
    assert!(reason.contains(reason_has), "reason `{reason}`");
    assert!(report.all_down, "every drone that flew is down");
    for d in report.summary.drones.iter().filter(|d| d.name != "cf2") {
        let goals = d
            .segments
            .iter()
            .filter(|s| s.source == "formation")
            .count();
        assert_eq!(goals, 2, "{} flew its formations", d.name);
    }
}

#[test]
fn lighthouse_without_base_stations_in_view_fails_that_drone() {
    let profile = edited(
        "profiles/sim-lighthouse.toml",
        &[(
            "uri = \"sim://cf2\"",
            "uri = \"sim://cf2\"\nfaults = { lighthouse_lost_at_s = 0.0 }",
        )],
        "lighthouse-unseen",
    );
    let (out, _) = fly(profile, "lighthouse-unseen");
    check_cf2_failed_others_flew(
        &out,
        "no Lighthouse base station seen (lighthouse.status = 0",
    );
}

#[test]
fn a_drone_on_the_wrong_spot_is_refused_by_lighthouse_and_by_mocap() {
    for (name, seen) in [
        ("profiles/sim-lighthouse.toml", "Lighthouse estimate"),
        ("profiles/sim-mocap.toml", "the mocap sees it"),
    ] {
        let profile = edited(
            name,
            &[(
                "uri = \"sim://cf2\"",
                "uri = \"sim://cf2\"\nfaults = { misplaced_m = [0.8, 0.0] }",
            )],
            "misplaced",
        );
        let (out, _) = fly(profile, "misplaced");
        check_cf2_failed_others_flew(&out, "m from its start position");
        let reason = &out.report.failed[0].1;
        assert!(reason.contains(seen), "{reason}");
        let d: f64 = reason
            .strip_prefix("cf2 is ")
            .and_then(|r| r.split(' ').next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("`cf2 is D m …`: {reason}"));
        assert!((d - 0.8).abs() < 0.03, "{reason}");
    }
}

/// cf2 loses its absolute positioning mid-flight — its markers occluded from the mocap
/// (`faults.mocap_lost_at_s`), or its Lighthouse base stations out of sight
/// (`lighthouse_lost_at_s`): the console says so and starts landing cf2 after
/// `positioning.lost_land_s` (its estimate only predicts from then on). With mocap, besides:
/// cf1 and cf3 fly on and reach their formations, Δ kept, every drone down. (The Lighthouse
/// flight's outcome is not asserted: README, Known limits.)
#[test]
fn a_drone_that_loses_its_positioning_in_flight_is_landed_and_the_others_fly_on() {
    for (name, fault, warning, failsafe, outcome) in [
        (
            "profiles/sim-mocap.toml",
            "mocap_lost_at_s",
            "cf2: no mocap pose of rigid body `cf2`",
            "cf2: no motion-capture pose for",
            true,
        ),
        (
            "profiles/sim-lighthouse.toml",
            "lighthouse_lost_at_s",
            "cf2: Lighthouse fix lost (lighthouse.status = 0",
            "cf2: no Lighthouse fix (base stations out of sight) for",
            false,
        ),
    ] {
        check_positioning_lost(name, fault, warning, failsafe, outcome);
    }
}

fn check_positioning_lost(name: &str, fault: &str, warning: &str, failsafe: &str, outcome: bool) {
    let profile = edited(
        name,
        &[(
            "uri = \"sim://cf2\"",
            &format!("uri = \"sim://cf2\"\nfaults = {{ {fault} = 9.0 }}"),
        )],
        "positioning-lost",
    );
    let delta = profile.flight.safety_radius_m;
    let lost_land_s = profile.positioning.lost_land_s;
    let (out, truth) = fly(profile.clone(), "positioning-lost");
    let report = &out.report;
    let rec = report
        .recording
        .as_ref()
        .expect("recording on")
        .as_ref()
        .expect("recording finished");
    let log = record::open(&rec.path).expect("the log opens");
    let t0 = log.start_ns().unwrap_or(0);
    let at = |needle: &str| -> Vec<f64> {
        log.events()
            .into_iter()
            .filter(|e| e.message.contains(needle))
            .map(|e| (e.t_ns - t0) as f64 * 1e-9)
            .collect()
    };
    let lost = at(warning);
    let landing = at(failsafe);
    assert_eq!(lost.len(), 1, "{name}: the warning once");
    assert_eq!(landing.len(), 1, "{name}: one failsafe landing");
    println!(
        "{name}: cf2's positioning lost at {:.2} s (warning), landing at {:.2} s",
        lost[0], landing[0]
    );
    // Mocap warns `stale_ms` after the last pose, Lighthouse within a watch period (0.2 s).
    let waited_s = landing[0] - lost[0];
    assert!(
        waited_s >= lost_land_s - 0.3 && waited_s <= lost_land_s + 0.1,
        "{name}: landed {waited_s:.2} s after the warning (lost_land_s {lost_land_s} s)"
    );
    assert!(
        lost[0] > 8.9 && lost[0] < 9.6,
        "{name}: lost at {:.2} s",
        lost[0]
    );
    if !outcome {
        println!("{name}: outcome not asserted: {:?}", out.failures);
        return;
    }
    assert!(out.failures.is_empty(), "{name}: {:?}", out.failures);
    assert!(report.all_down, "{name}");
    common::assert_flight_figures(report);
    assert!(
        truth.min_separation_m >= 0.95 * delta,
        "{name}: true separation {:.3} m",
        truth.min_separation_m
    );
    assert_eq!(at("cf2: landed").len(), 1, "{name}: cf2 confirmed down");
    for d in ["cf1", "cf3"] {
        assert!(
            at(&format!("{d}: no motion-capture")).is_empty()
                && at(&format!("{d}: no Lighthouse fix")).is_empty(),
            "{name}: only cf2 lost it"
        );
    }
    for d in report.summary.drones.iter().filter(|d| d.name != "cf2") {
        let goals = d
            .segments
            .iter()
            .filter(|s| s.source == "formation")
            .count();
        assert_eq!(goals, 2, "{name}: {} flew its formations", d.name);
        assert!(
            d.targets_reached >= 1,
            "{name}: {}: {:?}",
            d.name,
            d.segments
        );
    }
    // Every drone truly on the floor, motors off.
    let (_, last) = truth.samples.last().expect("truth");
    for t in last {
        assert!(
            t.on_ground && t.motor_cmd == [0; 4],
            "{name}: {}: {:?}",
            t.name,
            t.position_m
        );
    }
}

/// The UDP source: a datagram in the documented format reaches the feed, by rigid body; a
/// malformed one is skipped without touching it.
#[test]
fn udp_pose_datagrams_reach_the_feed() {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let mut profile = common::load("profiles/sim-mocap.toml");
        profile.positioning.mocap.source = cfswarm::profile::MocapSource::Udp;
        profile.positioning.mocap.listen = Some("127.0.0.1:0".into());
        let sim = cfswarm::mission::simfleet::SimFleet::default();
        let feed = cfswarm::mission::mocap::PoseFeed::start(&profile, &sim)
            .await
            .expect("mocap drones: a feed");
        assert_eq!(feed.error(), None);
        let addr = feed.local_addr().expect("bound");
        let tx = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
        tx.send_to(b"{\"bodies\": [{\"name\": \"cf1\"}]}", addr)
            .await
            .unwrap();
        tx.send_to(
            br#"{"bodies": [{"name": "cf1", "position_m": [0.1, 0.8, 0.02], "quat_xyzw": [0, 0, 0, 1]},
                            {"name": "cf3", "position_m": [0.7, -0.4, 0.0]}]}"#,
            addr,
        )
        .await
        .unwrap();
        let mut got = None;
        for _ in 0..100 {
            if let (Some(a), Some(b)) = (feed.fresh("cf1"), feed.fresh("cf3")) {
                got = Some((a, b));
                break;
            }
            tokio::time::sleep(std::time::Duration::from_millis(10)).await;
        }
        let (cf1, cf3) = got.expect("both bodies arrive");
        assert_eq!(cf1.position_m, [0.1, 0.8, 0.02]);
        assert_eq!(cf1.quat_xyzw, Some([0.0, 0.0, 0.0, 1.0]));
        assert_eq!(cf3.quat_xyzw, None, "position only");
        assert!(feed.fresh("cf2").is_none(), "never sent");
    });
}
