//! Open-loop simulation of discrete linear models: x(k+1) = A_d x(k) + B_d u(k).
//! Used to quantify model reductions and, later, to compare the models with the virtual
//! Crazyflie. States and inputs are in the model's own (SI) units.

use nalgebra::{DMatrix, DVector};

use super::ModelError;
use super::state_space::DiscreteStateSpace;

/// Anything with a discrete-time (A_d, B_d) pair.
pub trait LinearDiscrete {
    /// A_d (n × n).
    fn a_d(&self) -> &DMatrix<f64>;
    /// B_d (n × m).
    fn b_d(&self) -> &DMatrix<f64>;
    /// Sample time, s.
    fn t_s(&self) -> f64;
}

impl LinearDiscrete for DiscreteStateSpace {
    fn a_d(&self) -> &DMatrix<f64> {
        &self.a_d
    }
    fn b_d(&self) -> &DMatrix<f64> {
        &self.b_d
    }
    fn t_s(&self) -> f64 {
        self.t_s
    }
}

/// States x(0) = `x0`, x(1), …, x(N) under the inputs u(0) … u(N−1) (N + 1 states).
pub fn simulate<M: LinearDiscrete + ?Sized>(
    model: &M,
    x0: &DVector<f64>,
    inputs: &[DVector<f64>],
) -> Result<Vec<DVector<f64>>, ModelError> {
    let (a, b) = (model.a_d(), model.b_d());
    let n = a.nrows();
    if x0.len() != n {
        return Err(ModelError::Dimension {
            what: "simulate: x0",
            expected: format!("{n} states"),
            got: format!("{}", x0.len()),
        });
    }
    if let Some(u) = inputs.iter().find(|u| u.len() != b.ncols()) {
        return Err(ModelError::Dimension {
            what: "simulate: input",
            expected: format!("{} inputs", b.ncols()),
            got: format!("{}", u.len()),
        });
    }
    let mut out = Vec::with_capacity(inputs.len() + 1);
    let mut x = x0.clone();
    out.push(x.clone());
    for u in inputs {
        x = a * &x + b * u;
        out.push(x.clone());
    }
    Ok(out)
}

/// Response from rest to a step of `amplitude` on input `input` held for `steps` samples.
pub fn step_response<M: LinearDiscrete + ?Sized>(
    model: &M,
    input: usize,
    amplitude: f64,
    steps: usize,
) -> Result<Vec<DVector<f64>>, ModelError> {
    let m = model.b_d().ncols();
    if input >= m {
        return Err(ModelError::Dimension {
            what: "step_response: input index",
            expected: format!("< {m}"),
            got: format!("{input}"),
        });
    }
    let mut u = DVector::zeros(m);
    u[input] = amplitude;
    simulate(model, &DVector::zeros(model.a_d().nrows()), &vec![u; steps])
}

/// Root-mean-square of `a[i][state] − b[i][state]` over the first `samples` samples.
pub fn rms_difference(
    a: &[DVector<f64>],
    b: &[DVector<f64>],
    state_a: usize,
    state_b: usize,
    samples: usize,
) -> f64 {
    let k = samples.min(a.len()).min(b.len());
    if k == 0 {
        return 0.0;
    }
    let sum: f64 = a
        .iter()
        .zip(b)
        .take(k)
        .map(|(x, y)| (x[state_a] - y[state_b]).powi(2))
        .sum();
    (sum / k as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::StateSpace;

    #[test]
    fn double_integrator_step_is_a_parabola() {
        let ss = StateSpace {
            a: DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]),
            b: DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
            c: DMatrix::identity(2, 2),
            states: vec!["p", "v"],
            inputs: vec!["a"],
            outputs: vec!["p", "v"],
        };
        let d = ss.discretise(0.1).unwrap();
        let xs = step_response(&d, 0, 2.0, 10).unwrap();
        assert_eq!(xs.len(), 11);
        // p(1 s) = ½·2·1² = 1, v(1 s) = 2.
        assert!((xs[10][0] - 1.0).abs() < 1e-12);
        assert!((xs[10][1] - 2.0).abs() < 1e-12);
        assert!(simulate(&d, &DVector::zeros(3), &[]).is_err());
        assert!(step_response(&d, 1, 1.0, 3).is_err());
    }
}
