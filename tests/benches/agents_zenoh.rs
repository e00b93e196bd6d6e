//! Per-period cost of planning with agents over Zenoh on this machine: the console side
//! ([`cfswarm::net::console::ZenohAgents`]) and three agents ([`cfswarm::net::agent::run`],
//! each with its own Zenoh session over TCP loopback, as `cfswarm agent` processes have) for
//! the ten drones of `profiles/sim-10.toml`, driven at 10 Hz with the drones at their start
//! positions, targets across the circle.
//!
//! Figures per period: the round trip (requests out → every plan back: two message hops
//! plus the intent exchange and the agents' compute), the slowest agent's compute, and so
//! the messaging share; bytes and messages per agent and per period; and a bare Zenoh
//! ping-pong of a plan-sized message between two sessions for the transport alone.
//!
//! Run: `cargo bench --profile dev --bench agents_zenoh` (the dev profile optimises the
//! dependencies; our crate at opt-level 1, as the tests fly).

use std::sync::Arc;
use std::time::{Duration, Instant};

use cfswarm::net::agent::{AgentOptions, run};
use cfswarm::net::console::ZenohAgents;
use cfswarm::net::{Endpoints, Flight, Ticket};
use cfswarm::plan::remote::{RemoteAgents, RemoteCall};
use zenoh::Wait;

const PERIODS: usize = 200;

fn pct(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1]
}

fn main() {
    let profile = cfswarm::profile::load_file(&std::path::PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/profiles/sim-10.toml"
    )))
    .expect("sim-10");
    let (mpc, model) = cfswarm::net::setup::planning(&profile).expect("planning settings");
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let session = cfswarm::net::open(&Endpoints {
        listen: vec![endpoint.clone()],
        ..Default::default()
    })
    .expect("console session");
    let flight = Flight::new("sim-10").unwrap();
    let names: Vec<String> = profile.drones.iter().map(|d| d.name.clone()).collect();
    let agents =
        Arc::new(ZenohAgents::new(session.clone(), flight.clone(), names.clone()).unwrap());
    let dir = std::env::temp_dir().join(format!("cfswarm-bench-zenoh-{}", std::process::id()));
    let ticket = dir.join("sim-10.flight.json");
    Ticket {
        namespace: flight.namespace.clone(),
        token: flight.token.clone(),
        connect: vec![endpoint.clone()],
    }
    .write(&ticket)
    .unwrap();
    let groups = [
        ("a1", vec!["cf1", "cf2", "cf3"]),
        ("a2", vec!["cf4", "cf5", "cf6"]),
        ("a3", vec!["cf7", "cf8", "cf9", "cf10"]),
    ];
    let threads: Vec<_> = groups
        .iter()
        .map(|(name, drones)| {
            let opts = AgentOptions {
                name: name.to_string(),
                drones: drones.iter().map(|d| d.to_string()).collect(),
                ticket: ticket.clone(),
                ticket_wait: Duration::from_secs(5),
                endpoints: Endpoints::default(),
                intent_share: 0.4,
                report_every: 0,
            };
            let (mpc, model) = (mpc.clone(), model.clone());
            std::thread::spawn(move || run(&opts, &mpc, &model, &mut |_| {}).expect("agent"))
        })
        .collect();
    let missing = agents.wait_for_agents(Duration::from_secs(30));
    assert!(missing.is_empty(), "no agents for {missing:?}");

    let s0: Vec<Vec<f64>> = profile
        .drones
        .iter()
        .map(|d| vec![d.start_m[0], d.start_m[1], 0.0, 0.0, 0.0, 0.0])
        .collect();
    let target_m: Vec<[f64; 2]> = profile
        .drones
        .iter()
        .map(|d| [-d.start_m[0], -d.start_m[1]])
        .collect();
    let mut round_ms = Vec::new();
    let mut compute_ms = Vec::new();
    let mut silent = 0usize;
    let period = Duration::from_secs_f64(mpc.period_s);
    let bytes0 = agents.bytes_out();
    let t_start = Instant::now();
    for k in 0..PERIODS {
        let t0 = Instant::now();
        let call = RemoteCall {
            call: k as u64 + 1,
            drones: (0..names.len()).collect(),
            s0: s0.clone(),
            target_m: target_m.clone(),
            delta_m: profile.flight.safety_radius_m + profile.flight.plan_margin_m,
            obstacles: Vec::new(),
            deadline: t0 + Duration::from_secs_f64(mpc.time_budget_ms * 0.9e-3),
            horizon: mpc.horizon,
            period_s: mpc.period_s,
            continuing_m: vec![None; names.len()],
        };
        let answers = agents.solve(&call).expect("solve");
        let dt = t0.elapsed().as_secs_f64() * 1e3;
        let got: Vec<_> = answers.plans.iter().flatten().collect();
        silent += answers.plans.len() - got.len();
        if k >= 10 {
            round_ms.push(dt);
            compute_ms.push(got.iter().map(|p| p.compute_ms).fold(0.0, f64::max));
        }
        if let Some(rest) = period.checked_sub(t0.elapsed()) {
            std::thread::sleep(rest);
        }
    }
    let wall_s = t_start.elapsed().as_secs_f64();
    let console_bytes = agents.bytes_out() - bytes0;
    drop(agents);
    drop(session);
    let reports: Vec<_> = threads.into_iter().map(|t| t.join().unwrap()).collect();

    // Transport alone: ping-pong of a plan-sized message between two sessions.
    let port2 = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let ep2 = format!("tcp/127.0.0.1:{port2}");
    let a = cfswarm::net::open(&Endpoints {
        listen: vec![ep2.clone()],
        ..Default::default()
    })
    .unwrap();
    let b = cfswarm::net::open(&Endpoints {
        listen: vec!["tcp/127.0.0.1:0".into()],
        connect: vec![ep2],
        ..Default::default()
    })
    .unwrap();
    let echo = b.clone();
    let _echo = b
        .declare_subscriber("bench/ping")
        .callback(move |s| {
            let _ = echo
                .put("bench/pong", s.payload().to_bytes().to_vec())
                .wait();
        })
        .wait()
        .unwrap();
    let pong = a.declare_subscriber("bench/pong").wait().unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let payload = vec![b'x'; 900];
    let mut rtt_ms = Vec::new();
    for i in 0..500 {
        let t0 = Instant::now();
        a.put("bench/ping", payload.clone()).wait().unwrap();
        if pong
            .recv_timeout(Duration::from_secs(1))
            .ok()
            .flatten()
            .is_some()
            && i >= 20
        {
            rtt_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }

    let (r50, r99, rmax) = (
        pct(&mut round_ms.clone(), 0.5),
        pct(&mut round_ms.clone(), 0.99),
        pct(&mut round_ms, 1.0),
    );
    let c50 = pct(&mut compute_ms.clone(), 0.5);
    println!(
        "agents over zenoh, sim-10 (10 drones, 3 agents), {PERIODS} periods at 10 Hz, {wall_s:.1} s"
    );
    println!(
        "round trip (requests → every plan): p50 {r50:.2} ms, p99 {r99:.2} ms, max {rmax:.2} ms; slowest agent's compute p50 {c50:.2} ms; {silent} silent answers"
    );
    for ((name, drones), r) in groups.iter().zip(&reports) {
        println!(
            "agent {name} ({} drones): {} periods, {} short of an intent, {:.1} messages and {:.0} bytes out per period ({:.1} kB/s)",
            drones.len(),
            r.periods,
            r.short_periods,
            r.messages_out as f64 / r.periods.max(1) as f64,
            r.bytes_out as f64 / r.periods.max(1) as f64,
            r.bytes_out as f64 / wall_s / 1e3
        );
    }
    println!(
        "console: {:.0} bytes of requests out per period ({:.0} per drone)",
        console_bytes as f64 / PERIODS as f64,
        console_bytes as f64 / PERIODS as f64 / names.len() as f64
    );
    println!(
        "zenoh ping-pong, 900 B over TCP loopback: p50 {:.3} ms, p99 {:.3} ms ({} samples)",
        pct(&mut rtt_ms.clone(), 0.5),
        pct(&mut rtt_ms.clone(), 0.99),
        rtt_ms.len()
    );
    let _ = std::fs::remove_dir_all(&dir);
}
