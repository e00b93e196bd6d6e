//! How a flight ends early: exit events (signals, a lost terminal, a panic — see
//! [`super::exits`]), fatal faults (the recorder or the planner thread failing) and the
//! test-only injected faults ([`super::inject`]) land every airborne drone and end the
//! mission with the reason; plus the per-tick chores that keep the end honest: the
//! emergency-stop watchdog pings and the virtual drones' true states in `/<drone>/truth`.

use crate::record::EventKind;

use super::inject::FaultKind;
use super::runner::Mission;
use super::snapshot::EventLevel;

impl Mission {
    /// End the flight early for `reason` (an exit event or a fatal fault): land every
    /// airborne drone, then end; the report names the reason and counts as failed.
    pub(super) fn end_early(&mut self, reason: String, now_s: f64) {
        if self.fatal.is_some() {
            return;
        }
        let airborne = self.slots.iter().filter(|s| s.flight.airborne()).count();
        self.event(
            EventLevel::Error,
            EventKind::Failsafe,
            None,
            format!("{reason}: landing {airborne} drone(s) and ending the flight"),
        );
        self.fatal = Some(reason);
        self.quit = true;
        self.land_all(now_s);
    }

    /// Injected faults (tests) and the recorder's health: a failed recorder ends the flight.
    pub(super) fn check_faults(&mut self, now_s: f64) {
        if let (Some(f), Some(t0)) = (self.inject, self.first_takeoff_s)
            && now_s - t0 >= f.after_takeoff_s
        {
            self.inject = None;
            match f.kind {
                FaultKind::PlannerPanic => {
                    self.event(
                        EventLevel::Warning,
                        EventKind::Info,
                        None,
                        "injected fault: the planner's next solve panics",
                    );
                    self.planner.inject_panic();
                }
                FaultKind::PlannerLate => {
                    self.event(
                        EventLevel::Warning,
                        EventKind::Info,
                        None,
                        format!(
                            "injected fault: the planner's next {} solves take {:.0} ms longer",
                            super::inject::LATE_SOLVES,
                            super::inject::LATE_EXTRA_MS
                        ),
                    );
                    self.planner.inject_late(super::inject::LATE_SOLVES);
                }
                FaultKind::RecorderError => {
                    self.event(
                        EventLevel::Warning,
                        EventKind::Info,
                        None,
                        "injected fault: the recorder fails",
                    );
                    if let Some(r) = self.logbook.recorder() {
                        r.inject_failure();
                    }
                }
            }
        }
        if self.fatal.is_none() && self.logbook.recorder().is_some_and(|r| r.failed()) {
            self.end_early(
                "the recorder failed (the flight is no longer recorded)".into(),
                now_s,
            );
        }
    }

    /// Ping every connected drone's emergency-stop watchdog (the first ping arms it).
    pub(super) async fn ping_watchdogs(&self) {
        for s in &self.slots {
            if let Some(l) = &s.link {
                let _ = l.cf.supervisor.send_emergency_stop_watchdog().await;
            }
        }
    }

    /// The virtual drones' true states into `/<drone>/truth`.
    pub(super) fn truth_tick(&mut self) {
        if self.truth.is_empty() {
            return;
        }
        let t = self.t_ns();
        for r in self.truth.sample(t) {
            self.logbook.log(t, r);
        }
    }
}
