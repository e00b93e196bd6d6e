//! [`VirtualCrazyflie`]: the sans-IO core of one virtual Crazyflie 2.1 + Flow Deck v2. It owns
//! the physics, sensors, estimator, commander, high-level commander, supervisor, PID
//! cascade, battery and the CRTP services, and runs the firmware's 1 kHz main loop in fixed
//! 1 ms ticks (500 Hz attitude/rate, 100 Hz position/velocity and HL commander, 25 Hz
//! supervisor, log blocks at their periods), with the physics sub-stepped inside each tick.
//!
//! Deterministic: the same parameters, seed and sequence of (time, packet) inputs give the
//! same outputs. Time comes in as nanoseconds since boot; inside, ticks count milliseconds.
//! Packet handling lives in [`super::server`].

use std::collections::VecDeque;

use crazyflie_lib::crazyflie_link::Packet;

use super::battery::Battery;
use super::estimator::{Estimator, Sensors};
use super::log::LogServer;
use super::logvars::Telemetry;
use super::mixer::mix;
use super::params::{P, ParamStore};
use super::physics::Physics;
use super::pid::{ControlState, PidController};
use super::planner::Planner;
use super::rng::SimRng;
use super::setpoint::{Commander, PRIORITY_HIGH_LEVEL, Setpoint, level_out};
use super::supervisor::{Supervisor, SupervisorInput, SupervisorParams, SupervisorState};
use super::trajectory::Trajectories;
use super::{TruthState, VirtualParams};

const NS_PER_MS: u64 = 1_000_000;
/// Firmware TX queue depth (`crtp.c`): packets beyond it are dropped, oldest kept.
const DOWNLINK_QUEUE: usize = 200;
const RADIO_ACTIVITY_MS: u64 = 1000;

/// One virtual Crazyflie. See the module documentation.
pub struct VirtualCrazyflie {
    pub(super) cfg: VirtualParams,
    /// Ticks executed = the next tick's time in ms.
    pub(super) tick_ms: u64,
    pub(super) physics: Physics,
    physics_substeps: u32,
    pub(super) estimator: Estimator,
    sensors: Sensors,
    rng: SimRng,
    pub(super) params: ParamStore,
    pub(super) log: LogServer,
    pub(super) commander: Commander,
    pub(super) planner: Planner,
    /// Trajectory memory and definitions of the high-level commander.
    pub(super) trajectories: Trajectories,
    pub(super) supervisor: Supervisor,
    pid: PidController,
    pub(super) battery: Battery,
    motor_cmd: [u16; 4],
    vbat_measured_v: f64,
    pub(super) tm: Telemetry,
    downlink: VecDeque<Packet>,
    pub(super) echo_queue: VecDeque<(u64, Packet)>,
    pub(super) last_uplink_ms: Option<u64>,
    dropped_downlink: u64,
}

impl VirtualCrazyflie {
    /// Boot a virtual Crazyflie sitting on the floor at its start pose. The estimator's
    /// origin is 0 (set `kalman.initial*` and reset to place it), as after a real boot.
    pub fn new(cfg: VirtualParams) -> Self {
        let sim = &cfg.sim;
        let physics = Physics::new(
            cfg.vehicle.clone(),
            [cfg.start_position_m[0], cfg.start_position_m[1]],
            cfg.start_yaw_rad,
            sim.crash_impact_speed_mps,
        );
        let estimator = Estimator::new(sim.noise.clone(), &physics);
        let battery = Battery::new(&sim.battery, cfg.faults.battery_sag_ohm);
        let step_us = sim.physics_step_us.clamp(1, 1000);
        let mut cf = Self {
            rng: SimRng::new(sim.seed, &cfg.name, "sensors"),
            params: ParamStore::new(&cfg.gains),
            physics_substeps: (1000 / step_us).max(1),
            physics,
            estimator,
            sensors: Sensors::default(),
            log: LogServer::new(),
            commander: Commander::default(),
            planner: Planner::default(),
            trajectories: Trajectories::default(),
            supervisor: Supervisor::default(),
            pid: PidController::default(),
            vbat_measured_v: battery.voltage_v(),
            battery,
            motor_cmd: [0; 4],
            tm: Telemetry::default(),
            downlink: VecDeque::new(),
            echo_queue: VecDeque::new(),
            last_uplink_ms: None,
            dropped_downlink: 0,
            tick_ms: 0,
            cfg,
        };
        for line in [
            "SYS: ----------------------------".to_string(),
            "SYS: Crazyflie 2.1 is up and running!".to_string(),
            format!("SYS: Virtual Crazyflie '{}'", cf.cfg.name),
            format!(
                "SYS: Firmware {} (virtual)",
                super::server::FIRMWARE_VERSION
            ),
            "DECK_CORE: 1 deck(s) found".to_string(),
            "DECK_CORE: Deck 0 is: bcFlow2".to_string(),
            "ESTKALMAN: Kalman estimator ready".to_string(),
            "SUP: Ready to fly (auto-armed)".to_string(),
        ] {
            cf.console(&line);
        }
        cf.refresh_telemetry();
        cf
    }

    /// The drone's name.
    pub fn name(&self) -> &str {
        &self.cfg.name
    }

    /// Simulated time reached, ns since boot.
    pub fn now_ns(&self) -> u64 {
        self.tick_ms * NS_PER_MS
    }

    /// Run every 1 ms tick up to and including `now_ns` (fixed steps; a late call catches up).
    pub fn advance_to(&mut self, now_ns: u64) {
        while self.tick_ms * NS_PER_MS <= now_ns {
            self.tick();
        }
    }

    /// Handle one host → Crazyflie packet arriving at `now_ns` (the firmware first runs
    /// up to that time, then reacts, as its CRTP tasks do between stabiliser ticks).
    pub fn handle_uplink(&mut self, now_ns: u64, packet: &Packet) {
        self.advance_to(now_ns);
        self.last_uplink_ms = Some(self.tick_ms);
        self.dispatch(packet);
    }

    /// Next Crazyflie → host packet, if any.
    pub fn pop_downlink(&mut self) -> Option<Packet> {
        self.downlink.pop_front()
    }

    /// Packets the firmware's TX queue had to drop because nobody read them.
    pub fn dropped_downlink(&self) -> u64 {
        self.dropped_downlink
    }

    /// Apply a battery-sag fault at run time.
    pub fn set_battery_sag_ohm(&mut self, ohm: f64) {
        self.battery.set_sag_ohm(ohm);
    }

    pub(super) fn send(&mut self, port: u8, channel: u8, data: Vec<u8>) {
        if self.downlink.len() >= DOWNLINK_QUEUE {
            self.dropped_downlink += 1;
            return;
        }
        self.downlink.push_back(Packet::new(port, channel, data));
    }

    /// Console text: ≤ 30 bytes per packet, the line ending in the last packet only.
    pub(super) fn console(&mut self, line: &str) {
        let mut bytes = line.as_bytes().to_vec();
        bytes.push(b'\n');
        for chunk in bytes.chunks(30) {
            self.send(0, 0, chunk.to_vec());
        }
    }

    fn control_state(&self) -> ControlState {
        let e = &self.estimator.out;
        ControlState {
            position_m: e.position_m,
            velocity_mps: e.velocity_mps,
            attitude_deg: [
                e.rpy_rad[0].to_degrees(),
                -e.rpy_rad[1].to_degrees(),
                e.rpy_rad[2].to_degrees(),
            ],
        }
    }

    pub(super) fn now_s(&self) -> f64 {
        self.tick_ms as f64 / 1000.0
    }

    /// One 1 ms firmware tick at time `tick_ms`.
    fn tick(&mut self) {
        let k = self.tick_ms;
        self.sensors = self
            .estimator
            .sense(k, &self.physics, &mut self.rng, &self.sensors);
        if self.params.f(P::KReset) != 0.0 {
            let initial = [P::KInitX, P::KInitY, P::KInitZ, P::KInitYaw].map(|p| self.params.f(p));
            self.estimator.reset(k, &self.physics, initial);
            self.params.set(P::KReset, 0.0);
        }
        self.estimator.update(k, 1e-3, &self.physics);
        let tumble_check = self.params.f(P::SupTumbleCheck) != 0.0;
        self.supervisor
            .observe_acc(k, self.sensors.acc_g[2], tumble_check);
        let st = self.control_state();
        if k.is_multiple_of(10) {
            let e = self.estimator.out;
            let sp = self
                .planner
                .setpoint(self.now_s(), e.position_m, e.rpy_rad[2]);
            self.commander.submit(sp, PRIORITY_HIGH_LEVEL, k);
        }
        if k.is_multiple_of(40) {
            self.supervise(k);
        }
        let mut sp: Setpoint = *self.commander.active();
        if self.supervisor.levelling_out() {
            sp = level_out(&sp);
        }
        if !self.supervisor.motors_allowed() {
            sp = Setpoint::default();
        }
        let gyro = self.sensors.gyro_dps;
        let control = self
            .pid
            .update(k, &sp, &st, gyro, &self.params, &self.cfg.gains);
        self.motor_cmd = if self.supervisor.motors_allowed() {
            mix(&control)
        } else {
            [0; 4]
        };
        let dt = 1e-3 / self.physics_substeps as f64;
        for _ in 0..self.physics_substeps {
            self.physics.step(dt, self.motor_cmd);
        }
        let hover = self.physics.hover_thrust_n();
        self.battery
            .step(1e-3, self.physics.total_thrust_n(), hover);
        if k.is_multiple_of(10) {
            self.vbat_measured_v =
                self.battery.voltage_v() + self.rng.normal(self.cfg.sim.battery.noise_v);
        }
        self.tick_ms += 1;
        self.refresh_telemetry();
        let mut out = Vec::new();
        self.log.tick(k, &self.tm, &mut out);
        for (ch, data) in out {
            self.send(5, ch, data);
        }
        while self.echo_queue.front().is_some_and(|(due, _)| *due <= k) {
            if let Some((_, pk)) = self.echo_queue.pop_front() {
                self.send(15, 0, pk.get_data().clone());
            }
        }
    }

    fn supervise(&mut self, k: u64) {
        let input = SupervisorInput {
            now_ms: k,
            motors_running: self.motor_cmd.iter().any(|&m| m > 0),
            setpoint_age_ms: self.commander.age_ms(k),
        };
        let p = SupervisorParams {
            tumble_check: self.params.f(P::SupTumbleCheck) != 0.0,
            landed_timeout_ms: self.params.f(P::SupLandedTimeout) as u64,
        };
        if let Some(state) = self.supervisor.step(&input, &p) {
            self.on_supervisor_change(state);
        }
    }

    pub(super) fn on_supervisor_change(&mut self, state: SupervisorState) {
        use SupervisorState as S;
        let text = match state {
            S::Locked => {
                self.planner.stop();
                "SUP: Locked, reboot required"
            }
            S::Crashed => {
                self.planner.stop();
                "SUP: Crashed (tumbled)"
            }
            S::WarningLevelOut => "SUP: Setpoint timeout, levelling out",
            S::Flying => "SUP: Flying",
            S::Landed => "SUP: Landed",
            S::ReadyToFly => "SUP: Ready to fly",
            S::PreFlightChecksNotPassed => "SUP: Pre-flight checks not passed",
            S::PreFlightChecksPassed => "SUP: Pre-flight checks passed",
        };
        self.console(text);
    }

    /// The supervisor bitfield including the high-level commander bits.
    pub(super) fn supervisor_info(&self) -> u16 {
        let mut bits = self.supervisor.info_bits();
        if self.planner.is_active() {
            bits |= 1 << 8;
        }
        if self.planner.is_finished(self.now_s()) {
            bits |= 1 << 9;
        }
        bits
    }

    fn refresh_telemetry(&mut self) {
        let e = self.estimator.out;
        let s = self.sensors;
        let now = self.tick_ms;
        let info = self.supervisor_info();
        let t = &mut self.tm;
        t.est_pos_m = e.position_m;
        t.est_vel_mps = e.velocity_mps;
        t.est_acc_g = e.acc_g;
        t.est_rpy_rad = e.rpy_rad;
        t.est_quat = e.quat;
        t.est_body_vel_mps = e.body_velocity_mps;
        t.kalman_var = e.variance;
        t.gyro_dps = s.gyro_dps;
        t.acc_g = s.acc_g;
        t.zrange_mm = s.zrange_mm;
        t.flow_dx = s.flow_dx;
        t.flow_dy = s.flow_dy;
        t.flow_squal = s.flow_squal;
        t.motor_cmd = self.motor_cmd.map(f64::from);
        let c = self.pid.control;
        t.cmd = [c.thrust, c.roll, c.pitch, c.yaw];
        t.actuator_thrust = self.pid.actuator_thrust;
        t.att_desired_deg = self.pid.attitude_desired_deg;
        t.rate_desired_dps = self.pid.rate_desired_dps;
        t.pos_target = self.pid.position_target;
        t.vel_target = self.pid.velocity_target;
        t.vbat_v = self.vbat_measured_v;
        t.pm_state = self.battery.pm_state();
        t.battery_level_pct = Battery::level_percent(self.vbat_measured_v);
        t.can_fly = self.supervisor.motors_allowed();
        t.is_flying = self.supervisor.is_flying();
        t.is_tumbled = self.supervisor.is_tumbled();
        t.rssi = 35.0;
        t.radio_connected = self
            .last_uplink_ms
            .is_some_and(|t| now.saturating_sub(t) < RADIO_ACTIVITY_MS);
        t.supervisor_info = info;
    }

    /// The true state (for tests and the console's "sim truth" view).
    pub fn truth(&self) -> TruthState {
        let b = &self.physics.body;
        let (roll, pitch, yaw) = b.q.euler_angles();
        TruthState {
            name: self.cfg.name.clone(),
            time_ns: self.now_ns(),
            position_m: [b.p.x, b.p.y, b.p.z],
            velocity_mps: [b.v.x, b.v.y, b.v.z],
            rpy_rad: [roll, pitch, yaw],
            quaternion_xyzw: [b.q.i, b.q.j, b.q.k, b.q.w],
            body_rates_rps: [b.w.x, b.w.y, b.w.z],
            motor_cmd: self.motor_cmd,
            motor_thrust_n: b.motor_n,
            on_ground: b.on_ground,
            supervisor: self.supervisor.state(),
            supervisor_info: self.supervisor_info(),
            estimate_position_m: self.estimator.out.position_m,
            estimate_yaw_rad: self.estimator.out.rpy_rad[2],
            vbat_v: self.battery.voltage_v(),
            battery_percent: self.battery.soc() * 100.0,
            link_up: true,
        }
    }
}
