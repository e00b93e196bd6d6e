//! Step-response metrics of one ladder step: rise time, overshoot, settling time, steady-state
//! error and the largest error after settling — what the ladder test prints per step and the
//! seed's Figure 4.7 discussion quotes (maximum height error ≤ 2 cm at ≥ 30 cm).
//!
//! Input: samples (t s, measured m) from the step's start to its end, the previous and new
//! reference (m) and the settling band (m). Pure functions; units SI.

use serde::Serialize;

/// Metrics of one step. `None` where the response never met the condition.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StepMetrics {
    pub from_m: f64,
    pub to_m: f64,
    /// 10 % → 90 % of the step, s.
    pub rise_time_s: Option<f64>,
    /// Peak beyond the new reference in the step's direction, % of the step size.
    pub overshoot_pct: f64,
    /// Time after the step until the error stays inside the band, s.
    pub settling_time_s: Option<f64>,
    /// Mean error (measured − reference) over the last second of the step, m.
    pub steady_state_error_m: f64,
    /// Largest |error| in the settled hover: from `steady_after_s` after the step to its end,
    /// m. A time window, not the band: measured after the band's settling time it could never
    /// exceed the band. (The seed's "maximum height error … never more than 2 cm".)
    pub max_error_after_settling_m: f64,
}

/// Time window at the end of a step used for the steady-state error, s.
pub const STEADY_WINDOW_S: f64 = 1.0;

/// Compute the metrics of a step from `from_m` to `to_m` starting at `t0_s`.
/// `samples` are (t, measured) in time order, all at or after `t0_s`; the settled hover
/// starts `steady_after_s` after the step.
pub fn step_metrics(
    samples: &[(f64, f64)],
    t0_s: f64,
    from_m: f64,
    to_m: f64,
    band_m: f64,
    steady_after_s: f64,
) -> Option<StepMetrics> {
    let (&(_, _), &(t_end, _)) = (samples.first()?, samples.last()?);
    let step = to_m - from_m;
    let dir = if step >= 0.0 { 1.0 } else { -1.0 };
    // Progress along the step, 0 at the old reference, 1 at the new one.
    let progress = |y: f64| {
        if step.abs() < 1e-9 {
            1.0
        } else {
            (y - from_m) / step
        }
    };

    let rise_time_s = if step.abs() < 1e-9 {
        Some(0.0)
    } else {
        let t10 = samples
            .iter()
            .find(|(_, y)| progress(*y) >= 0.1)
            .map(|s| s.0);
        let t90 = samples
            .iter()
            .find(|(_, y)| progress(*y) >= 0.9)
            .map(|s| s.0);
        match (t10, t90) {
            (Some(a), Some(b)) => Some(b - a),
            _ => None,
        }
    };

    let peak_beyond = samples
        .iter()
        .map(|(_, y)| (y - to_m) * dir)
        .fold(0.0_f64, f64::max);
    let overshoot_pct = if step.abs() < 1e-9 {
        0.0
    } else {
        100.0 * peak_beyond / step.abs()
    };

    // Settled from the sample after the last one outside the band.
    let last_outside = samples.iter().rposition(|(_, y)| (y - to_m).abs() > band_m);
    let settle_index = match last_outside {
        None => Some(0),
        Some(i) if i + 1 < samples.len() => Some(i + 1),
        Some(_) => None,
    };
    let settling_time_s = settle_index.map(|i| samples[i].0 - t0_s);

    let steady: Vec<f64> = samples
        .iter()
        .filter(|(t, _)| *t >= t_end - STEADY_WINDOW_S)
        .map(|(_, y)| y - to_m)
        .collect();
    let steady_state_error_m = steady.iter().sum::<f64>() / steady.len().max(1) as f64;

    let max_error_after_settling_m = samples
        .iter()
        .filter(|(t, _)| *t >= t0_s + steady_after_s)
        .map(|(_, y)| (y - to_m).abs())
        .fold(0.0, f64::max);

    Some(StepMetrics {
        from_m,
        to_m,
        rise_time_s,
        overshoot_pct,
        settling_time_s,
        steady_state_error_m,
        max_error_after_settling_m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// First-order response y = to + (from − to)·e^(−t/τ), sampled at 100 Hz for `dur` s.
    fn first_order(from: f64, to: f64, tau: f64, dur: f64) -> Vec<(f64, f64)> {
        (0..=(dur * 100.0) as usize)
            .map(|k| {
                let t = k as f64 * 0.01;
                (t, to + (from - to) * (-t / tau).exp())
            })
            .collect()
    }

    #[test]
    fn first_order_step_matches_theory() {
        let tau = 0.5;
        let m = step_metrics(&first_order(0.3, 0.5, tau, 6.0), 0.0, 0.3, 0.5, 0.02, 3.0).unwrap();
        // 10–90 % rise time of a first-order lag is τ·ln 9.
        let rise = m.rise_time_s.unwrap();
        assert!((rise - tau * 9f64.ln()).abs() < 0.02, "rise {rise}");
        assert_eq!(m.overshoot_pct, 0.0);
        // Error 0.2·e^(−t/τ) < 0.02 once t > τ·ln 10.
        let ts = m.settling_time_s.unwrap();
        assert!((ts - tau * 10f64.ln()).abs() < 0.02, "settling {ts}");
        assert!(m.steady_state_error_m.abs() < 1e-4);
        // From 3 s on the error is 0.2·e^(−6) ≈ 0.5 mm.
        assert!((m.max_error_after_settling_m - 0.2 * (-6.0f64).exp()).abs() < 1e-4);
    }

    #[test]
    fn overshoot_and_downward_steps() {
        // Underdamped downward step 0.9 → 0.5 settling 1 cm high: y = 0.51 + 0.39 e^(−2t) cos 6t
        // dips to ≈ 0.373 m near t = π/6 (≈ 32 % overshoot).
        let samples: Vec<(f64, f64)> = (0..600)
            .map(|k| {
                let t = k as f64 * 0.01;
                (t, 0.51 + 0.39 * (-2.0 * t).exp() * (6.0 * t).cos())
            })
            .collect();
        let m = step_metrics(&samples, 0.0, 0.9, 0.5, 0.02, 3.0).unwrap();
        assert!((m.overshoot_pct - 32.0).abs() < 2.0, "{m:?}");
        assert!((m.steady_state_error_m - 0.01).abs() < 1e-3, "{m:?}");
        assert!(m.rise_time_s.is_some());
    }

    #[test]
    fn never_settling_is_reported() {
        let samples: Vec<(f64, f64)> = (0..300).map(|k| (k as f64 * 0.01, 0.3)).collect();
        let m = step_metrics(&samples, 0.0, 0.3, 0.5, 0.02, 1.0).unwrap();
        assert_eq!(m.settling_time_s, None);
        assert_eq!(m.rise_time_s, None);
        assert!((m.max_error_after_settling_m - 0.2).abs() < 1e-12);
        assert!(step_metrics(&[], 0.0, 0.3, 0.5, 0.02, 1.0).is_none());
    }
}
