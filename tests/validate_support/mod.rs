//! Shared pieces of the validation flights (`tests/validate_*.rs`): boot a virtual Crazyflie
//! with its Kalman origin at the true start pose (as the console's bring-up does), stream the
//! console's 10 ms state block, and drive control loops from that telemetry — each decoded
//! estimate is paired with the simulator's truth at the same instant and answered with one
//! setpoint, so estimate, truth and command share one 100 Hz sample grid.
//!
//! Everything runs on tokio's paused clock (virtual time). Units: SI, radians, world frame.

#![allow(dead_code)]

use std::time::Duration;

use cfswarm::control::{LqrConfig, OffboardLqr, Reference, ThrustMap};
use cfswarm::link::sim::connect;
use cfswarm::mission::bringup::start_block;
use cfswarm::mission::control::{send_hover, send_offboard, send_rpyt_zero, set_rate_mode};
use cfswarm::mission::telemetry::{STATE_VARIABLES, StateSample, decode_state};
use cfswarm::model::validate::ObservedState;
use cfswarm::sim::{NoiseConfig, TruthState, VirtualHandle, VirtualParams};
use cfswarm::vehicle::VehicleParams;
use crazyflie_lib::Crazyflie;
use crazyflie_lib::subsystems::log::LogStream;

/// Telemetry period of the state block, ms (the console's default, the firmware's fastest).
pub const PERIOD_MS: u64 = 10;
/// The same in seconds: the sample period of every recorded trace.
pub const PERIOD_S: f64 = PERIOD_MS as f64 / 1000.0;

/// A virtual Crazyflie in the air (or about to be), with its state stream.
pub struct Drone {
    pub cf: Crazyflie,
    pub h: VirtualHandle,
    pub stream: LogStream,
}

/// One 100 Hz sample: the decoded estimate, the truth at the same instant.
#[derive(Clone, Debug)]
pub struct Sample {
    pub est: StateSample,
    pub truth: TruthState,
}

impl Sample {
    /// The estimate as the models take it.
    pub fn observed_estimate(&self) -> ObservedState {
        ObservedState {
            position_m: self.est.position_m,
            velocity_mps: self.est.velocity_mps,
            attitude_rad: self.est.attitude_rad,
        }
    }

    /// The truth as the models take it.
    pub fn observed_truth(&self) -> ObservedState {
        ObservedState {
            position_m: self.truth.position_m,
            velocity_mps: self.truth.velocity_mps,
            attitude_rad: self.truth.rpy_rad,
        }
    }
}

/// Default virtual Crazyflie at (`x`, `y`) facing `yaw`, with default noise or none.
pub fn params(name: &str, noise: bool, start: [f64; 2], yaw_rad: f64) -> VirtualParams {
    let mut p = VirtualParams::new(name, [start[0], start[1], 0.0], yaw_rad);
    if !noise {
        p.sim.noise = NoiseConfig::zero();
    }
    p
}

/// Boot, connect through crazyflie-lib, set the Kalman origin to the true start pose and
/// reset the estimator (as `mission::bringup` does), then start the 10 ms state block.
pub async fn boot(p: VirtualParams) -> Drone {
    let (start, yaw) = (p.start_position_m, p.start_yaw_rad);
    let (cf, h) = connect(p).await.expect("connect");
    for (name, value) in [
        ("kalman.initialX", start[0]),
        ("kalman.initialY", start[1]),
        ("kalman.initialZ", 0.0),
        ("kalman.initialYaw", yaw),
    ] {
        cf.param.set_lossy(name, value).await.expect("origin");
    }
    cf.param
        .set_lossy("kalman.resetEstimation", 1.0)
        .await
        .expect("reset");
    tokio::time::sleep(Duration::from_millis(100)).await;
    cf.param
        .set_lossy("kalman.resetEstimation", 0.0)
        .await
        .expect("reset");
    let stream = start_block(&cf, &STATE_VARIABLES, PERIOD_MS)
        .await
        .expect("state block");
    Drone { cf, h, stream }
}

impl Drone {
    /// The next state sample from the log stream, paired with the truth right now.
    pub async fn next(&self) -> Sample {
        let d = tokio::time::timeout(Duration::from_millis(200), self.stream.next())
            .await
            .expect("state telemetry within 200 ms")
            .expect("state telemetry");
        let est = decode_state(d.timestamp, &d.data).expect("decodes");
        Sample {
            est,
            truth: self.h.truth_now(),
        }
    }

    /// Fly on-board for `n` samples: for sample k, `command(k, &sample)` gives the world-frame
    /// velocity reference (m/s) and height (m), sent as a hover setpoint with
    /// [`send_hover`] (rotated into the body frame by the estimated yaw). Returns every
    /// sample with the command sent at it.
    pub async fn onboard(
        &self,
        n: usize,
        mut command: impl FnMut(usize, &Sample) -> ([f64; 2], f64),
    ) -> Vec<(Sample, [f64; 2])> {
        let mut out = Vec::with_capacity(n);
        for k in 0..n {
            let s = self.next().await;
            let (v, z) = command(k, &s);
            let (_, ok) = send_hover(&self.cf, v, s.est.attitude_rad[2], z).await;
            assert!(ok, "hover setpoint sent");
            out.push((s, v));
        }
        out
    }

    /// On-board take-off: height ramp at 0.25 m/s to `height_m`, then hold still for
    /// `hold_s` seconds (zero velocity reference).
    pub async fn onboard_takeoff(&self, height_m: f64, hold_s: f64) {
        let ramp_s = height_m / 0.25;
        let n = ((ramp_s + hold_s) / PERIOD_S).round() as usize;
        self.onboard(n, |k, _| {
            let t = k as f64 * PERIOD_S;
            ([0.0, 0.0], (0.25 * t).min(height_m))
        })
        .await;
    }

    /// Switch to rate mode and unlock the RPYT thrust, as the console does before off-board
    /// flight.
    pub async fn enter_rate_mode(&self) {
        set_rate_mode(&self.cf, true).await.expect("rate mode");
        assert!(send_rpyt_zero(&self.cf).await, "thrust unlock");
    }

    /// Fly off-board for `n` samples with `lqr` at 100 Hz on the decoded estimates:
    /// `reference(k, &sample)` gives the reference of sample k. Returns every sample.
    pub async fn offboard(
        &self,
        lqr: &mut OffboardLqr,
        map: &ThrustMap,
        n: usize,
        mut reference: impl FnMut(usize, &Sample) -> Reference,
    ) -> Vec<Sample> {
        let mut out = Vec::with_capacity(n);
        for k in 0..n {
            let s = self.next().await;
            let r = reference(k, &s);
            let (_, ok) = send_offboard(&self.cf, lqr, map, &s.est, &r, PERIOD_S).await;
            assert!(ok, "rpyt sent");
            out.push(s);
        }
        out
    }
}

/// The off-board controller and thrust map of a profile's `[lqr]` (`integral` on or off).
pub fn lqr(integral: bool) -> (OffboardLqr, ThrustMap) {
    let v = VehicleParams::default();
    let cfg = LqrConfig {
        integral,
        ..LqrConfig::default()
    };
    let map = ThrustMap::new(cfg.thrust_map, &v);
    (OffboardLqr::new(&v, &cfg).expect("lqr design"), map)
}

/// Off-board take-off reference from the floor at (`x`, `y`): height ramp at 0.25 m/s to
/// `height_m`.
pub fn takeoff_reference(xy: [f64; 2], height_m: f64, yaw_rad: f64, t_s: f64) -> Reference {
    Reference {
        position_m: [xy[0], xy[1], (0.25 * t_s).min(height_m)],
        yaw_rad,
        ..Default::default()
    }
}

/// Root mean square of `v`.
pub fn rms(v: impl IntoIterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for x in v {
        s += x * x;
        n += 1;
    }
    if n == 0 { 0.0 } else { (s / n as f64).sqrt() }
}
