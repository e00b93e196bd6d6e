//! Connect time through the virtual radio: three `sim://` drones on one virtual Crazyradio
//! (default radio model: 1 ms transactions, round-robin, continuous polling), connected in
//! parallel by crazyflie-lib through cfswarm's link stack (retry layer, observation, TOC
//! cache), cold (empty TOC cache: every log and parameter TOC item is fetched) and warm
//! (the cache holds the TOCs of this firmware, keyed by their CRC).
//!
//! The figure is the *simulated* time until all three are connected — what an operator
//! waits — measured on tokio's paused clock and handed to criterion with `iter_custom`;
//! the CPU time to simulate it is far smaller. Numbers follow the virtual firmware's TOC
//! sizes (`cfswarm::sim` serves them).

use std::path::PathBuf;
use std::time::Duration;

use cfswarm::link::{self, DiskTocCache, LinkEnv};
use cfswarm::mission::simfleet::SimFleet;
use cfswarm::profile::{self, LinkUri, Profile};
use criterion::{Criterion, criterion_group, criterion_main};

fn three_on_one_radio() -> Profile {
    let mut t = String::from("name = \"bench\"\n");
    for (i, x) in [-0.8, 0.0, 0.8].iter().enumerate() {
        t.push_str(&format!(
            "[[drone]]\nname = \"cf{}\"\nuri = \"sim://cf{}\"\nstart = [{x}, 0.0]\n",
            i + 1,
            i + 1
        ));
    }
    profile::load_str(&t, "bench.toml", None).expect("valid profile")
}

/// Simulated time to connect the three drones, with `cache`.
fn connect_three(profile: &Profile, cache: &DiskTocCache) -> Duration {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .start_paused(true)
        .build()
        .expect("runtime");
    rt.block_on(async {
        let fleet = SimFleet::boot(profile);
        let env = LinkEnv::with_sim(fleet.opener()).with_toc_cache(cache.clone());
        let t0 = tokio::time::Instant::now();
        let mut tasks = Vec::new();
        for d in &profile.drones {
            let (uri, env) = (d.uri.clone(), env.clone());
            tasks.push(tokio::spawn(async move {
                link::connect(&uri, &env, Duration::from_secs(60)).await
            }));
        }
        for t in tasks {
            let (cf, _probe) = t.await.expect("task").expect("connects");
            drop(cf);
        }
        let took = t0.elapsed();
        fleet.shutdown();
        took
    })
}

fn cache_dir(tag: &str) -> PathBuf {
    std::env::temp_dir().join(format!("cfswarm-bench-toc-{tag}-{}", std::process::id()))
}

fn connect(c: &mut Criterion) {
    let profile = three_on_one_radio();
    assert!(
        profile
            .drones
            .iter()
            .all(|d| matches!(d.uri, LinkUri::Sim { radio: 0, .. }))
    );
    let mut g = c.benchmark_group("connect 3 drones on one virtual radio (simulated time)");
    g.sample_size(10);
    g.bench_function("cold (no TOC cache)", |b| {
        b.iter_custom(|iters| {
            (0..iters)
                .map(|i| {
                    let dir = cache_dir(&format!("cold{i}"));
                    let _ = std::fs::remove_dir_all(&dir);
                    let took = connect_three(&profile, &DiskTocCache::at(&dir));
                    let _ = std::fs::remove_dir_all(&dir);
                    took
                })
                .sum()
        })
    });
    let warm = cache_dir("warm");
    let _ = std::fs::remove_dir_all(&warm);
    let cache = DiskTocCache::at(&warm);
    connect_three(&profile, &cache);
    g.bench_function("warm (TOC cache)", |b| {
        b.iter_custom(|iters| (0..iters).map(|_| connect_three(&profile, &cache)).sum())
    });
    g.finish();
    let _ = std::fs::remove_dir_all(&warm);
}

criterion_group!(benches, connect);
criterion_main!(benches);
