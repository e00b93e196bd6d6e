//! Shared helpers for the flight tests: fly a profile headless on tokio's paused clock (virtual
//! time: a 25 s flight takes a second or two) while sampling the simulator's true states.

#![allow(dead_code)]

pub mod pty;

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use cfswarm::mission::headless::{self, HeadlessOutcome};
use cfswarm::mission::runner::MissionOptions;
use cfswarm::profile::{self, Profile};
use cfswarm::sim::TruthState;

/// What the truth sampler saw during a flight.
#[derive(Default, Debug)]
pub struct TruthLog {
    /// Smallest true 3-D distance between any two drones, m.
    pub min_separation_m: f64,
    /// Every sample: (t s, per drone truth).
    pub samples: Vec<(f64, Vec<TruthState>)>,
}

pub fn profile_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(name)
}

pub fn load(name: &str) -> Profile {
    profile::load_file(&profile_path(name)).expect("profile loads")
}

/// The TOC cache every test uses instead of the user's (`CFSWARM_TOC_CACHE`): under the
/// target dir, shared by the tests (entries are keyed by the TOC's CRC and written
/// atomically). The same path as `link_support::toc_cache_dir`.
pub fn toc_cache_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("toc-cache")
}

/// [`toc_cache_dir`] as a cache.
pub fn toc_cache() -> cfswarm::link::DiskTocCache {
    cfswarm::link::DiskTocCache::at(toc_cache_dir())
}

/// A fresh temporary directory under the target dir (kept for inspection after a failure).
pub fn temp_dir(tag: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!(
        "{tag}-{}-{}",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos()
    ));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Fly `profile` headless on virtual time, sampling the true states of its virtual drones
/// every 20 ms.
pub fn fly_virtual(profile: Profile, opts: MissionOptions) -> (HeadlessOutcome, TruthLog) {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .start_paused(true)
        .build()
        .unwrap();
    let mut opts = opts;
    opts.virtual_time = true;
    fly_sampled(&rt, profile, opts)
}

/// [`fly_virtual`] in real time, on the runtime `cfswarm fly` uses (two worker threads): the
/// planner's deadlines are wall-clock deadlines.
pub fn fly_real_time(profile: Profile, opts: MissionOptions) -> (HeadlessOutcome, TruthLog) {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let mut opts = opts;
    opts.virtual_time = false;
    fly_sampled(&rt, profile, opts)
}

/// Fill [`toc_cache_dir`] once per test process, before the first flight: connect one
/// fault-free virtual drone of `profile` through the virtual radio with the cache. Faults
/// are timed from the drone's boot (`cut_at_s`, `log_stop_at_s`), and a cold connect takes
/// ~3 s longer than a cached one, so without this the first flight on a fresh checkout
/// would meet its fault in another phase of the mission than every later run does.
fn warm_toc_cache(rt: &tokio::runtime::Runtime, profile: &Profile) {
    static WARM: std::sync::Once = std::sync::Once::new();
    WARM.call_once(|| {
        let Some(drone) = profile
            .drones
            .iter()
            .find(|d| matches!(d.uri, profile::LinkUri::Sim { .. }))
        else {
            return;
        };
        let mut one = profile.clone();
        let mut drone = drone.clone();
        drone.faults = None;
        one.drones = vec![drone];
        rt.block_on(async {
            let fleet = cfswarm::mission::simfleet::SimFleet::boot(&one);
            let env = cfswarm::link::LinkEnv::with_sim(fleet.opener()).with_toc_cache(toc_cache());
            let connected =
                cfswarm::link::connect(&one.drones[0].uri, &env, Duration::from_secs(60)).await;
            assert!(
                connected.is_ok(),
                "the TOC cache warm-up connects: {:?}",
                connected.err()
            );
        });
    });
}

fn fly_sampled(
    rt: &tokio::runtime::Runtime,
    profile: Profile,
    mut opts: MissionOptions,
) -> (HeadlessOutcome, TruthLog) {
    opts.toc_cache = toc_cache();
    warm_toc_cache(rt, &profile);
    rt.block_on(async move {
        let truth = Arc::new(Mutex::new(TruthLog {
            min_separation_m: f64::INFINITY,
            samples: Vec::new(),
        }));
        let names: Vec<String> = profile
            .drones
            .iter()
            .filter_map(|d| match &d.uri {
                profile::LinkUri::Sim { name, .. } => Some(name.clone()),
                _ => None,
            })
            .collect();
        let (fleet_tx, fleet_rx) = tokio::sync::oneshot::channel();
        let flight = tokio::spawn(headless::fly_with(profile, opts, false, Some(fleet_tx)));
        // Sample the truth as the flight goes.
        let fleet = fleet_rx
            .await
            .expect("the mission hands over its virtual fleet");
        let t2 = truth.clone();
        let start = tokio::time::Instant::now();
        let sampler = tokio::spawn(async move {
            loop {
                let states: Vec<TruthState> = names.iter().filter_map(|n| fleet.truth(n)).collect();
                let mut min = f64::INFINITY;
                for i in 0..states.len() {
                    for j in i + 1..states.len() {
                        let (a, b) = (states[i].position_m, states[j].position_m);
                        let d =
                            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2))
                                .sqrt();
                        min = min.min(d);
                    }
                }
                {
                    let mut t = t2.lock().unwrap();
                    t.min_separation_m = t.min_separation_m.min(min);
                    t.samples.push((start.elapsed().as_secs_f64(), states));
                }
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        });
        let outcome = flight.await.expect("the flight task completes");
        // Keep watching for a second: motors stop a few centimetres above the floor.
        tokio::time::sleep(Duration::from_secs(1)).await;
        sampler.abort();
        let truth = std::mem::take(&mut *truth.lock().unwrap());
        (outcome, truth)
    })
}

/// The figures every flight test checks: the console's *estimated* minimum separation kept
/// Δ (when two or more drones flew), and the planner's results came back in time and within
/// their time budget (in virtual time each solve's measured compute is charged to the clock,
/// so these are the delays a real-time flight would have seen on this machine). Up to 2 % of
/// the calls may be late or over budget: a machine shared with other work stretches the
/// solver's wall clock now and then; a planner that does not fit its budget fails far more.
pub fn assert_flight_figures(report: &cfswarm::mission::runner::MissionReport) {
    let delta = report.delta_m;
    if let Some((t, a, b, d)) = &report.min_separation {
        assert!(
            *d >= delta,
            "estimated separation {d:.3} m ({a}–{b} at {t:.1} s) below Δ = {delta:.3} m"
        );
    }
    let bad = report.deadline_misses + report.over_budget;
    eprintln!(
        "planner: {} calls, {} missed deadlines, {} over budget, p99 {:.1} ms",
        report.planner_calls, report.deadline_misses, report.over_budget, report.planner_p99_ms
    );
    assert!(
        bad * 50 <= report.planner_calls,
        "planner: {} missed deadlines and {} results over the time budget in {} calls (p99 {:.1} ms)",
        report.deadline_misses,
        report.over_budget,
        report.planner_calls,
        report.planner_p99_ms
    );
}
