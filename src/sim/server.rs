//! The CRTP services of the virtual firmware: what each decoded uplink packet does and what
//! is answered, byte for byte as the protocol reference describes (platform version 12 and
//! version strings, link echo/source, log, param, memory with the trajectory memory,
//! commanders, high-level commander with uploaded trajectories, localization, supervisor
//! queries and commands). Packets the firmware
//! would ignore are ignored; nothing here can panic on input.

use crazyflie_lib::crazyflie_link::Packet;

use super::codec::{self, HlCommand, Uplink};
use super::firmware::VirtualCrazyflie;
use super::memory;
use super::params::P;
use super::planner::HlParams;
use super::setpoint::{PRIORITY_CRTP, StabModes, Submitted, from_generic};
use super::trajectory::StartRequest;

/// Platform protocol version served (`CRTP_PROTOCOL_VERSION`).
pub const PROTOCOL_VERSION: u8 = 12;
/// Firmware version string (platform version channel, command 1).
pub const FIRMWARE_VERSION: &str = "2026.08";
/// Device type string (platform version channel, command 2).
pub const DEVICE_TYPE: &str = "Crazyflie 2.1";
/// The device type of a virtual drone that needs arming (`faults.requires_arming`).
pub const DEVICE_TYPE_BRUSHLESS: &str = "Crazyflie 2.1 Brushless";
const SOURCE_BANNER: &[u8] = b"Bitcraze Crazyflie";
/// Payload prefix of the echo packets `cfswarm sim` uses as reply-route markers.
pub const ROUTE_MARKER_TAG: &[u8; 8] = b"cfswarm\x01";

/// Whether `pk` is a route marker of `cfswarm sim` (or its echo): link echo (port 15,
/// channel 0) starting with [`ROUTE_MARKER_TAG`]. Markers are the server's bookkeeping, not
/// datagrams: the simulated link never loses them and queues never drop them, so the route
/// switches exactly where the marker sits among the replies (`link::server`).
pub fn is_route_marker(pk: &Packet) -> bool {
    pk.get_port() == 15 && pk.get_channel() == 0 && pk.get_data().starts_with(ROUTE_MARKER_TAG)
}

impl VirtualCrazyflie {
    pub(super) fn dispatch(&mut self, packet: &Packet) {
        match codec::decode(packet) {
            Uplink::Echo(data) => {
                let delay_ms = self.params.f(P::CrtpEchoDelay) as u64;
                // A route marker of `cfswarm sim` (link::server) must come back in order
                // with the replies around it, so `crtpsrv.echoDelay` does not apply to it.
                if delay_ms == 0 || data.starts_with(ROUTE_MARKER_TAG) {
                    self.send(15, 0, data);
                } else {
                    let due = self.tick_ms + delay_ms;
                    self.echo_queue.push_back((due, Packet::new(15, 0, data)));
                }
            }
            Uplink::Source => {
                let mut banner = SOURCE_BANNER.to_vec();
                banner.resize(codec::MAX_PAYLOAD, 0);
                self.send(15, 1, banner);
            }
            Uplink::PlatformVersion(cmd) => {
                let reply = match cmd {
                    0 => {
                        let mut v = vec![0];
                        v.extend_from_slice(&(PROTOCOL_VERSION as i32).to_le_bytes());
                        v
                    }
                    1 => [&[1u8][..], FIRMWARE_VERSION.as_bytes()].concat(),
                    2 => [&[2u8][..], self.device_type().as_bytes()].concat(),
                    _ => return,
                };
                self.send(13, 1, reply);
            }
            Uplink::PlatformCommand(data) => self.platform_command(&data),
            Uplink::Log { channel, data } => {
                let mut out = Vec::new();
                self.log
                    .handle(channel, &data, self.tick_ms, &self.tm, &mut out);
                for (ch, d) in out {
                    self.send(5, ch, d);
                }
            }
            Uplink::Param { channel, data } => {
                let mut out = Vec::new();
                let changed = self.params.handle(channel, &data, &mut out);
                for (ch, d) in out {
                    self.send(2, ch, d);
                }
                if let Some(p) = changed {
                    self.on_param_written(p);
                }
            }
            Uplink::Memory { channel, data } => {
                let mut out = Vec::new();
                memory::handle(channel, &data, &mut self.trajectories, &mut out);
                for (ch, d) in out {
                    self.send(4, ch, d);
                }
            }
            Uplink::Rpyt(v) => {
                if self.supervisor.motors_allowed() {
                    let modes = StabModes {
                        roll_rate: self.params.f(P::FmStabRoll) == 0.0,
                        pitch_rate: self.params.f(P::FmStabPitch) == 0.0,
                        yaw_rate: self.params.f(P::FmStabYaw) == 0.0,
                    };
                    let sp = self.commander.decode_rpyt(&v, modes);
                    self.submit_crtp(sp);
                }
            }
            Uplink::Generic(g) => {
                if self.supervisor.motors_allowed() {
                    self.submit_crtp(from_generic(&g));
                }
            }
            Uplink::NotifySetpointStop { .. } => {
                let e = self.estimator.out;
                self.planner
                    .tell_state(e.position_m, e.velocity_mps, e.rpy_rad[2]);
                self.commander.relax_priority();
            }
            Uplink::HighLevel { command, raw } => self.high_level(&command, &raw),
            Uplink::ExternalPosition(p) => {
                let std = self.params.f(P::LocExtPosStdDev);
                self.estimator.external_position(p.map(f64::from), std);
                self.tm.ext_pose[..3].copy_from_slice(&p.map(f64::from));
            }
            // `crtp_localization_service.c` EXT_POSE → `estimatorEnqueuePose`: position with
            // `locSrv.extPosStdDev`, attitude with `locSrv.extQuatStdDev`.
            Uplink::ExternalPose { position, quat } => {
                let std = self.params.f(P::LocExtPosStdDev);
                self.estimator
                    .external_position(position.map(f64::from), std);
                let [x, y, z, w] = quat.map(f64::from);
                let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    w, x, y, z,
                ));
                if q.coords.iter().all(|c| c.is_finite()) {
                    let yaw = q.euler_angles().2;
                    let std_q = self.params.f(P::LocExtQuatStdDev);
                    self.estimator.external_yaw(yaw, std_q);
                }
                self.tm.ext_pose[..3].copy_from_slice(&position.map(f64::from));
                self.tm.ext_pose[3..].copy_from_slice(&[x, y, z, w]);
            }
            Uplink::SupervisorInfo(cmd) => {
                let bits = self.supervisor_info();
                let reply = if cmd == 0x0C {
                    let b = bits.to_le_bytes();
                    vec![0x8C, b[0], b[1]]
                } else {
                    vec![0x80 | cmd, ((bits >> (cmd - 1)) & 1) as u8]
                };
                self.send(9, 0, reply);
            }
            Uplink::Arm(arm) => {
                let (ok, armed) = self.supervisor.arm_request(arm);
                self.send(9, 1, vec![0x81, ok as u8, armed as u8]);
            }
            Uplink::CrashRecovery => {
                let (ok, not_crashed) = self.supervisor.recover_request();
                self.send(9, 1, vec![0x82, ok as u8, not_crashed as u8]);
            }
            Uplink::EmergencyStop => self.emergency_stop(),
            Uplink::EmergencyStopWatchdog => self.supervisor.watchdog_ping(self.tick_ms),
            Uplink::Ignored(_) => {}
        }
    }

    fn submit_crtp(&mut self, sp: super::setpoint::Setpoint) {
        if let Submitted::Accepted {
            preempts_high_level: true,
        } = self.commander.submit(sp, PRIORITY_CRTP, self.tick_ms)
        {
            self.planner.stop();
        }
    }

    /// `crtp_supervisor.c`: the request is remembered and acted on at the next 25 Hz
    /// supervisor step (free fall, then locked).
    fn emergency_stop(&mut self) {
        self.supervisor.emergency_stop();
    }

    fn platform_command(&mut self, data: &[u8]) {
        match data {
            // Deprecated arm / crash recovery on the platform port: [cmd, success, state].
            [1, arm, ..] => {
                let (ok, armed) = self.supervisor.arm_request(*arm != 0);
                self.send(13, 0, vec![1, ok as u8, armed as u8]);
            }
            [2, ..] => {
                let (ok, not_crashed) = self.supervisor.recover_request();
                self.send(13, 0, vec![2, ok as u8, not_crashed as u8]);
            }
            // Continuous wave and LED notification: accepted, nothing to show.
            _ => {}
        }
    }

    fn high_level(&mut self, command: &HlCommand, raw: &[u8]) {
        let ret = match *command {
            HlCommand::SetGroupMask(mask) => {
                self.params.set(P::HlGroupMask, mask as f64);
                let update = self.params.value_update(P::HlGroupMask);
                self.send(2, 3, update);
                0
            }
            HlCommand::DefineTrajectory {
                id,
                location,
                kind,
                offset,
                n_pieces,
            } => self
                .trajectories
                .define(id, location, kind, offset, n_pieces),
            HlCommand::StartTrajectory {
                group,
                relative_position,
                relative_yaw,
                reversed,
                id,
                timescale,
            } => {
                let mask = self.params.f(P::HlGroupMask) as u8;
                if group != 0 && group & mask == 0 {
                    0
                } else {
                    let req = StartRequest {
                        id,
                        timescale: timescale as f64,
                        reversed,
                        relative_position,
                        relative_yaw,
                    };
                    // Placed from where the planner is (the current plan, or the estimate
                    // while idle), as plan_start_trajectory uses the planner's state.
                    let (pos, yaw) = self.planner.planned_pose();
                    match self.trajectories.start(&req, self.now_s(), pos, yaw) {
                        Ok(Some(run)) => {
                            self.planner.start_trajectory(run);
                            0
                        }
                        Ok(None) => 0,
                        Err(code) => code,
                    }
                }
            }
            _ => {
                let params = HlParams {
                    vtoff_mps: self.params.f(P::HlVtoff),
                    vland_mps: self.params.f(P::HlVland),
                    group_mask: self.params.f(P::HlGroupMask) as u8,
                    blocked: !self.supervisor.can_fly(),
                };
                let now_s = self.now_s();
                self.planner.handle(command, now_s, params)
            }
        };
        // The firmware answers every HL packet with [cmd, data[1], data[2], ret].
        let b = |i: usize| raw.get(i).copied().unwrap_or(0);
        self.send(8, 0, vec![b(0), b(1), b(2), ret]);
    }

    fn on_param_written(&mut self, p: P) {
        // `stabilizer.stop` is read by the supervisor at every step (`paramEmergencyStop`).
        match p {
            P::SupInfoDump if self.params.f(P::SupInfoDump) != 0.0 => {
                let line = format!(
                    "SUP: state {:?}, info 0x{:04x}",
                    self.supervisor.state(),
                    self.supervisor_info()
                );
                self.console(&line);
            }
            _ => {}
        }
    }
}
