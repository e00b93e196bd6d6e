//! Battery of the virtual Crazyflie: a single-cell LiPo that drains with the current drawn
//! (idle electronics plus motors, growing as thrust^1.5) and, with the battery-sag fault,
//! sags under load by current × internal resistance. Feeds `pm.vbat`, `pm.vbatMV`,
//! `pm.state` (0 on battery, 3 low power after 1 s below the threshold) and
//! `pm.batteryLevel` (percent, from the measured voltage, as the firmware estimates it).
//!
//! Units: V, A, mAh, s. Thrust is battery-compensated in the firmware, so the voltage does
//! not change the thrust a command produces (not modelled: brown-out at very low voltage).

use super::config::BatteryConfig;

/// Open-circuit voltage of a 1S LiPo against state of charge (0, 10, …, 100 %).
const OCV_V: [f64; 11] = [
    3.00, 3.60, 3.70, 3.75, 3.79, 3.83, 3.87, 3.93, 4.00, 4.08, 4.20,
];

/// `pm.state` values.
pub const PM_BATTERY: f64 = 0.0;
pub const PM_LOW_POWER: f64 = 3.0;
const LOW_DEBOUNCE_S: f64 = 1.0;

fn ocv(soc: f64) -> f64 {
    let x = soc.clamp(0.0, 1.0) * 10.0;
    let i = (x.floor() as usize).min(9);
    OCV_V[i] + (OCV_V[i + 1] - OCV_V[i]) * (x - i as f64)
}

fn soc_of_voltage(v: f64) -> f64 {
    if v <= OCV_V[0] {
        return 0.0;
    }
    for i in 0..10 {
        if v <= OCV_V[i + 1] {
            return (i as f64 + (v - OCV_V[i]) / (OCV_V[i + 1] - OCV_V[i])) / 10.0;
        }
    }
    1.0
}

/// The battery state.
#[derive(Clone, Debug)]
pub struct Battery {
    cfg: BatteryConfig,
    /// Remaining charge, mAh.
    charge_mah: f64,
    /// Internal resistance of the sag fault, Ω.
    sag_ohm: f64,
    current_a: f64,
    low_for_s: f64,
}

impl Battery {
    pub fn new(cfg: &BatteryConfig, sag_ohm: f64) -> Self {
        Self {
            charge_mah: cfg.capacity_mah * cfg.start_percent / 100.0,
            cfg: cfg.clone(),
            sag_ohm,
            current_a: cfg.idle_current_a,
            low_for_s: 0.0,
        }
    }

    pub fn set_sag_ohm(&mut self, ohm: f64) {
        self.sag_ohm = ohm;
    }

    /// Drain for `dt_s` while the motors produce `thrust_n` (hover needs `hover_thrust_n`).
    pub fn step(&mut self, dt_s: f64, thrust_n: f64, hover_thrust_n: f64) {
        let load = (thrust_n / hover_thrust_n).max(0.0);
        self.current_a = self.cfg.idle_current_a + self.cfg.hover_current_a * load.powf(1.5);
        self.charge_mah = (self.charge_mah - self.current_a * dt_s / 3.6).max(0.0);
        if self.voltage_v() < self.cfg.low_voltage_v {
            self.low_for_s += dt_s;
        } else {
            self.low_for_s = 0.0;
        }
    }

    /// State of charge, 0 ..= 1.
    pub fn soc(&self) -> f64 {
        self.charge_mah / self.cfg.capacity_mah
    }

    /// Terminal voltage (without measurement noise), V.
    pub fn voltage_v(&self) -> f64 {
        ocv(self.soc()) - self.current_a * self.sag_ohm
    }

    /// `pm.state`.
    pub fn pm_state(&self) -> f64 {
        if self.low_for_s >= LOW_DEBOUNCE_S {
            PM_LOW_POWER
        } else {
            PM_BATTERY
        }
    }

    /// `pm.batteryLevel` for a measured voltage, percent.
    pub fn level_percent(measured_v: f64) -> f64 {
        (soc_of_voltage(measured_v) * 100.0).round()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drains_faster_when_flying_and_sags_with_the_fault() {
        let cfg = BatteryConfig::default();
        let mut idle = Battery::new(&cfg, 0.0);
        let mut flying = Battery::new(&cfg, 0.0);
        for _ in 0..600 {
            idle.step(0.1, 0.0, 0.28);
            flying.step(0.1, 0.28, 0.28);
        }
        assert!(
            flying.soc() < idle.soc() - 0.1,
            "{} vs {}",
            flying.soc(),
            idle.soc()
        );
        let mut sagging = Battery::new(&cfg, 0.15);
        sagging.step(0.01, 0.28, 0.28);
        let mut healthy = Battery::new(&cfg, 0.0);
        healthy.step(0.01, 0.28, 0.28);
        assert!((healthy.voltage_v() - sagging.voltage_v() - 0.15 * 2.22).abs() < 1e-3);
        assert_eq!(Battery::level_percent(4.2), 100.0);
        assert_eq!(Battery::level_percent(3.0), 0.0);
    }

    #[test]
    fn low_power_after_a_second_below_threshold() {
        let cfg = BatteryConfig {
            start_percent: 1.0,
            ..BatteryConfig::default()
        };
        let mut b = Battery::new(&cfg, 0.0);
        b.step(0.5, 0.0, 0.28);
        assert_eq!(b.pm_state(), PM_BATTERY);
        b.step(0.6, 0.0, 0.28);
        assert_eq!(b.pm_state(), PM_LOW_POWER);
    }
}
