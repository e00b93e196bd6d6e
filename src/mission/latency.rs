//! How old each estimate is when the planner uses it, and how late its setpoints take
//! effect — so the planner can start each drone's plan where the drone will be when the
//! plan's first command reaches it, not where it was when its estimate left it.
//!
//! Why: an estimate reaches the console one downlink delay after the drone stamped it (host
//! latency, the radio's round robin, ARQ resends on a lossy link), and a setpoint reaches the
//! drone one uplink delay after it is sent. One-step delay compensation (seed Section 9.1,
//! [`super::planning`]) covers the planning period T but takes the estimate as the state at
//! the request and the command as applied at once. A drone at speed v is then v·(age +
//! uplink delay) further along than the plan assumes: on the `sim://` soak (30–40 ms each
//! way) about 5 cm per drone at 0.7 m/s, 10 cm between two drones closing head-on.
//!
//! Age: the drone's log timestamps (ms since boot, 24-bit) are mapped to mission time by the
//! smallest offset seen, receive time − drone time (the fastest delivery), which is the clock
//! offset plus the smallest one-way delay; that delay is taken as half the smallest echo round
//! trip. The offset may creep up by [`CLOCK_DRIFT_S_PER_S`] to follow a drone clock slower
//! than the host's. The uplink delay is half the mean echo round trip. The lead is clamped to
//! [0, [`MAX_LEAD_S`]]: beyond that the estimate is stale, which the failsafes handle.
//!
//! Prediction: on board the whole planning state (6.9) is stepped over the lead through the
//! firmware's loop at the control step with the velocity reference in force meanwhile
//! ([`predict_state`]); off board the position is moved on at the estimated velocity
//! ([`predict_position`]). Moving only the position on at the estimate's velocity was tried
//! first and made the soak worse the better the delay was known: with the echo round trip
//! timed on the virtual clock (it had read ~0, timed by crazyflie-lib on the wall clock) the
//! `sim://` soak fell to 38/50 seeds (`cfswarm soak --seeds 50`), the crossing drones
//! swinging ±0.7 m/s every ~0.7 s with the planner "recovering" each period (seed 10: 0.269 m
//! estimated, 0.244 m true at 71.3 s; its plans already 0.17 m apart): a drone braking or
//! turning was planned from where it would have been coasting, and the next plan undid the
//! last. Predicted through the loop, every seed keeps its estimated separation near Δ + the
//! planning margin (README, Fault soak). Off by default (`[mpc] latency_compensation`), on in
//! the `sim://` soak.
//!
//! Units: seconds (mission time), metres, m/s.

/// The most the offset between the drone's clock and mission time may drift, s per s (a
/// crystal's tolerance, with room).
pub const CLOCK_DRIFT_S_PER_S: f64 = 1e-4;
/// The longest lead the planner predicts a drone forward by, s.
pub const MAX_LEAD_S: f64 = 0.25;

/// One drone's clock mapping (drone log time → mission time).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LinkClock {
    /// Smallest receive − drone time seen, s.
    min_offset_s: Option<f64>,
    /// Mission time of the sample that set or last relaxed it, s.
    offset_at_s: f64,
    /// Last drone time seen (ms, 24-bit) and the wraps so far.
    last_ms: Option<u32>,
    wraps: u64,
}

const WRAP_MS: u64 = 1 << 24;

impl LinkClock {
    /// The drone time of `cf_time_ms` (24-bit, unwrapped against the samples seen), s.
    fn drone_s(&self, cf_time_ms: u32) -> f64 {
        let mut wraps = self.wraps;
        if let Some(last) = self.last_ms
            && u64::from(cf_time_ms) + WRAP_MS / 2 < u64::from(last)
        {
            wraps += 1;
        }
        (wraps * WRAP_MS + u64::from(cf_time_ms)) as f64 * 1e-3
    }

    /// A sample stamped `cf_time_ms` by the drone arrived at mission time `recv_s`.
    pub fn observe(&mut self, cf_time_ms: u32, recv_s: f64) {
        let drone_s = self.drone_s(cf_time_ms);
        if let Some(last) = self.last_ms
            && u64::from(cf_time_ms) + WRAP_MS / 2 < u64::from(last)
        {
            self.wraps += 1;
        }
        self.last_ms = Some(cf_time_ms);
        let off = recv_s - drone_s;
        let relaxed = self.min_offset_s.map(|m| {
            let dt = (recv_s - self.offset_at_s).max(0.0);
            m + CLOCK_DRIFT_S_PER_S * dt
        });
        match relaxed {
            Some(m) if m <= off => {
                self.min_offset_s = Some(m);
            }
            _ => self.min_offset_s = Some(off),
        }
        self.offset_at_s = recv_s;
    }

    /// The age at `now_s` of the estimate stamped `cf_time_ms`, given the smallest one-way
    /// delay `min_delay_s`, s (None before any sample).
    pub fn age_s(&self, cf_time_ms: u32, now_s: f64, min_delay_s: f64) -> Option<f64> {
        let off = self.min_offset_s?;
        Some(now_s - (self.drone_s(cf_time_ms) + off) + min_delay_s)
    }
}

/// How far ahead to predict a drone: its estimate's age plus its setpoints' delay, clamped
/// to [0, [`MAX_LEAD_S`]], s. Round trips (ms, recent echoes, lost ones `None`) give the
/// delays (module docs); without any echo the delays count as zero.
pub fn lead_s(
    clock: &LinkClock,
    cf_time_ms: u32,
    now_s: f64,
    round_trips_ms: impl Iterator<Item = Option<f64>>,
) -> f64 {
    let ok: Vec<f64> = round_trips_ms.flatten().filter(|r| r.is_finite()).collect();
    let (min_rtt_s, mean_rtt_s) = if ok.is_empty() {
        (0.0, 0.0)
    } else {
        (
            ok.iter().copied().fold(f64::INFINITY, f64::min) * 1e-3,
            ok.iter().sum::<f64>() / ok.len() as f64 * 1e-3,
        )
    };
    let age = clock
        .age_s(cf_time_ms, now_s, 0.5 * min_rtt_s)
        .unwrap_or(0.0);
    (age + 0.5 * mean_rtt_s).clamp(0.0, MAX_LEAD_S)
}

/// The horizontal position `lead_s` ahead at the estimated velocity (the height and the
/// rest of the state are left as they are), m.
pub fn predict_position(position_m: [f64; 3], velocity_mps: [f64; 3], lead_s: f64) -> [f64; 3] {
    [
        position_m[0] + velocity_mps[0] * lead_s,
        position_m[1] + velocity_mps[1] * lead_s,
        position_m[2],
    ]
}

/// The planning state `x` (model order) `lead_s` ahead: stepped through `model` (the
/// on-board loop (6.9) at a short step, e.g. the control period) with the velocity reference
/// `u_mps` held, the lead rounded to whole steps; without a model, the position moved on at
/// the state's velocity.
pub fn predict_state(
    model: Option<&crate::plan::PlanModel>,
    x: nalgebra::DVector<f64>,
    u_mps: [f64; 2],
    lead_s: f64,
) -> nalgebra::DVector<f64> {
    let Some(m) = model.filter(|m| m.nx() == x.len() && m.nu() == 2) else {
        return x;
    };
    let steps = (lead_s.max(0.0) / m.step_s()).round() as usize;
    let u = nalgebra::DVector::from_column_slice(&u_mps);
    (0..steps).fold(x, |s, _| m.propagate(&s, &u))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_braking_drone_is_predicted_braking_not_coasting() {
        let v = crate::vehicle::VehicleParams::default();
        let g = crate::vehicle::FirmwareGains::default();
        let fine = crate::plan::PlanModel::crazyflie(&v, &g, 0.01).expect("model");
        // At 0.6 m/s along x, level, told to stop (reference 0): 0.1 s later it is slower
        // and short of where coasting would take it.
        let x = nalgebra::DVector::from_column_slice(&[0.0, 0.0, 0.6, 0.0, 0.0, 0.0]);
        let p = predict_state(Some(&fine), x.clone(), [0.0; 2], 0.1);
        assert!(p[2] < 0.55, "velocity {:.3} m/s", p[2]);
        assert!(p[0] > 0.0 && p[0] < 0.06 - 0.002, "x {:.4} m", p[0]);
        // Told to keep 0.6 m/s it coasts; no lead, no change; no model, no change.
        let c = predict_state(Some(&fine), x.clone(), [0.6, 0.0], 0.1);
        assert!((c[0] - 0.06).abs() < 0.002 && (c[2] - 0.6).abs() < 0.01);
        assert_eq!(predict_state(Some(&fine), x.clone(), [0.0; 2], 0.0), x);
        assert_eq!(predict_state(None, x.clone(), [0.0; 2], 0.1), x);
    }

    #[test]
    fn the_fastest_delivery_sets_the_offset_and_the_age_follows() {
        let mut c = LinkClock::default();
        // Drone clock 100 s behind mission time; deliveries 30–50 ms.
        for (k, d) in [0.05, 0.03, 0.04, 0.045].iter().enumerate() {
            let drone_ms = 1_000 + 10 * k as u32;
            c.observe(drone_ms, 101.0 + 0.01 * k as f64 + d);
        }
        // A sample stamped at drone 1.030 s is 0.05 s old at mission 101.08 with a 30 ms
        // smallest one-way delay: 101.08 − (1.03 + 100.03 − 0.03) = 0.05.
        let age = c.age_s(1_030, 101.08, 0.03).expect("samples seen");
        assert!((age - 0.05).abs() < 1e-5, "{age}");
        assert_eq!(LinkClock::default().age_s(1_000, 5.0, 0.0), None);
    }

    #[test]
    fn the_lead_adds_the_uplink_delay_and_is_clamped() {
        let mut c = LinkClock::default();
        c.observe(0, 10.03);
        // RTT 60–80 ms: min one-way 30 ms, uplink 35 ms; the sample just arrived (age 30 ms).
        let rtts = [Some(60.0), None, Some(80.0)];
        let lead = lead_s(&c, 0, 10.03, rtts.iter().copied());
        assert!((lead - 0.065).abs() < 1e-9, "{lead}");
        let old = lead_s(&c, 0, 12.0, rtts.iter().copied());
        assert_eq!(old, MAX_LEAD_S);
        // No echoes yet: only what the clock says.
        assert!((lead_s(&c, 0, 10.055, std::iter::empty()) - 0.025).abs() < 1e-9);
    }

    #[test]
    fn the_drone_clock_wraps_at_24_bits() {
        let mut c = LinkClock::default();
        let top = (1u32 << 24) - 5;
        c.observe(top, 20.0);
        c.observe(5, 20.01); // 10 ms later on the drone, wrapped
        let age = c.age_s(5, 20.01, 0.0).expect("seen");
        assert!(age.abs() < 1e-6, "{age}");
    }

    #[test]
    fn a_slower_drone_clock_is_followed() {
        let mut c = LinkClock::default();
        // The drone's clock loses 50 ppm: the offset grows 50 µs per s.
        for k in 0..=600u32 {
            let t = k as f64; // mission s
            let drone_ms = (t * (1.0 - 50e-6) * 1e3).round() as u32;
            c.observe(drone_ms, t + 0.03);
        }
        let age = c.age_s(
            (600.0 * (1.0 - 50e-6) * 1e3_f64).round() as u32,
            600.03,
            0.0,
        );
        let age = age.expect("seen");
        assert!(age.abs() < 2e-3, "{age}");
    }

    #[test]
    fn prediction_moves_only_the_horizontal_position() {
        let p = predict_position([1.0, 2.0, 0.5], [0.5, -1.0, 0.3], 0.1);
        assert!((p[0] - 1.05).abs() < 1e-12 && (p[1] - 1.9).abs() < 1e-12 && p[2] == 0.5);
    }
}
