//! An off-board flight of one virtual drone through the console's mission (headless, virtual
//! time, noise on): take off on the host LQI in rate mode, hover, step the target 0.6 m in +x
//! and then in −y through the live MPC (the LQR tracks the planned positions), land. The
//! firmware's rate mode is switched on for the flight and restored afterwards.

mod common;

use cfswarm::mission::runner::MissionOptions;
use cfswarm::profile::{self, FlightMode};

const PROFILE: &str = r#"
name = "offboard-step"
mode = "offboard"

[flight]
height_m = 0.5

[[drone]]
name = "cf1"
uri = "sim://cf1"
start = [0.0, 0.0]

[[formation]]
name = "step-x"
hold_s = 6.0
targets = { cf1 = [0.6, 0.0] }

[[formation]]
name = "step-y"
hold_s = 6.0
targets = { cf1 = [0.6, -0.6] }
"#;

#[test]
fn offboard_hover_and_steps_through_the_mission() {
    let p = profile::load_str(PROFILE, "offboard-step.toml", None).unwrap();
    let mut opts = MissionOptions::from_profile(&p);
    assert_eq!(opts.mode, FlightMode::Offboard);
    opts.record = false;
    let (out, truth) = common::fly_virtual(p, opts);
    assert!(out.failures.is_empty(), "{:?}", out.failures);
    common::assert_flight_figures(&out.report);
    let d = &out.report.summary.drones[0];
    let goals: Vec<_> = d
        .segments
        .iter()
        .filter(|s| s.source == "formation")
        .collect();
    assert_eq!(goals.len(), 2);
    for s in &goals {
        let e = s.final_error_m.unwrap();
        assert!(e <= 0.05, "target {:?} missed by {e:.3} m", s.target_m);
    }
    // Moved the right way: +x first, then −y (true positions at the end of each hold).
    let at = |t: f64| {
        truth
            .samples
            .iter()
            .find(|(ts, _)| *ts >= t)
            .map(|(_, s)| s[0].position_m)
            .unwrap()
    };
    let x_end = at(goals[0].end_s - 0.1);
    let y_end = at(goals[1].end_s - 0.1);
    assert!(x_end[0] > 0.5 && x_end[1].abs() < 0.1, "{x_end:?}");
    assert!(y_end[1] < -0.5 && y_end[0] > 0.5, "{y_end:?}");
    // The hover height held by the host controller.
    assert!((x_end[2] - 0.5).abs() < 0.05, "{x_end:?}");
    let (_, last) = truth.samples.last().unwrap();
    assert!(
        last[0].on_ground && last[0].motor_cmd == [0; 4],
        "landed: {:?}",
        last[0]
    );
}
