//! Linearised Crazyflie models and the numerics around them.
//!
//! - [`hover`]: the outer-loop hover model (4.7a)/(4.8a), 9 states, thrust + body-rate inputs;
//! - [`onboard`]: the full on-board closed loop (4.9), 16 states, reference inputs;
//! - [`planning`]: the reduced per-axis planning model (6.9)–(6.11) for the MPC;
//! - [`height`]: each mode's height loop, for the live model check;
//! - [`offboard_loop`]: the off-board LQR (4.12) loop driven by velocity references, and its
//!   x/y planning model (6.9)–(6.11) plus the host's reference-point errors;
//! - [`c2d`] (ZOH discretisation), [`dare`] / [`care`] (Riccati, (6.31) and (4.12)),
//!   [`simulate`] and small linear-algebra helpers;
//! - [`report`]: everything above as one printable / JSON report (`cfswarm model`);
//! - [`validate`]: prediction error of (6.9) and (4.9) against a flown trace.
//!
//! Pure computation, no I/O. Units are SI and radians throughout (world frame x forward,
//! y left, z up); the only firmware units are the gains in [`crate::vehicle::FirmwareGains`],
//! converted where the on-board model is built. Matrices are `nalgebra::DMatrix<f64>`.

mod c2d;
mod error;
pub mod height;
pub mod hover;
mod linalg;
pub mod offboard_loop;
pub mod onboard;
pub mod planning;
mod report;
mod riccati;
mod simulate;
mod state_space;
pub mod validate;

pub use c2d::c2d;
pub use error::ModelError;
pub use hover::hover_model;
pub use linalg::{
    eigenvalues, lyapunov_continuous, lyapunov_discrete, max_real_part, spectral_radius,
};
pub use offboard_loop::{
    OffboardPlanningModel, offboard_loop, offboard_planning_model, offboard_planning_model_lagged,
};
pub use onboard::{onboard_model, onboard_model_with_thrust_slope};
pub use planning::{AxisReduction, PlanningModel, planning_model};
pub use report::{LqrSection, ModelReport, ModelSection, report};
pub use riccati::{
    CareSolution, DareSolution, RiccatiSolution, care, care_residual, dare, dare_residual, lqr,
};
pub use simulate::{LinearDiscrete, rms_difference, simulate, step_response};
pub use state_space::{DiscreteStateSpace, Eigenvalue, StateSpace};
