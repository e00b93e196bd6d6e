//! A named continuous-time linear model ẋ = Ax + Bu, y = Cx, and its ZOH discretisation.
//! The names carry units (`vx_mps`, `pitch_rad`, …) so reports and tests can say which
//! state is which; every model of this module is one of these.

use nalgebra::{Complex, DMatrix};
use serde::Serialize;

use super::ModelError;
use super::c2d::c2d;
use super::linalg::eigenvalues;

/// Continuous-time linear model with named states, inputs and outputs.
#[derive(Clone, Debug, PartialEq)]
pub struct StateSpace {
    /// State matrix A (n × n), 1/s.
    pub a: DMatrix<f64>,
    /// Input matrix B (n × m).
    pub b: DMatrix<f64>,
    /// Output matrix C (p × n).
    pub c: DMatrix<f64>,
    /// State names with units, in order.
    pub states: Vec<&'static str>,
    /// Input names with units, in order.
    pub inputs: Vec<&'static str>,
    /// Output names with units, in order.
    pub outputs: Vec<&'static str>,
}

/// ZOH discretisation of a [`StateSpace`]: x(k+1) = A_d x(k) + B_d u(k), y = C x.
#[derive(Clone, Debug, PartialEq)]
pub struct DiscreteStateSpace {
    pub a_d: DMatrix<f64>,
    pub b_d: DMatrix<f64>,
    pub c: DMatrix<f64>,
    /// Sample time, s.
    pub t_s: f64,
    pub states: Vec<&'static str>,
    pub inputs: Vec<&'static str>,
    pub outputs: Vec<&'static str>,
}

/// An eigenvalue as plain numbers (for reports and JSON).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Eigenvalue {
    pub re: f64,
    pub im: f64,
}

impl From<Complex<f64>> for Eigenvalue {
    fn from(c: Complex<f64>) -> Self {
        Self { re: c.re, im: c.im }
    }
}

impl StateSpace {
    /// Number of states n.
    pub fn n_states(&self) -> usize {
        self.a.nrows()
    }

    /// Number of inputs m.
    pub fn n_inputs(&self) -> usize {
        self.b.ncols()
    }

    /// Index of the state called `name`.
    pub fn state_index(&self, name: &str) -> Option<usize> {
        self.states.iter().position(|s| *s == name)
    }

    /// Eigenvalues of A, sorted by real part.
    pub fn eigenvalues(&self) -> Result<Vec<Complex<f64>>, ModelError> {
        eigenvalues(&self.a)
    }

    /// ZOH discretisation with sample time `t_s` seconds.
    pub fn discretise(&self, t_s: f64) -> Result<DiscreteStateSpace, ModelError> {
        let (a_d, b_d) = c2d(&self.a, &self.b, t_s)?;
        Ok(DiscreteStateSpace {
            a_d,
            b_d,
            c: self.c.clone(),
            t_s,
            states: self.states.clone(),
            inputs: self.inputs.clone(),
            outputs: self.outputs.clone(),
        })
    }
}
