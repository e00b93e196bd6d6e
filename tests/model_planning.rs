//! The reduced planning model (6.9)–(6.11): its error against the full on-board model (4.9),
//! measured here from the 16-state model directly, is small and much smaller than plain
//! truncation; statics, signs, discretisation and the state mapping are right; the planner's
//! DARE (6.31) solves on it.

use cfswarm::model::planning::idx as p;
use cfswarm::model::{
    PlanningModel, StateSpace, c2d, dare, onboard_model, planning_model, rms_difference, simulate,
    step_response,
};
use cfswarm::vehicle::{FirmwareGains, VehicleParams};
use nalgebra::{DMatrix, DVector};

const DT: f64 = 0.005;

fn model() -> PlanningModel {
    planning_model(&VehicleParams::default(), &FirmwareGains::default(), 0.1).unwrap()
}

/// RMS [position, velocity, tilt] error of `reduced` (states `rows`) against the full model's
/// states `full_rows` for a 1 m/s step on full input `full_in` / reduced input `red_in`.
fn step_errors(
    reduced: &StateSpace,
    rows: [usize; 3],
    red_in: usize,
    full_rows: [usize; 3],
    full_in: usize,
    seconds: f64,
) -> [f64; 3] {
    let full = onboard_model(&VehicleParams::default(), &FirmwareGains::default());
    let n = (seconds / DT).round() as usize;
    let yf = step_response(&full.discretise(DT).unwrap(), full_in, 1.0, n).unwrap();
    let yr = step_response(&reduced.discretise(DT).unwrap(), red_in, 1.0, n).unwrap();
    [0, 1, 2].map(|k| rms_difference(&yf, &yr, full_rows[k], rows[k], n + 1))
}

#[test]
fn reduction_error_against_the_16_state_model_is_small_and_beats_truncation() {
    let pm = model();
    let cont = pm.continuous();
    // Plain truncation: keep [x, y, vx, vy, pitch, roll] rows/cols of (4.9), drop the rest.
    let full = onboard_model(&VehicleParams::default(), &FirmwareGains::default());
    let keep = [0usize, 1, 3, 4, 7, 6];
    let trunc = StateSpace {
        a: DMatrix::from_fn(6, 6, |i, j| full.a[(keep[i], keep[j])]),
        b: DMatrix::from_fn(6, 2, |i, j| full.b[(keep[i], 1 + j)]),
        c: DMatrix::identity(6, 6),
        states: vec![],
        inputs: vec![],
        outputs: vec![],
    };
    let x_rows = [p::X, p::VX, p::PITCH];
    let y_rows = [p::Y, p::VY, p::ROLL];
    for (axis, rows, red_in, full_rows, full_in) in [
        ("x", x_rows, p::U_VX, [0, 3, 7], 1),
        ("y", y_rows, p::U_VY, [1, 4, 6], 2),
    ] {
        for seconds in [1.0, 3.0] {
            let e = step_errors(&cont, rows, red_in, full_rows, full_in, seconds);
            let t = step_errors(&trunc, rows, red_in, full_rows, full_in, seconds);
            println!(
                "axis {axis}, {seconds} s, 1 m/s step: reduced RMS pos {:.2} mm, vel {:.2} mm/s, tilt {:.3} mrad; \
                 truncation pos {:.2} mm, vel {:.2} mm/s, tilt {:.3} mrad",
                e[0] * 1e3,
                e[1] * 1e3,
                e[2] * 1e3,
                t[0] * 1e3,
                t[1] * 1e3,
                t[2] * 1e3
            );
            let bound = if seconds < 2.0 { 1e-3 } else { 5e-3 };
            assert!(
                e[0] < bound && e[1] < bound && e[2] < 1e-3,
                "{axis} {seconds} s: {e:?}"
            );
            assert!(
                e[0] * 5.0 < t[0],
                "{axis} {seconds} s: reduction {e:?} vs truncation {t:?}"
            );
            // The error the model reports about itself is the error measured here.
            let r = &pm.reduction[if axis == "x" { 0 } else { 1 }];
            let own = if seconds < 2.0 { r.rms_1s } else { r.rms_3s };
            for k in 0..3 {
                assert!((own[k] - e[k]).abs() < 1e-9, "{axis}: {own:?} vs {e:?}");
            }
        }
    }
}

#[test]
fn kept_poles_are_the_full_models_complex_pair_and_statics_are_exact() {
    let pm = model();
    let r = &pm.reduction[0];
    assert_eq!(r.kept_poles.len(), 2);
    assert!(r.kept_poles[0].im.abs() > 1.0 && (r.kept_poles[0].re + 2.73).abs() < 0.05);
    assert_eq!(r.dropped_poles.len(), 2);
    // Constant 0.5 m/s (x) and −0.3 m/s (y) references for 30 s: velocity → reference, tilt → 0.
    let u = DVector::from_row_slice(&[0.5, -0.3]);
    let xs = simulate(&pm, &DVector::zeros(6), &vec![u; 300]).unwrap();
    let last = xs.last().unwrap();
    assert!((last[p::VX] - 0.5).abs() < 1e-9 && (last[p::VY] + 0.3).abs() < 1e-9);
    assert!(last[p::PITCH].abs() < 1e-9 && last[p::ROLL].abs() < 1e-9);
    // Signs on the way: +vx reference pitches nose down (+), +vy reference rolls left (−).
    let xs = simulate(
        &pm,
        &DVector::zeros(6),
        &[DVector::from_row_slice(&[1.0, 1.0])],
    )
    .unwrap();
    assert!(xs[1][p::PITCH] > 0.0 && xs[1][p::ROLL] < 0.0);
}

#[test]
fn discretisation_and_shapes_are_consistent() {
    let pm = model();
    assert_eq!(
        (pm.a_d.shape(), pm.b_d.shape(), pm.c.shape()),
        ((6, 6), (6, 2), (6, 6))
    );
    let (ad, bd) = c2d(&pm.a_c, &pm.b_c, pm.t_s).unwrap();
    assert!((ad - &pm.a_d).norm() < 1e-15 && (bd - &pm.b_d).norm() < 1e-15);
    // x and y do not couple.
    for (i, j) in [
        (p::X, p::Y),
        (p::VX, p::VY),
        (p::PITCH, p::ROLL),
        (p::VX, p::ROLL),
    ] {
        assert_eq!(pm.a_d[(i, j)], 0.0);
        assert_eq!(pm.a_d[(j, i)], 0.0);
    }
    assert_eq!(PlanningModel::POSITION, [0, 1]);
    assert_eq!(PlanningModel::VELOCITY, [2, 3]);
    assert!(planning_model(&VehicleParams::default(), &FirmwareGains::default(), 0.0).is_err());
}

#[test]
fn measured_state_maps_tilt_into_the_world_frame() {
    let s =
        PlanningModel::state_from_measurement([1.0, 2.0, 0.5], [0.1, -0.2, 0.0], 0.0, 0.05, 0.0);
    assert_eq!(s.as_slice(), &[1.0, 2.0, 0.1, -0.2, 0.05, 0.0]);
    // Facing +y (yaw 90°), nose-down pitch accelerates +y: world roll must be negative.
    let s = PlanningModel::state_from_measurement(
        [0.0; 3],
        [0.0; 3],
        0.0,
        0.05,
        std::f64::consts::FRAC_PI_2,
    );
    assert!(s[p::PITCH].abs() < 1e-12 && (s[p::ROLL] + 0.05).abs() < 1e-12);
}

#[test]
fn the_planner_terminal_cost_solves_on_the_planning_model() {
    let pm = model();
    // Seed §6.4.2 weights: 10 on position, 15 on velocity, 13 on inputs; tilt unweighted.
    let q = DMatrix::from_diagonal(&DVector::from_row_slice(&[
        10.0, 10.0, 15.0, 15.0, 0.0, 0.0,
    ]));
    let r = DMatrix::identity(2, 2) * 13.0;
    let s = dare(&pm.a_d, &pm.b_d, &q, &r).unwrap();
    assert!(s.residual < 1e-9);
    println!(
        "planning DARE: {} iterations, residual {:.2e}, K =\n{}",
        s.iterations, s.residual, s.k
    );
}
