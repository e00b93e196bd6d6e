//! Cost of the virtual Crazyflie: CPU time per simulated second for one drone (the pure
//! core, hovering under the PID cascade with a 100 Hz log block), and for ten drones
//! through the tokio shell (runner task, virtual radio, truth watch) on the paused clock.
//! Real time needs well under 1 s of CPU per simulated second for ten drones.

use std::hint::black_box;
use std::time::Duration;

use cfswarm::sim::{VirtualCrazyflie, VirtualParams, spawn};
use crazyflie_lib::crazyflie_link::Packet;
use criterion::{BatchSize, Criterion, criterion_group, criterion_main};

const MS: u64 = 1_000_000;

fn hover(z: f32) -> Packet {
    let mut d = vec![10u8];
    for v in [0.0f32, 0.0, 0.0, z] {
        d.extend_from_slice(&v.to_le_bytes());
    }
    Packet::new(7, 0, d)
}

/// A drone hovering at 0.5 m after 3 s, streaming six floats at 100 Hz.
fn flying_drone() -> (VirtualCrazyflie, u64) {
    let mut cf = VirtualCrazyflie::new(VirtualParams::new("bench", [0.0; 3], 0.0));
    cf.handle_uplink(0, &Packet::new(5, 1, vec![6, 0]));
    let mut append = vec![7, 0];
    for id in 0u16..6 {
        let b = id.to_le_bytes();
        append.extend([7, b[0], b[1]]);
    }
    cf.handle_uplink(0, &Packet::new(5, 1, append));
    cf.handle_uplink(0, &Packet::new(5, 1, vec![3, 0, 1]));
    let mut t = 0;
    for i in 0..300 {
        t = i * 10 * MS;
        cf.handle_uplink(t, &hover((0.25 * i as f32 / 100.0).min(0.5)));
        while cf.pop_downlink().is_some() {}
    }
    (cf, t)
}

fn one_simulated_second(c: &mut Criterion) {
    c.bench_function("core: 1 simulated second, hover + 100 Hz log", |b| {
        b.iter_batched(
            flying_drone,
            |(mut cf, t0)| {
                for i in 1..=100 {
                    cf.handle_uplink(t0 + i * 10 * MS, &hover(0.5));
                    while let Some(p) = cf.pop_downlink() {
                        black_box(p);
                    }
                }
                cf
            },
            BatchSize::LargeInput,
        )
    });
}

fn ten_drones_through_the_runner(c: &mut Criterion) {
    let mut group = c.benchmark_group("runner");
    group.sample_size(10);
    group.bench_function("10 drones, 1 simulated second on the paused clock", |b| {
        b.iter_batched(
            || {
                tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .start_paused(true)
                    .build()
                    .expect("runtime")
            },
            |rt| {
                rt.block_on(async {
                    let handles: Vec<_> = (0..10)
                        .map(|i| {
                            spawn(VirtualParams::new(
                                format!("cf{i}"),
                                [i as f64, 0.0, 0.0],
                                0.0,
                            ))
                        })
                        .collect();
                    for step in 0..100u64 {
                        for h in &handles {
                            h.send(hover((0.0025 * step as f32).min(0.5)));
                            while h.try_recv().is_some() {}
                        }
                        tokio::time::sleep(Duration::from_millis(10)).await;
                    }
                    for h in &handles {
                        h.shutdown();
                    }
                });
                rt
            },
            BatchSize::PerIteration,
        )
    });
    group.finish();
}

criterion_group!(benches, one_simulated_second, ten_drones_through_the_runner);
criterion_main!(benches);
