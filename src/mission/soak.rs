//! The fault soak (`cfswarm soak`): randomised missions flown headless through a lossy link,
//! one per seed, each checked for what a lab needs — every drone connects, flies its mission
//! (reaches every target) and lands; the estimated separation keeps Δ and the true
//! separation keeps 0.95 Δ.
//!
//! A mission: 3–6 drones on a circle (radius 0.8–1.1 m, random rotation and jitter) swap to
//! the roughly opposite points — every path crosses near the centre — and fly home.
//!
//! Links: `sim://` drones on one virtual radio that loses 20 % of the attempts each way,
//! with 30 ms host latency and 10 ms jitter ([`SIM_FAULTS`]), on tokio's paused clock; or,
//! with `udp`, drones served over UDP on this machine (as `cfswarm sim`), 5 % of the
//! datagrams lost each way ([`UDP_FAULTS`]), in real time. Every connect is cold (no TOC
//! cache): each drone fetches the firmware's full TOCs through the lossy link, and a seed's
//! result does not depend on what the user's cache holds. Units: metres, seconds.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::link::DiskTocCache;
use crate::profile::{self, Profile};
use crate::sim::{FaultConfig, TruthState, VirtualParams};

use super::headless;
use super::runner::MissionOptions;

/// Δ of every soak mission, m (the default profile's).
pub const DELTA_M: f64 = 0.33;
/// The planner's margin over Δ in the soak, m: a link 30–40 ms late each way delays both
/// the estimates and the setpoints by about a tenth of a second, which at the soak's speed
/// is this much distance (the default profiles plan 3–5 cm over Δ on a clean link).
pub const PLAN_MARGIN_M: f64 = 0.10;
/// The planner's speed limit in the soak, m/s.
pub const U_MAX_MPS: f64 = 0.7;
/// The true separation every run must keep, as a fraction of Δ.
pub const TRUE_SEPARATION_FRACTION: f64 = 0.95;

/// The virtual radio's faults in the soak.
pub const SIM_FAULTS: FaultConfig = FaultConfig {
    uplink_loss: 0.2,
    downlink_loss: 0.2,
    latency_ms: 30.0,
    jitter_ms: 10.0,
    cut_at_s: None,
    battery_sag_ohm: 0.0,
    log_stop_at_s: None,
    mass_scale: 1.0,
    lighthouse_lost_at_s: None,
    mocap_lost_at_s: None,
    misplaced_m: [0.0; 2],
    requires_arming: false,
    battery_start_percent: None,
};

/// The UDP links' faults in the soak.
pub const UDP_FAULTS: FaultConfig = FaultConfig {
    uplink_loss: 0.05,
    downlink_loss: 0.05,
    latency_ms: 0.0,
    jitter_ms: 0.0,
    cut_at_s: None,
    battery_sag_ohm: 0.0,
    log_stop_at_s: None,
    mass_scale: 1.0,
    lighthouse_lost_at_s: None,
    mocap_lost_at_s: None,
    misplaced_m: [0.0; 2],
    requires_arming: false,
    battery_start_percent: None,
};

/// Which link the soak flies through.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SoakLink {
    Sim,
    Udp,
}

/// One run's result.
#[derive(Clone, Debug, PartialEq)]
pub struct SoakRun {
    pub seed: u64,
    pub drones: usize,
    /// Why the run counts as failed (empty: passed).
    pub failures: Vec<String>,
    /// Smallest estimated separation (what the console measured), m.
    pub min_estimated_m: Option<f64>,
    /// Smallest true separation (the simulator's truth, sampled every 10 ms), m.
    pub min_true_m: f64,
    /// When (s since the mission started) and between which drones the true minimum was.
    pub min_true_at: Option<(f64, String, String)>,
    /// Targets reached / targets in the mission, summed over drones.
    pub targets: (u64, u64),
    /// Radio transactions acknowledged / sent (`sim` only).
    pub radio_ack_rate: Option<f64>,
    /// Hardware retransmits per acknowledged transaction (`sim` only).
    pub radio_retries: Option<f64>,
    /// Time of flight simulated, s; wall time taken, s.
    pub flight_s: f64,
    pub wall_s: f64,
}

impl SoakRun {
    pub fn passed(&self) -> bool {
        self.failures.is_empty()
    }

    pub fn line(&self) -> String {
        let f = |v: Option<f64>, d: usize| v.map_or("-".to_string(), |x| format!("{x:.d$}"));
        format!(
            "seed {:3}  {} drones  {}  est. min {} m  true min {:.3} m ({:.0} % Δ{})  targets {}/{}  \
             radio ack {}  retries {}  {:.0} s flown in {:.1} s{}",
            self.seed,
            self.drones,
            if self.passed() { "ok  " } else { "FAIL" },
            f(self.min_estimated_m, 3),
            self.min_true_m,
            100.0 * self.min_true_m / DELTA_M,
            self.min_true_at
                .as_ref()
                .map_or(String::new(), |(t, a, b)| format!(", {a}–{b} at {t:.1} s")),
            self.targets.0,
            self.targets.1,
            f(self.radio_ack_rate.map(|a| 100.0 * a), 1) + "%",
            f(self.radio_retries, 2),
            self.flight_s,
            self.wall_s,
            if self.failures.is_empty() {
                String::new()
            } else {
                format!(": {}", self.failures.join("; "))
            }
        )
    }
}

/// A small deterministic generator (SplitMix64) for the missions.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The mission of `seed` as a profile, its drones reached by `uri(i)`.
pub fn mission(seed: u64, uri: impl Fn(usize) -> String) -> Profile {
    let mut rng = Rng(seed.wrapping_mul(0x2545_F491_4F6C_DD1D) ^ 0x00C0_FFEE);
    let n = 3 + (rng.next() % 4) as usize;
    let radius = rng.uniform(0.8, 1.1);
    let rot = rng.uniform(0.0, std::f64::consts::TAU);
    let step = std::f64::consts::TAU / n as f64;
    let mut starts = Vec::new();
    let mut targets = Vec::new();
    for i in 0..n {
        // Jitter well inside half a step keeps starts (and targets) > Δ apart.
        let a = rot + i as f64 * step + rng.uniform(-0.08, 0.08);
        let b = a + std::f64::consts::PI + rng.uniform(-0.15, 0.15);
        starts.push([radius * a.cos(), radius * a.sin()]);
        targets.push([radius * b.cos(), radius * b.sin()]);
    }
    let mut t = format!(
        "name = \"soak-{seed}\"\nmode = \"onboard\"\n\
         [flight]\nsafety_radius_m = {DELTA_M}\nalarm_margin_m = 0.05\nplan_margin_m = {PLAN_MARGIN_M}\n\
         height_m = 0.5\ntakeoff_s = 2.5\nland_s = 2.5\nconnect_timeout_s = 30.0\n\
         [arena]\nx_m = [-1.5, 1.5]\ny_m = [-1.5, 1.5]\nz_max_m = 2.0\n\
         [sim]\nseed = {seed}\n[record]\nenabled = false\n[mpc]\nu_max_mps = {U_MAX_MPS}\n"
    );
    for (i, s) in starts.iter().enumerate() {
        t.push_str(&format!(
            "[[drone]]\nname = \"cf{}\"\nuri = \"{}\"\nstart = [{:.4}, {:.4}]\n",
            i + 1,
            uri(i),
            s[0],
            s[1]
        ));
    }
    let list = |pts: &[[f64; 2]]| {
        pts.iter()
            .enumerate()
            .map(|(i, p)| format!("cf{} = [{:.4}, {:.4}]", i + 1, p[0], p[1]))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let hold = 9.0 + n as f64;
    t.push_str(&format!(
        "[[formation]]\nname = \"cross\"\nhold_s = {hold}\ntargets = {{ {} }}\n",
        list(&targets)
    ));
    t.push_str(&format!(
        "[[formation]]\nname = \"home\"\nhold_s = {hold}\ntargets = {{ {} }}\n",
        list(&starts)
    ));
    profile::load_str(&t, &format!("soak-{seed}.toml"), None)
        .expect("the soak's generated missions are valid profiles")
}

/// `CFSWARM_SOAK_RECORD=DIR` records each `sim://` flight into DIR (estimates, truth,
/// setpoints, plans: `cfswarm review FILE --csv OUT` exports them); unset, nothing is recorded.
fn record_if_asked(opts: &mut MissionOptions) {
    match std::env::var_os("CFSWARM_SOAK_RECORD").filter(|d| !d.is_empty()) {
        Some(dir) => {
            opts.record = true;
            opts.record_dir = dir.into();
        }
        None => opts.record = false,
    }
}

/// `CFSWARM_SOAK_VERBOSE=1` prints each flight's progress lines.
fn verbose() -> bool {
    std::env::var_os("CFSWARM_SOAK_VERBOSE").is_some_and(|v| v != "0")
}

/// The smallest true pair distance seen, m, when (s since the sampler started) and between
/// which drones (indices into the sampled list).
#[derive(Clone, Copy, Debug)]
struct TrueMin {
    m: f64,
    at: Option<(f64, usize, usize)>,
}

impl TrueMin {
    fn new() -> Arc<Mutex<Self>> {
        Arc::new(Mutex::new(Self {
            m: f64::INFINITY,
            at: None,
        }))
    }
    fn get(min: &Mutex<Self>) -> Self {
        *min.lock().unwrap_or_else(|e| e.into_inner())
    }
    /// The time and the names of the pair, for the report.
    fn named(&self, names: &[String]) -> Option<(f64, String, String)> {
        let (t, i, j) = self.at?;
        Some((t, names.get(i)?.clone(), names.get(j)?.clone()))
    }
}

fn min_pair_m(states: &[Option<TruthState>]) -> Option<(f64, usize, usize)> {
    let mut min: Option<(f64, usize, usize)> = None;
    for i in 0..states.len() {
        for j in i + 1..states.len() {
            let (Some(a), Some(b)) = (&states[i], &states[j]) else {
                continue;
            };
            let (a, b) = (a.position_m, b.position_m);
            let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
            if min.is_none_or(|m| d < m.0) {
                min = Some((d, i, j));
            }
        }
    }
    min
}

/// Sample the truth of `truth()` (one entry per drone, in profile order) every 10 ms into
/// the minimum pair distance, timed from `t0` (the mission's start).
fn spawn_sampler(
    truth: impl Fn() -> Vec<Option<TruthState>> + Send + 'static,
    min: Arc<Mutex<TrueMin>>,
    t0: tokio::time::Instant,
) -> tokio::task::JoinHandle<()> {
    tokio::spawn(async move {
        loop {
            if let Some((d, i, j)) = min_pair_m(&truth())
                && let Ok(mut m) = min.lock()
                && d < m.m
            {
                m.m = d;
                m.at = Some((t0.elapsed().as_secs_f64(), i, j));
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    })
}

fn judge(
    seed: u64,
    drones: usize,
    outcome: headless::HeadlessOutcome,
    (min_true_m, min_true_at): (f64, Option<(f64, String, String)>),
    radio: Option<(f64, f64)>,
    flight_s: f64,
    wall_s: f64,
) -> SoakRun {
    let r = &outcome.report;
    let mut failures = outcome.failures.clone();
    let targets = r.summary.drones.iter().fold((0, 0), |(a, b), d| {
        (a + d.targets_reached, b + d.targets_total)
    });
    if targets.0 < targets.1 {
        failures.push(format!("{} of {} targets reached", targets.0, targets.1));
    }
    if r.summary.drones.len() < drones {
        failures.push(format!(
            "{} of {drones} drones flew",
            r.summary.drones.len()
        ));
    }
    if min_true_m < TRUE_SEPARATION_FRACTION * DELTA_M {
        failures.push(format!(
            "true separation {min_true_m:.3} m < {TRUE_SEPARATION_FRACTION} Δ"
        ));
    }
    SoakRun {
        seed,
        drones,
        failures,
        min_estimated_m: r.min_separation.as_ref().map(|m| m.3),
        min_true_m,
        min_true_at,
        targets,
        radio_ack_rate: radio.map(|r| r.0),
        radio_retries: radio.map(|r| r.1),
        flight_s,
        wall_s,
    }
}

/// Fly the `sim://` soak mission of `seed` (call inside a paused-clock runtime for speed).
pub async fn run_sim(seed: u64) -> SoakRun {
    let wall = Instant::now();
    let mut p = mission(seed, |i| format!("sim://cf{}", i + 1));
    p.sim.default_faults = SIM_FAULTS;
    // 30–40 ms each way: the planner starts each drone from its estimate predicted over the
    // estimate's age (`super::latency`; the UDP links here are sub-millisecond).
    p.mpc.latency_compensation = true;
    let n = p.drones.len();
    let names: Vec<String> = p.drones.iter().map(|d| d.name.clone()).collect();
    let mut opts = MissionOptions::from_profile(&p);
    opts.virtual_time = true;
    record_if_asked(&mut opts);
    opts.run_kind = "soak".into();
    opts.toc_cache = DiskTocCache::disabled();
    let (fleet_tx, fleet_rx) = tokio::sync::oneshot::channel();
    let t0 = tokio::time::Instant::now();
    let flight = tokio::spawn(headless::fly_with(p, opts, verbose(), Some(fleet_tx)));
    let fleet = fleet_rx.await.expect("the mission hands over its fleet");
    let min = TrueMin::new();
    let f2 = fleet.clone();
    let sampled = names.clone();
    let sampler = spawn_sampler(
        move || sampled.iter().map(|n| f2.truth(n)).collect(),
        min.clone(),
        t0,
    );
    let outcome = flight.await.expect("the flight task completes");
    tokio::time::sleep(Duration::from_secs(1)).await;
    sampler.abort();
    let c = fleet
        .radios()
        .values()
        .map(|r| r.counters())
        .fold((0u64, 0u64, 0u64), |a, c| {
            (a.0 + c.sent, a.1 + c.acked, a.2 + c.retries)
        });
    let radio = (c.0 > 0).then(|| (c.1 as f64 / c.0 as f64, c.2 as f64 / c.1.max(1) as f64));
    fleet.shutdown();
    let min_true = TrueMin::get(&min);
    judge(
        seed,
        n,
        outcome,
        (min_true.m, min_true.named(&names)),
        radio,
        t0.elapsed().as_secs_f64(),
        wall.elapsed().as_secs_f64(),
    )
}

/// The longest a UDP soak run may take before it counts as failed (real time).
pub const UDP_RUN_LIMIT: Duration = Duration::from_secs(240);

/// Fly the UDP soak mission of `seed`: drones served on this machine, real time.
pub async fn run_udp(seed: u64) -> std::io::Result<SoakRun> {
    let wall = Instant::now();
    // Boot the served drones first (one socket each, ephemeral ports), then write their
    // addresses into the mission.
    let template = mission(seed, |i| format!("sim://cf{}", i + 1));
    let mut servers = Vec::new();
    for d in &template.drones {
        let params = VirtualParams {
            name: d.name.clone(),
            vehicle: template.vehicle.clone(),
            gains: template.firmware.clone(),
            sim: template.sim.clone(),
            faults: UDP_FAULTS,
            start_position_m: d.start_m,
            start_yaw_rad: d.start_yaw_rad,
            deck: crate::sim::PositioningDeck::Flow,
        };
        servers.push(crate::link::server::SimServer::start("127.0.0.1", 0, vec![params]).await?);
    }
    let addrs: Vec<_> = servers.iter().map(|s| s.drones[0].1).collect();
    let p = mission(seed, |i| format!("udp://{}", addrs[i]));
    let n = p.drones.len();
    let mut opts = MissionOptions::from_profile(&p);
    opts.virtual_time = false;
    opts.record = false;
    opts.run_kind = "soak".into();
    opts.toc_cache = DiskTocCache::disabled();
    let handles: Vec<_> = servers.iter().map(|s| s.drones[0].0.clone()).collect();
    let names: Vec<String> = p.drones.iter().map(|d| d.name.clone()).collect();
    let min = TrueMin::new();
    let t0 = tokio::time::Instant::now();
    let sampler = spawn_sampler(
        move || handles.iter().map(|h| Some(h.truth_now())).collect(),
        min.clone(),
        t0,
    );
    // A run that never ends is a failed run, not a hung soak: a mission of a few tens of
    // seconds has this long to finish (a wait without a bound somewhere under real-time
    // loss was seen; see the README's Known limits).
    let Ok(outcome) = tokio::time::timeout(UDP_RUN_LIMIT, headless::fly(p, opts, verbose())).await
    else {
        sampler.abort();
        drop(servers);
        return Ok(SoakRun {
            seed,
            drones: n,
            failures: vec![format!(
                "the mission did not finish within {} s",
                UDP_RUN_LIMIT.as_secs()
            )],
            min_estimated_m: None,
            min_true_m: TrueMin::get(&min).m,
            min_true_at: TrueMin::get(&min).named(&names),
            targets: (0, 0),
            radio_ack_rate: None,
            radio_retries: None,
            flight_s: t0.elapsed().as_secs_f64(),
            wall_s: wall.elapsed().as_secs_f64(),
        });
    };
    tokio::time::sleep(Duration::from_secs(1)).await;
    sampler.abort();
    drop(servers);
    let min_true = TrueMin::get(&min);
    Ok(judge(
        seed,
        n,
        outcome,
        (min_true.m, min_true.named(&names)),
        None,
        t0.elapsed().as_secs_f64(),
        wall.elapsed().as_secs_f64(),
    ))
}

/// Fly one seed on a runtime of its own (paused clock for `sim`, two threads for `udp`).
pub fn run_seed(seed: u64, link: SoakLink) -> std::io::Result<SoakRun> {
    match link {
        SoakLink::Sim => {
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .start_paused(true)
                .build()?;
            Ok(rt.block_on(run_sim(seed)))
        }
        SoakLink::Udp => {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()?;
            rt.block_on(run_udp(seed))
        }
    }
}

/// The figures over many runs.
#[derive(Clone, Debug, PartialEq)]
pub struct SoakSummary {
    pub runs: usize,
    pub passed: usize,
    pub min_estimated_m: Option<f64>,
    pub min_true_m: f64,
    pub mean_radio_ack_rate: Option<f64>,
    pub mean_radio_retries: Option<f64>,
}

impl SoakSummary {
    pub fn of(runs: &[SoakRun]) -> Self {
        let mean = |f: &dyn Fn(&SoakRun) -> Option<f64>| {
            let v: Vec<f64> = runs.iter().filter_map(f).collect();
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        };
        Self {
            runs: runs.len(),
            passed: runs.iter().filter(|r| r.passed()).count(),
            min_estimated_m: runs
                .iter()
                .filter_map(|r| r.min_estimated_m)
                .reduce(f64::min),
            min_true_m: runs
                .iter()
                .map(|r| r.min_true_m)
                .fold(f64::INFINITY, f64::min),
            mean_radio_ack_rate: mean(&|r| r.radio_ack_rate),
            mean_radio_retries: mean(&|r| r.radio_retries),
        }
    }

    pub fn text(&self) -> String {
        let f = |v: Option<f64>, d: usize| v.map_or("-".to_string(), |x| format!("{x:.d$}"));
        format!(
            "{}/{} runs passed; min estimated separation {} m ({} % Δ), min true separation \
             {:.3} m ({:.0} % Δ), Δ = {DELTA_M} m; radio ack {} %, {} retries per ack",
            self.passed,
            self.runs,
            f(self.min_estimated_m, 3),
            f(self.min_estimated_m.map(|m| 100.0 * m / DELTA_M), 0),
            self.min_true_m,
            100.0 * self.min_true_m / DELTA_M,
            f(self.mean_radio_ack_rate.map(|a| 100.0 * a), 1),
            f(self.mean_radio_retries, 2),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missions_vary_cross_and_stay_valid() {
        let mut sizes = std::collections::BTreeSet::new();
        for seed in 0..40 {
            let p = mission(seed, |i| format!("sim://cf{}", i + 1));
            sizes.insert(p.drones.len());
            assert!((3..=6).contains(&p.drones.len()));
            // Every path passes near the centre: the straight line start → target.
            for (d, tgt) in p.drones.iter().zip(p.formations[0].targets_m.iter()) {
                let s = d.start_m;
                let (dx, dy) = (tgt[0] - s[0], tgt[1] - s[1]);
                let along = -(s[0] * dx + s[1] * dy) / (dx * dx + dy * dy);
                let (cx, cy) = (s[0] + along * dx, s[1] + along * dy);
                assert!(
                    (cx * cx + cy * cy).sqrt() < 0.2,
                    "seed {seed}: path misses the centre"
                );
            }
        }
        assert_eq!(sizes.len(), 4, "3, 4, 5 and 6 drones all occur: {sizes:?}");
        assert_eq!(
            mission(7, |i| format!("sim://cf{i}")).source,
            mission(7, |i| format!("sim://cf{i}")).source
        );
    }
}
