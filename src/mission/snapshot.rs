//! What the screen shows: an immutable [`Snapshot`] of the mission, published by the mission
//! task (a `tokio::sync::watch`), and the [`Action`]s the screen sends back. The UI renders
//! snapshots and emits actions; it never reaches into the mission, and the control loops and
//! planner never wait on the UI.
//!
//! Units: metres, m/s, seconds, volts, milliseconds where the name says `_ms`; world frame
//! (x forward, y left, z up).

use crate::profile::{Arena, FlightMode};

/// One frame's worth of mission state.
#[derive(Clone, Debug, Default)]
pub struct Snapshot {
    /// Seconds since the mission started.
    pub t_s: f64,
    pub profile_name: String,
    pub mode: FlightMode,
    /// `centralised` or `distributed`.
    pub solver: String,
    pub phase: Phase,
    /// Safety radius Δ, m.
    pub delta_m: f64,
    /// Separations below Δ + margin raise a warning, m.
    pub alarm_margin_m: f64,
    /// The profile's flight height (`[flight] height_m`), m: the reference line of the
    /// console's height view.
    pub flight_height_m: f64,
    pub arena: Option<Arena>,
    pub drones: Vec<DroneView>,
    /// One line per shared radio (`radio0 998 tx/s ack 97% retr 0.12 4.1ms`).
    pub radios: Vec<String>,
    pub formation: Option<FormationView>,
    pub planner: PlannerView,
    pub separations: SeparationView,
    /// Newest last; the mission keeps the last few hundred.
    pub events: Vec<EventLine>,
    pub recording: Option<RecordingView>,
    /// True when the data comes from a log being reviewed rather than live drones.
    pub review: Option<ReviewView>,
}

/// Where the mission is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Phase {
    #[default]
    Connecting,
    /// Connected (or failed), on the floor, origins set: ready to take off.
    Ready,
    TakingOff,
    /// Airborne, holding or flying formations.
    Flying,
    Landing,
    Landed,
    /// Emergency stop: every drone's motors cut.
    Stopped,
}

impl std::fmt::Display for Phase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Connecting => "connecting",
            Self::Ready => "ready",
            Self::TakingOff => "taking off",
            Self::Flying => "flying",
            Self::Landing => "landing",
            Self::Landed => "landed",
            Self::Stopped => "STOPPED",
        })
    }
}

/// The link of one drone.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum LinkState {
    /// Connecting: the stage it has reached (`TOC log 120/300 param 0/?`, `origin`, …).
    Connecting(String),
    Connected,
    /// Could not connect; the reason. The drone can be retried or left out.
    Failed(String),
    /// Was connected and the link ended; the reason.
    Lost(String),
    /// Left out by the operator.
    Excluded,
    #[default]
    Idle,
}

/// Kalman origin / estimator state.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum EstimatorView {
    #[default]
    Unknown,
    /// Variance spread (max − min over the window) still above the threshold.
    Converging {
        spread: f64,
    },
    Converged,
    /// Did not converge within the profile's timeout.
    TimedOut,
}

/// One drone's row and map data.
#[derive(Clone, Debug, Default)]
pub struct DroneView {
    pub name: String,
    pub uri: String,
    pub link: LinkState,
    /// Fraction of link checks answered (radio: ack rate), 0..1.
    pub ack_rate: Option<f64>,
    /// Echo round trip, ms.
    pub latency_ms: Option<f64>,
    /// Packets per second host → drone and drone → host.
    pub up_pps: f64,
    pub down_pps: f64,
    pub battery_v: Option<f64>,
    /// `ok`, `charging`, `low`, …
    pub battery_state: String,
    /// Supervisor state: `ready`, `flying`, `locked`, `tumbled`, …
    pub supervisor: String,
    pub estimator: EstimatorView,
    pub position_m: Option<[f64; 3]>,
    pub velocity_mps: Option<[f64; 3]>,
    pub yaw_rad: Option<f64>,
    pub target_m: Option<[f64; 2]>,
    /// Planned horizon positions (x, y), m, first = next step.
    pub plan_m: Vec<[f64; 2]>,
    /// Recent positions (x, y), m, oldest first.
    pub trail_m: Vec<[f64; 2]>,
    /// What is being sent, in words with units ("v (0.21, −0.10) m/s z 0.50 m").
    pub command: String,
    /// The drone's own phase when it differs from the mission's (e.g. `landed` early).
    pub note: String,
    /// The connect-time checks in one line (`fw 2026.08 · CRTP 12 · decks bcFlow2 · 4.18 V`).
    pub checks: String,
}

/// Which formation is being flown.
#[derive(Clone, Debug, Default)]
pub struct FormationView {
    pub index: usize,
    pub count: usize,
    pub name: String,
    pub elapsed_s: f64,
    pub hold_s: f64,
    /// True when formations advance by time (headless / auto), false when by key.
    pub auto: bool,
}

/// Planner status for the status panel.
#[derive(Clone, Debug, Default)]
pub struct PlannerView {
    pub running: bool,
    /// Last outcome in words: `solved`, `infeasible (holding)`, `late (holding)`, …
    pub status: String,
    /// True when the last outcome made the drones hold (fallback).
    pub holding: bool,
    pub last_ms: f64,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub iterations: usize,
    /// ADMM residuals of the last call (distributed solver).
    pub primal_residual: Option<f64>,
    pub dual_residual: Option<f64>,
    pub calls: u64,
    pub deadline_misses: u64,
    /// Results over the time budget (flown as the fallback).
    pub over_budget: u64,
    pub period_ms: f64,
    /// The live model check per airborne drone: (name, RMS of measured − predicted over
    /// the window m, warning raised) — `mission::core::model_check`.
    pub model: Vec<(String, Option<f64>, bool)>,
    /// The model check's warning threshold, m.
    pub model_threshold_m: f64,
}

/// Alarm level of the separation monitor.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord)]
pub enum AlarmLevel {
    #[default]
    Clear,
    /// A pair is closer than Δ + margin.
    Warning,
    /// A pair is closer than Δ.
    Violation,
}

/// Pairwise separations.
#[derive(Clone, Debug, Default)]
pub struct SeparationView {
    /// (drone a, drone b, distance m) for every connected pair.
    pub pairs: Vec<(usize, usize, f64)>,
    /// The closest pair.
    pub min: Option<(usize, usize, f64)>,
    /// (t_s, minimum distance m), oldest first, for the chart.
    pub history: Vec<(f64, f64)>,
    pub alarm: AlarmLevel,
    /// Smallest separation seen so far in this flight, m.
    pub min_so_far_m: Option<f64>,
}

/// One line of the event log.
#[derive(Clone, Debug)]
pub struct EventLine {
    pub t_s: f64,
    pub level: EventLevel,
    pub text: String,
}

/// Severity of an event (as `foxglove.Log` levels).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum EventLevel {
    Debug,
    Info,
    Warning,
    Error,
}

/// Recording state.
#[derive(Clone, Debug, Default)]
pub struct RecordingView {
    pub path: String,
    pub messages: u64,
    pub drops: u64,
}

/// Review playback state (when the snapshot comes from a log). The playback position is the
/// snapshot's own `t_s` (seconds since the start of the recorded mission).
#[derive(Clone, Debug, Default)]
pub struct ReviewView {
    pub file: String,
    pub duration_s: f64,
    pub playing: bool,
    pub speed: f64,
}

/// What the operator asked for. The UI maps keys to these through a table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Action {
    /// Retry connecting the drones that failed (or are lost).
    RetryFailed,
    /// Leave drone `i` out of (or back into) the flight.
    ToggleExclude(usize),
    TakeOff,
    /// Start or stop the MPC planner.
    TogglePlanner,
    NextFormation,
    /// Switch on-board ↔ off-board (only on the floor).
    ToggleMode,
    /// Switch centralised ↔ distributed.
    ToggleSolver,
    /// Move drone `i`'s target by (dx, dy) metres.
    NudgeTarget {
        drone: usize,
        dx_m: f64,
        dy_m: f64,
    },
    Land,
    /// Emergency: cut every drone's motors at once.
    StopAll,
    /// Send a crash recovery to every drone on the floor whose supervisor reports a crash.
    RecoverCrashed,
    /// Land (if flying) and quit.
    Quit,
}
