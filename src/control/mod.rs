//! Host-side controllers for off-board mode (seed Section 4.3.1): the LQR/LQI on the hover
//! model, thrust maps, and the conversion to and from the legacy RPYT rate-mode setpoint.
//!
//! Pure computation — no I/O, no async, no clocks: callers pass measurements, references
//! and dt. SI units and radians inside; [`rpyt`] and [`thrust`] are the only places that
//! know degrees, legacy signs and 16-bit thrust.

mod config;
pub mod offboard;
pub mod rpyt;
pub mod thrust;

use thiserror::Error;

use crate::config::ConfigProblem;
use crate::model::ModelError;

pub use config::{LqrConfig, ThrustMapKind};
pub use offboard::{
    LqrDesign, Measured, OffboardLqr, OffboardOutput, OffboardStatus, Reference, VelocityReference,
    design,
};
pub use rpyt::{RateThrust, RpytSetpoint, firmware_targets, from_rpyt, to_rpyt, wire_payload};
pub use thrust::ThrustMap;

/// Why a controller could not be built.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum ControlError {
    /// The `[lqr]` configuration is invalid.
    #[error("invalid [lqr] settings: {}", .0.iter().map(|p| p.to_string()).collect::<Vec<_>>().join("; "))]
    Config(Vec<ConfigProblem>),
    /// The drone cannot hover within the configured thrust bounds.
    #[error("hover thrust {hover_n:.3} N is outside lqr thrust bounds {min_n:.3} … {max_n:.3} N")]
    HoverOutsideBounds {
        hover_n: f64,
        min_n: f64,
        max_n: f64,
    },
    /// The Riccati design failed.
    #[error("LQR design: {0}")]
    Design(#[from] ModelError),
}
