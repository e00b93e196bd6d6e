//! Stall detection and yielding for one corridor agent: plain decisions on what the agent
//! itself knows (its own distance to its target, period after period) and what its
//! neighbours broadcast (their intents and targets). Positions in m, world frame; time in
//! planner periods.
//!
//! The right-hand detour and the turned planes make most crossings a roundabout, but not
//! every one: four agents in a square round the centre of sim-25's swap, each blocked by the
//! next and each turning right into the one after, stay there for good (a 30 s offline run of
//! the square recorded in flight: all four 2.7–2.8 m short, every call `solved`). Such a
//! jam is symmetric, so a rule that every agent applies alike cannot break it; a fixed order
//! can. An agent that has made no progress for [`STALL_S`] **yields** for [`YIELD_S`]: it
//! steps off the ways of the neighbours near it that rank before it (lower agent id), and
//! keeps its usual aim if none does. In any jam the first-ranked agent keeps going while
//! the others make room, the next one follows, and so on (priority yielding, as in the
//! deadlock resolution of decentralised MPC swarms, Luis & Schoellig 2019, and of buffered
//! Voronoi cells, Zhou et al. 2017). Only the aim (the QP's cost) changes, never the planes,
//! so separation stays what the corridors guarantee.

/// No progress for this long is a stall, s.
pub(crate) const STALL_S: f64 = 2.0;
/// Progress means coming at least this much closer to the target, m.
pub(crate) const PROGRESS_M: f64 = 0.10;
/// A stalled agent yields this long, s.
pub(crate) const YIELD_S: f64 = 1.5;

/// One agent's progress towards its current target.
#[derive(Clone, Debug, Default)]
pub(crate) struct Progress {
    target_m: Option<[f64; 2]>,
    /// The closest the agent has come since the last progress or stall, m.
    best_m: f64,
    /// Periods since `best_m` last improved by [`PROGRESS_M`].
    idle: u32,
    /// Periods of yielding left.
    yield_left: u32,
}

impl Progress {
    /// Forget everything (a new mission).
    pub(crate) fn reset(&mut self) {
        *self = Self::default();
    }

    /// Takes this period's distance to `target_m` and returns whether the agent yields this
    /// period. `home_m`: within it the agent is home and never stalls. `period_s`: the
    /// planner period.
    pub(crate) fn update(
        &mut self,
        at_m: [f64; 2],
        target_m: [f64; 2],
        home_m: f64,
        period_s: f64,
    ) -> bool {
        let dist = (at_m[0] - target_m[0]).hypot(at_m[1] - target_m[1]);
        let same = self
            .target_m
            .is_some_and(|t| (t[0] - target_m[0]).hypot(t[1] - target_m[1]) < 1e-6);
        if !same {
            *self = Self {
                target_m: Some(target_m),
                best_m: dist,
                ..Self::default()
            };
            return false;
        }
        if self.yield_left > 0 {
            self.yield_left -= 1;
            if self.yield_left > 0 {
                return true;
            }
            // The yield is over: measure progress afresh from here.
            self.best_m = dist;
            self.idle = 0;
            return false;
        }
        if dist < self.best_m - PROGRESS_M || dist < home_m {
            self.best_m = dist;
            self.idle = 0;
            return false;
        }
        self.idle += 1;
        if f64::from(self.idle) * period_s >= STALL_S {
            self.yield_left = (YIELD_S / period_s).round().max(1.0) as u32;
            self.idle = 0;
            return true;
        }
        false
    }
}

/// A neighbour as a yielding agent sees it: where its intent starts and its target.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Neighbour {
    pub at_m: [f64; 2],
    pub target_m: [f64; 2],
}

/// The direction (unit vector) a yielding agent at `at_m` steps to, off the ways of the
/// neighbours that rank before it and lie within `range_m`; `None` when no such neighbour
/// is near (the agent keeps its usual aim). For each: away from the line of its way to its
/// target (on whichever side the agent already is, its right if the agent is on the line),
/// plus half as much straight away from it, weighted by closeness.
pub(crate) fn yield_direction(
    at_m: [f64; 2],
    before: impl IntoIterator<Item = Neighbour>,
    range_m: f64,
) -> Option<[f64; 2]> {
    let mut push = [0.0_f64; 2];
    let mut any = false;
    for n in before {
        let r = [at_m[0] - n.at_m[0], at_m[1] - n.at_m[1]];
        let dist = r[0].hypot(r[1]);
        if dist >= range_m {
            continue;
        }
        any = true;
        let away = if dist > 1e-9 {
            [r[0] / dist, r[1] / dist]
        } else {
            [1.0, 0.0]
        };
        let way = [n.target_m[0] - n.at_m[0], n.target_m[1] - n.at_m[1]];
        let way_len = way[0].hypot(way[1]);
        let side = if way_len > 1e-9 {
            let w = [way[0] / way_len, way[1] / way_len];
            let along = r[0] * w[0] + r[1] * w[1];
            let lateral = [r[0] - along * w[0], r[1] - along * w[1]];
            let l = lateral[0].hypot(lateral[1]);
            if l > 1e-3 {
                [lateral[0] / l, lateral[1] / l]
            } else {
                // On its way: step to its right.
                [w[1], -w[0]]
            }
        } else {
            away
        };
        let weight = 1.0 - dist / range_m;
        push[0] += weight * (side[0] + 0.5 * away[0]);
        push[1] += weight * (side[1] + 0.5 * away[1]);
    }
    let norm = push[0].hypot(push[1]);
    (any && norm > 1e-9).then(|| [push[0] / norm, push[1] / norm])
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: f64 = 0.1;

    #[test]
    fn an_agent_that_keeps_coming_closer_never_yields() {
        let mut p = Progress::default();
        for k in 0..200 {
            let x = 5.0 - 0.02 * f64::from(k);
            assert!(!p.update([x, 0.0], [0.0, 0.0], 0.3, T), "period {k}");
        }
    }

    #[test]
    fn an_agent_stuck_for_the_stall_time_yields_for_the_yield_time_then_measures_again() {
        let mut p = Progress::default();
        let stall = (STALL_S / T).round() as usize;
        let yields = (YIELD_S / T).round() as usize;
        let flags: Vec<bool> = (0..stall + yields + stall + 1)
            .map(|_| p.update([2.0, 0.0], [0.0, 0.0], 0.3, T))
            .collect();
        // First period takes the target; then `stall` idle periods, the last of which stalls.
        assert!(flags[..stall].iter().all(|f| !f));
        assert!(flags[stall..stall + yields].iter().all(|&f| f), "{flags:?}");
        assert!(!flags[stall + yields]);
        // After the yield, a fresh count: the next stall comes `stall` periods later.
        assert!(
            flags[stall + yields + 1..stall + yields + stall]
                .iter()
                .all(|f| !f)
        );
        assert!(flags[stall + yields + stall], "{flags:?}");
    }

    #[test]
    fn a_new_target_or_being_home_clears_the_stall() {
        let mut p = Progress::default();
        let stall = (STALL_S / T).round() as usize;
        for _ in 0..stall - 1 {
            assert!(!p.update([2.0, 0.0], [0.0, 0.0], 0.3, T));
        }
        // A new target restarts the count.
        for _ in 0..stall - 1 {
            assert!(!p.update([2.0, 0.0], [0.0, 1.0], 0.3, T));
        }
        // Home never stalls.
        for _ in 0..3 * stall {
            assert!(!p.update([0.1, 1.0], [0.0, 1.0], 0.3, T));
        }
    }

    #[test]
    fn a_yielding_agent_steps_off_the_way_of_those_before_it() {
        // A neighbour at the origin heading +x; the agent ahead of it, a little to its left.
        let n = Neighbour {
            at_m: [0.0, 0.0],
            target_m: [3.0, 0.0],
        };
        let d = yield_direction([0.5, 0.1], [n], 0.8).expect("near");
        assert!(d[1] > 0.8, "steps to its own side (+y): {d:?}");
        // Exactly on the way: to the neighbour's right (−y).
        let d = yield_direction([0.5, 0.0], [n], 0.8).expect("near");
        assert!(d[1] < -0.8, "{d:?}");
        // Out of range: keep the usual aim.
        assert!(yield_direction([2.0, 0.0], [n], 0.8).is_none());
        assert!(yield_direction([0.5, 0.0], [], 0.8).is_none());
    }
}
