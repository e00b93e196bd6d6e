//! What `cfswarm model [--profile P] [--json]` prints: every model of this module (A, B, C,
//! the ZOH A_d, B_d for the planner's step T, eigenvalues), how the planning model was
//! reduced and how far it is from the full model, and the off-board LQR gains of the
//! profile's `[lqr]` section. `Serialize` for `--json`, `Display` for people.
//! Units as in the models: SI, radians; names of states and inputs carry them.

use std::fmt;

use nalgebra::DMatrix;
use serde::Serialize;

use super::state_space::{Eigenvalue, StateSpace};
use super::{AxisReduction, ModelError, eigenvalues, hover_model, onboard_model, planning_model};
use crate::control::{LqrConfig, ThrustMap, design};
use crate::vehicle::{FirmwareGains, VehicleParams};

/// A matrix as rows of numbers.
pub type Rows = Vec<Vec<f64>>;

fn rows(m: &DMatrix<f64>) -> Rows {
    (0..m.nrows())
        .map(|i| m.row(i).iter().copied().collect())
        .collect()
}

fn eig(m: &DMatrix<f64>) -> Result<Vec<Eigenvalue>, ModelError> {
    Ok(eigenvalues(m)?.into_iter().map(Eigenvalue::from).collect())
}

/// One model: continuous matrices, their discretisation, eigenvalues.
#[derive(Clone, Debug, Serialize)]
pub struct ModelSection {
    pub name: &'static str,
    /// The seed's equations this model is.
    pub equations: &'static str,
    pub states: Vec<&'static str>,
    pub inputs: Vec<&'static str>,
    pub outputs: Vec<&'static str>,
    pub a: Rows,
    pub b: Rows,
    pub c: Rows,
    pub a_d: Rows,
    pub b_d: Rows,
    pub eigenvalues: Vec<Eigenvalue>,
    pub eigenvalues_d: Vec<Eigenvalue>,
}

impl ModelSection {
    fn new(
        name: &'static str,
        equations: &'static str,
        ss: &StateSpace,
        t_s: f64,
    ) -> Result<Self, ModelError> {
        let d = ss.discretise(t_s)?;
        Ok(Self {
            name,
            equations,
            states: ss.states.clone(),
            inputs: ss.inputs.clone(),
            outputs: ss.outputs.clone(),
            a: rows(&ss.a),
            b: rows(&ss.b),
            c: rows(&ss.c),
            a_d: rows(&d.a_d),
            b_d: rows(&d.b_d),
            eigenvalues: eig(&ss.a)?,
            eigenvalues_d: eig(&d.a_d)?,
        })
    }
}

/// The off-board LQR (4.12) of the profile.
#[derive(Clone, Debug, Serialize)]
pub struct LqrSection {
    pub config: LqrConfig,
    pub states: Vec<&'static str>,
    pub inputs: Vec<&'static str>,
    /// u = −K δs (4 × 9, or 4 × 12 with LQI).
    pub k: Rows,
    pub closed_loop: Vec<Eigenvalue>,
    /// Spectral radius of the loop sampled at `config.rate_hz`.
    pub sampled_spectral_radius: f64,
    pub riccati_residual: f64,
    pub hover_thrust_n: f64,
    /// Hover thrust as the 16-bit command of the configured thrust map.
    pub hover_thrust_command: u16,
}

/// Everything `cfswarm model` shows.
#[derive(Clone, Debug, Serialize)]
pub struct ModelReport {
    /// Discretisation step T of A_d, B_d, s.
    pub t_s: f64,
    pub hover: ModelSection,
    pub onboard: ModelSection,
    pub planning: ModelSection,
    pub reduction: [AxisReduction; 2],
    /// The LQR design (absent if it failed; the models are still shown).
    pub lqr: Option<LqrSection>,
    /// Why the LQR design failed.
    pub lqr_error: Option<String>,
}

/// Build the report for `vehicle`, `gains`, the `[lqr]` settings and the planner step `t_s`.
pub fn report(
    vehicle: &VehicleParams,
    gains: &FirmwareGains,
    lqr_cfg: &LqrConfig,
    t_s: f64,
) -> Result<ModelReport, ModelError> {
    let hover = hover_model(vehicle);
    let onboard = onboard_model(vehicle, gains);
    let planning = planning_model(vehicle, gains, t_s)?;
    let lqr = design(vehicle, lqr_cfg)
        .map_err(|e| e.to_string())
        .map(|d| {
            let map = ThrustMap::new(lqr_cfg.thrust_map, vehicle);
            LqrSection {
                config: lqr_cfg.clone(),
                states: d.states.clone(),
                inputs: hover.inputs.clone(),
                k: rows(&d.solution.k),
                closed_loop: d.closed_loop.iter().map(|l| Eigenvalue::from(*l)).collect(),
                sampled_spectral_radius: d.sampled_spectral_radius,
                riccati_residual: d.solution.residual,
                hover_thrust_n: vehicle.hover_thrust_n(),
                hover_thrust_command: map.to_u16(vehicle.hover_thrust_n()),
            }
        });
    Ok(ModelReport {
        t_s,
        hover: ModelSection::new("hover (outer loop)", "(4.7a)/(4.8a)", &hover, t_s)?,
        onboard: ModelSection::new("on-board closed loop", "(4.9), (6.8)", &onboard, t_s)?,
        planning: ModelSection::new(
            "reduced planning model",
            "(6.9)-(6.11)",
            &planning.continuous(),
            t_s,
        )?,
        reduction: planning.reduction,
        lqr_error: lqr.as_ref().err().cloned(),
        lqr: lqr.ok(),
    })
}

/// A number in at most ~10 characters.
fn num(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if (1e-3..1e4).contains(&v.abs()) {
        let s = format!("{v:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        s.into()
    } else {
        format!("{v:.3e}")
    }
}

fn write_matrix(f: &mut fmt::Formatter<'_>, name: &str, m: &Rows) -> fmt::Result {
    let cells: Vec<Vec<String>> = m
        .iter()
        .map(|r| r.iter().map(|v| num(*v)).collect())
        .collect();
    let w = cells
        .iter()
        .flatten()
        .map(|s| s.len())
        .max()
        .unwrap_or(1)
        .max(2)
        + 1;
    let cols = m.first().map_or(0, |r| r.len());
    writeln!(f, "  {name} ({}×{cols}):", m.len())?;
    write!(f, "      ")?;
    for j in 0..cols {
        write!(f, "{j:>w$}")?;
    }
    writeln!(f)?;
    for (i, r) in cells.iter().enumerate() {
        write!(f, "  {i:>3} ")?;
        for c in r {
            write!(f, "{c:>w$}")?;
        }
        writeln!(f)?;
    }
    Ok(())
}

/// "+ 2.5" or "− 2.5".
fn signed(v: f64) -> String {
    if v < 0.0 {
        format!("− {}", num(-v))
    } else {
        format!("+ {}", num(v))
    }
}

/// Eigenvalues as "a, b ± ci" (conjugate pairs once).
fn write_eig_list(ev: &[Eigenvalue]) -> String {
    ev.iter()
        .filter_map(|l| {
            if l.im.abs() <= 1e-9 * (1.0 + l.re.abs()) {
                Some(num(l.re))
            } else if l.im > 0.0 {
                Some(format!("{} ± {}i", num(l.re), num(l.im)))
            } else {
                None
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

fn write_eigs(f: &mut fmt::Formatter<'_>, name: &str, ev: &[Eigenvalue]) -> fmt::Result {
    writeln!(f, "  {name}: {}", write_eig_list(ev))
}

fn write_names(f: &mut fmt::Formatter<'_>, what: &str, names: &[&str]) -> fmt::Result {
    let list: Vec<String> = names
        .iter()
        .enumerate()
        .map(|(i, n)| format!("{i} {n}"))
        .collect();
    writeln!(f, "  {what}: {}", list.join(", "))
}

impl fmt::Display for ModelSection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} {} — {} states, {} inputs",
            self.name,
            self.equations,
            self.states.len(),
            self.inputs.len()
        )?;
        write_names(f, "states", &self.states)?;
        write_names(f, "inputs", &self.inputs)?;
        write_matrix(f, "A", &self.a)?;
        write_matrix(f, "B", &self.b)?;
        write_matrix(f, "C", &self.c)?;
        write_matrix(f, "A_d", &self.a_d)?;
        write_matrix(f, "B_d", &self.b_d)?;
        write_eigs(f, "eigenvalues of A", &self.eigenvalues)?;
        write_eigs(f, "eigenvalues of A_d", &self.eigenvalues_d)
    }
}

impl fmt::Display for ModelReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "Linearised Crazyflie models (SI units, rad; T = {} s)\n",
            self.t_s
        )?;
        writeln!(f, "{}", self.hover)?;
        writeln!(f, "{}", self.onboard)?;
        writeln!(f, "{}", self.planning)?;
        writeln!(
            f,
            "Reduction (4.9) → (6.9): exact kinematics, tilt law on the dominant pole pair, \
             input gain fitted to the full step response"
        )?;
        for r in &self.reduction {
            writeln!(
                f,
                "  axis {}: tilt' = {}·v_ref {}·v {}·tilt (static gain {:.4}); kept poles {}; dropped {}",
                r.axis,
                num(r.reference_gain_rad_per_m),
                signed(-r.velocity_gain_rad_per_m),
                signed(-r.tilt_decay_per_s),
                r.static_gain,
                write_eig_list(&r.kept_poles),
                write_eig_list(&r.dropped_poles),
            )?;
            writeln!(
                f,
                "    RMS error vs (4.9), 1 m/s step: 1 s: {:.2} mm, {:.2} mm/s, {:.3} mrad; \
                 3 s: {:.2} mm, {:.2} mm/s, {:.3} mrad",
                r.rms_1s[0] * 1e3,
                r.rms_1s[1] * 1e3,
                r.rms_1s[2] * 1e3,
                r.rms_3s[0] * 1e3,
                r.rms_3s[1] * 1e3,
                r.rms_3s[2] * 1e3
            )?;
        }
        writeln!(f)?;
        match (&self.lqr, &self.lqr_error) {
            (None, e) => writeln!(
                f,
                "Off-board LQR (4.12): not available: {}",
                e.as_deref().unwrap_or("unknown")
            ),
            (Some(l), _) => {
                writeln!(
                    f,
                    "Off-board LQR (4.12){} at {} Hz, {:?} thrust map",
                    if l.config.integral {
                        " with integral action (LQI)"
                    } else {
                        ""
                    },
                    l.config.rate_hz,
                    l.config.thrust_map
                )?;
                write_names(f, "states", &l.states)?;
                write_names(f, "inputs", &l.inputs)?;
                write_matrix(f, "K (u = −K δs)", &l.k)?;
                write_eigs(f, "closed-loop eigenvalues", &l.closed_loop)?;
                writeln!(
                    f,
                    "  sampled-loop spectral radius {:.4}; Riccati residual {:.1e}; hover {:.4} N = command {}",
                    l.sampled_spectral_radius,
                    l.riccati_residual,
                    l.hover_thrust_n,
                    l.hover_thrust_command
                )
            }
        }
    }
}
