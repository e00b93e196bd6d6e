//! Seeded randomness for the virtual Crazyflie: one ChaCha8 stream per purpose (sensor noise,
//! transport faults), each derived from the run seed and the drone's name, so adding a draw
//! in one place never shifts the numbers drawn in another and runs are reproducible.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A seeded random stream with the few distributions the simulator needs.
#[derive(Clone, Debug)]
pub struct SimRng {
    rng: ChaCha8Rng,
}

/// FNV-1a of `s` (stable across Rust versions, unlike `DefaultHasher`).
fn fnv1a(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

impl SimRng {
    /// The stream `purpose` of drone `name` in a run seeded with `seed`.
    pub fn new(seed: u64, name: &str, purpose: &str) -> Self {
        let mixed = seed ^ fnv1a(name).rotate_left(17) ^ fnv1a(purpose).rotate_left(41);
        Self {
            rng: ChaCha8Rng::seed_from_u64(mixed),
        }
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.rng.random::<f64>()
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        p > 0.0 && self.uniform() < p
    }

    /// Normal with standard deviation `std` (0 draws nothing and returns 0, so zero-noise
    /// configurations stay exact and cheap). Box–Muller.
    pub fn normal(&mut self, std: f64) -> f64 {
        if std == 0.0 {
            return 0.0;
        }
        let u1 = self.uniform().max(f64::MIN_POSITIVE);
        let u2 = self.uniform();
        std * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let draw = |name: &str, purpose: &str| {
            let mut r = SimRng::new(3, name, purpose);
            (0..4).map(|_| r.uniform()).collect::<Vec<_>>()
        };
        assert_eq!(draw("cf1", "noise"), draw("cf1", "noise"));
        assert_ne!(draw("cf1", "noise"), draw("cf2", "noise"));
        assert_ne!(draw("cf1", "noise"), draw("cf1", "link"));
    }

    #[test]
    fn normal_has_the_requested_spread() {
        let mut r = SimRng::new(1, "cf", "test");
        let n = 20_000;
        let xs: Vec<f64> = (0..n).map(|_| r.normal(2.0)).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.05, "mean {mean}");
        assert!((var.sqrt() - 2.0).abs() < 0.05, "std {}", var.sqrt());
        assert_eq!(r.normal(0.0), 0.0);
    }
}
