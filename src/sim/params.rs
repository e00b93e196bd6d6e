//! The parameter service (CRTP port 2) and the virtual firmware's parameter store: TOC on
//! channel 0, read on 1, write on 2, misc (set by name, default value, persistence queries,
//! and the firmware's unsolicited value updates) on 3.
//!
//! Values live in their firmware types and units (degrees, 16-bit thrust, ms, the firmware's
//! gain units); the PID cascade reads its gains from here on every update, so a written gain
//! changes the flight. Replies have exactly the type's size: clients reject anything else.

use crate::vehicle::FirmwareGains;

use super::pvalue::{PType, PValue};
use super::toc::{self, TocItem};

const ENOENT: u8 = 2;
const EACCES: u8 = 13;
const EINVAL: u8 = 22;
const READ_ONLY: u8 = 0x40;

macro_rules! param_table {
    ($($var:ident = $group:literal . $name:literal : $ty:ident $($ro:ident)?),* $(,)?) => {
        /// A parameter; `P::ALL[id]` is the parameter with TOC id `id`.
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        pub enum P { $($var),* }

        impl P {
            /// Every parameter, in TOC order.
            pub const ALL: &'static [P] = &[$(P::$var),*];
        }

        /// Value type of each parameter, in id order.
        pub const PARAM_TYPES: &[PType] = &[$(PType::$ty),*];

        /// The param TOC, in id order (type byte includes the read-only flag).
        pub const PARAM_TOC: &[TocItem] = &[
            $(TocItem { group: $group, name: $name,
                        type_byte: PType::$ty as u8 $(| param_table!(@flag $ro))? }),*
        ];
    };
    (@flag ro) => { READ_ONLY };
}

param_table! {
    FmStabRoll = "flightmode"."stabModeRoll": U8,
    FmStabPitch = "flightmode"."stabModePitch": U8,
    FmStabYaw = "flightmode"."stabModeYaw": U8,
    KInitX = "kalman"."initialX": F32,
    KInitY = "kalman"."initialY": F32,
    KInitZ = "kalman"."initialZ": F32,
    KInitYaw = "kalman"."initialYaw": F32,
    KReset = "kalman"."resetEstimation": U8,
    DeckFlow2 = "deck"."bcFlow2": U8 ro,
    StabEstimator = "stabilizer"."estimator": U8,
    StabController = "stabilizer"."controller": U8,
    StabStop = "stabilizer"."stop": U8,
    CmdEnHighLevel = "commander"."enHighLevel": U8,
    HlVtoff = "hlCommander"."vtoff": F32,
    HlVland = "hlCommander"."vland": F32,
    HlGroupMask = "hlCommander"."groupmask": U8,
    PosXKp = "posCtlPid"."xKp": F32, PosXKi = "posCtlPid"."xKi": F32, PosXKd = "posCtlPid"."xKd": F32,
    PosYKp = "posCtlPid"."yKp": F32, PosYKi = "posCtlPid"."yKi": F32, PosYKd = "posCtlPid"."yKd": F32,
    PosZKp = "posCtlPid"."zKp": F32, PosZKi = "posCtlPid"."zKi": F32, PosZKd = "posCtlPid"."zKd": F32,
    PosThrustBase = "posCtlPid"."thrustBase": U16,
    PosThrustMin = "posCtlPid"."thrustMin": U16,
    PosRLimit = "posCtlPid"."rLimit": F32, PosPLimit = "posCtlPid"."pLimit": F32,
    PosXVelMax = "posCtlPid"."xVelMax": F32, PosYVelMax = "posCtlPid"."yVelMax": F32,
    PosZVelMax = "posCtlPid"."zVelMax": F32,
    VelXKp = "velCtlPid"."vxKp": F32, VelXKi = "velCtlPid"."vxKi": F32, VelXKd = "velCtlPid"."vxKd": F32,
    VelYKp = "velCtlPid"."vyKp": F32, VelYKi = "velCtlPid"."vyKi": F32, VelYKd = "velCtlPid"."vyKd": F32,
    VelZKp = "velCtlPid"."vzKp": F32, VelZKi = "velCtlPid"."vzKi": F32, VelZKd = "velCtlPid"."vzKd": F32,
    AttRollKp = "pid_attitude"."roll_kp": F32, AttRollKi = "pid_attitude"."roll_ki": F32,
    AttRollKd = "pid_attitude"."roll_kd": F32,
    AttPitchKp = "pid_attitude"."pitch_kp": F32, AttPitchKi = "pid_attitude"."pitch_ki": F32,
    AttPitchKd = "pid_attitude"."pitch_kd": F32,
    AttYawKp = "pid_attitude"."yaw_kp": F32, AttYawKi = "pid_attitude"."yaw_ki": F32,
    AttYawKd = "pid_attitude"."yaw_kd": F32,
    AttYawMaxDelta = "pid_attitude"."yawMaxDelta": F32,
    RateRollKp = "pid_rate"."roll_kp": F32, RateRollKi = "pid_rate"."roll_ki": F32,
    RateRollKd = "pid_rate"."roll_kd": F32,
    RatePitchKp = "pid_rate"."pitch_kp": F32, RatePitchKi = "pid_rate"."pitch_ki": F32,
    RatePitchKd = "pid_rate"."pitch_kd": F32,
    RateYawKp = "pid_rate"."yaw_kp": F32, RateYawKi = "pid_rate"."yaw_ki": F32,
    RateYawKd = "pid_rate"."yaw_kd": F32,
    SupTumbleCheck = "supervisor"."tmblChckEn": U8,
    SupPreflightTimeout = "supervisor"."prefltTimeout": U16,
    SupLandedTimeout = "supervisor"."landedTimeout": U16,
    SupInfoDump = "supervisor"."infdmp": U8,
    CrtpEchoDelay = "crtpsrv"."echoDelay": U16,
    LocExtPosStdDev = "locSrv"."extPosStdDev": F32,
    LocExtQuatStdDev = "locSrv"."extQuatStdDev": F32,
}

/// The firmware default of `p` (gains from `gains`, the stock `platform_defaults` values).
fn default_of(p: P, g: &FirmwareGains) -> f64 {
    match p {
        P::FmStabRoll | P::FmStabPitch => 1.0,
        P::FmStabYaw => 0.0,
        P::KInitX | P::KInitY | P::KInitZ | P::KInitYaw | P::KReset => 0.0,
        P::DeckFlow2 => 1.0,
        P::StabEstimator => 2.0,
        P::StabController => 1.0,
        P::StabStop | P::CmdEnHighLevel | P::HlGroupMask => 0.0,
        P::HlVtoff | P::HlVland => 0.5,
        P::PosXKp | P::PosYKp => g.pos_xy.kp,
        P::PosXKi | P::PosYKi => g.pos_xy.ki,
        P::PosXKd | P::PosYKd => g.pos_xy.kd,
        P::PosZKp => g.pos_z.kp,
        P::PosZKi => g.pos_z.ki,
        P::PosZKd => g.pos_z.kd,
        P::PosThrustBase => g.thrust_base,
        P::PosThrustMin => g.thrust_min,
        P::PosRLimit | P::PosPLimit => g.rp_limit_deg,
        P::PosXVelMax | P::PosYVelMax => g.vel_max_xy_mps,
        P::PosZVelMax => g.vel_max_z_mps,
        P::VelXKp | P::VelYKp => g.vel_xy.kp,
        P::VelXKi | P::VelYKi => g.vel_xy.ki,
        P::VelXKd | P::VelYKd => g.vel_xy.kd,
        P::VelZKp => g.vel_z.kp,
        P::VelZKi => g.vel_z.ki,
        P::VelZKd => g.vel_z.kd,
        P::AttRollKp | P::AttPitchKp => g.att_rp.kp,
        P::AttRollKi | P::AttPitchKi => g.att_rp.ki,
        P::AttRollKd | P::AttPitchKd => g.att_rp.kd,
        P::AttYawKp => g.att_yaw.kp,
        P::AttYawKi => g.att_yaw.ki,
        P::AttYawKd => g.att_yaw.kd,
        P::AttYawMaxDelta => 0.0,
        P::RateRollKp | P::RatePitchKp => g.rate_rp.kp,
        P::RateRollKi | P::RatePitchKi => g.rate_rp.ki,
        P::RateRollKd | P::RatePitchKd => g.rate_rp.kd,
        P::RateYawKp => g.rate_yaw.kp,
        P::RateYawKi => g.rate_yaw.ki,
        P::RateYawKd => g.rate_yaw.kd,
        P::SupTumbleCheck => 1.0,
        P::SupPreflightTimeout => 30_000.0,
        P::SupLandedTimeout => 3_000.0,
        P::SupInfoDump => 0.0,
        P::CrtpEchoDelay => 0.0,
        P::LocExtPosStdDev => 0.01,
        P::LocExtQuatStdDev => 4.5e-3,
    }
}

/// Current and default values of every parameter.
#[derive(Clone, Debug)]
pub struct ParamStore {
    values: Vec<PValue>,
    defaults: Vec<PValue>,
    crc: u32,
}

impl ParamStore {
    pub fn new(gains: &FirmwareGains) -> Self {
        let defaults: Vec<PValue> = P::ALL
            .iter()
            .map(|&p| PValue::from_f64(PARAM_TYPES[p as usize], default_of(p, gains)))
            .collect();
        Self {
            values: defaults.clone(),
            defaults,
            crc: toc::layout_crc(PARAM_TOC),
        }
    }

    /// Value of `p` as f64 (the firmware's units).
    pub fn f(&self, p: P) -> f64 {
        self.values[p as usize].as_f64()
    }

    /// Set `p` from firmware code (no reply, no update packet).
    pub fn set(&mut self, p: P, v: f64) {
        self.values[p as usize] = PValue::from_f64(PARAM_TYPES[p as usize], v);
    }

    #[cfg(test)]
    pub fn value(&self, p: P) -> PValue {
        self.values[p as usize]
    }

    /// The unsolicited MISC value update `[1, id, value]` for `p` (channel 3).
    pub fn value_update(&self, p: P) -> Vec<u8> {
        let mut out = vec![1];
        out.extend_from_slice(&(p as u16).to_le_bytes());
        out.extend(self.values[p as usize].to_le());
        out
    }

    /// Handle a request on `channel`. Replies go to `out` as (channel, payload); the
    /// parameters that changed are returned so the firmware can react.
    pub fn handle(&mut self, channel: u8, data: &[u8], out: &mut Vec<(u8, Vec<u8>)>) -> Option<P> {
        match channel {
            0 => {
                if let Some(reply) = toc::answer(data, PARAM_TOC, self.crc, &[]) {
                    out.push((0, reply));
                }
                None
            }
            1 => {
                let &[lo, hi, ..] = data else { return None };
                let mut reply = vec![lo, hi];
                match self.values.get(u16::from_le_bytes([lo, hi]) as usize) {
                    Some(v) => {
                        reply.push(0);
                        reply.extend(v.to_le());
                    }
                    None => reply.push(ENOENT),
                }
                out.push((1, reply));
                None
            }
            2 => self.write(data, out),
            3 => self.misc(data, out),
            _ => None,
        }
    }

    fn write(&mut self, data: &[u8], out: &mut Vec<(u8, Vec<u8>)>) -> Option<P> {
        let &[lo, hi, ..] = data else { return None };
        let id = u16::from_le_bytes([lo, hi]) as usize;
        let Some(&p) = P::ALL.get(id) else {
            out.push((2, vec![lo, hi, ENOENT]));
            return None;
        };
        // Read-only: the firmware returns silently, without a reply.
        if PARAM_TOC[id].type_byte & READ_ONLY != 0 {
            return None;
        }
        let ty = PARAM_TYPES[id];
        let value = data
            .get(2..2 + ty.size())
            .and_then(|b| PValue::from_le(ty, b))?;
        self.values[id] = value;
        // The firmware echoes the packet it received.
        out.push((2, data.to_vec()));
        Some(p)
    }

    fn misc(&mut self, data: &[u8], out: &mut Vec<(u8, Vec<u8>)>) -> Option<P> {
        match data {
            [0, rest @ ..] => return self.set_by_name(rest, out),
            [cmd @ (3..=5 | 7 | 8), lo, hi, ..] => {
                let id = u16::from_le_bytes([*lo, *hi]) as usize;
                let mut reply = vec![*cmd, *lo, *hi];
                match (*cmd, self.defaults.get(id)) {
                    (8, Some(d)) => {
                        reply.push(0);
                        reply.extend(d.to_le());
                    }
                    // Nothing here is persistent and no entry has an extended type.
                    (4, Some(_)) => reply.push(2),
                    _ => reply.push(ENOENT),
                }
                out.push((3, reply));
            }
            _ => {}
        }
        None
    }

    fn set_by_name(&mut self, rest: &[u8], out: &mut Vec<(u8, Vec<u8>)>) -> Option<P> {
        let mut parts = rest.splitn(3, |&b| b == 0);
        let (group, name, tail) = (parts.next()?, parts.next()?, parts.next()?);
        let mut reply = vec![0];
        reply.extend_from_slice(&rest[..group.len() + name.len() + 2]);
        let found = PARAM_TOC
            .iter()
            .position(|t| t.group.as_bytes() == group && t.name.as_bytes() == name);
        let (err, changed) = match found {
            None => (ENOENT, None),
            Some(id) if PARAM_TOC[id].type_byte & READ_ONLY != 0 => (EACCES, None),
            Some(id) => {
                let ty = PARAM_TYPES[id];
                match tail.split_first() {
                    Some((&t, v)) if t == ty as u8 && v.len() >= ty.size() => {
                        match PValue::from_le(ty, &v[..ty.size()]) {
                            Some(value) => {
                                self.values[id] = value;
                                (0, Some(P::ALL[id]))
                            }
                            None => (EINVAL, None),
                        }
                    }
                    _ => (EINVAL, None),
                }
            }
        };
        reply.push(err);
        out.push((3, reply));
        changed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn store() -> ParamStore {
        ParamStore::new(&FirmwareGains::default())
    }

    #[test]
    fn table_is_consistent_and_defaults_match_the_firmware() {
        assert_eq!(P::ALL.len(), PARAM_TOC.len());
        assert_eq!(P::ALL.len(), PARAM_TYPES.len());
        for (i, p) in P::ALL.iter().enumerate() {
            assert_eq!(*p as usize, i);
        }
        toc::names_within_limit(PARAM_TOC).expect("names fit");
        let s = store();
        assert_eq!(s.value(P::FmStabRoll), PValue::U8(1));
        assert_eq!(s.value(P::FmStabYaw), PValue::U8(0));
        assert_eq!(s.value(P::PosThrustBase), PValue::U16(36000));
        assert_eq!(s.value(P::RateRollKp), PValue::F32(250.0));
        assert_eq!(PARAM_TOC[P::DeckFlow2 as usize].type_byte, 0x48);
    }

    #[test]
    fn read_write_with_exact_sizes() {
        let mut s = store();
        let mut out = Vec::new();
        let id = (P::PosZKp as u16).to_le_bytes();
        s.handle(1, &id, &mut out);
        assert_eq!(
            out.pop(),
            Some((1, [&id[..], &[0], &2.0f32.to_le_bytes()].concat()))
        );
        let write = [&id[..], &3.5f32.to_le_bytes()].concat();
        assert_eq!(s.handle(2, &write, &mut out), Some(P::PosZKp));
        assert_eq!(out.pop(), Some((2, write)));
        assert_eq!(s.f(P::PosZKp), 3.5);
        // Short write: ignored. Read-only: silent. Unknown id: ENOENT.
        assert_eq!(s.handle(2, &[id[0], id[1], 0], &mut out), None);
        let ro = (P::DeckFlow2 as u16).to_le_bytes();
        assert_eq!(s.handle(2, &[ro[0], ro[1], 0], &mut out), None);
        assert!(out.is_empty());
        s.handle(2, &[0xFF, 0x7F, 1], &mut out);
        assert_eq!(out.pop(), Some((2, vec![0xFF, 0x7F, ENOENT])));
        s.handle(1, &[0xFF, 0x7F], &mut out);
        assert_eq!(out.pop(), Some((1, vec![0xFF, 0x7F, ENOENT])));
    }

    #[test]
    fn misc_set_by_name_and_defaults() {
        let mut s = store();
        let mut out = Vec::new();
        let mut req = vec![0];
        req.extend_from_slice(b"flightmode\0stabModeRoll\0");
        req.push(PType::U8 as u8);
        req.push(0);
        assert_eq!(s.handle(3, &req, &mut out), Some(P::FmStabRoll));
        let mut expect = vec![0];
        expect.extend_from_slice(b"flightmode\0stabModeRoll\0");
        expect.push(0);
        assert_eq!(out.pop(), Some((3, expect)));
        assert_eq!(s.f(P::FmStabRoll), 0.0);
        let id = (P::FmStabRoll as u16).to_le_bytes();
        s.handle(3, &[8, id[0], id[1]], &mut out);
        assert_eq!(out.pop(), Some((3, vec![8, id[0], id[1], 0, 1])));
        let mut bad = vec![0];
        bad.extend_from_slice(b"deck\0bcFlow2\0");
        bad.extend([PType::U8 as u8, 0]);
        s.handle(3, &bad, &mut out);
        assert_eq!(
            out.pop().map(|(_, d)| *d.last().unwrap_or(&0)),
            Some(EACCES)
        );
        assert_eq!(s.value_update(P::FmStabRoll), vec![1, id[0], id[1], 0]);
    }
}
