//! The supervisor (`supervisor.c`, `supervisor_state_machine.c`), evaluated at 25 Hz: the
//! firmware's state machine, transition for transition, for a brushed Crazyflie 2.1
//! (auto-arming, no RPM feedback, no deck faults). Each 25 Hz step gathers the conditions
//! (`updateAndPopulateConditions`), takes the first matching transition of the current
//! state's list (`findTransition`), then runs the entry actions (`postTransitionActions`).
//!
//! What it decides: whether the motors may run, the commander watchdog (setpoint older than
//! 500 ms while flying → level out; older than 2000 ms → free fall → locked until reboot;
//! from level-out the only ways are back to Flying or on to Locked), tumble detection
//! (body-z specific force < 0.5 g for 1 s, or < −0.2 g for 0.1 s, free fall exempt), the
//! emergency stop and its watchdog, arming (auto-armed, or on request only as on a
//! Crazyflie 2.1 Brushless: [`Supervisor::new`]), landing and pre-flight timeouts, and
//! crash recovery.
//!
//! Time: ms since boot. Accelerations in g.

use serde::Serialize;

/// Supervisor states (`supervisorState_t`; "not initialised" is over by the time the
/// virtual drone answers).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub enum SupervisorState {
    PreFlightChecksNotPassed,
    PreFlightChecksPassed,
    /// Armed, motors spinning up (one step on a brushed drone).
    Arming,
    /// Armed and waiting: motors run as soon as a setpoint asks for thrust.
    #[default]
    ReadyToFly,
    Flying,
    Landed,
    /// Disarmed after flying or landing: passes straight on to pre-flight checks.
    Reset,
    /// Setpoint older than 500 ms while flying: levelling out.
    WarningLevelOut,
    /// Motors off; passes on to Locked at the next step.
    ExceptFreeFall,
    /// Terminal: motors off until reboot.
    Locked,
    Crashed,
}

/// Timeouts and switches (params `supervisor.*`, `stabilizer.stop`).
#[derive(Clone, Copy, Debug)]
pub struct SupervisorParams {
    /// `supervisor.tmblChckEn`.
    pub tumble_check: bool,
    /// `supervisor.landedTimeout`, ms.
    pub landed_timeout_ms: u64,
    /// `supervisor.prefltTimeout`, ms.
    pub preflight_timeout_ms: u64,
    /// `stabilizer.stop` is non-zero.
    pub param_stop: bool,
}

/// `COMMANDER_WDT_TIMEOUT_STABILIZE` / `_SHUTDOWN` (`supervisor.c`).
pub const SETPOINT_LEVEL_OUT_MS: u64 = 500;
pub const SETPOINT_SHUTDOWN_MS: u64 = 2000;
/// `IS_FLYING_HYSTERESIS_THRESHOLD`, `DEFAULT_EMERGENCY_STOP_WATCHDOG_TIMEOUT` (`supervisor.c`).
const IS_FLYING_HYSTERESIS_MS: u64 = 2000;
const EMERGENCY_WATCHDOG_MS: u64 = 1000;
/// `platform_defaults.h` `SUPERVISOR_TUMBLE_CHECK_ACCEPTED_*`; free-fall threshold from
/// `isTumbledCheck`.
const TUMBLE_TILT_G: f64 = 0.5;
const TUMBLE_TILT_MS: u64 = 1000;
const TUMBLE_UPSIDE_DOWN_G: f64 = -0.2;
const TUMBLE_UPSIDE_DOWN_MS: u64 = 100;
const FREE_FALL_G: f64 = 0.1;

/// Inputs of one supervisor step.
#[derive(Clone, Copy, Debug)]
pub struct SupervisorInput {
    pub now_ms: u64,
    /// Any motor command above idle (0 on a brushed drone) this tick.
    pub motors_running: bool,
    /// Age of the active setpoint, ms (the supervisor's watchdog input).
    pub setpoint_age_ms: u64,
    /// Accelerometer (filtered, as `sensorData.acc`), g.
    pub acc_g: [f64; 3],
}

/// The conditions of one step (`supervisorConditionBits_t`; deck fault, RPM and spin-up
/// conditions cannot occur on a brushed drone without decks that report faults).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Conditions {
    pub armed: bool,
    pub is_flying: bool,
    pub is_tumbled: bool,
    pub wdt_warning: bool,
    pub wdt_timeout: bool,
    pub emergency_stop: bool,
    pub crashed: bool,
    pub preflight_timeout: bool,
    pub landing_timeout: bool,
}

/// The transition tables of `supervisor_state_machine.c`: the first transition of the
/// current state's list whose triggers hold (and blockers do not) wins.
pub fn next_state(state: SupervisorState, c: &Conditions) -> SupervisorState {
    use SupervisorState as S;
    match state {
        // transitionsPreFlChecksNotPassed
        S::PreFlightChecksNotPassed if c.emergency_stop => S::ExceptFreeFall,
        S::PreFlightChecksNotPassed if !c.is_tumbled => S::PreFlightChecksPassed,
        // transitionsPreFlChecksPassed
        S::PreFlightChecksPassed if c.emergency_stop => S::ExceptFreeFall,
        S::PreFlightChecksPassed if c.is_tumbled => S::PreFlightChecksNotPassed,
        S::PreFlightChecksPassed if c.armed => S::Arming,
        // transitionsMotorsSpinup (no RPM check: `RPM_AT_ARMING_VALID` always set)
        S::Arming if c.emergency_stop => S::ExceptFreeFall,
        S::Arming if c.is_tumbled || !c.armed => S::PreFlightChecksNotPassed,
        S::Arming => S::ReadyToFly,
        // transitionsReadyToFly
        S::ReadyToFly if c.emergency_stop => S::ExceptFreeFall,
        S::ReadyToFly if c.is_tumbled || c.preflight_timeout || !c.armed => {
            S::PreFlightChecksNotPassed
        }
        S::ReadyToFly if c.is_flying => S::Flying,
        // transitionsFlying
        S::Flying if c.wdt_timeout || c.emergency_stop => S::ExceptFreeFall,
        S::Flying if c.is_tumbled => S::Crashed,
        S::Flying if !c.armed => S::Reset,
        S::Flying if c.wdt_warning => S::WarningLevelOut,
        S::Flying if !c.is_flying => S::Landed,
        // transitionsLanded (no emergency-stop transition here)
        S::Landed if c.landing_timeout || !c.armed => S::Reset,
        S::Landed if c.is_flying => S::Flying,
        // transitionsReset
        S::Reset => S::PreFlightChecksNotPassed,
        // transitionsWarningLevelOut: only on to free fall, or back to Flying
        S::WarningLevelOut if c.wdt_timeout || c.is_tumbled || c.emergency_stop => {
            S::ExceptFreeFall
        }
        S::WarningLevelOut if !c.wdt_warning && !c.wdt_timeout => S::Flying,
        // transitionsExceptFreeFall, transitionsLocked
        S::ExceptFreeFall => S::Locked,
        S::Locked => S::Locked,
        // transitionsTumbled
        S::Crashed if !c.crashed && !c.is_tumbled => S::PreFlightChecksNotPassed,
        S::Crashed if c.emergency_stop => S::Locked,
        s => s,
    }
}

/// The supervisor of one drone.
#[derive(Clone, Debug)]
pub struct Supervisor {
    state: SupervisorState,
    /// `AUTO_ARMING` (off with `CONFIG_MOTORS_REQUIRE_ARMING`, e.g. the 2.1 Brushless).
    auto_arm: bool,
    armed: bool,
    crashed: bool,
    tumbled: bool,
    initial_tumble_ms: Option<u64>,
    latest_thrust_ms: Option<u64>,
    latest_arming_ms: u64,
    latest_landing_ms: Option<u64>,
    emergency_stop_requested: bool,
    watchdog_last_ping_ms: Option<u64>,
}

impl Default for Supervisor {
    /// Booted, calibrated and auto-armed: ReadyToFly since t = 0.
    fn default() -> Self {
        Self {
            state: SupervisorState::ReadyToFly,
            auto_arm: true,
            armed: true,
            crashed: false,
            tumbled: false,
            initial_tumble_ms: None,
            latest_thrust_ms: None,
            latest_arming_ms: 0,
            latest_landing_ms: None,
            emergency_stop_requested: false,
            watchdog_last_ping_ms: None,
        }
    }
}

impl Supervisor {
    /// Booted and calibrated: auto-armed and ReadyToFly ([`Default`]), or, without
    /// auto-arming, disarmed in PreFlightChecksPassed until a client arms it.
    pub fn new(auto_arm: bool) -> Self {
        if auto_arm {
            return Self::default();
        }
        Self {
            state: SupervisorState::PreFlightChecksPassed,
            auto_arm: false,
            armed: false,
            ..Self::default()
        }
    }

    pub fn state(&self) -> SupervisorState {
        self.state
    }

    /// `supervisorCanFly`: setpoints are executed and the HL commander runs.
    pub fn can_fly(&self) -> bool {
        use SupervisorState as S;
        matches!(
            self.state,
            S::ReadyToFly | S::Flying | S::WarningLevelOut | S::Landed
        )
    }

    /// `supervisorAreMotorsAllowedToRun`.
    pub fn motors_allowed(&self) -> bool {
        self.can_fly() || self.state == SupervisorState::Arming
    }

    /// The setpoint must be replaced by the level-out override (`supervisorOverrideSetpoint`).
    pub fn levelling_out(&self) -> bool {
        self.state == SupervisorState::WarningLevelOut
    }

    pub fn is_flying(&self) -> bool {
        matches!(
            self.state,
            SupervisorState::Flying | SupervisorState::WarningLevelOut
        )
    }

    /// The tumble condition of the last step (`sys.isTumbled`; off when the check is off).
    pub fn is_tumbled(&self) -> bool {
        self.tumbled
    }

    /// Emergency stop (CRTP command): a sticky request, acted on at the next step
    /// (`crtp_supervisor.c` sets `isEmergencyStopRequested`).
    pub fn emergency_stop(&mut self) {
        self.emergency_stop_requested = true;
    }

    /// Emergency-stop watchdog ping: the first arms it for good.
    pub fn watchdog_ping(&mut self, now_ms: u64) {
        self.watchdog_last_ping_ms = Some(now_ms);
    }

    /// Arm/disarm request (`supervisorRequestArming`); returns (success, is_armed). Arming is
    /// only possible in PreFlightChecksPassed; a disarm always succeeds (and is undone by
    /// auto-arming once the pre-flight checks pass again).
    pub fn arm_request(&mut self, arm: bool) -> (bool, bool) {
        if arm == self.armed {
            return (true, self.armed);
        }
        if arm && self.state != SupervisorState::PreFlightChecksPassed {
            return (false, self.armed);
        }
        self.armed = arm;
        (true, self.armed)
    }

    /// Crash-recovery request (`supervisorRequestCrashRecovery(true)`); returns
    /// (success, !crashed).
    pub fn recover_request(&mut self) -> (bool, bool) {
        if !self.crashed {
            return (true, true);
        }
        if !self.tumbled {
            self.crashed = false;
            return (true, true);
        }
        (false, false)
    }

    /// `isTumbledCheck`: one timer, started when tilted (acc.z < 0.5 g) and reset by free
    /// fall (all axes below 0.1 g) or by being upright; tumbled after 1 s tilted, or 0.1 s
    /// upside down (acc.z < −0.2 g).
    fn tumble_check(&mut self, now_ms: u64, acc: [f64; 3]) -> bool {
        if acc.iter().all(|a| a.abs() < FREE_FALL_G) {
            self.initial_tumble_ms = None;
        }
        if acc[2] < TUMBLE_TILT_G {
            let since = *self.initial_tumble_ms.get_or_insert(now_ms);
            let t = now_ms - since;
            (acc[2] < TUMBLE_UPSIDE_DOWN_G && t > TUMBLE_UPSIDE_DOWN_MS) || t > TUMBLE_TILT_MS
        } else {
            self.initial_tumble_ms = None;
            false
        }
    }

    fn conditions_of(&mut self, i: &SupervisorInput, p: &SupervisorParams) -> Conditions {
        if i.motors_running {
            self.latest_thrust_ms = Some(i.now_ms);
        }
        let is_flying = self
            .latest_thrust_ms
            .is_some_and(|t| i.now_ms - t < IS_FLYING_HYSTERESIS_MS);
        let tumbled = self.tumble_check(i.now_ms, i.acc_g) && p.tumble_check;
        let watchdog_fired = self
            .watchdog_last_ping_ms
            .is_some_and(|t| i.now_ms >= t + EMERGENCY_WATCHDOG_MS);
        Conditions {
            armed: self.armed,
            is_flying,
            is_tumbled: tumbled,
            wdt_warning: i.setpoint_age_ms > SETPOINT_LEVEL_OUT_MS,
            wdt_timeout: i.setpoint_age_ms > SETPOINT_SHUTDOWN_MS,
            emergency_stop: watchdog_fired || self.emergency_stop_requested || p.param_stop,
            crashed: self.crashed,
            preflight_timeout: self.state == SupervisorState::ReadyToFly
                && i.now_ms - self.latest_arming_ms > p.preflight_timeout_ms,
            landing_timeout: self
                .latest_landing_ms
                .is_some_and(|t| i.now_ms - t > p.landed_timeout_ms),
        }
    }

    /// `postTransitionActions` for entering `self.state`.
    fn on_enter(&mut self, now_ms: u64) {
        use SupervisorState as S;
        match self.state {
            S::ReadyToFly => self.latest_arming_ms = now_ms,
            S::Landed => self.latest_landing_ms = Some(now_ms),
            S::Crashed => self.crashed = true,
            _ => {}
        }
        if !matches!(
            self.state,
            S::Arming | S::ReadyToFly | S::Flying | S::WarningLevelOut | S::Landed
        ) {
            self.armed = false;
        }
        // AUTO_ARMING (no CONFIG_MOTORS_REQUIRE_ARMING on a brushed CF2.1).
        if self.auto_arm && self.state == S::PreFlightChecksPassed {
            self.armed = true;
        }
    }

    /// One 25 Hz step (`supervisorUpdate`); returns the new state if it changed.
    pub fn step(&mut self, i: &SupervisorInput, p: &SupervisorParams) -> Option<SupervisorState> {
        let c = self.conditions_of(i, p);
        let before = self.state;
        self.state = next_state(before, &c);
        if self.state != before {
            self.on_enter(i.now_ms);
        }
        self.tumbled = c.is_tumbled;
        (self.state != before).then_some(self.state)
    }

    /// The `supervisor.info` bitfield (`updateLogData`). HL bits are filled in by the caller.
    pub fn info_bits(&self) -> u16 {
        let mut bits = 0u16;
        let mut set = |bit: u16, on: bool| {
            if on {
                bits |= 1 << bit;
            }
        };
        set(0, self.state == SupervisorState::PreFlightChecksPassed);
        set(1, self.armed);
        set(2, self.auto_arm);
        set(3, self.can_fly());
        set(4, self.is_flying());
        set(5, self.tumbled);
        set(6, self.state == SupervisorState::Locked);
        set(7, self.crashed);
        bits
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use SupervisorState as S;

    const P: SupervisorParams = SupervisorParams {
        tumble_check: true,
        landed_timeout_ms: 3000,
        preflight_timeout_ms: 30_000,
        param_stop: false,
    };
    const UPRIGHT: [f64; 3] = [0.0, 0.0, 1.0];
    const ON_BACK: [f64; 3] = [0.0, 0.0, -1.0];

    fn input(now_ms: u64, motors: bool, age: u64) -> SupervisorInput {
        SupervisorInput {
            now_ms,
            motors_running: motors,
            setpoint_age_ms: age,
            acc_g: UPRIGHT,
        }
    }

    /// Run 25 Hz steps from `from_ms` (inclusive) to `to_ms` (exclusive) with `f(t)`.
    fn run(
        s: &mut Supervisor,
        from_ms: u64,
        to_ms: u64,
        f: impl Fn(u64) -> SupervisorInput,
    ) -> Vec<(u64, SupervisorState)> {
        (from_ms..to_ms)
            .step_by(40)
            .filter_map(|t| s.step(&f(t), &P).map(|st| (t, st)))
            .collect()
    }

    fn flying() -> Supervisor {
        let mut s = Supervisor::default();
        assert_eq!(s.step(&input(0, true, 0), &P), Some(S::Flying));
        s
    }

    /// Every transition of every list, each from a state and condition set that picks it
    /// (and the one listed before it not).
    #[test]
    fn transition_table_matches_the_firmware() {
        let none = Conditions::default();
        let armed = Conditions {
            armed: true,
            ..none
        };
        let c = |f: fn(&mut Conditions)| {
            let mut c = armed;
            f(&mut c);
            c
        };
        let estop = c(|c| c.emergency_stop = true);
        let tumbled = c(|c| c.is_tumbled = true);
        let fly = c(|c| c.is_flying = true);
        let warn = c(|c| {
            c.is_flying = true;
            c.wdt_warning = true
        });
        let timeout = c(|c| {
            c.is_flying = true;
            c.wdt_warning = true;
            c.wdt_timeout = true
        });
        let cases: &[(S, Conditions, S)] = &[
            (S::PreFlightChecksNotPassed, estop, S::ExceptFreeFall),
            (
                S::PreFlightChecksNotPassed,
                tumbled,
                S::PreFlightChecksNotPassed,
            ),
            (S::PreFlightChecksNotPassed, none, S::PreFlightChecksPassed),
            (S::PreFlightChecksPassed, estop, S::ExceptFreeFall),
            (
                S::PreFlightChecksPassed,
                tumbled,
                S::PreFlightChecksNotPassed,
            ),
            (S::PreFlightChecksPassed, armed, S::Arming),
            (S::PreFlightChecksPassed, none, S::PreFlightChecksPassed),
            (S::Arming, estop, S::ExceptFreeFall),
            (S::Arming, tumbled, S::PreFlightChecksNotPassed),
            (S::Arming, none, S::PreFlightChecksNotPassed),
            (S::Arming, armed, S::ReadyToFly),
            (S::ReadyToFly, estop, S::ExceptFreeFall),
            (S::ReadyToFly, tumbled, S::PreFlightChecksNotPassed),
            (
                S::ReadyToFly,
                c(|c| c.preflight_timeout = true),
                S::PreFlightChecksNotPassed,
            ),
            (S::ReadyToFly, none, S::PreFlightChecksNotPassed),
            (S::ReadyToFly, fly, S::Flying),
            (S::ReadyToFly, armed, S::ReadyToFly),
            (S::Flying, timeout, S::ExceptFreeFall),
            (
                S::Flying,
                c(|c| {
                    c.emergency_stop = true;
                    c.is_tumbled = true
                }),
                S::ExceptFreeFall,
            ),
            (S::Flying, tumbled, S::Crashed),
            (
                S::Flying,
                Conditions {
                    armed: false,
                    ..warn
                },
                S::Reset,
            ),
            (S::Flying, warn, S::WarningLevelOut),
            // Watchdog warning beats "not flying": a silent drone never lands.
            (S::Flying, c(|c| c.wdt_warning = true), S::WarningLevelOut),
            (S::Flying, armed, S::Landed),
            (S::Flying, fly, S::Flying),
            (S::Landed, c(|c| c.landing_timeout = true), S::Reset),
            (S::Landed, none, S::Reset),
            (S::Landed, fly, S::Flying),
            (S::Landed, estop, S::Landed),
            (S::Landed, armed, S::Landed),
            (S::Reset, armed, S::PreFlightChecksNotPassed),
            (S::WarningLevelOut, timeout, S::ExceptFreeFall),
            (
                S::WarningLevelOut,
                c(|c| c.is_tumbled = true),
                S::ExceptFreeFall,
            ),
            (S::WarningLevelOut, estop, S::ExceptFreeFall),
            (S::WarningLevelOut, warn, S::WarningLevelOut),
            // Not flying any more, disarmed: still only Flying or free fall.
            (
                S::WarningLevelOut,
                Conditions {
                    wdt_warning: true,
                    ..none
                },
                S::WarningLevelOut,
            ),
            (S::WarningLevelOut, none, S::Flying),
            (S::ExceptFreeFall, none, S::Locked),
            (S::Locked, none, S::Locked),
            (S::Locked, fly, S::Locked),
            (S::Crashed, c(|c| c.crashed = true), S::Crashed),
            (
                S::Crashed,
                c(|c| {
                    c.crashed = true;
                    c.emergency_stop = true
                }),
                S::Locked,
            ),
            (S::Crashed, tumbled, S::Crashed),
            (S::Crashed, armed, S::PreFlightChecksNotPassed),
        ];
        for (from, cond, to) in cases {
            assert_eq!(next_state(*from, cond), *to, "{from:?} with {cond:?}");
        }
    }

    #[test]
    fn watchdog_levels_out_then_locks_even_when_the_motors_stopped() {
        // The trap: a stop setpoint and then silence. The motors stop at once, but the
        // watchdog warning comes before "not flying", and level-out can only lock.
        let mut s = flying();
        let path = run(&mut s, 40, 3000, |t| input(t, false, t));
        assert_eq!(
            path,
            vec![
                (520, S::WarningLevelOut),
                (2040, S::ExceptFreeFall),
                (2080, S::Locked)
            ]
        );
        assert!(!s.motors_allowed());
        assert_eq!(s.step(&input(3000, true, 0), &P), None, "locked for good");
        assert_eq!(s.info_bits() & (1 << 6), 1 << 6);
    }

    #[test]
    fn fresh_setpoints_bring_level_out_back_to_flying() {
        let mut s = flying();
        assert_eq!(s.step(&input(520, true, 520), &P), Some(S::WarningLevelOut));
        assert!(s.levelling_out() && s.motors_allowed());
        assert_eq!(s.step(&input(560, true, 10), &P), Some(S::Flying));
    }

    #[test]
    fn landing_with_fresh_setpoints_then_reset_and_auto_rearm() {
        // Stop setpoints keep coming (e.g. the HL commander's null setpoints): the drone
        // lands 2 s after the motors stopped, resets 3 s later and re-arms itself.
        let mut s = flying();
        let path = run(&mut s, 40, 6000, |t| input(t, false, 0));
        assert_eq!(
            path,
            vec![
                (2000, S::Landed),
                (5040, S::Reset),
                (5080, S::PreFlightChecksNotPassed),
                (5120, S::PreFlightChecksPassed),
                (5160, S::Arming),
                (5200, S::ReadyToFly),
            ]
        );
        assert!(s.armed && s.can_fly());
        // Silence after landing is harmless: Landed ignores the watchdog.
        let mut s = flying();
        run(&mut s, 40, 2040, |t| input(t, false, 0));
        assert_eq!(s.state(), S::Landed);
        assert_eq!(s.step(&input(2400, false, 2400), &P), None);
    }

    #[test]
    fn tumble_crashes_a_flying_drone_and_recovery_needs_upright() {
        let mut s = flying();
        let on_back = |t| SupervisorInput {
            acc_g: ON_BACK,
            ..input(t, false, 0)
        };
        let path = run(&mut s, 40, 200, on_back);
        assert_eq!(path, vec![(160, S::Crashed)], "upside down > 100 ms");
        assert!(s.is_tumbled() && s.info_bits() & (1 << 7) != 0);
        assert!(!s.motors_allowed());
        assert_eq!(s.recover_request(), (false, false), "still on its back");
        // Put upright (after the 2 s is-flying hold-over, so it does not count as flying).
        assert_eq!(s.step(&input(2100, false, 0), &P), None);
        assert_eq!(s.recover_request(), (true, true));
        let path = run(&mut s, 2140, 2340, |t| input(t, false, 0));
        assert_eq!(
            path.iter().map(|p| p.1).collect::<Vec<_>>(),
            vec![
                S::PreFlightChecksNotPassed,
                S::PreFlightChecksPassed,
                S::Arming,
                S::ReadyToFly
            ]
        );
    }

    #[test]
    fn tilt_for_a_second_tumbles_free_fall_does_not() {
        let mut s = Supervisor::default();
        let tilted = |t| SupervisorInput {
            acc_g: [0.0, 0.7, 0.3],
            ..input(t, false, 0)
        };
        let path = run(&mut s, 0, 1100, tilted);
        assert_eq!(path, vec![(1040, S::PreFlightChecksNotPassed)]);
        let mut s = Supervisor::default();
        let falling = |t| SupervisorInput {
            acc_g: [0.02, -0.03, 0.05],
            ..input(t, false, 0)
        };
        assert_eq!(run(&mut s, 0, 3000, falling), vec![]);
        // Tumble check off: never tumbled.
        let mut s = Supervisor::default();
        let off = SupervisorParams {
            tumble_check: false,
            ..P
        };
        for t in (0..3000).step_by(40) {
            let i = SupervisorInput {
                acc_g: ON_BACK,
                ..input(t, false, 0)
            };
            assert_eq!(s.step(&i, &off), None);
        }
    }

    #[test]
    fn emergency_stop_locks_at_the_next_steps_except_when_landed() {
        let mut s = flying();
        s.emergency_stop();
        assert!(s.motors_allowed(), "acted on at the next step");
        assert_eq!(run(&mut s, 40, 120, |t| input(t, true, 0)).len(), 2);
        assert_eq!(s.state(), S::Locked);
        // Landed has no emergency-stop transition: it locks after the reset.
        let mut s = flying();
        run(&mut s, 40, 2040, |t| input(t, false, 0));
        assert_eq!(s.state(), S::Landed);
        let stop = SupervisorParams {
            param_stop: true,
            ..P
        };
        let mut path = vec![];
        for t in (2040..6000).step_by(40) {
            if let Some(st) = s.step(&input(t, false, 0), &stop) {
                path.push((t, st));
            }
        }
        assert_eq!(
            path,
            vec![
                (5040, S::Reset),
                (5080, S::PreFlightChecksNotPassed),
                (5120, S::ExceptFreeFall),
                (5160, S::Locked)
            ]
        );
    }

    #[test]
    fn emergency_watchdog_fires_one_second_after_the_last_ping() {
        let mut s = Supervisor::default();
        s.watchdog_ping(100);
        assert_eq!(s.step(&input(1080, false, 0), &P), None);
        assert_eq!(s.step(&input(1100, false, 0), &P), Some(S::ExceptFreeFall));
        assert_eq!(s.step(&input(1140, false, 0), &P), Some(S::Locked));
    }

    #[test]
    fn disarm_is_undone_by_auto_arming_and_cuts_a_flying_drone() {
        let mut s = Supervisor::default();
        assert_eq!(s.arm_request(true), (true, true), "already armed");
        assert_eq!(s.arm_request(false), (true, false));
        assert_eq!(
            s.arm_request(true),
            (false, false),
            "only in PreFlightChecksPassed"
        );
        let path = run(&mut s, 0, 200, |t| input(t, false, 0));
        assert_eq!(
            path.iter().map(|p| p.1).collect::<Vec<_>>(),
            vec![
                S::PreFlightChecksNotPassed,
                S::PreFlightChecksPassed,
                S::Arming,
                S::ReadyToFly
            ]
        );
        assert!(s.armed);
        let mut s = flying();
        s.arm_request(false);
        assert_eq!(s.step(&input(40, true, 0), &P), Some(S::Reset));
        assert!(!s.motors_allowed());
    }

    #[test]
    fn without_auto_arming_it_waits_for_a_request_and_disarms_for_good() {
        let mut s = Supervisor::new(false);
        assert_eq!(s.state(), S::PreFlightChecksPassed);
        assert_eq!(s.info_bits() & 0b1111, 0b0001, "can be armed, nothing else");
        assert!(!s.motors_allowed());
        assert!(run(&mut s, 0, 2000, |t| input(t, false, 0)).is_empty());
        assert_eq!(s.arm_request(true), (true, true));
        let path = run(&mut s, 2000, 2100, |t| input(t, false, 0));
        assert_eq!(path, vec![(2000, S::Arming), (2040, S::ReadyToFly)]);
        assert!(s.can_fly() && s.info_bits() & 0b1111 == 0b1010);
        // A disarm (or the 30 s pre-flight timeout) is not undone.
        s.arm_request(false);
        let path = run(&mut s, 2100, 2300, |t| input(t, false, 0));
        assert_eq!(
            path.iter().map(|p| p.1).collect::<Vec<_>>(),
            vec![S::PreFlightChecksNotPassed, S::PreFlightChecksPassed]
        );
        assert!(!s.armed && !s.can_fly());
    }

    #[test]
    fn preflight_timeout_rearms_after_thirty_seconds_on_the_ground() {
        let mut s = Supervisor::default();
        let path = run(&mut s, 0, 30_200, |t| input(t, false, 0));
        assert_eq!(path.first(), Some(&(30_040, S::PreFlightChecksNotPassed)));
        assert_eq!(path.last().map(|p| p.1), Some(S::ReadyToFly));
        assert_eq!(s.latest_arming_ms, path.last().map_or(0, |p| p.0));
    }
}
