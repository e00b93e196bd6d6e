//! The seed's two 3-agent configurations through the public planner API: separation and input
//! bounds of planned trajectories, receding-horizon flights to the targets, and the
//! distributed objective against the centralised one.

use std::path::Path;

use cfswarm::plan::{OfflineOptions, OfflineReport, PlanStatus, Scenario, SolverKind, run_offline};

fn scenario(file: &str) -> Scenario {
    Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join(file)).expect("scenario loads")
}

fn seed(n: u8) -> Scenario {
    scenario(&format!("profiles/scenario-seed-{n}.toml"))
}

fn run(
    s: &Scenario,
    solver: SolverKind,
    horizon: Option<usize>,
    steps: Option<usize>,
) -> OfflineReport {
    run_offline(
        s,
        &OfflineOptions {
            solver: Some(solver),
            horizon,
            mpc_steps: steps,
        },
    )
    .expect("offline run")
}

fn max_input(r: &OfflineReport) -> f64 {
    r.agents
        .iter()
        .flat_map(|a| a.inputs.iter().flatten())
        .fold(0.0, |m, u| m.max(u.abs()))
}

#[test]
fn without_separation_rows_the_seed_configurations_collide() {
    for n in [1, 2] {
        let mut s = seed(n);
        let delta = s.delta_m;
        s.delta_m = 0.01;
        let r = run(&s, SolverKind::Centralised, None, None);
        let sep = r.min_separation.expect("pairs");
        println!(
            "configuration {n}: straight plans come {:.3} m close",
            sep.distance_m
        );
        assert!(
            sep.distance_m < 0.8 * delta,
            "configuration {n} has no conflict: {sep:?}"
        );
    }
}

#[test]
fn centralised_one_shot_plans_keep_separation_and_input_bounds() {
    for n in [1, 2] {
        let s = seed(n);
        let r = run(&s, SolverKind::Centralised, None, None);
        println!("{r}");
        assert_eq!(r.horizon, 100);
        assert_eq!(r.statuses.get("solved"), Some(&1), "{:?}", r.statuses);
        let sep = r.min_separation.expect("pairs");
        assert!(
            sep.distance_m >= s.delta_m - 1e-6,
            "configuration {n}: {sep:?}"
        );
        assert!(
            max_input(&r) <= s.mpc.u_max_mps + 1e-6,
            "inputs beyond u_max"
        );
    }
}

/// Agents reach their targets; configuration 2's agents 2 and 3 (indices 1, 2) share theirs
/// and can only end Δ apart around it.
fn assert_reached(n: u8, s: &Scenario, r: &OfflineReport) {
    let sep = r.min_separation.expect("pairs");
    assert!(
        sep.distance_m >= s.delta_m - 1e-6,
        "configuration {n} {}: separation lost: {sep:?}",
        r.solver
    );
    assert!(
        max_input(r) <= s.mpc.u_max_mps + 1e-6,
        "inputs beyond u_max"
    );
    for (i, a) in r.agents.iter().enumerate() {
        let shared = n == 2 && i > 0;
        if shared {
            assert!(
                a.final_distance_m < 0.5 * s.delta_m + 0.05,
                "agent {i} ends {:.3} m from the shared target",
                a.final_distance_m
            );
        } else {
            assert!(
                a.reached_at_s.is_some(),
                "agent {i} ends {:.3} m away",
                a.final_distance_m
            );
        }
    }
    if n == 2 {
        let (p, q) = (&r.agents[1].positions_m, &r.agents[2].positions_m);
        let (p, q) = (p[p.len() - 1], q[q.len() - 1]);
        let d = (p[0] - q[0]).hypot(p[1] - q[1]);
        assert!(
            d >= s.delta_m - 1e-6 && d < s.delta_m + 0.05,
            "agents 2 and 3 end {d:.3} m apart"
        );
    }
}

#[test]
fn centralised_receding_horizon_flights_reach_the_targets_without_losing_separation() {
    for n in [1, 2] {
        let s = seed(n);
        let r = run(&s, SolverKind::Centralised, None, Some(90));
        println!("{r}");
        assert_eq!(r.horizon, 10);
        assert_eq!(r.statuses.get("solved"), Some(&90), "{:?}", r.statuses);
        assert_reached(n, &s, &r);
    }
}

#[test]
fn distributed_receding_horizon_flights_reach_the_targets_without_losing_separation() {
    for n in [1, 2] {
        let s = seed(n);
        let r = run(&s, SolverKind::Distributed, None, Some(90));
        println!("{r}");
        let usable = ["solved", "solved_inaccurate", "iteration_cap"]
            .iter()
            .map(|k| r.statuses.get(*k).copied().unwrap_or(0))
            .sum::<usize>();
        // A few calls may fall back to the shifted previous plan while ADMM is still
        // separating the end of the horizon; the flight must stay safe regardless.
        assert!(
            usable >= 80,
            "only {usable} of 90 calls usable: {:?}",
            r.statuses
        );
        assert_reached(n, &s, &r);
    }
}

#[test]
fn distributed_objective_is_within_one_percent_of_centralised_at_n_100() {
    for n in [1, 2] {
        let s = seed(n);
        let c = run(&s, SolverKind::Centralised, None, None);
        let d = run(&s, SolverKind::Distributed, None, None);
        let rel = (d.objective - c.objective).abs() / c.objective;
        println!(
            "configuration {n}: centralised {:.3}, distributed {:.3} ({} ADMM iterations), {:.3} %",
            c.objective,
            d.objective,
            d.iterations_max,
            100.0 * rel
        );
        assert!(
            rel < 0.01,
            "configuration {n}: objective residual {:.3} %",
            100.0 * rel
        );
        let status = d.statuses.keys().next().cloned().unwrap_or_default();
        assert_ne!(status, PlanStatus::SeparationViolated.name());
        let sep = d.min_separation.expect("pairs");
        assert!(
            sep.distance_m >= s.delta_m - 0.01,
            "distributed plan: {sep:?}"
        );
        // Residuals are reported per iteration and shrink.
        let res = &d.residuals;
        assert_eq!(res.len() as u32, d.iterations_max);
        assert!(res[res.len() - 1].primal_m < res[0].primal_m.max(1e-3));
    }
}

#[test]
fn shipped_scenarios_parse() {
    let dirs = ["profiles", "tests/scenarios"];
    let mut count = 0;
    for dir in dirs {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join(dir);
        for entry in std::fs::read_dir(&dir).expect("directory") {
            let path = entry.expect("entry").path();
            let name = path
                .file_name()
                .and_then(|n| n.to_str())
                .unwrap_or_default();
            let is_scenario = name.ends_with(".toml")
                && (name.starts_with("scenario-")
                    || path.parent().is_some_and(|p| p.ends_with("scenarios")));
            if is_scenario {
                Scenario::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                count += 1;
            }
        }
    }
    assert!(count >= 4, "found {count} scenarios");
}

#[test]
fn a_head_on_swap_neither_deadlocks_nor_loses_separation() {
    let s = scenario("tests/scenarios/swap-2.toml");
    for solver in [SolverKind::Centralised, SolverKind::Distributed] {
        let r = run(&s, solver, None, Some(100));
        println!("{r}");
        let sep = r.min_separation.expect("pair");
        assert!(sep.distance_m >= s.delta_m - 1e-6, "{solver}: {sep:?}");
        for (i, a) in r.agents.iter().enumerate() {
            assert!(
                a.reached_at_s.is_some(),
                "{solver}: agent {i} stuck {:.3} m away",
                a.final_distance_m
            );
        }
    }
}

#[test]
fn ten_agents_crossing_a_ring_reach_their_targets_centralised() {
    let s = scenario("tests/scenarios/ring-10.toml");
    let r = run(&s, SolverKind::Centralised, None, Some(100));
    println!("{r}");
    assert_eq!(r.statuses.get("solved"), Some(&100), "{:?}", r.statuses);
    let sep = r.min_separation.expect("pairs");
    assert!(sep.distance_m >= s.delta_m - 1e-6, "{sep:?}");
    assert!(
        r.agents.iter().all(|a| a.reached_at_s.is_some()),
        "not all reached"
    );
}
