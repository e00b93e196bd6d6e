//! The separation constraint ‖p_i(k) − p_j(k)‖ ≥ Δ, linearised around nominal trajectories
//! (6.5)/(6.6)/(6.20), and the reachability test that decides which (pair, step) rows are
//! needed at all. Positions in metres, world frame.
//!
//! The linearisation is conservative: ‖d‖ is convex, so its first-order expansion at d̄ is a
//! global under-estimator, ‖d‖ ≥ ‖d̄‖ + ηᵀ(d − d̄) = ηᵀd. Every point satisfying the
//! linearised row therefore keeps the true separation.

use super::horizon::HalfPlane;

/// Nominal distances below this, m, have no usable direction (6.6 would divide by ~0).
const DEGENERATE_M: f64 = 1e-9;

/// (6.5)/(6.6)/(6.20): the half-plane ηᵀ(p_i − p_j) ≥ l around the nominal (p̄_i, p̄_j), with
/// η = (p̄_i − p̄_j)/‖p̄_i − p̄_j‖ and l = Δ + ηᵀ(p̄_i − p̄_j) − ‖p̄_i − p̄_j‖ (= Δ). When the
/// nominal positions coincide, `fallback_dir` (any non-zero vector, e.g. the current offset
/// between the agents) gives the direction instead, so the result is always finite.
pub(crate) fn linearise(
    p_i_bar: [f64; 2],
    p_j_bar: [f64; 2],
    delta_m: f64,
    fallback_dir: [f64; 2],
) -> HalfPlane {
    let d = [p_i_bar[0] - p_j_bar[0], p_i_bar[1] - p_j_bar[1]];
    let norm = d[0].hypot(d[1]);
    let eta = if norm > DEGENERATE_M {
        [d[0] / norm, d[1] / norm]
    } else {
        unit_or_default(fallback_dir)
    };
    HalfPlane {
        eta,
        l: delta_m + eta[0] * d[0] + eta[1] * d[1] - norm,
    }
}

/// `v` normalised, or +x if `v` is (nearly) zero or not finite.
fn unit_or_default(v: [f64; 2]) -> [f64; 2] {
    let n = v[0].hypot(v[1]);
    if n.is_finite() && n > DEGENERATE_M {
        [v[0] / n, v[1] / n]
    } else {
        [1.0, 0.0]
    }
}

/// A direction for pair (i, j) when their nominal positions coincide: their current offset,
/// or a deterministic direction that differs between pairs if they also start coincident.
pub(crate) fn fallback_direction(p_i0: [f64; 2], p_j0: [f64; 2], i: usize, j: usize) -> [f64; 2] {
    let d = [p_i0[0] - p_j0[0], p_i0[1] - p_j0[1]];
    if d[0].hypot(d[1]) > DEGENERATE_M {
        d
    } else {
        // Golden-angle spread, so that several coincident agents get different directions.
        let angle = 2.399_963_229_728_653 * (i * 7 + j) as f64;
        [angle.cos(), angle.sin()]
    }
}

/// True if agents whose free responses (zero-input predictions) at step k are `f_i` and
/// `f_j` could come closer than Δ at that step, given that each can move at most `reach_m`
/// away from its free response (u_max·L(k), [`super::PlanModel::reach_per_unit_input`]).
/// `margin_m` widens the test (for deciding which pairs get rows in a QP pattern).
pub(crate) fn may_meet(
    f_i: [f64; 2],
    f_j: [f64; 2],
    reach_m: f64,
    delta_m: f64,
    margin_m: f64,
) -> bool {
    let d = (f_i[0] - f_j[0]).hypot(f_i[1] - f_j[1]);
    d <= delta_m + 2.0 * reach_m + margin_m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linearisation_is_the_tangent_half_plane() {
        let h = linearise([1.0, 1.0], [1.0, 0.0], 0.35, [0.0, 0.0]);
        assert_eq!(h.eta, [0.0, 1.0]);
        assert!((h.l - 0.35).abs() < 1e-15);
        // Conservative: any point meeting the row is at least Δ apart.
        for d in [[0.0, 0.3501], [3.0, 0.4], [-2.0, 0.36]] {
            assert!(h.eta[0] * d[0] + h.eta[1] * d[1] >= h.l);
            assert!(d[0_usize].hypot(d[1]) >= 0.35);
        }
    }

    #[test]
    fn coincident_nominals_use_the_fallback_direction() {
        let h = linearise([0.5, 0.5], [0.5, 0.5], 0.3, [0.0, -2.0]);
        assert_eq!(h.eta, [0.0, -1.0]);
        assert!((h.l - 0.3).abs() < 1e-15);
        let dir = fallback_direction([0.0, 0.0], [0.0, 0.0], 0, 1);
        assert!(dir.iter().all(|v| v.is_finite()));
        assert_ne!(dir, fallback_direction([0.0, 0.0], [0.0, 0.0], 0, 2));
        let h = linearise([0.0; 2], [0.0; 2], 0.3, [f64::NAN, 0.0]);
        assert_eq!(h.eta, [1.0, 0.0]);
    }

    #[test]
    fn reach_test_is_distance_against_delta_plus_two_reaches() {
        assert!(may_meet([0.0, 0.0], [1.0, 0.0], 0.3, 0.4, 0.0));
        assert!(!may_meet([0.0, 0.0], [1.01, 0.0], 0.3, 0.4, 0.0));
        assert!(may_meet([0.0, 0.0], [1.01, 0.0], 0.3, 0.4, 0.02));
    }
}
