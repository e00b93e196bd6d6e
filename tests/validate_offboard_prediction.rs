//! Issue 15 acceptance: the off-board planning model — the x/y model of the host LQR(I) loop
//! driven by velocity references ([`cfswarm::model::offboard_loop`]) — predicts 1 s of
//! the virtual Crazyflie's motion, flown through crazyflie-lib exactly as the console flies
//! it off board: rate mode, the host `OffboardLqr` at 100 Hz on the decoded 10 ms state
//! block, its reference from `control::VelocityReference` (the planner's velocity input
//! integrated into a reference point), commands sent with `mission::control::send_offboard`.
//!
//! Each flight takes off to 0.5 m on the LQI, then runs the x/y velocity-reference
//! experiments of `tests/validate_prediction.rs` (steps and a sequence, ≤ 0.3 m/s), each from
//! a settled hover. For each experiment the planning model and the full loop (all axes) are
//! simulated open loop from the true state at its start under the references that were sent, and
//! compared over 1 s with the true motion (the model's own error; the estimate-based figures
//! are printed next to them). Flights: noise off at yaw 0, noise off facing 1 rad, noise on.
//! `cargo test --test validate_offboard_prediction -- --nocapture` prints the table.

mod validate_support;

use cfswarm::control::{LqrConfig, VelocityReference, design};
use cfswarm::model::validate::{PlanarState, PredictionError, Predictor, prediction_error};
use cfswarm::vehicle::VehicleParams;
use validate_support::{Drone, PERIOD_S, Sample, boot, lqr, params, takeoff_reference};

/// Length of each experiment's reference sequence, s.
const EXPERIMENT_S: f64 = 3.0;
/// Hover with zero velocity reference before each experiment, s.
const SETTLE_S: f64 = 3.0;
const HEIGHT_M: f64 = 0.5;

type Profile = fn(f64) -> [f64; 2];
const EXPERIMENTS: [(&str, Profile); 4] = [
    ("x step +0.3", |_| [0.3, 0.0]),
    ("y step +0.3", |_| [0.0, 0.3]),
    ("xy step (-0.2, -0.2)", |_| [-0.2, -0.2]),
    ("xy sequence", |t| {
        let vx = if t < 1.0 {
            0.3
        } else if t < 2.0 {
            -0.3
        } else {
            0.0
        };
        let vy = if t < 0.5 {
            0.0
        } else if t < 2.0 {
            0.2
        } else {
            -0.1
        };
        [vx, vy]
    }),
];

struct Trace {
    name: &'static str,
    samples: Vec<Sample>,
    inputs: Vec<[f64; 2]>,
}

async fn fly(noise: bool, yaw_rad: f64) -> Vec<Trace> {
    let start = [0.0, 0.0];
    let d: Drone = boot(params("predict-off", noise, start, yaw_rad)).await;
    d.enter_rate_mode().await;
    let (mut ctl, map) = lqr(true);
    let climb = ((HEIGHT_M / 0.25 + 2.0) / PERIOD_S).round() as usize;
    d.offboard(&mut ctl, &map, climb, |k, _| {
        takeoff_reference(start, HEIGHT_M, yaw_rad, k as f64 * PERIOD_S)
    })
    .await;
    let n = (EXPERIMENT_S / PERIOD_S).round() as usize;
    let mut traces = Vec::new();
    let mut vref = VelocityReference::default();
    for (name, profile) in EXPERIMENTS {
        // Settle on the reference point at zero velocity (the planner's hold input).
        d.offboard(
            &mut ctl,
            &map,
            (SETTLE_S / PERIOD_S).round() as usize,
            |_, s| {
                let p = s.est.position_m;
                vref.step([p[0], p[1]], [0.0; 2], HEIGHT_M, yaw_rad, PERIOD_S)
            },
        )
        .await;
        let mut inputs = Vec::with_capacity(n + 1);
        let samples = d
            .offboard(&mut ctl, &map, n + 1, |k, s| {
                let u = profile(k as f64 * PERIOD_S);
                inputs.push(u);
                let p = s.est.position_m;
                vref.step([p[0], p[1]], u, HEIGHT_M, yaw_rad, PERIOD_S)
            })
            .await;
        inputs.truncate(n);
        traces.push(Trace {
            name,
            samples,
            inputs,
        });
    }
    traces
}

fn mm(x: f64) -> String {
    format!("{:.2}", x * 1000.0)
}

/// Errors over 1 s of [reduced, full] × [truth → truth, estimate → estimates].
fn evaluate(pr: &Predictor, t: &Trace) -> [[PredictionError; 2]; 2] {
    let truth: Vec<PlanarState> = t
        .samples
        .iter()
        .map(|s| (&s.observed_truth()).into())
        .collect();
    let est: Vec<PlanarState> = t
        .samples
        .iter()
        .map(|s| (&s.observed_estimate()).into())
        .collect();
    let (x0_truth, x0_est) = (
        t.samples[0].observed_truth(),
        t.samples[0].observed_estimate(),
    );
    let e = |p: Vec<PlanarState>, o: &[PlanarState]| prediction_error(&p, o, 1.0, PERIOD_S);
    [
        [
            e(pr.reduced(&x0_truth, &t.inputs).unwrap(), &truth),
            e(pr.reduced(&x0_est, &t.inputs).unwrap(), &est),
        ],
        [
            e(pr.full(&x0_truth, &t.inputs).unwrap(), &truth),
            e(pr.full(&x0_est, &t.inputs).unwrap(), &est),
        ],
    ]
}

/// The bounds on the planning model's 1 s RMS position error against the truth.
///
/// The model is the loop's x/y part exactly (the reference point integrates the planner's
/// input on the host as the model's e-state assumes; the LQR's gains are the model's) with
/// the one thing the hover model (4.8a) leaves out added: the lag between the LQR's rate
/// command and the body turning at it, as one first-order lag per axis of
/// `model::offboard_loop::LOOP_LAG_S` = 37 ms (the firmware's rate loop ≈ 20 ms, the
/// sampled host loop 5 ms, the estimate's age up to a 10 ms log period, the link 2 ms).
/// What is left is the difference between that lag and the real chain of delays (a pure
/// delay of the estimate and the motors' own dynamics): without the lag the model is
/// ≈ 11 mm behind after a 0.3 m/s step (δ·S), ≈ 3.3 mm RMS over the second; with it the
/// residual is the shape error of a first-order lag against a delay, well under a third of
/// that. So noise off every experiment ≤ 3 mm (the bound) and the mean too; the
/// model without the lag, printed next to it, must be worse (the lag earns its place);
/// noise on, besides, the random walk of the truth the LQR's noisy velocity estimate
/// drives (σ_v = 10 mm/s redrawn every 10 ms: mean square σ_v²·T·H/2 per axis over H = 1 s;
/// 3σ over both axes ≈ 3 mm): mean ≤ 7 mm.
const ACCEPT_MEAN_M: f64 = 3e-3;
const ACCEPT_WORST_M: f64 = 3e-3;
const ACCEPT_NOISY_MEAN_M: f64 = 7e-3;

#[tokio::test(start_paused = true)]
async fn offboard_planning_model_predicts_the_virtual_crazyflie() {
    let v = VehicleParams::default();
    let cfg = LqrConfig::default();
    let k = design(&v, &cfg).expect("lqr").solution.k;
    let pr = Predictor::offboard(&v, &k, PERIOD_S).expect("models");
    // The same model without the rate lag (1 µs: the hover model's instant rates).
    let no_lag = Predictor::offboard_with_lag(&v, &k, PERIOD_S, 1e-6).expect("models");
    assert!(
        pr.planning().is_none(),
        "off board the model is not reduced"
    );
    let flights = [
        ("off", false, 0.0),
        ("off, facing 1 rad", false, 1.0),
        ("on (defaults)", true, 0.0),
    ];
    println!(
        "| noise | experiment | planning model vs truth | without the lag | full loop vs truth | planning model vs estimates | full loop vs estimates |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|");
    let mut failures = Vec::new();
    for (label, noisy, yaw) in flights {
        let traces = fly(noisy, yaw).await;
        let (mut sum, mut sum_no_lag) = (0.0, 0.0);
        for t in &traces {
            // The bound discriminates: "the drone stays where it is" is far off.
            let truth: Vec<PlanarState> = t
                .samples
                .iter()
                .map(|s| (&s.observed_truth()).into())
                .collect();
            let still = prediction_error(&vec![truth[0]; truth.len()], &truth, 1.0, PERIOD_S);
            assert!(still.rms_position_m > 0.03, "{}: {still:?}", t.name);
            let e = evaluate(&pr, t);
            let e_no_lag = evaluate(&no_lag, t)[0][0].rms_position_m;
            sum_no_lag += e_no_lag;
            println!(
                "| {label} | {} | {} | {} | {} | {} | {} |",
                t.name,
                mm(e[0][0].rms_position_m),
                mm(e_no_lag),
                mm(e[1][0].rms_position_m),
                mm(e[0][1].rms_position_m),
                mm(e[1][1].rms_position_m),
            );
            let err = e[0][0].rms_position_m;
            sum += err;
            if !noisy && err > ACCEPT_WORST_M {
                failures.push(format!("noise {label}, {}: {} mm", t.name, mm(err)));
            }
        }
        let mean = sum / traces.len() as f64;
        let mean_no_lag = sum_no_lag / traces.len() as f64;
        println!(
            "| {label} | mean | {} | {} | | | |",
            mm(mean),
            mm(mean_no_lag)
        );
        if mean >= mean_no_lag {
            failures.push(format!(
                "noise {label}: the lag does not help ({} mm against {} mm)",
                mm(mean),
                mm(mean_no_lag)
            ));
        }
        let limit = if noisy {
            ACCEPT_NOISY_MEAN_M
        } else {
            ACCEPT_MEAN_M
        };
        if mean > limit {
            failures.push(format!("noise {label}: mean {} mm", mm(mean)));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
