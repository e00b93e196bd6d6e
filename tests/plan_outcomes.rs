//! Outcomes as data: infeasible starts, late calls and bad requests give a status and a
//! fallback for every agent, never a panic (the centralised planner recovers from a start
//! closer than Δ); delay compensation, arena bounds and fixed obstacles do what they
//! say.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use cfswarm::plan::{
    AdmmGuard, AgentRequest, ArenaBounds, Clock, FallbackKind, MpcConfig, PlanModel, PlanObstacle,
    PlanRequest, PlanStatus, Planner, SolverKind,
};
use nalgebra::DVector;

/// Tests check outcomes, not speed: a budget no machine misses (the budget has its own test
/// on a scripted clock).
fn config(solver: SolverKind) -> MpcConfig {
    MpcConfig {
        solver,
        time_budget_ms: 60_000.0,
        ..MpcConfig::default()
    }
}

fn model() -> PlanModel {
    PlanModel::crazyflie(&Default::default(), &Default::default(), 0.1).expect("model")
}

fn request(m: &PlanModel, starts: &[[f64; 2]], targets: &[[f64; 2]], delta_m: f64) -> PlanRequest {
    PlanRequest {
        agents: starts
            .iter()
            .zip(targets)
            .map(|(s, t)| AgentRequest {
                state: m.rest_state(*s).iter().copied().collect(),
                target_m: *t,
                applied_input: [0.0; 2],
            })
            .collect(),
        delta_m,
        obstacles: Vec::new(),
    }
}

#[test]
fn an_infeasible_start_gives_a_status_and_a_hold_fallback() {
    let m = model();
    for (solver, guard) in [
        (SolverKind::Centralised, AdmmGuard::Corridors),
        (SolverKind::Distributed, AdmmGuard::Corridors),
        (SolverKind::Distributed, AdmmGuard::None),
        (SolverKind::Corridors, AdmmGuard::Corridors),
    ] {
        let config = MpcConfig {
            admm_guard: guard,
            ..config(solver)
        };
        let mut planner = Planner::new(&config, m.clone(), 3).expect("planner");
        // Agents 0 and 1 start 0.1 m apart (Δ = 0.35 m) and agent 2 on top of agent 1.
        let req = request(
            &m,
            &[[0.0, 0.0], [0.1, 0.0], [0.1, 0.0]],
            &[[1.0, 0.0], [-1.0, 0.0], [0.1, 1.0]],
            0.35,
        );
        let out = planner.plan(&req).expect("well-formed request");
        println!("{solver} ({guard:?}): {:?} — {:?}", out.status, out.reason);
        assert!(out.reason.is_some());
        // Whatever the status, a command for every agent, and the fallback is to hold.
        assert_eq!(out.fallback.kind, FallbackKind::HoldPosition);
        assert_eq!(out.fallback.commands, vec![[0.0; 2]; 3]);
        assert_eq!(out.commands().len(), 3);
        match (solver, guard) {
            // The seed's ADMM has no recovery: the agents hold.
            (SolverKind::Distributed, AdmmGuard::None) => {
                assert!(!out.is_usable(), "{:?}", out.status);
                assert!(
                    matches!(
                        out.status,
                        PlanStatus::Infeasible
                            | PlanStatus::SeparationViolated
                            | PlanStatus::SolverFailed
                    ),
                    "{:?}",
                    out.status
                );
                assert_eq!(out.commands(), vec![[0.0; 2]; 3]);
            }
            // The centralised planner, the corridors and the guarded ADMM (its agents'
            // corridors) fly a recovery plan: every short pair opens, and the outcome says by
            // how much the rows ask less than Δ.
            _ => {
                assert_eq!(out.status, PlanStatus::Recovering, "{:?}", out.reason);
                assert!(out.is_usable());
                let relaxed = out.relaxation_m.expect("relaxation stated");
                assert!(relaxed > 0.01 && relaxed <= 0.35, "{relaxed}");
                let gap = |k: usize, a: usize, b: usize| {
                    let (p, q) = (out.agents[a].positions_m[k], out.agents[b].positions_m[k]);
                    (p[0] - q[0]).hypot(p[1] - q[1])
                };
                let n = out.agents[0].positions_m.len() - 1;
                for (a, b) in [(0, 1), (1, 2)] {
                    assert!(gap(n, a, b) > gap(0, a, b) + 0.05, "{a}–{b} do not open");
                }
                for a in &out.agents {
                    assert!(a.inputs.iter().flatten().all(|u| u.abs() <= 1.0 + 1e-6));
                }
            }
        }
        // The planner keeps working once the agents are apart.
        let ok = planner
            .plan(&request(
                &m,
                &[[0.0, 0.0], [2.0, 0.0], [4.0, 0.0]],
                &[[0.5, 0.0], [2.5, 0.0], [4.5, 0.0]],
                0.35,
            ))
            .expect("request");
        assert!(ok.is_usable(), "{solver}: {:?}", ok.status);
    }
}

/// A clock that advances `step_s` every time it is read.
struct ScriptedClock {
    ticks: Arc<AtomicU64>,
    step_s: f64,
}

impl Clock for ScriptedClock {
    fn now_s(&self) -> f64 {
        self.ticks.fetch_add(1, Ordering::SeqCst) as f64 * self.step_s
    }
}

#[test]
fn a_late_call_is_not_used_and_the_shifted_plan_is_the_fallback() {
    let m = model();
    let ticks = Arc::new(AtomicU64::new(0));
    let config = MpcConfig::default();
    let mut planner = Planner::new(&config, m.clone(), 2)
        .expect("planner")
        .with_clock(Box::new(ScriptedClock {
            ticks: ticks.clone(),
            step_s: 1e-6,
        }));
    let starts = [[0.0, 0.0], [3.0, 0.0]];
    let targets = [[1.0, 0.5], [2.0, 0.5]];
    let first = planner
        .plan(&request(&m, &starts, &targets, 0.35))
        .expect("request");
    assert!(first.is_usable(), "{:?}", first.status);
    assert_eq!(first.fallback.kind, FallbackKind::HoldPosition);

    // One period later the agents are still at rest (the committed input was zero) and the
    // first plan's u(0) is committed for the coming period. Every clock read now costs 1 s,
    // so the call is late.
    let mut req = request(&m, &starts, &targets, 0.35);
    for (i, a) in req.agents.iter_mut().enumerate() {
        a.applied_input = first.agents[i].inputs[0];
    }
    let mut planner = planner.with_clock(Box::new(ScriptedClock { ticks, step_s: 1.0 }));
    let late = planner.plan(&req).expect("request");
    assert_eq!(
        late.status,
        PlanStatus::TimeBudgetExceeded,
        "{:?}",
        late.reason
    );
    assert!(!late.is_usable());
    assert_eq!(
        late.fallback.kind,
        FallbackKind::ShiftedPlan { age_steps: 1 }
    );
    // This call plans from one period ahead (after the committed u(0)), so the first plan's
    // u(1) is what the agents should fly next.
    let expected: Vec<[f64; 2]> = first.agents.iter().map(|a| a.inputs[1]).collect();
    assert_eq!(late.commands(), expected);
}

#[test]
fn delay_compensation_plans_from_the_predicted_state() {
    let m = model();
    for on in [true, false] {
        let config = MpcConfig {
            delay_compensation: on,
            ..config(SolverKind::Centralised)
        };
        let mut planner = Planner::new(&config, m.clone(), 1).expect("planner");
        let mut req = request(&m, &[[0.0, 0.0]], &[[1.0, 0.0]], 0.35);
        req.agents[0].applied_input = [0.8, -0.2];
        let out = planner.plan(&req).expect("request");
        let s = DVector::from_column_slice(&req.agents[0].state);
        let want = if on {
            m.propagate(&s, &DVector::from_vec(vec![0.8, -0.2]))
        } else {
            s
        };
        let got = DVector::from_column_slice(&out.agents[0].states[0]);
        assert!((got - want).amax() < 1e-12);
        assert_eq!(out.delay_compensated, on);
    }
}

#[test]
fn plans_stay_inside_the_arena() {
    let m = model();
    let arena = ArenaBounds {
        x_m: [-0.5, 1.0],
        y_m: [-0.5, 0.5],
    };
    for solver in [SolverKind::Centralised, SolverKind::Distributed] {
        let config = MpcConfig {
            arena: Some(arena),
            ..config(solver)
        };
        let mut planner = Planner::new(&config, m.clone(), 2).expect("planner");
        // Targets outside the arena: the plan must stop at the wall.
        let mut req = request(
            &m,
            &[[0.5, 0.0], [0.0, 0.0]],
            &[[3.0, 0.0], [0.0, -3.0]],
            0.35,
        );
        req.agents[0].state[m.velocity_index()[0]] = 0.8;
        let out = planner.plan(&req).expect("request");
        assert!(
            out.is_usable(),
            "{solver}: {:?} {:?}",
            out.status,
            out.reason
        );
        for a in &out.agents {
            for p in &a.positions_m[1..] {
                assert!(arena.contains(*p, 1e-6), "{solver}: {p:?} outside");
            }
        }
    }
}

#[test]
fn malformed_requests_are_errors_not_panics() {
    let m = model();
    let mut planner =
        Planner::new(&config(SolverKind::Centralised), m.clone(), 2).expect("planner");
    let good = request(
        &m,
        &[[0.0, 0.0], [2.0, 0.0]],
        &[[1.0, 0.0], [3.0, 0.0]],
        0.35,
    );
    let mut wrong_count = good.clone();
    wrong_count.agents.pop();
    let mut nan = good.clone();
    nan.agents[1].state[0] = f64::NAN;
    let mut short = good.clone();
    short.agents[0].state.truncate(3);
    let mut no_delta = good.clone();
    no_delta.delta_m = 0.0;
    for (what, req) in [
        ("count", wrong_count),
        ("nan", nan),
        ("short", short),
        ("delta", no_delta),
    ] {
        let err = planner.plan(&req).expect_err(what);
        assert!(err.to_string().starts_with("plan request"), "{what}: {err}");
    }
    assert!(planner.plan(&good).expect("good").is_usable());
    // A model step that disagrees with the configured period is refused up front.
    let fast = PlanModel::double_integrator(0.05).expect("model");
    assert!(Planner::new(&MpcConfig::default(), fast, 2).is_err());
}

#[test]
fn the_planner_can_move_to_its_own_thread() {
    fn assert_send<T: Send + 'static>() {}
    assert_send::<Planner>();
    assert_send::<cfswarm::plan::PlanOutcome>();
    let m = model();
    let mut planner =
        Planner::new(&config(SolverKind::Distributed), m.clone(), 2).expect("planner");
    let req = request(
        &m,
        &[[0.0, 0.0], [0.5, 0.0]],
        &[[0.0, 0.5], [0.5, 0.5]],
        0.35,
    );
    let out = std::thread::spawn(move || planner.plan(&req))
        .join()
        .expect("planner thread")
        .expect("request");
    assert!(out.is_usable(), "{:?}", out.status);
    assert_eq!(out.timings.per_agent.len(), 2);
}

#[test]
fn every_planner_flies_round_a_fixed_obstacle_and_reaches_the_target() {
    let m = model();
    let delta = 0.35;
    for solver in [
        SolverKind::Centralised,
        SolverKind::Distributed,
        SolverKind::Corridors,
    ] {
        let config = MpcConfig {
            delay_compensation: false,
            ..config(solver)
        };
        let n_h = config.horizon;
        let obstacle = PlanObstacle::fixed([0.0, 0.0], vec![0.2; n_h + 1]);
        let mut planner = Planner::new(&config, m.clone(), 2).expect("planner");
        // Agent 0 straight through the obstacle's centre, agent 1 crossing it the other way.
        let mut req = request(
            &m,
            &[[-1.2, 0.0], [1.2, 0.6]],
            &[[1.2, 0.0], [-1.2, 0.6]],
            delta,
        );
        req.obstacles = vec![obstacle.clone()];
        let mut closest = f64::INFINITY;
        for call in 0..150 {
            let out = planner.plan(&req).expect("request");
            assert!(
                out.is_usable(),
                "{solver} call {call}: {:?} {:?}",
                out.status,
                out.reason
            );
            let planned = out.obstacle_clearance_m.expect("obstacles in the request");
            assert!(
                planned >= delta - 1e-3,
                "{solver} call {call}: plan {planned:.3} m"
            );
            for (a, u) in req.agents.iter_mut().zip(out.commands()) {
                let s = DVector::from_column_slice(&a.state);
                let next = m.propagate(&s, &DVector::from_column_slice(&u));
                let p = m.position(&next);
                closest = closest.min(p[0].hypot(p[1]) - 0.2);
                a.state = next.iter().copied().collect();
            }
        }
        let end = m.position(&DVector::from_column_slice(&req.agents[0].state));
        println!("{solver}: closest {closest:.3} m to the obstacle's edge, ends at {end:?}");
        assert!(closest >= delta - 1e-3, "{solver}: flown {closest:.3} m");
        assert!(
            (end[0] - 1.2).hypot(end[1]) < 0.05,
            "{solver}: round it to the target: {end:?}"
        );
    }
    // A malformed obstacle is a bad request.
    let mut planner =
        Planner::new(&config(SolverKind::Centralised), m.clone(), 1).expect("planner");
    let mut req = request(&m, &[[0.0, 1.0]], &[[1.0, 1.0]], delta);
    req.obstacles = vec![PlanObstacle::fixed([0.0, 0.0], vec![0.1; 3])];
    let err = planner.plan(&req).expect_err("wrong radius count");
    assert!(err.to_string().contains("obstacle 0"), "{err}");
}

/// A drone that leaves the planned set (it lands) makes a new planner for the others: that
/// planner carries on the plans they fly (`Planner::carry_over`). Given the same agents it
/// answers as the planner that made the plans would have; given a subset, its fallback is
/// their plan shifted, not a hold.
#[test]
fn a_new_agent_set_carries_on_the_plans_its_drones_fly() {
    let m = model();
    for solver in [SolverKind::Centralised, SolverKind::Corridors] {
        let config = MpcConfig {
            delay_compensation: false,
            ..config(solver)
        };
        // Three drones swapping round a triangle: every pair meets in the middle.
        let starts = [[0.0, 0.0], [1.5, 0.0], [0.75, 1.3]];
        let targets = [starts[1], starts[2], starts[0]];
        let mut original = Planner::new(&config, m.clone(), 3).expect("planner");
        let mut req = request(&m, &starts, &targets, 0.35);
        let mut last = None;
        for _ in 0..6 {
            let out = original.plan(&req).expect("request");
            assert!(out.is_usable(), "{solver}: {:?}", out.status);
            for (i, a) in req.agents.iter_mut().enumerate() {
                a.state = out.agents[i].states[1].clone();
            }
            last = Some(out);
        }
        let last = last.expect("six calls");
        let plans: Vec<_> = last.agents.iter().cloned().map(Some).collect();

        // The same three agents: the carried planner's next call is the original's.
        let mut carried = Planner::new(&config, m.clone(), 3).expect("planner");
        carried.carry_over(&plans, 0);
        let want = original.plan(&req).expect("request");
        let got = carried.plan(&req).expect("request");
        assert_eq!(got.status, want.status, "{solver}");
        assert_eq!(
            got.fallback.kind,
            FallbackKind::ShiftedPlan { age_steps: 1 }
        );
        for (a, b) in got.agents.iter().zip(&want.agents) {
            for (p, q) in a.positions_m.iter().zip(&b.positions_m) {
                let d = (p[0] - q[0]).hypot(p[1] - q[1]);
                assert!(d < 1e-6, "{solver}: carried {p:?}, original {q:?}");
            }
        }
        // A fresh planner knows nothing of them: its fallback is a hold.
        let mut fresh = Planner::new(&config, m.clone(), 3).expect("planner");
        let cold = fresh.plan(&req).expect("request");
        assert_eq!(cold.fallback.kind, FallbackKind::HoldPosition, "{solver}");

        // The call for three, flown by drones 2 and 0 only (in that order).
        let kept = want.keep_agents(&[2, 0]).expect("in range");
        assert_eq!(
            kept.agents,
            vec![want.agents[2].clone(), want.agents[0].clone()]
        );
        assert_eq!(
            kept.commands(),
            vec![want.commands()[2], want.commands()[0]]
        );
        let pair_min = want.agents[0].positions_m[1..]
            .iter()
            .zip(&want.agents[2].positions_m[1..])
            .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
            .fold(f64::INFINITY, f64::min);
        let sep = kept.min_separation.as_ref().expect("a separation");
        assert!((sep.distance_m - pair_min).abs() < 1e-12 && sep.agents == (0, 1));
        assert!(want.keep_agents(&[3]).is_none());

        // Drone 1 leaves: the new planner for drones 0 and 2, one call later (age 1).
        let mut pair = Planner::new(&config, m.clone(), 2).expect("planner");
        pair.carry_over(&[plans[0].clone(), plans[2].clone()], 1);
        let mut two = request(&m, &[starts[0], starts[2]], &[targets[0], targets[2]], 0.35);
        for (j, i) in [0, 2].into_iter().enumerate() {
            two.agents[j].state = want.agents[i].states[1].clone();
        }
        let out = pair.plan(&two).expect("request");
        assert!(out.is_usable(), "{solver}: {:?}", out.status);
        assert_eq!(
            out.fallback.kind,
            FallbackKind::ShiftedPlan { age_steps: 2 },
            "{solver}: {}",
            out.fallback.reason
        );
        // Shifted two steps, the carried plan is where the drones are (they flew it).
        for (j, i) in [0, 2].into_iter().enumerate() {
            let u = plans[i].as_ref().unwrap().inputs[2];
            let c = out.fallback.commands[j];
            assert!((u[0] - c[0]).abs() < 1e-12 && (u[1] - c[1]).abs() < 1e-12);
        }
    }
}
