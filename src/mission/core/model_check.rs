//! The model checked live: per drone, how far the measured state is from what the model of
//! the mode being flown predicted for this instant, as an RMS over the last `window_s`
//! seconds, and whether the model still describes the drone (a payload, a worn motor, wrong
//! gains make it stop doing so).
//!
//! Two predictions, both from the closed loop of the mode flown:
//! - **height**: the mode's height loop ([`crate::model::height`]: on board the firmware's
//!   z PIDs of (4.9), off board the LQR's thrust row (4.12)) simulated from the take-off on,
//!   one step per control tick, driven by the height references actually sent;
//! - **x/y**: the plan's own prediction — the latest plan's positions (from the planning
//!   model (6.9) of the mode) interpolated at this instant. The delay-compensated plan
//!   starts at the instant it arrives and its first input is what is flown until the next,
//!   so this is the planner's prediction with the inputs actually flown. Without a plan
//!   (take-off, hold) there is no x/y prediction and only the height counts.
//!
//! Residual r = measured − predicted (m); the check keeps (t, r_xy², r_z²) for the last
//! `window_s` and reports their RMS. A warning is raised when the RMS of the 3-D residual
//! exceeds `threshold_m` with at least half a window of samples, and cleared when it falls
//! below half the threshold (hysteresis). The caller says when the verdict counts
//! ([`ModelCheck::observe`]'s `judge`): the on-board height loop (4.9) is linear and the
//! firmware's take-off is not (its z PIDs and thrust limits from the floor: nominal drones
//! stray 30–45 mm from it on the take-off ramp), so on board only the flight after the
//! take-off is judged. Pure computation; time is mission seconds.

use std::collections::VecDeque;

use nalgebra::{DMatrix, DVector};

use crate::model::DiscreteStateSpace;

/// The check's settings (`[flight] model_check_*`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelCheckRules {
    /// RMS window, s.
    pub window_s: f64,
    /// Warn above this RMS of the 3-D residual, m.
    pub threshold_m: f64,
}

/// RMS residuals over the window, m.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Residual {
    /// Horizontal (samples with a plan only; `None`: none in the window).
    pub xy_m: Option<f64>,
    pub z_m: f64,
    /// √(xy² + z²) over all samples (xy counted as 0 where there was no plan).
    pub total_m: f64,
    /// Samples in the window.
    pub samples: usize,
}

/// A change of the check's verdict.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Verdict {
    /// The model no longer describes the drone: the RMS is over the threshold.
    Diverged(Residual),
    /// It does again (below half the threshold).
    Agrees(Residual),
}

/// See the module docs. One per drone.
#[derive(Clone, Debug)]
pub struct ModelCheck {
    a_d: DMatrix<f64>,
    b_d: DMatrix<f64>,
    /// The height loop's state (`None`: not airborne).
    x: Option<DVector<f64>>,
    rules: ModelCheckRules,
    samples: VecDeque<(f64, Option<f64>, f64)>,
    start_s: f64,
    /// Since when the verdict counts (see [`Self::observe`]).
    judged_since_s: Option<f64>,
    warned: bool,
    /// Largest RMS (3-D) reported over the flight, m.
    worst_m: Option<f64>,
}

impl ModelCheck {
    /// A check predicting the height with `height_loop` (discretised at the control period;
    /// state 0 is the height, input 0 the height reference).
    pub fn new(height_loop: &DiscreteStateSpace, rules: ModelCheckRules) -> Self {
        Self {
            a_d: height_loop.a_d.clone(),
            b_d: height_loop.b_d.clone(),
            x: None,
            rules,
            samples: VecDeque::new(),
            start_s: 0.0,
            judged_since_s: None,
            warned: false,
            worst_m: None,
        }
    }

    /// The take-off begins at `now_s` from height `z_m` at rest: the height loop starts there.
    pub fn start(&mut self, now_s: f64, z_m: f64) {
        let mut x = DVector::zeros(self.a_d.nrows());
        x[0] = z_m;
        self.x = Some(x);
        self.samples.clear();
        self.start_s = now_s;
        self.judged_since_s = None;
    }

    /// The drone is no longer flown on its loop (landing, landed, stopped): stop checking.
    /// The warning state is kept until the next [`Self::start`].
    pub fn stop(&mut self) {
        self.x = None;
        self.samples.clear();
    }

    /// Running (airborne, between `start` and `stop`).
    pub fn running(&self) -> bool {
        self.x.is_some()
    }

    /// The predicted height now, m.
    pub fn predicted_z_m(&self) -> Option<f64> {
        self.x.as_ref().map(|x| x[0])
    }

    /// One control tick of the height loop with the reference `z_ref_m` sent at it, over
    /// one control period (the loop's discretisation step).
    pub fn step(&mut self, z_ref_m: f64) {
        if let Some(x) = self.x.as_mut()
            && z_ref_m.is_finite()
        {
            let u = DVector::from_element(self.b_d.ncols(), z_ref_m);
            *x = &self.a_d * &*x + &self.b_d * u;
        }
    }

    /// A fresh estimate at `now_s`: measured position `position_m`, the plan's predicted x/y
    /// for this instant (if a plan drives the drone); `judge`: whether the verdict counts now
    /// (unjudged samples are reported in the RMS; when judging starts the window starts
    /// afresh, and the first verdict comes half a window later). Returns a verdict change.
    pub fn observe(
        &mut self,
        now_s: f64,
        position_m: [f64; 3],
        predicted_xy_m: Option<[f64; 2]>,
        judge: bool,
    ) -> Option<Verdict> {
        let z = self.predicted_z_m()?;
        if !position_m.iter().all(|v| v.is_finite()) {
            return None;
        }
        let rz = position_m[2] - z;
        let rxy = predicted_xy_m.map(|p| (position_m[0] - p[0]).hypot(position_m[1] - p[1]));
        self.samples.push_back((now_s, rxy, rz));
        while self
            .samples
            .front()
            .is_some_and(|(t, ..)| *t < now_s - self.rules.window_s)
        {
            self.samples.pop_front();
        }
        if !judge {
            self.judged_since_s = None;
            return None;
        }
        if self.judged_since_s.is_none() {
            // Judging starts: the window starts afresh (what came before is not judged).
            self.judged_since_s = Some(now_s);
            self.samples.retain(|(t, ..)| *t >= now_s);
        }
        let since = self.judged_since_s.unwrap_or(now_s);
        let r = self.residual()?;
        self.worst_m = Some(self.worst_m.map_or(r.total_m, |w| w.max(r.total_m)));
        // Half a window of samples before judging (a window just started says little).
        if now_s - since < 0.5 * self.rules.window_s {
            return None;
        }
        if !self.warned && r.total_m > self.rules.threshold_m {
            self.warned = true;
            return Some(Verdict::Diverged(r));
        }
        if self.warned && r.total_m < 0.5 * self.rules.threshold_m {
            self.warned = false;
            return Some(Verdict::Agrees(r));
        }
        None
    }

    /// The RMS residuals over the window (`None`: no samples).
    pub fn residual(&self) -> Option<Residual> {
        let n = self.samples.len();
        if n == 0 {
            return None;
        }
        let (mut sxy, mut nxy, mut sz) = (0.0, 0usize, 0.0);
        for (_, rxy, rz) in &self.samples {
            if let Some(e) = rxy {
                sxy += e * e;
                nxy += 1;
            }
            sz += rz * rz;
        }
        Some(Residual {
            xy_m: (nxy > 0).then(|| (sxy / nxy as f64).sqrt()),
            z_m: (sz / n as f64).sqrt(),
            total_m: ((sxy + sz) / n as f64).sqrt(),
            samples: n,
        })
    }

    /// The verdict counts now (see [`Self::observe`]).
    pub fn judging(&self) -> bool {
        self.judged_since_s.is_some()
    }

    /// The warning is raised.
    pub fn warned(&self) -> bool {
        self.warned
    }

    /// Largest RMS judged over the flight so far, m.
    pub fn worst_m(&self) -> Option<f64> {
        self.worst_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A first-order height loop ż = (z_ref − z)/τ at 10 ms.
    fn check() -> ModelCheck {
        let tau = 0.5;
        let a = (-0.01f64 / tau).exp();
        let loop_d = DiscreteStateSpace {
            a_d: DMatrix::from_element(1, 1, a),
            b_d: DMatrix::from_element(1, 1, 1.0 - a),
            c: DMatrix::identity(1, 1),
            t_s: 0.01,
            states: vec!["z_m"],
            inputs: vec!["z_ref_m"],
            outputs: vec!["z_m"],
        };
        ModelCheck::new(
            &loop_d,
            ModelCheckRules {
                window_s: 1.0,
                threshold_m: 0.03,
            },
        )
    }

    #[test]
    fn a_drone_that_follows_its_model_raises_nothing() {
        let mut c = check();
        c.start(0.0, 0.0);
        let mut z = 0.0;
        for k in 0..400 {
            c.step(0.5);
            z = c.predicted_z_m().unwrap() + 0.002 * ((k % 7) as f64 - 3.0) / 3.0;
            let t = k as f64 * 0.01;
            assert_eq!(c.observe(t, [0.0, 0.0, z], Some([0.001, 0.0]), true), None);
        }
        let r = c.residual().unwrap();
        assert!(r.total_m < 0.003 && r.xy_m.unwrap() < 0.0011, "{r:?} {z}");
    }

    #[test]
    fn a_sagging_drone_is_reported_then_cleared() {
        let mut c = check();
        c.start(0.0, 0.0);
        let mut first = None;
        for k in 0..600 {
            c.step(0.5);
            let t = k as f64 * 0.01;
            // 10 cm short of the model for 3 s, then on it.
            let sag = if t < 3.0 { 0.1 } else { 0.0 };
            let z = c.predicted_z_m().unwrap() - sag;
            if let Some(v) = c.observe(t, [0.0, 0.0, z], None, true) {
                first.get_or_insert((t, v));
                if t > 3.0 {
                    assert!(matches!(v, Verdict::Agrees(_)), "{v:?}");
                }
            }
        }
        let (t, v) = first.expect("a warning");
        assert!(
            matches!(v, Verdict::Diverged(_)) && (0.5..0.6).contains(&t),
            "{t} {v:?}"
        );
        assert!(!c.warned());
        assert!(c.worst_m().unwrap() > 0.09);
        c.stop();
        assert!(!c.running() && c.residual().is_none());
    }
}
