//! Sign conventions end to end, through crazyflie-lib on the virtual Crazyflie, checked on
//! the simulator's true state (and on the decoded telemetry, which the console flies on):
//!
//! - on-board: a positive world x (y) velocity reference sent with
//!   `mission::control::send_hover` moves the drone to +x (+y), also when it faces 1 rad;
//! - off-board: the LQR (rate mode, after the RPYT zero-thrust unlock) with its reference
//!   moved +x (+y) flies there, starting with positive pitch (negative roll) as (4.8a)
//!   says, and a yaw reference turned +0.3 rad turns it counter-clockwise;
//! - a positive (negative) SI body-rate command built with `control::to_rpyt` rotates the
//!   drone positively (negatively) about that body axis, in the firmware's conventions
//!   (legacy pitch on the wire, legacy yaw-rate sign).
//!
//! Frames: world x forward, y left, z up; body rates right-handed; pitch positive nose down.

mod validate_support;

use cfswarm::control::{RateThrust, Reference, to_rpyt};
use cfswarm::vehicle::VehicleParams;
use validate_support::{Drone, PERIOD_S, Sample, boot, lqr, params, takeoff_reference};

const HEIGHT_M: f64 = 0.5;

fn samples(seconds: f64) -> usize {
    (seconds / PERIOD_S).round() as usize
}

/// On-board: hold still for 1 s, then fly `v_world` for 1 s; returns (start, end) samples.
async fn onboard_move(d: &Drone, v_world: [f64; 2]) -> (Sample, Sample) {
    d.onboard(samples(1.0), |_, _| ([0.0; 2], HEIGHT_M)).await;
    let rec = d.onboard(samples(1.0), |_, _| (v_world, HEIGHT_M)).await;
    let start = rec.first().expect("samples").0.clone();
    let end = d.next().await;
    (start, end)
}

#[tokio::test(start_paused = true)]
async fn onboard_velocity_references_move_the_drone_along_the_world_axes() {
    for yaw in [0.0, 1.0] {
        let d = boot(params("sign-onboard", true, [0.2, -0.1], yaw)).await;
        d.onboard_takeoff(HEIGHT_M, 2.0).await;
        for (axis, v) in [(0usize, [0.3, 0.0]), (1, [0.0, 0.3])] {
            let (a, b) = onboard_move(&d, v).await;
            let dp = [0, 1].map(|i| b.truth.position_m[i] - a.truth.position_m[i]);
            let de = [0, 1].map(|i| b.est.position_m[i] - a.est.position_m[i]);
            println!(
                "on-board, yaw {yaw:.1} rad, v_ref {v:?} m/s for 1 s: true Δp ({:+.3}, {:+.3}) m, \
                 estimated ({:+.3}, {:+.3}) m",
                dp[0], dp[1], de[0], de[1]
            );
            assert!(dp[axis] > 0.15, "moves + along axis {axis}: {dp:?}");
            assert!(dp[1 - axis].abs() < 0.03, "and not across it: {dp:?}");
            assert!(de[axis] > 0.15, "the estimate agrees: {de:?}");
        }
    }
}

/// Off-board take-off at the start point and a settled hover; returns the controller.
async fn offboard_takeoff(d: &Drone, xy: [f64; 2], yaw: f64) -> cfswarm::control::OffboardLqr {
    d.enter_rate_mode().await;
    let (mut ctl, map) = lqr(true);
    d.offboard(&mut ctl, &map, samples(HEIGHT_M / 0.25 + 3.0), |k, _| {
        takeoff_reference(xy, HEIGHT_M, yaw, k as f64 * PERIOD_S)
    })
    .await;
    let s = d.next().await;
    assert!(
        (s.truth.position_m[2] - HEIGHT_M).abs() < 0.05,
        "airborne off-board: {:?}",
        s.truth.position_m
    );
    ctl
}

#[tokio::test(start_paused = true)]
async fn offboard_reference_moves_fly_there_with_the_model_signs() {
    for yaw in [0.0, 1.0] {
        let start = [0.2, -0.1];
        let d = boot(params("sign-offboard", true, start, yaw)).await;
        let mut ctl = offboard_takeoff(&d, start, yaw).await;
        let (_, map) = lqr(true);
        let mut target = [start[0], start[1], HEIGHT_M];
        for axis in [0usize, 1] {
            let before = d.next().await;
            target[axis] += 0.3;
            let reference = Reference {
                position_m: target,
                yaw_rad: yaw,
                ..Default::default()
            };
            let rec = d
                .offboard(&mut ctl, &map, samples(4.0), |_, _| reference)
                .await;
            let after = d.next().await;
            let dp = [0, 1].map(|i| after.truth.position_m[i] - before.truth.position_m[i]);
            // World-frame tilt (as the planning model's state): pitch_w for x, roll_w for y.
            let tilt_w = |s: &Sample| {
                let [r, p, y] = s.truth.rpy_rad;
                let (sy, cy) = y.sin_cos();
                [cy * p + sy * r, cy * r - sy * p]
            };
            let early = &rec[..samples(0.5)];
            let max_pitch_w = early.iter().map(|s| tilt_w(s)[0]).fold(f64::MIN, f64::max);
            let min_roll_w = early.iter().map(|s| tilt_w(s)[1]).fold(f64::MAX, f64::min);
            println!(
                "off-board, yaw {yaw:.1} rad, reference +0.3 m on axis {axis}: true Δp \
                 ({:+.3}, {:+.3}) m after 4 s; first 0.5 s: max world pitch {:+.3} rad, \
                 min world roll {:+.3} rad",
                dp[0], dp[1], max_pitch_w, min_roll_w
            );
            assert!((dp[axis] - 0.3).abs() < 0.05, "reaches +0.3 m: {dp:?}");
            assert!(dp[1 - axis].abs() < 0.03, "stays on the other axis: {dp:?}");
            if axis == 0 {
                // ẍ = g·pitch (4.8a): going +x starts nose down.
                assert!(max_pitch_w > 0.02, "pitches nose down: {max_pitch_w}");
            } else {
                // ÿ = −g·roll (4.8a): going +y starts with negative roll.
                assert!(min_roll_w < -0.02, "rolls negative: {min_roll_w}");
            }
        }
        // Yaw reference +0.3 rad: turns counter-clockwise seen from above.
        let before = d.next().await;
        let reference = Reference {
            position_m: target,
            yaw_rad: yaw + 0.3,
            ..Default::default()
        };
        d.offboard(&mut ctl, &map, samples(3.0), |_, _| reference)
            .await;
        let after = d.next().await;
        let dyaw = after.truth.rpy_rad[2] - before.truth.rpy_rad[2];
        println!("off-board, yaw reference +0.3 rad: true Δyaw {dyaw:+.3} rad after 3 s");
        assert!((dyaw - 0.3).abs() < 0.03, "turns +0.3 rad: {dyaw}");
    }
}

#[tokio::test(start_paused = true)]
async fn body_rate_commands_rotate_the_drone_the_right_way() {
    let d = boot(params("sign-rates", true, [0.0, 0.0], 0.0)).await;
    let mut ctl = offboard_takeoff(&d, [0.0, 0.0], 0.0).await;
    let (_, map) = lqr(true);
    let hover = Reference {
        position_m: [0.0, 0.0, HEIGHT_M],
        yaw_rad: 0.0,
        ..Default::default()
    };
    let weight_n = VehicleParams::default().hover_thrust_n();
    let names = ["roll", "pitch", "yaw"];
    for axis in 0..3 {
        for sign in [1.0, -1.0] {
            // Settle under the LQR, then a pure rate command (hover thrust) on one axis.
            d.offboard(&mut ctl, &map, samples(3.0), |_, _| hover).await;
            let rate = sign * 1.0;
            let cmd = RateThrust {
                thrust_n: weight_n,
                roll_rate_radps: if axis == 0 { rate } else { 0.0 },
                pitch_rate_radps: if axis == 1 { rate } else { 0.0 },
                yaw_rate_radps: if axis == 2 { rate } else { 0.0 },
            };
            let sp = to_rpyt(&cmd, &map);
            // Yaw goes through the firmware's yaw-angle loop, so give it longer.
            let n = if axis == 2 {
                samples(0.3)
            } else {
                samples(0.1)
            };
            let before = d.next().await;
            let mut last = before.clone();
            for _ in 0..n {
                d.cf.commander
                    .setpoint_rpyt(sp.roll, sp.pitch, sp.yawrate, sp.thrust)
                    .await
                    .expect("rpyt");
                last = d.next().await;
            }
            let w_true = last.truth.body_rates_rps[axis];
            let w_est = last.est.rates_rad_s[axis];
            let d_angle = last.truth.rpy_rad[axis] - before.truth.rpy_rad[axis];
            let d_angle_est = last.est.attitude_rad[axis] - before.est.attitude_rad[axis];
            println!(
                "{} rate {rate:+.1} rad/s → wire ({:+.1}, {:+.1}, {:+.1}) deg/s: true rate \
                 {w_true:+.3} rad/s, Δ{} {d_angle:+.3} rad (estimate {w_est:+.3} rad/s, \
                 {d_angle_est:+.3} rad)",
                names[axis], sp.roll, sp.pitch, sp.yawrate, names[axis]
            );
            assert!(sign * w_true > 0.5, "true body rate follows: {w_true}");
            assert!(sign * d_angle > 0.03, "attitude turns that way: {d_angle}");
            assert!(sign * w_est > 0.5, "decoded telemetry agrees: {w_est}");
            assert!(sign * d_angle_est > 0.03, "decoded attitude agrees");
            for other in (0..3).filter(|o| *o != axis) {
                let w = last.truth.body_rates_rps[other];
                assert!(
                    w.abs() < 0.3 * w_true.abs(),
                    "{} rate stays small: {w}",
                    names[other]
                );
            }
        }
    }
    let s = d.next().await;
    assert!(
        (s.truth.position_m[2] - HEIGHT_M).abs() < 0.1,
        "still flying"
    );
}
