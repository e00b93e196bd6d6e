//! Separation monitor: every pairwise distance between drones with a position, the closest
//! pair against the safety radius Δ, a history of the minimum for the chart, and the alarm
//! level with its transitions (which the mission turns into events).
//!
//! Distances are 3-D Euclidean, metres, on the drones' state estimates (what the console
//! knows; a test may also check the simulator's truth).

use std::collections::VecDeque;

use super::snapshot::{AlarmLevel, SeparationView};

/// History kept for the chart, s.
pub const HISTORY_S: f64 = 60.0;

/// The monitor.
#[derive(Clone, Debug)]
pub struct SeparationMonitor {
    delta_m: f64,
    margin_m: f64,
    level: AlarmLevel,
    history: VecDeque<(f64, f64)>,
    min_so_far: Option<(f64, usize, usize, f64)>,
    last: SeparationView,
}

/// A change of alarm level, for the event log.
#[derive(Clone, Debug, PartialEq)]
pub struct AlarmChange {
    pub from: AlarmLevel,
    pub to: AlarmLevel,
    /// The closest pair at the change and its distance, m.
    pub pair: Option<(usize, usize, f64)>,
}

impl SeparationMonitor {
    pub fn new(delta_m: f64, margin_m: f64) -> Self {
        Self {
            delta_m,
            margin_m,
            level: AlarmLevel::Clear,
            history: VecDeque::new(),
            min_so_far: None,
            last: SeparationView::default(),
        }
    }

    /// Update with the positions (`None` for drones without one) at time `t_s`.
    pub fn update(&mut self, t_s: f64, positions: &[Option<[f64; 3]>]) -> Option<AlarmChange> {
        let mut pairs = Vec::new();
        for i in 0..positions.len() {
            for j in i + 1..positions.len() {
                if let (Some(a), Some(b)) = (positions[i], positions[j]) {
                    let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2))
                        .sqrt();
                    pairs.push((i, j, d));
                }
            }
        }
        pairs.sort_by(|a, b| a.2.total_cmp(&b.2));
        let min = pairs.first().copied();
        if let Some((i, j, d)) = min {
            self.history.push_back((t_s, d));
            if self.min_so_far.is_none_or(|m| d < m.3) {
                self.min_so_far = Some((t_s, i, j, d));
            }
        }
        while self
            .history
            .front()
            .is_some_and(|(t, _)| *t < t_s - HISTORY_S)
        {
            self.history.pop_front();
        }
        let level = match min {
            Some((_, _, d)) if d < self.delta_m => AlarmLevel::Violation,
            Some((_, _, d)) if d < self.delta_m + self.margin_m => AlarmLevel::Warning,
            _ => AlarmLevel::Clear,
        };
        let change = (level != self.level).then_some(AlarmChange {
            from: self.level,
            to: level,
            pair: min,
        });
        self.level = level;
        self.last = SeparationView {
            pairs,
            min,
            history: self.history.iter().copied().collect(),
            alarm: level,
            min_so_far_m: self.min_so_far.map(|m| m.3),
        };
        change
    }

    /// The view for the screen.
    pub fn view(&self) -> &SeparationView {
        &self.last
    }

    /// Smallest separation seen: (t_s, a, b, distance m).
    pub fn min_so_far(&self) -> Option<(f64, usize, usize, f64)> {
        self.min_so_far
    }

    pub fn level(&self) -> AlarmLevel {
        self.level
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_and_transitions() {
        let mut m = SeparationMonitor::new(0.33, 0.05);
        let far = [Some([0.0, 0.0, 0.5]), Some([1.0, 0.0, 0.5]), None];
        assert_eq!(m.update(0.0, &far), None);
        assert_eq!(
            m.view().pairs.len(),
            1,
            "a drone without a position has no pairs"
        );
        let warn = [
            Some([0.0, 0.0, 0.5]),
            Some([0.36, 0.0, 0.5]),
            Some([2.0, 0.0, 0.5]),
        ];
        let c = m.update(1.0, &warn).unwrap();
        assert_eq!((c.from, c.to), (AlarmLevel::Clear, AlarmLevel::Warning));
        assert_eq!(m.view().pairs[0].0, 0);
        assert_eq!(m.view().pairs[0].1, 1, "closest pair first");
        let viol = [
            Some([0.0, 0.0, 0.5]),
            Some([0.2, 0.0, 0.5]),
            Some([2.0, 0.0, 0.5]),
        ];
        assert_eq!(m.update(2.0, &viol).unwrap().to, AlarmLevel::Violation);
        assert_eq!(m.update(3.0, &viol), None, "no repeated change");
        assert_eq!(m.update(4.0, &far).unwrap().to, AlarmLevel::Clear);
        let (t, a, b, d) = m.min_so_far().unwrap();
        assert_eq!((t, a, b), (2.0, 0, 1));
        assert!((d - 0.2).abs() < 1e-12);
        assert_eq!(m.view().history.len(), 5);
    }
}
