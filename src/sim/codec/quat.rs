//! The compressed quaternion of full-state setpoints and `stateEstimateZ.quat`
//! (`quatcompress.h` format): 2-bit index of the largest |component| (x, y, z, w order),
//! then for each other component a sign bit and a 9-bit magnitude scaled by 1/√2.

/// Decompress a quaternion packed as in the full-state setpoint (`quatcompress.h` format):
/// 2-bit index of the largest component (x, y, z, w order), then for each other component a
/// sign bit and a 9-bit magnitude scaled by 1/√2. Returns (x, y, z, w).
pub fn decompress_quaternion(packed: u32) -> [f64; 4] {
    let largest = (packed >> 30) as usize & 0x3;
    let mut q = [0.0f64; 4];
    let mut sum_squares = 0.0;
    let mut bits = packed;
    for i in (0..4).rev() {
        if i == largest {
            continue;
        }
        let magnitude = (bits & 0x1FF) as f64;
        let negative = (bits >> 9) & 1 == 1;
        bits >>= 10;
        let v = std::f64::consts::FRAC_1_SQRT_2 * magnitude / 511.0;
        q[i] = if negative { -v } else { v };
        sum_squares += v * v;
    }
    q[largest] = (1.0 - sum_squares).max(0.0).sqrt();
    // A corrupt packet can encode three components whose squares exceed 1: renormalise.
    let norm = q.iter().map(|c| c * c).sum::<f64>().sqrt();
    if norm > 1.0 {
        q.iter_mut().for_each(|c| *c /= norm);
    }
    q
}

/// Compress a unit quaternion (x, y, z, w) the same way (for `stateEstimateZ.quat`).
pub fn compress_quaternion(q: [f64; 4]) -> u32 {
    let mut largest = 0;
    for i in 1..4 {
        if q[i].abs() > q[largest].abs() {
            largest = i;
        }
    }
    let negate = q[largest] < 0.0;
    let mut packed = largest as u32;
    for (i, &c) in q.iter().enumerate() {
        if i == largest {
            continue;
        }
        let negative = (c < 0.0) ^ negate;
        let magnitude = ((511.0 * c.abs() / std::f64::consts::FRAC_1_SQRT_2 + 0.5) as u32).min(511);
        packed = (packed << 10) | ((negative as u32) << 9) | magnitude;
    }
    packed
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn quaternion_compression_round_trips() {
        let half = std::f64::consts::FRAC_PI_8.sin();
        let q = [0.1, -0.2, half, (1.0f64 - 0.01 - 0.04 - half * half).sqrt()];
        let back = decompress_quaternion(compress_quaternion(q));
        for i in 0..4 {
            assert!((back[i] - q[i]).abs() < 2e-3, "{back:?} vs {q:?}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { failure_persistence: Some(Box::new(proptest::test_runner::FileFailurePersistence::WithSource("proptest-regressions"))), ..ProptestConfig::default() })]

        #[test]
        fn quaternion_decompression_is_unit(packed in any::<u32>()) {
            let q = decompress_quaternion(packed);
            let n: f64 = q.iter().map(|c| c * c).sum();
            prop_assert!(n.is_finite() && n <= 1.0 + 1e-9);
        }
    }
}
