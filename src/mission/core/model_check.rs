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
//! take-off is judged.
//!
//! A third check, on the **thrust** ([`ThrustCheck`]): the position residual is the wrong
//! signal for an integrating loop — the firmware's velocity-z integrator (4.9) takes up a
//! payload and the height strays only while it winds up (measured 5.4 s on board for 30 %
//! more mass) — but the thrust the controller needs to fly says it directly, in either
//! mode. The vertical component of (4.1)'s thrust balance, m·v̇_z = f·cos φ·cos θ − m·g
//! (drag neglected: |v_z| ≲ 0.3 m/s), integrated over a window [t₀, t₁] of flight,
//! gives the mass that flies:
//!
//! m̂ = ∫ f·cos φ·cos θ dt / (g·(t₁ − t₀) + v_z(t₁) − v_z(t₀)),
//!
//! exact for any manoeuvre in the window (the velocity change carries the acceleration), with
//! f the controller's logged thrust (`stabilizer.thrust`) in newtons through the profile's
//! thrust map. The check warns when m̂ differs from the profile's mass by more than
//! [`MASS_TOLERANCE`] (of it) and clears below half that. Samples count only clear of the
//! floor (contact forces: [`LIFTED_M`] above the take-off height). Pure computation; time is
//! mission seconds.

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
    /// The thrust the drone flies on is not what the profile's mass needs (the mass that
    /// flies over the profile's, see [`ThrustCheck`]).
    ThrustDiverged { mass_ratio: f64 },
    /// It is again (within half the tolerance).
    ThrustAgrees { mass_ratio: f64 },
}

/// Warn when the mass that flies differs from the profile's by more than this share of it.
/// A 30 % payload (the case) is twice it; a nominal drone's estimate stays within
/// a few % (module docs; measured in `tests/fly_model_check.rs`).
pub const MASS_TOLERANCE: f64 = 0.15;
/// Thrust samples count this far above the take-off height, m (clear of floor contact, and
/// of most ground effect: for a 23 mm rotor at 5 cm, Cheeseman–Bennett's
/// T_IGE/T_OGE = 1/(1 − (R/4z)²) is 1.013).
pub const LIFTED_M: f64 = 0.05;
/// The thrust check's window of flight, s. Half the position check's second: the balance
/// needs no settling, and the nominal drones' estimate stays within ±1 % over it with
/// `stabilizer.thrust` at 10 Hz (`tests/fly_model_check.rs` prints the spread), so the
/// window sets how soon a payload is seen: [`LIFTED_M`] above the floor plus 80 % of it.
pub const THRUST_WINDOW_S: f64 = 0.5;

/// The thrust check (module docs): the mass that flies, over a window of flight.
#[derive(Clone, Debug)]
pub struct ThrustCheck {
    mass_kg: f64,
    gravity_mps2: f64,
    window_s: f64,
    /// (t s, vertical thrust N, v_z m/s) over the last `window_s` of flight.
    samples: VecDeque<(f64, f64, f64)>,
    warned: bool,
    /// The latest m̂ / m.
    mass_ratio: Option<f64>,
}

impl ThrustCheck {
    /// A check of a drone of `mass_kg` (the profile's) under `gravity_mps2`, over
    /// `window_s` of flight.
    pub fn new(mass_kg: f64, gravity_mps2: f64, window_s: f64) -> Self {
        Self {
            mass_kg,
            gravity_mps2,
            window_s,
            samples: VecDeque::new(),
            warned: false,
            mass_ratio: None,
        }
    }

    /// Forget the window (the drone is on the floor, or a new flight starts).
    pub fn clear(&mut self) {
        self.samples.clear();
    }

    /// A thrust sample at `now_s`: `thrust_n` the controller's collective thrust,
    /// `tilt_cos` = cos φ·cos θ, `vz_mps` the vertical velocity at that instant. Returns a
    /// verdict change once the window holds 80 % of `window_s` of flight.
    pub fn observe(
        &mut self,
        now_s: f64,
        thrust_n: f64,
        tilt_cos: f64,
        vz_mps: f64,
    ) -> Option<Verdict> {
        if ![now_s, thrust_n, tilt_cos, vz_mps]
            .iter()
            .all(|v| v.is_finite())
        {
            return None;
        }
        if self.samples.back().is_some_and(|(t, ..)| *t >= now_s) {
            return None;
        }
        self.samples.push_back((now_s, thrust_n * tilt_cos, vz_mps));
        while self
            .samples
            .front()
            .is_some_and(|(t, ..)| *t < now_s - self.window_s)
        {
            self.samples.pop_front();
        }
        let ratio = self.estimate()? / self.mass_kg;
        self.mass_ratio = Some(ratio);
        let off = (ratio - 1.0).abs();
        if !self.warned && off > MASS_TOLERANCE {
            self.warned = true;
            return Some(Verdict::ThrustDiverged { mass_ratio: ratio });
        }
        if self.warned && off < 0.5 * MASS_TOLERANCE {
            self.warned = false;
            return Some(Verdict::ThrustAgrees { mass_ratio: ratio });
        }
        None
    }

    /// m̂ over the window (module docs; trapezoid rule for the thrust integral), kg; `None`
    /// before 80 % of a window of flight.
    fn estimate(&self) -> Option<f64> {
        let (&(t0, _, v0), &(t1, _, v1)) = (self.samples.front()?, self.samples.back()?);
        let span = t1 - t0;
        if span < 0.8 * self.window_s {
            return None;
        }
        let impulse: f64 = self
            .samples
            .iter()
            .zip(self.samples.iter().skip(1))
            .map(|(a, b)| 0.5 * (a.1 + b.1) * (b.0 - a.0))
            .sum();
        let denominator = self.gravity_mps2 * span + (v1 - v0);
        (denominator > 0.0).then(|| impulse / denominator)
    }

    /// The latest m̂ / m (`None` before a full window).
    pub fn mass_ratio(&self) -> Option<f64> {
        self.mass_ratio
    }

    /// The warning is raised.
    pub fn warned(&self) -> bool {
        self.warned
    }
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
    /// The take-off height, m (thrust samples count [`LIFTED_M`] above it).
    start_z_m: f64,
    /// The thrust check (`None`: not checked).
    thrust: Option<ThrustCheck>,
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
            start_z_m: 0.0,
            thrust: None,
        }
    }

    /// With the thrust check of a drone of `mass_kg` (the profile's), over
    /// [`THRUST_WINDOW_S`].
    pub fn with_thrust(mut self, mass_kg: f64, gravity_mps2: f64) -> Self {
        self.thrust = Some(ThrustCheck::new(mass_kg, gravity_mps2, THRUST_WINDOW_S));
        self
    }

    /// The take-off begins at `now_s` from height `z_m` at rest: the height loop starts there.
    pub fn start(&mut self, now_s: f64, z_m: f64) {
        let mut x = DVector::zeros(self.a_d.nrows());
        x[0] = z_m;
        self.x = Some(x);
        self.samples.clear();
        self.start_s = now_s;
        self.start_z_m = z_m;
        self.judged_since_s = None;
        if let Some(t) = self.thrust.as_mut() {
            t.clear();
        }
    }

    /// The drone is no longer flown on its loop (landing, landed, stopped): stop checking.
    /// The warning state is kept until the next [`Self::start`].
    pub fn stop(&mut self) {
        self.x = None;
        self.samples.clear();
        if let Some(t) = self.thrust.as_mut() {
            t.clear();
        }
    }

    /// A thrust sample at `now_s` ([`ThrustCheck::observe`]) of a drone estimated at height
    /// `z_m`: counted while running and [`LIFTED_M`] above the take-off height (below it the
    /// window is forgotten: the floor may carry part of the weight). Judged from the start of
    /// the take-off in both modes: the balance holds for any controller.
    pub fn observe_thrust(
        &mut self,
        now_s: f64,
        thrust_n: f64,
        tilt_cos: f64,
        z_m: f64,
        vz_mps: f64,
    ) -> Option<Verdict> {
        let lifted = z_m >= self.start_z_m + LIFTED_M;
        let running = self.running();
        let t = self.thrust.as_mut()?;
        if !running || !lifted {
            t.clear();
            return None;
        }
        t.observe(now_s, thrust_n, tilt_cos, vz_mps)
    }

    /// The thrust check's latest m̂ / m (`None`: not checked, or no full window yet).
    pub fn mass_ratio(&self) -> Option<f64> {
        self.thrust.as_ref().and_then(ThrustCheck::mass_ratio)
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

    /// A warning is raised (the position residual's or the thrust's).
    pub fn warned(&self) -> bool {
        self.warned || self.thrust.as_ref().is_some_and(ThrustCheck::warned)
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
    /// A drone of `true_kg` flying v_z(t) = 0.3·sin(2t) tilted 10°, its thrust sampled at
    /// 10 Hz (± `noise` of it, alternating), checked against a profile of 0.029 kg.
    fn fly_thrust(true_kg: f64, noise: f64) -> (ModelCheck, Vec<(f64, Verdict)>) {
        let g = 9.81;
        let mut c = check().with_thrust(0.029, g);
        c.start(0.0, 0.0);
        let tilt = 10f64.to_radians().cos();
        let mut verdicts = vec![];
        for k in 0..40 {
            let t = k as f64 * 0.1;
            let vz = 0.3 * (2.0 * t).sin();
            let az = 0.6 * (2.0 * t).cos();
            let wobble = if k % 2 == 0 { 1.0 + noise } else { 1.0 - noise };
            let f = true_kg * (g + az) / tilt * wobble;
            // On the floor for the first 0.3 s: not counted.
            let z = if t < 0.3 { 0.0 } else { 0.3 };
            if let Some(v) = c.observe_thrust(t, f, tilt, z, vz) {
                verdicts.push((t, v));
            }
        }
        (c, verdicts)
    }

    #[test]
    fn the_thrust_balance_finds_the_mass_that_flies_whatever_the_manoeuvre() {
        let (c, verdicts) = fly_thrust(0.029, 0.0);
        assert!(verdicts.is_empty(), "{verdicts:?}");
        let r = c.mass_ratio().unwrap();
        // The trapezoid rule on a 10 Hz sinusoid at 2 rad/s over 0.5 s: under 1 %.
        assert!((r - 1.0).abs() < 0.01, "{r}");
        // ± 5 % sample noise does not warn either.
        let (c, verdicts) = fly_thrust(0.029, 0.05);
        assert!(verdicts.is_empty() && !c.warned(), "{verdicts:?}");
    }

    #[test]
    fn a_hidden_payload_is_seen_in_the_thrust_after_a_window_of_flight() {
        let (c, verdicts) = fly_thrust(0.029 * 1.3, 0.0);
        let (t, v) = verdicts[0];
        let Verdict::ThrustDiverged { mass_ratio } = v else {
            panic!("{v:?}");
        };
        assert!((mass_ratio - 1.3).abs() < 0.013, "{mass_ratio}");
        // Lifted from 0.3 s; 80 % of the 0.5 s window of flight later.
        assert!((0.65..0.85).contains(&t), "{t}");
        assert!(c.warned() && verdicts.len() == 1, "{verdicts:?}");
        // Not checked while stopped; landed, the window is forgotten.
        let mut c = c;
        c.stop();
        assert_eq!(c.observe_thrust(5.0, 1.0, 1.0, 0.3, 0.0), None);
    }

    #[test]
    fn the_thrust_warning_clears_when_the_mass_fits_again() {
        let g = 9.81;
        let mut c = check().with_thrust(0.029, g);
        c.start(0.0, 0.0);
        let mut seen = vec![];
        for k in 0..60 {
            let t = k as f64 * 0.1;
            let m = if t < 2.0 { 0.029 * 1.3 } else { 0.029 };
            if let Some(v) = c.observe_thrust(t, m * g, 1.0, 0.5, 0.0) {
                seen.push(v);
            }
        }
        assert!(
            matches!(
                seen[..],
                [Verdict::ThrustDiverged { .. }, Verdict::ThrustAgrees { .. }]
            ),
            "{seen:?}"
        );
        assert!(!c.warned());
    }
}
