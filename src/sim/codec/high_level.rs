//! High-level commander packets (port 8): take-off, land, go-to, stop, group mask and
//! trajectory define/start, in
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
    /// DEFINE_TRAJECTORY: trajectory `id` is `n_pieces` pieces at `offset` of the
    /// trajectory memory (`location` 1 = memory; `kind` 0 = poly4d, 1 = compressed).
    DefineTrajectory {
        id: u8,
        location: u8,
        kind: u8,
        offset: u32,
        n_pieces: u8,
    },
    /// START_TRAJECTORY (v1: no relative yaw) and START_TRAJECTORY_2.
    StartTrajectory {
        group: u8,
        relative_position: bool,
        relative_yaw: bool,
        reversed: bool,
        id: u8,
        timescale: f32,
    },
    /// Known commands this virtual firmware does not fly (spiral): the byte.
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
        5 => {
            let (group, relative, reversed, id) = (r.u8()?, b(r.u8()?), b(r.u8()?), r.u8()?);
            HlCommand::StartTrajectory {
                group,
                relative_position: relative,
                relative_yaw: false,
                reversed,
                id,
                timescale: r.f32()?,
            }
        }
        6 => HlCommand::DefineTrajectory {
            id: r.u8()?,
            location: r.u8()?,
            kind: r.u8()?,
            offset: r.u32()?,
            n_pieces: r.u8()?,
        },
        13 => {
            let (group, relative_position, relative_yaw, reversed, id) =
                (r.u8()?, b(r.u8()?), b(r.u8()?), b(r.u8()?), r.u8()?);
            HlCommand::StartTrajectory {
                group,
                relative_position,
                relative_yaw,
                reversed,
                id,
                timescale: r.f32()?,
            }
        }
        11 => HlCommand::Unsupported(cmd),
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

    #[test]
    fn trajectory_layouts_match_cflib() {
        // define_trajectory(1, 0, 10): '<BBBBIB' = [6, id, location 1, type 0, offset, n].
        let d = [6u8, 1, 1, 0, 0x10, 0, 0, 0, 10];
        assert_eq!(
            decode_high_level(&d),
            Some(HlCommand::DefineTrajectory {
                id: 1,
                location: 1,
                kind: 0,
                offset: 16,
                n_pieces: 10
            })
        );
        // start_trajectory(1, 1.0, relative_position=True, relative_yaw=True): '<BBBBBBf'.
        let mut s = vec![13u8, 0, 1, 1, 0, 1];
        s.extend_from_slice(&1.0f32.to_le_bytes());
        assert_eq!(
            decode_high_level(&s),
            Some(HlCommand::StartTrajectory {
                group: 0,
                relative_position: true,
                relative_yaw: true,
                reversed: false,
                id: 1,
                timescale: 1.0
            })
        );
        assert_eq!(decode_high_level(&s[..5]), None);
    }
}
