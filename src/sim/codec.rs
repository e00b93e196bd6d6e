//! Decoding of host → Crazyflie CRTP packets into typed requests, with the firmware's wire
//! units kept (degrees, legacy signs, 16-bit thrust, mm): converting them is the firmware
//! emulation's job, not the decoder's. Byte layouts follow the protocol reference (CRTP
//! §1–§4); all little-endian and packed.
//!
//! The decoder never panics: a packet that is truncated, oversized (> 30 payload bytes) or
//! addressed to an unknown port/channel/command decodes to [`Uplink::Ignored`] with the
//! reason, and the server then does what the firmware does with such packets (nothing).
//! Log and param protocol requests are passed on as raw bytes: their servers answer
//! malformed requests themselves, as the firmware does.

use crazyflie_lib::crazyflie_link::Packet;

/// Largest CRTP payload (firmware `CRTP_MAX_DATA_SIZE`).
pub const MAX_PAYLOAD: usize = 30;

/// Build a packet from wire bytes (`[header, payload…]`). `None` for an empty datagram
/// (crazyflie-link's `From<Vec<u8>>` would panic on it).
pub fn packet_from_wire(bytes: &[u8]) -> Option<Packet> {
    if bytes.is_empty() {
        None
    } else {
        Some(Packet::from(bytes.to_vec()))
    }
}

/// Wire bytes of a packet (`[header, payload…]`).
pub fn packet_to_wire(packet: &Packet) -> Vec<u8> {
    let mut v = Vec::with_capacity(1 + packet.get_data().len());
    v.push(packet.get_header());
    v.extend_from_slice(packet.get_data());
    v
}

/// A decoded uplink packet.
#[derive(Clone, Debug, PartialEq)]
pub enum Uplink {
    /// Port 15 ch 0: reply with the identical packet.
    Echo(Vec<u8>),
    /// Port 15 ch 1: reply with the "Bitcraze Crazyflie" banner.
    Source,
    /// Port 13 ch 1 command byte (0 protocol, 1 firmware version, 2 device type).
    PlatformVersion(u8),
    /// Port 13 ch 0: `[cmd, args…]` (continuous wave, LED, deprecated arm/recover).
    PlatformCommand(Vec<u8>),
    /// Port 5 (log): channel and raw payload.
    Log { channel: u8, data: Vec<u8> },
    /// Port 2 (param): channel and raw payload.
    Param { channel: u8, data: Vec<u8> },
    /// Port 4 (memory): channel and raw payload.
    Memory { channel: u8, data: Vec<u8> },
    /// Port 3 ch 0: legacy roll/pitch/yaw-rate/thrust (wire values: pitch as sent).
    Rpyt(Rpyt),
    /// Port 7 ch 0: generic setpoint.
    Generic(Generic),
    /// Port 7 ch 1 `[0, u32]`: notify setpoint stop (relax priority).
    NotifySetpointStop { remain_valid_ms: u32 },
    /// Port 8: high-level commander command; `raw` is the whole payload (for the reply).
    HighLevel { command: HlCommand, raw: Vec<u8> },
    /// Port 6 ch 0: external position, m.
    ExternalPosition([f32; 3]),
    /// Port 6 ch 1 type 8: external pose, position m and quaternion (x, y, z, w).
    ExternalPose { position: [f32; 3], quat: [f32; 4] },
    /// Port 9 ch 0 `[0x0C]` or a single-bit query `[1..=11]`.
    SupervisorInfo(u8),
    /// Port 9 ch 1 `[1, 0|1]`.
    Arm(bool),
    /// Port 9 ch 1 `[2]`.
    CrashRecovery,
    /// Port 9 ch 1 `[3]` or port 6 ch 1 `[3]`.
    EmergencyStop,
    /// Port 9 ch 1 `[4]` or port 6 ch 1 `[4]`.
    EmergencyStopWatchdog,
    /// Nothing to do, and why.
    Ignored(&'static str),
}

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

/// High-level commander commands (port 8). Heights/positions m, yaw rad, times s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum HlCommand {
    SetGroupMask(u8),
    Stop {
        group: u8,
    },
    /// TAKEOFF_2 (duration given) and TAKEOFF_WITH_VELOCITY (velocity given).
    Takeoff {
        group: u8,
        height: f32,
        relative: bool,
        yaw: f32,
        use_current_yaw: bool,
        timing: HlTiming,
    },
    /// LAND_2 and LAND_WITH_VELOCITY.
    Land {
        group: u8,
        height: f32,
        relative: bool,
        yaw: f32,
        use_current_yaw: bool,
        timing: HlTiming,
    },
    /// GO_TO (v1, never linear) and GO_TO_2.
    GoTo {
        group: u8,
        relative: bool,
        linear: bool,
        p: [f32; 3],
        yaw: f32,
        duration: f32,
    },
    /// Known commands this virtual firmware does not fly (trajectories, spiral): the byte.
    Unsupported(u8),
    /// Unknown command byte.
    Unknown(u8),
}

/// How a take-off or landing is timed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum HlTiming {
    Duration(f32),
    /// Average velocity, m/s (0 = use `hlCommander.vtoff` / `vland`).
    Velocity(f32),
}

/// Little-endian reader over a payload; every read is checked.
struct Rd<'a> {
    b: &'a [u8],
}

impl<'a> Rd<'a> {
    fn new(b: &'a [u8]) -> Self {
        Self { b }
    }
    fn take<const N: usize>(&mut self) -> Option<[u8; N]> {
        let (head, tail) = self.b.split_first_chunk::<N>()?;
        self.b = tail;
        Some(*head)
    }
    fn u8(&mut self) -> Option<u8> {
        self.take::<1>().map(|b| b[0])
    }
    fn u16(&mut self) -> Option<u16> {
        self.take().map(u16::from_le_bytes)
    }
    fn i16(&mut self) -> Option<i16> {
        self.take().map(i16::from_le_bytes)
    }
    fn u32(&mut self) -> Option<u32> {
        self.take().map(u32::from_le_bytes)
    }
    fn f32(&mut self) -> Option<f32> {
        self.take().map(f32::from_le_bytes)
    }
    fn f3(&mut self) -> Option<[f32; 3]> {
        Some([self.f32()?, self.f32()?, self.f32()?])
    }
    fn i3(&mut self) -> Option<[i16; 3]> {
        Some([self.i16()?, self.i16()?, self.i16()?])
    }
    fn is_empty(&self) -> bool {
        self.b.is_empty()
    }
}

/// Decode one uplink packet.
pub fn decode(packet: &Packet) -> Uplink {
    let data: &[u8] = packet.get_data();
    if data.len() > MAX_PAYLOAD {
        return Uplink::Ignored("oversized packet");
    }
    let (port, channel) = (packet.get_port(), packet.get_channel());
    let raw = || data.to_vec();
    match (port, channel) {
        (15, 0) => Uplink::Echo(raw()),
        (15, 1) => Uplink::Source,
        (15, _) => Uplink::Ignored("link sink / null packet"),
        (13, 1) => match data.first() {
            Some(&cmd) => Uplink::PlatformVersion(cmd),
            None => Uplink::Ignored("empty platform version request"),
        },
        (13, 0) => Uplink::PlatformCommand(raw()),
        (13, _) => Uplink::Ignored("platform app channel (no app running)"),
        (5, channel) => Uplink::Log {
            channel,
            data: raw(),
        },
        (2, channel) => Uplink::Param {
            channel,
            data: raw(),
        },
        (4, channel) => Uplink::Memory {
            channel,
            data: raw(),
        },
        (3, 0) => decode_rpyt(data),
        (7, 0) => decode_generic(data),
        (7, 1) => {
            let mut r = Rd::new(data);
            match (r.u8(), r.u32()) {
                (Some(0), Some(remain_valid_ms)) => Uplink::NotifySetpointStop { remain_valid_ms },
                _ => Uplink::Ignored("unknown or short generic meta command"),
            }
        }
        (8, 0) => match decode_high_level(data) {
            Some(command) => Uplink::HighLevel {
                command,
                raw: raw(),
            },
            None => Uplink::Ignored("short high-level commander packet"),
        },
        (6, 0) => match Rd::new(data).f3() {
            Some(p) => Uplink::ExternalPosition(p),
            None => Uplink::Ignored("short external position"),
        },
        (6, 1) => decode_localization_generic(data),
        (9, 0) => match data.first() {
            Some(&cmd) if (1..=0x0C).contains(&cmd) => Uplink::SupervisorInfo(cmd),
            _ => Uplink::Ignored("unknown supervisor info query"),
        },
        (9, 1) => match data {
            [1, arm, ..] => Uplink::Arm(*arm != 0),
            [2, ..] => Uplink::CrashRecovery,
            [3, ..] => Uplink::EmergencyStop,
            [4, ..] => Uplink::EmergencyStopWatchdog,
            _ => Uplink::Ignored("unknown supervisor command"),
        },
        _ => Uplink::Ignored("no service on this port/channel"),
    }
}

fn decode_rpyt(data: &[u8]) -> Uplink {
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

fn decode_generic(data: &[u8]) -> Uplink {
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

fn decode_high_level(data: &[u8]) -> Option<HlCommand> {
    let (&cmd, body) = data.split_first()?;
    let mut r = Rd::new(body);
    let b = |x: u8| x != 0;
    Some(match cmd {
        0 => HlCommand::SetGroupMask(r.u8()?),
        3 => HlCommand::Stop { group: r.u8()? },
        4 => {
            let (group, relative) = (r.u8()?, b(r.u8()?));
            let p = r.f3()?;
            let (yaw, duration) = (r.f32()?, r.f32()?);
            HlCommand::GoTo {
                group,
                relative,
                linear: false,
                p,
                yaw,
                duration,
            }
        }
        7 | 8 => {
            let (group, height, yaw, use_current_yaw, duration) =
                (r.u8()?, r.f32()?, r.f32()?, b(r.u8()?), r.f32()?);
            let timing = HlTiming::Duration(duration);
            if cmd == 7 {
                HlCommand::Takeoff {
                    group,
                    height,
                    relative: false,
                    yaw,
                    use_current_yaw,
                    timing,
                }
            } else {
                HlCommand::Land {
                    group,
                    height,
                    relative: false,
                    yaw,
                    use_current_yaw,
                    timing,
                }
            }
        }
        9 | 10 => {
            let (group, height, relative, yaw, use_current_yaw, velocity) = (
                r.u8()?,
                r.f32()?,
                b(r.u8()?),
                r.f32()?,
                b(r.u8()?),
                r.f32()?,
            );
            let timing = HlTiming::Velocity(velocity);
            if cmd == 9 {
                HlCommand::Takeoff {
                    group,
                    height,
                    relative,
                    yaw,
                    use_current_yaw,
                    timing,
                }
            } else {
                HlCommand::Land {
                    group,
                    height,
                    relative,
                    yaw,
                    use_current_yaw,
                    timing,
                }
            }
        }
        12 => {
            let (group, relative, linear) = (r.u8()?, b(r.u8()?), b(r.u8()?));
            let p = r.f3()?;
            let (yaw, duration) = (r.f32()?, r.f32()?);
            HlCommand::GoTo {
                group,
                relative,
                linear,
                p,
                yaw,
                duration,
            }
        }
        5 | 6 | 11 | 13 => HlCommand::Unsupported(cmd),
        other => HlCommand::Unknown(other),
    })
}

fn decode_localization_generic(data: &[u8]) -> Uplink {
    match data.split_first() {
        Some((3, _)) => Uplink::EmergencyStop,
        Some((4, _)) => Uplink::EmergencyStopWatchdog,
        Some((8, body)) => {
            let mut r = Rd::new(body);
            match (r.f3(), r.f32(), r.f32(), r.f32(), r.f32()) {
                (Some(position), Some(x), Some(y), Some(z), Some(w)) => Uplink::ExternalPose {
                    position,
                    quat: [x, y, z, w],
                },
                _ => Uplink::Ignored("short external pose"),
            }
        }
        _ => Uplink::Ignored("unsupported localization message"),
    }
}

/// Decompress a quaternion packed as in the full-state setpoint (`quatcompress.h` format):
/// 2-bit index of the largest component (x, y, z, w order), then for each other component a
/// sign bit and a 9-bit magnitude scaled by 1/√2. Returns (x, y, z, w).
pub fn decompress_quaternion(packed: u32) -> [f64; 4] {
    let largest = (packed >> 30) as usize & 0x3;
    let mut q = [0.0f64; 4];
    let mut sum_squares = 0.0;
    let mut bits = packed;
    for i in (0..4).rev() {
        if i == largest {
            continue;
        }
        let magnitude = (bits & 0x1FF) as f64;
        let negative = (bits >> 9) & 1 == 1;
        bits >>= 10;
        let v = std::f64::consts::FRAC_1_SQRT_2 * magnitude / 511.0;
        q[i] = if negative { -v } else { v };
        sum_squares += v * v;
    }
    q[largest] = (1.0 - sum_squares).max(0.0).sqrt();
    // A corrupt packet can encode three components whose squares exceed 1: renormalise.
    let norm = q.iter().map(|c| c * c).sum::<f64>().sqrt();
    if norm > 1.0 {
        q.iter_mut().for_each(|c| *c /= norm);
    }
    q
}

/// Compress a unit quaternion (x, y, z, w) the same way (for `stateEstimateZ.quat`).
pub fn compress_quaternion(q: [f64; 4]) -> u32 {
    let mut largest = 0;
    for i in 1..4 {
        if q[i].abs() > q[largest].abs() {
            largest = i;
        }
    }
    let negate = q[largest] < 0.0;
    let mut packed = largest as u32;
    for (i, &c) in q.iter().enumerate() {
        if i == largest {
            continue;
        }
        let negative = (c < 0.0) ^ negate;
        let magnitude = ((511.0 * c.abs() / std::f64::consts::FRAC_1_SQRT_2 + 0.5) as u32).min(511);
        packed = (packed << 10) | ((negative as u32) << 9) | magnitude;
    }
    packed
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn pk(port: u8, ch: u8, data: &[u8]) -> Packet {
        Packet::new(port, ch, data.to_vec())
    }

    #[test]
    fn decodes_client_layouts() {
        // crazyflie-lib setpoint_hover(0.1, -0.2, 30, 0.5)
        let mut d = vec![10u8];
        for v in [0.1f32, -0.2, 30.0, 0.5] {
            d.extend_from_slice(&v.to_le_bytes());
        }
        assert_eq!(
            decode(&pk(7, 0, &d)),
            Uplink::Generic(Generic::Hover {
                vx: 0.1,
                vy: -0.2,
                yaw_rate: 30.0,
                z: 0.5,
                legacy: false
            })
        );
        // cflib-style header with bits 2-3 set still decodes by mask.
        let wire = [0x3Cu8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x10, 0x27];
        let p = packet_from_wire(&wire).expect("non-empty");
        assert_eq!(
            decode(&p),
            Uplink::Rpyt(Rpyt {
                roll: 0.0,
                pitch: 0.0,
                yaw: 0.0,
                thrust: 10000
            })
        );
        assert_eq!(decode(&pk(9, 1, &[3])), Uplink::EmergencyStop);
        assert_eq!(decode(&pk(6, 1, &[4])), Uplink::EmergencyStopWatchdog);
        assert!(matches!(decode(&pk(7, 0, &[10, 1, 2])), Uplink::Ignored(_)));
        assert!(matches!(decode(&pk(7, 0, &[0, 1])), Uplink::Ignored(_)));
        assert!(packet_from_wire(&[]).is_none());
    }

    #[test]
    fn takeoff_layout_matches_crazyflie_lib() {
        // take_off(0.5, None, 2.0, None): [7, group, h f32, yaw f32, use_current u8, dur f32]
        let mut d = vec![7u8, 0];
        d.extend_from_slice(&0.5f32.to_le_bytes());
        d.extend_from_slice(&0.0f32.to_le_bytes());
        d.push(1);
        d.extend_from_slice(&2.0f32.to_le_bytes());
        match decode(&pk(8, 0, &d)) {
            Uplink::HighLevel { command, .. } => assert_eq!(
                command,
                HlCommand::Takeoff {
                    group: 0,
                    height: 0.5,
                    relative: false,
                    yaw: 0.0,
                    use_current_yaw: true,
                    timing: HlTiming::Duration(2.0)
                }
            ),
            other => panic!("unexpected {other:?}"),
        }
    }

    #[test]
    fn quaternion_compression_round_trips() {
        let half = std::f64::consts::FRAC_PI_8.sin();
        let q = [0.1, -0.2, half, (1.0f64 - 0.01 - 0.04 - half * half).sqrt()];
        let back = decompress_quaternion(compress_quaternion(q));
        for i in 0..4 {
            assert!((back[i] - q[i]).abs() < 2e-3, "{back:?} vs {q:?}");
        }
    }

    proptest! {
        #[test]
        fn decoder_never_panics(header in any::<u8>(), data in proptest::collection::vec(any::<u8>(), 0..40)) {
            let mut wire = vec![header];
            wire.extend_from_slice(&data);
            let p = packet_from_wire(&wire).expect("non-empty");
            let decoded = decode(&p);
            if data.len() > MAX_PAYLOAD {
                prop_assert_eq!(decoded, Uplink::Ignored("oversized packet"));
            }
        }

        #[test]
        fn quaternion_decompression_is_unit(packed in any::<u32>()) {
            let q = decompress_quaternion(packed);
            let n: f64 = q.iter().map(|c| c * c).sum();
            prop_assert!(n.is_finite() && n <= 1.0 + 1e-9);
        }
    }
}
