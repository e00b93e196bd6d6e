//! Setpoint packet bodies as on the wire: the legacy RPYT packet (port 3) and the generic
//! setpoints (port 7 channel 0, by type byte). Wire units kept (deg, deg/s, legacy signs,
//! 16-bit thrust, mm); the firmware's meaning is applied in [`crate::sim::setpoint`].

use super::{Rd, Uplink};

/// Port 3 legacy setpoint, as on the wire.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rpyt {
    /// Roll, deg (angle mode) or deg/s (rate mode).
    pub roll: f32,
    /// Pitch as sent: clients put the *negated* user pitch on the wire.
    pub pitch: f32,
    /// Yaw rate, deg/s, legacy sign (positive = clockwise seen from above) in rate mode.
    pub yaw: f32,
    /// 16-bit thrust command.
    pub thrust: u16,
}

/// Generic setpoints (port 7 ch 0), by type byte; bodies in wire units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Generic {
    /// Type 0: motors off.
    Stop,
    /// Type 1 (legacy, yaw rate negated) / 8: world velocity m/s, yaw rate deg/s.
    VelocityWorld {
        v: [f32; 3],
        yaw_rate: f32,
        legacy: bool,
    },
    /// Type 2 (legacy) / 9: roll, pitch deg, yaw rate deg/s, z m.
    ZDistance {
        roll: f32,
        pitch: f32,
        yaw_rate: f32,
        z: f32,
        legacy: bool,
    },
    /// Type 4: roll, pitch deg, yaw rate deg/s, vz m/s.
    AltHold {
        roll: f32,
        pitch: f32,
        yaw_rate: f32,
        vz: f32,
    },
    /// Type 5 (legacy) / 10: body vx, vy m/s, yaw rate deg/s, absolute z m.
    Hover {
        vx: f32,
        vy: f32,
        yaw_rate: f32,
        z: f32,
        legacy: bool,
    },
    /// Type 6: position mm, velocity mm/s, acceleration mm/s², compressed quaternion,
    /// body rates mrad/s.
    FullState {
        pos_mm: [i16; 3],
        vel_mm: [i16; 3],
        acc_mm: [i16; 3],
        quat: u32,
        rates_mrad: [i16; 3],
    },
    /// Type 7: x, y, z m, yaw deg.
    Position { p: [f32; 3], yaw_deg: f32 },
    /// Type 11: roll, pitch (deg or deg/s), yaw rate deg/s, raw thrust, rate flag.
    Manual {
        roll: f32,
        pitch: f32,
        yaw_rate: f32,
        thrust: u16,
        rate: bool,
    },
}

pub(super) fn decode_rpyt(data: &[u8]) -> Uplink {
    let mut r = Rd::new(data);
    match (r.f32(), r.f32(), r.f32(), r.u16()) {
        (Some(roll), Some(pitch), Some(yaw), Some(thrust)) => Uplink::Rpyt(Rpyt {
            roll,
            pitch,
            yaw,
            thrust,
        }),
        _ => Uplink::Ignored("short RPYT setpoint"),
    }
}

pub(super) fn decode_generic(data: &[u8]) -> Uplink {
    let Some((&ty, body)) = data.split_first() else {
        return Uplink::Ignored("empty generic setpoint");
    };
    let mut r = Rd::new(body);
    let four = |r: &mut Rd| Some([r.f32()?, r.f32()?, r.f32()?, r.f32()?]);
    let sp = match ty {
        0 => Some(Generic::Stop),
        1 | 8 => four(&mut r).map(|v| Generic::VelocityWorld {
            v: [v[0], v[1], v[2]],
            yaw_rate: v[3],
            legacy: ty == 1,
        }),
        2 | 9 => four(&mut r).map(|v| Generic::ZDistance {
            roll: v[0],
            pitch: v[1],
            yaw_rate: v[2],
            z: v[3],
            legacy: ty == 2,
        }),
        4 => four(&mut r).map(|v| Generic::AltHold {
            roll: v[0],
            pitch: v[1],
            yaw_rate: v[2],
            vz: v[3],
        }),
        5 | 10 => four(&mut r).map(|v| Generic::Hover {
            vx: v[0],
            vy: v[1],
            yaw_rate: v[2],
            z: v[3],
            legacy: ty == 5,
        }),
        6 => (|| {
            Some(Generic::FullState {
                pos_mm: r.i3()?,
                vel_mm: r.i3()?,
                acc_mm: r.i3()?,
                quat: r.u32()?,
                rates_mrad: r.i3()?,
            })
        })(),
        7 => four(&mut r).map(|v| Generic::Position {
            p: [v[0], v[1], v[2]],
            yaw_deg: v[3],
        }),
        11 => (|| {
            Some(Generic::Manual {
                roll: r.f32()?,
                pitch: r.f32()?,
                yaw_rate: r.f32()?,
                thrust: r.u16()?,
                rate: r.u8()? != 0,
            })
        })(),
        _ => return Uplink::Ignored("unsupported generic setpoint type"),
    };
    // The firmware asserts the exact body size of every type.
    match sp {
        Some(sp) if r.is_empty() => Uplink::Generic(sp),
        _ => Uplink::Ignored("generic setpoint of the wrong size"),
    }
}
