//! Issue 3 acceptance: the off-board LQR holds a 0.5 m hover on the virtual Crazyflie, noise
//! on, through crazyflie-lib exactly as the console flies it — the firmware in rate mode
//! (`flightmode.stabModeRoll/Pitch = 0`, RPYT zero-thrust unlock), the host `OffboardLqr` at
//! 100 Hz on the decoded 10 ms state block (`mission::telemetry`, `mission::bringup::
//! start_block`), commands sent with `mission::control::send_offboard`.
//!
//! Hold error over 5 s after take-off (ramp at 0.25 m/s) and 3 s of settling, for plain LQR
//! (4.12) and for LQI: height from the true state; horizontal both from the truth and from
//! the estimate the controller flies on (their difference is the Flow-deck estimate's drift
//! since the origin was set, which no controller on that estimate can see). Also with a
//! drone 2 g heavier than the controller's model (markers, a bigger battery): the seed's
//! steady-state height error of plain LQR (Figure 4.7), which LQI removes.
//! `--nocapture` prints the table.

mod validate_support;

use cfswarm::vehicle::VehicleParams;
use validate_support::{PERIOD_S, Sample, boot, lqr, params, rms, takeoff_reference};

const HEIGHT_M: f64 = 0.5;
const HOLD_S: f64 = 5.0;

/// Hold errors of one flight, m.
#[derive(Debug)]
struct Hold {
    /// True height error |z − 0.5 m|: max and RMS.
    max_z: f64,
    rms_z: f64,
    /// True horizontal distance from the reference: max and RMS.
    max_xy: f64,
    rms_xy: f64,
    /// Horizontal distance of the estimate from the reference (what the controller sees).
    max_xy_est: f64,
    rms_xy_est: f64,
    /// Mean signed height error over the last second (the steady-state error).
    mean_z_last_s: f64,
}

/// Take off and hold with plain LQR or LQI; the virtual drone weighs `mass_kg`, the
/// controller assumes the default vehicle (29 g).
async fn fly(integral: bool, mass_kg: f64) -> Hold {
    let start = [0.3, -0.2];
    let yaw = 0.4;
    let mut p = params("hold", true, start, yaw);
    p.vehicle.mass_kg = mass_kg;
    let d = boot(p).await;
    d.enter_rate_mode().await;
    let (mut ctl, map) = lqr(integral);
    let settle = ((HEIGHT_M / 0.25 + 3.0) / PERIOD_S).round() as usize;
    d.offboard(&mut ctl, &map, settle, |k, _| {
        takeoff_reference(start, HEIGHT_M, yaw, k as f64 * PERIOD_S)
    })
    .await;
    let hold = (HOLD_S / PERIOD_S).round() as usize;
    let reference = takeoff_reference(start, HEIGHT_M, yaw, 1e3);
    let rec: Vec<Sample> = d.offboard(&mut ctl, &map, hold, |_, _| reference).await;
    assert_eq!(rec.len(), hold);
    let ez: Vec<f64> = rec
        .iter()
        .map(|s| s.truth.position_m[2] - HEIGHT_M)
        .collect();
    let xy = |p: [f64; 3]| ((p[0] - start[0]).powi(2) + (p[1] - start[1]).powi(2)).sqrt();
    let exy: Vec<f64> = rec.iter().map(|s| xy(s.truth.position_m)).collect();
    let exy_est: Vec<f64> = rec.iter().map(|s| xy(s.est.position_m)).collect();
    let max = |v: &[f64]| v.iter().map(|e| e.abs()).fold(0.0, f64::max);
    Hold {
        max_z: max(&ez),
        rms_z: rms(ez.iter().copied()),
        max_xy: max(&exy),
        rms_xy: rms(exy.iter().copied()),
        max_xy_est: max(&exy_est),
        rms_xy_est: rms(exy_est.iter().copied()),
        mean_z_last_s: {
            let last = &ez[ez.len() - (1.0 / PERIOD_S).round() as usize..];
            last.iter().sum::<f64>() / last.len() as f64
        },
    }
}

#[tokio::test(start_paused = true)]
async fn offboard_lqr_holds_half_a_metre_with_noise() {
    let nominal = VehicleParams::default().mass_kg;
    let heavy = nominal + 0.002;
    let runs = [
        ("LQR", "29 g (as modelled)", fly(false, nominal).await),
        ("LQI", "29 g (as modelled)", fly(true, nominal).await),
        ("LQR", "31 g (2 g unmodelled)", fly(false, heavy).await),
        ("LQI", "31 g (2 g unmodelled)", fly(true, heavy).await),
    ];
    println!("off-board hover at 0.5 m, noise on, 5 s after settling, mm:");
    println!(
        "| controller | drone | max abs(z err) | RMS z err | max xy err (true) | RMS xy err \
         (true) | max xy err (estimate) | RMS xy err (estimate) | mean z err, last 1 s |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|---:|---:|");
    for (name, drone, h) in &runs {
        println!(
            "| {name} | {drone} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:+.1} |",
            h.max_z * 1e3,
            h.rms_z * 1e3,
            h.max_xy * 1e3,
            h.rms_xy * 1e3,
            h.max_xy_est * 1e3,
            h.rms_xy_est * 1e3,
            h.mean_z_last_s * 1e3,
        );
    }
    // The seed's hardware figure for off-board hovers at 30 cm or higher: never more than
    // 2 cm of height error (for the drone as modelled). Every controller holds its estimate
    // within 2 cm horizontally.
    for (name, drone, h) in &runs[..2] {
        assert!(h.max_z < 0.02, "{name}, {drone}: {h:?}");
    }
    for (name, drone, h) in &runs {
        assert!(h.max_xy_est < 0.02, "{name}, {drone}: {h:?}");
    }
    // A 2 g heavier drone: plain LQR sags by the missing weight over its height stiffness
    // (δf = −K_zz·δz, (4.12)); LQI integrates the error away.
    let k_zz = lqr(false).0.gain()[(0, 2)];
    let sag_m = -(heavy - nominal) * VehicleParams::default().gravity_mps2 / k_zz;
    let (lqr_heavy, lqi_heavy) = (&runs[2].2, &runs[3].2);
    println!(
        "plain LQR height stiffness K_zz = {k_zz:.3} N/m: predicted sag {:.1} mm for 2 g",
        sag_m * 1e3
    );
    assert!(
        (lqr_heavy.mean_z_last_s - sag_m).abs() < 0.1 * sag_m.abs(),
        "{lqr_heavy:?}"
    );
    assert!(lqi_heavy.mean_z_last_s.abs() < 0.005, "{lqi_heavy:?}");
}
