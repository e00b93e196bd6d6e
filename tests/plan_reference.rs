//! The planner's QP against an independent solution of the same convex problem: with no pair
//! able to meet (no separation rows) and targets close enough that |u| < u_max, the MPC
//! problem is an equality-constrained QP, solved here by one dense KKT system in nalgebra.

use cfswarm::plan::{
    AgentRequest, Formulation, MpcConfig, PlanModel, PlanRequest, PlanStatus, Planner,
};
use nalgebra::{DMatrix, DVector};

/// A 6-state model shaped like the reduced Crazyflie model (6.10): per axis position,
/// velocity and tilt, the input a velocity reference followed through the tilt.
fn tilt_model(t: f64) -> PlanModel {
    let mut a = DMatrix::identity(6, 6);
    let mut b = DMatrix::zeros(6, 2);
    for axis in 0..2 {
        let (p, v, th) = (axis, 2 + axis, 4 + axis);
        a[(p, v)] = t;
        a[(v, th)] = 9.81 * t;
        a[(th, v)] = -0.8 * t;
        a[(th, th)] = 1.0 - 8.0 * t;
        b[(th, axis)] = 0.8 * t;
    }
    PlanModel::new(a, b, [0, 1], [2, 3], t).expect("valid model")
}

/// Dense KKT solution of min Σ_k ‖s_k − r‖²_{W_k} + Σ_k ‖u_k‖²_R s.t. s_{k+1} = A s_k + B u_k,
/// for one agent; returns (objective, inputs).
fn kkt_reference(
    planner: &Planner,
    s0: &DVector<f64>,
    r: &DVector<f64>,
    horizon: usize,
) -> (f64, Vec<DVector<f64>>) {
    let model = planner.model();
    let cost = planner.cost();
    let (nx, nu) = (model.nx(), model.nu());
    let nz = horizon * (nx + nu);
    let ns = horizon * nx;
    let mut h = DMatrix::zeros(nz, nz);
    let mut g = DVector::zeros(nz);
    for k in 1..=horizon {
        let w = if k == horizon {
            &cost.q_terminal
        } else {
            &cost.q
        };
        let o = (k - 1) * nx;
        h.view_mut((o, o), (nx, nx)).copy_from(&(2.0 * w));
        g.rows_mut(o, nx).copy_from(&(-2.0 * w * r));
    }
    for k in 0..horizon {
        let o = ns + k * nu;
        h.view_mut((o, o), (nu, nu)).copy_from(&(2.0 * &cost.r));
    }
    let mut c = DMatrix::zeros(ns, nz);
    let mut d = DVector::zeros(ns);
    for k in 0..horizon {
        let row = k * nx;
        c.view_mut((row, k * nx), (nx, nx))
            .copy_from(&DMatrix::identity(nx, nx));
        if k > 0 {
            c.view_mut((row, (k - 1) * nx), (nx, nx))
                .copy_from(&(-model.a_d()));
        } else {
            d.rows_mut(0, nx).copy_from(&(model.a_d() * s0));
        }
        c.view_mut((row, ns + k * nu), (nx, nu))
            .copy_from(&(-model.b_d()));
    }
    let mut kkt = DMatrix::zeros(nz + ns, nz + ns);
    kkt.view_mut((0, 0), (nz, nz)).copy_from(&h);
    kkt.view_mut((0, nz), (nz, ns)).copy_from(&c.transpose());
    kkt.view_mut((nz, 0), (ns, nz)).copy_from(&c);
    let mut rhs = DVector::zeros(nz + ns);
    rhs.rows_mut(0, nz).copy_from(&(-&g));
    rhs.rows_mut(nz, ns).copy_from(&d);
    let sol = kkt.lu().solve(&rhs).expect("KKT system is regular");
    let z = sol.rows(0, nz);
    let mut objective = 0.0;
    for k in 1..=horizon {
        let w = if k == horizon {
            &cost.q_terminal
        } else {
            &cost.q
        };
        let e = z.rows((k - 1) * nx, nx) - r;
        objective += (e.transpose() * w * &e)[(0, 0)];
    }
    let inputs: Vec<DVector<f64>> = (0..horizon)
        .map(|k| z.rows(ns + k * nu, nu).into_owned())
        .collect();
    for u in &inputs {
        objective += (u.transpose() * &cost.r * u)[(0, 0)];
    }
    (objective, inputs)
}

fn check_against_kkt(model: PlanModel, formulation: Formulation, horizon: usize) {
    let config = MpcConfig {
        formulation,
        horizon,
        delay_compensation: false,
        time_budget_ms: 10_000.0,
        ..MpcConfig::default()
    };
    let mut planner = Planner::new(&config, model.clone(), 2).expect("planner");
    // Two agents 40 m apart: no pair rows. Small moves so no input bound is active.
    let mut s_a = model.rest_state([0.0, 0.0]);
    s_a[model.velocity_index()[0]] = 0.1;
    let s_b = model.rest_state([40.0, 0.0]);
    let targets = [[0.15, -0.1], [40.2, 0.1]];
    let req = PlanRequest {
        agents: vec![
            AgentRequest {
                state: s_a.iter().copied().collect(),
                target_m: targets[0],
                applied_input: [0.0; 2],
            },
            AgentRequest {
                state: s_b.iter().copied().collect(),
                target_m: targets[1],
                applied_input: [0.0; 2],
            },
        ],
        delta_m: 0.35,
        obstacles: Vec::new(),
    };
    let out = planner.plan(&req).expect("well-formed request");
    assert_eq!(out.status, PlanStatus::Solved, "{:?}", out.reason);
    let mut want = 0.0;
    for (i, s0) in [s_a, s_b].iter().enumerate() {
        let r = model.reference(targets[i]);
        let (obj, inputs) = kkt_reference(&planner, s0, &r, horizon);
        want += obj;
        for (k, u) in inputs.iter().enumerate() {
            assert!(u.amax() < config.u_max_mps * 0.9, "bounds would be active");
            let got = out.agents[i].inputs[k];
            assert!(
                (got[0] - u[0]).abs() < 1e-5 && (got[1] - u[1]).abs() < 1e-5,
                "agent {i} u({k}) = {got:?}, reference {u}"
            );
        }
    }
    let got = out.objective.expect("objective");
    let rel = (got - want).abs() / want.abs();
    println!("{formulation:?} N = {horizon}: objective {got:.9} vs KKT {want:.9} (rel {rel:.2e})");
    assert!(
        rel < 1e-6,
        "objective {got} vs reference {want}: relative error {rel:e}"
    );
}

#[test]
fn sparse_qp_matches_dense_kkt_on_double_integrator() {
    check_against_kkt(
        PlanModel::double_integrator(0.1).unwrap(),
        Formulation::Sparse,
        10,
    );
}

#[test]
fn condensed_qp_matches_dense_kkt_on_double_integrator() {
    check_against_kkt(
        PlanModel::double_integrator(0.1).unwrap(),
        Formulation::Condensed,
        10,
    );
}

#[test]
fn both_formulations_match_dense_kkt_on_a_tilt_model_with_long_horizon() {
    for f in [Formulation::Sparse, Formulation::Condensed] {
        check_against_kkt(tilt_model(0.1), f, 40);
    }
}
