//! Property tests: the off-board controller and the boundary conversions never panic and
//! always produce finite, bounded commands, whatever the measurement (NaN, ±∞, huge values).

use cfswarm::control::{
    LqrConfig, Measured, OffboardLqr, OffboardStatus, RateThrust, Reference, ThrustMap,
    ThrustMapKind, from_rpyt, to_rpyt,
};
use cfswarm::vehicle::VehicleParams;
use proptest::prelude::*;

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -10.0..10.0f64,
        1 => prop::num::f64::ANY,
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, failure_persistence: Some(Box::new(proptest::test_runner::FileFailurePersistence::WithSource("proptest-regressions"))), ..ProptestConfig::default() })]

    #[test]
    fn step_output_is_finite_and_within_limits(
        p in prop::array::uniform3(any_f64()),
        v in prop::array::uniform3(any_f64()),
        att in prop::array::uniform3(any_f64()),
        r in prop::array::uniform3(any_f64()),
        yaw in any_f64(),
        dt in any_f64(),
    ) {
        let cfg = LqrConfig::default();
        let mut ctl = OffboardLqr::new(&VehicleParams::default(), &cfg).unwrap();
        let meas = Measured { position_m: p, velocity_mps: v, attitude_rad: att };
        let reference = Reference { position_m: r, yaw_rad: yaw, ..Default::default() };
        for _ in 0..3 {
            let out = ctl.step(&meas, &reference, dt);
            let c = out.command;
            prop_assert!(c.thrust_n.is_finite() && c.roll_rate_radps.is_finite());
            prop_assert!(c.pitch_rate_radps.is_finite() && c.yaw_rate_radps.is_finite());
            if out.status != OffboardStatus::InvalidInput {
                prop_assert!(c.thrust_n >= cfg.thrust_min_n && c.thrust_n <= cfg.thrust_max_n);
                prop_assert!(c.roll_rate_radps.abs() <= cfg.max_rate_radps[0]);
                prop_assert!(c.pitch_rate_radps.abs() <= cfg.max_rate_radps[1]);
                prop_assert!(c.yaw_rate_radps.abs() <= cfg.max_rate_radps[2]);
            }
            prop_assert!(ctl.integral_ms().iter().all(|z| z.abs() <= cfg.integral_limit_ms));
        }
    }

    #[test]
    fn rpyt_conversion_never_panics_and_round_trips_in_range(
        t in any_f64(), wx in any_f64(), wy in any_f64(), wz in any_f64(), quad in any::<bool>(),
    ) {
        let kind = if quad { ThrustMapKind::Quadratic } else { ThrustMapKind::Linear };
        let map = ThrustMap::new(kind, &VehicleParams::default());
        let cmd = RateThrust { thrust_n: t, roll_rate_radps: wx, pitch_rate_radps: wy, yaw_rate_radps: wz };
        let sp = to_rpyt(&cmd, &map);
        let back = from_rpyt(&sp, &map);
        prop_assert!(back.thrust_n.is_finite() && back.thrust_n >= 0.0);
        if (0.05..0.4).contains(&t) && wx.abs() < 10.0 && wy.abs() < 10.0 && wz.abs() < 10.0 {
            prop_assert!((back.thrust_n - t).abs() < 2e-5);
            prop_assert!((back.roll_rate_radps - wx).abs() < 1e-5);
            prop_assert!((back.pitch_rate_radps - wy).abs() < 1e-5);
            prop_assert!((back.yaw_rate_radps - wz).abs() < 1e-5);
        }
    }
}
