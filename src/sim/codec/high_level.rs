//! High-level commander packets (port 8): take-off, land, go-to, stop and group mask, in
//! the wire layout of `crtp_commander_high_level.c` (heights and positions m, yaw rad,
//! durations s, velocities m/s).

use super::Rd;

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

pub(super) fn decode_high_level(data: &[u8]) -> Option<HlCommand> {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn takeoff_layout_matches_crazyflie_lib() {
        // take_off(0.5, None, 2.0, None): [7, group, h f32, yaw f32, use_current u8, dur f32]
        let mut d = vec![7u8, 0];
        d.extend_from_slice(&0.5f32.to_le_bytes());
        d.extend_from_slice(&0.0f32.to_le_bytes());
        d.push(1);
        d.extend_from_slice(&2.0f32.to_le_bytes());
        match decode_high_level(&d) {
            Some(command) => assert_eq!(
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
}
