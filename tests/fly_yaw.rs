//! Issue 15: drones that start facing any direction fly as well as drones facing +x. Three
//! virtual Crazyflies of `profiles/sim-3.toml` start at yaw π (−π off board), π/2 and 0 and
//! swap across the arena, once on board (world-frame velocity references rotated into the
//! hover setpoint's body frame by the estimated yaw) and once off board (the host LQR's
//! errors rotated into the heading frame, its yaw error wrapped): every target reached
//! within 5 cm, Δ kept on the estimates (0.95 Δ on the truth), and no motor ever saturated
//! (the motor commands logged in `/<drone>/truth`).

mod common;

use cfswarm::mission::runner::MissionOptions;
use cfswarm::profile::FlightMode;
use cfswarm::record::{self, Record};
use std::f64::consts::{FRAC_PI_2, PI};

fn fly(mode: FlightMode, yaws: [f64; 3], tag: &str) {
    let mut profile = common::load("profiles/sim-3.toml");
    // The swap (every path through the centre) is the test; the way home is the same again.
    profile.formations.truncate(1);
    for (d, yaw) in profile.drones.iter_mut().zip(yaws) {
        d.start_yaw_rad = yaw;
    }
    let delta = profile.flight.safety_radius_m;
    let dir = common::temp_dir(tag);
    let mut opts = MissionOptions::from_profile(&profile);
    opts.mode = mode;
    opts.record = true;
    opts.record_dir = dir.clone();
    let (out, truth) = common::fly_virtual(profile, opts);
    let r = &out.report;
    assert!(out.failures.is_empty(), "{mode}: {:?}", out.failures);
    common::assert_flight_figures(r);
    assert!(
        truth.min_separation_m >= 0.95 * delta,
        "{mode}: true separation {:.3} m",
        truth.min_separation_m
    );
    for d in &r.summary.drones {
        let goal = d.segments.iter().find(|s| s.source == "formation");
        let e = goal
            .and_then(|s| s.final_error_m)
            .expect("a formation segment");
        assert!(
            e <= 0.05,
            "{mode}: {} missed its target by {e:.3} m",
            d.name
        );
        // The truth adds the estimate's drift since the origin (Flow deck random walk).
        let t = d.worst_true_final_error_m.expect("truth");
        eprintln!("{mode}: {} final error {e:.3} m (true {t:.3} m)", d.name);
        assert!(t <= 0.1, "{mode}: {} truly missed it by {t:.3} m", d.name);
    }
    // The headings held: each drone still faces where it started (wrapped difference).
    let (_, last) = truth.samples.last().expect("truth samples");
    for (t, yaw) in last.iter().zip(yaws) {
        let d = (t.rpy_rad[2] - yaw + PI).rem_euclid(2.0 * PI) - PI;
        assert!(
            d.abs() < 0.1,
            "{mode}: {} ends at yaw {:.3}",
            t.name,
            t.rpy_rad[2]
        );
    }
    let rec = r
        .recording
        .as_ref()
        .expect("recording on")
        .as_ref()
        .expect("recording finished");
    let log = record::open(&rec.path).expect("the log opens");
    let mut samples = 0;
    for m in log.messages() {
        if let Record::Truth { drone, msg } = &m.record {
            samples += 1;
            assert!(
                msg.motor_cmd.iter().all(|c| *c < u16::MAX),
                "{mode}: {drone} saturated a motor: {:?}",
                msg.motor_cmd
            );
        }
    }
    assert!(samples > 1000, "{mode}: {samples} truth samples logged");
    for d in &log.summary().drones {
        assert_eq!(d.model_warnings, 0, "{mode}: {}: model warning", d.name);
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn drones_facing_any_direction_fly_on_board() {
    fly(FlightMode::Onboard, [PI, FRAC_PI_2, 0.0], "yaw-onboard");
}

#[test]
fn drones_facing_any_direction_fly_off_board() {
    fly(FlightMode::Offboard, [-PI, FRAC_PI_2, 0.0], "yaw-offboard");
}
