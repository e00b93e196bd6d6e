//! The mission task: owns the fleet, runs the fixed-rate control loop, the planner ticks, the
//! separation monitor and the recording, applies the operator's [`Action`]s and publishes
//! [`Snapshot`]s. One task, one owner of truth; the UI and the headless script only send
//! actions and read snapshots.
//!
//! Rates: control loop at 100 Hz (off-board LQR every tick, on-board setpoints at
//! `flight.setpoint_rate_hz`), planner every `mpc.period_s`, separation/snapshot at 20 Hz,
//! scene/tf at 10 Hz, link statistics at 1 Hz. Time is tokio's clock (virtual in tests and
//! `--fast`), reported as seconds since the run's start.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use tokio::sync::{mpsc, watch};
use tokio::time::MissedTickBehavior;

use crate::control::{OffboardLqr, Reference, ThrustMap};
use crate::link::LinkEnv;
use crate::plan::{PlanModel, SolverKind};
use crate::profile::{FlightMode, Profile};
use crate::record::types::{DroneState, DroneStatus, LinkStats, Setpoint, Target};
use crate::record::{
    EventKind, FlightSummary, Logbook, Record, Recorder, RecordingReport, RunInfo, StatsConfig,
    foxglove::{LogLevel, Time, Vector3},
    scene,
};
use crate::time::RunClock;

use super::bringup::{self, DroneEvent};
use super::control::{self, hold_velocity};
use super::exits::{ExitRequest, ExitWatch};
use super::fleet::{DroneFlight, DroneSlot, TRAIL_LEN, battery_name, supervisor_name};
use super::guard::FleetGuard;
use super::inject::{FaultKind, InjectedFault};
use super::planning::{AgentInput, PlannerLink};
use super::separation::SeparationMonitor;
use super::simfleet::SimFleet;
use super::snapshot::{
    Action, AlarmLevel, EstimatorView, EventLevel, EventLine, LinkState, Phase, Snapshot,
};
use super::truth::{TruthEnd, TruthWatch};

/// Control loop period, s.
pub const CONTROL_PERIOD_S: f64 = 0.01;
/// Snapshot / separation period, in control ticks (20 Hz).
const VIEW_EVERY: u64 = 5;
/// Scene / tf period, in control ticks (10 Hz).
const SCENE_EVERY: u64 = 10;
/// Events kept for the screen.
const EVENTS_KEPT: usize = 300;
/// After the take-off ramp, settle this long before counting as flying, s.
const TAKEOFF_SETTLE_S: f64 = 1.0;
/// Landing ends (motors off) below this estimated height, m, when the estimated vertical
/// speed is below `LANDED_VZ_MPS` (at rest on the floor: cutting the motors higher drops the
/// drone — from 6 cm it lands at about 1 m/s) …
const LANDED_Z_M: f64 = 0.03;
const LANDED_VZ_MPS: f64 = 0.1;
/// … or this long after the ramp ended, s.
const LAND_TIMEOUT_S: f64 = 2.0;
/// Emergency-stop watchdog ping period, in control ticks (250 ms: four pings per the
/// firmware's 1000 ms timeout, `supervisor.c`), when `flight.emergency_stop_watchdog` is on.
const WATCHDOG_PING_EVERY: u64 = 25;
/// A drone this far outside the arena lands (geofence failsafe), m.
const GEOFENCE_SLACK_M: f64 = 0.3;

/// How a mission runs.
#[derive(Clone, Debug)]
pub struct MissionOptions {
    pub mode: FlightMode,
    pub solver: SolverKind,
    /// Virtual time (tokio paused clock): the planner result is awaited, not polled.
    pub virtual_time: bool,
    /// Record to MCAP (in `record_dir`).
    pub record: bool,
    pub record_dir: PathBuf,
    /// What the recording says the run was (`fly`, `headless`, `ladder`).
    pub run_kind: String,
    /// A fault to inject (test-only, [`super::inject`]); `None` in every real flight.
    pub inject: Option<InjectedFault>,
}

impl MissionOptions {
    /// Options from the profile's own settings.
    pub fn from_profile(profile: &Profile) -> Self {
        Self {
            mode: profile.mode,
            solver: profile.mpc.solver,
            virtual_time: false,
            record: profile.record.enabled,
            record_dir: profile.record.dir.clone(),
            run_kind: "fly".into(),
            inject: None,
        }
    }
}

/// What a finished mission reports.
pub struct MissionReport {
    pub summary: FlightSummary,
    pub recording: Option<Result<RecordingReport, String>>,
    /// Drones that failed or were lost: (name, reason).
    pub failed: Vec<(String, String)>,
    /// Smallest separation (t s, drone a, drone b, m).
    pub min_separation: Option<(f64, String, String, f64)>,
    pub delta_m: f64,
    pub planner_calls: u64,
    pub deadline_misses: u64,
    /// Planner results that came back over `mpc.time_budget_ms` (flown as the fallback).
    pub over_budget: u64,
    pub planner_p50_ms: f64,
    pub planner_p99_ms: f64,
    /// Every drone that took off is down with motors off (or was stopped).
    pub all_down: bool,
    /// The simulator's drones (for truth checks in tests).
    pub sim: SimFleet,
    /// Why the flight was ended early (a signal, a panic, the recorder or the planner
    /// failing); `None` when it ended as planned.
    pub fatal: Option<String>,
    /// The virtual drones' true end states (empty without `sim://` drones).
    pub truth: Vec<TruthEnd>,
}

/// The channels the mission talks through.
pub struct MissionIo {
    pub actions: mpsc::Receiver<Action>,
    pub snapshots: watch::Sender<Snapshot>,
    /// Receives the virtual drones once they are booted (tests watch their true states).
    pub fleet: Option<tokio::sync::oneshot::Sender<SimFleet>>,
    /// The process's exit events (signals, panics), polled every tick; `None` in tests.
    pub exits: Option<Arc<ExitWatch>>,
}

pub(super) struct Mission {
    pub profile: Profile,
    pub clock: RunClock,
    pub slots: Vec<DroneSlot>,
    pub phase: Phase,
    pub mode: FlightMode,
    pub planner: PlannerLink,
    pub planner_on: bool,
    pub formation: Option<usize>,
    pub formation_t0_s: f64,
    pub separation: SeparationMonitor,
    pub events: Vec<EventLine>,
    pub logbook: Logbook,
    pub recording_path: Option<String>,
    pub recorder_error: Option<String>,
    pub quit: bool,
    pub thrust_map: ThrustMap,
    pub env: LinkEnv,
    pub sim: SimFleet,
    pub drone_tx: mpsc::UnboundedSender<DroneEvent>,
    pub prep_tx: mpsc::UnboundedSender<(usize, Result<(), String>)>,
    pub guard: FleetGuard,
    pub last_plan_status: String,
    pub last_plan_holding: bool,
    /// The last plan was a recovery plan (status `recovering`).
    pub last_plan_recovering: bool,
    pub last_plan_ms: f64,
    pub last_iterations: usize,
    pub last_residuals: (Option<f64>, Option<f64>),
    pub ever_airborne: Vec<bool>,
    /// Why the flight is ending early (first fatal fault or exit event).
    pub fatal: Option<String>,
    pub inject: Option<InjectedFault>,
    /// STOP ALL senders still running (awaited, bounded, before the links are dropped).
    pub stop_tasks: Vec<tokio::task::JoinHandle<()>>,
    /// Run time of the first take-off, s.
    pub first_takeoff_s: Option<f64>,
    pub truth: TruthWatch,
}

/// Run a mission to its end: connect every drone, then follow the actions until a quit has
/// landed everyone. `guard` receives the fleet so that a panic elsewhere can still land it.
pub async fn run(
    mut profile: Profile,
    opts: MissionOptions,
    mut io: MissionIo,
    guard: FleetGuard,
) -> MissionReport {
    // The radio budget: telemetry slowed to what the radios carry, said before take-off.
    let radio_fit = crate::link::budget::fit(&mut profile);
    let clock = RunClock::start_now();
    let sim = SimFleet::boot(&profile);
    if let Some(tx) = io.fleet.take() {
        let _ = tx.send(sim.clone());
    }
    let env = if sim.is_empty() {
        LinkEnv::default()
    } else {
        LinkEnv::with_sim(sim.opener())
    };
    let mut run = RunInfo::new(profile.name.clone(), clock.start_unix_ns());
    run.profile_file = profile
        .path
        .as_ref()
        .and_then(|p| p.file_name())
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| format!("{}.toml", profile.name));
    run.profile_text = profile.source.clone();
    run.mode = format!("{} {}", opts.run_kind, opts.mode);
    run.solver = opts.solver.to_string();
    run.drones = profile.drones.iter().map(|d| d.name.clone()).collect();
    let mut recorder_error = None;
    let recorder = if opts.record {
        match Recorder::create(&opts.record_dir, &run, &profile.record) {
            Ok(r) => Some(r),
            Err(e) => {
                recorder_error = Some(e.to_string());
                None
            }
        }
    } else {
        None
    };
    let recording_path = recorder.as_ref().map(|r| r.path().display().to_string());
    let logbook = Logbook::with_stats(
        run,
        recorder,
        StatsConfig {
            reach_tolerance_m: profile.flight.reach_tolerance_m,
        },
    );
    let (drone_tx, mut drone_rx) = mpsc::unbounded_channel();
    let (prep_tx, mut prep_rx) = mpsc::unbounded_channel();
    let mut mpc = profile.mpc.clone();
    mpc.solver = opts.solver;
    if mpc.arena.is_none() {
        mpc.arena = profile.arena.as_ref().map(|a| crate::plan::ArenaBounds {
            x_m: a.x_m,
            y_m: a.y_m,
        });
    }
    let truth = TruthWatch::new(
        sim.clone(),
        profile.drones.iter().filter_map(|d| match &d.uri {
            crate::profile::LinkUri::Sim { name, .. } => Some(name.clone()),
            _ => None,
        }),
    );
    let model = PlanModel::crazyflie(&profile.vehicle, &profile.firmware, mpc.period_s)
        .map_err(|e| e.to_string());
    let mut m = Mission {
        thrust_map: ThrustMap::new(profile.lqr.thrust_map, &profile.vehicle),
        separation: SeparationMonitor::new(
            profile.flight.safety_radius_m,
            profile.flight.alarm_margin_m,
        ),
        slots: profile.drones.iter().cloned().map(DroneSlot::new).collect(),
        ever_airborne: vec![false; profile.drones.len()],
        planner: PlannerLink::new(
            mpc.clone(),
            match &model {
                Ok(m) => m.clone(),
                // The planner will refuse to run (an event says why); any model will do.
                Err(_) => PlanModel::double_integrator(mpc.period_s)
                    .or_else(|_| PlanModel::double_integrator(0.1))
                    .expect("the double integrator at 0.1 s is a valid model"),
            },
            opts.virtual_time,
        ),
        mode: opts.mode,
        profile,
        clock,
        phase: Phase::Connecting,
        planner_on: false,
        formation: None,
        formation_t0_s: 0.0,
        events: Vec::new(),
        logbook,
        recording_path,
        recorder_error: None,
        quit: false,
        env,
        sim,
        drone_tx,
        prep_tx,
        guard,
        last_plan_status: "stopped".into(),
        last_plan_holding: false,
        last_plan_recovering: false,
        last_plan_ms: 0.0,
        last_iterations: 0,
        last_residuals: (None, None),
        fatal: None,
        stop_tasks: Vec::new(),
        inject: opts.inject,
        first_takeoff_s: None,
        truth,
    };
    if let Err(e) = model {
        m.event(
            EventLevel::Error,
            EventKind::Error,
            None,
            format!("planning model: {e}; the planner cannot run"),
        );
    }
    if let Some(e) = recorder_error {
        m.event(
            EventLevel::Error,
            EventKind::Recorder,
            None,
            format!("recording is off: {e}"),
        );
        m.recorder_error = Some(e);
    }
    if let Some(p) = m.recording_path.clone() {
        m.event(
            EventLevel::Info,
            EventKind::Recorder,
            None,
            format!("recording to {p}"),
        );
    }
    m.radio_budget_events(&radio_fit);
    for i in 0..m.slots.len() {
        m.start_bring_up(i);
    }

    let mut tick = tokio::time::interval(Duration::from_secs_f64(CONTROL_PERIOD_S));
    tick.set_missed_tick_behavior(MissedTickBehavior::Skip);
    let planner_every = ((m.planner.period_s() / CONTROL_PERIOD_S).round() as u64).max(1);
    let setpoint_every =
        ((1.0 / m.profile.flight.setpoint_rate_hz / CONTROL_PERIOD_S).round() as u64).max(1);
    let mut k: u64 = 0;
    loop {
        tick.tick().await;
        let now_s = m.clock.now_s();
        while let Ok(ev) = drone_rx.try_recv() {
            m.on_drone_event(ev, now_s);
        }
        while let Ok((i, r)) = prep_rx.try_recv() {
            m.on_prepared(i, r, now_s).await;
        }
        loop {
            match io.actions.try_recv() {
                Ok(a) => m.on_action(a, now_s).await,
                Err(mpsc::error::TryRecvError::Empty) => break,
                // The screen or script has gone: land and end.
                Err(mpsc::error::TryRecvError::Disconnected) => {
                    if !m.quit {
                        m.on_action(Action::Quit, now_s).await;
                    }
                    break;
                }
            }
        }
        if let Some(x) = &io.exits
            && let Some(req) = x.poll()
        {
            match req {
                ExitRequest::LandAndEnd { reason } => m.end_early(reason, now_s),
                ExitRequest::StopAll { reason } => {
                    m.event(
                        EventLevel::Error,
                        EventKind::Failsafe,
                        None,
                        format!("{reason} again while landing: stopping every drone"),
                    );
                    m.stop_all().await;
                }
            }
        }
        m.check_faults(now_s);
        m.update_phase(now_s);
        if k.is_multiple_of(planner_every) {
            m.planner_tick(now_s);
        }
        m.control_tick(now_s, k.is_multiple_of(setpoint_every))
            .await;
        m.truth_tick();
        if k.is_multiple_of(VIEW_EVERY) {
            m.separation_tick(now_s);
            let snap = m.snapshot(now_s);
            io.snapshots.send_replace(snap);
        }
        if k.is_multiple_of(SCENE_EVERY) {
            m.scene_tick(now_s);
        }
        if k.is_multiple_of(100) {
            m.link_tick(now_s);
        }
        if m.profile.flight.emergency_stop_watchdog && k.is_multiple_of(WATCHDOG_PING_EVERY) {
            m.ping_watchdogs().await;
        }
        m.update_guard();
        k += 1;
        if m.quit && m.finished() {
            break;
        }
    }
    m.finish().await
}

impl Mission {
    pub(super) fn t_ns(&self) -> u64 {
        self.clock.now_ns()
    }

    /// Log an event: the screen's event list and `/events`.
    pub(super) fn event(
        &mut self,
        level: EventLevel,
        kind: EventKind,
        drone: Option<usize>,
        text: impl Into<String>,
    ) {
        let text = text.into();
        let name = drone.map(|i| self.slots[i].cfg.name.clone());
        let t_s = self.clock.now_s();
        let shown = match &name {
            Some(n) => format!("{n}: {text}"),
            None => text.clone(),
        };
        self.events.push(EventLine {
            t_s,
            level,
            text: shown,
        });
        if self.events.len() > EVENTS_KEPT {
            self.events.remove(0);
        }
        let lvl = match level {
            EventLevel::Debug => LogLevel::Debug,
            EventLevel::Info => LogLevel::Info,
            EventLevel::Warning => LogLevel::Warning,
            EventLevel::Error => LogLevel::Error,
        };
        let t = self.t_ns();
        self.logbook
            .log(t, Record::event(t, lvl, kind, name.as_deref(), text));
    }

    fn start_bring_up(&mut self, i: usize) {
        let slot = &mut self.slots[i];
        if slot.connecting {
            return;
        }
        slot.connecting = true;
        slot.link = None;
        slot.link_state = LinkState::Connecting("starting".into());
        slot.estimator = EstimatorView::Unknown;
        tokio::spawn(bringup::bring_up(
            i,
            slot.cfg.clone(),
            self.env.clone(),
            self.profile.flight.clone(),
            self.drone_tx.clone(),
        ));
    }

    fn on_drone_event(&mut self, ev: DroneEvent, now_s: f64) {
        match ev {
            DroneEvent::Stage(i, s) => {
                if self.slots[i].connecting {
                    self.slots[i].link_state = LinkState::Connecting(s);
                }
            }
            DroneEvent::Converging(i, spread) => {
                self.slots[i].estimator = EstimatorView::Converging { spread };
            }
            DroneEvent::OriginSet(i, converged) => {
                let [x, y, z] = self.slots[i].cfg.start_m;
                if converged {
                    self.slots[i].estimator = EstimatorView::Converged;
                    self.event(
                        EventLevel::Info,
                        EventKind::Origin,
                        Some(i),
                        format!(
                            "Kalman origin set to ({x:.2}, {y:.2}, {z:.2}) m; estimator converged"
                        ),
                    );
                } else {
                    self.slots[i].estimator = EstimatorView::TimedOut;
                    self.event(
                        EventLevel::Error,
                        EventKind::Origin,
                        Some(i),
                        "estimator did not converge after the origin reset",
                    );
                }
            }
            DroneEvent::Ready(i, link) => {
                let slot = &mut self.slots[i];
                slot.connecting = false;
                slot.link = Some(*link);
                slot.link_state = LinkState::Connected;
                slot.flight = DroneFlight::Idle;
                let uri = slot.cfg.uri.to_string();
                self.event(
                    EventLevel::Info,
                    EventKind::Connect,
                    Some(i),
                    format!("connected on {uri}"),
                );
            }
            DroneEvent::Failed(i, reason) => {
                let slot = &mut self.slots[i];
                slot.connecting = false;
                slot.link = None;
                slot.link_state = LinkState::Failed(reason.clone());
                self.event(
                    EventLevel::Error,
                    EventKind::Connect,
                    Some(i),
                    format!("failed: {reason}"),
                );
            }
            DroneEvent::Lost(i, reason) => {
                let slot = &mut self.slots[i];
                if slot.link.is_none() {
                    return;
                }
                slot.link = None;
                slot.link_state = LinkState::Lost(reason.clone());
                let airborne = slot.flight.airborne();
                if airborne {
                    slot.flight = DroneFlight::Stopped;
                }
                self.event(
                    EventLevel::Error,
                    EventKind::Disconnect,
                    Some(i),
                    if airborne {
                        format!("link lost in flight ({reason}); the firmware watchdog levels it out and stops it")
                    } else {
                        format!("link lost ({reason})")
                    },
                );
            }
            DroneEvent::State(i, s) => {
                let slot = &mut self.slots[i];
                slot.state = Some(s);
                slot.state_t_s = now_s;
                let name = slot.cfg.name.clone();
                let t = self.t_ns();
                let msg = DroneState {
                    timestamp: Time::from_ns(t),
                    cf_time_ms: s.cf_time_ms,
                    position_m: Vector3::from_array(s.position_m),
                    velocity_mps: Vector3::from_array(s.velocity_mps),
                    roll_rad: s.attitude_rad[0],
                    pitch_rad: s.attitude_rad[1],
                    yaw_rad: s.attitude_rad[2],
                };
                self.logbook.log(t, Record::State { drone: name, msg });
            }
            DroneEvent::Status(i, s) => {
                self.slots[i].status = Some(s);
                if s.battery_state == 3
                    && self.slots[i].flight.airborne()
                    && !self.slots[i].battery_warned
                {
                    self.slots[i].battery_warned = true;
                    self.event(
                        EventLevel::Warning,
                        EventKind::Failsafe,
                        Some(i),
                        format!("battery low ({:.2} V): land soon", s.battery_v),
                    );
                }
                let slot = &self.slots[i];
                let t = self.t_ns();
                let msg = DroneStatus {
                    timestamp: Time::from_ns(t),
                    battery_v: s.battery_v,
                    battery_state: battery_name(s.battery_state).into(),
                    supervisor_state: supervisor_name(s.supervisor_bits).into(),
                    supervisor_bits: s.supervisor_bits,
                    estimator_converged: slot.estimator == EstimatorView::Converged,
                    flight_phase: slot.flight.name().into(),
                };
                let drone = slot.cfg.name.clone();
                self.logbook.log(t, Record::Status { drone, msg });
            }
            DroneEvent::Console(i, line) => {
                let t = self.t_ns();
                let drone = self.slots[i].cfg.name.clone();
                self.logbook.log(
                    t,
                    Record::Console {
                        drone,
                        msg: crate::record::types::ConsoleLine {
                            timestamp: Time::from_ns(t),
                            text: line,
                        },
                    },
                );
            }
            DroneEvent::Ping(i, rtt) => {
                let p = &mut self.slots[i].pings;
                p.push_back(rtt);
                if p.len() > 10 {
                    p.pop_front();
                }
            }
            DroneEvent::Warning(i, text) => {
                self.event(EventLevel::Warning, EventKind::Info, Some(i), text);
            }
        }
    }

    /// A drone finished switching to (or from) rate mode for off-board flight.
    async fn on_prepared(&mut self, i: usize, r: Result<(), String>, now_s: f64) {
        if self.slots[i].flight != DroneFlight::Preparing {
            return;
        }
        match r {
            Ok(()) => {
                let Some(cf) = self.slots[i].link.as_ref().map(|l| l.cf.clone()) else {
                    return;
                };
                control::send_rpyt_zero(&cf).await;
                match OffboardLqr::new(&self.profile.vehicle, &self.profile.lqr) {
                    Ok(lqr) => {
                        self.slots[i].lqr = Some(lqr);
                        self.begin_takeoff(i, now_s);
                    }
                    Err(e) => {
                        self.slots[i].flight = DroneFlight::Idle;
                        self.event(
                            EventLevel::Error,
                            EventKind::Error,
                            Some(i),
                            format!("off-board LQR design failed: {e}"),
                        );
                    }
                }
            }
            Err(e) => {
                self.slots[i].flight = DroneFlight::Idle;
                self.event(
                    EventLevel::Error,
                    EventKind::Takeoff,
                    Some(i),
                    format!("cannot enter rate mode: {e}"),
                );
            }
        }
    }

    fn begin_takeoff(&mut self, i: usize, now_s: f64) {
        let slot = &mut self.slots[i];
        let p = slot.position().unwrap_or(slot.cfg.start_m);
        slot.hold_m = [p[0], p[1]];
        slot.target_m = slot.hold_m;
        slot.takeover = false;
        slot.flight = DroneFlight::TakingOff {
            t0_s: now_s,
            from_z_m: p[2].max(0.0),
        };
        self.ever_airborne[i] = true;
        self.first_takeoff_s.get_or_insert(now_s);
        self.log_target(i, "takeoff");
    }

    /// Record drone `i`'s target (at flight height; `landing` targets are on the floor).
    pub(super) fn log_target(&mut self, i: usize, source: &str) {
        let t = self.t_ns();
        let slot = &self.slots[i];
        let z = if source == "land" {
            0.0
        } else {
            self.profile.flight.height_m
        };
        let msg = Target {
            timestamp: Time::from_ns(t),
            position_m: Vector3::new(slot.target_m[0], slot.target_m[1], z),
            yaw_rad: slot.cfg.start_yaw_rad,
            source: source.into(),
        };
        let drone = slot.cfg.name.clone();
        self.logbook.log(t, Record::Target { drone, msg });
    }

    async fn on_action(&mut self, a: Action, now_s: f64) {
        match a {
            Action::TakeOff => self.take_off(now_s),
            Action::Land => self.land_all(now_s),
            Action::Quit => {
                self.quit = true;
                if self.slots.iter().any(|s| s.flight.airborne()) {
                    self.event(
                        EventLevel::Info,
                        EventKind::Land,
                        None,
                        "quit: landing first",
                    );
                    self.land_all(now_s);
                }
            }
            Action::StopAll => self.stop_all().await,
            Action::TogglePlanner => {
                if self.planner_on {
                    self.stop_planner(now_s, "planner stopped by the operator; holding position");
                } else {
                    self.start_planner();
                }
            }
            Action::NextFormation => self.next_formation(now_s),
            Action::ToggleMode => {
                if self.slots.iter().any(|s| s.flight.airborne()) {
                    self.event(
                        EventLevel::Warning,
                        EventKind::Mode,
                        None,
                        "the mode can only change on the floor",
                    );
                } else {
                    self.mode = match self.mode {
                        FlightMode::Onboard => FlightMode::Offboard,
                        FlightMode::Offboard => FlightMode::Onboard,
                    };
                    let m = self.mode;
                    self.event(
                        EventLevel::Info,
                        EventKind::Mode,
                        None,
                        format!("mode: {m}"),
                    );
                }
            }
            Action::ToggleSolver => {
                let s = self.planner.solver().next();
                self.planner.set_solver(s);
                self.event(
                    EventLevel::Info,
                    EventKind::Mode,
                    None,
                    format!("solver: {s}"),
                );
            }
            Action::RetryFailed => {
                for i in 0..self.slots.len() {
                    let s = &self.slots[i];
                    if matches!(s.link_state, LinkState::Failed(_) | LinkState::Lost(_))
                        && !s.flight.airborne()
                        && !s.excluded
                    {
                        self.event(EventLevel::Info, EventKind::Connect, Some(i), "retrying");
                        self.start_bring_up(i);
                    }
                }
            }
            Action::ToggleExclude(i) => {
                if i >= self.slots.len() {
                    return;
                }
                if self.slots[i].flight.airborne() {
                    self.event(
                        EventLevel::Warning,
                        EventKind::Info,
                        Some(i),
                        "cannot leave out a drone in the air; land first",
                    );
                } else {
                    self.slots[i].excluded = !self.slots[i].excluded;
                    let text = if self.slots[i].excluded {
                        "left out of the flight"
                    } else {
                        "back in the flight"
                    };
                    self.event(EventLevel::Info, EventKind::Info, Some(i), text);
                }
            }
            Action::NudgeTarget { drone, dx_m, dy_m } => {
                if drone >= self.slots.len() || self.slots[drone].flight != DroneFlight::Flying {
                    return;
                }
                let mut t = self.slots[drone].target_m;
                t[0] += dx_m;
                t[1] += dy_m;
                if let Some(a) = &self.profile.arena {
                    t[0] = t[0].clamp(a.x_m[0], a.x_m[1]);
                    t[1] = t[1].clamp(a.y_m[0], a.y_m[1]);
                }
                self.slots[drone].target_m = t;
                self.log_target(drone, "manual");
                if !self.planner_on {
                    self.start_planner();
                }
            }
        }
    }

    fn take_off(&mut self, now_s: f64) {
        if self.quit {
            return; // ending: nothing takes off any more
        }
        if !matches!(self.phase, Phase::Ready | Phase::Landed) {
            let p = self.phase;
            self.event(
                EventLevel::Warning,
                EventKind::Takeoff,
                None,
                format!("cannot take off while {p}"),
            );
            return;
        }
        let ready: Vec<usize> = (0..self.slots.len())
            .filter(|&i| {
                let s = &self.slots[i];
                s.active()
                    && matches!(s.flight, DroneFlight::Idle | DroneFlight::Landed)
                    && s.estimator == EstimatorView::Converged
            })
            .collect();
        if ready.is_empty() {
            self.event(
                EventLevel::Error,
                EventKind::Takeoff,
                None,
                "no connected drone is ready to take off",
            );
            return;
        }
        let mode = self.mode;
        self.event(
            EventLevel::Info,
            EventKind::Takeoff,
            None,
            format!(
                "take-off of {} drone{} to {:.2} m ({mode})",
                ready.len(),
                if ready.len() == 1 { "" } else { "s" },
                self.profile.flight.height_m
            ),
        );
        self.formation = None;
        for i in ready {
            match self.mode {
                FlightMode::Onboard => self.begin_takeoff(i, now_s),
                FlightMode::Offboard => {
                    let Some(cf) = self.slots[i].link.as_ref().map(|l| l.cf.clone()) else {
                        continue;
                    };
                    self.slots[i].flight = DroneFlight::Preparing;
                    let tx = self.prep_tx.clone();
                    tokio::spawn(async move {
                        let r = control::set_rate_mode(&cf, true).await;
                        let _ = tx.send((i, r));
                    });
                }
            }
        }
        self.phase = Phase::TakingOff;
    }

    pub(super) fn land_all(&mut self, now_s: f64) {
        if self.planner_on {
            self.stop_planner(now_s, "planner stopped for landing");
        }
        let mut n = 0;
        for i in 0..self.slots.len() {
            if self.slots[i].flight.airborne()
                && !matches!(self.slots[i].flight, DroneFlight::Landing { .. })
            {
                self.begin_landing(i, now_s);
                n += 1;
            } else if self.slots[i].flight == DroneFlight::Preparing {
                self.slots[i].flight = DroneFlight::Idle;
            }
        }
        if n > 0 {
            self.phase = Phase::Landing;
            self.event(
                EventLevel::Info,
                EventKind::Land,
                None,
                format!("landing {n} drone{}", if n == 1 { "" } else { "s" }),
            );
        }
    }

    pub(super) fn begin_landing(&mut self, i: usize, now_s: f64) {
        let slot = &mut self.slots[i];
        let p = slot
            .position()
            .unwrap_or([slot.hold_m[0], slot.hold_m[1], 0.3]);
        slot.hold_m = [p[0], p[1]];
        slot.target_m = slot.hold_m;
        slot.plan_cmd = None;
        slot.flight = DroneFlight::Landing {
            t0_s: now_s,
            from_z_m: p[2].max(0.0),
        };
        self.log_target(i, "land");
    }

    async fn stop_all(&mut self) {
        // Every drone's stop goes out from its own task, repeated (see `estop`): nothing
        // here waits for a link.
        let links: Vec<SharedCf> = self
            .slots
            .iter()
            .filter_map(|s| s.link.as_ref().map(|l| l.cf.clone()))
            .collect();
        let n = links.len();
        self.stop_tasks
            .extend(super::estop::stop_every_drone(links));
        for slot in &mut self.slots {
            if slot.flight != DroneFlight::Idle {
                slot.flight = DroneFlight::Stopped;
            }
            slot.plan_cmd = None;
        }
        self.planner.stop();
        self.planner_on = false;
        self.phase = Phase::Stopped;
        self.event(
            EventLevel::Error,
            EventKind::Failsafe,
            None,
            format!(
                "STOP ALL: emergency stop sent to {n} drone(s) ({} times each); they are locked until rebooted",
                super::estop::STOP_REPEATS
            ),
        );
    }

    fn start_planner(&mut self) {
        if self.phase != Phase::Flying {
            self.event(
                EventLevel::Warning,
                EventKind::Info,
                None,
                "the planner runs once the drones are flying",
            );
            return;
        }
        self.planner_on = true;
        let s = self.planner.solver();
        self.event(
            EventLevel::Info,
            EventKind::Info,
            None,
            format!(
                "planner started ({s}, N = {}, T = {:.2} s)",
                self.planner.config().horizon,
                self.planner.period_s()
            ),
        );
    }

    pub(super) fn stop_planner(&mut self, now_s: f64, why: &str) {
        self.planner_on = false;
        self.planner.stop();
        for slot in &mut self.slots {
            if slot.flight == DroneFlight::Flying
                && let Some(p) = slot.position()
            {
                slot.hold_m = [p[0], p[1]];
            }
            slot.plan_cmd = None;
            slot.plan_m.clear();
            slot.plan_states.clear();
        }
        let _ = now_s;
        self.last_plan_status = "stopped".into();
        self.event(EventLevel::Info, EventKind::Info, None, why.to_string());
    }

    fn next_formation(&mut self, now_s: f64) {
        if self.phase != Phase::Flying {
            self.event(
                EventLevel::Warning,
                EventKind::Formation,
                None,
                "formations are flown once the drones are flying",
            );
            return;
        }
        if self.profile.formations.is_empty() {
            self.event(
                EventLevel::Warning,
                EventKind::Formation,
                None,
                "this profile has no formations",
            );
            return;
        }
        let next = self
            .formation
            .map_or(0, |f| (f + 1) % self.profile.formations.len());
        self.formation = Some(next);
        self.formation_t0_s = now_s;
        let f = self.profile.formations[next].clone();
        for i in 0..self.slots.len() {
            self.slots[i].target_m = f.targets_m[i];
            if self.slots[i].flight == DroneFlight::Flying {
                self.log_target(i, "formation");
            }
        }
        self.event(
            EventLevel::Info,
            EventKind::Formation,
            None,
            format!(
                "formation {}/{} `{}`",
                next + 1,
                self.profile.formations.len(),
                f.name
            ),
        );
        if !self.planner_on {
            self.start_planner();
        }
    }

    /// Derive the mission phase from the drones' phases.
    fn update_phase(&mut self, now_s: f64) {
        let _ = now_s;
        if self.phase == Phase::Stopped {
            return;
        }
        if self.phase == Phase::Connecting {
            if self.slots.iter().all(|s| !s.connecting) {
                self.phase = Phase::Ready;
                let ok = self.slots.iter().filter(|s| s.active()).count();
                let n = self.slots.len();
                self.event(
                    EventLevel::Info,
                    EventKind::Connect,
                    None,
                    format!("{ok} of {n} drones connected and ready"),
                );
            }
            return;
        }
        let any = |f: &dyn Fn(&DroneFlight) -> bool| self.slots.iter().any(|s| f(&s.flight));
        if any(&|f| matches!(f, DroneFlight::TakingOff { .. } | DroneFlight::Preparing)) {
            self.phase = Phase::TakingOff;
        } else if any(&|f| *f == DroneFlight::Flying) {
            if self.phase != Phase::Flying {
                self.event(
                    EventLevel::Info,
                    EventKind::Takeoff,
                    None,
                    "airborne and holding",
                );
            }
            self.phase = Phase::Flying;
        } else if any(&|f| matches!(f, DroneFlight::Landing { .. })) {
            self.phase = Phase::Landing;
        } else if matches!(
            self.phase,
            Phase::Landing | Phase::Flying | Phase::TakingOff
        ) {
            self.phase = Phase::Landed;
            self.event(EventLevel::Info, EventKind::Land, None, "all drones down");
        }
    }

    /// Every drone that flew is down, and nothing is in the air or about to be.
    fn finished(&self) -> bool {
        match self.phase {
            Phase::Stopped | Phase::Landed | Phase::Ready => !self
                .slots
                .iter()
                .any(|s| s.flight.airborne() || s.flight == DroneFlight::Preparing),
            Phase::Connecting => false,
            _ => false,
        }
    }

    fn planner_tick(&mut self, now_s: f64) {
        if !self.planner_on || self.phase != Phase::Flying {
            return;
        }
        let inputs: Vec<AgentInput> = (0..self.slots.len())
            .filter_map(|i| {
                let s = &self.slots[i];
                if s.flight != DroneFlight::Flying || !s.active() {
                    return None;
                }
                let st = s.fresh_state(now_s)?;
                let x = crate::model::PlanningModel::state_from_measurement(
                    st.position_m,
                    st.velocity_mps,
                    st.attitude_rad[0],
                    st.attitude_rad[1],
                    st.attitude_rad[2],
                );
                Some(AgentInput {
                    drone: i,
                    state: x.iter().copied().collect(),
                    target_m: s.target_m,
                })
            })
            .collect();
        if inputs.is_empty() {
            return;
        }
        // Plan with a buffer above Δ: the drones track their plans with a few centimetres of
        // error, and Δ is the distance they must keep, not the one they plan to.
        let delta_plan = self.profile.flight.safety_radius_m + self.profile.flight.plan_margin_m;
        let result = self.planner.tick(&inputs, delta_plan);
        for (i, cmd) in &result.commands {
            self.slots[*i].plan_cmd = Some(*cmd);
        }
        let period_ms = self.planner.period_s() * 1e3;
        let t = self.t_ns();
        if let Some(o) = &result.outcome {
            let usable = o.is_usable();
            let t0 = now_s; // p(0) of this plan is the state at the request time + T = now
            let hold = matches!(o.fallback.kind, crate::plan::FallbackKind::HoldPosition);
            for (k, (i, _)) in result.commands.iter().enumerate() {
                // What the drones fly: a usable plan; else the fallback — the previous plan
                // (kept, so it runs on shifted) or holding where each drone is. Off-board
                // drones track the stored plan, so a rejected one must not replace it.
                let slot = &mut self.slots[*i];
                if usable {
                    if let Some(a) = o.agents.get(k) {
                        slot.plan_m = a.positions_m.clone();
                        slot.plan_states = a.states.clone();
                        slot.plan_t0_s = t0;
                    }
                } else if hold {
                    slot.plan_m.clear();
                    slot.plan_states.clear();
                    if let Some(p) = slot.position() {
                        slot.hold_m = [p[0], p[1]];
                    }
                }
                if let Some(a) = o.agents.get(k) {
                    let h = self.profile.flight.height_m;
                    let pts: Vec<[f64; 3]> =
                        a.positions_m.iter().map(|p| [p[0], p[1], h]).collect();
                    let drone = self.slots[*i].cfg.name.clone();
                    self.logbook.log(
                        t,
                        Record::Plan {
                            drone,
                            msg: scene::plan(t, "world", &pts),
                        },
                    );
                }
            }
            self.last_plan_ms = o.timings.total_ms;
            self.last_iterations = o.iterations as usize;
            self.last_residuals = o
                .residuals
                .last()
                .map_or((None, None), |r| (Some(r.primal_m), Some(r.dual)));
            let holding = !usable;
            if holding && !self.last_plan_holding {
                let why = o.reason.clone().unwrap_or_default();
                self.event(
                    EventLevel::Warning,
                    EventKind::Failsafe,
                    None,
                    format!("planner {}: {} ({why})", o.status, o.fallback.reason),
                );
            }
            self.last_plan_holding = holding;
            let recovering = o.status == crate::plan::PlanStatus::Recovering;
            if recovering && !self.last_plan_recovering {
                let why = o.reason.clone().unwrap_or_default();
                self.event(
                    EventLevel::Warning,
                    EventKind::Failsafe,
                    None,
                    format!("planner {}: {why}", o.status),
                );
            }
            self.last_plan_recovering = recovering;
            self.last_plan_status = if usable {
                o.status.to_string()
            } else {
                format!("{} (holding)", o.status)
            };
            self.logbook.log(
                t,
                Record::Planner(crate::record::types::PlannerCall {
                    timestamp: Time::from_ns(t),
                    solver: o.solver.to_string(),
                    status: o.status.to_string(),
                    objective: o.objective,
                    iterations: o.iterations,
                    assemble_ms: o.timings.assembly_ms,
                    solve_ms: o.timings.solve_ms,
                    total_ms: o.timings.total_ms,
                    deadline_ms: period_ms,
                    deadline_missed: false,
                    admm_primal_residual: o.residuals.iter().map(|r| r.primal_m).collect(),
                    admm_dual_residual: o.residuals.iter().map(|r| r.dual).collect(),
                }),
            );
        } else if result.deadline_missed {
            self.last_plan_status = "late (holding)".into();
            self.last_plan_holding = true;
            self.event(
                EventLevel::Warning,
                EventKind::Failsafe,
                None,
                format!("planner missed its {period_ms:.0} ms deadline; holding this period"),
            );
            self.logbook.log(
                t,
                Record::Planner(crate::record::types::PlannerCall {
                    timestamp: Time::from_ns(t),
                    solver: self.planner.solver().to_string(),
                    status: "late".into(),
                    objective: None,
                    iterations: 0,
                    assemble_ms: f64::NAN,
                    solve_ms: f64::NAN,
                    total_ms: f64::NAN,
                    deadline_ms: period_ms,
                    deadline_missed: true,
                    admm_primal_residual: vec![],
                    admm_dual_residual: vec![],
                }),
            );
        }
        if let Some(e) = result.error {
            self.event(
                EventLevel::Error,
                EventKind::Error,
                None,
                format!("planner: {e}"),
            );
        }
        if result.planner_died {
            self.end_early("the planner thread panicked".into(), now_s);
        }
    }

    async fn control_tick(&mut self, now_s: f64, setpoint_due: bool) {
        let flight = self.profile.flight.clone();
        for i in 0..self.slots.len() {
            let phase = self.slots[i].flight;
            if !phase.airborne() {
                continue;
            }
            let Some(cf) = self.slots[i].link.as_ref().map(|l| l.cf.clone()) else {
                continue;
            };
            // Geofence: far outside the arena → land this drone.
            if let (Some(a), Some(p)) = (&self.profile.arena, self.slots[i].position())
                && phase == DroneFlight::Flying
                && (p[0] < a.x_m[0] - GEOFENCE_SLACK_M
                    || p[0] > a.x_m[1] + GEOFENCE_SLACK_M
                    || p[1] < a.y_m[0] - GEOFENCE_SLACK_M
                    || p[1] > a.y_m[1] + GEOFENCE_SLACK_M)
            {
                self.event(
                    EventLevel::Error,
                    EventKind::Failsafe,
                    Some(i),
                    format!("left the arena at ({:.2}, {:.2}) m: landing", p[0], p[1]),
                );
                self.begin_landing(i, now_s);
                continue;
            }
            // The reference of this tick: height and horizontal intent.
            let (z_ref, done) = match phase {
                DroneFlight::TakingOff { t0_s, from_z_m } => {
                    let f = ((now_s - t0_s) / flight.takeoff_s).clamp(0.0, 1.0);
                    let z = from_z_m + (flight.height_m - from_z_m) * f;
                    (z, now_s - t0_s >= flight.takeoff_s + TAKEOFF_SETTLE_S)
                }
                DroneFlight::Landing { t0_s, from_z_m } => {
                    let dur = flight.land_s * (from_z_m / flight.height_m).clamp(0.3, 2.0);
                    let f = ((now_s - t0_s) / dur).clamp(0.0, 1.0);
                    let z = from_z_m * (1.0 - f);
                    let low = self.slots[i].state.is_some_and(|s| {
                        s.position_m[2] < LANDED_Z_M && s.velocity_mps[2].abs() < LANDED_VZ_MPS
                    });
                    (z, f >= 1.0 && (low || now_s - t0_s >= dur + LAND_TIMEOUT_S))
                }
                _ => (flight.height_m, false),
            };
            if done {
                match phase {
                    DroneFlight::TakingOff { .. } => self.slots[i].flight = DroneFlight::Flying,
                    DroneFlight::Landing { .. } => {
                        control::send_stop(&cf).await;
                        self.record_setpoint(i, crate::record::types::SetpointCommand::Stop);
                        self.slots[i].flight = DroneFlight::Landed;
                        self.slots[i].lqr = None;
                        self.event(
                            EventLevel::Info,
                            EventKind::Land,
                            Some(i),
                            "landed; motors off",
                        );
                        if self.mode == FlightMode::Offboard {
                            tokio::spawn(async move {
                                let _ = control::set_rate_mode(&cf, false).await;
                            });
                        }
                        continue;
                    }
                    _ => {}
                }
            }
            let state = self.slots[i].fresh_state(now_s).copied();
            let slot = &self.slots[i];
            let planned = (phase == DroneFlight::Flying && self.planner_on)
                .then_some(slot.plan_cmd)
                .flatten();
            let offboard = self.mode == FlightMode::Offboard && slot.lqr.is_some();
            if offboard && state.is_none() && !slot.takeover {
                self.slots[i].takeover = true;
                self.event(
                    EventLevel::Error,
                    EventKind::Failsafe,
                    Some(i),
                    "telemetry stale in off-board flight: the firmware's own controller takes over (hover)",
                );
            }
            let slot = &self.slots[i];
            let cmd = if offboard && !slot.takeover {
                let Some(st) = state else { continue };
                let reference = self.offboard_reference(i, now_s, z_ref);
                let map = self.thrust_map;
                let slot = &mut self.slots[i];
                let Some(lqr) = slot.lqr.as_mut() else {
                    continue;
                };
                let (cmd, _ok) =
                    control::send_offboard(&cf, lqr, &map, &st, &reference, CONTROL_PERIOD_S).await;
                cmd
            } else {
                if !setpoint_due {
                    continue;
                }
                let (v, yaw) = match state {
                    Some(st) => (
                        planned.unwrap_or_else(|| hold_velocity(slot.hold_m, st.position_m)),
                        st.attitude_rad[2],
                    ),
                    // No fresh estimate: ask the firmware to hold still at the height.
                    None => ([0.0, 0.0], slot.cfg.start_yaw_rad),
                };
                let (cmd, _ok) = control::send_hover(&cf, v, yaw, z_ref).await;
                cmd
            };
            self.slots[i].last_setpoint_s = now_s;
            self.slots[i].command = control::describe(&cmd);
            self.record_setpoint(i, cmd);
        }
    }

    /// The off-board LQR's reference for drone `i` at `now_s`, at height `z_ref`: while the
    /// planner drives the drone, the plan's state interpolated a step ahead — position,
    /// velocity and tilt, so the LQR tracks the planned trajectory with its velocity and
    /// attitude as feed-forward instead of chasing positions; otherwise the hold point, at
    /// rest, level.
    fn offboard_reference(&self, i: usize, now_s: f64, z_ref: f64) -> Reference {
        use crate::model::PlanningModel as Pm;
        let slot = &self.slots[i];
        let t = self.planner.period_s();
        let yaw = slot.cfg.start_yaw_rad;
        let states = &slot.plan_states;
        let planned = self.planner_on
            && slot.flight == DroneFlight::Flying
            && states.len() >= 2
            && states
                .iter()
                .all(|s| s.len() > Pm::TILT[0].max(Pm::TILT[1]));
        if !planned {
            return Reference {
                position_m: [slot.hold_m[0], slot.hold_m[1], z_ref],
                yaw_rad: yaw,
                ..Default::default()
            };
        }
        let last = states.len() - 1;
        // One step ahead of the plan's clock: the LQR closes on its reference with a lag of
        // about a period. Measured on sim-3 off-board (minimum separation, Δ = 0.33 m):
        // 0.345 m with the lead, 0.336 m without; ten drones 0.342 m against 0.207 m.
        let f = ((now_s - slot.plan_t0_s) / t + 1.0).clamp(0.0, last as f64);
        let k = (f.floor() as usize).min(last - 1);
        let a = f - k as f64;
        let at = |row: usize| states[k][row] * (1.0 - a) + states[k + 1][row] * a;
        let [pitch_w, roll_w] = Pm::TILT.map(at);
        // World-frame tilt → body Euler angles at the heading (the inverse of
        // `PlanningModel::state_from_measurement`).
        let (sy, cy) = yaw.sin_cos();
        Reference {
            position_m: [at(Pm::POSITION[0]), at(Pm::POSITION[1]), z_ref],
            velocity_mps: [at(Pm::VELOCITY[0]), at(Pm::VELOCITY[1]), 0.0],
            attitude_rad: [sy * pitch_w + cy * roll_w, cy * pitch_w - sy * roll_w],
            yaw_rad: yaw,
        }
    }

    fn record_setpoint(&mut self, i: usize, command: crate::record::types::SetpointCommand) {
        let t = self.t_ns();
        let drone = self.slots[i].cfg.name.clone();
        self.logbook.log(
            t,
            Record::Setpoint {
                drone,
                msg: Setpoint {
                    timestamp: Time::from_ns(t),
                    command,
                },
            },
        );
    }

    fn separation_tick(&mut self, now_s: f64) {
        let positions: Vec<Option<[f64; 3]>> = self
            .slots
            .iter()
            .map(|s| if s.active() { s.position() } else { None })
            .collect();
        for (slot, p) in self.slots.iter_mut().zip(&positions) {
            if let Some(p) = p {
                slot.trail.push_back([p[0], p[1]]);
                if slot.trail.len() > TRAIL_LEN {
                    slot.trail.pop_front();
                }
            }
        }
        let change = self.separation.update(now_s, &positions);
        let t = self.t_ns();
        let named: Vec<(&str, [f64; 3])> = self
            .slots
            .iter()
            .zip(&positions)
            .filter_map(|(s, p)| p.map(|p| (s.cfg.name.as_str(), p)))
            .collect();
        if named.len() >= 2 {
            let sep = scene::separation(
                t,
                named,
                self.profile.flight.safety_radius_m,
                self.profile.flight.alarm_margin_m,
            );
            self.logbook.log(t, Record::Separation(sep));
        }
        if let Some(c) = change {
            let pair = c.pair.map(|(a, b, d)| {
                format!(
                    "{}–{} {:.3} m",
                    self.slots[a].cfg.name, self.slots[b].cfg.name, d
                )
            });
            let delta = self.profile.flight.safety_radius_m;
            let margin = self.profile.flight.alarm_margin_m;
            let pair = pair.unwrap_or_default();
            match c.to {
                AlarmLevel::Violation => self.event(
                    EventLevel::Error,
                    EventKind::Alarm,
                    None,
                    format!("SEPARATION VIOLATION {pair} < Δ {delta:.2} m"),
                ),
                AlarmLevel::Warning => self.event(
                    EventLevel::Warning,
                    EventKind::Alarm,
                    None,
                    format!("separation warning {pair} < Δ + {margin:.2} m"),
                ),
                AlarmLevel::Clear => {
                    self.event(EventLevel::Info, EventKind::Alarm, None, "separation clear")
                }
            }
        }
    }

    fn scene_tick(&mut self, _now_s: f64) {
        let t = self.t_ns();
        let h = self.profile.flight.height_m;
        let drones: Vec<scene::SceneDrone> = self
            .slots
            .iter()
            .filter(|s| s.active())
            .filter_map(|s| {
                let p = s.position()?;
                Some(scene::SceneDrone {
                    name: s.cfg.name.clone(),
                    position_m: p,
                    target_m: s
                        .flight
                        .airborne()
                        .then_some([s.target_m[0], s.target_m[1], h]),
                    plan_m: s.plan_m.iter().map(|q| [q[0], q[1], h]).collect(),
                })
            })
            .collect();
        if drones.is_empty() {
            return;
        }
        let states: Vec<(String, DroneState)> = self
            .slots
            .iter()
            .filter(|s| s.active())
            .filter_map(|s| {
                let st = s.state?;
                Some((
                    s.cfg.name.clone(),
                    DroneState {
                        timestamp: Time::from_ns(t),
                        cf_time_ms: st.cf_time_ms,
                        position_m: Vector3::from_array(st.position_m),
                        velocity_mps: Vector3::from_array(st.velocity_mps),
                        roll_rad: st.attitude_rad[0],
                        pitch_rad: st.attitude_rad[1],
                        yaw_rad: st.attitude_rad[2],
                    },
                ))
            })
            .collect();
        let update = scene::update(&scene::SceneInput {
            t_ns: t,
            frame_id: "world".into(),
            delta_m: self.profile.flight.safety_radius_m,
            alarm_margin_m: self.profile.flight.alarm_margin_m,
            drones,
        });
        self.logbook.log(t, Record::Scene(update));
        let tf = scene::transforms(t, "world", states.iter().map(|(n, s)| (n.as_str(), s)));
        self.logbook.log(t, Record::Tf(tf));
    }

    fn radio_budget_events(&mut self, fit: &crate::link::budget::FitReport) {
        for (fits, line) in fit.lines() {
            let level = if fits {
                EventLevel::Info
            } else {
                EventLevel::Warning
            };
            self.event(level, EventKind::Info, None, line);
        }
        if fit.flown_period_ms != fit.asked_period_ms {
            self.event(
                EventLevel::Warning,
                EventKind::Info,
                None,
                format!(
                    "radio budget: telemetry flies at {} ms ({:.0} Hz) instead of the profile's {} ms",
                    fit.flown_period_ms,
                    1000.0 / fit.flown_period_ms as f64,
                    fit.asked_period_ms
                ),
            );
        }
    }

    fn link_tick(&mut self, now_s: f64) {
        let t = self.t_ns();
        for i in 0..self.slots.len() {
            let Some(link) = &self.slots[i].link else {
                continue;
            };
            let (up, down) = link.probe.counters.packets();
            let radio = link.probe.radio_stats();
            let (t0, up0, down0) = self.slots[i].counters_at;
            let dt = (now_s - t0).max(1e-3);
            let pps = ((up - up0) as f64 / dt, (down - down0) as f64 / dt);
            let slot = &mut self.slots[i];
            slot.pps = pps;
            slot.counters_at = (now_s, up, down);
            let lost = slot.pings.iter().filter(|p| p.is_none()).count() as u64;
            slot.radio = radio;
            let r = slot.radio.as_ref();
            let msg = LinkStats {
                timestamp: Time::from_ns(t),
                ack_rate: slot.ack_rate().unwrap_or(f64::NAN),
                latency_ms: slot.latency_ms(),
                up_pps: pps.0,
                down_pps: pps.1,
                lost_total: lost,
                radio_ack_rate: r.map(|r| r.link_quality as f64),
                radio_retries: r.map(|r| r.avg_retries as f64),
                radio_tx_per_s: r.map(|r| r.radio_send_rate as f64),
                radio: crate::link::budget::RadioKey::of(&slot.cfg.uri).map(|k| k.tag()),
                rssi_dbm: r.and_then(|r| r.rssi).map(|v| v as f64),
            };
            let drone = slot.cfg.name.clone();
            self.logbook.log(t, Record::Link { drone, msg });
        }
        for (radio, msg) in super::radios::records(&self.slots, t) {
            self.logbook.log(t, Record::Link { drone: radio, msg });
        }
    }

    /// End the flight early for `reason` (an exit event or a fatal fault): land every
    /// airborne drone, then end; the report names the reason and counts as failed.
    pub(super) fn end_early(&mut self, reason: String, now_s: f64) {
        if self.fatal.is_some() {
            return;
        }
        let airborne = self.slots.iter().filter(|s| s.flight.airborne()).count();
        self.event(
            EventLevel::Error,
            EventKind::Failsafe,
            None,
            format!("{reason}: landing {airborne} drone(s) and ending the flight"),
        );
        self.fatal = Some(reason);
        self.quit = true;
        self.land_all(now_s);
    }

    /// Injected faults (tests) and the recorder's health: a failed recorder ends the flight.
    fn check_faults(&mut self, now_s: f64) {
        if let (Some(f), Some(t0)) = (self.inject, self.first_takeoff_s)
            && now_s - t0 >= f.after_takeoff_s
        {
            self.inject = None;
            match f.kind {
                FaultKind::PlannerPanic => {
                    self.event(
                        EventLevel::Warning,
                        EventKind::Info,
                        None,
                        "injected fault: the planner's next solve panics",
                    );
                    self.planner.inject_panic();
                }
                FaultKind::RecorderError => {
                    self.event(
                        EventLevel::Warning,
                        EventKind::Info,
                        None,
                        "injected fault: the recorder fails",
                    );
                    if let Some(r) = self.logbook.recorder() {
                        r.inject_failure();
                    }
                }
            }
        }
        if self.fatal.is_none() && self.logbook.recorder().is_some_and(|r| r.failed()) {
            self.end_early(
                "the recorder failed (the flight is no longer recorded)".into(),
                now_s,
            );
        }
    }

    /// Ping every connected drone's emergency-stop watchdog (the first ping arms it).
    async fn ping_watchdogs(&self) {
        for s in &self.slots {
            if let Some(l) = &s.link {
                let _ = l.cf.supervisor.send_emergency_stop_watchdog().await;
            }
        }
    }

    /// The virtual drones' true states into `/<drone>/truth`.
    fn truth_tick(&mut self) {
        if self.truth.is_empty() {
            return;
        }
        let t = self.t_ns();
        for r in self.truth.sample(t) {
            self.logbook.log(t, r);
        }
    }

    fn update_guard(&self) {
        self.guard.update(self.slots.iter().map(|s| {
            (
                s.link.as_ref().map(|l| l.cf.clone()),
                s.flight.airborne(),
                s.position(),
            )
        }));
    }

    async fn finish(mut self) -> MissionReport {
        // Anything still spinning gets a stop (a quit from Ready, a locked drone, …).
        for i in 0..self.slots.len() {
            if self.slots[i].flight.airborne()
                && let Some(cf) = self.slots[i].link.as_ref().map(|l| l.cf.clone())
            {
                control::send_stop(&cf).await;
            }
        }
        // STOP ALL senders finish their rounds (under 0.1 s) before the links go.
        for t in std::mem::take(&mut self.stop_tasks) {
            let _ = tokio::time::timeout(Duration::from_secs(1), t).await;
        }
        // Let the last stops take effect, so the log ends on the drones' final true state
        // (at most 0.5 s; a drone that fell from a STOP ALL comes to rest on the floor).
        for _ in 0..50 {
            self.truth_tick();
            if self.truth.all_down() {
                break;
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        let failed: Vec<(String, String)> = self
            .slots
            .iter()
            .filter_map(|s| match &s.link_state {
                LinkState::Failed(r) | LinkState::Lost(r) => Some((s.cfg.name.clone(), r.clone())),
                _ => None,
            })
            .collect();
        let all_down = self
            .slots
            .iter()
            .all(|s| !s.flight.airborne() && s.flight != DroneFlight::Preparing);
        let min_separation = self.separation.min_so_far().map(|(t, a, b, d)| {
            (
                t,
                self.slots[a].cfg.name.clone(),
                self.slots[b].cfg.name.clone(),
                d,
            )
        });
        let (p50, p99) = self.planner.percentiles();
        let truth = self.truth.ends();
        match &self.fatal {
            Some(r) => {
                let r = r.clone();
                self.event(
                    EventLevel::Error,
                    EventKind::Error,
                    None,
                    format!("mission ended early: {r}"),
                )
            }
            None => self.event(EventLevel::Info, EventKind::Info, None, "mission ended"),
        }
        self.guard.clear();
        // Dropping the links stops their telemetry tasks and disconnects.
        for s in &mut self.slots {
            s.link = None;
        }
        let (summary, recording) = self.logbook.finish();
        MissionReport {
            summary,
            recording: recording.map(|r| r.map_err(|e| e.to_string())),
            failed,
            min_separation,
            delta_m: self.profile.flight.safety_radius_m,
            planner_calls: self.planner.calls,
            deadline_misses: self.planner.deadline_misses,
            over_budget: self.planner.over_budget,
            planner_p50_ms: p50,
            planner_p99_ms: p99,
            all_down,
            sim: self.sim,
            fatal: self.fatal,
            truth,
        }
    }
}

/// Shared handle type for the mission's drones, for the guard.
pub type SharedCf = Arc<crazyflie_lib::Crazyflie>;
