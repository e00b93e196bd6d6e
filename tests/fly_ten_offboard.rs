//! Ten virtual Crazyflies off board (issue 15): `profiles/sim-10.toml` with cf6–cf10 on a
//! second virtual radio (`?radio=1`: one radio cannot carry ten off-board streams) flies its
//! mission on simulated time (`--fast`) on board, off board tracking the plan (the default)
//! and off board on the loop's own model (`[mpc] offboard_loop_model`). Both off-board
//! settings keep the on-board margin to Δ within 5 mm on the estimate and 0.95 Δ on the truth.
//! (On board's own true minimum is printed, not asserted: with this seed the Flow-deck drift
//! of ten drones takes it to about 0.95 Δ — README, Known limits.)

mod common;

use cfswarm::mission::runner::MissionOptions;
use cfswarm::plan::SolverKind;
use cfswarm::profile::{self, FlightMode};

/// Fly the two-radio sim-10 in `mode`; (estimated, true) minimum separation, m.
fn fly(mode: FlightMode, loop_model: bool, tag: &str) -> (f64, f64) {
    let text = std::fs::read_to_string(common::profile_path("profiles/sim-10.toml")).unwrap();
    let mut text = text;
    for n in 6..=10 {
        text = text.replace(
            &format!("uri = \"sim://cf{n}\""),
            &format!("uri = \"sim://cf{n}?radio=1\""),
        );
    }
    assert_eq!(text.matches("?radio=1").count(), 5);
    let dir = common::temp_dir(tag);
    let path = dir.join("sim-10-two-radios.toml");
    std::fs::write(&path, text).unwrap();
    let mut profile = profile::load_file(&path).expect("profile loads");
    profile.mpc.offboard_loop_model = loop_model;
    let mut opts = MissionOptions::from_profile(&profile);
    opts.mode = mode;
    assert_eq!(opts.solver, SolverKind::Centralised);
    opts.record = false;
    let (out, truth) = common::fly_virtual(profile, opts);
    let r = &out.report;
    assert!(
        out.failures.is_empty(),
        "{mode}: flight failed: {:?}",
        out.failures
    );
    assert!(r.all_down, "{mode}: not all down");
    let (_, _, _, est) = r.min_separation.clone().expect("ten drones flew");
    let _ = std::fs::remove_dir_all(dir);
    (est, truth.min_separation_m)
}

#[test]
fn ten_drones_off_board_keep_the_on_board_margin() {
    let delta = common::load("profiles/sim-10.toml").flight.safety_radius_m;
    let on = fly(FlightMode::Onboard, false, "ten-onboard");
    let track = fly(FlightMode::Offboard, false, "ten-offboard");
    let looped = fly(FlightMode::Offboard, true, "ten-offboard-loop");
    eprintln!(
        "sim-10 (two radios) minimum separation, estimated / true: on-board {:.3} / {:.3} m, off-board tracking {:.3} / {:.3} m, off-board loop model {:.3} / {:.3} m",
        on.0, on.1, track.0, track.1, looped.0, looped.1
    );
    for (name, m) in [("tracking", track), ("loop model", looped)] {
        assert!(
            m.0 >= on.0 - 0.005,
            "off board ({name}) {:.3} m against on board {:.3} m",
            m.0,
            on.0
        );
        assert!(
            m.1 >= 0.95 * delta,
            "off board ({name}) true minimum {:.3} m below 0.95 Δ",
            m.1
        );
    }
}
