//! The mission's view of each drone: its link, telemetry, flight phase, targets and what it
//! is being sent. Owned by the mission task alone (no locks); the screen sees copies in
//! snapshots.
//!
//! Units: m, m/s, rad, V; mission time in seconds since the run's start.

use std::collections::VecDeque;

use crate::control::{OffboardLqr, VelocityReference};
use crate::profile::DroneConfig;

use super::bringup::DroneLink;
use super::core::failsafe::{BatteryWatch, StaleWatch};
use super::core::model_check::ModelCheck;
use super::snapshot::{EstimatorView, LinkState};
use super::telemetry::{StateSample, StatusSample};

/// Trail length kept for the map, samples (at the 20 Hz snapshot rate: 10 s).
pub const TRAIL_LEN: usize = 200;

pub use super::core::DroneFlight;

/// One drone as the mission knows it.
pub struct DroneSlot {
    pub cfg: DroneConfig,
    pub link: Option<DroneLink>,
    pub link_state: LinkState,
    /// Bring-up running (no second one may start).
    pub connecting: bool,
    pub excluded: bool,
    pub estimator: EstimatorView,
    pub state: Option<StateSample>,
    /// Mission time of the latest state, s.
    pub state_t_s: f64,
    /// The drone's log clock mapped to mission time (how old its estimates are).
    pub clock: super::latency::LinkClock,
    pub status: Option<StatusSample>,
    /// Recent echo results (round trip ms, or `None` when lost), newest last.
    pub pings: VecDeque<Option<f64>>,
    /// Packet counters at the last rate computation, and the rates, packets/s.
    pub counters_at: (f64, u64, u64),
    pub pps: (f64, f64),
    /// The link's latest radio statistics (`None` off a radio).
    pub radio: Option<crazyflie_lib::crazyflie_link::RadioLinkStatistics>,
    pub flight: DroneFlight,
    /// Where the drone holds when no plan drives it, m.
    pub hold_m: [f64; 2],
    /// Where the drone is sent, m (formation or manual).
    pub target_m: [f64; 2],
    /// The planner's velocity reference for this period, m/s.
    pub plan_cmd: Option<[f64; 2]>,
    /// The last plan's positions (p(0) at mission time `plan_t0_s`), m.
    pub plan_m: Vec<[f64; 2]>,
    /// The last plan's planning states (6.9) at the same steps: position m, velocity m/s,
    /// tilt rad (world frame, [`crate::model::PlanningModel`]'s rows).
    pub plan_states: Vec<Vec<f64>>,
    pub plan_t0_s: f64,
    pub command: String,
    pub trail: VecDeque<[f64; 2]>,
    /// Off-board controller (present while flying off-board).
    pub lqr: Option<OffboardLqr>,
    /// The live model check (built at take-off for the mode flown; `None` before).
    pub model_check: Option<ModelCheck>,
    /// Mission time of the last estimate the model check saw, and of its last log, s.
    pub model_seen_t_s: f64,
    pub model_logged_t_s: f64,
    /// Off-board: the LQR's reference point while the planner drives the drone by velocity
    /// references (the loop the off-board planning model describes).
    pub velocity_ref: VelocityReference,
    /// Off-board: the rate commands [roll, pitch] (body, rad/s) passed through the loop's
    /// lag (`model::offboard_loop::LOOP_LAG_S`) — the rate the drone turns at as the loop
    /// model has it, known on the host as e is (the telemetry carries no gyro).
    pub rate_lag_radps: [f64; 2],
    /// Off-board drone handed to the firmware's own controller (stale telemetry).
    pub takeover: bool,
    /// Mission time of the last setpoint sent, s.
    pub last_setpoint_s: f64,
    /// The last horizontal velocity sent while its estimate was fresh (world frame), m/s:
    /// what its firmware keeps flying if nothing reaches it afterwards (off-board, where
    /// rates are sent, its estimated velocity then).
    pub held_mps: [f64; 2],
    /// An estimate older than this is stale (`[failsafe] stale_telemetry_s`), s.
    pub stale_s: f64,
    pub battery: BatteryWatch,
    pub stale: StaleWatch,
    /// Vertical speed at the last confirmed touchdown, m/s.
    pub touchdown_speed_mps: Option<f64>,
    /// The connect-time checks in one line (empty before they ran).
    pub checks: String,
    /// The connect-time checks found that it arms only on request (used at take-off until
    /// the status telemetry has its supervisor bits).
    pub needs_arming: bool,
    /// Since when its motion-capture poses are lost (mission time, s), if they are.
    pub pose_lost_since_s: Option<f64>,
    /// Landing because its remote agent fell silent: since when the planner has had it as an
    /// obstacle (the call after its first silent one), mission time, s. Reset by every landing.
    pub obstacle_since_s: Option<f64>,
}

impl DroneSlot {
    pub fn new(cfg: DroneConfig, stale_s: f64) -> Self {
        let start = [cfg.start_m[0], cfg.start_m[1]];
        Self {
            cfg,
            link: None,
            link_state: LinkState::Idle,
            connecting: false,
            excluded: false,
            estimator: EstimatorView::Unknown,
            state: None,
            state_t_s: f64::NEG_INFINITY,
            clock: Default::default(),
            status: None,
            pings: VecDeque::new(),
            counters_at: (0.0, 0, 0),
            pps: (0.0, 0.0),
            radio: None,
            flight: DroneFlight::Idle,
            hold_m: start,
            target_m: start,
            plan_cmd: None,
            plan_m: Vec::new(),
            plan_states: Vec::new(),
            plan_t0_s: 0.0,
            command: String::new(),
            trail: VecDeque::new(),
            lqr: None,
            velocity_ref: VelocityReference::default(),
            rate_lag_radps: [0.0; 2],
            model_check: None,
            model_seen_t_s: f64::NEG_INFINITY,
            model_logged_t_s: f64::NEG_INFINITY,
            takeover: false,
            last_setpoint_s: f64::NEG_INFINITY,
            held_mps: [0.0; 2],
            stale_s,
            battery: BatteryWatch::default(),
            stale: StaleWatch::default(),
            touchdown_speed_mps: None,
            checks: String::new(),
            needs_arming: false,
            pose_lost_since_s: None,
            obstacle_since_s: None,
        }
    }

    /// Connected and not left out.
    pub fn active(&self) -> bool {
        self.link.is_some() && !self.excluded && self.link_state == LinkState::Connected
    }

    /// The latest state if it is fresh at `now_s`.
    pub fn fresh_state(&self, now_s: f64) -> Option<&StateSample> {
        self.state
            .as_ref()
            .filter(|_| now_s - self.state_t_s <= self.stale_s)
    }

    /// Estimated position, m.
    pub fn position(&self) -> Option<[f64; 3]> {
        self.state.map(|s| s.position_m)
    }

    /// Fraction of the radio's transactions acknowledged (on a radio link), else of the
    /// recent echoes that came back.
    pub fn ack_rate(&self) -> Option<f64> {
        if let Some(r) = &self.radio
            && r.radio_send_rate > 0.0
        {
            return Some(r.link_quality as f64);
        }
        (!self.pings.is_empty()).then(|| {
            self.pings.iter().filter(|p| p.is_some()).count() as f64 / self.pings.len() as f64
        })
    }

    /// How far ahead of its latest estimate the planner should take the drone at `now_s`:
    /// the estimate's age plus its setpoints' delay, s ([`super::latency`]); zero without
    /// an estimate.
    pub fn lead_s(&self, now_s: f64) -> f64 {
        self.state.map_or(0.0, |s| {
            super::latency::lead_s(&self.clock, s.cf_time_ms, now_s, self.pings.iter().copied())
        })
    }

    /// Mean round trip of the recent echoes, ms.
    pub fn latency_ms(&self) -> Option<f64> {
        let ok: Vec<f64> = self.pings.iter().flatten().copied().collect();
        (!ok.is_empty()).then(|| ok.iter().sum::<f64>() / ok.len() as f64)
    }
}

/// Supervisor state in words from the `supervisor.info` bits.
pub fn supervisor_name(bits: u16) -> &'static str {
    let bit = |n: u16| bits & (1 << n) != 0;
    if bit(6) {
        "locked"
    } else if bit(7) {
        "crashed"
    } else if bit(5) {
        "tumbled"
    } else if bit(4) {
        "flying"
    } else if bit(3) {
        "ready"
    } else if bit(1) {
        "armed"
    } else if !bit(2) && bit(0) {
        // Auto-arming off (a Crazyflie 2.1 Brushless): waits for an arming request.
        "disarmed"
    } else {
        "not ready"
    }
}

/// Battery state in words from `pm.state`.
pub fn battery_name(state: i8) -> &'static str {
    match state {
        0 => "ok",
        1 => "charging",
        2 => "charged",
        3 => "low",
        4 => "shut down",
        _ => "unknown",
    }
}
