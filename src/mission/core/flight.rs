//! One drone's flight state machine: connecting is the bring-up's business; from the floor
//! on, a drone goes idle → (preparing, off-board) → taking off → flying → landing → landed,
//! or is handed to the firmware's high-level `land` when its landing cannot be confirmed,
//! and ends `unconfirmed` if even that cannot be confirmed; an emergency stop or a lost link
//! ends it `stopped`. A drone whose supervisor reports a crash (tumbled in flight, motors cut
//! by the firmware: `supervisor.c`) is `crashed` where it fell; once it is put upright and
//! recovered (the crash-recovery action) and its estimator reset, it is idle again and can
//! take off.
//!
//! Plain code: the inputs are mission time, the drone's latest *fresh* estimate (height and
//! vertical speed) and the profile's rules; the output is the height reference to fly this
//! tick and what changed ([`FlightChange`]). The runner does the sending.
//!
//! A landing is a landing: the motors go off only when fresh telemetry says the drone is
//! down — height below `landed_z_m` and vertical speed within `landed_speed_mps`, held for
//! `landed_confirm_s`. A drone that cannot be confirmed down `land_confirm_timeout_s` after
//! its descent ramp ended (stale telemetry, a slow descent) is handed to the firmware's
//! high-level commander (`land`, which flies and finishes on board even if the link then
//! fails: `crtp_commander_high_level.c`, the planner's landing ends in idle = motors off).
//!
//! Units: m, m/s, s (mission time since the run's start).

use crate::profile::FailsafeConfig;

/// After the take-off ramp, settle this long before counting as flying, s.
pub const TAKEOFF_SETTLE_S: f64 = 1.0;

/// Where a drone is in its flight.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DroneFlight {
    /// On the floor, motors off.
    Idle,
    /// Off-board: switching the firmware to rate mode before take-off.
    Preparing,
    /// Climbing from `from_z_m` (at mission time `t0_s`).
    TakingOff {
        t0_s: f64,
        from_z_m: f64,
    },
    Flying,
    /// Descending on the host's ramp from `from_z_m` (since `t0_s`; a `t0_s` still to come:
    /// holding the height until then, the swarm's stop before a landing, [`Self::land_after`]).
    Landing {
        t0_s: f64,
        from_z_m: f64,
        touchdown: Touchdown,
    },
    /// Handed to the firmware's high-level `land` at `t0_s`; its descent should be over by
    /// `until_s`. The host sends no setpoints (they would preempt the firmware's).
    FirmwareLanding {
        t0_s: f64,
        until_s: f64,
        touchdown: Touchdown,
    },
    /// Down (confirmed by telemetry), motors off.
    Landed,
    /// Handed to the firmware's landing, but never confirmed down: not counted as landed.
    Unconfirmed,
    /// Emergency-stopped (motors cut, firmware locked), or lost in flight.
    Stopped,
    /// The supervisor cut the motors after a tumble; last seen flying at `at_m` (x, y).
    Crashed {
        at_m: [f64; 2],
    },
}

/// What the touchdown detector has seen of one landing.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Touchdown {
    /// Since when fresh samples say "down" without a break, s.
    pub down_since_s: Option<f64>,
    /// Fastest descent seen in the last part of the descent (below `2·landed_z_m`), m/s.
    pub speed_mps: Option<f64>,
}

/// The drone's latest fresh estimate (telemetry no older than the stale limit).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fresh {
    pub z_m: f64,
    pub vz_mps: f64,
}

/// The timing and touchdown rules of a flight.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlightRules {
    pub height_m: f64,
    pub takeoff_s: f64,
    pub land_s: f64,
    pub landed_z_m: f64,
    pub landed_speed_mps: f64,
    pub landed_confirm_s: f64,
    pub land_confirm_timeout_s: f64,
    pub firmware_land_speed_mps: f64,
}

impl FlightRules {
    pub fn new(flight: &crate::profile::FlightConfig, fs: &FailsafeConfig) -> Self {
        Self {
            height_m: flight.height_m,
            takeoff_s: flight.takeoff_s,
            land_s: flight.land_s,
            landed_z_m: fs.landed_z_m,
            landed_speed_mps: fs.landed_speed_mps,
            landed_confirm_s: fs.landed_confirm_s,
            land_confirm_timeout_s: fs.land_confirm_timeout_s,
            firmware_land_speed_mps: fs.firmware_land_speed_mps,
        }
    }

    /// Duration of the host's descent ramp from `from_z_m`, s.
    pub fn ramp_s(&self, from_z_m: f64) -> f64 {
        self.land_s * (from_z_m / self.height_m).clamp(0.3, 2.0)
    }
}

/// What a tick changed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FlightChange {
    /// Take-off done: now flying.
    Airborne,
    /// Confirmed down on the host's landing: cut the motors. `speed_mps`: touchdown speed.
    Touchdown { speed_mps: Option<f64> },
    /// Not confirmed down in time: hand the drone to the firmware's high-level `land` from
    /// about `from_z_m`, over `duration_s`.
    HandToFirmware { from_z_m: f64, duration_s: f64 },
    /// The firmware's landing is confirmed down.
    FirmwareTouchdown { speed_mps: Option<f64> },
    /// The firmware's landing should be over and the drone was never confirmed down.
    Unconfirmed,
}

/// What to fly this tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlightStep {
    /// Height reference, m; `None`: send nothing (on the floor, or the firmware flies).
    pub z_ref_m: Option<f64>,
    pub change: Option<FlightChange>,
}

impl DroneFlight {
    /// True while the drone may be in the air.
    pub fn airborne(self) -> bool {
        matches!(
            self,
            Self::TakingOff { .. }
                | Self::Flying
                | Self::Landing { .. }
                | Self::FirmwareLanding { .. }
        )
    }

    /// True while the host streams setpoints to it.
    pub fn host_flown(self) -> bool {
        matches!(
            self,
            Self::TakingOff { .. } | Self::Flying | Self::Landing { .. }
        )
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Idle => "idle",
            Self::Preparing => "preparing",
            Self::TakingOff { .. } => "takeoff",
            Self::Flying => "flying",
            Self::Landing { .. } => "landing",
            Self::FirmwareLanding { .. } => "firmware_landing",
            Self::Landed => "landed",
            Self::Unconfirmed => "unconfirmed",
            Self::Stopped => "stopped",
            Self::Crashed { .. } => "crashed",
        }
    }

    /// Start a take-off from height `z_m` at `now_s` (only from the floor).
    pub fn take_off(&mut self, now_s: f64, z_m: f64) -> bool {
        if !matches!(self, Self::Idle | Self::Landed | Self::Preparing) {
            return false;
        }
        *self = Self::TakingOff {
            t0_s: now_s,
            from_z_m: z_m.max(0.0),
        };
        true
    }

    /// The supervisor reports a crash: a drone that was flying (or preparing to) is down
    /// where it fell, last seen at `at_m`. Returns whether this changed anything (a drone
    /// already on the floor, stopped or crashed stays as it is).
    pub fn crash(&mut self, at_m: [f64; 2]) -> bool {
        if !(self.airborne() || *self == Self::Preparing) {
            return false;
        }
        *self = Self::Crashed { at_m };
        true
    }

    /// Crash recovery done and the estimator reset: a crashed drone is idle again.
    pub fn recovered(&mut self) -> bool {
        if !matches!(self, Self::Crashed { .. }) {
            return false;
        }
        *self = Self::Idle;
        true
    }

    /// Start the host's landing from height `z_m` (only when host-flown and not landing).
    pub fn land(&mut self, now_s: f64, z_m: f64) -> bool {
        self.land_after(now_s, z_m, 0.0)
    }

    /// Start the host's landing from height `z_m`, holding the height for `wait_s` before
    /// the descent ramp (the swarm's stop: `actions::landing_start`). Only when host-flown
    /// and not landing.
    pub fn land_after(&mut self, now_s: f64, z_m: f64, wait_s: f64) -> bool {
        if !matches!(self, Self::TakingOff { .. } | Self::Flying) {
            return false;
        }
        *self = Self::Landing {
            t0_s: now_s + wait_s.max(0.0),
            from_z_m: z_m.max(0.0),
            touchdown: Touchdown::default(),
        };
        true
    }

    /// A landing that waits ([`Self::land_after`]) starts its descent now. Returns true if
    /// it was waiting.
    pub fn descend_now(&mut self, now_s: f64) -> bool {
        match self {
            Self::Landing { t0_s, .. } if now_s < *t0_s => {
                *t0_s = now_s;
                true
            }
            _ => false,
        }
    }

    /// True while a landing still holds its height before its descent ([`Self::land_after`]).
    pub fn waits_to_descend(self, now_s: f64) -> bool {
        matches!(self, Self::Landing { t0_s, .. } if now_s < t0_s)
    }

    /// Hand to the firmware's landing now, from about `z_m` (a failsafe that needs no
    /// telemetry). Returns the duration to ask for, or `None` if the drone is not airborne
    /// or the firmware already lands it.
    pub fn hand_to_firmware(&mut self, now_s: f64, z_m: f64, rules: &FlightRules) -> Option<f64> {
        if !self.host_flown() {
            return None;
        }
        let duration_s = firmware_land_s(z_m, rules);
        *self = Self::FirmwareLanding {
            t0_s: now_s,
            until_s: now_s + duration_s,
            touchdown: Touchdown::default(),
        };
        Some(duration_s)
    }

    /// One control tick at `now_s` with the drone's fresh estimate, if any.
    pub fn step(&mut self, now_s: f64, fresh: Option<Fresh>, rules: &FlightRules) -> FlightStep {
        match *self {
            Self::TakingOff { t0_s, from_z_m } => {
                let f = ((now_s - t0_s) / rules.takeoff_s).clamp(0.0, 1.0);
                let z = from_z_m + (rules.height_m - from_z_m) * f;
                let done = now_s - t0_s >= rules.takeoff_s + TAKEOFF_SETTLE_S;
                if done {
                    *self = Self::Flying;
                }
                FlightStep {
                    z_ref_m: Some(if done { rules.height_m } else { z }),
                    change: done.then_some(FlightChange::Airborne),
                }
            }
            Self::Flying => FlightStep {
                z_ref_m: Some(rules.height_m),
                change: None,
            },
            Self::Landing {
                t0_s,
                from_z_m,
                mut touchdown,
            } => {
                let ramp_s = rules.ramp_s(from_z_m);
                let f = ((now_s - t0_s) / ramp_s).clamp(0.0, 1.0);
                let z_ref = from_z_m * (1.0 - f);
                // Only a drone whose reference is at the floor can be down.
                let may_be_down = z_ref <= rules.landed_z_m;
                let down = touchdown.observe(now_s, fresh, may_be_down, rules);
                if down {
                    *self = Self::Landed;
                    return FlightStep {
                        z_ref_m: None,
                        change: Some(FlightChange::Touchdown {
                            speed_mps: touchdown.speed_mps,
                        }),
                    };
                }
                if now_s - t0_s >= ramp_s + rules.land_confirm_timeout_s {
                    let z = fresh.map_or(from_z_m, |s| s.z_m.max(0.0));
                    let duration_s = firmware_land_s(z, rules);
                    *self = Self::FirmwareLanding {
                        t0_s: now_s,
                        until_s: now_s + duration_s,
                        touchdown,
                    };
                    return FlightStep {
                        z_ref_m: None,
                        change: Some(FlightChange::HandToFirmware {
                            from_z_m: z,
                            duration_s,
                        }),
                    };
                }
                *self = Self::Landing {
                    t0_s,
                    from_z_m,
                    touchdown,
                };
                FlightStep {
                    z_ref_m: Some(z_ref),
                    change: None,
                }
            }
            Self::FirmwareLanding {
                t0_s,
                until_s,
                mut touchdown,
            } => {
                let down = touchdown.observe(now_s, fresh, true, rules);
                let change = if down {
                    *self = Self::Landed;
                    Some(FlightChange::FirmwareTouchdown {
                        speed_mps: touchdown.speed_mps,
                    })
                } else if now_s >= until_s + rules.land_confirm_timeout_s {
                    *self = Self::Unconfirmed;
                    Some(FlightChange::Unconfirmed)
                } else {
                    *self = Self::FirmwareLanding {
                        t0_s,
                        until_s,
                        touchdown,
                    };
                    None
                };
                FlightStep {
                    z_ref_m: None,
                    change,
                }
            }
            Self::Idle
            | Self::Preparing
            | Self::Landed
            | Self::Unconfirmed
            | Self::Stopped
            | Self::Crashed { .. } => FlightStep {
                z_ref_m: None,
                change: None,
            },
        }
    }
}

/// How long the firmware's landing from `z_m` takes at the profile's landing speed, s.
pub fn firmware_land_s(z_m: f64, rules: &FlightRules) -> f64 {
    (z_m.max(0.0) / rules.firmware_land_speed_mps).max(1.0)
}

impl Touchdown {
    /// Take in one tick's fresh sample; true once the drone is confirmed down.
    fn observe(
        &mut self,
        now_s: f64,
        fresh: Option<Fresh>,
        may_be_down: bool,
        rules: &FlightRules,
    ) -> bool {
        let Some(s) = fresh else {
            // No fresh telemetry: nothing can be confirmed, and the streak is broken.
            self.down_since_s = None;
            return false;
        };
        if s.z_m <= 2.0 * rules.landed_z_m && s.vz_mps < 0.0 {
            let v = -s.vz_mps;
            self.speed_mps = Some(self.speed_mps.map_or(v, |w: f64| w.max(v)));
        }
        let down =
            may_be_down && s.z_m <= rules.landed_z_m && s.vz_mps.abs() <= rules.landed_speed_mps;
        if !down {
            self.down_since_s = None;
            return false;
        }
        let since = *self.down_since_s.get_or_insert(now_s);
        now_s - since >= rules.landed_confirm_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rules() -> FlightRules {
        FlightRules::new(
            &crate::profile::FlightConfig::default(),
            &FailsafeConfig::default(),
        )
    }

    #[test]
    fn a_crash_downs_a_flying_drone_and_only_a_recovery_makes_it_idle_again() {
        let at_m = [0.4, -0.2];
        // On the floor, stopped or already crashed: a crash report changes nothing.
        for mut f in [DroneFlight::Idle, DroneFlight::Landed, DroneFlight::Stopped] {
            let was = f;
            assert!(!f.crash(at_m));
            assert_eq!(f, was);
        }
        let mut f = DroneFlight::Flying;
        assert!(f.crash(at_m));
        assert_eq!(f, DroneFlight::Crashed { at_m });
        assert!(!f.airborne() && !f.host_flown());
        assert_eq!(f.name(), "crashed");
        assert!(!f.crash([9.0, 9.0]), "a second report keeps where it fell");
        // Neither a take-off nor a landing starts from a crash; the tick flies nothing.
        assert!(!f.take_off(1.0, 0.0));
        assert!(!f.land(1.0, 0.0));
        assert_eq!(f.step(1.0, at(0.0, 0.0), &rules()).change, None);
        assert!(f.recovered());
        assert_eq!(f, DroneFlight::Idle);
        assert!(f.take_off(2.0, 0.0));
        // Taking off, landing, handed to the firmware: all crash.
        for mut g in [
            DroneFlight::TakingOff {
                t0_s: 0.0,
                from_z_m: 0.0,
            },
            DroneFlight::Landing {
                t0_s: 0.0,
                from_z_m: 0.5,
                touchdown: Touchdown::default(),
            },
            DroneFlight::FirmwareLanding {
                t0_s: 0.0,
                until_s: 2.0,
                touchdown: Touchdown::default(),
            },
            DroneFlight::Preparing,
        ] {
            assert!(g.crash(at_m), "{g:?}");
        }
        // Only a crashed drone is "recovered".
        let mut h = DroneFlight::Stopped;
        assert!(!h.recovered());
    }

    fn at(z_m: f64, vz_mps: f64) -> Option<Fresh> {
        Some(Fresh { z_m, vz_mps })
    }

    /// Run `f` from `t0` to `t1` in 10 ms ticks with the sample `fresh(t)`; returns the
    /// changes seen with their times.
    fn run(
        f: &mut DroneFlight,
        t0: f64,
        t1: f64,
        fresh: impl Fn(f64) -> Option<Fresh>,
    ) -> Vec<(f64, FlightChange)> {
        let r = rules();
        let mut out = Vec::new();
        let mut t = t0;
        while t <= t1 {
            if let Some(c) = f.step(t, fresh(t), &r).change {
                out.push((t, c));
            }
            t += 0.01;
        }
        out
    }

    #[test]
    fn take_off_ramps_then_settles_into_flying() {
        let r = rules();
        let mut f = DroneFlight::Idle;
        assert!(f.take_off(0.0, 0.0));
        assert!(!f.take_off(0.1, 0.0), "only from the floor");
        let mid = f.step(r.takeoff_s / 2.0, None, &r);
        assert!((mid.z_ref_m.unwrap() - r.height_m / 2.0).abs() < 1e-9);
        assert_eq!(mid.change, None);
        let ch = run(&mut f, 0.0, r.takeoff_s + TAKEOFF_SETTLE_S + 0.05, |_| None);
        assert_eq!(ch.len(), 1);
        assert_eq!(ch[0].1, FlightChange::Airborne);
        assert!(ch[0].0 >= r.takeoff_s + TAKEOFF_SETTLE_S - 1e-9);
        assert_eq!(f, DroneFlight::Flying);
        assert!(f.airborne() && f.host_flown());
    }

    #[test]
    fn landing_on_the_floor_is_confirmed_with_its_touchdown_speed() {
        let r = rules();
        let mut f = DroneFlight::Flying;
        assert!(f.land(0.0, 0.5));
        assert!(!f.land(0.1, 0.5), "already landing");
        let ramp = r.ramp_s(0.5);
        // The drone follows the ramp at its speed, then sits on the floor.
        let v = 0.5 / ramp;
        let ch = run(&mut f, 0.0, ramp + 1.0, |t| {
            if t < ramp {
                at(0.5 - v * t, -v)
            } else {
                at(0.0, 0.0)
            }
        });
        assert_eq!(ch.len(), 1, "{ch:?}");
        let (t, c) = ch[0];
        let FlightChange::Touchdown { speed_mps } = c else {
            panic!("{c:?}")
        };
        assert!((speed_mps.unwrap() - v).abs() < 1e-9);
        assert!(t >= ramp + r.landed_confirm_s - 1e-9 && t < ramp + r.landed_confirm_s + 0.05);
        assert_eq!(f, DroneFlight::Landed);
        assert!(!f.airborne());
    }

    #[test]
    fn a_drone_still_in_the_air_is_never_landed_but_handed_to_the_firmware() {
        let r = rules();
        let mut f = DroneFlight::Flying;
        f.land(0.0, 0.5);
        let ramp = r.ramp_s(0.5);
        // Stuck at 0.4 m (a slow descent): no touchdown; after the timeout, the firmware.
        let ch = run(&mut f, 0.0, ramp + r.land_confirm_timeout_s + 0.05, |_| {
            at(0.4, 0.0)
        });
        assert_eq!(ch.len(), 1, "{ch:?}");
        match ch[0].1 {
            FlightChange::HandToFirmware {
                from_z_m,
                duration_s,
            } => {
                assert_eq!(from_z_m, 0.4);
                assert!((duration_s - firmware_land_s(0.4, &r)).abs() < 1e-12);
            }
            c => panic!("{c:?}"),
        }
        assert!(matches!(f, DroneFlight::FirmwareLanding { .. }));
        assert!(f.airborne() && !f.host_flown());
        // The host sends nothing while the firmware lands it.
        assert_eq!(f.step(ramp + 3.0, at(0.3, -0.3), &r).z_ref_m, None);
    }

    #[test]
    fn stale_telemetry_cannot_confirm_a_landing() {
        let r = rules();
        let mut f = DroneFlight::Flying;
        f.land(0.0, 0.5);
        let ramp = r.ramp_s(0.5);
        let ch = run(&mut f, 0.0, ramp + r.land_confirm_timeout_s + 0.05, |_| {
            None
        });
        assert!(
            matches!(ch[..], [(_, FlightChange::HandToFirmware { from_z_m, .. })] if from_z_m == 0.5),
            "{ch:?}"
        );
    }

    #[test]
    fn moving_or_high_samples_break_the_touchdown_streak() {
        let r = rules();
        let mut f = DroneFlight::Flying;
        f.land(0.0, 0.5);
        let ramp = r.ramp_s(0.5);
        // Bouncing: low but moving every other 50 ms: never confirmed.
        let ch = run(&mut f, ramp, ramp + r.land_confirm_timeout_s - 0.05, |t| {
            if ((t * 20.0) as i64) % 2 == 0 {
                at(0.02, 0.0)
            } else {
                at(0.02, 0.5)
            }
        });
        assert!(ch.is_empty(), "{ch:?}");
        assert!(matches!(f, DroneFlight::Landing { .. }));
    }

    #[test]
    fn a_landing_that_waits_holds_its_height_then_ramps_down_and_only_then_lands() {
        let r = rules();
        let mut f = DroneFlight::Flying;
        assert!(f.land_after(2.0, 0.5, 0.4));
        assert!(f.airborne() && f.host_flown());
        assert!(f.waits_to_descend(2.39) && !f.waits_to_descend(2.4));
        // Holding the height while it waits, even with the estimate on the floor.
        for t in [2.0, 2.2, 2.39] {
            let s = f.step(t, at(0.0, 0.0), &r);
            assert_eq!(
                s,
                FlightStep {
                    z_ref_m: Some(0.5),
                    change: None
                },
                "{t}"
            );
        }
        // Then the ramp, from the end of the wait.
        let ramp = r.ramp_s(0.5);
        let mid = f.step(2.4 + ramp / 2.0, at(0.25, -0.2), &r);
        assert!((mid.z_ref_m.unwrap() - 0.25).abs() < 1e-9);
        let v = 0.5 / ramp;
        let ch = run(&mut f, 2.4 + ramp / 2.0, 2.4 + ramp + 1.0, |t| {
            let z = 0.5 - v * (t - 2.4);
            if z > 0.0 { at(z, -v) } else { at(0.0, 0.0) }
        });
        assert!(
            matches!(ch[..], [(t, FlightChange::Touchdown { .. })] if t >= 2.4 + ramp),
            "{ch:?}"
        );
        // Told to descend early: the ramp starts then.
        let mut g = DroneFlight::Flying;
        g.land_after(0.0, 0.5, 1.0);
        assert!(g.descend_now(0.3));
        assert!(!g.waits_to_descend(0.3) && !g.descend_now(0.4), "once");
        let s = g.step(0.3 + ramp / 2.0, None, &r);
        assert!((s.z_ref_m.unwrap() - 0.25).abs() < 1e-9);
        // A wait of zero is the plain landing.
        let (mut a, mut b) = (DroneFlight::Flying, DroneFlight::Flying);
        a.land(1.0, 0.5);
        b.land_after(1.0, 0.5, 0.0);
        assert_eq!(a, b);
        assert!(!a.waits_to_descend(1.0));
    }

    #[test]
    fn on_the_floor_before_the_ramp_reaches_it_waits_for_the_ramp() {
        let r = rules();
        let mut f = DroneFlight::Flying;
        f.land(0.0, 0.5);
        // Already on the floor (estimate 0) while the ramp is at 0.25 m: not yet.
        let s = f.step(r.ramp_s(0.5) / 2.0, at(0.0, 0.0), &r);
        assert_eq!(s.change, None);
        assert!(s.z_ref_m.unwrap() > 0.2);
    }

    #[test]
    fn the_firmware_landing_ends_landed_when_seen_down_else_unconfirmed() {
        let r = rules();
        let mut f = DroneFlight::Flying;
        let d = f.hand_to_firmware(0.0, 0.5, &r).expect("host-flown");
        assert!(f.hand_to_firmware(0.1, 0.5, &r).is_none(), "once");
        let ch = run(&mut f, 0.0, d + 1.0, |t| {
            if t < d {
                at(0.5 * (1.0 - t / d), -0.5 / d)
            } else {
                at(0.01, 0.0)
            }
        });
        assert!(
            matches!(
                ch[..],
                [(_, FlightChange::FirmwareTouchdown { speed_mps: Some(_) })]
            ),
            "{ch:?}"
        );
        assert_eq!(f, DroneFlight::Landed);

        let mut g = DroneFlight::Flying;
        let d = g.hand_to_firmware(0.0, 0.5, &r).unwrap();
        let ch = run(&mut g, 0.0, d + r.land_confirm_timeout_s + 0.05, |_| None);
        assert!(
            matches!(ch[..], [(t, FlightChange::Unconfirmed)] if t >= d + r.land_confirm_timeout_s - 1e-9),
            "{ch:?}"
        );
        assert_eq!(g, DroneFlight::Unconfirmed);
        assert!(!g.airborne());
    }

    #[test]
    fn floor_states_send_nothing_and_change_nothing() {
        let r = rules();
        for mut f in [
            DroneFlight::Idle,
            DroneFlight::Preparing,
            DroneFlight::Landed,
            DroneFlight::Unconfirmed,
            DroneFlight::Stopped,
        ] {
            let before = f;
            let s = f.step(1.0, at(0.0, 0.0), &r);
            assert_eq!(
                s,
                FlightStep {
                    z_ref_m: None,
                    change: None
                }
            );
            assert_eq!(f, before);
            assert!(!f.land(1.0, 0.0) && f.hand_to_firmware(1.0, 0.0, &r).is_none());
        }
        assert!(
            !DroneFlight::Stopped.take_off(0.0, 0.0),
            "a stopped drone stays down"
        );
    }
}
