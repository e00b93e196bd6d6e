//! Time-indexed series for review lookups: [`Series`] (sorted log times, each with an index
//! into [`crate::record::FlightLog::messages`]), [`MinPyramid`] (block minima of a sampled
//! signal, to draw "the minimum so far" charts in a bounded number of points) and
//! [`PrefixQuantiles`] (nearest-rank quantiles of every prefix of a sample stream, so "p99 of
//! the calls up to t" is one lookup).
//!
//! Times are run-clock [`Nanos`]; lookups are binary searches, never scans.

use std::cmp::{Ordering, Reverse};
use std::collections::BinaryHeap;
use std::ops::Range;

use crate::time::Nanos;

/// Log times in order, each with the index of its message in the log.
#[derive(Clone, Debug, Default)]
pub struct Series {
    pub t_ns: Vec<Nanos>,
    pub idx: Vec<u32>,
}

impl Series {
    pub fn push(&mut self, t_ns: Nanos, idx: u32) {
        self.t_ns.push(t_ns);
        self.idx.push(idx);
    }

    pub fn len(&self) -> usize {
        self.t_ns.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t_ns.is_empty()
    }

    /// How many entries are at or before `t_ns`.
    pub fn count_at(&self, t_ns: Nanos) -> usize {
        self.t_ns.partition_point(|&t| t <= t_ns)
    }

    /// Position (in this series) of the last entry at or before `t_ns`.
    pub fn pos_at(&self, t_ns: Nanos) -> Option<usize> {
        self.count_at(t_ns).checked_sub(1)
    }

    /// Message index of the last entry at or before `t_ns`.
    pub fn latest(&self, t_ns: Nanos) -> Option<u32> {
        self.pos_at(t_ns).map(|k| self.idx[k])
    }

    /// Positions of the entries with `t0_ns <= t <= t1_ns`.
    pub fn range(&self, t0_ns: Nanos, t1_ns: Nanos) -> Range<usize> {
        let a = self.t_ns.partition_point(|&t| t < t0_ns);
        a..self.count_at(t1_ns).max(a)
    }
}

/// Minima of a sampled signal over blocks of 1, 2, 4, … samples (NaN samples are ignored;
/// a block of NaN only is NaN).
#[derive(Clone, Debug, Default)]
pub struct MinPyramid {
    levels: Vec<Vec<f64>>,
}

fn nan_min(a: f64, b: f64) -> f64 {
    if a.is_nan() {
        b
    } else if b.is_nan() {
        a
    } else {
        a.min(b)
    }
}

impl MinPyramid {
    pub fn new(samples: Vec<f64>) -> Self {
        let mut levels = vec![samples];
        while let Some(last) = levels.last()
            && last.len() > 1
        {
            let next = last
                .chunks(2)
                .map(|c| c.iter().copied().fold(f64::NAN, nan_min));
            let next: Vec<f64> = next.collect();
            levels.push(next);
        }
        Self { levels }
    }

    /// Samples `a..b` as at most about `max_points` (position, minimum) pairs: each pair is
    /// the minimum over a block of consecutive samples, and its position is the block's
    /// first sample. Dips are never lost to decimation. O(`max_points`).
    pub fn range_blocks(&self, a: usize, b: usize, max_points: usize) -> Vec<(usize, f64)> {
        let Some(base) = self.levels.first() else {
            return Vec::new();
        };
        let b = b.min(base.len());
        if a >= b {
            return Vec::new();
        }
        let n = b - a;
        let max_points = max_points.max(1);
        let mut level = 0;
        while level + 1 < self.levels.len() && (n >> level) > max_points {
            level += 1;
        }
        let block = 1usize << level;
        let min_of = |r: std::ops::Range<usize>| base[r].iter().copied().fold(f64::NAN, nan_min);
        let mut out = Vec::with_capacity(n / block + 2);
        let mut pos = a;
        let aligned = a.div_ceil(block) * block;
        if aligned > a {
            let end = aligned.min(b);
            out.push((a, min_of(a..end)));
            pos = end;
        }
        while pos + block <= b {
            out.push((pos, self.levels[level][pos / block]));
            pos += block;
        }
        if pos < b {
            out.push((pos, min_of(pos..b)));
        }
        out
    }
}

/// A total order on f64 for the heaps.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Ord64(f64);

impl Eq for Ord64 {}

impl PartialOrd for Ord64 {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Ord64 {
    fn cmp(&self, other: &Self) -> Ordering {
        self.0.total_cmp(&other.0)
    }
}

/// The nearest-rank `q`-quantile (the value of rank ⌈q·n⌉ among the n samples sorted, as
/// [`crate::record::FlightSummary`] computes its percentiles) of every prefix of a stream,
/// in O(log n) per sample: a max-heap keeps the lowest ⌈q·n⌉ samples, a min-heap the rest.
pub fn prefix_quantiles(samples: impl IntoIterator<Item = f64>, q: f64) -> Vec<f64> {
    let q = if q.is_finite() {
        q.clamp(0.0, 1.0)
    } else {
        0.5
    };
    let mut low: BinaryHeap<Ord64> = BinaryHeap::new();
    let mut high: BinaryHeap<Reverse<Ord64>> = BinaryHeap::new();
    let mut out = Vec::new();
    for x in samples {
        match low.peek() {
            Some(top) if x > top.0 => high.push(Reverse(Ord64(x))),
            _ => low.push(Ord64(x)),
        }
        let n = low.len() + high.len();
        let rank = ((q * n as f64).ceil() as usize).clamp(1, n);
        while low.len() > rank {
            if let Some(v) = low.pop() {
                high.push(Reverse(v));
            }
        }
        while low.len() < rank {
            match high.pop() {
                Some(Reverse(v)) => low.push(v),
                None => break,
            }
        }
        out.push(low.peek().map_or(f64::NAN, |v| v.0));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn nearest_rank(s: &[f64], q: f64) -> f64 {
        let mut v = s.to_vec();
        v.sort_by(f64::total_cmp);
        let rank = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
        v[rank - 1]
    }

    #[test]
    fn prefix_quantiles_match_sorting_every_prefix() {
        let mut x = 12345u64;
        let samples: Vec<f64> = (0..500)
            .map(|_| {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (x >> 40) as f64 / 1000.0
            })
            .collect();
        for q in [0.0, 0.5, 0.99, 1.0] {
            let got = prefix_quantiles(samples.iter().copied(), q);
            for n in 1..=samples.len() {
                assert_eq!(got[n - 1], nearest_rank(&samples[..n], q), "q {q} n {n}");
            }
        }
    }

    #[test]
    fn series_lookups_are_inclusive_at_the_time() {
        let mut s = Series::default();
        for (k, t) in [10, 20, 20, 30].into_iter().enumerate() {
            s.push(t, k as u32 * 7);
        }
        assert_eq!(s.latest(5), None);
        assert_eq!(s.latest(10), Some(0));
        assert_eq!(s.latest(25), Some(14));
        assert_eq!(s.latest(99), Some(21));
        assert_eq!(s.range(15, 30), 1..4);
        assert_eq!(s.range(31, 40), 4..4);
        assert_eq!(s.range(20, 10), 1..1);
    }

    #[test]
    fn pyramid_blocks_keep_the_dip_and_stay_bounded() {
        let mut v: Vec<f64> = (0..1000).map(|k| 1.0 + (k % 7) as f64).collect();
        v[613] = 0.1;
        v[5] = f64::NAN;
        let p = MinPyramid::new(v.clone());
        for (a, b) in [(0, 1000), (3, 1000), (37, 777), (600, 614), (0, 600)] {
            let blocks = p.range_blocks(a, b, 100);
            assert!(blocks.len() <= 102, "{a}..{b}: {}", blocks.len());
            assert_eq!(blocks[0].0, a);
            assert!(blocks.windows(2).all(|w| w[0].0 < w[1].0));
            let lowest = blocks.iter().map(|b| b.1).fold(f64::INFINITY, f64::min);
            let want = v[a..b]
                .iter()
                .copied()
                .filter(|x| !x.is_nan())
                .fold(f64::INFINITY, f64::min);
            assert_eq!(lowest, want, "{a}..{b}");
        }
        assert_eq!(
            p.range_blocks(0, 3, 100),
            vec![(0, 1.0), (1, 2.0), (2, 3.0)]
        );
        assert!(p.range_blocks(0, 0, 10).is_empty());
        assert!(p.range_blocks(900, 2000, 10).len() <= 12);
    }
}
