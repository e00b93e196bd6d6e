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

use crate::control::ThrustMap;
use crate::link::{DiskTocCache, LinkEnv};
use crate::plan::{PlanModel, SolverKind};
use crate::profile::{FlightMode, Profile};
use crate::record::{
    EventKind, FlightSummary, Logbook, Record, Recorder, RecordingReport, RunInfo, StatsConfig,
    foxglove::LogLevel,
};
use crate::time::RunClock;

use super::bringup::DroneEvent;
use super::control;
use super::core::failsafe::LostDrone;
use super::exits::{ExitRequest, ExitWatch};
use super::fleet::{DroneFlight, DroneSlot};
use super::guard::FleetGuard;
use super::inject::InjectedFault;
use super::planning::{ModeModels, PlannerLink};
use super::separation::SeparationMonitor;
use super::simfleet::SimFleet;
use super::snapshot::{Action, EventLevel, EventLine, LinkState, Phase, Snapshot};
use super::truth::{TruthEnd, TruthWatch};

/// Control loop period, s.
pub const CONTROL_PERIOD_S: f64 = 0.01;
/// Snapshot / separation period, in control ticks (20 Hz).
const VIEW_EVERY: u64 = 5;
/// Scene / tf period, in control ticks (10 Hz).
const SCENE_EVERY: u64 = 10;
/// Events kept for the screen.
const EVENTS_KEPT: usize = 300;
/// Emergency-stop watchdog ping period, in control ticks (250 ms: four pings per the
/// firmware's 1000 ms timeout, `supervisor.c`), when `flight.emergency_stop_watchdog` is on.
const WATCHDOG_PING_EVERY: u64 = 25;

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
    /// Where TOCs are cached (the user's cache, [`DiskTocCache::from_env`]; tests point it
    /// elsewhere).
    pub toc_cache: DiskTocCache,
    /// Agents in other processes (`--agents zenoh`, [`crate::net`]) plan instead of the
    /// in-process planner; the live sink, if any, sees every record.
    pub remote: Option<super::remote::RemoteHookup>,
    /// Serve the flight live over Foxglove WebSocket on this address
    /// ([`crate::record::foxglove_ws`]; `--foxglove`, `[record] foxglove`).
    pub foxglove: Option<std::net::SocketAddr>,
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
            toc_cache: DiskTocCache::from_env(),
            remote: None,
            // Checked when the profile was loaded.
            foxglove: profile
                .record
                .foxglove
                .as_deref()
                .and_then(|a| crate::record::foxglove_ws::parse_addr(a).ok()),
        }
    }
}

/// What a finished mission reports.
pub struct MissionReport {
    pub summary: FlightSummary,
    pub recording: Option<Result<RecordingReport, String>>,
    /// Drones that failed or were lost: (name, reason).
    pub failed: Vec<(String, String)>,
    /// Smallest separation between fresh estimates (t s, drone a, drone b, m).
    pub min_separation: Option<(f64, String, String, f64)>,
    /// Smallest distance from a flying drone's fresh estimate to where an obstacle (a drone
    /// lost, unseen or landing) is predicted to be, the nearest point of its track,
    /// horizontal: (t s, drone, obstacle, m); `None` if there was no obstacle.
    pub min_to_obstacles: Option<(f64, String, String, f64)>,
    /// Where each drone lost in flight may lie at the end (its obstacle's last track): the
    /// others cannot reach a target within Δ + the planning margin of it.
    pub lost_where: Vec<(String, super::core::failsafe::Track)>,
    pub delta_m: f64,
    pub planner_calls: u64,
    pub deadline_misses: u64,
    /// Planner results that came back over `mpc.time_budget_ms` (flown as the fallback).
    pub over_budget: u64,
    pub planner_p50_ms: f64,
    pub planner_p99_ms: f64,
    /// Every drone that took off is confirmed down with motors off (or was stopped).
    pub all_down: bool,
    /// Per drone (profile order): its last flight phase (`landed`, `unconfirmed`, `stopped`,
    /// …) and its touchdown speed, m/s.
    pub outcomes: Vec<(String, &'static str, Option<f64>)>,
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
    /// The planning model of each mode; the planner uses the one of `mode`.
    pub plan_models: ModeModels,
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
    /// The last plan came within Δ of an obstacle's reach.
    pub last_plan_obstacle_short: bool,
    pub last_plan_ms: f64,
    pub last_iterations: usize,
    pub last_residuals: (Option<f64>, Option<f64>),
    pub ever_airborne: Vec<bool>,
    /// Drones lost in flight: obstacles for the others to the end of the flight (in the air,
    /// then where they may lie on the floor; `core::failsafe`).
    pub lost: Vec<LostDrone>,
    /// The planned drones hold: a plan made before a lost or unseen drone was known crosses
    /// where it may be (until the planner's next plan, which plans around it).
    pub obstacle_hold: bool,
    /// A swarm landing's stop: the planned drones keep their height, planned, until the
    /// planner has them at rest (`operator::land_all`).
    pub landing_stop: Option<super::core::actions::LandingStop>,
    /// Smallest distance from a fresh estimate to an obstacle's predicted track so far:
    /// (t s, drone, obstacle drone, m) (`logging::separation_tick`).
    pub obstacle_min: Option<(f64, usize, usize, f64)>,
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
    // The radio budget: telemetry slowed to what the radios carry, said before take-off —
    // for the mode this flight starts in (off-board sends a setpoint per control tick).
    profile.mode = opts.mode;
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
    }
    .with_toc_cache(opts.toc_cache.clone())
    .with_positioning(super::positioning::PositioningEnv {
        config: profile.positioning.clone(),
        feed: super::mocap::PoseFeed::start(&profile, &sim).await,
    });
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
    // Live views: Foxglove (which may start a file-less recorder for --no-record), then the
    // Zenoh publisher of `--agents zenoh`.
    let (recorder, live_events) =
        crate::record::foxglove_ws::attach(recorder, opts.foxglove, &profile.record);
    let recorder = match (recorder, &opts.remote) {
        (r, Some(h)) => match h.take_live() {
            Some(sink) => {
                // With --no-record the live topics still flow: a recorder without a file.
                let r = r.or_else(|| Recorder::live_only(&profile.record).ok());
                if let Some(r) = &r {
                    r.add_live(sink);
                }
                r
            }
            None => r,
        },
        (r, None) => r,
    };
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
    let models = ModeModels::new(&profile, mpc.period_s);
    let model = models.of(opts.mode, mpc.offboard_loop_model).clone();
    let mut m = Mission {
        thrust_map: ThrustMap::new(profile.lqr.thrust_map, &profile.vehicle),
        separation: SeparationMonitor::new(
            profile.flight.safety_radius_m,
            profile.flight.alarm_margin_m,
        ),
        slots: profile
            .drones
            .iter()
            .cloned()
            .map(|d| DroneSlot::new(d, profile.failsafe.stale_telemetry_s))
            .collect(),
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
        )
        .with_remote(opts.remote.as_ref().map(|h| h.agents.clone())),
        mode: opts.mode,
        plan_models: models,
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
        last_plan_obstacle_short: false,
        last_plan_ms: 0.0,
        last_iterations: 0,
        last_residuals: (None, None),
        lost: Vec::new(),
        obstacle_hold: false,
        landing_stop: None,
        obstacle_min: None,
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
            format!(
                "planning model ({}): {e}; the planner cannot run",
                opts.mode
            ),
        );
    }
    if !m.profile.shelved.is_empty() {
        m.event(
            EventLevel::Info,
            EventKind::Info,
            None,
            format!(
                "on the shelf (enabled = false, not flown): {}",
                m.profile.shelved.join(", ")
            ),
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
    for (level, text) in live_events {
        let level = match level {
            LogLevel::Error => EventLevel::Error,
            _ => EventLevel::Info,
        };
        m.event(level, EventKind::Recorder, None, text);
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
                    m.stop_all(&format!("{reason} again")).await;
                }
            }
        }
        m.check_faults(now_s);
        m.update_phase();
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

    /// Emergency stop of every drone; `by` says what asked for it (logged with the event).
    pub(super) async fn stop_all(&mut self, by: &str) {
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
                "STOP ALL ({by}): emergency stop sent to {n} drone(s) ({} times each); they are locked until rebooted",
                super::estop::STOP_REPEATS
            ),
        );
    }

    pub(super) fn update_guard(&self) {
        self.guard.update(self.slots.iter().map(|s| {
            (
                s.link.as_ref().map(|l| l.cf.clone()),
                s.flight.airborne(),
                s.position(),
            )
        }));
    }

    pub(super) async fn finish(mut self) -> MissionReport {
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
                _ if matches!(s.flight, DroneFlight::Crashed { .. }) => Some((
                    s.cfg.name.clone(),
                    "crashed in flight (the supervisor cut its motors)".into(),
                )),
                _ if s.flight == DroneFlight::Unconfirmed => Some((
                    s.cfg.name.clone(),
                    "landing unconfirmed (handed to the firmware's landing, never seen down)"
                        .into(),
                )),
                _ => None,
            })
            .collect();
        // An unconfirmed landing is not "down": nobody saw it land.
        let all_down = self.slots.iter().all(|s| {
            !s.flight.airborne()
                && !matches!(s.flight, DroneFlight::Preparing | DroneFlight::Unconfirmed)
        });
        let min_separation = self.separation.min_so_far().map(|(t, a, b, d)| {
            (
                t,
                self.slots[a].cfg.name.clone(),
                self.slots[b].cfg.name.clone(),
                d,
            )
        });
        let min_to_obstacles = self.obstacle_min.map(|(t, a, b, d)| {
            (
                t,
                self.slots[a].cfg.name.clone(),
                self.slots[b].cfg.name.clone(),
                d,
            )
        });
        let lost_where = self
            .lost
            .iter()
            .map(|l| {
                let end = l.track_at(f64::INFINITY, &self.profile.failsafe);
                (self.slots[l.drone].cfg.name.clone(), end)
            })
            .collect();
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
        // A live-only recorder (`--no-record --foxglove`) wrote no file to report.
        let recording = recording.filter(|_| self.recording_path.is_some());
        MissionReport {
            summary,
            recording: recording.map(|r| r.map_err(|e| e.to_string())),
            failed,
            min_separation,
            min_to_obstacles,
            lost_where,
            delta_m: self.profile.flight.safety_radius_m,
            planner_calls: self.planner.calls,
            deadline_misses: self.planner.deadline_misses,
            over_budget: self.planner.over_budget,
            planner_p50_ms: p50,
            planner_p99_ms: p99,
            all_down,
            outcomes: self
                .slots
                .iter()
                .map(|s| (s.cfg.name.clone(), s.flight.name(), s.touchdown_speed_mps))
                .collect(),
            sim: self.sim,
            fatal: self.fatal,
            truth,
        }
    }
}

/// Shared handle type for the mission's drones, for the guard.
pub type SharedCf = Arc<crazyflie_lib::Crazyflie>;
