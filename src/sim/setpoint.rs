//! The firmware's setpoint (`setpoint_t`) and the commander that arbitrates between its
//! sources: the legacy RPYT decoder with its thrust lock, the generic-setpoint decoders,
//! the high-level commander, and the priorities and setpoint age the supervisor's watchdog
//! reads.
//!
//! Units are the firmware's own, because the PID cascade consumes them unchanged: position
//! m, velocity m/s, attitude deg (pitch in the legacy sign: positive = nose up), rates deg/s,
//! thrust in 16-bit units. Time: ms since boot.

use super::codec::{Generic, Rpyt, decompress_quaternion};

/// Per-axis stabilisation mode (`stab_mode_t`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Mode {
    #[default]
    Disable,
    Abs,
    Velocity,
}

/// Modes of every axis.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Modes {
    pub x: Mode,
    pub y: Mode,
    pub z: Mode,
    pub roll: Mode,
    pub pitch: Mode,
    pub yaw: Mode,
    pub quat: Mode,
}

/// A setpoint. `Setpoint::default()` is the firmware's null setpoint (motors off).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Setpoint {
    pub mode: Modes,
    pub position_m: [f64; 3],
    pub velocity_mps: [f64; 3],
    pub acceleration_mps2: [f64; 3],
    /// x/y velocity is in the body-yaw frame (hover setpoints).
    pub velocity_body: bool,
    /// Roll, pitch (legacy sign), yaw, deg.
    pub attitude_deg: [f64; 3],
    /// Roll, pitch (legacy sign), yaw rates, deg/s.
    pub attitude_rate_dps: [f64; 3],
    /// Attitude quaternion (x, y, z, w) when `mode.quat` is `Abs`.
    pub quat: [f64; 4],
    /// Collective thrust when `mode.z` is `Disable`, 16-bit units.
    pub thrust: f64,
}

/// `flightmode.stabMode*`: 0 = rate, 1 = angle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StabModes {
    pub roll_rate: bool,
    pub pitch_rate: bool,
    pub yaw_rate: bool,
}

/// Commander priorities (`COMMANDER_PRIORITY_*`).
pub const PRIORITY_DISABLE: u8 = 0;
pub const PRIORITY_HIGH_LEVEL: u8 = 1;
pub const PRIORITY_CRTP: u8 = 2;

const RPYT_MIN_THRUST: u16 = 1000;
const RPYT_MAX_THRUST: u16 = 60000;

/// The commander: the active setpoint, its priority and age, and the RPYT thrust lock.
#[derive(Clone, Debug)]
pub struct Commander {
    active: Setpoint,
    priority: u8,
    timestamp_ms: u64,
    thrust_locked: bool,
}

impl Default for Commander {
    fn default() -> Self {
        Self {
            active: Setpoint::default(),
            priority: PRIORITY_DISABLE,
            timestamp_ms: 0,
            thrust_locked: true,
        }
    }
}

/// What the commander did with a submitted setpoint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Submitted {
    /// Accepted; `preempts_high_level` when its priority is above the HL commander's.
    Accepted { preempts_high_level: bool },
    /// A source with a higher priority is active.
    Rejected,
}

impl Commander {
    /// Submit `sp` at `priority` (`commanderSetSetpoint`).
    pub fn submit(&mut self, sp: Setpoint, priority: u8, now_ms: u64) -> Submitted {
        if priority < self.priority {
            return Submitted::Rejected;
        }
        self.active = sp;
        self.priority = priority;
        self.timestamp_ms = now_ms;
        Submitted::Accepted {
            preempts_high_level: priority > PRIORITY_HIGH_LEVEL,
        }
    }

    /// `commanderRelaxPriority`: let the lowest source (the HL commander) take over.
    pub fn relax_priority(&mut self) {
        self.priority = PRIORITY_HIGH_LEVEL;
    }

    pub fn active(&self) -> &Setpoint {
        &self.active
    }

    /// Age of the active setpoint, ms (the supervisor's watchdog input).
    pub fn age_ms(&self, now_ms: u64) -> u64 {
        now_ms.saturating_sub(self.timestamp_ms)
    }

    /// Decode a legacy RPYT packet the way `crtp_commander_rpyt.c` does: thrust lock until a
    /// zero-thrust packet (re-armed whenever no source is active), thrust < 1000 → 0, capped
    /// at 60000; roll/pitch as angles or as rates straight to the rate loop; yaw rate with
    /// the legacy inversion.
    pub fn decode_rpyt(&mut self, v: &Rpyt, modes: StabModes) -> Setpoint {
        if self.priority == PRIORITY_DISABLE {
            self.thrust_locked = true;
        }
        if v.thrust == 0 {
            self.thrust_locked = false;
        }
        let mut sp = Setpoint {
            thrust: if self.thrust_locked || v.thrust < RPYT_MIN_THRUST {
                0.0
            } else {
                v.thrust.min(RPYT_MAX_THRUST) as f64
            },
            ..Setpoint::default()
        };
        let (roll, pitch, yaw) = (v.roll as f64, v.pitch as f64, v.yaw as f64);
        if modes.roll_rate {
            sp.mode.roll = Mode::Velocity;
            sp.attitude_rate_dps[0] = roll;
        } else {
            sp.mode.roll = Mode::Abs;
            sp.attitude_deg[0] = roll;
        }
        if modes.pitch_rate {
            sp.mode.pitch = Mode::Velocity;
            sp.attitude_rate_dps[1] = pitch;
        } else {
            sp.mode.pitch = Mode::Abs;
            sp.attitude_deg[1] = pitch;
        }
        if modes.yaw_rate {
            sp.mode.yaw = Mode::Velocity;
            sp.attitude_rate_dps[2] = -yaw;
        } else {
            sp.mode.yaw = Mode::Abs;
            sp.attitude_deg[2] = yaw;
        }
        sp
    }
}

/// Decode a generic setpoint (`crtp_commander_generic.c`: the setpoint is zeroed first, so
/// every axis a type does not name is disabled).
pub fn from_generic(g: &Generic) -> Setpoint {
    let mut sp = Setpoint::default();
    let f = |v: f32| v as f64;
    let legacy_sign = |legacy: bool| if legacy { -1.0 } else { 1.0 };
    match *g {
        Generic::Stop => {}
        Generic::VelocityWorld {
            v,
            yaw_rate,
            legacy,
        } => {
            sp.mode.x = Mode::Velocity;
            sp.mode.y = Mode::Velocity;
            sp.mode.z = Mode::Velocity;
            sp.velocity_mps = v.map(f);
            sp.mode.yaw = Mode::Velocity;
            sp.attitude_rate_dps[2] = legacy_sign(legacy) * f(yaw_rate);
        }
        Generic::ZDistance {
            roll,
            pitch,
            yaw_rate,
            z,
            legacy,
        } => {
            sp.mode.z = Mode::Abs;
            sp.position_m[2] = f(z);
            sp.mode.yaw = Mode::Velocity;
            sp.attitude_rate_dps[2] = legacy_sign(legacy) * f(yaw_rate);
            sp.mode.roll = Mode::Abs;
            sp.mode.pitch = Mode::Abs;
            sp.attitude_deg[0] = f(roll);
            sp.attitude_deg[1] = f(pitch);
        }
        Generic::AltHold {
            roll,
            pitch,
            yaw_rate,
            vz,
        } => {
            sp.mode.z = Mode::Velocity;
            sp.velocity_mps[2] = f(vz);
            sp.mode.yaw = Mode::Velocity;
            sp.attitude_rate_dps[2] = f(yaw_rate);
            sp.mode.roll = Mode::Abs;
            sp.mode.pitch = Mode::Abs;
            sp.attitude_deg[0] = f(roll);
            sp.attitude_deg[1] = f(pitch);
        }
        Generic::Hover {
            vx,
            vy,
            yaw_rate,
            z,
            legacy,
        } => {
            sp.mode.z = Mode::Abs;
            sp.position_m[2] = f(z);
            sp.mode.yaw = Mode::Velocity;
            sp.attitude_rate_dps[2] = legacy_sign(legacy) * f(yaw_rate);
            sp.mode.x = Mode::Velocity;
            sp.mode.y = Mode::Velocity;
            sp.velocity_mps[0] = f(vx);
            sp.velocity_mps[1] = f(vy);
            sp.velocity_body = true;
        }
        Generic::FullState {
            pos_mm,
            vel_mm,
            acc_mm,
            quat,
            rates_mrad,
        } => {
            sp.mode.x = Mode::Abs;
            sp.mode.y = Mode::Abs;
            sp.mode.z = Mode::Abs;
            sp.position_m = pos_mm.map(|v| v as f64 / 1000.0);
            sp.velocity_mps = vel_mm.map(|v| v as f64 / 1000.0);
            sp.acceleration_mps2 = acc_mm.map(|v| v as f64 / 1000.0);
            sp.attitude_rate_dps = rates_mrad.map(|v| (v as f64 / 1000.0).to_degrees());
            sp.quat = decompress_quaternion(quat);
            sp.mode.quat = Mode::Abs;
        }
        Generic::Position { p, yaw_deg } => {
            sp.mode.x = Mode::Abs;
            sp.mode.y = Mode::Abs;
            sp.mode.z = Mode::Abs;
            sp.position_m = p.map(f);
            sp.mode.yaw = Mode::Abs;
            sp.attitude_deg[2] = f(yaw_deg);
        }
        Generic::Manual {
            roll,
            pitch,
            yaw_rate,
            thrust,
            rate,
        } => {
            let (m, target) = if rate {
                (Mode::Velocity, &mut sp.attitude_rate_dps)
            } else {
                (Mode::Abs, &mut sp.attitude_deg)
            };
            target[0] = f(roll);
            target[1] = f(pitch);
            sp.mode.roll = m;
            sp.mode.pitch = m;
            sp.mode.yaw = Mode::Velocity;
            sp.attitude_rate_dps[2] = f(yaw_rate);
            sp.thrust = thrust as f64;
        }
    }
    sp
}

/// The supervisor's "level out" override (setpoint older than 500 ms while flying): x/y off,
/// roll = pitch = 0, no yaw rate; the z mode (and thrust) is kept.
pub fn level_out(sp: &Setpoint) -> Setpoint {
    let mut out = *sp;
    out.mode.x = Mode::Disable;
    out.mode.y = Mode::Disable;
    out.mode.roll = Mode::Abs;
    out.mode.pitch = Mode::Abs;
    out.mode.yaw = Mode::Velocity;
    out.mode.quat = Mode::Disable;
    out.attitude_deg[0] = 0.0;
    out.attitude_deg[1] = 0.0;
    out.attitude_rate_dps = [0.0; 3];
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const ANGLE: StabModes = StabModes {
        roll_rate: false,
        pitch_rate: false,
        yaw_rate: true,
    };

    fn rpyt(thrust: u16) -> Rpyt {
        Rpyt {
            roll: 5.0,
            pitch: -3.0,
            yaw: 10.0,
            thrust,
        }
    }

    #[test]
    fn thrust_lock_until_a_zero_thrust_packet() {
        let mut c = Commander::default();
        // At boot the HL commander's null setpoints make priority 1 the active one.
        c.submit(Setpoint::default(), PRIORITY_HIGH_LEVEL, 0);
        assert_eq!(c.decode_rpyt(&rpyt(30000), ANGLE).thrust, 0.0);
        assert_eq!(c.decode_rpyt(&rpyt(0), ANGLE).thrust, 0.0);
        let sp = c.decode_rpyt(&rpyt(30000), ANGLE);
        assert_eq!(sp.thrust, 30000.0);
        assert_eq!(sp.attitude_deg[..2], [5.0, -3.0]);
        assert_eq!(sp.attitude_rate_dps[2], -10.0, "legacy yaw inversion");
        assert_eq!(c.decode_rpyt(&rpyt(999), ANGLE).thrust, 0.0);
        assert_eq!(c.decode_rpyt(&rpyt(65000), ANGLE).thrust, 60000.0);
    }

    #[test]
    fn rate_mode_routes_roll_pitch_to_rates() {
        let mut c = Commander::default();
        let modes = StabModes {
            roll_rate: true,
            pitch_rate: true,
            yaw_rate: true,
        };
        let sp = c.decode_rpyt(&rpyt(0), modes);
        assert_eq!(sp.mode.roll, Mode::Velocity);
        assert_eq!(sp.attitude_rate_dps[..2], [5.0, -3.0]);
    }

    #[test]
    fn priorities_and_age() {
        let mut c = Commander::default();
        let hover = from_generic(&Generic::Hover {
            vx: 0.0,
            vy: 0.0,
            yaw_rate: 0.0,
            z: 0.5,
            legacy: false,
        });
        assert_eq!(
            c.submit(hover, PRIORITY_CRTP, 100),
            Submitted::Accepted {
                preempts_high_level: true
            }
        );
        assert_eq!(
            c.submit(Setpoint::default(), PRIORITY_HIGH_LEVEL, 110),
            Submitted::Rejected
        );
        assert_eq!(c.age_ms(700), 600);
        c.relax_priority();
        assert!(matches!(
            c.submit(Setpoint::default(), PRIORITY_HIGH_LEVEL, 710),
            Submitted::Accepted { .. }
        ));
        let lo = level_out(&hover);
        assert_eq!(lo.mode.z, Mode::Abs);
        assert_eq!(lo.mode.x, Mode::Disable);
        assert_eq!(lo.position_m[2], 0.5);
    }
}
