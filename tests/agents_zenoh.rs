//! Decentralised agents in their own processes over Zenoh (`src/net`), real binaries, real
//! time: `cfswarm fly profiles/sim-10.toml --headless --agents zenoh` and three
//! `cfswarm agent` processes for its ten drones, on this machine's loopback.
//!
//! - The whole mission (swap across the circle, fly home, land): every planner call answered
//!   within the period, 0 losses of Δ, every drone home and landed; the same acceptance as
//!   the in-process flight (`tests/fly_ten.rs`: final error ≤ 0.05 m, true separation
//!   ≥ 0.95 Δ) — while a second process subscribes to the live topics and validates every
//!   message against its MCAP schema, and an impostor publishes plans for cf1 (wrong token,
//!   and the right token under another agent's name): both refused and logged, cf1 flies on.
//! - One agent killed mid-flight: its drones fly their last plans on to rest, then land; the others finish.
//! - A duplicate agent for a drone is refused; an unreachable endpoint is an error naming it.
//!
//! The flights run one at a time (a lock): three at once would not keep real-time deadlines
//! on two cores.

mod common;

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use cfswarm::net::wire::Plan;
use cfswarm::plan::remote::{RemotePlan, RemoteStatus};
use cfswarm::record::Kind;
use zenoh::Wait;

static ONE_FLIGHT: Mutex<()> = Mutex::new(());

/// Live messages seen: count, count per schema, the first problems.
type Seen = (u64, BTreeMap<String, u64>, Vec<String>);

fn bin() -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_cfswarm"));
    cmd.env(cfswarm::link::toc_cache::ENV, common::toc_cache_dir());
    cmd
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A child whose stdout and stderr lines are collected as they come; killed when dropped.
struct Proc {
    child: Child,
    lines: Arc<Mutex<Vec<String>>>,
}

impl Proc {
    fn spawn(mut cmd: Command) -> Self {
        cmd.stdout(Stdio::piped()).stderr(Stdio::piped());
        let mut child = cmd.spawn().expect("spawn cfswarm");
        let lines = Arc::new(Mutex::new(Vec::new()));
        for out in [
            Box::new(child.stdout.take().unwrap()) as Box<dyn std::io::Read + Send>,
            Box::new(child.stderr.take().unwrap()),
        ] {
            let l = lines.clone();
            std::thread::spawn(move || {
                for line in BufReader::new(out).lines().map_while(Result::ok) {
                    l.lock().unwrap().push(line);
                }
            });
        }
        Self { child, lines }
    }

    fn text(&self) -> String {
        self.lines.lock().unwrap().join("\n")
    }

    fn wait_for_line(&self, pat: &str, timeout: Duration) -> bool {
        let until = Instant::now() + timeout;
        while Instant::now() < until {
            if self.lines.lock().unwrap().iter().any(|l| l.contains(pat)) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        false
    }

    /// Waits for the exit (killing it after `timeout`); the exit status's success.
    fn finish(&mut self, timeout: Duration) -> Option<bool> {
        let until = Instant::now() + timeout;
        while Instant::now() < until {
            if let Ok(Some(s)) = self.child.try_wait() {
                std::thread::sleep(Duration::from_millis(200)); // the readers catch up
                return Some(s.success());
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        let _ = self.child.kill();
        None
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

struct Flight {
    dir: PathBuf,
    ticket: PathBuf,
    endpoint: String,
    console: Proc,
    agents: Vec<Proc>,
}

const GROUPS: [(&str, &str); 3] = [
    ("a1", "cf1,cf2,cf3"),
    ("a2", "cf4,cf5,cf6"),
    ("a3", "cf7,cf8,cf9,cf10"),
];

fn profile() -> PathBuf {
    common::profile_path("profiles/sim-10.toml")
}

/// Writes a flight's credentials file (the user's only) and a copy of sim-10 that uses it.
fn with_credentials(dir: &Path, users: &[(&str, &str)]) -> (PathBuf, PathBuf) {
    let file = dir.join("zenoh-users.txt");
    let lines: String = users.iter().map(|(u, p)| format!("{u}:{p}\n")).collect();
    std::fs::write(&file, lines).unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o600)).unwrap();
    }
    let text = std::fs::read_to_string(profile()).unwrap();
    let copy = dir.join("sim-10.toml");
    let section = format!(
        "\n[agents]\ncredentials_file = {:?}\n",
        file.to_string_lossy()
    );
    std::fs::write(&copy, text + &section).unwrap();
    (file, copy)
}

/// The console and three agents, started; returns once every agent is planning.
fn start(tag: &str) -> Flight {
    start_with(tag, None)
}

/// … flying `profile_path` instead of sim-10 (a copy of it, e.g. with credentials).
fn start_with(tag: &str, profile_path: Option<(PathBuf, PathBuf)>) -> Flight {
    let (dir, profile_path) = match profile_path {
        Some((dir, p)) => (dir, p),
        None => (common::temp_dir(tag), profile()),
    };
    let profile = || profile_path.clone();
    let ticket = dir.join("sim-10.flight.json");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let mut cmd = bin();
    cmd.arg("fly")
        .arg(profile())
        .args([
            "--headless",
            "--agents",
            "zenoh",
            "--zenoh-listen",
            &endpoint,
        ])
        .arg("--ticket")
        .arg(&ticket)
        .arg("--log-dir")
        .arg(&dir);
    let console = Proc::spawn(cmd);
    let agents = GROUPS
        .iter()
        .map(|(name, drones)| {
            let mut cmd = bin();
            cmd.arg("agent")
                .arg(profile())
                .args(["--drones", drones, "--name", name, "--report-every", "50"])
                .arg("--ticket")
                .arg(&ticket);
            Proc::spawn(cmd)
        })
        .collect();
    let f = Flight {
        dir,
        ticket,
        endpoint,
        console,
        agents,
    };
    assert!(
        f.console
            .wait_for_line("zenoh: agents", Duration::from_secs(60)),
        "the console never saw its agents:\n{}\nagents:\n{}",
        f.console.text(),
        f.agents
            .iter()
            .map(Proc::text)
            .collect::<Vec<_>>()
            .join("\n--\n")
    );
    f
}

/// The figure after `label` on the first line that contains it.
fn figure_after(text: &str, label: &str) -> f64 {
    let line = text
        .lines()
        .find(|l| l.contains(label))
        .unwrap_or_else(|| panic!("no `{label}` in:\n{text}"));
    let rest = &line[line.find(label).unwrap() + label.len()..];
    rest.split_whitespace()
        .find_map(|w| w.trim_end_matches(['m', ',']).parse().ok())
        .unwrap_or_else(|| panic!("no number after `{label}` in `{line}`"))
}

fn only_mcap(dir: &Path) -> PathBuf {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .unwrap_or_else(|| panic!("no recording in {}", dir.display()))
}

/// Per drone: the final error of the last formation segment (home), m.
fn home_errors(mcap: &Path) -> BTreeMap<String, Option<f64>> {
    let out = bin().args(["review", "--json"]).arg(mcap).output().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("review --json");
    v["summary"]["drones"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| {
            let last = d["segments"]
                .as_array()
                .unwrap()
                .iter()
                .rev()
                .find(|s| s["source"] == "formation");
            (
                d["name"].as_str().unwrap().to_string(),
                last.and_then(|s| s["final_error_m"].as_f64()),
            )
        })
        .collect()
}

/// The truth lines: (name, on the floor with motors off).
fn truths(text: &str) -> BTreeMap<String, bool> {
    text.lines()
        .filter_map(|l| l.strip_prefix("truth "))
        .map(|l| {
            let name = l.split(':').next().unwrap().to_string();
            (name, l.contains("on the floor") && l.contains("motors off"))
        })
        .collect()
}

fn session(endpoint: &str) -> zenoh::Session {
    cfswarm::net::open(&cfswarm::net::Endpoints {
        listen: vec!["tcp/127.0.0.1:0".into()],
        connect: vec![endpoint.into()],
        multicast_scouting: false,
        credentials: None,
    })
    .expect("a session to the console")
}

/// Checks `value` against the JSON schema `schema` (the subset schemars emits for our types:
/// types, required properties, no unknown properties when closed, items, $ref to $defs,
/// anyOf/oneOf, enums). Returns the first problem.
fn check_schema(
    value: &serde_json::Value,
    schema: &serde_json::Value,
    root: &serde_json::Value,
    at: &str,
) -> Result<(), String> {
    use serde_json::Value;
    if let Some(r) = schema.get("$ref").and_then(Value::as_str) {
        let name = r.rsplit('/').next().unwrap();
        let def = root
            .get("$defs")
            .or_else(|| root.get("definitions"))
            .and_then(|d| d.get(name))
            .ok_or_else(|| format!("{at}: unknown $ref {r}"))?;
        return check_schema(value, def, root, at);
    }
    for key in ["anyOf", "oneOf"] {
        if let Some(alts) = schema.get(key).and_then(Value::as_array) {
            if !alts
                .iter()
                .any(|s| check_schema(value, s, root, at).is_ok())
            {
                return Err(format!("{at}: {value} matches none of {key}"));
            }
            return Ok(());
        }
    }
    if let Some(e) = schema.get("enum").and_then(Value::as_array)
        && !e.contains(value)
    {
        return Err(format!("{at}: {value} not in {e:?}"));
    }
    if let Some(c) = schema.get("const")
        && c != value
    {
        return Err(format!("{at}: {value} is not {c}"));
    }
    if let Some(t) = schema.get("type") {
        let types: Vec<&str> = match t {
            Value::String(s) => vec![s.as_str()],
            Value::Array(a) => a.iter().filter_map(Value::as_str).collect(),
            _ => vec![],
        };
        let ok = types.iter().any(|t| match *t {
            "null" => value.is_null(),
            "boolean" => value.is_boolean(),
            "integer" => value.is_i64() || value.is_u64(),
            "number" => value.is_number(),
            "string" => value.is_string(),
            "array" => value.is_array(),
            "object" => value.is_object(),
            _ => true,
        });
        if !ok {
            return Err(format!("{at}: {value} is not {types:?}"));
        }
    }
    if let Some(obj) = value.as_object() {
        let props = schema.get("properties").and_then(Value::as_object);
        if let Some(req) = schema.get("required").and_then(Value::as_array) {
            for r in req.iter().filter_map(Value::as_str) {
                if !obj.contains_key(r) {
                    return Err(format!("{at}: required `{r}` missing"));
                }
            }
        }
        for (k, v) in obj {
            match props.and_then(|p| p.get(k)) {
                Some(s) => check_schema(v, s, root, &format!("{at}.{k}"))?,
                None if schema.get("additionalProperties") == Some(&Value::Bool(false)) => {
                    return Err(format!("{at}: unknown property `{k}`"));
                }
                None => {}
            }
        }
    }
    if let (Some(items), Some(arr)) = (schema.get("items"), value.as_array()) {
        for (i, v) in arr.iter().enumerate() {
            check_schema(v, items, root, &format!("{at}[{i}]"))?;
        }
    }
    Ok(())
}

#[test]
fn three_agent_processes_fly_sim_10_in_real_time_while_live_topics_validate_and_an_impostor_is_refused()
 {
    let _one = ONE_FLIGHT.lock().unwrap_or_else(|e| e.into_inner());
    let mut f = start("agents-full");
    let ticket = cfswarm::net::Ticket::read(&f.ticket, Duration::ZERO).expect("the ticket");
    let ns = ticket.namespace.clone();

    // A second process's view: a session that subscribes to every live topic.
    let watcher = session(&f.endpoint);
    let seen: Arc<Mutex<Seen>> = Default::default();
    let s = seen.clone();
    let prefix = format!("cfswarm/{ns}/");
    let schemas: BTreeMap<&'static str, serde_json::Value> = Default::default();
    let schemas = Arc::new(Mutex::new(schemas));
    let _live = watcher
        .declare_subscriber(format!("cfswarm/{ns}/**"))
        .callback(move |sample| {
            let key = sample.key_expr().as_str();
            if key.contains("/agent/") {
                return; // the agents' protocol, not a live topic
            }
            let topic = format!("/{}", key.strip_prefix(&prefix).unwrap_or(key));
            let (kind, _) = Kind::of_topic(&topic);
            let bytes = sample.payload().to_bytes();
            let mut st = s.lock().unwrap();
            st.0 += 1;
            *st.1.entry(format!("{kind:?}")).or_default() += 1;
            if kind == Kind::Other {
                st.2.push(format!("{topic}: not a recorded topic"));
                return;
            }
            let mut cache = schemas.lock().unwrap();
            let schema = cache.entry(kind.schema_name()).or_insert_with(|| {
                serde_json::from_slice(&kind.schema_json()).expect("schema JSON")
            });
            let problem = match serde_json::from_slice::<serde_json::Value>(&bytes) {
                Ok(v) => check_schema(&v, schema, schema, &topic).err(),
                Err(e) => Some(format!("{topic}: not JSON: {e}")),
            };
            if let Some(p) = problem
                && st.2.len() < 20
            {
                st.2.push(p);
            }
        })
        .wait()
        .unwrap();

    // The impostor: plans steering cf1 off at full speed, with a wrong token and with the
    // right token under another agent's name.
    let f_end = f.endpoint.clone();
    let ns2 = ns.clone();
    let good_token = ticket.token.clone();
    let impostor = std::thread::spawn(move || {
        let imp = session(&f_end);
        let key = format!("cfswarm/{ns2}/cf1/agent/plan");
        let bad = |token: &str, agent: &str, seq: u64| Plan {
            token: token.into(),
            agent: agent.into(),
            seq,
            drone: "cf1".into(),
            plan: RemotePlan {
                status: RemoteStatus::Solved,
                states: (0..=10)
                    .map(|k| vec![1.4 + 0.07 * k as f64, 0.0, 0.7, 0.0, 0.0, 0.0])
                    .collect(),
                inputs: vec![[0.7, 0.0]; 10],
                qp_ms: 0.0,
                compute_ms: 0.0,
                heard: 9,
                expected: 9,
                assumed: 0,
            },
        };
        std::thread::sleep(Duration::from_secs(8));
        for i in 0..150u64 {
            // Every seq near the console's: one of them is the current one.
            for seq in (i * 2)..(i * 2 + 4) {
                let forged = bad("00000000000000000000000000000000", "impostor", seq);
                imp.put(key.clone(), serde_json::to_vec(&forged).unwrap())
                    .wait()
                    .unwrap();
                let stolen = bad(&good_token, "a9", seq);
                imp.put(key.clone(), serde_json::to_vec(&stolen).unwrap())
                    .wait()
                    .unwrap();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    });

    let ok = f.console.finish(Duration::from_secs(240));
    impostor.join().unwrap();
    let text = f.console.text();
    eprintln!("{text}");
    for a in &mut f.agents {
        a.finish(Duration::from_secs(10));
        eprintln!("--\n{}", a.text());
    }
    assert_eq!(ok, Some(true), "the console flight failed or hung");
    assert!(text.contains("result: ok"));
    // Every call answered within the period: no missed deadline, none over budget.
    let calls = figure_after(&text, "planner:");
    assert!(calls >= 250.0, "{calls} planner calls");
    let line = text.lines().find(|l| l.starts_with("planner:")).unwrap();
    assert!(
        line.contains(", 0 missed deadlines, 0 over budget"),
        "{line}"
    );
    // Every call answered by every agent: no drone held for a silent agent.
    assert!(!text.contains(" silent: "), "an agent's plan came too late");
    assert!(
        !text.contains("no plan from its agent"),
        "a drone held for a silent agent"
    );
    // 0 losses of Δ (estimated); true separation ≥ 0.95 Δ as the in-process flight.
    let sep = figure_after(&text, "minimum separation:");
    assert!(sep >= 0.33, "minimum separation {sep} m < Δ");
    // Home and landed.
    let errors = home_errors(&only_mcap(&f.dir));
    assert_eq!(errors.len(), 10);
    for (d, e) in &errors {
        let e = e.unwrap_or_else(|| panic!("{d}: no home segment"));
        assert!(e <= 0.05, "{d}: {e:.3} m from home");
    }
    let down = truths(&text);
    assert_eq!(down.len(), 10, "truth lines: {down:?}");
    assert!(down.values().all(|d| *d), "{down:?}");
    // The impostor: refused (both ways) and logged.
    assert!(
        text.contains("refused a plan for cf1 from agent \"impostor\": wrong flight token"),
        "no refusal of the forged plans"
    );
    assert!(
        text.contains("refused a plan for cf1 from agent \"a9\": not the drone's agent"),
        "no refusal of the stolen-token plans"
    );
    // The live topics: every message valid against its schema, every kind present.
    let st = seen.lock().unwrap();
    eprintln!("live: {} messages {:?}", st.0, st.1);
    assert!(
        st.2.is_empty(),
        "live messages failing their schemas: {:?}",
        st.2
    );
    for kind in [
        "State",
        "Setpoint",
        "Plan",
        "Planner",
        "Separation",
        "Events",
        "Truth",
    ] {
        let n = st.1.get(kind).copied().unwrap_or(0);
        assert!(n > 0, "no live {kind} message: {:?}", st.1);
    }
    assert!(st.0 > 5_000, "{} live messages", st.0);
}

/// The first period an agent is silent its drones fly their last plan shifted — the intent
/// the other agents then plan around without hearing it (`plan::remote::intent_from_plan`) —
/// and from the next the console sends them as obstacles. A `cfswarm watch` process follows
/// the flight on the live topics meanwhile and, when the console goes, its summary must tell
/// the same story as the console's.
#[test]
fn an_agent_killed_mid_flight_its_drones_hold_and_land_and_the_others_finish() {
    let _one = ONE_FLIGHT.lock().unwrap_or_else(|e| e.into_inner());
    // This flight authenticates every link (a credentials file: the console, each agent and
    // the watcher are users in it).
    let dir = common::temp_dir("agents-kill");
    let (users, copy) = with_credentials(
        &dir,
        &[
            ("console", "c-8d1f"),
            ("a1", "a1-55e0"),
            ("a2", "a2-0b7c"),
            ("a3", "a3-f41a"),
            ("watch", "w-9e2d"),
        ],
    );
    let mut f = start_with("agents-kill", Some((dir, copy)));
    let mut watch = bin();
    watch.args(["watch", "sim-10", "--json", "--wait-s", "60", "--connect"]);
    watch.arg(&f.endpoint);
    watch
        .arg("--credentials")
        .arg(&users)
        .args(["--user", "watch"]);
    let mut watcher = Proc::spawn(watch);
    // In the swap (the formation starts after take-off), kill a2 (cf4, cf5, cf6).
    assert!(
        f.console
            .wait_for_line("formation 1/", Duration::from_secs(90)),
        "{}",
        f.console.text()
    );
    std::thread::sleep(Duration::from_secs(3));
    let _ = f.agents[1].child.kill();
    let ok = f.console.finish(Duration::from_secs(240));
    let text = f.console.text();
    eprintln!("{text}");
    assert!(ok.is_some(), "the console hung");
    assert!(
        text.contains("agent \"a2\" is gone (cf4, cf5, cf6)"),
        "the console did not say which agent is gone"
    );
    for d in ["cf4", "cf5", "cf6"] {
        assert!(
            text.contains(&format!("{d}: no plan from its agent for 1.0 s; landing")),
            "{d} was not landed"
        );
    }
    let sep = figure_after(&text, "minimum separation:");
    assert!(sep >= 0.33, "minimum separation {sep} m < Δ");
    let down = truths(&text);
    assert_eq!(down.len(), 10);
    assert!(down.values().all(|d| *d), "{down:?}");
    // The survivors planned around the silent drones' last plans when their intents stopped.
    for a in [0, 2] {
        let _ = f.agents[a].finish(Duration::from_secs(20));
        let said = f.agents[a].text();
        let assumed = said
            .lines()
            .filter_map(|l| l.split(" planned around as their last plan").next())
            .filter_map(|l| l.rsplit('(').next()?.trim().parse::<u64>().ok())
            .max()
            .unwrap_or(0);
        assert!(
            assumed >= 1,
            "agent {a} never planned around a silent neighbour:\n{said}"
        );
    }
    // The watcher saw the same flight.
    assert_eq!(
        watcher.finish(Duration::from_secs(30)),
        Some(true),
        "{}",
        watcher.text()
    );
    let out = watcher.text();
    let json = &out[out.find('{').expect("the watcher's JSON")..];
    let review: serde_json::Value = serde_json::from_str(json).unwrap_or_else(|e| {
        panic!("the watcher's summary is not JSON ({e}):\n{out}");
    });
    let summary = &review["summary"];
    assert_eq!(
        summary["drones"].as_array().map(Vec::len),
        Some(10),
        "{summary}"
    );
    let watched = summary["separation"]["min_distance_m"]
        .as_f64()
        .expect("separation");
    assert!(
        (sep - 0.0015..=sep + 0.02).contains(&watched),
        "the watcher saw a minimum separation of {watched} m, the console {sep} m"
    );
    assert!(
        summary["failsafes"]
            .as_array()
            .is_some_and(|e| e.iter().any(|e| e["message"]
                .as_str()
                .is_some_and(|m| m.contains("no plan from its agent")))),
        "the watcher did not see the landing failsafes: {summary}"
    );
    // The others finish: home within 0.05 m.
    let errors = home_errors(&only_mcap(&f.dir));
    for (d, e) in errors
        .iter()
        .filter(|(d, _)| !["cf4", "cf5", "cf6"].contains(&d.as_str()))
    {
        let e = e.unwrap_or_else(|| panic!("{d}: no home segment"));
        assert!(e <= 0.05, "{d}: {e:.3} m from home");
    }
}

#[test]
fn a_second_agent_for_a_drone_is_refused_and_an_unreachable_endpoint_is_named() {
    // Unreachable: an agent with a ticket pointing at a port nobody listens on.
    let dir = common::temp_dir("agents-refuse");
    let dead = format!("tcp/127.0.0.1:{}", free_port());
    let ticket = dir.join("dead.flight.json");
    cfswarm::net::Ticket {
        namespace: "sim-10/00000000".into(),
        token: "0123456789abcdef0123456789abcdef".into(),
        connect: vec![dead.clone()],
    }
    .write(&ticket)
    .unwrap();
    let out = bin()
        .arg("agent")
        .arg(profile())
        .args(["--drones", "cf1", "--ticket"])
        .arg(&ticket)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains(&dead) && err.contains("unreachable"), "{err}");

    // A duplicate: a console waiting for its agents, one agent for cf1..cf3, a second for cf3.
    let _one = ONE_FLIGHT.lock().unwrap_or_else(|e| e.into_inner());
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let ticket = dir.join("sim-10.flight.json");
    let mut cmd = bin();
    cmd.arg("fly")
        .arg(profile())
        .args([
            "--headless",
            "--agents",
            "zenoh",
            "--zenoh-listen",
            &endpoint,
        ])
        .args(["--agents-wait-s", "8", "--ticket"])
        .arg(&ticket)
        .arg("--log-dir")
        .arg(&dir);
    let mut console = Proc::spawn(cmd);
    let mut cmd = bin();
    cmd.arg("agent")
        .arg(profile())
        .args(["--drones", "cf1,cf2,cf3", "--name", "first", "--ticket"])
        .arg(&ticket);
    let first = Proc::spawn(cmd);
    assert!(
        first.wait_for_line("agent first: planning", Duration::from_secs(30)),
        "{}",
        first.text()
    );
    let out = bin()
        .arg("agent")
        .arg(profile())
        .args(["--drones", "cf3", "--name", "second", "--ticket"])
        .arg(&ticket)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "the duplicate agent ran");
    assert!(
        err.contains("cf3 already has an agent") && err.contains("\"first\""),
        "{err}"
    );
    // Without agents for cf4..cf10 the console refuses to fly, naming them.
    let ok = console.finish(Duration::from_secs(30));
    assert_eq!(ok, Some(false));
    let text = console.text();
    assert!(
        text.contains("no agent for cf4, cf5, cf6, cf7, cf8, cf9, cf10"),
        "{text}"
    );
    drop(first);
}

/// With a credentials file every link of the flight's network is authenticated: a session
/// whose user is in the file joins and is heard; one with a wrong password fails to open,
/// naming the endpoint; one without credentials never reaches the others; a bad file is named
/// with the line or user at fault.
#[test]
fn credentials_keep_a_process_outside_the_file_off_the_flights_network() {
    use cfswarm::net::{Credentials, Endpoints, open};
    let dir = common::temp_dir("agents-auth");
    let (users, _) = with_credentials(&dir, &[("console", "c-31aa"), ("a1", "a1-7f02")]);
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let as_user = |file: &Path, user: &str, listen: Vec<String>, connect: Vec<String>| Endpoints {
        listen,
        connect,
        multicast_scouting: false,
        credentials: Some(Credentials {
            file: file.to_path_buf(),
            user: user.into(),
        }),
    };
    let console = open(&as_user(
        &users,
        "console",
        vec![endpoint.clone()],
        Vec::new(),
    ))
    .expect("the console's session");
    let heard = console
        .declare_subscriber("cfswarm/auth-test/**")
        .wait()
        .unwrap();
    let hears = |from: &zenoh::Session, what: &str| {
        // Put until heard (the link may take a moment), for at most 3 s.
        let until = Instant::now() + Duration::from_secs(3);
        while Instant::now() < until {
            from.put("cfswarm/auth-test/x", what).wait().unwrap();
            while let Ok(Some(s)) = heard.try_recv() {
                if s.payload().try_to_string().is_ok_and(|p| p == what) {
                    return true;
                }
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        false
    };
    // In the file: joins and is heard.
    let agent = open(&as_user(&users, "a1", Vec::new(), vec![endpoint.clone()]))
        .expect("a user in the file joins");
    assert!(hears(&agent, "from a1"), "the console did not hear a1");
    // A wrong password: refused at open, the endpoint named.
    let other = dir.join("other.txt");
    std::fs::write(&other, "a1:guessed\n").unwrap();
    let Err(e) = open(&as_user(&other, "a1", Vec::new(), vec![endpoint.clone()])) else {
        panic!("a wrong password was let in");
    };
    assert!(e.to_string().contains(&endpoint), "{e}");
    // No credentials: the session opens, but the console never hears it.
    let outsider = open(&Endpoints {
        listen: Vec::new(),
        connect: vec![endpoint.clone()],
        multicast_scouting: false,
        credentials: None,
    })
    .expect("a plain session opens");
    assert!(
        !hears(&outsider, "from nobody"),
        "an unauthenticated session was heard"
    );
    // Bad files: named, with the line or the user at fault.
    let bad = dir.join("bad.txt");
    std::fs::write(&bad, "console:c\nno-colon-here\n").unwrap();
    let e = Credentials {
        file: bad.clone(),
        user: "console".into(),
    }
    .password()
    .unwrap_err();
    let e = e.to_string();
    assert!(e.contains("bad.txt") && e.contains("line 2"), "{e}");
    let e = Credentials {
        file: users.clone(),
        user: "a9".into(),
    }
    .password()
    .unwrap_err();
    assert!(e.to_string().contains("\"a9\""), "{e}");
    let e = Credentials {
        file: dir.join("missing.txt"),
        user: "a1".into(),
    }
    .password();
    assert!(e.unwrap_err().to_string().contains("missing.txt"));
    drop((agent, outsider, console));
    let _ = std::fs::remove_dir_all(dir);
}
