//! Issue acceptance: the prediction error of the reduced planning model (6.9) — and of the
//! full on-board model (4.9) it was reduced from — against a virtual Crazyflie flown through
//! crazyflie-lib exactly as the on-board mode flies it (hover setpoints from
//! `mission::control::send_hover`, state estimates from the console's 10 ms state block).
//!
//! Each flight takes off to 0.5 m, then runs x/y velocity-reference experiments (steps and
//! sequences), each from a settled hover. For each experiment both models are simulated
//! open loop from the state at its start under the references that were sent, and compared
//! over 1 s and 3 s with what followed: from the true state against the truth (the model's
//! own error) and from the estimate against the estimates (what the planner sees). The
//! planner also predicts from moving, tilted states, so 1 s windows starting mid-experiment
//! (every 0.5 s) are checked too ("flying starts"). Flights: noise off at yaw 0, noise off
//! facing 1 rad (the world-frame tilt mapping of `state_from_measurement`), noise on.
//! `cargo test --test validate_prediction -- --nocapture` prints the tables.

mod validate_support;

use cfswarm::model::validate::{
    ObservedState, PlanarState, PredictionError, Predictor, prediction_error,
};
use cfswarm::sim::NoiseConfig;
use cfswarm::vehicle::{FirmwareGains, VehicleParams};
use validate_support::{Drone, PERIOD_S, Sample, boot, params};

/// Length of each experiment's reference sequence, s.
const EXPERIMENT_S: f64 = 3.0;
/// Hover with zero velocity reference before each experiment, s.
const SETTLE_S: f64 = 3.0;

/// The experiments: name and world-frame velocity reference [vx, vy] (m/s) at time t (s).
/// Amplitudes stay at or below 0.3 m/s: 25°/(m/s) × 0.3 m/s = 7.5° of tilt target, well
/// inside the firmware's 20° roll/pitch limit, so the linear models apply.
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

/// One recorded experiment: samples 0..=N and the reference sent at samples 0..N.
struct Trace {
    name: &'static str,
    samples: Vec<Sample>,
    inputs: Vec<[f64; 2]>,
}

async fn fly(noise: bool, yaw_rad: f64) -> Vec<Trace> {
    let d: Drone = boot(params("predict", noise, [0.0, 0.0], yaw_rad)).await;
    d.onboard_takeoff(0.5, 2.0).await;
    let n = (EXPERIMENT_S / PERIOD_S).round() as usize;
    let mut traces = Vec::new();
    for (name, profile) in EXPERIMENTS {
        d.onboard((SETTLE_S / PERIOD_S).round() as usize, |_, _| {
            ([0.0; 2], 0.5)
        })
        .await;
        let rec = d
            .onboard(n + 1, |k, _| (profile(k as f64 * PERIOD_S), 0.5))
            .await;
        let (samples, mut inputs): (Vec<Sample>, Vec<[f64; 2]>) = rec.into_iter().unzip();
        inputs.truncate(n);
        traces.push(Trace {
            name,
            samples,
            inputs,
        });
    }
    traces
}

/// Starts of the 1 s flying-start windows, samples (0 is the start from hover).
const WINDOW_STARTS: [usize; 5] = [0, 50, 100, 150, 200];

/// Errors of one model from one source over 1 s and 3 s.
#[derive(Clone, Copy, Debug)]
struct Row {
    one_s: PredictionError,
    three_s: PredictionError,
}

/// [reduced, full] × [truth → truth, estimate → estimates] for the window of `t` starting
/// at sample `k0`.
fn evaluate(pr: &Predictor, t: &Trace, k0: usize) -> [[Row; 2]; 2] {
    let samples = &t.samples[k0..];
    let inputs = &t.inputs[k0..];
    let truth: Vec<PlanarState> = samples
        .iter()
        .map(|s| (&s.observed_truth()).into())
        .collect();
    let est: Vec<PlanarState> = samples
        .iter()
        .map(|s| (&s.observed_estimate()).into())
        .collect();
    let (x0_truth, x0_est) = (samples[0].observed_truth(), samples[0].observed_estimate());
    let errors = |pred: Vec<PlanarState>, observed: &[PlanarState]| Row {
        one_s: prediction_error(&pred, observed, 1.0, PERIOD_S),
        three_s: prediction_error(&pred, observed, 3.0, PERIOD_S),
    };
    let reduced = |x0| pr.reduced(x0, inputs).expect("reduced");
    let full = |x0| pr.full(x0, inputs).expect("full");
    [
        [
            errors(reduced(&x0_truth), &truth),
            errors(reduced(&x0_est), &est),
        ],
        [errors(full(&x0_truth), &truth), errors(full(&x0_est), &est)],
    ]
}

/// Resolution of the logged estimate (`stateEstimateZ`): position 1 mm, velocity 1 mm/s;
/// the compressed quaternion's 9-bit components (step (1/√2)/511) give an angle error of
/// about 0.8 mrad (1σ, uniform rounding of two components).
const Q_POSITION_M: f64 = 1e-3;
const Q_VELOCITY_MPS: f64 = 1e-3;
const SIGMA_QUATERNION_RAD: f64 = 0.8e-3;

/// The terms of the error budget that do not depend on the experiment.
#[derive(Debug)]
struct Budget {
    /// The reduction's own 1 s RMS position error per m/s of step (m per m/s = s); 0 for (4.9).
    reduction_s: f64,
    /// Lag the linear models leave out, s (rate loop + half periods of the sampled loops).
    lag_s: f64,
    /// Rate-loop part of `lag_s`, s.
    rate_lag_s: f64,
    /// RMS over 1 s of the model's position response to a unit initial velocity error (s)
    /// and to a unit initial tilt error (m/rad).
    gain_velocity_s: f64,
    gain_tilt_m: f64,
}

/// # The bound on the 1 s RMS position error
///
/// An error budget, one term per known simplification; every figure is computed here from
/// the vehicle, the gains and the noise settings (values for the defaults in brackets).
///
/// 1. **The reduction's own error.** (6.9) differs from (4.9) by ρ = 1 s RMS position error
///    per m/s of reference step (`AxisReduction::rms_1s`, [1.0 mm per m/s]); the models are
///    linear, so a window with reference steps of summed size S = Σ|Δu| (vector norm; 0.3
///    m/s for one step) gets ρ·S. For (4.9) itself this term is 0.
/// 2. **The ideal inner loop** of (4.7a)/(4.9). The firmware's 500 Hz rate PID (K_p = 250,
///    K_d = 2.5 per deg/s, derivative on the measured rate) acts through the mixer (half the
///    command per motor), four motors at arm/√2 and the larger of I_xx, I_yy: the rate
///    follows its reference as a first-order lag δ_r = (1 + b·K_d)/(b·K_p) [19.8 ms], b the
///    angular acceleration per command unit (in deg/s). The sim's first-order motors
///    (τ = 12.5 ms) sit inside that loop: they change its damping, not its low-frequency lag,
///    so δ_r covers them. The models also treat the 500 Hz attitude and 100 Hz velocity
///    loops as continuous: half a period each, δ = δ_r + 1 ms + 5 ms [25.8 ms]. A lag δ
///    delays the velocity response, so the position falls behind by at most δ·S while the
///    velocity rises; the velocity loop (PI on velocity with two integrations to position:
///    type 2) then removes the offset, its low-frequency delay not depending on inner lags.
///    So the RMS over 1 s stays below δ·S. Noise off: (ρ + δ)·S [8.0 mm for 0.3 m/s]. A
///    flying start also counts the steps before the window (see [`steps_mps`]): the model
///    restarts from the observed state, but the inner states their transients left behind
///    are not observed.
/// 3. **Estimator noise** ([`NoiseConfig`]), 3σ of independent terms per axis, root-sum-
///    squared over x and y:
///    - the firmware flies on its noisy velocity estimate (σ_v, redrawn every T = 10 ms), so
///      the true drone random-walks: mean square over the window H σ_v²·T·H/2;
///    - compared with the estimates, besides: the initial position error (σ_p, a constant
///      offset over the window) and each compared sample's own (σ_p again), both with the
///      log's 1 mm resolution; the initial velocity and tilt errors (σ_v, σ_θ, plus the
///      log resolution) propagated by the model, G_v·σ_v and G_θ·σ_θ (G: RMS over 1 s of
///      the model's response to a unit initial error); the estimate's random-walk drift
///      since the window's start, mean square σ_d²·H/2.
///
///    Bound = (ρ + δ)·S + 3·σ [noise on, one 0.3 m/s step: 11 mm against the truth, 30 mm
///    against the estimates; noise off against the estimates, from the log's resolution
///    alone: 10 mm].
fn bound_m(b: &Budget, steps_mps: f64, noise: &NoiseConfig, vs_estimates: bool) -> f64 {
    let horizon_s = 1.0;
    let mut var = noise.velocity_std_mps.powi(2) * PERIOD_S * horizon_s / 2.0;
    if vs_estimates {
        let sp2 = noise.position_std_m.powi(2) + Q_POSITION_M.powi(2) / 12.0;
        let sv2 = noise.velocity_std_mps.powi(2) + Q_VELOCITY_MPS.powi(2) / 12.0;
        let st2 = noise.attitude_std_rad.powi(2) + SIGMA_QUATERNION_RAD.powi(2);
        var += 2.0 * sp2
            + b.gain_velocity_s.powi(2) * sv2
            + b.gain_tilt_m.powi(2) * st2
            + noise.xy_drift_m_per_sqrt_s.powi(2) * horizon_s / 2.0;
    }
    (b.reduction_s + b.lag_s) * steps_mps + 3.0 * (2.0 * var).sqrt()
}

fn budget(pr: &Predictor, reduced: bool) -> Budget {
    let v = VehicleParams::default();
    let g = FirmwareGains::default();
    let inertia = v.inertia_kg_m2[0].max(v.inertia_kg_m2[1]);
    let arm = v.arm_m / std::f64::consts::SQRT_2;
    // rad/s² per command unit: ½ command per motor, 4 motors, N per unit, lever, inertia.
    let b = 0.5 * 4.0 * (v.thrust_max_per_motor_n / 65535.0) * arm / inertia;
    let deg = 180.0 / std::f64::consts::PI;
    let (kp, kd) = (b * g.rate_rp.kp * deg, b * g.rate_rp.kd * deg);
    let rate_lag_s = (1.0 + kd) / kp;
    let lag_s = rate_lag_s + 0.5 / 500.0 + 0.5 * PERIOD_S;
    let reduction_s = if reduced {
        pr.planning()
            .expect("the on-board model is reduced")
            .reduction
            .iter()
            .map(|r| r.rms_1s[0])
            .fold(0.0, f64::max)
    } else {
        0.0
    };
    let unit = |x0: ObservedState| {
        let n = (1.0 / PERIOD_S).round() as usize;
        let pred = pr.reduced(&x0, &vec![[0.0; 2]; n]).expect("reduced");
        let rest = PlanarState::default();
        let zero = vec![rest; n + 1];
        prediction_error(&pred, &zero, 1.0, PERIOD_S).rms_position_m
    };
    Budget {
        reduction_s,
        lag_s,
        rate_lag_s,
        gain_velocity_s: unit(ObservedState {
            velocity_mps: [1.0, 0.0, 0.0],
            ..ObservedState::default()
        }),
        gain_tilt_m: unit(ObservedState {
            attitude_rad: [0.0, 1.0, 0.0],
            ..ObservedState::default()
        }),
    }
}

/// Summed size of the reference steps (vector norm, the first input a step from rest) from
/// the experiment's start to the end of the 1 s window starting at sample `k0`. Steps
/// before the window count too: their transients (and the lag error they leave in the
/// unmodelled inner states) may still be under way when the model is restarted.
fn steps_mps(inputs: &[[f64; 2]], k0: usize) -> f64 {
    let n = (k0 + (1.0 / PERIOD_S).round() as usize).min(inputs.len());
    let mut prev = [0.0; 2];
    let mut sum = 0.0;
    for u in &inputs[..n] {
        sum += ((u[0] - prev[0]).powi(2) + (u[1] - prev[1]).powi(2)).sqrt();
        prev = *u;
    }
    sum
}

fn mm(x: f64) -> String {
    format!("{:.2}", x * 1000.0)
}

const MODELS: [&str; 2] = ["reduced (6.9)", "full (4.9)"];
const COMPARED: [&str; 2] = ["truth", "estimates"];

#[tokio::test(start_paused = true)]
async fn reduced_model_predicts_the_virtual_crazyflie_within_its_error_budget() {
    let pr = Predictor::new(
        &VehicleParams::default(),
        &FirmwareGains::default(),
        PERIOD_S,
    )
    .expect("models");
    let budgets = [budget(&pr, true), budget(&pr, false)];
    println!(
        "budget: reduction {:.2} mm per m/s, lag {:.1} ms (rate loop {:.1} ms), G_v {:.3} s, \
         G_θ {:.3} m/rad",
        budgets[0].reduction_s * 1e3,
        budgets[0].lag_s * 1e3,
        budgets[0].rate_lag_s * 1e3,
        budgets[0].gain_velocity_s,
        budgets[0].gain_tilt_m
    );
    let flights = [
        ("off", false, 0.0),
        ("off, facing 1 rad", false, 1.0),
        ("on (defaults)", true, 0.0),
    ];
    let mut summary = Vec::new();
    let mut failures = Vec::new();
    for (label, noisy, yaw) in flights {
        let noise = if noisy {
            NoiseConfig::default()
        } else {
            NoiseConfig::zero()
        };
        let traces = fly(noisy, yaw).await;
        println!(
            "\nnoise {label}: RMS prediction error from hover, over 1 s / 3 s — position mm, \
             velocity mm/s"
        );
        println!(
            "| experiment | model | compared with | pos 1 s | pos 3 s | vel 1 s | vel 3 s | \
             bound 1 s |"
        );
        println!("|---|---|---|---:|---:|---:|---:|---:|");
        // [model][compared] → (from-hover rows, worst flying-start 1 s error and its bound).
        let mut hover_rows = vec![vec![Vec::new(); 2]; 2];
        let mut flying = [[(0.0f64, 0.0f64); 2]; 2];
        for t in &traces {
            // Estimate and truth share the sample grid (the truth is read when the logged
            // estimate arrives: the firmware tick after it, plus the virtual radio's few
            // 1 ms transactions of delivery).
            for s in &t.samples {
                let lag_ms = (s.truth.time_ns / 1_000_000) as i64 - s.est.cf_time_ms as i64;
                assert!(
                    (0..=5).contains(&lag_ms),
                    "truth {lag_ms} ms after the estimate"
                );
            }
            // The bound discriminates: "the drone stays where it is" would break it.
            let truth: Vec<PlanarState> = t
                .samples
                .iter()
                .map(|s| (&s.observed_truth()).into())
                .collect();
            let stay = vec![truth[0]; truth.len()];
            let still = prediction_error(&stay, &truth, 1.0, PERIOD_S).rms_position_m;
            let b = bound_m(&budgets[0], steps_mps(&t.inputs, 0), &noise, false);
            assert!(
                still > 3.0 * b,
                "{}: staying put is off by only {still}",
                t.name
            );
            for k0 in WINDOW_STARTS {
                let rows = evaluate(&pr, t, k0);
                let s = steps_mps(&t.inputs, k0);
                for m in 0..2 {
                    for c in 0..2 {
                        let r = rows[m][c];
                        let bound = bound_m(&budgets[m], s, &noise, c == 1);
                        let e = r.one_s.rms_position_m;
                        if k0 == 0 {
                            println!(
                                "| {} | {} | {} | {} | {} | {} | {} | {} |",
                                t.name,
                                MODELS[m],
                                COMPARED[c],
                                mm(e),
                                mm(r.three_s.rms_position_m),
                                mm(r.one_s.rms_velocity_mps),
                                mm(r.three_s.rms_velocity_mps),
                                mm(bound),
                            );
                            hover_rows[m][c].push(r);
                        } else if e > flying[m][c].0 {
                            flying[m][c] = (e, bound);
                        }
                        // The assertion is on the reduced model, the planner's.
                        if m == 0 && e >= bound {
                            failures.push(format!(
                                "noise {label}, {} from {:.1} s vs {}: {} mm ≥ {} mm",
                                t.name,
                                k0 as f64 * PERIOD_S,
                                COMPARED[c],
                                mm(e),
                                mm(bound)
                            ));
                        }
                    }
                }
            }
        }
        summary.push((label, hover_rows, flying));
    }
    println!("\nsummary: mean (worst) over the experiments, position mm, velocity mm/s");
    println!(
        "| noise | model | compared with | pos 1 s | pos 3 s | vel 1 s | vel 3 s | worst flying \
         start, pos 1 s (its bound) |"
    );
    println!("|---|---|---|---:|---:|---:|---:|---:|");
    for (label, rows, flying) in &summary {
        for m in 0..2 {
            for c in 0..2 {
                let rows = &rows[m][c];
                let stat = |f: fn(&Row) -> f64| {
                    let mean = rows.iter().map(f).sum::<f64>() / rows.len() as f64;
                    let worst = rows.iter().map(f).fold(0.0, f64::max);
                    format!("{} ({})", mm(mean), mm(worst))
                };
                let (worst, bound) = flying[m][c];
                println!(
                    "| {label} | {} | {} | {} | {} | {} | {} | {} ({}) |",
                    MODELS[m],
                    COMPARED[c],
                    stat(|r| r.one_s.rms_position_m),
                    stat(|r| r.three_s.rms_position_m),
                    stat(|r| r.one_s.rms_velocity_mps),
                    stat(|r| r.three_s.rms_velocity_mps),
                    mm(worst),
                    mm(bound),
                );
            }
        }
    }
    assert!(failures.is_empty(), "over budget: {failures:#?}");
}
