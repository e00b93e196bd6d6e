//! The supervisor (`supervisor.c`, `supervisor_state_machine.c`), evaluated at 25 Hz: the
//! states that decide whether the motors may run, the commander watchdog (setpoint older
//! than 500 ms while flying → level out, older than 2000 ms → locked until reboot), tumble
//! detection (body-z specific force < 0.5 g for 1 s or < −0.2 g for 0.1 s), emergency stop
//! and its watchdog, arming (auto-armed, as a brushed Crazyflie 2.1) and crash recovery.
//!
//! Time: ms since boot. Accelerations in g.

use serde::Serialize;

/// Supervisor states (the ones that matter for a stock CF2.1 + Flow Deck).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub enum SupervisorState {
    PreFlightChecksNotPassed,
    PreFlightChecksPassed,
    /// Armed and waiting: motors run as soon as a setpoint asks for thrust.
    #[default]
    ReadyToFly,
    Flying,
    /// Setpoint older than 500 ms while flying: levelling out.
    WarningLevelOut,
    Landed,
    Crashed,
    /// Terminal: motors off until reboot.
    Locked,
}

/// Timeouts and switches, ms (params `supervisor.*` and firmware constants).
#[derive(Clone, Copy, Debug)]
pub struct SupervisorParams {
    pub tumble_check: bool,
    pub landed_timeout_ms: u64,
}

pub const SETPOINT_LEVEL_OUT_MS: u64 = 500;
pub const SETPOINT_SHUTDOWN_MS: u64 = 2000;
const IS_FLYING_HYSTERESIS_MS: u64 = 2000;
const EMERGENCY_WATCHDOG_MS: u64 = 1000;
const TUMBLE_SLOW_G: f64 = 0.5;
const TUMBLE_SLOW_MS: u64 = 1000;
const TUMBLE_FAST_G: f64 = -0.2;
const TUMBLE_FAST_MS: u64 = 100;

/// Inputs of one supervisor step.
#[derive(Clone, Copy, Debug)]
pub struct SupervisorInput {
    pub now_ms: u64,
    /// Any motor command above zero this tick.
    pub motors_running: bool,
    /// Age of the active setpoint, ms.
    pub setpoint_age_ms: u64,
}

/// The supervisor of one drone.
#[derive(Clone, Debug)]
pub struct Supervisor {
    state: SupervisorState,
    armed: bool,
    tumbled: bool,
    below_slow_since_ms: Option<u64>,
    below_fast_since_ms: Option<u64>,
    last_motors_ms: Option<u64>,
    landed_since_ms: u64,
    emergency_stop: bool,
    watchdog_last_ping_ms: Option<u64>,
}

impl Default for Supervisor {
    fn default() -> Self {
        Self {
            state: SupervisorState::ReadyToFly,
            armed: true,
            tumbled: false,
            below_slow_since_ms: None,
            below_fast_since_ms: None,
            last_motors_ms: None,
            landed_since_ms: 0,
            emergency_stop: false,
            watchdog_last_ping_ms: None,
        }
    }
}

impl Supervisor {
    pub fn state(&self) -> SupervisorState {
        self.state
    }

    /// Motors may run (`supervisorAreMotorsAllowedToRun`).
    pub fn motors_allowed(&self) -> bool {
        matches!(
            self.state,
            SupervisorState::ReadyToFly
                | SupervisorState::Flying
                | SupervisorState::WarningLevelOut
                | SupervisorState::Landed
        )
    }

    /// The setpoint must be replaced by the level-out override.
    pub fn levelling_out(&self) -> bool {
        self.state == SupervisorState::WarningLevelOut
    }

    pub fn is_flying(&self) -> bool {
        matches!(
            self.state,
            SupervisorState::Flying | SupervisorState::WarningLevelOut
        )
    }

    pub fn is_tumbled(&self) -> bool {
        self.tumbled
    }

    /// Emergency stop (CRTP command or `stabilizer.stop`): locked until reboot.
    pub fn emergency_stop(&mut self) {
        self.emergency_stop = true;
        self.state = SupervisorState::Locked;
    }

    /// Emergency-stop watchdog ping: the first arms it for good.
    pub fn watchdog_ping(&mut self, now_ms: u64) {
        self.watchdog_last_ping_ms = Some(now_ms);
    }

    /// Arm/disarm request; returns (success, is_armed).
    pub fn arm_request(&mut self, arm: bool) -> (bool, bool) {
        use SupervisorState as S;
        match (arm, self.state) {
            (_, S::Locked | S::Crashed | S::PreFlightChecksNotPassed) => (false, self.armed),
            (true, _) => {
                self.armed = true;
                if self.state == S::PreFlightChecksPassed {
                    self.state = S::ReadyToFly;
                }
                (true, true)
            }
            (false, S::Flying | S::WarningLevelOut) => (false, self.armed),
            (false, _) => {
                self.armed = false;
                self.state = S::PreFlightChecksPassed;
                (true, false)
            }
        }
    }

    /// Crash-recovery request; returns (success, !crashed).
    pub fn recover_request(&mut self) -> (bool, bool) {
        if self.state == SupervisorState::Crashed && !self.tumbled {
            self.state = SupervisorState::PreFlightChecksNotPassed;
            return (true, true);
        }
        let ok = self.state != SupervisorState::Crashed;
        (ok, ok)
    }

    /// Track the tumble timers (called every tick with the latest accelerometer).
    pub fn observe_acc(&mut self, now_ms: u64, acc_z_g: f64, enabled: bool) {
        let since = |slot: &mut Option<u64>, below: bool| {
            if below {
                Some(*slot.get_or_insert(now_ms))
            } else {
                *slot = None;
                None
            }
        };
        let slow = since(&mut self.below_slow_since_ms, acc_z_g < TUMBLE_SLOW_G);
        let fast = since(&mut self.below_fast_since_ms, acc_z_g < TUMBLE_FAST_G);
        self.tumbled = enabled
            && (slow.is_some_and(|t| now_ms - t > TUMBLE_SLOW_MS)
                || fast.is_some_and(|t| now_ms - t > TUMBLE_FAST_MS));
    }

    /// One 25 Hz step; returns the new state if it changed.
    pub fn step(&mut self, i: &SupervisorInput, p: &SupervisorParams) -> Option<SupervisorState> {
        use SupervisorState as S;
        let before = self.state;
        if i.motors_running {
            self.last_motors_ms = Some(i.now_ms);
        }
        let flying = self
            .last_motors_ms
            .is_some_and(|t| i.now_ms - t < IS_FLYING_HYSTERESIS_MS);
        if let Some(t) = self.watchdog_last_ping_ms
            && i.now_ms >= t + EMERGENCY_WATCHDOG_MS
        {
            self.emergency_stop = true;
        }
        let tumbled = self.tumbled && p.tumble_check;
        self.state = match self.state {
            _ if self.emergency_stop => S::Locked,
            S::Locked => S::Locked,
            S::PreFlightChecksNotPassed if !tumbled => S::PreFlightChecksPassed,
            S::PreFlightChecksNotPassed => S::PreFlightChecksNotPassed,
            S::PreFlightChecksPassed if tumbled => S::PreFlightChecksNotPassed,
            S::PreFlightChecksPassed if self.armed => S::ReadyToFly,
            S::PreFlightChecksPassed => S::PreFlightChecksPassed,
            S::ReadyToFly if tumbled => S::PreFlightChecksNotPassed,
            S::ReadyToFly if flying => S::Flying,
            S::ReadyToFly => S::ReadyToFly,
            S::Flying | S::WarningLevelOut if tumbled => S::Crashed,
            S::Flying | S::WarningLevelOut if i.setpoint_age_ms > SETPOINT_SHUTDOWN_MS => S::Locked,
            S::Flying | S::WarningLevelOut if !flying => S::Landed,
            S::Flying | S::WarningLevelOut if i.setpoint_age_ms > SETPOINT_LEVEL_OUT_MS => {
                S::WarningLevelOut
            }
            S::Flying | S::WarningLevelOut => S::Flying,
            S::Landed if flying => S::Flying,
            S::Landed if i.now_ms - self.landed_since_ms > p.landed_timeout_ms => {
                S::PreFlightChecksNotPassed
            }
            S::Landed => S::Landed,
            S::Crashed => S::Crashed,
        };
        if self.state == S::Landed && before != S::Landed {
            self.landed_since_ms = i.now_ms;
        }
        (self.state != before).then_some(self.state)
    }

    /// The `supervisor.info` bitfield (CRTP §1.8). HL bits are filled in by the caller.
    pub fn info_bits(&self) -> u16 {
        use SupervisorState as S;
        let mut bits = 0u16;
        let mut set = |bit: u16, on: bool| {
            if on {
                bits |= 1 << bit;
            }
        };
        let armed_state = matches!(
            self.state,
            S::ReadyToFly | S::Flying | S::WarningLevelOut | S::Landed
        );
        set(0, self.state == S::PreFlightChecksPassed || armed_state);
        set(1, self.armed && armed_state);
        set(2, true);
        set(3, self.motors_allowed());
        set(4, self.is_flying());
        set(5, self.tumbled);
        set(6, self.state == S::Locked);
        set(7, self.state == S::Crashed);
        bits
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: SupervisorParams = SupervisorParams {
        tumble_check: true,
        landed_timeout_ms: 3000,
    };

    fn input(now_ms: u64, motors: bool, age: u64) -> SupervisorInput {
        SupervisorInput {
            now_ms,
            motors_running: motors,
            setpoint_age_ms: age,
        }
    }

    #[test]
    fn watchdog_levels_out_then_locks() {
        let mut s = Supervisor::default();
        assert_eq!(
            s.step(&input(0, true, 0), &P),
            Some(SupervisorState::Flying)
        );
        assert_eq!(
            s.step(&input(520, true, 520), &P),
            Some(SupervisorState::WarningLevelOut)
        );
        assert!(s.levelling_out() && s.motors_allowed());
        assert_eq!(
            s.step(&input(560, true, 10), &P),
            Some(SupervisorState::Flying)
        );
        assert_eq!(
            s.step(&input(2600, true, 2040), &P),
            Some(SupervisorState::Locked)
        );
        assert!(!s.motors_allowed());
        assert_eq!(s.step(&input(2640, true, 0), &P), None, "locked for good");
        assert_eq!(s.info_bits() & (1 << 6), 1 << 6);
    }

    #[test]
    fn landing_returns_to_ready_after_the_timeout() {
        let mut s = Supervisor::default();
        s.step(&input(0, true, 0), &P);
        assert_eq!(
            s.step(&input(2040, false, 0), &P),
            Some(SupervisorState::Landed)
        );
        assert_eq!(
            s.step(&input(5080, false, 0), &P),
            Some(SupervisorState::PreFlightChecksNotPassed)
        );
        s.step(&input(5120, false, 0), &P);
        assert_eq!(
            s.step(&input(5160, false, 0), &P),
            Some(SupervisorState::ReadyToFly)
        );
    }

    #[test]
    fn tumble_crashes_a_flying_drone_and_recovery_needs_upright() {
        let mut s = Supervisor::default();
        s.step(&input(0, true, 0), &P);
        for t in 0..=120 {
            s.observe_acc(t, -1.0, true);
        }
        assert!(s.is_tumbled());
        assert_eq!(
            s.step(&input(120, true, 0), &P),
            Some(SupervisorState::Crashed)
        );
        assert_eq!(s.recover_request(), (false, false));
        s.observe_acc(200, 1.0, true);
        assert_eq!(s.recover_request(), (true, true));
    }

    #[test]
    fn emergency_watchdog_fires_one_second_after_the_last_ping() {
        let mut s = Supervisor::default();
        s.watchdog_ping(100);
        assert_eq!(s.step(&input(1080, false, 0), &P), None);
        assert_eq!(
            s.step(&input(1100, false, 0), &P),
            Some(SupervisorState::Locked)
        );
    }
}
