//! The one error type of [`crate::model`]: bad input (wrong sizes, non-finite numbers, a
//! sample time that is not positive, an unstabilisable pair) and numerical breakdown.
//! Models that are well posed never produce one.

use thiserror::Error;

/// Why a model, discretisation or Riccati solve could not be produced.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum ModelError {
    /// A matrix or vector has the wrong shape.
    #[error("{what}: expected {expected}, got {got}")]
    Dimension {
        what: &'static str,
        expected: String,
        got: String,
    },
    /// A matrix or vector contains NaN or ±∞.
    #[error("{what} contains a non-finite value")]
    NonFinite { what: &'static str },
    /// The sample time is not a finite positive number of seconds.
    #[error("sample time {t_s} s must be finite and > 0")]
    SampleTime { t_s: f64 },
    /// A weight matrix is not symmetric positive (semi-)definite.
    #[error("{what} must be symmetric positive {kind}")]
    NotPositive {
        what: &'static str,
        kind: &'static str,
    },
    /// A mode that is not asymptotically stable cannot be influenced by the input
    /// (the PBH rank test fails at this eigenvalue).
    #[error(
        "(A, B) is not stabilisable: the mode at λ = {re:.6} {im:+.6}i cannot be moved by the input"
    )]
    NotStabilisable { re: f64, im: f64 },
    /// A mode that is not asymptotically stable is invisible to the state weight Q.
    #[error("(A, Q) is not detectable: the mode at λ = {re:.6} {im:+.6}i is not penalised by Q")]
    NotDetectable { re: f64, im: f64 },
    /// An iteration stopped without meeting its tolerance.
    #[error(
        "{what} did not converge in {iterations} iterations (last relative change {change:.3e})"
    )]
    NoConvergence {
        what: &'static str,
        iterations: usize,
        change: f64,
    },
    /// A matrix that must be invertible is (numerically) singular.
    #[error("{what} is singular")]
    Singular { what: &'static str },
    /// A number is finite but far outside what the computation can represent.
    #[error("{what}: {reason}")]
    OutOfRange { what: &'static str, reason: String },
    /// A model that must be stable (apart from named integrators) is not.
    #[error("{what}: {reason}")]
    Unstable { what: &'static str, reason: String },
}
