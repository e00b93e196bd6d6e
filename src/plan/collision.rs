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

/// A direction for d = p_i − p_j when nothing else defines one (agents coincide and do not
/// move relative to each other): deterministic, different between pairs, and antisymmetric
/// (the direction for (j, i) is minus that for (i, j)) so that two ADMM agents agree.
pub(crate) fn pair_direction(i: usize, j: usize) -> [f64; 2] {
    let (lo, hi, sign) = if i < j { (i, j, 1.0) } else { (j, i, -1.0) };
    // Golden-angle spread, so that several coincident agents get different directions.
    let angle = 2.399_963_229_728_653 * (lo * 7 + hi) as f64;
    [sign * angle.cos(), sign * angle.sin()]
}

/// What the linearisation of one pair needs besides the nominal positions.
pub(crate) struct PairGeometry<'a> {
    pub delta_m: f64,
    /// r_i − r_j, where the pair wants to end up relative to each other, m.
    pub goal_m: [f64; 2],
    /// p_i(0) − p_j(0), where the pair is now, m (fixed for the call, so that whether a
    /// pair counts as blocked does not change between linearisations).
    pub start_m: [f64; 2],
    /// Turn the rows of blocked pairs (see [`linearise_pair`]); off gives the plain rows.
    pub turn_blocked: bool,
    /// u_max·L(k) for k = 1..N at index k − 1: how far one agent can move off its free
    /// response by step k, m ([`super::PlanModel::reach_per_unit_input`]).
    pub reach_m: &'a [f64],
}

/// Pairs farther apart than Δ + this are never blocked, m: a long horizon (N = 100) should
/// not turn pairs that are still far apart and can simply be planned round each other.
const BLOCK_RANGE_MAX_M: f64 = 1.5;
/// Within Δ + this, a blocked pair gets the full turn; beyond it the turn fades out linearly
/// to nothing at the edge of the blocking range, m.
const FULL_TURN_M: f64 = 0.3;
/// A pair that can meet within the horizon is blocked if its goal lies within this angle of
/// straight through the other agent, rad (30°).
const BLOCK_ANGLE_RAD: f64 = std::f64::consts::FRAC_PI_6;
/// The largest turn given to a blocked pair's η, rad (45°).
const TURN_MAX_RAD: f64 = std::f64::consts::FRAC_PI_4;

/// The separation rows of one pair for k = 1..N around nominal positions `p_i`, `p_j`
/// (index k − 1 holds step k). Any unit η keeps ‖d‖ ≥ ηᵀd ≥ l = Δ, so each choice below is
/// safe; they differ in what the next plan can do. All three are antisymmetric in (i, j)
/// (the rows of (j, i) are those of (i, j) with η negated), so both agents of an ADMM pair
/// agree.
///
/// - Plain (6.6): η(k) = d̄(k)/‖d̄(k)‖ with d̄ = p̄_i − p̄_j.
/// - Crossing nominals (closest nominal distance below Δ/2): that η flips sign across the
///   crossing, and the rows on either side demand that the agents swap sides within a step or
///   two, which no bounded input can do. The side is fixed first: n is the part of d̄ at the
///   closest approach perpendicular to the relative motion (keep the side the nominal passes
///   on), or the relative motion turned +90° for an exact head-on pass, or, with no relative
///   motion, d̄(1) / [`pair_direction`]; then η(k) = (d̄(k) + Δn)/‖d̄(k) + Δn‖, which turns
///   smoothly around the other agent. The next linearisation, around a separated solution,
///   is plain again.
/// - Blocked pairs (closer than Δ + min(2·u_max·L(N), 1.5 m), so able to meet within the
///   horizon; their relative goal farther apart than Δ; and it lies within 30° of straight
///   through the other agent): the plain tangent rows give the cost no reason to slide
///   sideways, and a head-on pair stops Δ apart for good (a saddle of the nonconvex problem).
///   η(k) is turned towards the goal side (counter-clockwise for an exact head-on) by
///   θ(k) = min(θ_max, the angle the pair can still meet by step k: cos θ ≥ (Δ − u_max·L(k))
///   / ‖d̄(k)‖), so the pair circles round; θ_max is 45° within Δ + 0.3 m and fades linearly
///   to 0 at the edge of the blocking range, so that a pair far apart is barely bent.
pub(crate) fn linearise_pair(
    p_i: &[[f64; 2]],
    p_j: &[[f64; 2]],
    g: &PairGeometry,
    i: usize,
    j: usize,
) -> Vec<HalfPlane> {
    let delta_m = g.delta_m;
    let d: Vec<[f64; 2]> = p_i
        .iter()
        .zip(p_j)
        .map(|(a, b)| [a[0] - b[0], a[1] - b[1]])
        .collect();
    let norm = |v: [f64; 2]| v[0].hypot(v[1]);
    let Some((k_min, d_min)) = d
        .iter()
        .map(|&v| norm(v))
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(&b.1))
    else {
        return Vec::new();
    };
    let fallback = if norm(d[0]) > DEGENERATE_M {
        d[0]
    } else {
        pair_direction(i, j)
    };
    if d_min >= 0.5 * delta_m {
        let turn = if g.turn_blocked {
            blocked_turn(g.start_m, g)
        } else {
            None
        };
        return d
            .iter()
            .enumerate()
            .map(|(k, &v)| {
                let mut h = linearise(v, [0.0; 2], delta_m, fallback);
                if let Some(turn_max) = turn {
                    let reach = g.reach_m.get(k).copied().unwrap_or(0.0);
                    let cos_min = ((delta_m - reach) / norm(v).max(DEGENERATE_M)).clamp(-1.0, 1.0);
                    let theta = turn_max.signum() * cos_min.acos().min(turn_max.abs());
                    let (sn, cs) = theta.sin_cos();
                    h.eta = [cs * h.eta[0] - sn * h.eta[1], sn * h.eta[0] + cs * h.eta[1]];
                    h.l = delta_m;
                }
                h
            })
            .collect();
    }
    let before = d[k_min.saturating_sub(1)];
    let after = d[(k_min + 1).min(d.len() - 1)];
    let rel = [after[0] - before[0], after[1] - before[1]];
    let side = if norm(rel) > DEGENERATE_M {
        let v = unit_or_default(rel);
        let along = d[k_min][0] * v[0] + d[k_min][1] * v[1];
        let perp = [d[k_min][0] - along * v[0], d[k_min][1] - along * v[1]];
        if norm(perp) > 1e-3 * delta_m {
            unit_or_default(perp)
        } else {
            // Head-on: pass keeping right of the relative motion (antisymmetric in i, j
            // because the relative motion of (j, i) is the opposite one); d̄ then turns
            // counter-clockwise, as for a blocked head-on pair.
            [v[1], -v[0]]
        }
    } else {
        unit_or_default(fallback)
    };
    d.iter()
        .map(|&v| {
            let shifted = [v[0] + delta_m * side[0], v[1] + delta_m * side[1]];
            HalfPlane {
                eta: unit_or_default(shifted),
                l: delta_m,
            }
        })
        .collect()
}

/// For a blocked pair (see [`linearise_pair`]) at relative position `d0`, the signed largest
/// turn (positive counter-clockwise), rad; `None` if the pair is not blocked.
fn blocked_turn(d0: [f64; 2], g: &PairGeometry) -> Option<f64> {
    let r = d0[0].hypot(d0[1]);
    let m = [g.goal_m[0] - d0[0], g.goal_m[1] - d0[1]];
    let m_norm = m[0].hypot(m[1]);
    // Goals closer than Δ (a shared target) cannot both be reached; passing does not help.
    let goal_beyond = g.goal_m[0].hypot(g.goal_m[1]) > g.delta_m;
    // Close enough to meet within the horizon, and not farther than a short approach.
    let range = (2.0 * g.reach_m.last().copied().unwrap_or(0.0)).min(BLOCK_RANGE_MAX_M);
    if r <= DEGENERATE_M || r > g.delta_m + range || m_norm <= 1e-6 || !goal_beyond {
        return None;
    }
    // Angle between the needed relative motion and the direction towards the other agent.
    let cos = -(m[0] * d0[0] + m[1] * d0[1]) / (m_norm * r);
    if cos < BLOCK_ANGLE_RAD.cos() {
        return None;
    }
    let cross = d0[0] * m[1] - d0[1] * m[0];
    let sense = if cross.abs() <= 1e-3 * r * m_norm {
        1.0
    } else {
        cross.signum()
    };
    let fade = ((g.delta_m + range - r) / (range - FULL_TURN_M).max(DEGENERATE_M)).clamp(0.0, 1.0);
    Some(sense * TURN_MAX_RAD * fade)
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

/// The share of an agent's reach u_max·L(k) an obstacle row may ask for beyond the agent's
/// free response. The reach is the box corner's, √2 times what an agent can surely move
/// along any one direction (≈ 0.71 of it); an obstacle does not move out of the way, so its
/// row may ask most of that, 0.6, leaving room for a pair's row (the centralised recovery asks
/// 0.35 of each agent). 0.35 here let a neighbour inside a lost drone's grown reach keep
/// braking towards where it was last seen (sim-3 link cut: 0.27 m from it, Δ = 0.33 m).
pub(crate) const OBSTACLE_REACH_SHARE: f64 = 0.6;

/// The rows keeping one agent clear of an obstacle, (k, ηᵀp(k) ≥ l, how much less than
/// Δ + r(k) the row asks, m) for the steps k = 1..N at which it can come within Δ + r(k)
/// at all (‖f(k) − c‖ ≤ Δ + r(k) + u_max·L(k)).
///
/// The separation ‖p(k) − c‖ ≥ Δ + r(k) is (6.5) with the other end fixed at c; it is
/// linearised as between agents, (6.6)/(6.20) via [`linearise_pair`] with p_j(k) = c (side
/// kept through a crossing, turned round an obstacle in the way to the target), so every η is
/// a unit vector and ηᵀ(p − c) ≥ Δ + r implies ‖p − c‖ ≥ Δ + r (the module's
/// conservativeness). A row never asks more than the agent can give:
/// l ≤ ηᵀf(k) + [`OBSTACLE_REACH_SHARE`]·u_max·L(k), f the free response (an obstacle that
/// grows over an agent, or one that appears next to it, pushes it out as fast as that share
/// allows instead of making the problem infeasible); the amount asked less is returned.
///
/// `nominal` and `free` are positions k = 0..=N (nominal: what to linearise around),
/// `reach_m` u_max·L(k) for k = 0..=N, `id` a number of the obstacle for degenerate
/// directions.
#[allow(clippy::too_many_arguments)] // one agent's geometry against one obstacle, all plain data
pub(crate) fn obstacle_rows(
    nominal: &[[f64; 2]],
    free: &[[f64; 2]],
    target_m: [f64; 2],
    obstacle: &super::planner::PlanObstacle,
    delta_m: f64,
    reach_m: &[f64],
    agent: usize,
    id: usize,
) -> Vec<(usize, HalfPlane, f64)> {
    let n_h = nominal.len().saturating_sub(1);
    let centre = |k: usize| obstacle.centre_at(k);
    let radius = |k: usize| obstacle.radius_m.get(k).copied().unwrap_or(0.0);
    let need = |k: usize| delta_m + radius(k);
    let steps: Vec<usize> = (1..=n_h)
        .filter(|&k| {
            let (f, c) = (free[k], centre(k));
            (f[0] - c[0]).hypot(f[1] - c[1]) <= need(k) + reach_m[k] + 1e-9
        })
        .collect();
    if steps.is_empty() {
        return Vec::new();
    }
    let widest = (1..=n_h).map(need).fold(0.0, f64::max);
    // The other end of each row: the obstacle's centre at that step (fixed in the call; a
    // moving one — a lost drone flying its last setpoint — is a pair whose j does not plan).
    let fixed: Vec<[f64; 2]> = (1..=n_h).map(centre).collect();
    let (c_start, c_end) = (centre(0), centre(n_h));
    let geometry = PairGeometry {
        delta_m: widest,
        goal_m: [target_m[0] - c_end[0], target_m[1] - c_end[1]],
        start_m: [nominal[0][0] - c_start[0], nominal[0][1] - c_start[1]],
        turn_blocked: true,
        reach_m: &reach_m[1..],
    };
    let rows = linearise_pair(&nominal[1..=n_h], &fixed, &geometry, agent, id);
    steps
        .into_iter()
        .map(|k| {
            let eta = rows[k - 1].eta;
            let c = centre(k);
            let full = need(k) + eta[0] * c[0] + eta[1] * c[1];
            let reachable =
                eta[0] * free[k][0] + eta[1] * free[k][1] + OBSTACLE_REACH_SHARE * reach_m[k];
            let l = full.min(reachable);
            (k, HalfPlane { eta, l }, full - l)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn obstacle_rows_keep_delta_plus_radius_and_ask_only_what_is_reachable() {
        let o = super::super::planner::PlanObstacle {
            centre_m: vec![[0.0, 0.0]; 11],
            radius_m: (0..=10).map(|k| 0.1 + 0.03 * k as f64).collect(),
        };
        // Heading straight through the obstacle towards (1, 0): every reachable step has a
        // row; the rows' η are unit, keep one side through the crossing, and met rows keep
        // Δ + r(k) from the centre.
        let nominal: Vec<[f64; 2]> = (0..=10).map(|k| [-1.0 + 0.2 * k as f64, 0.0]).collect();
        let free = vec![[-1.0, 0.0]; 11];
        let reach: Vec<f64> = (0..=10).map(|k| 0.1 * k as f64).collect();
        let rows = obstacle_rows(&nominal, &free, [1.0, 0.0], &o, 0.33, &reach, 0, 7);
        assert!(!rows.is_empty());
        for (k, h, less) in &rows {
            assert!((h.eta[0].hypot(h.eta[1]) - 1.0).abs() < 1e-12);
            assert!(*less >= 0.0);
            let full = 0.33 + o.radius_m[*k];
            assert!(
                (h.l + less - full).abs() < 1e-12,
                "l is measured from c = 0"
            );
            // A point meeting the unrelaxed row keeps Δ + r from the centre.
            let p = [h.eta[0] * full, h.eta[1] * full];
            assert!(p[0].hypot(p[1]) >= full - 1e-12);
            assert!(h.eta[1] * rows[0].1.eta[1] >= 0.0, "one side: {:?}", h.eta);
            // Never more than the free response plus the reach share.
            let f = free[*k];
            assert!(
                h.l <= h.eta[0] * f[0] + h.eta[1] * f[1] + OBSTACLE_REACH_SHARE * reach[*k] + 1e-12
            );
        }
        // Far away (beyond Δ + r + reach at every step): no rows.
        let far = vec![[3.0, 3.0]; 11];
        assert!(obstacle_rows(&far, &far, [3.0, 3.0], &o, 0.33, &reach, 0, 7).is_empty());
    }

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
        let dir = pair_direction(0, 1);
        assert!(dir.iter().all(|v| v.is_finite()));
        assert_ne!(dir, pair_direction(0, 2));
        assert_eq!(pair_direction(1, 0), dir.map(|v| -v));
        let h = linearise([0.0; 2], [0.0; 2], 0.3, [f64::NAN, 0.0]);
        assert_eq!(h.eta, [1.0, 0.0]);
    }

    #[test]
    fn head_on_nominals_get_one_consistent_side() {
        // Agents swap places along x through the same point: the plain η flips at k = 5.
        let p_i: Vec<[f64; 2]> = (1..=10).map(|k| [1.0 - 0.2 * k as f64, 0.0]).collect();
        let p_j: Vec<[f64; 2]> = p_i.iter().map(|p| [-p[0], 0.0]).collect();
        let reach = vec![0.1; 10];
        let g = PairGeometry {
            delta_m: 0.35,
            goal_m: [-2.0, 0.0],
            start_m: [1.8, 0.0],
            turn_blocked: true,
            reach_m: &reach,
        };
        let g_back = PairGeometry {
            goal_m: [2.0, 0.0],
            start_m: [-1.8, 0.0],
            ..g
        };
        let rows = linearise_pair(&p_i, &p_j, &g, 0, 1);
        let back = linearise_pair(&p_j, &p_i, &g_back, 1, 0);
        for (k, (a, b)) in rows.iter().zip(&back).enumerate() {
            assert!((a.eta[0] + b.eta[0]).abs() < 1e-12 && (a.eta[1] + b.eta[1]).abs() < 1e-12);
            assert!((a.eta[0].hypot(a.eta[1]) - 1.0).abs() < 1e-12);
            // One side throughout: y-components share a sign, so no flip across the crossing.
            assert!(a.eta[1] * rows[0].eta[1] > 0.0, "step {k}: {:?}", a.eta);
        }
        // Separated nominals keep the plain (6.6).
        let q_j: Vec<[f64; 2]> = p_i.iter().map(|p| [p[0], 1.0]).collect();
        for row in linearise_pair(&p_i, &q_j, &g, 0, 1) {
            assert_eq!(row.eta, [0.0, -1.0]);
        }
    }

    #[test]
    fn blocked_head_on_pairs_turn_counter_clockwise_as_far_as_they_can_reach() {
        // Stopped 0.36 m apart on the x axis, each wanting to get past the other.
        let p_i = vec![[0.36, 0.0]; 10];
        let p_j = vec![[0.0, 0.0]; 10];
        let reach: Vec<f64> = (1..=10).map(|k| 0.01 * (k * k) as f64).collect();
        let g = PairGeometry {
            delta_m: 0.35,
            goal_m: [-2.0, 0.0],
            start_m: [0.36, 0.0],
            turn_blocked: true,
            reach_m: &reach,
        };
        let rows = linearise_pair(&p_i, &p_j, &g, 0, 1);
        let back = linearise_pair(
            &p_j,
            &p_i,
            &PairGeometry {
                goal_m: [2.0, 0.0],
                start_m: [-0.36, 0.0],
                ..g
            },
            1,
            0,
        );
        let mut last = 0.0;
        for (k, (a, b)) in rows.iter().zip(&back).enumerate() {
            let angle = a.eta[1].atan2(a.eta[0]);
            assert!(
                angle >= last - 1e-12 && angle <= TURN_MAX_RAD + 1e-12,
                "step {k}: {angle}"
            );
            // The row can be met within the step's reach.
            assert!(0.35 - 0.36 * angle.cos() <= reach[k] + 1e-12);
            assert!((a.eta[0] + b.eta[0]).abs() < 1e-12 && (a.eta[1] + b.eta[1]).abs() < 1e-12);
            last = angle;
        }
        assert!(
            (last - TURN_MAX_RAD).abs() < 1e-12,
            "turns fully by the end: {last}"
        );
        // A goal off to the side is not blocked: plain rows.
        let side = PairGeometry {
            goal_m: [0.0, 2.0],
            ..g
        };
        assert!(
            linearise_pair(&p_i, &p_j, &side, 0, 1)
                .iter()
                .all(|r| r.eta == [1.0, 0.0])
        );
    }

    #[test]
    fn reach_test_is_distance_against_delta_plus_two_reaches() {
        assert!(may_meet([0.0, 0.0], [1.0, 0.0], 0.3, 0.4, 0.0));
        assert!(!may_meet([0.0, 0.0], [1.01, 0.0], 0.3, 0.4, 0.0));
        assert!(may_meet([0.0, 0.0], [1.01, 0.0], 0.3, 0.4, 0.02));
    }
}
