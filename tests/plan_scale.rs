//! Generated scenarios (rings through the centre, seeded random crossings) flown in receding
//! horizon on the planning model by the planners the issue scales up: every call usable, the
//! flown separation kept (recomputed from the positions), every agent at its target. Speed is
//! the benchmark's business (`cargo bench --bench planner`), not these tests'.

use cfswarm::plan::{OfflineOptions, OfflineReport, Scenario, SolverKind, run_offline};

fn fly(spec: &str, solver: SolverKind, steps: usize) -> OfflineReport {
    let s = Scenario::generated(spec, None).expect("generates");
    run_offline(
        &s,
        &OfflineOptions {
            solver: Some(solver),
            horizon: None,
            mpc_steps: Some(steps),
        },
    )
    .expect("runs")
}

/// The flown positions' closest pair, recomputed.
fn closest(r: &OfflineReport) -> f64 {
    let mut best = f64::INFINITY;
    for (i, a) in r.agents.iter().enumerate() {
        for b in &r.agents[i + 1..] {
            for (p, q) in a.positions_m.iter().zip(&b.positions_m) {
                best = best.min((p[0] - q[0]).hypot(p[1] - q[1]));
            }
        }
    }
    best
}

fn check(spec: &str, r: &OfflineReport) {
    println!(
        "{spec} {}: {:?}, closest {:.4} m, worst final {:.3} m",
        r.solver,
        r.statuses,
        closest(r),
        r.agents
            .iter()
            .map(|a| a.final_distance_m)
            .fold(0.0, f64::max)
    );
    assert_eq!(r.usable_calls, r.calls, "{spec}: {:?}", r.statuses);
    assert_eq!(r.plans_short_of_delta, 0, "{spec}");
    assert!(
        closest(r) >= r.delta_m - 1e-3,
        "{spec}: {} < Δ − 1 mm",
        closest(r)
    );
    for (i, a) in r.agents.iter().enumerate() {
        assert!(
            a.final_distance_m <= 0.05,
            "{spec}: agent {i} ends {:.3} m from its target",
            a.final_distance_m
        );
    }
}

#[test]
fn corridors_fly_a_ten_agent_ring_and_a_random_crossing() {
    for spec in ["ring:10", "random:10,seed=3"] {
        let r = fly(spec, SolverKind::Corridors, 120);
        check(spec, &r);
        assert!(!r.statuses.contains_key("recovering"), "{:?}", r.statuses);
    }
}

#[test]
fn the_centralised_planner_flies_a_ten_agent_ring_without_recovering() {
    let r = fly("ring:10", SolverKind::Centralised, 120);
    check("ring:10", &r);
    // Δ can always be met here: a recovery plan would be a wrong answer.
    assert!(!r.statuses.contains_key("recovering"), "{:?}", r.statuses);
}

/// sim-25's swap as its corridor planner plans it in flight: the 25-agent ring (neighbours 2 ×
/// 0.33 m apart on the circle), planned at Δ + 8 cm = 0.41 m, u_max 0.7 m/s. The targets are
/// closer together than 2Δ, so an agent whose target lies beyond a neighbour already parked on
/// the ring must go round it on the inside. The right-hand detour alone sent two agents to the
/// outside, where they stayed 1.03 m short for good, also in flight.
#[test]
fn corridors_bring_every_agent_home_past_neighbours_parked_closer_than_2_delta() {
    let mut s = Scenario::generated("ring:25", None).expect("generates");
    s.delta_m = 0.41;
    s.mpc.u_max_mps = 0.7;
    let r = run_offline(
        &s,
        &OfflineOptions {
            solver: Some(SolverKind::Corridors),
            horizon: None,
            mpc_steps: Some(200),
        },
    )
    .expect("runs");
    check("ring:25 at Δ = 0.41 m", &r);
}
