//! The `cfswarm model` report: all models with their discretisations and eigenvalues, the
//! reduction error and the LQR gains, as text and as JSON.

use cfswarm::control::LqrConfig;
use cfswarm::model::report;
use cfswarm::vehicle::{FirmwareGains, VehicleParams};

#[test]
fn report_shows_every_model_and_the_lqr_gains() {
    let r = report(
        &VehicleParams::default(),
        &FirmwareGains::default(),
        &LqrConfig::default(),
        0.1,
    )
    .unwrap();
    assert_eq!(
        (r.hover.a.len(), r.onboard.a.len(), r.planning.a.len()),
        (9, 16, 6)
    );
    assert_eq!(r.onboard.b_d[0].len(), 4);
    assert_eq!(r.onboard.eigenvalues.len(), 16);
    let lqr = r.lqr.as_ref().unwrap();
    assert_eq!((lqr.k.len(), lqr.k[0].len()), (4, 12));
    assert!(lqr.sampled_spectral_radius < 1.0);
    let text = r.to_string();
    println!("{text}");
    for needle in [
        "(4.7a)/(4.8a)",
        "(4.9)",
        "(6.9)-(6.11)",
        "K (u = −K δs)",
        "xi_pitch_rads",
        "RMS error vs (4.9)",
    ] {
        assert!(text.contains(needle), "missing {needle}");
    }
    let json: serde_json::Value = serde_json::to_value(&r).unwrap();
    assert_eq!(json["planning"]["states"][4], "pitch_rad");
    assert_eq!(json["onboard"]["a"].as_array().unwrap().len(), 16);
    assert!(json["lqr"]["k"][2][0].as_f64().unwrap() > 0.0);
    assert!(json["lqr_error"].is_null());
}

#[test]
fn a_bad_lqr_section_still_shows_the_models() {
    let cfg = LqrConfig {
        rate_hz: 10.0,
        ..LqrConfig::default()
    };
    let r = report(
        &VehicleParams::default(),
        &FirmwareGains::default(),
        &cfg,
        0.1,
    )
    .unwrap();
    assert!(r.lqr.is_none());
    assert!(r.lqr_error.as_deref().unwrap().contains("lqr.rate_hz"));
    assert!(r.to_string().contains("not available"));
    assert!(
        report(
            &VehicleParams::default(),
            &FirmwareGains::default(),
            &LqrConfig::default(),
            -1.0
        )
        .is_err()
    );
}
