//! The ladder step test (seed Section 4.3.1, Figure 4.7): one drone takes off, then its height
//! reference steps through `[ladder] heights_m`, each held for `hold_s`, then it lands.
//! Off-board it is flown by the host LQR/LQI in rate mode (the seed's test); on-board by the
//! firmware's PID cascade on hover setpoints, for comparison. Alongside the measured height it
//! computes the model-predicted response driven by the same references — off-board the
//! nonlinear rigid body (4.1) closed by the same LQR ([`super::predict`]), on-board the
//! 16-state closed-loop model (4.9) — and per-step metrics ([`super::step_metrics`]).
//! The metrics are taken twice: on the drone's estimate (what the controller flies on, and
//! all a real drone has; `stateEstimateZ` is logged at 1 mm resolution) and, for a virtual
//! drone, on its true height from the simulator ([`super::truth`]) — the figure that says
//! how well the drone really holds its height.
//! Everything goes to the MCAP log (`/ladder`, `/<drone>/state`, `/<drone>/setpoint`, …).
//!
//! Units: m, s; the control loop runs at 100 Hz and reports its measured period jitter.
//!
//! Exit events ([`super::exits`]: a signal, a panic) end the ladder early: the drone descends
//! from where it is over the landing time and stops (the run fails with the reason); a
//! further signal stops it at once. A virtual drone's truth is logged (`/<drone>/truth`).

use std::sync::Arc;
use std::time::Duration;

use serde::Serialize;
use tokio::sync::mpsc;

use crate::control::{OffboardLqr, Reference, ThrustMap};
use crate::link::LinkEnv;
use crate::model::{LinearDiscrete, onboard_model_with_thrust_slope};
use crate::profile::{FlightMode, LadderMode, Profile};
use crate::record::types::{LadderSample, LadderStepMetrics, Setpoint};
use crate::record::{
    EventKind, Logbook, Record, Recorder, RunInfo, StatsConfig,
    foxglove::{LogLevel, Time, Vector3},
};
use crate::time::RunClock;

use super::bringup::{self, DroneEvent, DroneLink};
use super::control;
use super::predict::{BodyState, predict};
use super::simfleet::SimFleet;
use super::step_metrics::{StepMetrics, step_metrics};
use super::telemetry::StateSample;

/// Control period, s.
const PERIOD_S: f64 = 0.01;

/// How to run a ladder.
#[derive(Clone, Debug)]
pub struct LadderOptions {
    pub virtual_time: bool,
    pub record: bool,
    pub record_dir: std::path::PathBuf,
    /// Serve the run live over Foxglove WebSocket on this address
    /// ([`crate::record::foxglove_ws`]).
    pub foxglove: Option<std::net::SocketAddr>,
    /// Print progress lines.
    pub print: bool,
    /// The process's exit events (`None`: not watched).
    pub exits: Option<Arc<super::exits::ExitWatch>>,
    /// Where TOCs are cached (the user's cache in every real run; tests point it elsewhere).
    pub toc_cache: crate::link::DiskTocCache,
}

/// One step's metrics plus how well the model predicted it.
#[derive(Clone, Debug, Serialize)]
pub struct LadderStep {
    pub index: usize,
    #[serde(flatten)]
    pub metrics: StepMetrics,
    /// RMS of measured − predicted height over the step, m.
    pub prediction_rms_m: Option<f64>,
    /// The same metrics on the virtual drone's true height (`None`: a real drone).
    pub true_metrics: Option<StepMetrics>,
}

/// The result of one ladder run (one mode).
#[derive(Clone, Debug, Serialize)]
pub struct LadderReport {
    pub profile: String,
    pub drone: String,
    pub mode: String,
    pub integral_action: bool,
    pub steps: Vec<LadderStep>,
    /// Largest |error| after settling over the steps at or above 0.3 m, m (estimate).
    pub max_error_after_settling_m: Option<f64>,
    /// The same on the virtual drone's true height, m (`None`: a real drone).
    pub max_true_error_after_settling_m: Option<f64>,
    /// Control loop period: mean and worst deviation from 10 ms, ms.
    pub loop_period_mean_ms: f64,
    pub loop_jitter_max_ms: f64,
    /// (t s, reference m, measured m, predicted m) at 100 Hz.
    #[serde(skip)]
    pub trace: Vec<(f64, f64, f64, Option<f64>)>,
    /// The virtual drone's true height at each `trace` sample, m (`None`: no truth).
    #[serde(skip)]
    pub true_heights_m: Vec<Option<f64>>,
    pub recording: Option<String>,
    /// Why the run is not usable (empty: fine).
    pub failures: Vec<String>,
}

/// Run the profile's ladder in the mode(s) it asks for.
pub async fn run(profile: &Profile, opts: &LadderOptions) -> Vec<LadderReport> {
    let modes: Vec<FlightMode> = match profile.ladder.mode {
        LadderMode::Offboard => vec![FlightMode::Offboard],
        LadderMode::Onboard => vec![FlightMode::Onboard],
        LadderMode::Both => vec![FlightMode::Offboard, FlightMode::Onboard],
    };
    let sim = SimFleet::boot(profile);
    let env = if sim.is_empty() {
        LinkEnv::default()
    } else {
        LinkEnv::with_sim(sim.opener())
    }
    .with_toc_cache(opts.toc_cache.clone())
    .with_positioning(super::positioning::PositioningEnv {
        config: profile.positioning.clone(),
        feed: super::mocap::PoseFeed::start(profile, &sim).await,
    });
    let mut out: Vec<LadderReport> = Vec::new();
    for mode in modes {
        if opts.exits.as_ref().is_some_and(|x| x.reason().is_some()) {
            break; // ending: no further mode flies
        }
        out.push(run_one(profile, mode, opts, &env, &sim).await);
    }
    sim.shutdown();
    out
}

fn say(opts: &LadderOptions, clock: &RunClock, text: &str) {
    if opts.print {
        super::exits::say_out(&format!("[{:7.2} s] {text}", clock.now_s()));
    }
}

async fn run_one(
    profile: &Profile,
    mode: FlightMode,
    opts: &LadderOptions,
    env: &LinkEnv,
    sim: &SimFleet,
) -> LadderReport {
    let clock = RunClock::start_now();
    let lp = &profile.ladder;
    let idx = lp
        .drone
        .as_ref()
        .and_then(|n| profile.drone_index(n))
        .unwrap_or(0);
    let drone = profile.drones[idx].clone();
    let mut report = LadderReport {
        profile: profile.name.clone(),
        drone: drone.name.clone(),
        mode: mode.to_string(),
        integral_action: mode == FlightMode::Offboard && profile.lqr.integral,
        steps: Vec::new(),
        max_error_after_settling_m: None,
        max_true_error_after_settling_m: None,
        loop_period_mean_ms: 0.0,
        loop_jitter_max_ms: 0.0,
        trace: Vec::new(),
        true_heights_m: Vec::new(),
        recording: None,
        failures: Vec::new(),
    };

    let mut run = RunInfo::new(format!("{}-ladder", profile.name), clock.start_unix_ns());
    run.profile_file = format!("{}.toml", profile.name);
    run.profile_text = profile.source.clone();
    run.mode = format!("ladder {mode}");
    run.solver = "none".into();
    run.drones = vec![drone.name.clone()];
    let recorder = if opts.record {
        match Recorder::create(&opts.record_dir, &run, &profile.record) {
            Ok(r) => Some(r),
            Err(e) => {
                report.failures.push(format!("recording: {e}"));
                None
            }
        }
    } else {
        None
    };
    report.recording = recorder.as_ref().map(|r| r.path().display().to_string());
    let (recorder, live_notes) =
        crate::record::foxglove_ws::attach(recorder, opts.foxglove, &profile.record);
    for (_, text) in &live_notes {
        say(opts, &clock, text);
    }
    let mut book = Logbook::with_stats(run, recorder, StatsConfig::default());
    let event = |book: &mut Logbook, level: LogLevel, kind: EventKind, text: &str| {
        let t = clock.now_ns();
        book.log(t, Record::event(t, level, kind, Some(&drone.name), text));
    };

    // Bring the drone up (connect, origin, telemetry).
    say(
        opts,
        &clock,
        &format!("{}: connecting on {}", drone.name, drone.uri),
    );
    let (tx, mut rx) = mpsc::unbounded_channel();
    tokio::spawn(bringup::bring_up(
        idx,
        drone.clone(),
        env.clone(),
        profile.flight.clone(),
        super::preflight::rules_of(profile),
        tx,
    ));
    let link: DroneLink = loop {
        match rx.recv().await {
            Some(DroneEvent::Ready(_, l)) => break *l,
            Some(DroneEvent::Failed(_, reason)) => {
                report
                    .failures
                    .push(format!("{} failed: {reason}", drone.name));
                event(&mut book, LogLevel::Error, EventKind::Connect, &reason);
                let (_, _) = book.finish();
                return report;
            }
            Some(DroneEvent::OriginSet(_, ok)) => {
                say(opts, &clock, &format!("origin set (converged: {ok})"));
            }
            Some(_) => {}
            None => {
                report
                    .failures
                    .push("bring-up ended without a result".into());
                return report;
            }
        }
    };
    event(&mut book, LogLevel::Info, EventKind::Connect, "connected");
    let cf = link.cf.clone();
    // A drone without auto-arming (Crazyflie 2.1 Brushless) is armed before the run.
    match super::preflight::arm_if_needed(&cf).await {
        Ok(true) => event(&mut book, LogLevel::Info, EventKind::Preflight, "armed"),
        Ok(false) => {}
        Err(e) => {
            event(&mut book, LogLevel::Error, EventKind::Preflight, &e);
            report.failures.push(format!("{}: {e}", drone.name));
            return report;
        }
    }

    let mut lqr = None;
    if mode == FlightMode::Offboard {
        if let Err(e) = control::set_rate_mode(&cf, true).await {
            report.failures.push(e);
            return report;
        }
        control::send_rpyt_zero(&cf).await;
        match OffboardLqr::new(&profile.vehicle, &profile.lqr) {
            Ok(l) => lqr = Some(l),
            Err(e) => {
                report.failures.push(format!("LQR design: {e}"));
                return report;
            }
        }
    }
    let map = ThrustMap::new(profile.lqr.thrust_map, &profile.vehicle);

    // The reference: take-off ramp to the first height, then the steps, then the landing ramp.
    let takeoff_s = profile.flight.takeoff_s;
    let heights = lp.heights_m.clone();
    let hold = lp.hold_s;
    let ladder_end_s = takeoff_s + hold * heights.len() as f64;
    let land_s = profile.flight.land_s * (heights.last().copied().unwrap_or(0.5) / 0.5).max(0.5);
    let z_ref_at = |t: f64| -> f64 {
        if t < takeoff_s {
            heights[0] * (t / takeoff_s).max(0.0)
        } else if t < ladder_end_s {
            heights[((t - takeoff_s) / hold) as usize]
        } else {
            let last = *heights.last().unwrap_or(&0.0);
            (last * (1.0 - (t - ladder_end_s) / land_s)).max(0.0)
        }
    };

    // Wait for a first state estimate: the start of the run and of the prediction.
    let mut latest: Option<StateSample> = None;
    while latest.is_none() {
        match tokio::time::timeout(Duration::from_secs(2), rx.recv()).await {
            Ok(Some(DroneEvent::State(_, s))) => latest = Some(s),
            Ok(Some(_)) => {}
            _ => {
                report
                    .failures
                    .push("no state estimate from the drone".into());
                return report;
            }
        }
    }
    let start = latest.unwrap_or_default();
    let xy = [start.position_m[0], start.position_m[1]];
    let yaw = drone.start_yaw_rad;
    let prediction = predicted_heights(profile, mode, &start, ladder_end_s + land_s, &z_ref_at);
    event(
        &mut book,
        LogLevel::Info,
        EventKind::Takeoff,
        "ladder take-off",
    );
    say(
        opts,
        &clock,
        &format!(
            "{} ladder ({}): take-off to {:.2} m, then {:?} m, {hold:.1} s each",
            drone.name,
            mode,
            heights[0],
            &heights[1..]
        ),
    );

    let t0 = tokio::time::Instant::now();
    let mut tick = tokio::time::interval(Duration::from_secs_f64(PERIOD_S));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut last_tick: Option<tokio::time::Instant> = None;
    let (mut period_sum, mut periods, mut jitter_max) = (0.0, 0u64, 0.0f64);
    let mut step_announced = usize::MAX;
    let mut truth = super::truth::TruthWatch::new(sim.clone(), std::iter::once(drone.name.clone()));
    // An exit event: (t s, height m) the early landing starts from.
    let mut abort: Option<(f64, f64)> = None;
    let mut stopped = false;
    loop {
        let now = tick.tick().await;
        if let Some(prev) = last_tick {
            let p = (now - prev).as_secs_f64() * 1e3;
            period_sum += p;
            periods += 1;
            jitter_max = jitter_max.max((p - PERIOD_S * 1e3).abs());
        }
        last_tick = Some(now);
        while let Ok(ev) = rx.try_recv() {
            if let DroneEvent::State(_, s) = ev {
                latest = Some(s);
                let t = clock.now_ns();
                book.log(
                    t,
                    Record::State {
                        drone: drone.name.clone(),
                        msg: crate::record::types::DroneState {
                            timestamp: Time::from_ns(t),
                            cf_time_ms: s.cf_time_ms,
                            position_m: Vector3::from_array(s.position_m),
                            velocity_mps: Vector3::from_array(s.velocity_mps),
                            roll_rad: s.attitude_rad[0],
                            pitch_rad: s.attitude_rad[1],
                            yaw_rad: s.attitude_rad[2],
                        },
                    },
                );
            }
        }
        let t = (now - t0).as_secs_f64();
        let tn = clock.now_ns();
        for r in truth.sample(tn) {
            book.log(tn, r);
        }
        if let Some(req) = opts.exits.as_ref().and_then(|x| x.poll()) {
            use super::exits::ExitRequest;
            match req {
                ExitRequest::LandAndEnd { reason } => {
                    let z = latest.map_or(z_ref_at(t), |s| s.position_m[2].max(0.0));
                    abort.get_or_insert((t, z));
                    let text = format!("{reason}: landing and ending the ladder");
                    event(&mut book, LogLevel::Error, EventKind::Failsafe, &text);
                    say(opts, &clock, &text);
                    report.failures.push(format!("ended early: {reason}"));
                }
                ExitRequest::StopAll { reason } => {
                    let text = format!("{reason} again: emergency stop");
                    event(&mut book, LogLevel::Error, EventKind::Failsafe, &text);
                    say(opts, &clock, &text);
                    for h in super::estop::stop_every_drone(vec![cf.clone()]) {
                        let _ = h.await;
                    }
                    stopped = true;
                    break;
                }
            }
        }
        let z_ref = match abort {
            // The descent goes on 5 cm below the floor, so the drone is on the floor (not
            // hovering a centimetre above it on a biased estimate) when its motors stop.
            Some((ta, za)) => (za * (1.0 - (t - ta) / land_s.max(0.5))).max(-0.05),
            None => z_ref_at(t),
        };
        let Some(state) = latest else { continue };
        let k = if t >= takeoff_s && t < ladder_end_s {
            ((t - takeoff_s) / hold) as usize
        } else {
            usize::MAX
        };
        if k != step_announced && k != usize::MAX {
            step_announced = k;
            say(
                opts,
                &clock,
                &format!(
                    "step {}: reference {:.2} m (measured {:.3} m)",
                    k, heights[k], state.position_m[2]
                ),
            );
        }
        let cmd = match lqr.as_mut() {
            Some(l) => {
                let reference = Reference {
                    position_m: [xy[0], xy[1], z_ref],
                    yaw_rad: yaw,
                    ..Default::default()
                };
                control::send_offboard(&cf, l, &map, &state, &reference, PERIOD_S)
                    .await
                    .0
            }
            None => {
                let v = control::hold_velocity(xy, state.position_m);
                control::send_hover(&cf, v, state.attitude_rad[2], z_ref)
                    .await
                    .0
            }
        };
        let tn = clock.now_ns();
        book.log(
            tn,
            Record::Setpoint {
                drone: drone.name.clone(),
                msg: Setpoint {
                    timestamp: Time::from_ns(tn),
                    command: cmd,
                },
            },
        );
        let predicted = prediction
            .as_ref()
            .and_then(|p| p.get((t / PERIOD_S).round() as usize).copied());
        let true_z = truth.latest(&drone.name).map(|s| s.position_m[2]);
        report
            .trace
            .push((t, z_ref, state.position_m[2], predicted));
        report.true_heights_m.push(true_z);
        book.log(
            tn,
            Record::Ladder(LadderSample {
                timestamp: Time::from_ns(tn),
                drone: drone.name.clone(),
                step_index: k.min(heights.len()) as u32,
                reference_m: z_ref,
                measured_m: state.position_m[2],
                predicted_m: predicted,
                true_m: true_z,
                step: None,
            }),
        );
        let (landing, land_t0, land_dur) = match abort {
            Some((ta, _)) => (true, ta, land_s.max(0.5)),
            None => (t >= ladder_end_s, ladder_end_s, land_s),
        };
        if landing
            && (t >= land_t0 + land_dur + 2.0
                || (t >= land_t0 + land_dur
                    && state.position_m[2] < 0.03
                    && state.velocity_mps[2].abs() < 0.1))
        {
            break;
        }
    }
    if lqr.is_some() && !stopped {
        control::send_rpyt_zero(&cf).await;
    }
    control::send_stop(&cf).await;
    // The log ends on the drone's final true state (at most 0.5 s to come to rest).
    for _ in 0..50 {
        let tn = clock.now_ns();
        for r in truth.sample(tn) {
            book.log(tn, r);
        }
        if truth.all_down() {
            break;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    if mode == FlightMode::Offboard
        && let Err(e) = control::set_rate_mode(&cf, false).await
    {
        event(&mut book, LogLevel::Warning, EventKind::Mode, &e);
    }
    event(&mut book, LogLevel::Info, EventKind::Land, "ladder landed");
    say(opts, &clock, "landed");

    // Metrics per step, from the trace.
    let mut worst = None::<f64>;
    let mut worst_true = None::<f64>;
    for (k, &h) in heights.iter().enumerate() {
        let ts = if k == 0 {
            0.0
        } else {
            takeoff_s + hold * k as f64
        };
        let te = takeoff_s + hold * (k + 1) as f64;
        let from = if k == 0 { 0.0 } else { heights[k - 1] };
        let samples: Vec<(f64, f64)> = report
            .trace
            .iter()
            .filter(|(t, ..)| *t >= ts && *t < te)
            .map(|(t, _, z, _)| (*t, *z))
            .collect();
        // The take-off's settled hover counts from the end of its ramp.
        let steady_after = lp.steady_after_s + if k == 0 { takeoff_s } else { 0.0 };
        let Some(m) = step_metrics(&samples, ts, from, h, lp.settle_band_m, steady_after) else {
            continue;
        };
        let true_samples: Vec<(f64, f64)> = report
            .trace
            .iter()
            .zip(&report.true_heights_m)
            .filter(|((t, ..), _)| *t >= ts && *t < te)
            .filter_map(|((t, ..), z)| z.map(|z| (*t, z)))
            .collect();
        // Truth for the whole step, or no true metrics (a real drone has none).
        let true_metrics = (true_samples.len() == samples.len())
            .then(|| step_metrics(&true_samples, ts, from, h, lp.settle_band_m, steady_after))
            .flatten();
        let pred: Vec<f64> = report
            .trace
            .iter()
            .filter(|(t, ..)| *t >= ts && *t < te)
            .filter_map(|(_, _, z, p)| p.map(|p| (z - p).powi(2)))
            .collect();
        let prediction_rms_m =
            (!pred.is_empty()).then(|| (pred.iter().sum::<f64>() / pred.len() as f64).sqrt());
        if h >= 0.3 - 1e-9 {
            worst = Some(worst.map_or(m.max_error_after_settling_m, |w| {
                w.max(m.max_error_after_settling_m)
            }));
            if let Some(tm) = &true_metrics {
                let e = tm.max_error_after_settling_m;
                worst_true = Some(worst_true.map_or(e, |w| w.max(e)));
            }
        }
        let tn = clock.now_ns();
        book.log(
            tn,
            Record::Ladder(LadderSample {
                timestamp: Time::from_ns(tn),
                drone: drone.name.clone(),
                step_index: k as u32,
                reference_m: h,
                measured_m: samples.last().map_or(f64::NAN, |s| s.1),
                predicted_m: None,
                true_m: true_samples.last().map(|s| s.1),
                step: Some(LadderStepMetrics {
                    step_index: k as u32,
                    from_m: m.from_m,
                    to_m: m.to_m,
                    rise_time_s: m.rise_time_s,
                    overshoot_pct: m.overshoot_pct,
                    settling_time_s: m.settling_time_s,
                    steady_state_error_m: m.steady_state_error_m,
                    max_error_after_settling_m: m.max_error_after_settling_m,
                    model_rms_error_m: prediction_rms_m,
                    true_max_error_after_settling_m: true_metrics
                        .as_ref()
                        .map(|t| t.max_error_after_settling_m),
                    true_steady_state_error_m: true_metrics
                        .as_ref()
                        .map(|t| t.steady_state_error_m),
                }),
            }),
        );
        report.steps.push(LadderStep {
            index: k,
            metrics: m,
            prediction_rms_m,
            true_metrics,
        });
    }
    report.max_error_after_settling_m = worst;
    report.max_true_error_after_settling_m = worst_true;
    report.loop_period_mean_ms = period_sum / periods.max(1) as f64;
    report.loop_jitter_max_ms = jitter_max;
    drop(link);
    let (_, rec) = book.finish();
    if let Some(Err(e)) = rec {
        report.failures.push(format!("recording: {e}"));
    }
    report
}

/// The model's height response to the same references, sampled every control period.
fn predicted_heights(
    profile: &Profile,
    mode: FlightMode,
    start: &StateSample,
    duration_s: f64,
    z_ref_at: &dyn Fn(f64) -> f64,
) -> Option<Vec<f64>> {
    match mode {
        FlightMode::Offboard => {
            let body = BodyState {
                position_m: [
                    start.position_m[0],
                    start.position_m[1],
                    start.position_m[2].max(0.0),
                ],
                velocity_mps: [0.0; 3],
                attitude_rad: [0.0, 0.0, start.attitude_rad[2]],
            };
            let xy = [start.position_m[0], start.position_m[1]];
            let yaw = start.attitude_rad[2];
            predict(&profile.vehicle, &profile.lqr, body, duration_s, |t| {
                Reference {
                    position_m: [xy[0], xy[1], z_ref_at(t)],
                    yaw_rad: yaw,
                    ..Default::default()
                }
            })
            .ok()
            .map(|v| v.into_iter().map(|(_, s)| s.position_m[2]).collect())
        }
        FlightMode::Onboard => {
            // The linear closed-loop model (4.9) from rest, z reference as its input.
            // With the thrust map the profile chooses, linearised at hover.
            let slope = ThrustMap::new(profile.lqr.thrust_map, &profile.vehicle)
                .slope_n_per_unit(profile.vehicle.hover_thrust_n());
            let m = onboard_model_with_thrust_slope(&profile.vehicle, &profile.firmware, slope)
                .discretise(PERIOD_S)
                .ok()?;
            let n = m.a_d().nrows();
            let zi = m.states.iter().position(|s| *s == "z_m")?;
            let ticks = (duration_s / PERIOD_S).ceil() as usize + 1;
            let mut x = nalgebra::DVector::<f64>::zeros(n);
            x[zi] = start.position_m[2];
            let mut out = Vec::with_capacity(ticks);
            for k in 0..ticks {
                out.push(x[zi]);
                let u =
                    nalgebra::DVector::from_vec(vec![z_ref_at(k as f64 * PERIOD_S), 0.0, 0.0, 0.0]);
                x = m.a_d() * &x + m.b_d() * u;
            }
            Some(out)
        }
    }
}

impl std::fmt::Display for LadderReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "Ladder of {} ({}, {}{}):",
            self.drone,
            self.profile,
            self.mode,
            if self.integral_action { ", LQI" } else { "" }
        )?;
        writeln!(
            f,
            "  step  from→to m   rise s  overshoot %  settle s  ss error mm  max err after settle mm  model RMS mm  true: ss error mm  max err mm"
        )?;
        let o = |v: Option<f64>, s: f64| v.map_or("-".to_string(), |x| format!("{:.2}", x * s));
        for s in &self.steps {
            let m = &s.metrics;
            let t = s.true_metrics.as_ref();
            writeln!(
                f,
                "  {:>4}  {:.2}→{:.2}  {:>7}  {:>11.1}  {:>8}  {:>11.1}  {:>23.1}  {:>12}  {:>17}  {:>10}",
                s.index,
                m.from_m,
                m.to_m,
                o(m.rise_time_s, 1.0),
                m.overshoot_pct,
                o(m.settling_time_s, 1.0),
                m.steady_state_error_m * 1e3,
                m.max_error_after_settling_m * 1e3,
                o(s.prediction_rms_m, 1e3),
                o(t.map(|t| t.steady_state_error_m), 1e3),
                o(t.map(|t| t.max_error_after_settling_m), 1e3),
            )?;
        }
        writeln!(
            f,
            "  max height error after settling (≥ 0.30 m): {} on the estimate, {} on the true height",
            o(self.max_error_after_settling_m, 1e3) + " mm",
            o(self.max_true_error_after_settling_m, 1e3) + " mm"
        )?;
        writeln!(
            f,
            "  control loop: mean period {:.3} ms, worst jitter {:.3} ms",
            self.loop_period_mean_ms, self.loop_jitter_max_ms
        )?;
        if let Some(p) = &self.recording {
            writeln!(f, "  recording: {p}")?;
        }
        for e in &self.failures {
            writeln!(f, "  FAILED: {e}")?;
        }
        Ok(())
    }
}
