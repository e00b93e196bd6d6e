//! Compute time of one off-board control tick: LQI step (12-state gain, heading rotation,
//! saturation, anti-windup) and the RPYT boundary conversion. Run: `cargo bench --bench control`.

use std::hint::black_box;

use cfswarm::control::{LqrConfig, Measured, OffboardLqr, Reference, ThrustMap, to_rpyt};
use cfswarm::vehicle::VehicleParams;
use criterion::{Criterion, criterion_group, criterion_main};

fn tick(c: &mut Criterion) {
    let v = VehicleParams::default();
    let cfg = LqrConfig::default();
    let map = ThrustMap::new(cfg.thrust_map, &v);
    let mut ctl = OffboardLqr::new(&v, &cfg).expect("default LQR design");
    let reference = Reference {
        position_m: [0.5, -0.2, 0.8],
        yaw_rad: 0.3,
        ..Default::default()
    };
    let mut k = 0u32;
    c.bench_function("offboard_lqi_step_and_rpyt", |b| {
        b.iter(|| {
            k = k.wrapping_add(1);
            let wobble = f64::from(k % 100) * 1e-4;
            let meas = Measured {
                position_m: [0.1 + wobble, 0.0, 0.7],
                velocity_mps: [0.05, -0.02, wobble],
                attitude_rad: [0.01, -0.02, 0.25],
            };
            let out = ctl.step(black_box(&meas), black_box(&reference), 0.01);
            black_box(to_rpyt(&out.command, &map))
        })
    });
    let cfg_lqr = LqrConfig {
        integral: false,
        ..LqrConfig::default()
    };
    let mut ctl = OffboardLqr::new(&v, &cfg_lqr).expect("default LQR design");
    c.bench_function("offboard_lqr_step", |b| {
        let meas = Measured {
            position_m: [0.1, 0.0, 0.7],
            ..Measured::default()
        };
        b.iter(|| black_box(ctl.step(black_box(&meas), black_box(&reference), 0.01)))
    });
}

criterion_group!(benches, tick);
criterion_main!(benches);
