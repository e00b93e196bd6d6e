//! [`VirtualCrazyflie`]: the sans-IO core of one virtual Crazyflie 2.1 + Flow Deck v2. It owns
//! the physics, sensors, estimator, commander, high-level commander, supervisor, PID
//! cascade, battery and the CRTP services, and runs the firmware's 1 kHz main loop in fixed
//! 1 ms ticks (500 Hz attitude/rate, 100 Hz position/velocity and HL commander, 25 Hz
//! supervisor, log blocks at their periods), with the physics sub-stepped inside each tick.
//! The IMU readings pass the firmware's low-pass filters before anyone sees them (gyro
//! 80 Hz, accelerometer 30 Hz, `sensors_bmi088_bmp3xx.c`), and the order of one tick
//! follows `stabilizer.c` `stabilizerTask`: controller/estimator type switch, estimator,
//! HL commander (only when the supervisor lets the drone fly, `crtpCommanderBlock`),
//! setpoint, supervisor, its setpoint override, controller, motors.
//!
//! Deterministic: the same parameters, seed and sequence of (time, packet) inputs give the
//! same outputs. Time comes in as nanoseconds since boot; inside, ticks count milliseconds.
//! Packet handling lives in [`super::server`].

use std::collections::VecDeque;

use crazyflie_lib::crazyflie_link::Packet;

use super::battery::Battery;
use super::config::PositioningDeck;
use super::estimator::{Estimator, Sensors};
use super::filter::{ACC_LPF_CUTOFF_HZ, GYRO_LPF_CUTOFF_HZ, IMU_SAMPLE_HZ, Lpf2p3};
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
/// `stabilizer.controller` values (`controller.h` `ControllerType`): auto-select, PID, and
/// the first value past the last controller (`ControllerType_COUNT` without out-of-tree).
const CONTROLLER_AUTO: f64 = 0.0;
const CONTROLLER_PID: f64 = 1.0;
const CONTROLLER_COUNT: f64 = 6.0;
const CONTROLLER_NAMES: [&str; 6] = ["None", "PID", "Mellinger", "INDI", "Brescianini", "Lee"];
/// `stabilizer.estimator` values (`estimator.h` `StateEstimatorType`, Kalman enabled, no
/// UKF or out-of-tree): auto-select (= complementary, `DEFAULT_ESTIMATOR`), complementary,
/// Kalman, count.
const ESTIMATOR_KALMAN: f64 = 2.0;
const ESTIMATOR_COUNT: f64 = 3.0;
const ESTIMATOR_NAMES: [&str; 3] = ["None", "Complementary", "Kalman"];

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
    gyro_lpf: Lpf2p3,
    acc_lpf: Lpf2p3,
    /// The controller and estimator in use (`stabilizer.c` `controllerType`/`estimatorType`
    /// as last applied).
    controller_type: f64,
    estimator_type: f64,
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
        // A hidden payload (`faults.mass_scale`) is the body's alone: the firmware's
        // parameters and everything on the host keep the profile's mass.
        let mut body = cfg.vehicle.clone();
        body.mass_kg *= cfg.faults.mass_scale;
        let physics = Physics::new(
            body,
            [
                cfg.start_position_m[0] + cfg.faults.misplaced_m[0],
                cfg.start_position_m[1] + cfg.faults.misplaced_m[1],
            ],
            cfg.start_yaw_rad,
            sim.crash_impact_speed_mps,
        );
        let estimator = Estimator::with_deck(sim.noise.clone(), &physics, cfg.deck);
        let mut battery_cfg = sim.battery.clone();
        if let Some(pct) = cfg.faults.battery_start_percent {
            battery_cfg.start_percent = pct;
        }
        let battery = Battery::new(&battery_cfg, cfg.faults.battery_sag_ohm);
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
            supervisor: Supervisor::new(!cfg.faults.requires_arming),
            pid: PidController::default(),
            vbat_measured_v: battery.voltage_v(),
            battery,
            motor_cmd: [0; 4],
            gyro_lpf: Lpf2p3::new(IMU_SAMPLE_HZ, GYRO_LPF_CUTOFF_HZ),
            acc_lpf: Lpf2p3::new(IMU_SAMPLE_HZ, ACC_LPF_CUTOFF_HZ),
            controller_type: CONTROLLER_PID,
            estimator_type: ESTIMATOR_KALMAN,
            tm: Telemetry::default(),
            downlink: VecDeque::new(),
            echo_queue: VecDeque::new(),
            last_uplink_ms: None,
            dropped_downlink: 0,
            tick_ms: 0,
            cfg,
        };
        // `deck.bc*` are the deck drivers' read-only flags (`deck_core.c`).
        cf.params.set(
            P::DeckFlow2,
            (cf.cfg.deck == PositioningDeck::Flow) as u8 as f64,
        );
        cf.params.set(
            P::DeckLighthouse4,
            (cf.cfg.deck == PositioningDeck::Lighthouse) as u8 as f64,
        );
        for line in [
            "SYS: ----------------------------".to_string(),
            "SYS: Crazyflie 2.1 is up and running!".to_string(),
            format!("SYS: Virtual Crazyflie '{}'", cf.cfg.name),
            format!(
                "SYS: Firmware {} (virtual)",
                super::server::FIRMWARE_VERSION
            ),
            match cf.cfg.deck {
                PositioningDeck::Markers => "DECK_CORE: 0 deck(s) found".to_string(),
                _ => "DECK_CORE: 1 deck(s) found".to_string(),
            },
            match cf.cfg.deck {
                PositioningDeck::Flow => "DECK_CORE: Deck 0 is: bcFlow2".to_string(),
                PositioningDeck::Lighthouse => "DECK_CORE: Deck 0 is: bcLighthouse4".to_string(),
                PositioningDeck::Markers => "DECK_CORE: no positioning deck".to_string(),
            },
            "ESTKALMAN: Kalman estimator ready".to_string(),
            if cf.cfg.faults.requires_arming {
                "SUP: Pre-flight checks passed: arming required".to_string()
            } else {
                "SUP: Ready to fly (auto-armed)".to_string()
            },
        ] {
            cf.console(&line);
        }
        cf.refresh_telemetry();
        cf
    }

    /// The device type the platform port reports: a drone that needs arming is a
    /// Crazyflie 2.1 Brushless.
    pub(super) fn device_type(&self) -> &'static str {
        if self.cfg.faults.requires_arming {
            super::server::DEVICE_TYPE_BRUSHLESS
        } else {
            super::server::DEVICE_TYPE
        }
    }

    /// Knock the drone down (a collision, or a test's hand): it lies on its back on the
    /// floor below where it is; the supervisor then sees it tumbled (crashed if flying).
    pub fn knock_over(&mut self) {
        self.physics.knock_over();
    }

    /// Pick the drone up and set it upright on the floor below where it is.
    pub fn set_upright(&mut self) {
        self.physics.set_upright();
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
        // The echo of a `cfswarm sim` route marker is never dropped (`is_route_marker`).
        let marker = port == 15 && channel == 0 && data.starts_with(super::ROUTE_MARKER_TAG);
        if self.downlink.len() >= DOWNLINK_QUEUE && !marker {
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

    /// `updateStateEstimatorAndControllerTypes` (`stabilizer.c`): a written
    /// `stabilizer.controller`/`estimator` takes effect at the next tick. The firmware
    /// ignores values past its last type (the parameter falls back to the one in use) and
    /// maps auto-select to its default. The virtual drone flies only the PID controller
    /// and the (emulated) Kalman estimator: any other choice is refused the same way, with
    /// a console line saying so, so that a script reading the parameter back sees what
    /// actually flies.
    fn apply_controller_and_estimator_types(&mut self) {
        let wanted = self.params.f(P::StabController);
        if wanted != self.controller_type {
            if (0.0..CONTROLLER_COUNT).contains(&wanted) {
                let selected = if wanted == CONTROLLER_AUTO {
                    CONTROLLER_PID
                } else {
                    wanted
                };
                let name = CONTROLLER_NAMES[selected as usize];
                let line = if selected == CONTROLLER_PID {
                    format!("CONTROLLER: Using {name} ({selected}) controller")
                } else {
                    format!(
                        "CONTROLLER: {name} ({selected}) not available in the virtual Crazyflie, keeping PID (1)"
                    )
                };
                self.console(&line);
            }
            self.params.set(P::StabController, self.controller_type);
        }
        let wanted = self.params.f(P::StabEstimator);
        if wanted != self.estimator_type {
            if (0.0..ESTIMATOR_COUNT).contains(&wanted) && wanted != ESTIMATOR_KALMAN {
                // Auto-select gives the complementary filter (`DEFAULT_ESTIMATOR`).
                let selected = wanted.max(1.0);
                let name = ESTIMATOR_NAMES[selected as usize];
                self.console(&format!(
                    "ESTIMATOR: {name} ({selected}) not available in the virtual Crazyflie, keeping Kalman (2)"
                ));
            }
            self.params.set(P::StabEstimator, self.estimator_type);
        }
    }

    /// One 1 ms firmware tick at time `tick_ms`.
    fn tick(&mut self) {
        let k = self.tick_ms;
        let mut sensors = self
            .estimator
            .sense(k, &self.physics, &mut self.rng, &self.sensors);
        sensors.gyro_dps = self.gyro_lpf.apply(sensors.gyro_dps);
        sensors.acc_g = self.acc_lpf.apply(sensors.acc_g);
        self.sensors = sensors;
        self.apply_controller_and_estimator_types();
        let seen = self.lighthouse_in_view();
        let (lh_pos_std, lh_yaw_std) = (
            self.cfg.sim.lighthouse.position_std_m,
            self.cfg.sim.lighthouse.yaw_std_rad,
        );
        self.estimator.set_lighthouse(seen, lh_pos_std, lh_yaw_std);
        if self.params.f(P::KReset) != 0.0 {
            let initial = [P::KInitX, P::KInitY, P::KInitZ, P::KInitYaw].map(|p| self.params.f(p));
            self.estimator.reset(k, &self.physics, initial);
            self.params.set(P::KReset, 0.0);
        }
        self.estimator.update(k, 1e-3, &self.physics);
        let st = self.control_state();
        // `crtpCommanderBlock(!canFly)`: a grounded-for-good drone stops its plan.
        let can_fly = self.supervisor.can_fly();
        if !can_fly && self.planner.is_active() {
            self.planner.stop();
        }
        if can_fly && k.is_multiple_of(10) {
            let e = self.estimator.out;
            let sp =
                self.planner
                    .setpoint(self.now_s(), e.position_m, e.velocity_mps, e.rpy_rad[2]);
            self.commander.submit(sp, PRIORITY_HIGH_LEVEL, k);
        }
        if k.is_multiple_of(40) {
            self.supervise(k);
        }
        let mut sp: Setpoint = *self.commander.active();
        if !can_fly {
            sp = Setpoint::default();
        }
        if self.supervisor.levelling_out() {
            sp = level_out(&sp);
        }
        if !self.supervisor.can_fly() {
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
        // Fault `log_stop_at_s`: the log task stops (k counts milliseconds since boot).
        let logging = self
            .cfg
            .faults
            .log_stop_at_s
            .is_none_or(|t| (k as f64) * 1e-3 < t);
        if logging {
            self.log.tick(k, &self.tm, &mut out);
        }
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
            acc_g: self.sensors.acc_g,
        };
        let p = SupervisorParams {
            tumble_check: self.params.f(P::SupTumbleCheck) != 0.0,
            landed_timeout_ms: self.params.f(P::SupLandedTimeout) as u64,
            preflight_timeout_ms: self.params.f(P::SupPreflightTimeout) as u64,
            param_stop: self.params.f(P::StabStop) != 0.0,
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
            S::ExceptFreeFall => "SUP: free falling!",
            S::WarningLevelOut => "SUP: Setpoint timeout, levelling out",
            S::Flying => "SUP: Flying",
            S::Landed => "SUP: Landed",
            S::ReadyToFly => "SUP: Ready to fly",
            S::Arming => "SUP: Arming",
            S::Reset => "SUP: Reset",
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
        let lh = self.lighthouse_logs();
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
        t.lighthouse = lh;
    }

    /// Whether a Lighthouse drone sees its base stations now (fault `lighthouse_lost_at_s`).
    fn lighthouse_in_view(&self) -> bool {
        self.cfg.deck == PositioningDeck::Lighthouse
            && self
                .cfg
                .faults
                .lighthouse_lost_at_s
                .is_none_or(|t| (self.tick_ms as f64) * 1e-3 < t)
    }

    /// The Lighthouse log bitfields (`lighthouse_core.c`, `lighthouse_position_est.c`): every
    /// configured base station has geometry and calibration (stored on the drone); while in
    /// view all are received and active, and the status is 2 ("data to the estimator");
    /// out of view nothing is received (status 0). A drone without the deck logs zeros.
    fn lighthouse_logs(&self) -> super::logvars::LighthouseLogs {
        if self.cfg.deck != PositioningDeck::Lighthouse {
            return Default::default();
        }
        let n = self.cfg.sim.lighthouse.base_stations.clamp(1, 16) as u32;
        let all = ((1u32 << n) - 1) as u16;
        let seen = self.lighthouse_in_view();
        super::logvars::LighthouseLogs {
            status: if seen { 2 } else { 0 },
            received: if seen { all } else { 0 },
            active: if seen { all } else { 0 },
            geometry_valid: all,
            calibration_valid: all,
        }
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

#[cfg(test)]
mod tests {
    use std::f64::consts::{FRAC_PI_2, PI};

    use super::super::pvalue::PType;
    use super::*;

    const MS: u64 = 1_000_000;

    /// A generic hover setpoint (type 5): body vx, vy, yaw rate, height.
    fn hover(z: f32) -> Packet {
        let mut d = vec![5u8];
        for v in [0.0f32, 0.0, 0.0, z] {
            d.extend_from_slice(&v.to_le_bytes());
        }
        Packet::new(7, 0, d)
    }

    fn param_write(p: P, bytes: &[u8]) -> Packet {
        let mut d = p.id().to_le_bytes().to_vec();
        d.extend_from_slice(bytes);
        Packet::new(2, 2, d)
    }

    fn console_text(cf: &mut VirtualCrazyflie) -> String {
        let mut text = String::new();
        while let Some(p) = cf.pop_downlink() {
            if p.get_port() == 0 {
                text.push_str(&String::from_utf8_lossy(p.get_data()));
            }
        }
        text
    }

    /// Place the estimator at the true start pose, as the console does before take-off.
    fn set_origin(cf: &mut VirtualCrazyflie, yaw_rad: f64) {
        cf.params.set(P::KInitYaw, yaw_rad);
        cf.params.set(P::KReset, 1.0);
    }

    #[test]
    fn facing_minus_x_hovers_without_yaw_spikes_or_saturation() {
        // A drone facing −x has its yaw estimate crossing ±180° all the time. The yaw D term
        // must see the wrapped step (`pid.c`), not 360° in 2 ms (≈ 63 000 °/s × kd).
        // `start_yaw_rad = 3.14` as a profile may write it, exactly ±π, and π/2.
        for start_yaw in [PI - 1.6e-3, PI, -PI, FRAC_PI_2] {
            let cfg = VirtualParams::new("yaw", [0.0; 3], start_yaw);
            let mut cf = VirtualCrazyflie::new(cfg);
            set_origin(&mut cf, start_yaw);
            let (mut max_rate_dps, mut max_motor, mut max_yaw_err, mut max_z_err) =
                (0.0f64, 0u16, 0.0f64, 0.0f64);
            let mut crossings = 0;
            let mut last_sign = 0.0;
            for i in 0..600u64 {
                let t = i * 10 * MS;
                let z = (0.25 * i as f64 / 100.0).min(0.5) as f32;
                cf.handle_uplink(t, &hover(z));
                let yaw_est = cf.estimator.out.rpy_rad[2];
                if last_sign != 0.0 && yaw_est.signum() != last_sign && yaw_est.abs() > 3.0 {
                    crossings += 1;
                }
                last_sign = yaw_est.signum();
                if i >= 100 {
                    let truth = cf.truth();
                    max_rate_dps = max_rate_dps.max(cf.pid.rate_desired_dps[2].abs());
                    max_motor = max_motor.max(*truth.motor_cmd.iter().max().unwrap_or(&0));
                    let yaw_err = (truth.rpy_rad[2] - start_yaw + PI).rem_euclid(2.0 * PI) - PI;
                    max_yaw_err = max_yaw_err.max(yaw_err.abs());
                }
                if i >= 400 {
                    max_z_err = max_z_err.max((cf.truth().position_m[2] - 0.5).abs());
                }
            }
            println!(
                "yaw {start_yaw:.4}: {crossings} ±180° crossings, max yaw rate setpoint \
                 {max_rate_dps:.1} °/s, max motor {max_motor}, max yaw error {max_yaw_err:.4} rad"
            );
            if start_yaw.abs() == PI {
                assert!(crossings > 0, "the test must cross ±180°");
            }
            assert!(max_rate_dps < 50.0, "yaw rate setpoint {max_rate_dps} °/s");
            assert!(max_motor < 60_000, "motors saturate: {max_motor}");
            assert!(max_yaw_err < 0.05, "heading lost: {max_yaw_err}");
            assert!(max_z_err < 0.05, "height lost: {max_z_err}");
            assert_eq!(cf.supervisor.state(), SupervisorState::Flying);
        }
    }

    #[test]
    fn random_parameter_writes_never_panic() {
        // Random values (NaN, ±∞, negative, huge, random bits) into random parameters while
        // the cascade flies: every limit is applied like the firmware's `constrain`.
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let specials = [
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            -1e30,
            1e30,
            -1.0,
            0.0,
            -0.0,
            f32::MIN_POSITIVE,
        ];
        let mut writes = 0;
        for round in 0..8u64 {
            let mut cf = VirtualCrazyflie::new(VirtualParams::new("fuzz", [0.0; 3], 0.0));
            for i in 0..2500u64 {
                let t = (i * 2 + 1) * MS;
                if i % 5 == 0 {
                    cf.handle_uplink(t, &hover(0.5));
                    continue;
                }
                let id = (next() % P::ALL.len() as u64) as usize;
                let p = P::ALL[id];
                if p == P::StabStop {
                    continue; // would lock the drone and end the round's flying
                }
                let ty = p.ptype();
                let bytes = if ty == PType::F32 && next() % 2 == 0 {
                    specials[(next() % specials.len() as u64) as usize]
                        .to_le_bytes()
                        .to_vec()
                } else {
                    next().to_le_bytes()[..ty.size()].to_vec()
                };
                cf.handle_uplink(t, &param_write(p, &bytes));
                writes += 1;
                while cf.pop_downlink().is_some() {}
            }
            let truth = cf.truth();
            assert!(
                truth.position_m.iter().all(|v| v.is_finite()),
                "round {round}: {truth:?}"
            );
            // Still answering: a platform version request gets its reply.
            cf.handle_uplink(5100 * MS, &Packet::new(13, 1, vec![0]));
            assert!(
                std::iter::from_fn(|| cf.pop_downlink()).any(|p| p.get_port() == 13),
                "no answer after round {round}"
            );
        }
        assert!(writes > 15_000);
    }

    #[test]
    fn controller_and_estimator_choices_are_applied_or_refused_like_the_firmware() {
        let mut cf = VirtualCrazyflie::new(VirtualParams::new("ctl", [0.0; 3], 0.0));
        console_text(&mut cf);
        let cases = [
            (
                P::StabController,
                2u8,
                1.0,
                Some("Mellinger (2) not available"),
            ),
            (P::StabController, 5, 1.0, Some("Lee (5) not available")),
            (P::StabController, 0, 1.0, Some("Using PID (1) controller")),
            (P::StabController, 1, 1.0, None),
            // Past the last controller: ignored silently, the parameter falls back.
            (P::StabController, 9, 1.0, None),
            (
                P::StabEstimator,
                1,
                2.0,
                Some("Complementary (1) not available"),
            ),
            (
                P::StabEstimator,
                0,
                2.0,
                Some("Complementary (1) not available"),
            ),
            (P::StabEstimator, 2, 2.0, None),
            (P::StabEstimator, 3, 2.0, None),
        ];
        let mut t = 10 * MS;
        for (p, value, read_back, message) in cases {
            cf.handle_uplink(t, &param_write(p, &[value]));
            assert_eq!(cf.params.f(p), value as f64, "stored until the next tick");
            t += 5 * MS;
            cf.advance_to(t);
            assert_eq!(cf.params.f(p), read_back, "{p:?} = {value}");
            let text = console_text(&mut cf);
            match message {
                Some(m) => assert!(text.contains(m), "{p:?} = {value}: {text:?}"),
                None => assert!(!text.contains("CONTROLLER") && !text.contains("ESTIMATOR")),
            }
        }
        // And it still flies its PID cascade.
        for i in 0..300u64 {
            cf.handle_uplink(t + i * 10 * MS, &hover(0.4));
        }
        assert!(cf.truth().position_m[2] > 0.3);
    }

    #[test]
    fn a_stop_setpoint_then_silence_locks_instead_of_landing() {
        let mut cf = VirtualCrazyflie::new(VirtualParams::new("trap", [0.0; 3], 0.0));
        set_origin(&mut cf, 0.0);
        let mut t = 0;
        for i in 0..300u64 {
            t = i * 10 * MS;
            cf.handle_uplink(t, &hover(0.3));
        }
        assert_eq!(cf.supervisor.state(), SupervisorState::Flying);
        // `setpoint_stop()` without `notify_setpoint_stop()`, then nothing.
        cf.handle_uplink(t, &Packet::new(7, 0, vec![0]));
        let stop_ms = t / MS;
        let mut seen = vec![];
        for ms in 1..3000 {
            cf.advance_to(t + ms * MS);
            let s = cf.supervisor.state();
            if seen.last() != Some(&s) {
                seen.push(s);
            }
        }
        assert_eq!(
            seen,
            [
                SupervisorState::Flying,
                SupervisorState::WarningLevelOut,
                SupervisorState::ExceptFreeFall,
                SupervisorState::Locked
            ],
            "never Landed"
        );
        assert!(cf.commander.age_ms(cf.tick_ms) > 2000);
        assert!(cf.tick_ms - stop_ms > 2000);
        // Locked: the HL commander refuses with EBUSY, motors stay off.
        while cf.pop_downlink().is_some() {}
        // COMMAND_TAKEOFF_2: group, height, yaw, use current yaw, duration.
        let mut takeoff = vec![7u8, 0];
        takeoff.extend_from_slice(&0.5f32.to_le_bytes());
        takeoff.extend_from_slice(&0.0f32.to_le_bytes());
        takeoff.push(1);
        takeoff.extend_from_slice(&1.0f32.to_le_bytes());
        cf.handle_uplink(t + 3100 * MS, &Packet::new(8, 0, takeoff));
        let reply = std::iter::from_fn(|| cf.pop_downlink()).find(|p| p.get_port() == 8);
        assert_eq!(reply.map(|p| p.get_data()[3]), Some(16), "EBUSY");
        cf.advance_to(t + 4000 * MS);
        assert_eq!(cf.truth().motor_cmd, [0; 4]);
    }
}
