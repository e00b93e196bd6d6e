//! The legacy quadrotor mixer (`power_distribution_quadrotor.c`): collective thrust and the
//! PID cascade's int16 roll/pitch/yaw commands → four 16-bit motor commands. Motor layout
//! from its signs: M1 front-right, M2 back-right, M3 back-left, M4 front-left.

use super::pid::Control;

/// Legacy quadrotor mixer (`power_distribution_quadrotor.c`): M1 front-right, M2 back-right,
/// M3 back-left, M4 front-left. If a motor would exceed 65535 the excess is taken off all
/// four (attitude authority is kept); then each is clamped to 0 ..= 65535.
pub fn mix(c: &Control) -> [u16; 4] {
    let r = (c.roll / 2.0).trunc();
    let p = (c.pitch / 2.0).trunc();
    let y = c.yaw;
    let t = c.thrust;
    let mut m = [t - r + p + y, t - r - p - y, t + r - p + y, t + r + p - y];
    let max = m.iter().cloned().fold(f64::MIN, f64::max);
    if max > 65535.0 {
        let excess = max - 65535.0;
        for v in &mut m {
            *v -= excess;
        }
    }
    m.map(|v| v.clamp(0.0, 65535.0) as u16)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mixer_signs_follow_the_motor_layout() {
        // Positive roll command: left motors (M3, M4) up; positive pitch (nose up): front
        // motors (M1, M4) up; positive (negated) yaw: M1/M3 up.
        let base = Control {
            thrust: 30000.0,
            ..Control::default()
        };
        let m = mix(&Control {
            roll: 1000.0,
            ..base
        });
        assert!(m[2] > m[0] && m[3] > m[1]);
        let m = mix(&Control {
            pitch: 1000.0,
            ..base
        });
        assert!(m[0] > m[1] && m[3] > m[2]);
        let m = mix(&Control {
            yaw: 1000.0,
            ..base
        });
        assert!(m[0] > m[1] && m[2] > m[3]);
        let m = mix(&Control {
            thrust: 65000.0,
            roll: 4000.0,
            ..Control::default()
        });
        assert_eq!(m[2], 65535);
        assert_eq!(m[2] - m[0], 4000);
    }
}
