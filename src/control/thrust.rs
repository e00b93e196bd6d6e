//! Thrust maps: total thrust in newtons ↔ the firmware's 16-bit collective motor command
//! (the value legacy RPYT packets carry with `mode.z` disabled).
//!
//! - Linear (current stock firmware, battery compensated): per motor f = c/65535 · f_max,
//!   f_max = `VehicleParams::thrust_max_per_motor_n` (0.12 N for 2.1+ props).
//! - Quadratic (the older PWM map the seed used via D-FaLL; Förster, ETH 2015, as listed in
//!   our protocol reference §7): per motor f = a·c² + b·c + c₀ with a = 2.130295e-11,
//!   b = 1.032633e-6, c₀ = 5.484560e-4 N.
//!
//! Total thrust is four motors' worth (all motors get the same collective command).
//! Firmware facts applied at the boundary: a command below 1000 is treated as 0 (motors off)
//! and commands are capped at 60000 (`crtp_commander_rpyt.c`).

use super::config::ThrustMapKind;
use crate::vehicle::VehicleParams;

/// Full-scale 16-bit command.
pub const COMMAND_FULL_SCALE: f64 = 65535.0;
/// Commands below this are motors-off in the firmware.
pub const COMMAND_CUTOFF: u16 = 1000;
/// The firmware caps RPYT thrust here.
pub const COMMAND_CAP: u16 = 60000;

const FOERSTER_A: f64 = 2.130295e-11;
const FOERSTER_B: f64 = 1.032633e-6;
const FOERSTER_C0: f64 = 5.484560e-4;

/// A concrete newtons ↔ command map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ThrustMap {
    /// Total newtons per command unit (4 · f_max / 65535).
    Linear { newtons_per_unit: f64 },
    /// Förster's per-motor quadratic, four motors.
    Quadratic,
}

impl ThrustMap {
    /// The map of `kind` for `vehicle`.
    pub fn new(kind: ThrustMapKind, vehicle: &VehicleParams) -> Self {
        match kind {
            ThrustMapKind::Linear => Self::Linear {
                newtons_per_unit: 4.0 * vehicle.thrust_max_per_motor_n / COMMAND_FULL_SCALE,
            },
            ThrustMapKind::Quadratic => Self::Quadratic,
        }
    }

    /// Total thrust (N) at a (real-valued, unclamped) command; 0 for commands ≤ 0.
    pub fn newtons(&self, command: f64) -> f64 {
        if command.is_nan() || command <= 0.0 {
            return 0.0;
        }
        match *self {
            Self::Linear { newtons_per_unit } => newtons_per_unit * command,
            Self::Quadratic => {
                4.0 * (FOERSTER_A * command * command + FOERSTER_B * command + FOERSTER_C0)
            }
        }
    }

    /// Command (real-valued, unclamped) that gives `total_n` newtons; 0 for thrust ≤ what
    /// the map gives at command 0.
    pub fn command(&self, total_n: f64) -> f64 {
        if total_n.is_nan() || total_n <= 0.0 {
            return 0.0;
        }
        match *self {
            Self::Linear { newtons_per_unit } => total_n / newtons_per_unit,
            Self::Quadratic => {
                let f = total_n / 4.0 - FOERSTER_C0;
                if f <= 0.0 {
                    return 0.0;
                }
                // Positive root of a·c² + b·c − f = 0, written to avoid cancellation.
                2.0 * f / (FOERSTER_B + (FOERSTER_B * FOERSTER_B + 4.0 * FOERSTER_A * f).sqrt())
            }
        }
    }

    /// The 16-bit command to send for `total_n` newtons: rounded, clamped to 0…60000.
    pub fn to_u16(&self, total_n: f64) -> u16 {
        let c = self.command(total_n).round();
        if c.is_nan() {
            return 0;
        }
        c.clamp(0.0, f64::from(COMMAND_CAP)) as u16
    }

    /// Newtons the firmware produces for a received command (cut-off below 1000, cap 60000).
    pub fn from_u16(&self, command: u16) -> f64 {
        if command < COMMAND_CUTOFF {
            return 0.0;
        }
        self.newtons(f64::from(command.min(COMMAND_CAP)))
    }

    /// Local slope dF/dc at `total_n`, N per command unit (for linearising the map).
    pub fn slope_n_per_unit(&self, total_n: f64) -> f64 {
        match *self {
            Self::Linear { newtons_per_unit } => newtons_per_unit,
            Self::Quadratic => 4.0 * (2.0 * FOERSTER_A * self.command(total_n) + FOERSTER_B),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_map_matches_the_firmware_numbers() {
        let v = VehicleParams::default();
        let m = ThrustMap::new(ThrustMapKind::Linear, &v);
        // Hover of 29 g ≈ 38 800 (reference §6).
        let hover = m.to_u16(v.hover_thrust_n());
        assert!((38_700..=38_900).contains(&hover), "{hover}");
        assert!((m.from_u16(65535) - 4.0 * 0.12 * 60000.0 / 65535.0).abs() < 1e-12);
        assert_eq!(m.from_u16(999), 0.0);
        assert_eq!(m.to_u16(10.0), COMMAND_CAP);
        assert_eq!(m.to_u16(-1.0), 0);
        assert_eq!(m.to_u16(f64::NAN), 0);
    }

    #[test]
    fn quadratic_map_round_trips_and_matches_foerster_hover() {
        let m = ThrustMap::new(ThrustMapKind::Quadratic, &VehicleParams::default());
        // Reference §7: hover of 29 g ≈ PWM 38 200 with Förster's fit.
        let hover = m.to_u16(0.029 * 9.81);
        assert!((38_000..=38_400).contains(&hover), "{hover}");
        for c in [1000.0, 20_000.0, 38_000.0, 60_000.0] {
            assert!((m.command(m.newtons(c)) - c).abs() < 1e-6);
        }
        let f = m.newtons(30_000.0);
        let numeric = (m.newtons(30_000.5) - m.newtons(29_999.5)) / 1.0;
        assert!((m.slope_n_per_unit(f) - numeric).abs() < 1e-12);
    }
}
