//! The centralised QP's obstacle rows: every agent against every fixed obstacle of the
//! request, linearised once per call (see `collision::obstacle_rows`). Positions in m.

use nalgebra::DVector;

use super::super::collision::obstacle_rows;
use super::super::horizon::{HalfPlane, ObstacleRow};
use super::super::planner::PlanObstacle;
use super::CentralSolver;

impl CentralSolver {
    /// The rows of this call, around `nominal` (positions `[agent][k]`, k = 0..=N) or the
    /// free responses `free` when there is none.
    pub(super) fn obstacle_rows(
        &self,
        free: &[Vec<[f64; 2]>],
        nominal: Option<&[Vec<[f64; 2]>]>,
        refs: &[DVector<f64>],
        delta_m: f64,
        obstacles: &[PlanObstacle],
    ) -> Vec<(ObstacleRow, HalfPlane)> {
        let mut out = Vec::new();
        for (n, o) in obstacles.iter().enumerate() {
            for i in 0..self.agents {
                let around = nominal.map_or(&free[i], |p| &p[i]);
                let target = self.model.position(&refs[i]);
                let rows = obstacle_rows(
                    around,
                    &free[i],
                    target,
                    o,
                    delta_m,
                    &self.reach_m,
                    i,
                    self.agents + n,
                );
                out.extend(rows.into_iter().map(|(k, h, _)| (ObstacleRow { i, k }, h)));
            }
        }
        out
    }
}
