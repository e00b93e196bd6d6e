//! The virtual Crazyradio end to end, through crazyflie-lib and cfswarm's link stack, on
//! tokio's paused clock: ten drones sharing one radio at the shipped `sim-10` rates keep
//! ≥ 90 % of their telemetry at p99 ≤ 20 ms; at 100 Hz they do not, the budget says so and
//! its fit works; connects survive 20 % loss each way with 30 ms latency (the ARQ turns loss
//! into latency); a reconnect with the TOC cache skips the TOC download.

mod common;

use std::collections::HashMap;
use std::sync::Arc;
use std::time::Duration;

use cfswarm::link::{self, DiskTocCache, LinkEnv, budget};
use cfswarm::mission::runner::MissionOptions;
use cfswarm::mission::simfleet::SimFleet;
use cfswarm::mission::telemetry::{STATE_VARIABLES, STATUS_VARIABLES};
use cfswarm::profile::Profile;
use cfswarm::sim::FaultConfig;
use crazyflie_lib::Crazyflie;
use crazyflie_lib::subsystems::log::LogPeriod;

fn paused() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .start_paused(true)
        .build()
        .unwrap()
}

async fn connect_all(
    profile: &Profile,
    fleet: &SimFleet,
    cache: &DiskTocCache,
) -> Vec<(Arc<Crazyflie>, link::LinkProbe)> {
    let env = LinkEnv::with_sim(fleet.opener()).with_toc_cache(cache.clone());
    let tasks: Vec<_> = profile
        .drones
        .iter()
        .map(|d| {
            let (uri, env) = (d.uri.clone(), env.clone());
            tokio::spawn(async move { link::connect(&uri, &env, Duration::from_secs(60)).await })
        })
        .collect();
    let mut out = Vec::new();
    for t in tasks {
        let (cf, probe) = t
            .await
            .unwrap()
            .expect("connects through the virtual radio");
        out.push((Arc::new(cf), probe));
    }
    out
}

/// What the telemetry of one run looked like.
struct Telemetry {
    /// State samples received / expected over all drones.
    fraction: f64,
    /// Host receive time − firmware sample time, ms, 99th percentile over all samples.
    p99_ms: f64,
    /// Radio transactions per second over the run, summed over the drones.
    radio_tx_per_s: f64,
}

/// Stream the console's telemetry from every drone of `profile` for `secs` simulated seconds
/// (state block at the profile's period, status at 100 ms, the profile's setpoint rate, one
/// echo a second) and measure what arrives.
fn stream(profile: &Profile, secs: u64) -> Telemetry {
    let cache_dir = common::temp_dir("radio-toc");
    let cache = DiskTocCache::at(&cache_dir);
    paused().block_on(async {
        let fleet = SimFleet::boot(profile);
        let links = connect_all(profile, &fleet, &cache).await;
        let period = profile.flight.telemetry_period_ms as u64;
        let setpoint_every = Duration::from_secs_f64(1.0 / profile.flight.setpoint_rate_hz);
        let mut tasks = Vec::new();
        let started = Arc::new(std::sync::OnceLock::<tokio::time::Instant>::new());
        let latencies = Arc::new(std::sync::Mutex::new(Vec::<f64>::new()));
        let counts = Arc::new(std::sync::Mutex::new(HashMap::<usize, u64>::new()));
        for (i, (cf, _)) in links.iter().enumerate() {
            let boot = fleet
                .handle(&profile.drones[i].name)
                .expect("virtual drone")
                .boot_instant();
            let mut block = cf.log.create_block().await.unwrap();
            for v in STATE_VARIABLES {
                block.add_variable(v).await.unwrap();
            }
            let state = block
                .start(LogPeriod::from_millis(period).unwrap())
                .await
                .unwrap();
            let mut block = cf.log.create_block().await.unwrap();
            for v in STATUS_VARIABLES {
                block.add_variable(v).await.unwrap();
            }
            let status = block
                .start(LogPeriod::from_millis(100).unwrap())
                .await
                .unwrap();
            let (lat, cnt, started) = (latencies.clone(), counts.clone(), started.clone());
            tasks.push(tokio::spawn(async move {
                while let Ok(s) = state.next().await {
                    let sampled = boot + Duration::from_millis(s.timestamp as u64);
                    let ms = tokio::time::Instant::now()
                        .saturating_duration_since(sampled)
                        .as_secs_f64()
                        * 1e3;
                    if started.get().is_some_and(|t0| sampled >= *t0) {
                        lat.lock().unwrap().push(ms);
                        *cnt.lock().unwrap().entry(i).or_default() += 1;
                    }
                }
            }));
            tasks.push(tokio::spawn(async move { while status.next().await.is_ok() {} }));
            let c = cf.clone();
            tasks.push(tokio::spawn(async move {
                let mut tick = tokio::time::interval(setpoint_every);
                loop {
                    tick.tick().await;
                    if c.commander.setpoint_rpyt(0.0, 0.0, 0.0, 0).await.is_err() {
                        return;
                    }
                }
            }));
            let c = cf.clone();
            tasks.push(tokio::spawn(async move {
                let mut tick = tokio::time::interval(Duration::from_secs(1));
                loop {
                    tick.tick().await;
                    let _ = c.link_service.ping().await;
                }
            }));
        }
        // Count from once every stream runs (setting them up one request at a time takes a
        // few seconds on a shared radio).
        tokio::time::sleep(Duration::from_millis(500)).await;
        let t0 = tokio::time::Instant::now();
        let _ = started.set(t0);
        let tx0 = fleet.radios()[&0].counters().sent;
        tokio::time::sleep(Duration::from_secs(secs)).await;
        let elapsed = t0.elapsed().as_secs_f64();
        let tx = fleet.radios()[&0].counters().sent - tx0;
        for t in &tasks {
            t.abort();
        }
        let mut lat = latencies.lock().unwrap().clone();
        lat.sort_by(f64::total_cmp);
        let got: u64 = counts.lock().unwrap().values().sum();
        let expected = links.len() as f64 * elapsed * 1000.0 / period as f64;
        fleet.shutdown();
        let _ = std::fs::remove_dir_all(&cache_dir);
        let t = Telemetry {
            fraction: got as f64 / expected,
            p99_ms: lat[((lat.len() as f64 * 0.99) as usize).min(lat.len() - 1)],
            radio_tx_per_s: tx as f64 / elapsed,
        };
        println!(
            "{} drones, telemetry every {period} ms: {:.1} % received, p99 {:.1} ms, radio {:.0} tx/s",
            links.len(),
            100.0 * t.fraction,
            t.p99_ms,
            t.radio_tx_per_s
        );
        t
    })
}

#[test]
fn ten_drones_on_one_radio_at_the_shipped_rates_keep_their_telemetry() {
    let profile = common::load("profiles/sim-10.toml");
    let b = budget::budgets(&profile);
    assert_eq!(b.len(), 1, "all ten share virtual radio 0");
    assert!(
        b[0].fits(),
        "{}",
        b[0].describe(profile.flight.telemetry_period_ms)
    );
    let t = stream(&profile, 8);
    // The radio is busy all the time (continuous polling) and no faster than its 1 ms
    // transactions allow.
    assert!(
        (900.0..=1010.0).contains(&t.radio_tx_per_s),
        "radio {} tx/s",
        t.radio_tx_per_s
    );
    assert!(t.fraction >= 0.9, "telemetry {:.3}", t.fraction);
    assert!(t.p99_ms <= 20.0, "p99 {:.1} ms", t.p99_ms);
}

#[test]
fn ten_drones_at_100_hz_overload_the_radio_and_the_fit_repairs_it() {
    let mut profile = common::load("profiles/sim-10.toml");
    profile.flight.telemetry_period_ms = 10;
    let over = stream(&profile, 6);
    // 111 packets/s asked of each drone's 100 transactions/s: the firmware's queue fills.
    assert!(
        over.fraction < 0.9 || over.p99_ms > 20.0,
        "telemetry {:.3}, p99 {:.1} ms: the radio model should not carry 100 Hz × 10",
        over.fraction,
        over.p99_ms
    );
    let fit = budget::fit(&mut profile);
    assert!(!fit.budgets[0].fits());
    assert!(
        fit.lines()[0].1.contains("OVER BUDGET"),
        "{:?}",
        fit.lines()
    );
    assert!(profile.flight.telemetry_period_ms > 10);
    let fitted = stream(&profile, 6);
    assert!(fitted.fraction >= 0.9, "telemetry {:.3}", fitted.fraction);
    assert!(fitted.p99_ms <= 20.0, "p99 {:.1} ms", fitted.p99_ms);
}

#[test]
fn connect_survives_heavy_radio_loss_and_the_toc_cache_skips_the_download() {
    let mut profile = common::load("profiles/sim-3.toml");
    profile.sim.default_faults = FaultConfig {
        uplink_loss: 0.2,
        downlink_loss: 0.2,
        latency_ms: 30.0,
        jitter_ms: 10.0,
        ..FaultConfig::default()
    };
    let dir = common::temp_dir("radio-cache");
    let cache = DiskTocCache::at(&dir);
    paused().block_on(async {
        let fleet = SimFleet::boot(&profile);
        let cold = connect_all(&profile, &fleet, &cache).await;
        let (up_cold, _) = cold[0].1.counters.packets();
        let log_items = cold[0].0.log.names().len();
        assert!(log_items > 0);
        // Loss shows as radio retries and a lower ack ratio, not as a failed connect.
        let c = fleet.radios()[&0].counters();
        assert!(c.acked < c.sent && c.retries > 0, "{c:?}");
        drop(cold);
        let cached = std::fs::read_dir(&dir).unwrap().count();
        assert_eq!(
            cached, 2,
            "one log and one parameter TOC (same firmware on all drones)"
        );
        let warm = connect_all(&profile, &fleet, &cache).await;
        let (up_warm, _) = warm[0].1.counters.packets();
        assert_eq!(
            warm[0].0.log.names().len(),
            log_items,
            "the same TOC, from the cache"
        );
        assert!(
            up_warm * 4 < up_cold,
            "a cached connect sends far fewer packets: {up_warm} vs {up_cold}"
        );
        fleet.shutdown();
    });
    let _ = std::fs::remove_dir_all(&dir);
}

/// `cfswarm check` (the binary) states each radio's budget before anything flies: the
/// shipped `sim-10` fits; the same ten drones at 100 Hz are over budget, by how much, and
/// at which telemetry period the console will fly instead.
#[test]
fn cfswarm_check_states_the_radio_budget_and_the_fitted_rate() {
    let check = |path: &std::path::Path| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_cfswarm"))
            .arg("check")
            .arg(path)
            .stdin(std::process::Stdio::null())
            .output()
            .expect("cfswarm check runs");
        assert!(out.status.success(), "{out:?}");
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let shipped = common::profile_path("profiles/sim-10.toml");
    let text = check(&shipped);
    println!("{text}");
    assert!(
        text.contains("virtual radio 0: 10 drones")
            && text.contains("1000 transactions/s, 100/s each")
            && text.contains("at 20 ms")
            && text.contains(": fits (limit 80 %)"),
        "{text}"
    );
    let source = std::fs::read_to_string(&shipped).expect("profile");
    let fast: String = source
        .lines()
        .map(|l| {
            if l.starts_with("telemetry_period_ms") {
                "telemetry_period_ms = 10".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let path = common::temp_dir("check-budget").join("sim-10-100hz.toml");
    std::fs::write(&path, fast).expect("write");
    let text = check(&path);
    println!("{text}");
    assert!(
        text.contains("radio WARNING")
            && text.contains("each asks 111/s")
            && text.contains("OVER BUDGET by 39 %")
            && text.contains("telemetry_period_ms 10 → 20 (50 Hz) fits")
            && text.contains("the console will fly telemetry at 20 ms instead of 10 ms"),
        "{text}"
    );
}

/// Off-board, every drone sends a rate setpoint per control tick (100/s): ten drones on one
/// radio ask for more than its 1000 transactions/s, and no slower telemetry makes room. The
/// console refuses that take-off, saying which radio and what would fit, and nothing leaves
/// the floor (flown anyway, the commands queued 20–45 ms behind each other and every drone
/// crashed); `cfswarm check` says it before anything connects. On-board the same profile flies.
#[test]
fn ten_drones_on_one_radio_are_not_flown_off_board_and_the_console_says_what_fits() {
    let profile = common::load("profiles/sim-10.toml");
    let mut opts = MissionOptions::from_profile(&profile);
    opts.mode = cfswarm::profile::FlightMode::Offboard;
    opts.record = false;
    let (out, truth) = common::fly_virtual(profile, opts);
    let errors: Vec<&str> = out
        .report
        .summary
        .errors
        .iter()
        .map(|e| e.message.as_str())
        .collect();
    assert!(
        errors.iter().any(|m| m
            .contains("take-off refused: virtual radio 0 cannot carry 10 drones off-board")
            && m.contains("spread them over 2 radios")),
        "{errors:#?}"
    );
    assert!(
        !out.failures.is_empty(),
        "a flight that never took off is not a success"
    );
    assert_eq!(out.report.planner_calls, 0);
    let highest = truth
        .samples
        .iter()
        .flat_map(|(_, s)| s.iter().map(|d| d.position_m[2]))
        .fold(0.0_f64, f64::max);
    assert!(highest < 0.02, "a drone left the floor: {highest:.3} m");
    // `cfswarm check` says so before anything connects.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_cfswarm"))
        .arg("check")
        .arg(common::profile_path("profiles/sim-10.toml"))
        .stdin(std::process::Stdio::null())
        .output()
        .expect("cfswarm check runs");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{out:?}");
    assert!(
        text.contains(
            "radio WARNING: no off-board take-off: virtual radio 0 cannot carry 10 drones off-board"
        ),
        "{text}"
    );
    assert!(!text.contains("no on-board take-off"), "{text}");
}
