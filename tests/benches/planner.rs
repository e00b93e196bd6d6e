//! Planner speed: one MPC call in a receding-horizon flight simulated on the planning model
//! (the previous plan warm-starts the next call, as in the live console), for the cases the
//! issue names, centralised and distributed (wall time and each agent's own compute), plus
//! one-shot N = 100 plans of the seed's configuration 1.
//!
//! `cargo bench --bench planner` prints criterion's estimates, then a table of median and p99
//! per call over a fixed run of calls (criterion does not report percentiles), then the
//! scaling table: generated rings (every path through the centre) and seeded random crossings
//! of M = 3, 10, 25, 50 flown to the end by each planner, with statuses, separation, final
//! errors, per-call and per-agent times and the flown cost against the centralised one.
//! `cargo bench --bench planner -- scale` runs only that table (`PLANNER_SCALE=ring:50` one
//! case); `-- sweep` runs only the seeded sweep (62 cases flown to the end) of the corridors
//! (`PLANNER_SWEEP_SOLVER=distributed` for the ADMM's).

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use cfswarm::plan::{
    AgentRequest, Formulation, MpcConfig, OfflineOptions, PlanModel, PlanRequest, Planner,
    Scenario, SolverKind, offline::Stats, run_offline,
};
use criterion::{Criterion, criterion_group};
use nalgebra::DVector;

/// A planner flying a scenario in simulation, one call at a time.
struct Flight {
    scenario: Scenario,
    model: PlanModel,
    planner: Planner,
    states: Vec<DVector<f64>>,
    applied: Vec<[f64; 2]>,
    steps: usize,
    /// Calls per outcome status, and iterations (linearisations / ADMM) per call.
    statuses: BTreeMap<&'static str, usize>,
    iterations: Vec<u32>,
}

/// Restart the flight after this many periods, so calls stay in the interesting phase.
const RESTART_STEPS: usize = 60;

impl Flight {
    fn new(file: &str, solver: SolverKind, horizon: usize) -> Self {
        Self::with_formulation(file, solver, horizon, Formulation::default())
    }

    fn with_formulation(file: &str, solver: SolverKind, horizon: usize, f: Formulation) -> Self {
        Self::with_config(file, solver, horizon, |c| c.formulation = f)
    }

    /// A flight whose config is the scenario's with the solver and horizon set, no time
    /// budget (measure the work; never let the budget cut a call short), then `edit`.
    fn with_config(
        file: &str,
        solver: SolverKind,
        horizon: usize,
        edit: impl FnOnce(&mut MpcConfig),
    ) -> Self {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(file);
        let scenario = Scenario::load(&path).expect("scenario");
        let mut config = scenario.mpc.clone();
        config.solver = solver;
        config.horizon = horizon;
        config.time_budget_ms = 60_000.0;
        edit(&mut config);
        let model = scenario.build_model(config.period_s).expect("model");
        let planner = Planner::new(&config, model.clone(), scenario.agents.len()).expect("planner");
        let mut f = Self {
            states: Vec::new(),
            applied: Vec::new(),
            scenario,
            model,
            planner,
            steps: 0,
            statuses: BTreeMap::new(),
            iterations: Vec::new(),
        };
        f.restart();
        f
    }

    fn restart(&mut self) {
        self.states = self
            .scenario
            .agents
            .iter()
            .map(|a| self.model.rest_state(a.start_m))
            .collect();
        self.applied = vec![[0.0; 2]; self.states.len()];
        self.steps = 0;
        self.planner.reset();
    }

    /// One call; returns (wall time, CPU time): the planner thread's CPU time for the
    /// centralised planner, the slowest agent's CPU time for the distributed one.
    fn call(&mut self) -> (Duration, Duration) {
        if self.steps == RESTART_STEPS {
            self.restart();
        }
        let req = PlanRequest {
            agents: self
                .scenario
                .agents
                .iter()
                .zip(&self.states)
                .zip(&self.applied)
                .map(|((a, s), u)| AgentRequest {
                    state: s.iter().copied().collect(),
                    target_m: a.target_m,
                    applied_input: *u,
                })
                .collect(),
            delta_m: self.scenario.delta_m,
            obstacles: Vec::new(),
        };
        let t = Instant::now();
        let out = self.planner.plan(&req).expect("request fits");
        let wall = t.elapsed();
        *self.statuses.entry(out.status.name()).or_default() += 1;
        self.iterations.push(out.iterations);
        let cpu_ms = if out.timings.per_agent.is_empty() {
            out.timings.cpu_ms
        } else {
            out.timings
                .per_agent
                .iter()
                .map(|a| a.compute_ms)
                .fold(0.0, f64::max)
        };
        let cpu = Duration::from_secs_f64(cpu_ms * 1e-3);
        let commands = out.commands();
        for (i, s) in self.states.iter_mut().enumerate() {
            let u = DVector::from_column_slice(&self.applied[i]);
            *s = self.model.propagate(s, &u);
            self.applied[i] = commands[i];
        }
        self.steps += 1;
        (wall, cpu)
    }
}

const CASES: [(&str, &str, usize); 4] = [
    ("m3_n10", "profiles/scenario-seed-1.toml", 10),
    ("m3_n20", "profiles/scenario-seed-1.toml", 20),
    ("m10_n20", "tests/scenarios/ring-10.toml", 20),
    ("m25_n10", "tests/scenarios/ring-25.toml", 10),
];

fn mpc_calls(c: &mut Criterion) {
    for solver in [
        SolverKind::Centralised,
        SolverKind::Distributed,
        SolverKind::Corridors,
    ] {
        let mut group = c.benchmark_group(format!("mpc_call/{solver}"));
        group.sample_size(10).warm_up_time(Duration::from_secs(1));
        let cpu_name = match solver {
            SolverKind::Centralised => "cpu",
            SolverKind::Distributed | SolverKind::Corridors => "per_agent_cpu",
        };
        for (name, file, horizon) in CASES {
            let mut flight = Flight::new(file, solver, horizon);
            group.bench_function(format!("{name}/wall"), |b| {
                b.iter_custom(|iters| (0..iters).map(|_| flight.call().0).sum())
            });
            let mut flight = Flight::new(file, solver, horizon);
            group.bench_function(format!("{name}/{cpu_name}"), |b| {
                b.iter_custom(|iters| (0..iters).map(|_| flight.call().1).sum())
            });
        }
        group.finish();
    }
}

fn one_shot(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("profiles/scenario-seed-1.toml");
    let scenario = Scenario::load(&path).expect("scenario");
    let mut group = c.benchmark_group("one_shot_n100_m3");
    group.sample_size(10);
    for solver in [SolverKind::Centralised, SolverKind::Distributed] {
        let options = OfflineOptions {
            solver: Some(solver),
            ..OfflineOptions::default()
        };
        group.bench_function(solver.to_string(), |b| {
            b.iter(|| run_offline(&scenario, &options).expect("runs"))
        });
    }
    group.finish();
}

/// Sparse (states as variables, (6.26)) against condensed (inputs only), centralised.
fn formulations(c: &mut Criterion) {
    let mut group = c.benchmark_group("formulation");
    group.sample_size(10).warm_up_time(Duration::from_secs(1));
    for f in [Formulation::Sparse, Formulation::Condensed] {
        let label = format!("{f:?}").to_lowercase();
        for (name, file, horizon) in [CASES[0], CASES[1], CASES[2]] {
            let mut flight = Flight::with_formulation(file, SolverKind::Centralised, horizon, f);
            group.bench_function(format!("{label}/{name}/cpu"), |b| {
                b.iter_custom(|iters| (0..iters).map(|_| flight.call().1).sum())
            });
        }
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("profiles/scenario-seed-1.toml");
        let mut scenario = Scenario::load(&path).expect("scenario");
        scenario.mpc.formulation = f;
        group.bench_function(format!("{label}/one_shot_n100_m3"), |b| {
            b.iter(|| run_offline(&scenario, &OfflineOptions::default()).expect("runs"))
        });
    }
    group.finish();
}

/// Median and p99 per call, which criterion does not report; the first call of a flight
/// (no previous plan: a solve without separation rows first, and a QP build) apart.
fn percentiles() {
    println!(
        "\nper-call times (ms) over flights of {RESTART_STEPS} calls; cpu = planner thread \
         (centralised) or slowest agent (distributed); first = first call of a flight"
    );
    println!(
        "{:<9} {:<12} {:>6} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "case", "solver", "calls", "wall med", "wall p99", "cpu med", "cpu p99", "cpu max", "first"
    );
    for (name, file, horizon) in CASES {
        for solver in [
            SolverKind::Centralised,
            SolverKind::Distributed,
            SolverKind::Corridors,
        ] {
            let mut flight = Flight::new(file, solver, horizon);
            let flights = if name == "m25_n10" { 1 } else { 4 };
            let (mut wall, mut cpu, mut first) = (Vec::new(), Vec::new(), Vec::new());
            for _ in 0..flights {
                flight.restart();
                for step in 0..RESTART_STEPS {
                    let (w, c) = flight.call();
                    let (w, c) = (w.as_secs_f64() * 1e3, c.as_secs_f64() * 1e3);
                    if step == 0 {
                        first.push(w);
                    } else {
                        wall.push(w);
                        cpu.push(c);
                    }
                }
            }
            let (w, c) = (Stats::of(&wall), Stats::of(&cpu));
            println!(
                "{:<9} {:<12} {:>6} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>9.3}",
                name,
                solver.to_string(),
                wall.len(),
                w.median,
                w.p99,
                c.median,
                c.p99,
                c.max,
                Stats::of(&first).max
            );
        }
    }
}

/// (name, scenario file, solver, horizon, config edit).
type Condition = (
    &'static str,
    &'static str,
    SolverKind,
    usize,
    fn(&mut MpcConfig),
);

/// The two conditions criterion's cases do not show: ADMM held to all 15 iterations
/// (residual tolerances zero), and M = 10, N = 20 with the console's 80 ms budget, where the
/// centralised planner stops linearising when another QP would not fit (status
/// `iteration_cap`, a usable plan).
fn conditioned() {
    println!("\nper-call times (ms) under the stated condition");
    println!(
        "{:<34} {:>6} {:>9} {:>9} {:>9} {:>9}  statuses, iterations",
        "case", "calls", "wall med", "wall p99", "cpu med", "cpu p99"
    );
    let rows: [Condition; 3] = [
        (
            "m3_n10 distributed, 15 iterations",
            "profiles/scenario-seed-1.toml",
            SolverKind::Distributed,
            10,
            |c| {
                c.admm_primal_tol_m = 0.0;
                c.admm_dual_tol = 0.0;
            },
        ),
        (
            "m10_n20 centralised, 80 ms budget",
            "tests/scenarios/ring-10.toml",
            SolverKind::Centralised,
            20,
            |c| c.time_budget_ms = 80.0,
        ),
        (
            "m10_n20 distributed, 80 ms budget",
            "tests/scenarios/ring-10.toml",
            SolverKind::Distributed,
            20,
            |c| c.time_budget_ms = 80.0,
        ),
    ];
    for (name, file, solver, horizon, edit) in rows {
        let mut flight = Flight::with_config(file, solver, horizon, edit);
        let (mut wall, mut cpu) = (Vec::new(), Vec::new());
        for _ in 0..4 {
            flight.restart();
            for _ in 0..RESTART_STEPS {
                let (w, c) = flight.call();
                wall.push(w.as_secs_f64() * 1e3);
                cpu.push(c.as_secs_f64() * 1e3);
            }
        }
        let (w, c) = (Stats::of(&wall), Stats::of(&cpu));
        let its = &flight.iterations;
        let mean_its = its.iter().map(|&i| f64::from(i)).sum::<f64>() / its.len().max(1) as f64;
        println!(
            "{:<34} {:>6} {:>9.3} {:>9.3} {:>9.3} {:>9.3}  {:?}, mean {:.1} max {}",
            name,
            wall.len(),
            w.median,
            w.p99,
            c.median,
            c.p99,
            flight.statuses,
            mean_its,
            its.iter().max().unwrap_or(&0)
        );
    }
}

criterion_group!(benches, mpc_calls, one_shot, formulations);

/// Periods to fly a generated scenario to the end: the longest straight path at ~0.5 m/s,
/// plus time to settle.
fn steps_for(s: &Scenario) -> usize {
    let longest = s
        .agents
        .iter()
        .map(|a| (a.target_m[0] - a.start_m[0]).hypot(a.target_m[1] - a.start_m[1]))
        .fold(0.0, f64::max);
    60 + (longest / 0.05).ceil() as usize
}

/// The scaling table.
fn scale() {
    let only = std::env::var("PLANNER_SCALE").ok();
    let specs = [
        "ring:3",
        "ring:10",
        "ring:25",
        "ring:50",
        "random:3",
        "random:10",
        "random:25",
        "random:50",
    ];
    println!(
        "\nscaling (receding horizon to the end, N = 10, T = 0.1 s, Δ = 0.33 m; times ms; \
         residual = flown cost against the centralised one)"
    );
    println!(
        "{:<10} {:<12} {:>5} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>7} {:>8} {:>9}  statuses",
        "case",
        "solver",
        "calls",
        "usable%",
        "min sep",
        "final",
        "call med",
        "call p99",
        "cpu med",
        "cpu p99",
        "agt med",
        "agt p99",
        "resid%",
        "over bdgt"
    );
    for spec in specs {
        if only.as_deref().is_some_and(|o| o != spec) {
            continue;
        }
        let scenario = Scenario::generated(spec, None).expect("generates");
        let steps = steps_for(&scenario);
        let mut central_cost = None;
        for solver in [
            SolverKind::Centralised,
            SolverKind::Corridors,
            SolverKind::Distributed,
        ] {
            let options = OfflineOptions {
                solver: Some(solver),
                horizon: None,
                mpc_steps: Some(steps),
            };
            let r = run_offline(&scenario, &options).expect("runs");
            let mut closest = f64::INFINITY;
            for (i, a) in r.agents.iter().enumerate() {
                for b in &r.agents[i + 1..] {
                    for (p, q) in a.positions_m.iter().zip(&b.positions_m) {
                        closest = closest.min((p[0] - q[0]).hypot(p[1] - q[1]));
                    }
                }
            }
            let worst = r
                .agents
                .iter()
                .map(|a| a.final_distance_m)
                .fold(0.0, f64::max);
            if solver == SolverKind::Centralised {
                central_cost = Some(r.objective);
            }
            let resid = central_cost.map_or(f64::NAN, |c| 100.0 * (r.objective - c) / c);
            let agent = r.agent_compute_ms.unwrap_or_default();
            println!(
                "{:<10} {:<12} {:>5} {:>8.1} {:>8.4} {:>8.3} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>7.2} {:>8.2} {:>9}  {:?}{}",
                spec,
                solver.to_string(),
                r.calls,
                100.0 * r.usable_calls as f64 / r.calls.max(1) as f64,
                closest,
                worst,
                r.call_ms.median,
                r.call_ms.p99,
                r.call_cpu_ms.median,
                r.call_cpu_ms.p99,
                agent.median,
                agent.p99,
                resid,
                r.calls_over_budget,
                r.statuses,
                r.max_relaxation_m
                    .map_or(String::new(), |x| format!(" relaxed ≤ {x:.3} m")),
            );
        }
    }
}

/// The corridors' seeded sweep (README, "Planning at scale", fifth pass): random crossings of
/// 10, 25 and 50 agents over many seeds, rings at three Δ and grids, each flown to its end;
/// prints each case and how many agents end more than 5 cm from their targets.
fn sweep() {
    let solver: SolverKind = std::env::var("PLANNER_SWEEP_SOLVER")
        .ok()
        .map(|s| s.parse().expect("PLANNER_SWEEP_SOLVER names a solver"))
        .unwrap_or(SolverKind::Corridors);
    let mut cases: Vec<(String, Option<f64>, usize)> = Vec::new();
    cases.extend((1..=20).map(|s| (format!("random:25,seed={s}"), None, 250)));
    cases.extend((1..=10).map(|s| (format!("random:50,seed={s}"), None, 300)));
    for delta in [0.37, 0.41, 0.45] {
        cases.push(("ring:25".into(), Some(delta), 250));
        cases.push(("ring:50".into(), Some(delta), 320));
    }
    cases.push(("grid:25".into(), None, 250));
    cases.push(("grid:49".into(), None, 300));
    cases.extend((7..=30).map(|s| (format!("random:10,seed={s}"), None, 200)));
    println!(
        "\n{solver} sweep (receding horizon, N = 10, T = 0.1 s; short = > 5 cm from target at the end)"
    );
    println!(
        "{:<20} {:>6} {:>6} {:>7} {:>8} {:>8} {:>6} {:>12}",
        "case", "Δ m", "calls", "usable", "min sep", "worst", "short", "cost"
    );
    let (mut cases_short, mut agents_short, mut unusable, mut below) = (0, 0, 0, 0);
    for (spec, delta, steps) in &cases {
        let scenario = Scenario::generated(spec, *delta).expect("generates");
        let options = OfflineOptions {
            solver: Some(solver),
            horizon: None,
            mpc_steps: Some(*steps),
        };
        let r = run_offline(&scenario, &options).expect("runs");
        let short = r
            .agents
            .iter()
            .filter(|a| a.final_distance_m > 0.05)
            .count();
        let worst = r
            .agents
            .iter()
            .map(|a| a.final_distance_m)
            .fold(0.0, f64::max);
        cases_short += usize::from(short > 0);
        agents_short += short;
        unusable += r.calls - r.usable_calls;
        let min_sep = r.min_separation.as_ref().map_or(f64::NAN, |m| m.distance_m);
        below += usize::from(min_sep < r.delta_m - 1e-3);
        println!(
            "{:<20} {:>6.2} {:>6} {:>7} {:>8.4} {:>8.3} {:>6} {:>12.0}",
            spec, r.delta_m, r.calls, r.usable_calls, min_sep, worst, short, r.objective
        );
    }
    println!(
        "{} cases: {cases_short} with an agent short, {agents_short} agents short, {unusable} \
         calls not usable, {below} cases closer than Δ − 1 mm",
        cases.len()
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.iter().any(|a| a == "scale") {
        scale();
        return;
    }
    if args.iter().any(|a| a == "sweep") {
        sweep();
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
    percentiles();
    conditioned();
    scale();
}
