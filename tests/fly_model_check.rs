//! Issue 15: the model checked live. `profiles/sim-3.toml` flies its swap with one virtual
//! drone 30 % heavier than the profile says (`faults = { mass_scale = 1.3 }`: a payload only
//! the simulator knows of), once on board and once off board. The console's model check
//! (measured state against the mode's closed-loop model: the height loop driven by the
//! references sent, x/y against the plan; and the thrust the controller flies on against
//! the profile's mass, `core::model_check::ThrustCheck`) must warn for that drone — and only
//! for it; the warning and the RMS are in the log (`/events` kind `model`,
//! `/<drone>/prediction`) and in the flight summary; both modes within the 3 s of
//! the take-off. On board the position residual alone took 5.4 s (the firmware's z PIDs
//! take the weight up in their integrator, and the take-off is not judged); the logged
//! `stabilizer.thrust` says it as soon as a window of flight is in. The nominal flights of
//! `tests/fly_swarm.rs` and `tests/fly_yaw.rs` raise none (checked there too).

mod common;

use cfswarm::mission::core::model_check::MASS_TOLERANCE;
use cfswarm::mission::runner::MissionOptions;
use cfswarm::profile::FlightMode;
use cfswarm::record::{self, EventKind, Record};
use cfswarm::sim::FaultConfig;

const HEAVY: &str = "cf2";

fn fly(mode: FlightMode, within_s: f64, tag: &str) {
    let mut profile = common::load("profiles/sim-3.toml");
    profile.formations.truncate(1);
    for d in &mut profile.drones {
        if d.name == HEAVY {
            d.faults = Some(FaultConfig {
                mass_scale: 1.3,
                ..profile.sim.default_faults.clone()
            });
        }
    }
    let dir = common::temp_dir(tag);
    let mut opts = MissionOptions::from_profile(&profile);
    opts.mode = mode;
    opts.record = true;
    opts.record_dir = dir.clone();
    let (out, _truth) = common::fly_virtual(profile, opts);
    let r = &out.report;
    common::assert_flight_figures(r);
    let rec = r
        .recording
        .as_ref()
        .expect("recording on")
        .as_ref()
        .expect("recording finished");
    let log = record::open(&rec.path).expect("the log opens");
    let events = log.events();
    let takeoff_ns = events
        .iter()
        .find(|e| e.kind == Some(EventKind::Takeoff))
        .expect("a take-off")
        .t_ns;
    let warnings: Vec<_> = events
        .iter()
        .filter(|e| e.kind == Some(EventKind::Model) && e.message.contains("no longer"))
        .collect();
    for e in &events {
        if e.kind == Some(EventKind::Model) {
            eprintln!(
                "{mode}: {:.2} s after take-off: {}",
                (e.t_ns as f64 - takeoff_ns as f64) * 1e-9,
                e.message
            );
        }
    }
    let first = warnings
        .iter()
        .find(|e| e.message.starts_with(&format!("{HEAVY}:")))
        .unwrap_or_else(|| panic!("{mode}: no model warning for {HEAVY}"));
    let after_s = (first.t_ns - takeoff_ns) as f64 * 1e-9;
    assert!(
        after_s <= within_s,
        "{mode}: warned {after_s:.2} s after take-off"
    );
    for e in &warnings {
        assert!(
            e.message.starts_with(&format!("{HEAVY}:")),
            "{mode}: a warning for a nominal drone: {}",
            e.message
        );
    }
    // The log's prediction topic and the summary say the same.
    let heavy_warned = log
        .topic(&format!("/{HEAVY}/prediction"))
        .any(|m| matches!(&m.record, Record::Prediction { msg, .. } if msg.warning));
    assert!(heavy_warned, "{mode}: /{HEAVY}/prediction never warns");
    // The mass that flies, from the logged thrust (`/<drone>/prediction`'s `mass_ratio`).
    for d in ["cf1", "cf2", "cf3"] {
        let ratios: Vec<f64> = log
            .topic(&format!("/{d}/prediction"))
            .filter_map(|m| match &m.record {
                Record::Prediction { msg, .. } => msg.mass_ratio,
                _ => None,
            })
            .collect();
        let (lo, hi) = ratios
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), r| {
                (lo.min(*r), hi.max(*r))
            });
        eprintln!(
            "{mode}: {d} mass ratio {lo:.3} … {hi:.3} over {} samples",
            ratios.len()
        );
        assert!(!ratios.is_empty(), "{mode}: {d} logs no mass ratio");
        // The thrust balance finds the mass that flies: the payload's 1.3, and the nominal
        // drones' 1 well inside the tolerance (a third of it: measured within ±1 %).
        let (want, within) = if d == HEAVY {
            (1.3, 0.05)
        } else {
            (1.0, MASS_TOLERANCE / 3.0)
        };
        assert!(
            (lo - want).abs() < within && (hi - want).abs() < within,
            "{mode}: {d} mass ratio {lo:.3} … {hi:.3}, want {want} ± {within}"
        );
    }
    let summary = log.summary();
    for d in &summary.drones {
        let rms = d.model_rms_max_m.expect("model check logged");
        eprintln!(
            "{mode}: {} model RMS max {:.3} m, {} warning(s)",
            d.name, rms, d.model_warnings
        );
        assert_eq!(d.model_warnings > 0, d.name == HEAVY, "{mode}: {}", d.name);
    }
    assert!(summary.to_string().contains("warn"), "{summary}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_hidden_payload_raises_the_model_warning_on_board() {
    fly(FlightMode::Onboard, 3.0, "model-heavy-onboard");
}

#[test]
fn a_hidden_payload_raises_the_model_warning_off_board() {
    fly(FlightMode::Offboard, 3.0, "model-heavy-offboard");
}
