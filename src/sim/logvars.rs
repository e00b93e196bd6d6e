//! The log variables the virtual firmware serves (its log TOC) and how each is read from the
//! firmware's [`Telemetry`] snapshot, converted to the firmware's units at this boundary:
//! degrees, the legacy inverted pitch of `stateEstimate.pitch`, mm for `stateEstimateZ` and
//! `range.zrange`, g for accelerations, 16-bit motor commands.
//!
//! The TOC is `toc_logs.txt` (the firmware's names, types and order); the table below names
//! the variables the simulator computes, every other one logs 0.

use std::sync::OnceLock;

use super::codec::compress_quaternion;
use super::toc::TocItem;

/// Log value types (TOC type byte = code).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LType {
    U8 = 1,
    U16 = 2,
    U32 = 3,
    I8 = 4,
    I16 = 5,
    I32 = 6,
    F32 = 7,
    F16 = 8,
}

impl LType {
    /// From a TOC/fetch type code (low nibble), if valid.
    pub fn from_code(code: u8) -> Option<Self> {
        Some(match code {
            1 => Self::U8,
            2 => Self::U16,
            3 => Self::U32,
            4 => Self::I8,
            5 => Self::I16,
            6 => Self::I32,
            7 => Self::F32,
            8 => Self::F16,
            _ => return None,
        })
    }

    /// Bytes on the wire.
    pub fn size(self) -> usize {
        match self {
            Self::U8 | Self::I8 => 1,
            Self::U16 | Self::I16 | Self::F16 => 2,
            Self::U32 | Self::I32 | Self::F32 => 4,
        }
    }

    /// Append `v` in this type (integers rounded and saturated, as a C cast of a clamped
    /// value; floats narrowed).
    pub fn encode(self, v: f64, out: &mut Vec<u8>) {
        let int = |lo: f64, hi: f64| {
            if v.is_finite() {
                v.round().clamp(lo, hi) as i64
            } else {
                0
            }
        };
        match self {
            Self::U8 => out.push(int(0.0, 255.0) as u8),
            Self::I8 => out.push(int(-128.0, 127.0) as i8 as u8),
            Self::U16 => out.extend_from_slice(&(int(0.0, 65535.0) as u16).to_le_bytes()),
            Self::I16 => out.extend_from_slice(&(int(-32768.0, 32767.0) as i16).to_le_bytes()),
            Self::U32 => out.extend_from_slice(&(int(0.0, u32::MAX as f64) as u32).to_le_bytes()),
            Self::I32 => {
                out.extend_from_slice(&(int(i32::MIN as f64, i32::MAX as f64) as i32).to_le_bytes())
            }
            Self::F32 => out.extend_from_slice(&(v as f32).to_le_bytes()),
            Self::F16 => out.extend_from_slice(&f32_to_f16_bits(v as f32).to_le_bytes()),
        }
    }
}

/// IEEE 754 half-precision bits of `x` (round to nearest, subnormals flushed to zero).
pub fn f32_to_f16_bits(x: f32) -> u16 {
    let bits = x.to_bits();
    let sign = ((bits >> 16) & 0x8000) as u16;
    let exp = ((bits >> 23) & 0xFF) as i32;
    let mant = bits & 0x7F_FFFF;
    if exp == 0xFF {
        return sign | 0x7C00 | if mant != 0 { 0x200 } else { 0 };
    }
    let e = exp - 127 + 15;
    if e >= 0x1F {
        return sign | 0x7C00;
    }
    if e <= 0 {
        return sign;
    }
    let rounded = (e as u32) << 10 | (mant + 0x1000) >> 13;
    sign | rounded.min(0x7C00) as u16
}

/// Everything the firmware can log, refreshed every 1 ms tick. Estimator-frame quantities
/// in SI with the right-handed (true) angle convention; conversions happen in [`value`].
#[derive(Clone, Debug, Default)]
pub struct Telemetry {
    pub est_pos_m: [f64; 3],
    pub est_vel_mps: [f64; 3],
    /// World-frame acceleration without gravity, g.
    pub est_acc_g: [f64; 3],
    /// Roll, pitch (right-handed: positive = nose down), yaw, rad.
    pub est_rpy_rad: [f64; 3],
    /// Estimated attitude quaternion (x, y, z, w).
    pub est_quat: [f64; 4],
    /// Body-frame velocity (Kalman PX, PY, PZ), m/s.
    pub est_body_vel_mps: [f64; 3],
    /// Kalman variances X, Y, Z, PX, PY, PZ, D0, D1, D2.
    pub kalman_var: [f64; 9],
    pub gyro_dps: [f64; 3],
    pub acc_g: [f64; 3],
    pub zrange_mm: f64,
    pub flow_dx: f64,
    pub flow_dy: f64,
    pub flow_squal: f64,
    pub motor_cmd: [f64; 4],
    /// Controller thrust (16-bit units) and roll/pitch/yaw commands.
    pub cmd: [f64; 4],
    pub actuator_thrust: f64,
    /// Attitude setpoint of the PID cascade, deg (firmware/legacy pitch).
    pub att_desired_deg: [f64; 3],
    pub rate_desired_dps: [f64; 3],
    /// Position-loop targets (body-yaw frame for x/y, as the firmware logs them).
    pub pos_target: [f64; 3],
    pub vel_target: [f64; 3],
    pub vbat_v: f64,
    pub pm_state: f64,
    pub battery_level_pct: f64,
    pub supervisor_info: u16,
    pub can_fly: bool,
    pub is_flying: bool,
    pub is_tumbled: bool,
    pub rssi: f64,
    pub radio_connected: bool,
    pub lighthouse: LighthouseLogs,
    /// The last external position / pose received (`locSrv.x..z`, `qx..qw`).
    pub ext_pose: [f64; 7],
}

/// The Lighthouse system's log values (bitfields: lowest bit = base station channel 1).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LighthouseLogs {
    /// `lighthouse.status`: 0 nothing received, 1 received but geometry or calibration
    /// missing, 2 data sent to the estimator.
    pub status: u8,
    /// `lighthouse.bsReceive`.
    pub received: u16,
    /// `lighthouse.bsActive`: received, with geometry and calibration.
    pub active: u16,
    /// `lighthouse.bsGeoVal`.
    pub geometry_valid: u16,
    /// `lighthouse.bsCalVal`.
    pub calibration_valid: u16,
}

/// The whole log TOC: `group.name type` per line, firmware order.
const TOC_TEXT: &str = include_str!("toc_logs.txt");

macro_rules! log_table {
    ($($var:ident = $group:literal . $name:literal : $ty:ident),* $(,)?) => {
        /// A log variable the simulator computes (the TOC serves many more, see
        /// `toc_logs.txt`; those log 0). Its TOC id is [`L::id`].
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        pub enum L { $($var),* }

        impl L {
            /// Every computed variable.
            pub const ALL: &'static [L] = &[$(L::$var),*];
        }

        /// Name and type of each [`L`], in enum order (checked against the TOC table; a
        /// name missing from the table is appended to the TOC with this type).
        const L_NAMES: &[(&str, &str, LType)] = &[$(($group, $name, LType::$ty)),*];
    };
}

/// The parsed log TOC, by TOC id.
#[derive(Debug)]
pub struct LogTable {
    pub toc: Vec<TocItem>,
    pub types: Vec<LType>,
    /// The computed variable at each TOC id, if any.
    pub var_at: Vec<Option<L>>,
    #[cfg_attr(not(test), allow(dead_code))]
    id_of: Vec<u16>,
}

fn ltype(word: &str) -> Option<LType> {
    Some(match word {
        "u8" => LType::U8,
        "u16" => LType::U16,
        "u32" => LType::U32,
        "i8" => LType::I8,
        "i16" => LType::I16,
        "i32" => LType::I32,
        "f32" => LType::F32,
        "f16" => LType::F16,
        _ => return None,
    })
}

fn parse_line(line: &'static str) -> Option<(&'static str, &'static str, LType)> {
    let line = line.trim();
    if line.is_empty() || line.starts_with('#') {
        return None;
    }
    let mut w = line.split_whitespace();
    let (group, name) = w.next()?.split_once('.')?;
    Some((group, name, ltype(w.next()?)?))
}

/// The log TOC (parsed once).
pub fn table() -> &'static LogTable {
    static TABLE: OnceLock<LogTable> = OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = LogTable {
            toc: Vec::new(),
            types: Vec::new(),
            var_at: Vec::new(),
            id_of: Vec::new(),
        };
        for (group, name, ty) in TOC_TEXT.lines().filter_map(parse_line) {
            t.toc.push(TocItem {
                group,
                name,
                type_byte: ty as u8,
            });
            t.types.push(ty);
            t.var_at.push(None);
        }
        for (i, &(group, name, ty)) in L_NAMES.iter().enumerate() {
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
                        type_byte: ty as u8,
                    });
                    t.types.push(ty);
                    t.var_at.push(None);
                    t.toc.len() - 1
                }
            };
            t.id_of.push(id as u16);
            t.var_at[id] = Some(L::ALL[i]);
        }
        t
    })
}

impl L {
    /// This variable's TOC id.
    #[cfg(test)]
    pub fn id(self) -> u16 {
        table().id_of[self as usize]
    }
}

/// The value of the variable with TOC id `id` (0 for the ones not modelled).
pub fn value_of_id(id: u16, t: &Telemetry) -> f64 {
    match table().var_at.get(id as usize) {
        Some(Some(var)) => value(*var, t),
        _ => 0.0,
    }
}

log_table! {
    SeX = "stateEstimate"."x": F32, SeY = "stateEstimate"."y": F32, SeZ = "stateEstimate"."z": F32,
    SeVx = "stateEstimate"."vx": F32, SeVy = "stateEstimate"."vy": F32, SeVz = "stateEstimate"."vz": F32,
    SeAx = "stateEstimate"."ax": F32, SeAy = "stateEstimate"."ay": F32, SeAz = "stateEstimate"."az": F32,
    SeRoll = "stateEstimate"."roll": F32, SePitch = "stateEstimate"."pitch": F32,
    SeYaw = "stateEstimate"."yaw": F32,
    SeQx = "stateEstimate"."qx": F32, SeQy = "stateEstimate"."qy": F32,
    SeQz = "stateEstimate"."qz": F32, SeQw = "stateEstimate"."qw": F32,
    SzX = "stateEstimateZ"."x": I16, SzY = "stateEstimateZ"."y": I16, SzZ = "stateEstimateZ"."z": I16,
    SzVx = "stateEstimateZ"."vx": I16, SzVy = "stateEstimateZ"."vy": I16,
    SzVz = "stateEstimateZ"."vz": I16,
    SzAx = "stateEstimateZ"."ax": I16, SzAy = "stateEstimateZ"."ay": I16,
    SzAz = "stateEstimateZ"."az": I16,
    SzQuat = "stateEstimateZ"."quat": U32,
    SzRateRoll = "stateEstimateZ"."rateRoll": I16, SzRatePitch = "stateEstimateZ"."ratePitch": I16,
    SzRateYaw = "stateEstimateZ"."rateYaw": I16,
    KStateX = "kalman"."stateX": F32, KStateY = "kalman"."stateY": F32,
    KStateZ = "kalman"."stateZ": F32,
    KStatePx = "kalman"."statePX": F32, KStatePy = "kalman"."statePY": F32,
    KStatePz = "kalman"."statePZ": F32,
    KStateD0 = "kalman"."stateD0": F32, KStateD1 = "kalman"."stateD1": F32,
    KStateD2 = "kalman"."stateD2": F32,
    KVarX = "kalman"."varX": F32, KVarY = "kalman"."varY": F32, KVarZ = "kalman"."varZ": F32,
    KVarPx = "kalman"."varPX": F32, KVarPy = "kalman"."varPY": F32, KVarPz = "kalman"."varPZ": F32,
    KVarD0 = "kalman"."varD0": F32, KVarD1 = "kalman"."varD1": F32, KVarD2 = "kalman"."varD2": F32,
    KQ0 = "kalman"."q0": F32, KQ1 = "kalman"."q1": F32, KQ2 = "kalman"."q2": F32,
    KQ3 = "kalman"."q3": F32,
    PmVbat = "pm"."vbat": F32, PmVbatMv = "pm"."vbatMV": U16, PmState = "pm"."state": I8,
    PmLevel = "pm"."batteryLevel": U8,
    SupInfo = "supervisor"."info": U16,
    RangeZ = "range"."zrange": U16,
    StabRoll = "stabilizer"."roll": F32, StabPitch = "stabilizer"."pitch": F32,
    StabYaw = "stabilizer"."yaw": F32, StabThrust = "stabilizer"."thrust": F32,
    GyroX = "gyro"."x": F32, GyroY = "gyro"."y": F32, GyroZ = "gyro"."z": F32,
    AccX = "acc"."x": F32, AccY = "acc"."y": F32, AccZ = "acc"."z": F32,
    // `motors.c` logs m1..m4 as LOG_UINT16 (the PWM ratio).
    M1 = "motor"."m1": U16, M2 = "motor"."m2": U16, M3 = "motor"."m3": U16, M4 = "motor"."m4": U16,
    CmdThrust = "controller"."cmd_thrust": F32, CmdRoll = "controller"."cmd_roll": F32,
    CmdPitch = "controller"."cmd_pitch": F32, CmdYaw = "controller"."cmd_yaw": F32,
    CtlActThrust = "controller"."actuatorThrust": F32,
    CtlRoll = "controller"."roll": F32, CtlPitch = "controller"."pitch": F32,
    CtlYaw = "controller"."yaw": F32,
    CtlRollRate = "controller"."rollRate": F32, CtlPitchRate = "controller"."pitchRate": F32,
    CtlYawRate = "controller"."yawRate": F32,
    PosTargetX = "posCtl"."targetX": F32, PosTargetY = "posCtl"."targetY": F32,
    PosTargetZ = "posCtl"."targetZ": F32,
    PosTargetVx = "posCtl"."targetVX": F32, PosTargetVy = "posCtl"."targetVY": F32,
    PosTargetVz = "posCtl"."targetVZ": F32,
    RadioRssi = "radio"."rssi": U8, RadioConnected = "radio"."isConnected": U8,
    MotionDx = "motion"."deltaX": I16, MotionDy = "motion"."deltaY": I16,
    MotionSqual = "motion"."squal": U8,
    SysCanFly = "sys"."canfly": U8, SysIsFlying = "sys"."isFlying": U8,
    SysIsTumbled = "sys"."isTumbled": U8,
    LhStatus = "lighthouse"."status": U8, LhReceive = "lighthouse"."bsReceive": U16,
    LhActive = "lighthouse"."bsActive": U16, LhGeoVal = "lighthouse"."bsGeoVal": U16,
    LhCalVal = "lighthouse"."bsCalVal": U16, LhCalCon = "lighthouse"."bsCalCon": U16,
    LocX = "locSrv"."x": F32, LocY = "locSrv"."y": F32, LocZ = "locSrv"."z": F32,
    LocQx = "locSrv"."qx": F32, LocQy = "locSrv"."qy": F32, LocQz = "locSrv"."qz": F32,
    LocQw = "locSrv"."qw": F32,
}

const G_MPS2: f64 = 9.81;

/// The value of `var` in its firmware units.
pub fn value(var: L, t: &Telemetry) -> f64 {
    let deg = f64::to_degrees;
    let mm = |m: f64| m * 1000.0;
    let b = |x: bool| if x { 1.0 } else { 0.0 };
    match var {
        L::SeX => t.est_pos_m[0],
        L::SeY => t.est_pos_m[1],
        L::SeZ => t.est_pos_m[2],
        L::SeVx => t.est_vel_mps[0],
        L::SeVy => t.est_vel_mps[1],
        L::SeVz => t.est_vel_mps[2],
        L::SeAx => t.est_acc_g[0],
        L::SeAy => t.est_acc_g[1],
        L::SeAz => t.est_acc_g[2],
        L::SeRoll => deg(t.est_rpy_rad[0]),
        // Legacy convention: the firmware's pitch is the negated right-handed pitch.
        L::SePitch => -deg(t.est_rpy_rad[1]),
        L::SeYaw => deg(t.est_rpy_rad[2]),
        L::SeQx | L::KQ1 => t.est_quat[0],
        L::SeQy | L::KQ2 => t.est_quat[1],
        L::SeQz | L::KQ3 => t.est_quat[2],
        L::SeQw | L::KQ0 => t.est_quat[3],
        L::SzX => mm(t.est_pos_m[0]),
        L::SzY => mm(t.est_pos_m[1]),
        L::SzZ => mm(t.est_pos_m[2]),
        L::SzVx => mm(t.est_vel_mps[0]),
        L::SzVy => mm(t.est_vel_mps[1]),
        L::SzVz => mm(t.est_vel_mps[2]),
        // mm/s²; z includes gravity (firmware: (acc.z + 1) g).
        L::SzAx => t.est_acc_g[0] * G_MPS2 * 1000.0,
        L::SzAy => t.est_acc_g[1] * G_MPS2 * 1000.0,
        L::SzAz => (t.est_acc_g[2] + 1.0) * G_MPS2 * 1000.0,
        L::SzQuat => compress_quaternion(t.est_quat) as f64,
        // milliradian/s from the gyro; pitch rate with the legacy sign.
        L::SzRateRoll => t.gyro_dps[0].to_radians() * 1000.0,
        L::SzRatePitch => -t.gyro_dps[1].to_radians() * 1000.0,
        L::SzRateYaw => t.gyro_dps[2].to_radians() * 1000.0,
        L::KStateX => t.est_pos_m[0],
        L::KStateY => t.est_pos_m[1],
        L::KStateZ => t.est_pos_m[2],
        L::KStatePx => t.est_body_vel_mps[0],
        L::KStatePy => t.est_body_vel_mps[1],
        L::KStatePz => t.est_body_vel_mps[2],
        // The Kalman filter folds the attitude error into the quaternion every update.
        L::KStateD0 | L::KStateD1 | L::KStateD2 => 0.0,
        L::KVarX => t.kalman_var[0],
        L::KVarY => t.kalman_var[1],
        L::KVarZ => t.kalman_var[2],
        L::KVarPx => t.kalman_var[3],
        L::KVarPy => t.kalman_var[4],
        L::KVarPz => t.kalman_var[5],
        L::KVarD0 => t.kalman_var[6],
        L::KVarD1 => t.kalman_var[7],
        L::KVarD2 => t.kalman_var[8],
        L::PmVbat => t.vbat_v,
        L::PmVbatMv => t.vbat_v * 1000.0,
        L::PmState => t.pm_state,
        L::PmLevel => t.battery_level_pct,
        L::SupInfo => t.supervisor_info as f64,
        L::RangeZ => t.zrange_mm,
        L::StabRoll => deg(t.est_rpy_rad[0]),
        L::StabPitch => -deg(t.est_rpy_rad[1]),
        L::StabYaw => deg(t.est_rpy_rad[2]),
        L::StabThrust => t.cmd[0],
        L::GyroX => t.gyro_dps[0],
        L::GyroY => t.gyro_dps[1],
        L::GyroZ => t.gyro_dps[2],
        L::AccX => t.acc_g[0],
        L::AccY => t.acc_g[1],
        L::AccZ => t.acc_g[2],
        L::M1 => t.motor_cmd[0],
        L::M2 => t.motor_cmd[1],
        L::M3 => t.motor_cmd[2],
        L::M4 => t.motor_cmd[3],
        L::CmdThrust => t.cmd[0],
        L::CmdRoll => t.cmd[1],
        L::CmdPitch => t.cmd[2],
        L::CmdYaw => t.cmd[3],
        L::CtlActThrust => t.actuator_thrust,
        L::CtlRoll => t.att_desired_deg[0],
        L::CtlPitch => t.att_desired_deg[1],
        L::CtlYaw => t.att_desired_deg[2],
        L::CtlRollRate => t.rate_desired_dps[0],
        L::CtlPitchRate => t.rate_desired_dps[1],
        L::CtlYawRate => t.rate_desired_dps[2],
        L::PosTargetX => t.pos_target[0],
        L::PosTargetY => t.pos_target[1],
        L::PosTargetZ => t.pos_target[2],
        L::PosTargetVx => t.vel_target[0],
        L::PosTargetVy => t.vel_target[1],
        L::PosTargetVz => t.vel_target[2],
        L::RadioRssi => t.rssi,
        L::RadioConnected => b(t.radio_connected),
        L::MotionDx => t.flow_dx,
        L::MotionDy => t.flow_dy,
        L::MotionSqual => t.flow_squal,
        L::SysCanFly => b(t.can_fly),
        L::SysIsFlying => b(t.is_flying),
        L::SysIsTumbled => b(t.is_tumbled),
        L::LhStatus => t.lighthouse.status as f64,
        L::LhReceive => t.lighthouse.received as f64,
        L::LhActive => t.lighthouse.active as f64,
        L::LhGeoVal => t.lighthouse.geometry_valid as f64,
        L::LhCalVal => t.lighthouse.calibration_valid as f64,
        // Confirmed over the air: the calibration the base stations broadcast matches.
        L::LhCalCon => t.lighthouse.calibration_valid as f64,
        L::LocX => t.ext_pose[0],
        L::LocY => t.ext_pose[1],
        L::LocZ => t.ext_pose[2],
        L::LocQx => t.ext_pose[3],
        L::LocQy => t.ext_pose[4],
        L::LocQz => t.ext_pose[5],
        L::LocQw => t.ext_pose[6],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_is_consistent_and_within_firmware_limits() {
        let lines = TOC_TEXT
            .lines()
            .filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
            .count();
        let t = table();
        assert_eq!(t.toc.len(), lines, "a malformed or missing line");
        for (&v, &(group, name, ty)) in L::ALL.iter().zip(L_NAMES) {
            let id = v.id() as usize;
            assert_eq!((t.toc[id].group, t.toc[id].name), (group, name));
            assert_eq!(t.types[id], ty, "{group}.{name}: firmware type");
        }
        super::super::toc::names_within_limit(&t.toc).expect("names fit");
        let mut names: Vec<String> = t
            .toc
            .iter()
            .map(|t| format!("{}.{}", t.group, t.name))
            .collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), t.toc.len(), "duplicate log names");
        assert!(t.toc.len() > 300, "{}", t.toc.len());
        assert_eq!(t.types[L::M1.id() as usize], LType::U16);
    }

    #[test]
    fn units_and_signs_at_the_boundary() {
        let t = Telemetry {
            est_pos_m: [1.234, 0.0, 0.5],
            est_rpy_rad: [0.1, 0.2, -0.3],
            est_acc_g: [0.0, 0.0, 0.0],
            gyro_dps: [10.0, 20.0, 30.0],
            ..Telemetry::default()
        };
        assert!((value(L::SePitch, &t) + 0.2f64.to_degrees()).abs() < 1e-12);
        assert!((value(L::SeRoll, &t) - 0.1f64.to_degrees()).abs() < 1e-12);
        assert!((value(L::SzX, &t) - 1234.0).abs() < 1e-9);
        assert!((value(L::SzAz, &t) - 9810.0).abs() < 1e-9);
        assert!((value(L::SzRatePitch, &t) + 20f64.to_radians() * 1000.0).abs() < 1e-9);
    }

    #[test]
    fn encodes_with_saturation_and_half_floats() {
        let mut out = Vec::new();
        LType::I16.encode(1e9, &mut out);
        LType::U8.encode(-3.0, &mut out);
        LType::F16.encode(1.5, &mut out);
        LType::F16.encode(-2.0, &mut out);
        assert_eq!(out, [0xFF, 0x7F, 0, 0x00, 0x3E, 0x00, 0xC0]);
        assert_eq!(f32_to_f16_bits(65504.0), 0x7BFF);
        assert_eq!(f32_to_f16_bits(1e6), 0x7C00);
    }
}
