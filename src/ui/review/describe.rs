//! A logged setpoint in words with units, for the fleet table's command column: the SI
//! values the console meant (m, m/s, rad, rad/s, N), not the firmware's wire units.

use crate::record::types::SetpointCommand;

fn n(v: f64) -> String {
    if v.is_finite() {
        // Never print a negative zero.
        let v = if v.abs() < 0.005 { 0.0 } else { v };
        format!("{v:.2}")
    } else {
        "?".into()
    }
}

/// `v (0.21, -0.10, 0.00) m/s`, `hover v (0.20, 0.00) m/s z 0.50 m`, `pos (…) m ψ 0.00 rad`,
/// `rates (0.10, -0.20, 0.00) rad/s T 0.31 N`, `stop`. A non-zero yaw rate is appended.
pub fn command(c: &SetpointCommand) -> String {
    let yaw_rate = |r: f64| {
        if r.is_finite() && r.abs() < 0.005 {
            String::new()
        } else {
            format!(" ψ̇ {} rad/s", n(r))
        }
    };
    match c {
        SetpointCommand::VelocityWorld {
            vx_mps,
            vy_mps,
            vz_mps,
            yaw_rate_rad_s,
            ..
        } => format!(
            "v ({}, {}, {}) m/s{}",
            n(*vx_mps),
            n(*vy_mps),
            n(*vz_mps),
            yaw_rate(*yaw_rate_rad_s)
        ),
        SetpointCommand::Hover {
            vx_mps,
            vy_mps,
            yaw_rate_rad_s,
            z_m,
            ..
        } => format!(
            "hover v ({}, {}) m/s z {} m{}",
            n(*vx_mps),
            n(*vy_mps),
            n(*z_m),
            yaw_rate(*yaw_rate_rad_s)
        ),
        SetpointCommand::Position {
            position_m,
            yaw_rad,
            ..
        } => format!(
            "pos ({}, {}, {}) m ψ {} rad",
            n(position_m.x),
            n(position_m.y),
            n(position_m.z),
            n(*yaw_rad)
        ),
        SetpointCommand::Rates {
            roll_rate_rad_s,
            pitch_rate_rad_s,
            yaw_rate_rad_s,
            thrust_n,
            ..
        } => format!(
            "rates ({}, {}, {}) rad/s T {} N",
            n(*roll_rate_rad_s),
            n(*pitch_rate_rad_s),
            n(*yaw_rate_rad_s),
            n(*thrust_n)
        ),
        SetpointCommand::Stop => "stop (motors off)".into(),
    }
}

/// A firmware log variable's value for the fleet panel: integers as they are, others to four
/// significant digits ("3.921", "0.0123"); "—" for a value the log could not carry.
pub fn log_value(v: f64) -> String {
    if !v.is_finite() {
        "—".to_string()
    } else if v.fract() == 0.0 && v.abs() < 1e9 {
        format!("{v:.0}")
    } else {
        let digits = (3 - v.abs().log10().floor() as i32).clamp(0, 6) as usize;
        format!("{v:.digits$}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::foxglove::Vector3;

    #[test]
    fn commands_read_in_si_units() {
        let v = SetpointCommand::VelocityWorld {
            vx_mps: 0.214,
            vy_mps: -0.1,
            vz_mps: -0.001,
            yaw_rate_rad_s: 0.0,
            wire: Default::default(),
        };
        assert_eq!(command(&v), "v (0.21, -0.10, 0.00) m/s");
        let h = SetpointCommand::Hover {
            vx_mps: 0.2,
            vy_mps: 0.0,
            yaw_rate_rad_s: 0.5,
            z_m: 0.5,
            wire: Default::default(),
        };
        assert_eq!(
            command(&h),
            "hover v (0.20, 0.00) m/s z 0.50 m ψ̇ 0.50 rad/s"
        );
        let p = SetpointCommand::Position {
            position_m: Vector3::new(1.0, f64::NAN, 0.5),
            yaw_rad: 0.0,
            wire: Default::default(),
        };
        assert_eq!(command(&p), "pos (1.00, ?, 0.50) m ψ 0.00 rad");
        let r = SetpointCommand::Rates {
            roll_rate_rad_s: 0.1,
            pitch_rate_rad_s: -0.2,
            yaw_rate_rad_s: 0.0,
            thrust_n: 0.31,
            wire: Default::default(),
        };
        assert_eq!(command(&r), "rates (0.10, -0.20, 0.00) rad/s T 0.31 N");
        assert_eq!(command(&SetpointCommand::Stop), "stop (motors off)");
    }
}
