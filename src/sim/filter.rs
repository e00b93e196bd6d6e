//! The firmware's second-order low-pass filter (`filter.c`, `lpf2pInit` / `lpf2pApply`): a
//! Butterworth biquad designed by the bilinear transform with pre-warping, direct form II.
//! The firmware uses it on the IMU (`sensors_bmi088_bmp3xx.c`: gyro 80 Hz, accelerometer
//! 30 Hz, both sampled at 1 kHz) and on the D terms of the position/velocity PIDs
//! (`position_controller_pid.c` with `platform_defaults.h` `PID_*_FILT_CUTOFF` = 20 Hz,
//! sampled at `POSITION_RATE` = 100 Hz).
//!
//! Units: frequencies in Hz; the filtered quantity keeps its own unit.

use std::f64::consts::PI;

/// Gyro low-pass cut-off, Hz (`sensors_bmi088_bmp3xx.c` `GYRO_LPF_CUTOFF_FREQ`).
pub const GYRO_LPF_CUTOFF_HZ: f64 = 80.0;
/// Accelerometer low-pass cut-off, Hz (`sensors_bmi088_bmp3xx.c` `ACCEL_LPF_CUTOFF_FREQ`).
pub const ACC_LPF_CUTOFF_HZ: f64 = 30.0;
/// IMU sample rate the sensor filters are designed for, Hz (`lpf2pInit(…, 1000, …)`).
pub const IMU_SAMPLE_HZ: f64 = 1000.0;

/// One second-order low-pass filter (`lpf2pData`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Lpf2p {
    b0: f64,
    b1: f64,
    b2: f64,
    a1: f64,
    a2: f64,
    d1: f64,
    d2: f64,
}

impl Lpf2p {
    /// `lpf2pInit(sample_hz, cutoff_hz)`: coefficients and zeroed delay elements. The
    /// firmware leaves the filter untouched for a cut-off ≤ 0; here that (and any
    /// non-finite or above-Nyquist design) gives a pass-through filter, so a bad
    /// parameter can never produce NaN coefficients.
    pub fn new(sample_hz: f64, cutoff_hz: f64) -> Self {
        let valid = sample_hz.is_finite()
            && cutoff_hz.is_finite()
            && cutoff_hz > 0.0
            && cutoff_hz < sample_hz / 2.0;
        if !valid {
            return Self {
                b0: 1.0,
                ..Self::default()
            };
        }
        let ohm = (PI * cutoff_hz / sample_hz).tan();
        let k = 2.0 * (PI / 4.0).cos() * ohm;
        let c = 1.0 + k + ohm * ohm;
        let b0 = ohm * ohm / c;
        Self {
            b0,
            b1: 2.0 * b0,
            b2: b0,
            a1: 2.0 * (ohm * ohm - 1.0) / c,
            a2: (1.0 - k + ohm * ohm) / c,
            d1: 0.0,
            d2: 0.0,
        }
    }

    /// `lpf2pApply`: filter one sample. A non-finite internal value is replaced by the
    /// sample itself, as the firmware does, so a NaN or ∞ never sticks in the filter.
    pub fn apply(&mut self, sample: f64) -> f64 {
        let mut d0 = sample - self.d1 * self.a1 - self.d2 * self.a2;
        if !d0.is_finite() {
            d0 = sample;
        }
        let out = d0 * self.b0 + self.d1 * self.b1 + self.d2 * self.b2;
        self.d2 = self.d1;
        self.d1 = d0;
        out
    }
}

/// Three independent [`Lpf2p`] filters, one per axis.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Lpf2p3([Lpf2p; 3]);

impl Lpf2p3 {
    pub fn new(sample_hz: f64, cutoff_hz: f64) -> Self {
        Self([Lpf2p::new(sample_hz, cutoff_hz); 3])
    }

    pub fn apply(&mut self, v: [f64; 3]) -> [f64; 3] {
        [0, 1, 2].map(|i| self.0[i].apply(v[i]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Steady-state gain and phase (rad, negative = lag) of `f` at `freq_hz`, measured by
    /// driving it with a sine and correlating the last whole periods.
    fn response(mut f: Lpf2p, sample_hz: f64, freq_hz: f64) -> (f64, f64) {
        let n = (sample_hz * 4.0) as usize;
        let w = 2.0 * PI * freq_hz / sample_hz;
        let (mut re, mut im, mut count) = (0.0, 0.0, 0.0);
        let periods = (n as f64 / 2.0 * freq_hz / sample_hz).floor();
        let tail = (periods * sample_hz / freq_hz).round() as usize;
        for k in 0..n {
            let y = f.apply((w * k as f64).sin());
            if k >= n - tail {
                re += y * (w * k as f64).sin();
                im += y * (w * k as f64).cos();
                count += 1.0;
            }
        }
        let (re, im) = (2.0 * re / count, 2.0 * im / count);
        ((re * re + im * im).sqrt(), im.atan2(re))
    }

    #[test]
    fn butterworth_gain_and_phase_at_known_frequencies() {
        // Gyro filter: unity at DC, −3 dB and −90° at the cut-off (bilinear transform with
        // pre-warping puts the analogue cut-off exactly there), steep roll-off above.
        let gyro = Lpf2p::new(IMU_SAMPLE_HZ, GYRO_LPF_CUTOFF_HZ);
        let (g, ph) = response(gyro, IMU_SAMPLE_HZ, GYRO_LPF_CUTOFF_HZ);
        assert!((g - 0.5f64.sqrt()).abs() < 0.01, "gain at cut-off {g}");
        assert!((ph + PI / 2.0).abs() < 0.02, "phase at cut-off {ph}");
        let (g, _) = response(gyro, IMU_SAMPLE_HZ, 5.0);
        assert!((g - 1.0).abs() < 0.005, "pass band {g}");
        let (g, _) = response(gyro, IMU_SAMPLE_HZ, 320.0);
        assert!(g < 0.06, "two octaves above: {g}");
        // Accelerometer filter at 30 Hz; D-term filter 20 Hz at 100 Hz.
        let acc = Lpf2p::new(IMU_SAMPLE_HZ, ACC_LPF_CUTOFF_HZ);
        let (g, ph) = response(acc, IMU_SAMPLE_HZ, ACC_LPF_CUTOFF_HZ);
        assert!((g - 0.5f64.sqrt()).abs() < 0.01 && (ph + PI / 2.0).abs() < 0.02);
        let d = Lpf2p::new(100.0, 20.0);
        let (g, ph) = response(d, 100.0, 20.0);
        assert!((g - 0.5f64.sqrt()).abs() < 0.01 && (ph + PI / 2.0).abs() < 0.03);
        // At 10 Hz the D filter already lags ≈ 38° — what a tuned kd has to live with.
        let (_, ph) = response(d, 100.0, 10.0);
        assert!((ph + 0.669).abs() < 0.03, "{ph}");
    }

    #[test]
    fn dc_gain_is_one_and_bad_values_do_not_stick() {
        let mut f = Lpf2p::new(IMU_SAMPLE_HZ, GYRO_LPF_CUTOFF_HZ);
        let mut y = 0.0;
        for _ in 0..200 {
            y = f.apply(3.0);
        }
        assert!((y - 3.0).abs() < 1e-9);
        f.apply(f64::NAN);
        f.apply(f64::INFINITY);
        for _ in 0..200 {
            y = f.apply(1.0);
        }
        assert!((y - 1.0).abs() < 1e-9, "recovered: {y}");
        for cutoff in [0.0, -5.0, f64::NAN, 600.0] {
            let mut p = Lpf2p::new(IMU_SAMPLE_HZ, cutoff);
            assert_eq!(p.apply(2.5), 2.5, "pass-through for cut-off {cutoff}");
        }
    }
}
