//! Headless swarm flights of `profiles/sim-3.toml` through crazyflie-lib on virtual
//! Crazyflies with sensor noise on: take off, swap the three drones across the arena (all
//! paths cross the centre), fly home, land — with the centralised MPC and with the
//! decentralised ADMM on-board, and with the centralised MPC off-board (host LQR tracking the
//! plan's states, their tilt rate fed forward; and, `[mpc] offboard_loop_model`, planned with
//! the off-board loop's own model and flown by its velocity inputs). Checks the separation
//! (estimated and true), that every drone reached every formation target, that every drone
//! is down with its motors off, that the MCAP log reads back with the same figures the
//! flight printed, and that off board (tracking, and on the loop model) keeps the on-board
//! margin to Δ within 5 mm on the estimate (issue 15).

mod common;

use cfswarm::mission::runner::MissionOptions;
use cfswarm::plan::SolverKind;
use cfswarm::profile::FlightMode;
use cfswarm::record;

/// The minimum separations a flight kept: (estimated, true), m.
type Margins = (f64, f64);

fn fly_sim3(solver: SolverKind, tag: &str) -> Margins {
    fly_sim3_in(FlightMode::Onboard, solver, false, tag)
}

fn fly_sim3_in(mode: FlightMode, solver: SolverKind, loop_model: bool, tag: &str) -> Margins {
    let mut profile = common::load("profiles/sim-3.toml");
    profile.mpc.offboard_loop_model = loop_model;
    assert!(
        profile.sim.noise.position_std_m > 0.0,
        "the flight must be noisy"
    );
    let delta = profile.flight.safety_radius_m;
    let formations = profile.formations.clone();
    let dir = common::temp_dir(tag);
    let mut opts = MissionOptions::from_profile(&profile);
    opts.mode = mode;
    opts.solver = solver;
    opts.record = true;
    opts.record_dir = dir.clone();
    let (out, truth) = common::fly_virtual(profile, opts);
    let report = &out.report;
    assert!(out.failures.is_empty(), "flight failed: {:?}", out.failures);

    // Separation: the console's estimate-based minimum keeps Δ, the simulator's truth 0.95 Δ;
    // and the planner's budget figures.
    let (_, _, _, est_min) = report.min_separation.clone().expect("three drones flew");
    common::assert_flight_figures(report);
    assert!(
        truth.min_separation_m >= 0.95 * delta,
        "true separation {:.3} m below 0.95 Δ",
        truth.min_separation_m
    );

    // Every drone reached every formation target within 5 cm.
    for d in &report.summary.drones {
        let goals: Vec<_> = d
            .segments
            .iter()
            .filter(|s| s.source == "formation")
            .collect();
        assert_eq!(goals.len(), formations.len(), "{}: {goals:?}", d.name);
        for (k, s) in goals.iter().enumerate() {
            let e = s.final_error_m.expect("state samples in the segment");
            assert!(
                e <= 0.05,
                "{} missed formation {k} target {:?} by {e:.3} m",
                d.name,
                s.target_m
            );
        }
    }

    // Down at the end: on the floor, motors off (true state).
    let (_, last) = truth.samples.last().expect("truth samples");
    for t in last {
        assert!(
            t.on_ground,
            "{} is not on the floor: {:?}",
            t.name, t.position_m
        );
        assert_eq!(t.motor_cmd, [0; 4], "{} motors still commanded", t.name);
    }

    // The log: the review summary reads back the figures the flight printed.
    let rec = report
        .recording
        .as_ref()
        .expect("recording on")
        .as_ref()
        .expect("recording finished");
    assert_eq!(rec.dropped, 0);
    let log = record::open(&rec.path).expect("the log opens");
    assert!(log.is_complete(), "warnings: {:?}", log.warnings());
    let from_file = log.summary();
    let live = &report.summary;
    let (sf, sl) = (
        from_file.separation.as_ref().unwrap(),
        live.separation.as_ref().unwrap(),
    );
    assert_eq!(sf.min_distance_m, sl.min_distance_m);
    assert_eq!(
        (sf.a.as_str(), sf.b.as_str()),
        (sl.a.as_str(), sl.b.as_str())
    );
    assert!(
        (sl.min_distance_m - est_min).abs() < 1e-9,
        "printed minimum = logged minimum"
    );
    for (f, l) in from_file.drones.iter().zip(&live.drones) {
        assert_eq!(f.worst_final_error_m, l.worst_final_error_m, "{}", l.name);
        assert_eq!(f.settled_rms_m, l.settled_rms_m, "{}", l.name);
        assert_eq!(f.path_length_m, l.path_length_m, "{}", l.name);
    }
    // The true figures are in the log's summary too.
    let true_min = from_file.true_min_separation_m.expect("virtual drones");
    assert!(
        (true_min - truth.min_separation_m).abs() < 0.02,
        "logged true minimum {true_min:.3} m, sampled {:.3} m",
        truth.min_separation_m
    );
    for d in &from_file.drones {
        // The true error adds the estimate's drift since the origin was set (the Flow deck
        // model's random walk), which no controller on the estimate can see.
        let e = d.worst_true_final_error_m.expect("truth logged");
        assert!(e <= 0.1, "{}: true final error {e:.3} m", d.name);
        // The live model check: a nominal drone's model describes it all flight.
        eprintln!(
            "{mode}: {} model RMS max {:?} m, true final error {e:.3} m",
            d.name, d.model_rms_max_m
        );
        assert!(
            d.model_rms_max_m.is_some(),
            "{}: no model check logged",
            d.name
        );
        assert_eq!(
            d.model_warnings, 0,
            "{}: model warning in a nominal flight",
            d.name
        );
    }
    let _ = std::fs::remove_dir_all(dir);
    (est_min, truth.min_separation_m)
}

/// On board; off board tracking the plan's states; off board on the loop's own model.
#[test]
fn sim3_swap_centralised_onboard_and_offboard() {
    let on = fly_sim3(SolverKind::Centralised, "sim3-central");
    let track = fly_sim3_in(
        FlightMode::Offboard,
        SolverKind::Centralised,
        false,
        "sim3-offboard",
    );
    let looped = fly_sim3_in(
        FlightMode::Offboard,
        SolverKind::Centralised,
        true,
        "sim3-offboard-loop",
    );
    eprintln!(
        "sim-3 minimum separation, estimated / true: on-board {:.3} / {:.3} m, off-board tracking {:.3} / {:.3} m, off-board loop model {:.3} / {:.3} m",
        on.0, on.1, track.0, track.1, looped.0, looped.1
    );
    // Issue 15: off board (the default, tracking the plan) keeps the on-board margin to Δ
    // within 5 mm on the estimate (the true one ≥ 0.95 Δ is asserted per flight); the
    // opt-in loop model too.
    for (name, m) in [("tracking", track), ("loop model", looped)] {
        assert!(
            m.0 >= on.0 - 0.005,
            "off board ({name}) {:.3} m against on board {:.3} m",
            m.0,
            on.0
        );
    }
}

#[test]
fn sim3_swap_distributed_onboard() {
    let _ = fly_sim3(SolverKind::Distributed, "sim3-admm");
}
