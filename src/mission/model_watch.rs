//! The live model check in the mission (the rule: [`super::core::model_check`]): at every
//! control tick of an airborne drone, its newest estimate against the mode's height loop
//! (started at take-off, stepped with the height reference sent) and against the plan's
//! prediction for this instant; a warning event when the model no longer describes the
//! drone (and an info when it does again); `/<drone>/prediction` at 10 Hz while judged
//! (on board from the end of the take-off, off board from its start); the planner panel's
//! model line reads the checks. The thrust check (`core::model_check::ThrustCheck`) runs on
//! each status sample (`stabilizer.thrust`, 10 Hz) of an airborne drone, with its newest
//! estimate's attitude and vertical velocity.
//!
//! Units: m, s (mission time); world frame.

use crate::record::foxglove::Time;
use crate::record::types::PredictionCheck;
use crate::record::{EventKind, Record};

use super::core::DroneFlight;
use super::core::model_check::{
    MASS_TOLERANCE, ModelCheck, ModelCheckRules, THRUST_WINDOW_S, Verdict,
};
use super::runner::Mission;
use super::snapshot::EventLevel;
use super::telemetry::{StateSample, StatusSample};
use crate::profile::FlightMode;

/// `/<drone>/prediction` period, s.
const LOG_PERIOD_S: f64 = 0.1;

impl Mission {
    /// The plan's predicted x/y of drone `i` at `t_s` (its positions interpolated; `None`
    /// when no plan drives the drone or `t_s` is outside the plan).
    fn planned_xy(&self, i: usize, t_s: f64) -> Option<[f64; 2]> {
        let s = &self.slots[i];
        let driven = self.planner_on
            && !self.obstacle_hold
            && s.flight == DroneFlight::Flying
            && s.plan_cmd.is_some();
        if !driven || s.plan_m.len() < 2 {
            return None;
        }
        let f = (t_s - s.plan_t0_s) / self.planner.period_s();
        let last = s.plan_m.len() - 1;
        if !(0.0..=last as f64).contains(&f) {
            return None;
        }
        let k = (f.floor() as usize).min(last - 1);
        let a = f - k as f64;
        let (p, q) = (s.plan_m[k], s.plan_m[k + 1]);
        Some([p[0] + a * (q[0] - p[0]), p[1] + a * (q[1] - p[1])])
    }

    /// One control tick of drone `i`'s model check: `state` its fresh estimate (if any),
    /// `z_ref_m` the height reference sent at this tick.
    pub(super) fn check_model(
        &mut self,
        i: usize,
        now_s: f64,
        state: Option<StateSample>,
        z_ref_m: f64,
    ) {
        let flight = self.slots[i].flight;
        let from_z = match flight {
            DroneFlight::TakingOff { from_z_m, .. } => Some(from_z_m),
            DroneFlight::Flying => None,
            _ => {
                if let Some(c) = self.slots[i].model_check.as_mut() {
                    c.stop();
                }
                return;
            }
        };
        let rules = ModelCheckRules {
            window_s: self.profile.flight.model_check_window_s,
            threshold_m: self.profile.flight.model_check_rms_m,
        };
        if !self.slots[i]
            .model_check
            .as_ref()
            .is_some_and(ModelCheck::running)
        {
            // Start at the take-off (a drone found flying without a check starts where it is).
            let Ok(loop_d) = self.plan_models.height(self.mode) else {
                return;
            };
            let z0 = from_z
                .or(state.map(|s| s.position_m[2]))
                .unwrap_or(0.0)
                .max(0.0);
            let v = &self.profile.vehicle;
            let mut c = ModelCheck::new(loop_d, rules).with_thrust(v.mass_kg, v.gravity_mps2);
            c.start(now_s, z0);
            self.slots[i].model_check = Some(c);
        }
        let predicted_xy = state.and_then(|_| self.planned_xy(i, now_s));
        let mode = self.mode;
        let slot = &mut self.slots[i];
        let new_estimate = state.is_some() && slot.state_t_s > slot.model_seen_t_s;
        let Some(check) = slot.model_check.as_mut() else {
            return;
        };
        let mut verdict = None;
        if let (Some(st), true) = (state, new_estimate) {
            slot.model_seen_t_s = slot.state_t_s;
            // On board the take-off is not judged (`core::model_check`: the firmware's
            // take-off is not linear); off board the LQR's is.
            let judge = flight == DroneFlight::Flying || mode == FlightMode::Offboard;
            verdict = check.observe(now_s, st.position_m, predicted_xy, judge);
        }
        check.step(z_ref_m);
        // Logged (and shown) while judged: an unjudged take-off says nothing of the model.
        let residual = check.residual().filter(|_| check.judging());
        let warned = check.warned();
        let mass_ratio = check.mass_ratio();
        let log_due = now_s - slot.model_logged_t_s >= LOG_PERIOD_S - 1e-9;
        if let (true, Some(r)) = (log_due, residual) {
            slot.model_logged_t_s = now_s;
            let t = self.t_ns();
            let drone = self.slots[i].cfg.name.clone();
            self.logbook.log(
                t,
                Record::Prediction {
                    drone,
                    msg: PredictionCheck {
                        timestamp: Time::from_ns(t),
                        model: mode_name(mode).into(),
                        rms_xy_m: r.xy_m,
                        rms_z_m: r.z_m,
                        rms_m: r.total_m,
                        window_s: rules.window_s,
                        threshold_m: rules.threshold_m,
                        warning: warned,
                        mass_ratio,
                    },
                },
            );
        }
        if let Some(v) = verdict {
            self.model_event(i, v, rules);
        }
    }

    /// A status sample of drone `i` at `now_s`: its logged thrust through the thrust check,
    /// with the newest estimate (if it is fresh: the state block is faster than the status
    /// block, so the two are at most a telemetry period apart).
    pub(super) fn check_thrust(&mut self, i: usize, now_s: f64, status: StatusSample) {
        const FRESH_S: f64 = 0.1;
        let rules = ModelCheckRules {
            window_s: self.profile.flight.model_check_window_s,
            threshold_m: self.profile.flight.model_check_rms_m,
        };
        let thrust_n = self.thrust_map.newtons(status.thrust_cmd);
        let slot = &mut self.slots[i];
        let (Some(st), Some(check)) = (slot.state, slot.model_check.as_mut()) else {
            return;
        };
        if now_s - slot.state_t_s > FRESH_S {
            return;
        }
        let tilt_cos = st.attitude_rad[0].cos() * st.attitude_rad[1].cos();
        let verdict = check.observe_thrust(
            now_s,
            thrust_n,
            tilt_cos,
            st.position_m[2],
            st.velocity_mps[2],
        );
        if let Some(v) = verdict {
            self.model_event(i, v, rules);
        }
    }

    /// The event of a verdict change of drone `i`'s model check.
    fn model_event(&mut self, i: usize, verdict: Verdict, rules: ModelCheckRules) {
        let mode = self.mode;
        let mass_kg = self.profile.vehicle.mass_kg;
        let xy = |r: &super::core::model_check::Residual| {
            r.xy_m
                .map_or("no plan".to_string(), |v| format!("{:.3} m", v))
        };
        match verdict {
            Verdict::Diverged(r) => self.event(
                EventLevel::Warning,
                EventKind::Model,
                Some(i),
                format!(
                    "the {} model no longer describes this drone: measured − predicted RMS {:.3} m over {:.1} s (height {:.3} m, x/y {}) > {:.3} m — a payload, a worn motor or wrong gains?",
                    mode_name(mode),
                    r.total_m,
                    rules.window_s,
                    r.z_m,
                    xy(&r),
                    rules.threshold_m
                ),
            ),
            Verdict::Agrees(r) => self.event(
                EventLevel::Info,
                EventKind::Model,
                Some(i),
                format!(
                    "the {} model describes this drone again: RMS {:.3} m",
                    mode_name(mode),
                    r.total_m
                ),
            ),
            Verdict::ThrustDiverged { mass_ratio } => self.event(
                EventLevel::Warning,
                EventKind::Model,
                Some(i),
                format!(
                    "the {} model no longer describes this drone: it flies on the thrust of {:.0} % of the profile's mass ({:.1} g of {:.1} g, over {:.1} s of flight; tolerance ±{:.0} %) — a payload, a worn motor or a wrong thrust map?",
                    mode_name(mode),
                    100.0 * mass_ratio,
                    1e3 * mass_ratio * mass_kg,
                    1e3 * mass_kg,
                    THRUST_WINDOW_S,
                    100.0 * MASS_TOLERANCE
                ),
            ),
            Verdict::ThrustAgrees { mass_ratio } => self.event(
                EventLevel::Info,
                EventKind::Model,
                Some(i),
                format!(
                    "the {} model's mass fits this drone again: it flies on the thrust of {:.0} % of it",
                    mode_name(mode),
                    100.0 * mass_ratio
                ),
            ),
        }
    }
}

fn mode_name(mode: crate::profile::FlightMode) -> &'static str {
    match mode {
        crate::profile::FlightMode::Onboard => "onboard",
        crate::profile::FlightMode::Offboard => "offboard",
    }
}
