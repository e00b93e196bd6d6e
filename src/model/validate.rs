//! Prediction error of the linear models against a flown trace: from one observed state,
//! run the reduced planning model (6.9) and the full closed loop it was reduced from open
//! loop under the same x/y velocity references the drone was sent, and measure how far their
//! x/y positions and velocities stray from what was observed afterwards. Two loops: on
//! board, the firmware's PID cascade (4.9) ([`Predictor::new`]); off board, the host LQR
//! (4.12) driven by velocity references ([`Predictor::offboard`],
//! [`super::offboard_loop`]).
//!
//! This is the check behind the planner's use of (6.9): the MPC predicts exactly this way
//! (initial state from the estimate, references as inputs). The flights that produce the
//! traces live in `tests/validate_prediction.rs`; this module is pure computation.
//!
//! Units and frames: SI and radians; world frame x forward, y left, z up; Euler angles
//! [roll, pitch, yaw] ZYX with pitch positive nose down (as the telemetry decodes them).
//! Inputs are world-frame velocity references (m/s), one per sample period `t_s`, held
//! between samples (ZOH, as the setpoint stream holds them). The models are written at yaw 0;
//! both are rotation-invariant in x/y once the tilt is rotated into the world frame
//! ([`PlanningModel::state_from_measurement`]), so any heading works. The full on-board model
//! starts with its seven controller integrators at zero deviation (they are not observable
//! from the telemetry) and its height and yaw references at the observed height and yaw; the
//! full off-board loop with its reference point at the observed position (e = 0, as
//! `control::VelocityReference` starts) and its integral held.

use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use super::hover::idx as h;
use super::offboard_loop::{offboard_loop, offboard_planning_model_lagged};
use super::onboard::{idx as o, onboard_model};
use super::planning::idx as p;
use super::simulate::simulate;
use super::state_space::DiscreteStateSpace;
use super::{ModelError, OffboardPlanningModel, PlanningModel, planning_model};
use crate::vehicle::{FirmwareGains, VehicleParams};

/// One observed state (an estimate or the truth), SI, world frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct ObservedState {
    /// Position, m.
    pub position_m: [f64; 3],
    /// Velocity, m/s.
    pub velocity_mps: [f64; 3],
    /// [roll, pitch, yaw], rad (ZYX; pitch positive nose down).
    pub attitude_rad: [f64; 3],
}

/// The x/y part of a predicted state.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct PlanarState {
    /// x, y position, m.
    pub position_m: [f64; 2],
    /// x, y velocity, m/s.
    pub velocity_mps: [f64; 2],
}

impl From<&ObservedState> for PlanarState {
    fn from(s: &ObservedState) -> Self {
        Self {
            position_m: [s.position_m[0], s.position_m[1]],
            velocity_mps: [s.velocity_mps[0], s.velocity_mps[1]],
        }
    }
}

/// How far a prediction strayed over a horizon.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct PredictionError {
    /// RMS over the samples of the x/y position error norm, m.
    pub rms_position_m: f64,
    /// RMS of the x/y velocity error norm, m/s.
    pub rms_velocity_mps: f64,
    /// Largest x/y position error norm, m.
    pub max_position_m: f64,
    /// Samples compared (the initial one included, as in [`super::AxisReduction`]).
    pub samples: usize,
}

/// Which closed loop the full model is.
#[derive(Clone, Debug)]
enum FullLoop {
    /// (4.9): 16 states, inputs [z_ref, vx_ref, vy_ref, yaw_ref].
    Onboard(DiscreteStateSpace),
    /// The off-board LQR loop: 12 or 15 states, inputs [vx_ref, vy_ref].
    Offboard(DiscreteStateSpace),
}

/// The planning model of a [`Predictor`].
#[derive(Clone, Debug)]
enum Planning {
    /// (6.9) reduced from (4.9) (boxed: its reduction records make it the large one).
    Onboard(Box<PlanningModel>),
    /// The off-board loop's x/y model, reference-point errors included.
    Offboard(OffboardPlanningModel),
}

/// Both models, discretised (ZOH) at the trace's sample period.
#[derive(Clone, Debug)]
pub struct Predictor {
    planning: Planning,
    full: FullLoop,
}

impl Predictor {
    /// Build (6.9) and (4.9) for `vehicle` and `gains`, discretised with step `t_s` seconds.
    pub fn new(
        vehicle: &VehicleParams,
        gains: &FirmwareGains,
        t_s: f64,
    ) -> Result<Self, ModelError> {
        let planning = planning_model(vehicle, gains, t_s)?;
        let onboard = onboard_model(vehicle, gains).discretise(t_s)?;
        Ok(Self {
            planning: Planning::Onboard(Box::new(planning)),
            full: FullLoop::Onboard(onboard),
        })
    }

    /// The off-board pair: the planning model of the LQR loop with gain `k`
    /// ([`super::offboard_planning_model`]) and that loop itself (integral held), step `t_s`. Both
    /// start with the reference point at the observed position (e = 0).
    pub fn offboard(
        vehicle: &VehicleParams,
        k: &DMatrix<f64>,
        t_s: f64,
    ) -> Result<Self, ModelError> {
        Self::offboard_with_lag(vehicle, k, t_s, super::offboard_loop::LOOP_LAG_S)
    }

    /// [`Self::offboard`] with the planning model's rate lag `lag_s` instead of
    /// [`super::offboard_loop::LOOP_LAG_S`] (to show what the lag is worth).
    pub fn offboard_with_lag(
        vehicle: &VehicleParams,
        k: &DMatrix<f64>,
        t_s: f64,
        lag_s: f64,
    ) -> Result<Self, ModelError> {
        let planning = offboard_planning_model_lagged(vehicle, k, t_s, lag_s)?;
        let full = offboard_loop(vehicle, k, true)?.discretise(t_s)?;
        Ok(Self {
            planning: Planning::Offboard(planning),
            full: FullLoop::Offboard(full),
        })
    }

    /// Sample period, s.
    pub fn t_s(&self) -> f64 {
        match &self.planning {
            Planning::Onboard(m) => m.t_s,
            Planning::Offboard(m) => m.t_s,
        }
    }

    /// The reduced on-board planning model (6.9) used (`None` off board: not reduced).
    pub fn planning(&self) -> Option<&PlanningModel> {
        match &self.planning {
            Planning::Onboard(m) => Some(m.as_ref()),
            Planning::Offboard(_) => None,
        }
    }

    /// The reduced model (6.9) from `x0` under `inputs` ([vx_ref, vy_ref] m/s, world):
    /// `inputs.len() + 1` states, the first one `x0`'s.
    pub fn reduced(
        &self,
        x0: &ObservedState,
        inputs: &[[f64; 2]],
    ) -> Result<Vec<PlanarState>, ModelError> {
        let [roll, pitch, yaw] = x0.attitude_rad;
        let u: Vec<DVector<f64>> = inputs.iter().map(|v| DVector::from_row_slice(v)).collect();
        let xs = match &self.planning {
            Planning::Onboard(m) => {
                let s0 = PlanningModel::state_from_measurement(
                    x0.position_m,
                    x0.velocity_mps,
                    roll,
                    pitch,
                    yaw,
                );
                simulate(m.as_ref(), &s0, &u)?
            }
            Planning::Offboard(m) => {
                let s0 = OffboardPlanningModel::state_from_measurement(
                    x0.position_m,
                    x0.velocity_mps,
                    x0.attitude_rad,
                    None,
                );
                simulate(m, &s0, &u)?
            }
        };
        Ok(xs
            .iter()
            .map(|s| PlanarState {
                position_m: [s[p::X], s[p::Y]],
                velocity_mps: [s[p::VX], s[p::VY]],
            })
            .collect())
    }

    /// The full closed loop from `x0` under `inputs`: `inputs.len() + 1` states. On board
    /// (4.9): controller integrators at zero deviation, height and yaw references held at
    /// `x0`'s; off board: reference point at `x0` (e = 0), integral held at zero.
    pub fn full(
        &self,
        x0: &ObservedState,
        inputs: &[[f64; 2]],
    ) -> Result<Vec<PlanarState>, ModelError> {
        let [roll, pitch, yaw] = x0.attitude_rad;
        let tilt =
            PlanningModel::state_from_measurement(x0.position_m, x0.velocity_mps, roll, pitch, yaw);
        let model = match &self.full {
            FullLoop::Onboard(m) | FullLoop::Offboard(m) => m,
        };
        let mut s0 = DVector::<f64>::zeros(model.a_d.nrows());
        s0[h::X] = x0.position_m[0];
        s0[h::Y] = x0.position_m[1];
        s0[h::Z] = x0.position_m[2];
        s0[h::VX] = x0.velocity_mps[0];
        s0[h::VY] = x0.velocity_mps[1];
        s0[h::VZ] = x0.velocity_mps[2];
        s0[h::PITCH] = tilt[p::PITCH];
        s0[h::ROLL] = tilt[p::ROLL];
        // Yaw in the heading frame: zero deviation from its (held) reference.
        s0[h::YAW] = 0.0;
        let onboard = matches!(self.full, FullLoop::Onboard(_));
        let u: Vec<DVector<f64>> = inputs
            .iter()
            .map(|v| {
                if onboard {
                    let mut u = DVector::zeros(model.b_d.ncols());
                    u[o::U_Z_REF] = x0.position_m[2];
                    u[o::U_VX_REF] = v[0];
                    u[o::U_VY_REF] = v[1];
                    u[o::U_YAW_REF] = 0.0;
                    u
                } else {
                    // Off board the height error e_z starts at zero (held reference).
                    DVector::from_row_slice(v)
                }
            })
            .collect();
        let xs = simulate(model, &s0, &u)?;
        Ok(xs
            .iter()
            .map(|s| PlanarState {
                position_m: [s[h::X], s[h::Y]],
                velocity_mps: [s[h::VX], s[h::VY]],
            })
            .collect())
    }
}

/// Error of `predicted` against `observed` (same sample grid, both starting at the initial
/// sample) over the first `horizon_s` seconds at period `t_s`: `round(horizon_s / t_s) + 1`
/// samples, fewer if either sequence is shorter.
pub fn prediction_error(
    predicted: &[PlanarState],
    observed: &[PlanarState],
    horizon_s: f64,
    t_s: f64,
) -> PredictionError {
    let wanted = if horizon_s.is_finite() && t_s.is_finite() && t_s > 0.0 && horizon_s >= 0.0 {
        (horizon_s / t_s).round() as usize + 1
    } else {
        0
    };
    let n = wanted.min(predicted.len()).min(observed.len());
    if n == 0 {
        return PredictionError::default();
    }
    let norm = |a: [f64; 2], b: [f64; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
    let (mut sp, mut sv, mut max) = (0.0, 0.0, 0.0f64);
    for (a, b) in predicted.iter().zip(observed).take(n) {
        let ep = norm(a.position_m, b.position_m);
        let ev = norm(a.velocity_mps, b.velocity_mps);
        sp += ep * ep;
        sv += ev * ev;
        max = max.max(ep);
    }
    PredictionError {
        rms_position_m: (sp / n as f64).sqrt(),
        rms_velocity_mps: (sv / n as f64).sqrt(),
        max_position_m: max,
        samples: n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn predictor() -> Predictor {
        Predictor::new(&VehicleParams::default(), &FirmwareGains::default(), 0.01).unwrap()
    }

    #[test]
    fn at_rest_with_zero_references_both_models_stay_put() {
        let pr = predictor();
        let x0 = ObservedState {
            position_m: [0.4, -0.3, 0.5],
            ..ObservedState::default()
        };
        for pred in [
            pr.reduced(&x0, &[[0.0; 2]; 100]).unwrap(),
            pr.full(&x0, &[[0.0; 2]; 100]).unwrap(),
        ] {
            assert_eq!(pred.len(), 101);
            let last = pred[100];
            assert!((last.position_m[0] - 0.4).abs() < 1e-12);
            assert!((last.position_m[1] + 0.3).abs() < 1e-12);
        }
    }

    #[test]
    fn the_reduction_tracks_the_full_model_at_any_heading() {
        let pr = predictor();
        // The references are world-frame: both models move +x / −y whatever the heading,
        // and the world-frame tilt keeps them in step.
        for yaw in [0.0, 1.2, -2.5] {
            let x0 = ObservedState {
                position_m: [0.0, 0.0, 0.5],
                attitude_rad: [0.0, 0.0, yaw],
                ..ObservedState::default()
            };
            let u = vec![[0.3, -0.2]; 300];
            let red = pr.reduced(&x0, &u).unwrap();
            let full = pr.full(&x0, &u).unwrap();
            let e = prediction_error(&red, &full, 3.0, 0.01);
            assert_eq!(e.samples, 301);
            assert!(e.rms_position_m < 1e-3, "{e:?}");
            assert!(red[300].position_m[0] > 0.5 && red[300].position_m[1] < -0.3);
        }
    }

    #[test]
    fn a_tilted_start_means_the_same_acceleration_in_both_models() {
        let pr = predictor();
        // Pitched nose down (+x acceleration) and rolled right (positive roll: −y).
        let x0 = ObservedState {
            attitude_rad: [0.05, 0.05, 0.0],
            ..ObservedState::default()
        };
        let red = pr.reduced(&x0, &[[0.0; 2]; 5]).unwrap();
        let full = pr.full(&x0, &[[0.0; 2]; 5]).unwrap();
        for pred in [red, full] {
            assert!(pred[5].velocity_mps[0] > 0.0 && pred[5].velocity_mps[1] < 0.0);
        }
    }

    #[test]
    fn error_counts_the_initial_sample_and_stops_at_the_shorter_sequence() {
        let a = vec![PlanarState::default(); 11];
        let mut b = a.clone();
        for s in &mut b {
            s.position_m = [0.003, 0.004];
            s.velocity_mps = [0.0, 0.02];
        }
        let e = prediction_error(&a, &b, 1.0, 0.1);
        assert_eq!(e.samples, 11);
        assert!((e.rms_position_m - 0.005).abs() < 1e-12);
        assert!((e.max_position_m - 0.005).abs() < 1e-12);
        assert!((e.rms_velocity_mps - 0.02).abs() < 1e-12);
        assert_eq!(prediction_error(&a, &b[..4], 1.0, 0.1).samples, 4);
        assert_eq!(prediction_error(&a, &b, f64::NAN, 0.1).samples, 0);
    }
}
