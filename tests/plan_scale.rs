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

/// Four agents in a square round the centre of sim-25's swap, each blocked by the next and
/// each turning right into the one after: where four drones stood for 13 s of a real-time
/// sim-25 flight (positions from its recording at 12 s, targets its swap formation's;
/// planned at Δ + 8 cm = 0.41 m, u_max 0.7 m/s). The jam is symmetric, so only the stall
/// yield (a fixed order: an agent that makes no progress steps off the ways of those that
/// rank before it) breaks it; without it all four stay 2.7–2.8 m short for the whole 30 s.
#[test]
fn corridors_break_a_four_agent_jam_round_the_centre() {
    let s = Scenario::from_toml_str(
        r#"
name = "four-agent jam"
delta_m = 0.41
[mpc]
horizon = 10
u_max_mps = 0.7
[[agent]]
start_m = [0.387, -0.077]
target_m = [-1.9194, -1.8024]
[[agent]]
start_m = [0.209, 0.395]
target_m = [1.6783, -2.0288]
[[agent]]
start_m = [-0.229, 0.136]
target_m = [2.1301, 1.5476]
[[agent]]
start_m = [-0.276, -0.284]
target_m = [-1.4108, 2.2231]
"#,
        "four-agent jam",
    )
    .expect("parses");
    let r = run_offline(
        &s,
        &OfflineOptions {
            solver: Some(SolverKind::Corridors),
            horizon: None,
            mpc_steps: Some(300),
        },
    )
    .expect("runs");
    check("four-agent jam", &r);
}

/// Seeded random crossings, every agent home: the ten-agent seeds 13–30 (of which 20, 21 and
/// 28 left one or two agents 0.85–1.2 m short before the stall yield and the gap search round
/// parked neighbours) and the 25-agent seeds that did (5, 6, 12, 20: 1.2–1.5 m short).
#[test]
fn corridors_bring_every_agent_home_in_seeded_random_crossings() {
    let specs = (13..=30)
        .map(|s| (format!("random:10,seed={s}"), 200))
        .chain([5, 6, 12, 20].map(|s| (format!("random:25,seed={s}"), 250)));
    for (spec, steps) in specs {
        let r = fly(&spec, SolverKind::Corridors, steps);
        check(&spec, &r);
    }
}

/// The ADMM with its corridor guard (the default): a ten-agent ring and a 25-agent random
/// crossing, every call usable (before the guard: 79 of 80 calls `separation_violated` at ten
/// agents, the agents held), Δ kept, every agent home.
#[test]
fn the_guarded_admm_flies_a_ten_agent_ring_and_a_25_agent_crossing() {
    for (spec, steps) in [("ring:10", 200), ("random:25,seed=2", 280)] {
        let r = fly(spec, SolverKind::Distributed, steps);
        check(spec, &r);
    }
}

/// random:50 seed 7: agent 14 must pass between two parked neighbours 0.676 m apart (2Δ =
/// 0.66 m). With the ADMM's copies kept Δ + 2√2·tol apart (the plain ADMM's tightening) the
/// copies could not pass the gap its corridor allowed, and the consensus held it 1.2 m short
/// for good; with copies at Δ every agent is home.
#[test]
fn the_guarded_admm_passes_a_gap_just_wider_than_2_delta() {
    let r = fly("random:50,seed=7", SolverKind::Distributed, 300);
    check("random:50,seed=7", &r);
}
