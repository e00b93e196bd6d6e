//! The parameter service (CRTP port 2) and the virtual firmware's parameter store: TOC on
//! channel 0, read on 1, write on 2, misc (set by name, default value, persistence queries,
//! and the firmware's unsolicited value updates) on 3.
//!
//! Values live in their firmware types and units (degrees, 16-bit thrust, ms, the firmware's
//! gain units); the PID cascade reads its gains from here on every update, so a written gain
//! changes the flight. Replies have exactly the type's size: clients reject anything else.

use std::collections::BTreeMap;
use std::sync::OnceLock;

use crate::vehicle::FirmwareGains;

use super::pvalue::{PType, PValue};
use super::toc::{self, TocItem};

const ENOENT: u8 = 2;
const EACCES: u8 = 13;
const EINVAL: u8 = 22;
const EXTENDED: u8 = 0x10;
const CORE: u8 = 0x20;
const READ_ONLY: u8 = 0x40;
/// Extended type bit of a persistent parameter (`PARAM_PERSISTENT >> 8`, `param.h`).
const EXT_PERSISTENT: u8 = 1;
/// `MISC_PERSISTENT_GET_STATE` answers (`param.h`).
const PERSISTENT_NOT_STORED: u8 = 0;
const PERSISTENT_STORED: u8 = 1;
const PARAM_NOT_FOUND: u8 = 2;

/// The whole parameter TOC: `group.name type flags default` per line, firmware order.
const TOC_TEXT: &str = include_str!("toc_params.txt");

macro_rules! param_table {
    ($($var:ident = $group:literal . $name:literal : $ty:ident $($ro:ident)?),* $(,)?) => {
        /// A parameter the virtual firmware acts on (the TOC serves many more, see
        /// `toc_params.txt`); its TOC id is [`P::id`].
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        pub enum P { $($var),* }

        impl P {
            /// Every acted-on parameter.
            pub const ALL: &'static [P] = &[$(P::$var),*];
        }

        /// Name and type of each [`P`], in enum order (the type is checked against the TOC
        /// table; a name missing from the table is appended to the TOC with it).
        const P_NAMES: &[(&str, &str, PType, bool)] = &[
            $(($group, $name, PType::$ty, param_table!(@ro $($ro)?))),*
        ];
    };
    (@ro ro) => { true };
    (@ro) => { false };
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
    DeckLighthouse4 = "deck"."bcLighthouse4": U8 ro,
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
        P::DeckLighthouse4 => 0.0,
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

/// The parsed TOC: every served parameter, by TOC id.
#[derive(Debug)]
struct Table {
    toc: Vec<TocItem>,
    types: Vec<PType>,
    /// Table defaults (firmware units) before the profile's gains are applied.
    defaults: Vec<f64>,
    /// TOC id of each [`P`], in enum order.
    id_of: Vec<u16>,
    /// The [`P`] at each TOC id, if the firmware acts on it.
    p_at: Vec<Option<P>>,
    crc: u32,
}

fn ptype(word: &str) -> Option<PType> {
    Some(match word {
        "u8" => PType::U8,
        "i8" => PType::I8,
        "u16" => PType::U16,
        "i16" => PType::I16,
        "u32" => PType::U32,
        "i32" => PType::I32,
        "f32" => PType::F32,
        _ => return None,
    })
}

/// One table line → (group, name, type, type byte, default); `None` for comments, blank
/// and malformed lines (a unit test checks there are none of the latter).
fn parse_line(line: &'static str) -> Option<(&'static str, &'static str, PType, u8, f64)> {
    let line = line.trim();
    if line.is_empty() || line.starts_with('#') {
        return None;
    }
    let mut w = line.split_whitespace();
    let (full, ty, flags, default) = (w.next()?, w.next()?, w.next()?, w.next()?);
    let (group, name) = full.split_once('.')?;
    let ty = ptype(ty)?;
    let mut byte = ty as u8;
    for f in flags.split(',') {
        byte |= match f {
            "ro" => READ_ONLY,
            "core" => CORE,
            "persistent" => EXTENDED,
            "-" => 0,
            _ => return None,
        };
    }
    Some((group, name, ty, byte, default.parse().ok()?))
}

fn table() -> &'static Table {
    static TABLE: OnceLock<Table> = OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = Table {
            toc: Vec::new(),
            types: Vec::new(),
            defaults: Vec::new(),
            id_of: Vec::new(),
            p_at: Vec::new(),
            crc: 0,
        };
        for (group, name, ty, byte, default) in TOC_TEXT.lines().filter_map(parse_line) {
            t.toc.push(TocItem {
                group,
                name,
                type_byte: byte,
            });
            t.types.push(ty);
            t.defaults.push(default);
            t.p_at.push(None);
        }
        for (i, &(group, name, ty, ro)) in P_NAMES.iter().enumerate() {
            let id = match t
                .toc
                .iter()
                .position(|it| it.group == group && it.name == name)
            {
                Some(id) => id,
                None => {
                    t.toc.push(TocItem {
                        group,
                        name,
                        type_byte: ty as u8 | if ro { READ_ONLY } else { 0 },
                    });
                    t.types.push(ty);
                    t.defaults.push(0.0);
                    t.p_at.push(None);
                    t.toc.len() - 1
                }
            };
            t.id_of.push(id as u16);
            t.p_at[id] = Some(P::ALL[i]);
        }
        t.crc = toc::layout_crc(&t.toc);
        t
    })
}

impl P {
    /// This parameter's TOC id.
    pub fn id(self) -> u16 {
        table().id_of[self as usize]
    }

    /// This parameter's type in the TOC.
    #[cfg(test)]
    pub fn ptype(self) -> PType {
        table().types[self.id() as usize]
    }
}

/// Current and default values of every parameter, and the persistent store (what the
/// firmware keeps in its EEPROM-backed key/value storage under `prm/group.name`).
#[derive(Clone, Debug)]
pub struct ParamStore {
    values: Vec<PValue>,
    defaults: Vec<PValue>,
    stored: BTreeMap<u16, PValue>,
}

impl ParamStore {
    pub fn new(gains: &FirmwareGains) -> Self {
        let t = table();
        let mut defaults: Vec<PValue> = t
            .types
            .iter()
            .zip(&t.defaults)
            .map(|(&ty, &d)| PValue::from_f64(ty, d))
            .collect();
        for &p in P::ALL {
            let id = p.id() as usize;
            defaults[id] = PValue::from_f64(t.types[id], default_of(p, gains));
        }
        Self {
            values: defaults.clone(),
            defaults,
            stored: BTreeMap::new(),
        }
    }

    /// Value of `p` as f64 (the firmware's units).
    pub fn f(&self, p: P) -> f64 {
        self.values[p.id() as usize].as_f64()
    }

    /// Set `p` from firmware code (no reply, no update packet).
    pub fn set(&mut self, p: P, v: f64) {
        let id = p.id() as usize;
        self.values[id] = PValue::from_f64(table().types[id], v);
    }

    #[cfg(test)]
    pub fn value(&self, p: P) -> PValue {
        self.values[p.id() as usize]
    }

    /// The unsolicited MISC value update `[1, id, value]` for `p` (channel 3).
    pub fn value_update(&self, p: P) -> Vec<u8> {
        let mut out = vec![1];
        out.extend_from_slice(&p.id().to_le_bytes());
        out.extend(self.values[p.id() as usize].to_le());
        out
    }

    /// Handle a request on `channel`. Replies go to `out` as (channel, payload); the
    /// parameter that changed is returned so the firmware can react.
    pub fn handle(&mut self, channel: u8, data: &[u8], out: &mut Vec<(u8, Vec<u8>)>) -> Option<P> {
        let t = table();
        match channel {
            0 => {
                if let Some(reply) = toc::answer(data, &t.toc, t.crc, &[]) {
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
        let t = table();
        let &[lo, hi, ..] = data else { return None };
        let id = u16::from_le_bytes([lo, hi]) as usize;
        let Some(item) = t.toc.get(id) else {
            out.push((2, vec![lo, hi, ENOENT]));
            return None;
        };
        // Read-only: the firmware returns silently, without a reply.
        if item.type_byte & READ_ONLY != 0 {
            return None;
        }
        let ty = t.types[id];
        let value = data
            .get(2..2 + ty.size())
            .and_then(|b| PValue::from_le(ty, b))?;
        self.values[id] = value;
        // The firmware echoes the packet it received.
        out.push((2, data.to_vec()));
        t.p_at[id]
    }

    fn is_persistent(id: usize) -> bool {
        table()
            .toc
            .get(id)
            .is_some_and(|it| it.type_byte & EXTENDED != 0)
    }

    /// Channel 3 commands (`param_logic.c` paramSetByName, paramGetExtendedTypeV2,
    /// paramGetDefaultValueV2, paramPersistentStore/GetState/Clear and the deprecated
    /// v1 forms): `[cmd, id_lo, id_hi]` → `[cmd, id_lo, id_hi, status, ...]`.
    fn misc(&mut self, data: &[u8], out: &mut Vec<(u8, Vec<u8>)>) -> Option<P> {
        let t = table();
        let [cmd, lo, hi, ..] = *data else {
            if let [0, rest @ ..] = data {
                return self.set_by_name(rest, out);
            }
            return None;
        };
        if cmd == 0 {
            return self.set_by_name(&data[1..], out);
        }
        let id = u16::from_le_bytes([lo, hi]) as usize;
        let exists = id < self.values.len();
        let ro = exists && t.toc[id].type_byte & READ_ONLY != 0;
        let mut reply = vec![cmd, lo, hi];
        match cmd {
            // Get extended type: v1 [.., ext] (PARAM_NOT_FOUND if none), v2 [.., 0, ext].
            2 if exists && Self::is_persistent(id) => reply.push(EXT_PERSISTENT),
            2 => reply.push(PARAM_NOT_FOUND),
            7 if exists && Self::is_persistent(id) => reply.extend([0, EXT_PERSISTENT]),
            7 => reply.push(ENOENT),
            // Store the current value: 0 on success, ENOENT if absent or not persistent.
            3 => {
                if exists && Self::is_persistent(id) {
                    self.stored.insert(id as u16, self.values[id]);
                    reply.push(0);
                } else {
                    reply.push(ENOENT);
                }
            }
            // State: [.., stored?, default, (stored value)].
            4 if exists => {
                let stored = self.stored.get(&(id as u16));
                reply.push(if stored.is_some() {
                    PERSISTENT_STORED
                } else {
                    PERSISTENT_NOT_STORED
                });
                reply.extend(self.defaults[id].to_le());
                if let Some(v) = stored {
                    reply.extend(v.to_le());
                }
            }
            4 => reply.push(PARAM_NOT_FOUND),
            // Clear: the firmware reports success unless the storage delete fails.
            5 if exists => {
                self.stored.remove(&(id as u16));
                reply.push(0);
            }
            5 => reply.push(ENOENT),
            // Default value: v1 [.., value], v2 [.., 0, value]; none for read-only ones.
            6 if exists && !ro => reply.extend(self.defaults[id].to_le()),
            6 => reply.push(PARAM_NOT_FOUND),
            8 if exists && !ro => {
                reply.push(0);
                reply.extend(self.defaults[id].to_le());
            }
            8 => reply.push(ENOENT),
            _ => return None,
        }
        out.push((3, reply));
        None
    }

    fn set_by_name(&mut self, rest: &[u8], out: &mut Vec<(u8, Vec<u8>)>) -> Option<P> {
        let t = table();
        let mut parts = rest.splitn(3, |&b| b == 0);
        let (group, name, tail) = (parts.next()?, parts.next()?, parts.next()?);
        let mut reply = vec![0];
        reply.extend_from_slice(&rest[..group.len() + name.len() + 2]);
        let found = t
            .toc
            .iter()
            .position(|it| it.group.as_bytes() == group && it.name.as_bytes() == name);
        let (err, changed) = match found {
            None => (ENOENT, None),
            Some(id) if t.toc[id].type_byte & READ_ONLY != 0 => (EACCES, None),
            Some(id) => {
                let ty = t.types[id];
                match tail.split_first() {
                    Some((&code, v)) if code & 0x0F == ty as u8 && v.len() >= ty.size() => {
                        match PValue::from_le(ty, &v[..ty.size()]) {
                            Some(value) => {
                                self.values[id] = value;
                                (0, t.p_at[id])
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

    fn find(full: &str) -> u16 {
        let t = table();
        t.toc
            .iter()
            .position(|it| format!("{}.{}", it.group, it.name) == full)
            .unwrap_or_else(|| panic!("{full} not served")) as u16
    }

    #[test]
    fn table_parses_whole_and_is_consistent_with_the_acted_on_parameters() {
        let lines = TOC_TEXT
            .lines()
            .filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
            .count();
        let t = table();
        // Every data line parsed, every P found in the table (nothing appended).
        assert_eq!(t.toc.len(), lines, "a malformed or missing line");
        for (&p, &(group, name, ty, ro)) in P::ALL.iter().zip(P_NAMES) {
            let it = &t.toc[p.id() as usize];
            assert_eq!((it.group, it.name), (group, name));
            assert_eq!(t.types[p.id() as usize], ty, "{group}.{name}");
            assert_eq!(it.type_byte & READ_ONLY != 0, ro, "{group}.{name}");
            assert_eq!(t.p_at[p.id() as usize], Some(p));
        }
        toc::names_within_limit(&t.toc).expect("names fit");
        let mut names: Vec<String> = t
            .toc
            .iter()
            .map(|i| format!("{}.{}", i.group, i.name))
            .collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), t.toc.len(), "duplicate names");
        // A real Crazyflie 2.1 serves a few hundred parameters.
        assert!(t.toc.len() > 300, "{}", t.toc.len());
        let s = store();
        assert_eq!(s.value(P::FmStabRoll), PValue::U8(1));
        assert_eq!(s.value(P::FmStabYaw), PValue::U8(0));
        assert_eq!(s.value(P::PosThrustBase), PValue::U16(36000));
        assert_eq!(s.value(P::RateRollKp), PValue::F32(250.0));
        // The firmware's flags: read-only core u8 deck flags, persistent gains.
        assert_eq!(t.toc[P::DeckFlow2.id() as usize].type_byte, 0x68);
        assert_eq!(t.toc[P::RateRollKp.id() as usize].type_byte, 0x16);
        assert_eq!(s.values[find("deck.bcFlow2") as usize], PValue::U8(1));
        assert_eq!(s.values[find("deck.bcZRanger2") as usize], PValue::U8(0));
    }

    #[test]
    fn read_write_with_exact_sizes() {
        let mut s = store();
        let mut out = Vec::new();
        let id = P::PosZKp.id().to_le_bytes();
        s.handle(1, &id, &mut out);
        assert_eq!(
            out.pop(),
            Some((1, [&id[..], &[0], &2.0f32.to_le_bytes()].concat()))
        );
        let write = [&id[..], &3.5f32.to_le_bytes()].concat();
        assert_eq!(s.handle(2, &write, &mut out), Some(P::PosZKp));
        assert_eq!(out.pop(), Some((2, write)));
        assert_eq!(s.f(P::PosZKp), 3.5);
        // A parameter nothing acts on is stored and read back all the same.
        let led = find("led.bitmask").to_le_bytes();
        assert_eq!(s.handle(2, &[led[0], led[1], 0x85], &mut out), None);
        assert_eq!(out.pop(), Some((2, vec![led[0], led[1], 0x85])));
        s.handle(1, &led, &mut out);
        assert_eq!(out.pop(), Some((1, vec![led[0], led[1], 0, 0x85])));
        // Short write: ignored. Read-only: silent. Unknown id: ENOENT.
        assert_eq!(s.handle(2, &[id[0], id[1], 0], &mut out), None);
        let ro = P::DeckFlow2.id().to_le_bytes();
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
        let id = P::FmStabRoll.id().to_le_bytes();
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
        // Read-only parameters have no default value.
        let ro = P::DeckFlow2.id().to_le_bytes();
        s.handle(3, &[8, ro[0], ro[1]], &mut out);
        assert_eq!(out.pop(), Some((3, vec![8, ro[0], ro[1], ENOENT])));
    }

    #[test]
    fn persistent_store_get_state_and_clear() {
        let mut s = store();
        let mut out = Vec::new();
        let kp = P::RateRollKp.id().to_le_bytes();
        let not_persistent = P::FmStabRoll.id().to_le_bytes();
        // Extended type: persistent for the gain, none for the flight mode.
        s.handle(3, &[7, kp[0], kp[1]], &mut out);
        assert_eq!(out.pop(), Some((3, vec![7, kp[0], kp[1], 0, 1])));
        s.handle(3, &[7, not_persistent[0], not_persistent[1]], &mut out);
        assert_eq!(
            out.pop(),
            Some((3, vec![7, not_persistent[0], not_persistent[1], ENOENT]))
        );
        // Not stored yet: [4, id, 0, default].
        let default = 250.0f32.to_le_bytes();
        s.handle(3, &[4, kp[0], kp[1]], &mut out);
        assert_eq!(
            out.pop(),
            Some((3, [&[4, kp[0], kp[1], 0][..], &default].concat()))
        );
        // Write, store, then state carries default and stored value.
        s.handle(2, &[&kp[..], &300.0f32.to_le_bytes()].concat(), &mut out);
        s.handle(3, &[3, kp[0], kp[1]], &mut out);
        assert_eq!(out.pop(), Some((3, vec![3, kp[0], kp[1], 0])));
        s.handle(3, &[4, kp[0], kp[1]], &mut out);
        let stored = 300.0f32.to_le_bytes();
        assert_eq!(
            out.pop(),
            Some((3, [&[4, kp[0], kp[1], 1][..], &default, &stored].concat()))
        );
        // Storing a non-persistent parameter fails; clearing removes the stored value.
        s.handle(3, &[3, not_persistent[0], not_persistent[1]], &mut out);
        assert_eq!(
            out.pop(),
            Some((3, vec![3, not_persistent[0], not_persistent[1], ENOENT]))
        );
        s.handle(3, &[5, kp[0], kp[1]], &mut out);
        assert_eq!(out.pop(), Some((3, vec![5, kp[0], kp[1], 0])));
        s.handle(3, &[4, kp[0], kp[1]], &mut out);
        assert_eq!(out.pop().map(|(_, d)| d[3]), Some(PERSISTENT_NOT_STORED));
        // Unknown id.
        s.handle(3, &[4, 0xFF, 0x7F], &mut out);
        assert_eq!(out.pop(), Some((3, vec![4, 0xFF, 0x7F, PARAM_NOT_FOUND])));
    }
}
