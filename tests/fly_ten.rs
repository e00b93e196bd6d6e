//! Ten virtual Crazyflies in real time (the planner's deadlines are wall-clock deadlines):
//! `profiles/sim-10.toml` takes off, swaps across the 1.4 m circle (every path crosses the
//! centre, the centralised MPC's hardest case) and lands, with the 10 Hz planner on the
//! console's mission loop. No planner deadline may be missed; every drone reaches its target
//! and lands; the swarm keeps 0.95 Δ (true positions, sensor noise on).

mod common;

use cfswarm::mission::runner::MissionOptions;
use cfswarm::plan::SolverKind;

#[test]
fn ten_drones_swap_across_the_circle_at_10_hz_without_missed_deadlines() {
    let mut profile = common::load("profiles/sim-10.toml");
    assert_eq!(profile.drones.len(), 10);
    assert!(profile.sim.noise.position_std_m > 0.0);
    // The swap alone, held long enough to arrive and settle (the crossing takes about 7 s).
    profile.formations.truncate(1);
    profile.formations[0].hold_s = 12.0;
    let delta = profile.flight.safety_radius_m;
    let mut opts = MissionOptions::from_profile(&profile);
    assert_eq!(opts.solver, SolverKind::Centralised);
    opts.record = false;
    let (out, truth) = common::fly_real_time(profile, opts);
    let r = &out.report;
    eprintln!(
        "planner: {} calls, p50 {:.2} ms, p99 {:.2} ms, {} missed; min separation {:?}, true {:.3} m",
        r.planner_calls,
        r.planner_p50_ms,
        r.planner_p99_ms,
        r.deadline_misses,
        r.min_separation,
        truth.min_separation_m
    );
    // The planner ran at 10 Hz through the formation (12 s hold → about 120 calls).
    assert!(r.planner_calls >= 110, "{} planner calls", r.planner_calls);
    common::assert_flight_figures(r);
    assert!(r.failed.is_empty(), "{:?}", r.failed);
    let errors: Vec<(String, f64)> = r
        .summary
        .drones
        .iter()
        .map(|d| {
            let goal = d
                .segments
                .iter()
                .find(|s| s.source == "formation")
                .expect("a formation segment");
            (
                d.name.clone(),
                goal.final_error_m.expect("states in the segment"),
            )
        })
        .collect();
    assert!(
        errors.iter().all(|(_, e)| *e <= 0.05),
        "final errors to the targets (m): {errors:?}"
    );
    assert!(
        truth.min_separation_m >= 0.95 * delta,
        "true separation {:.3} m < 0.95 Δ",
        truth.min_separation_m
    );
    assert!(r.all_down);
    let (_, last) = truth.samples.last().expect("truth samples");
    for t in last {
        assert!(t.on_ground && t.motor_cmd == [0; 4], "{} not down", t.name);
    }
}

/// The same swap flown by the ADMM (`distributed`, with its default corridor guard), on
/// virtual time: before the guard its agents either held for want of a collision-free
/// consensus or, flying the last plan's continuation, lost Δ (0.223 m in a sim-10 flight).
/// Every drone reaches its target and lands; the estimates keep Δ and the true positions
/// 0.95 Δ.
#[test]
fn ten_drones_swap_across_the_circle_with_the_guarded_admm() {
    let mut profile = common::load("profiles/sim-10.toml");
    profile.formations.truncate(1);
    profile.formations[0].hold_s = 14.0;
    let delta = profile.flight.safety_radius_m;
    let mut opts = MissionOptions::from_profile(&profile);
    opts.solver = SolverKind::Distributed;
    opts.record = false;
    let (out, truth) = common::fly_virtual(profile, opts);
    let r = &out.report;
    eprintln!(
        "ADMM: {} calls, min separation {:?}, true {:.3} m",
        r.planner_calls, r.min_separation, truth.min_separation_m
    );
    assert!(r.failed.is_empty(), "{:?}", r.failed);
    let (_, a, b, d) = r.min_separation.clone().expect("pairs");
    assert!(d >= delta, "{a}–{b} came {d:.3} m close, Δ = {delta} m");
    assert!(
        truth.min_separation_m >= 0.95 * delta,
        "true separation {:.3} m < 0.95 Δ",
        truth.min_separation_m
    );
    for d in &r.summary.drones {
        let goal = d
            .segments
            .iter()
            .find(|s| s.source == "formation")
            .expect("a formation segment");
        let e = goal.final_error_m.expect("states in the segment");
        assert!(e <= 0.05, "{} ends {e:.3} m from its target", d.name);
    }
    assert!(r.all_down);
}
