//! `cfswarm agent`: the corridor planning agents of some drones of a flight, in their own
//! process. Per period, for each of its drones: the console's request (start state, target,
//! roster) → phase 1, the intent, published to every agent → the neighbours' intents for the
//! period, waited for until a deadline (the agent plans with what it has, and its plan says
//! how many it heard) → phase 2, the plan, published to the console. Each agent knows only
//! its own drone's state and the messages it hears ([`crate::plan::corridor`]).
//!
//! At start the agent refuses to run a drone another agent of the flight already plans (the
//! drone's liveliness token is taken) and stops when the console's token goes (the flight
//! is over or the console died).
//!
//! Units: SI; waits in ms.

use std::collections::{BTreeMap, HashMap};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use zenoh::Wait;
use zenoh::sample::SampleKind;

use super::wire::{Intent, Plan, Request};
use super::{Endpoints, Flight, NetError, Ticket};
use crate::plan::corridor::CorridorMessage;
use crate::plan::remote::{CorridorPeer, RemotePlan, intent_from_plan};
use crate::plan::{MpcConfig, PlanModel, PlanObstacle};

/// How an agent process runs.
#[derive(Clone, Debug)]
pub struct AgentOptions {
    /// The agent's name (a key chunk), unique in the flight.
    pub name: String,
    /// The drones it plans (profile names).
    pub drones: Vec<String>,
    /// Where the console's ticket is.
    pub ticket: std::path::PathBuf,
    /// How long to wait for the ticket to appear.
    pub ticket_wait: Duration,
    /// Extra endpoints; the ticket's `connect` endpoints are always used.
    pub endpoints: Endpoints,
    /// The share of the console's wait given to hearing the neighbours' intents.
    pub intent_share: f64,
    /// Print one line per this many periods (0: none).
    pub report_every: u64,
}

enum Incoming {
    Request(Request),
    Intent(Intent),
    /// Another drone's plan (to the console; agents keep the last one of each drone).
    Plan(Plan),
    ConsoleGone,
}

/// What an agent run did.
#[derive(Clone, Debug, Default)]
pub struct AgentReport {
    pub periods: u64,
    /// Periods in which some neighbour's intent did not arrive in time.
    pub short_periods: u64,
    /// Missing intents planned around as the neighbour's last plan shifted one period.
    pub assumed_intents: u64,
    /// Messages and bytes published.
    pub messages_out: u64,
    pub bytes_out: u64,
}

/// Runs the agent until the console goes. `mpc` and `model` as the console builds them.
pub fn run(
    opts: &AgentOptions,
    mpc: &MpcConfig,
    model: &PlanModel,
    log: &mut dyn FnMut(&str),
) -> Result<AgentReport, NetError> {
    super::check_chunk("agent name", &opts.name)?;
    for d in &opts.drones {
        super::check_chunk("drone name", d)?;
    }
    let ticket = Ticket::read(&opts.ticket, opts.ticket_wait)?;
    let flight = ticket.flight();
    let mut endpoints = opts.endpoints.clone();
    if endpoints.listen.is_empty() {
        endpoints.listen.push("tcp/127.0.0.1:0".into());
    }
    for c in &ticket.connect {
        if !endpoints.connect.contains(c) {
            endpoints.connect.push(c.clone());
        }
    }
    let session = super::open(&endpoints)?;
    let z = |e: zenoh::Error| NetError::Zenoh(e.to_string());

    // Refuse drones another agent already plans. First wait until this session hears the
    // console (a query sent before it has joined the flight's network hears nobody); gossip
    // then connects it to the other agents within a moment: ask for 2.5 s before taking
    // the drones.
    let joined = Instant::now() + Duration::from_secs(10);
    loop {
        let replies = session
            .liveliness()
            .get(flight.key("console"))
            .timeout(Duration::from_millis(500))
            .wait()
            .map_err(z)?;
        let mut heard = false;
        while let Ok(r) = replies.recv() {
            heard |= r.result().is_ok();
        }
        if heard {
            break;
        }
        if Instant::now() >= joined {
            return Err(NetError::Refused(format!(
                "no console of flight {} answers on {}",
                flight.namespace,
                endpoints.connect.join(", ")
            )));
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let asking = Instant::now() + Duration::from_millis(2500);
    for (n, d) in opts.drones.iter().cycle().enumerate() {
        if n >= opts.drones.len() * 3 && Instant::now() >= asking {
            break;
        }
        let replies = session
            .liveliness()
            .get(flight.agent_key(d, "*"))
            .timeout(Duration::from_millis(800))
            .wait()
            .map_err(z)?;
        while let Ok(r) = replies.recv() {
            if let Ok(s) = r.result() {
                let other = s.key_expr().as_str().rsplit('/').next().unwrap_or("?");
                return Err(NetError::Refused(format!(
                    "{d} already has an agent in flight {}: {other:?}; refusing to plan it twice",
                    flight.namespace
                )));
            }
        }
    }
    let _tokens: Vec<_> = opts
        .drones
        .iter()
        .map(|d| {
            session
                .liveliness()
                .declare_token(flight.agent_key(d, &opts.name))
                .wait()
                .map_err(z)
        })
        .collect::<Result<_, _>>()?;

    let (tx, rx) = mpsc::channel::<Incoming>();
    let mine: Vec<String> = opts.drones.clone();
    let t = tx.clone();
    let f = flight.clone();
    let _requests = session
        .declare_subscriber(flight.key("*/agent/request"))
        .callback(move |s| {
            let Ok(r) = serde_json::from_slice::<Request>(&s.payload().to_bytes()) else {
                return;
            };
            if mine.contains(&r.drone) && s.key_expr().as_str() == f.agent_key(&r.drone, "request")
            {
                let _ = t.send(Incoming::Request(r));
            }
        })
        .wait()
        .map_err(z)?;
    let t = tx.clone();
    let token = flight.token.clone();
    let _intents = session
        .declare_subscriber(flight.key("*/agent/intent"))
        .callback(move |s| {
            if let Ok(i) = serde_json::from_slice::<Intent>(&s.payload().to_bytes())
                && i.token == token
            {
                let _ = t.send(Incoming::Intent(i));
            }
        })
        .wait()
        .map_err(z)?;
    // The other drones' plans: a neighbour whose intent does not come is planned around as
    // its last plan shifted, which is what the console then flies it.
    let t = tx.clone();
    let token = flight.token.clone();
    let _plans = session
        .declare_subscriber(flight.key("*/agent/plan"))
        .callback(move |s| {
            if let Ok(p) = serde_json::from_slice::<Plan>(&s.payload().to_bytes())
                && p.token == token
            {
                let _ = t.send(Incoming::Plan(p));
            }
        })
        .wait()
        .map_err(z)?;
    let t = tx.clone();
    let _console = session
        .liveliness()
        .declare_subscriber(flight.key("console"))
        .callback(move |s| {
            if s.kind() == SampleKind::Delete {
                let _ = t.send(Incoming::ConsoleGone);
            }
        })
        .wait()
        .map_err(z)?;
    log(&format!(
        "agent {}: planning {} in flight {} (corridors, N = {}, T = {:.2} s)",
        opts.name,
        opts.drones.join(", "),
        flight.namespace,
        mpc.horizon,
        mpc.period_s
    ));
    let mut agent = Agent {
        opts,
        flight: &flight,
        session: &session,
        mpc,
        model,
        roster: Vec::new(),
        peers: BTreeMap::new(),
        heard_plans: HashMap::new(),
        targets: HashMap::new(),
        owners: HashMap::new(),
        report: AgentReport::default(),
    };
    agent.serve(&rx, log)?;
    Ok(agent.report)
}

struct Agent<'a> {
    opts: &'a AgentOptions,
    flight: &'a Flight,
    session: &'a zenoh::Session,
    mpc: &'a MpcConfig,
    model: &'a PlanModel,
    roster: Vec<String>,
    peers: BTreeMap<String, CorridorPeer>,
    /// The last plan heard of each other drone: (its period, the plan).
    heard_plans: HashMap<String, (u64, RemotePlan)>,
    /// The last target each other drone's intent said, m.
    targets: HashMap<String, [f64; 2]>,
    /// The agent whose intents came first for each other drone (its plans are believed).
    owners: HashMap<String, String>,
    report: AgentReport,
}

impl Agent<'_> {
    fn hear_intent(&mut self, i: &Intent) {
        self.owners
            .entry(i.drone.clone())
            .or_insert_with(|| i.agent.clone());
        if self.owners.get(&i.drone) == Some(&i.agent) {
            self.targets.insert(i.drone.clone(), i.message.target_m);
        }
    }

    fn hear_plan(&mut self, p: Plan) {
        // Only from the agent whose intents (token-checked) plan the drone.
        if self.opts.drones.contains(&p.drone) || self.owners.get(&p.drone) != Some(&p.agent) {
            return;
        }
        let newer = self
            .heard_plans
            .get(&p.drone)
            .is_none_or(|(seq, _)| p.seq > *seq);
        if newer {
            self.heard_plans.insert(p.drone, (p.seq, p.plan));
        }
    }

    fn put<T: serde::Serialize>(&mut self, key: String, msg: &T) -> Result<(), NetError> {
        let bytes = serde_json::to_vec(msg).map_err(|e| NetError::Zenoh(e.to_string()))?;
        self.report.messages_out += 1;
        self.report.bytes_out += bytes.len() as u64;
        self.session
            .put(key, bytes)
            .wait()
            .map_err(|e| NetError::Zenoh(e.to_string()))
    }

    fn serve(
        &mut self,
        rx: &mpsc::Receiver<Incoming>,
        log: &mut dyn FnMut(&str),
    ) -> Result<(), NetError> {
        let mut requests: BTreeMap<u64, HashMap<String, Request>> = BTreeMap::new();
        let mut intents: BTreeMap<u64, HashMap<String, CorridorMessage>> = BTreeMap::new();
        let mut done_seq = 0u64;
        let mut first_at: HashMap<u64, Instant> = HashMap::new();
        loop {
            // While a period's requests are coming in, look again soon.
            let patience = if requests.is_empty() { 50 } else { 2 };
            let msg = match rx.recv_timeout(Duration::from_millis(patience)) {
                Ok(m) => Some(m),
                Err(mpsc::RecvTimeoutError::Timeout) => None,
                Err(mpsc::RecvTimeoutError::Disconnected) => return Ok(()),
            };
            match msg {
                Some(Incoming::ConsoleGone) => {
                    log(&format!(
                        "agent {}: the console is gone; {} periods planned, {} with an intent missing ({} planned around as their last plan)",
                        self.opts.name,
                        self.report.periods,
                        self.report.short_periods,
                        self.report.assumed_intents
                    ));
                    return Ok(());
                }
                Some(Incoming::Request(r)) if r.seq > done_seq => {
                    first_at.entry(r.seq).or_insert_with(Instant::now);
                    requests
                        .entry(r.seq)
                        .or_default()
                        .insert(r.drone.clone(), r);
                }
                Some(Incoming::Intent(i)) if i.seq > done_seq => {
                    self.hear_intent(&i);
                    intents.entry(i.seq).or_default().insert(i.drone, i.message);
                }
                Some(Incoming::Plan(p)) => self.hear_plan(p),
                _ => {}
            }
            // A period is ready when every drone of ours in its roster has its request (or
            // a short while after the first one came).
            let Some((&seq, reqs)) = requests.iter().next_back() else {
                continue;
            };
            let any = reqs.values().next().expect("a request");
            let ours: Vec<String> = any
                .roster
                .iter()
                .filter(|d| self.opts.drones.contains(d))
                .cloned()
                .collect();
            let waited = first_at.get(&seq).map_or(Duration::ZERO, |t| t.elapsed());
            let all_in = ours.iter().all(|d| reqs.contains_key(d));
            if !all_in && waited < Duration::from_millis(10) {
                continue;
            }
            let reqs = requests.remove(&seq).unwrap_or_default();
            requests.retain(|s, _| *s > seq);
            let t0 = first_at.remove(&seq).unwrap_or_else(Instant::now);
            first_at.retain(|s, _| *s > seq);
            done_seq = seq;
            let inbox = intents.remove(&seq).unwrap_or_default();
            intents.retain(|s, _| *s > seq);
            self.period(seq, reqs, inbox, t0, rx)?;
            if self.opts.report_every > 0
                && self.report.periods.is_multiple_of(self.opts.report_every)
            {
                log(&format!(
                    "agent {}: {} periods, {} with an intent missing ({} planned around as their last plan), {} messages, {} bytes out",
                    self.opts.name,
                    self.report.periods,
                    self.report.short_periods,
                    self.report.assumed_intents,
                    self.report.messages_out,
                    self.report.bytes_out
                ));
            }
        }
    }

    /// One period: intents out, neighbours' intents in (until the deadline), plans out.
    fn period(
        &mut self,
        seq: u64,
        reqs: HashMap<String, Request>,
        mut inbox: HashMap<String, CorridorMessage>,
        t0: Instant,
        rx: &mpsc::Receiver<Incoming>,
    ) -> Result<(), NetError> {
        let Some(any) = reqs.values().next() else {
            return Ok(());
        };
        let roster = any.roster.clone();
        let wait_ms = any.wait_ms;
        if roster != self.roster {
            // A new agent set (a drone left to land, or joined): the agents of the drones that
            // stay keep their committed plans — what the console is flying them — under their
            // new numbers; only a drone that left loses its agent.
            self.peers
                .retain(|d, peer| match roster.iter().position(|x| x == d) {
                    Some(index) => {
                        peer.set_index(index);
                        true
                    }
                    None => false,
                });
            self.roster = roster.clone();
        }
        for (d, r) in &reqs {
            if !self.peers.contains_key(d) {
                let Some(index) = roster.iter().position(|x| x == d) else {
                    continue;
                };
                let peer = CorridorPeer::new(index, self.model, self.mpc)
                    .map_err(|e| NetError::Refused(format!("agent for {d}: {e}")))?;
                self.peers.insert(d.clone(), peer);
            }
            let _ = r;
        }
        // Phase 1.
        let mut mine = Vec::new();
        for (d, r) in &reqs {
            let Some(peer) = self.peers.get_mut(d) else {
                continue;
            };
            let Ok(message) = peer.intent(seq, &r.s0, r.target_m) else {
                continue;
            };
            inbox.insert(d.clone(), message.clone());
            mine.push(Intent {
                token: self.flight.token.clone(),
                agent: self.opts.name.clone(),
                seq,
                drone: d.clone(),
                message,
            });
        }
        for i in &mine {
            let key = self.flight.agent_key(&i.drone, "intent");
            self.put(key, i)?;
        }
        // The neighbours' intents, until every one is in or the deadline.
        let deadline =
            t0 + Duration::from_secs_f64(wait_ms.max(0.0) * 1e-3 * self.opts.intent_share);
        while inbox.len() < roster.len() {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            match rx.recv_timeout(left) {
                Ok(Incoming::Intent(i)) if i.seq == seq && roster.contains(&i.drone) => {
                    self.hear_intent(&i);
                    inbox.insert(i.drone, i.message);
                }
                Ok(Incoming::Plan(p)) => self.hear_plan(p),
                Ok(Incoming::ConsoleGone) => return Ok(()),
                Ok(_) => {}
                Err(_) => break,
            }
        }
        self.report.periods += 1;
        if inbox.len() < roster.len() {
            self.report.short_periods += 1;
        }
        // A neighbour not heard this period, whose plan was heard within the horizon: it is
        // silent (its agent died or is late), and the console flies it that plan on, shifted
        // by the periods since — plan around exactly that ([`intent_from_plan`]). The console
        // also sends it as an obstacle along that path.
        let mut assumed = 0;
        for (index, d) in roster.iter().enumerate() {
            if inbox.contains_key(d) || self.opts.drones.contains(d) {
                continue;
            }
            let Some((last, plan)) = self.heard_plans.get(d) else {
                continue;
            };
            let periods = seq.saturating_sub(*last) as usize;
            if periods == 0 || periods > self.mpc.horizon {
                continue;
            }
            let [ix, iy] = self.model.position_index();
            let target = self.targets.get(d).copied().unwrap_or_else(|| {
                plan.states
                    .last()
                    .filter(|s| s.len() > ix.max(iy))
                    .map_or([0.0, 0.0], |s| [s[ix], s[iy]])
            });
            if let Some(m) = intent_from_plan(
                self.model,
                index,
                seq,
                plan,
                target,
                self.mpc.horizon,
                periods,
            ) {
                inbox.insert(d.clone(), m);
                assumed += 1;
            }
        }
        self.report.assumed_intents += assumed as u64;
        let heard: Vec<CorridorMessage> = inbox.into_values().collect();
        // Phase 2.
        for (d, r) in &reqs {
            let Some(peer) = self.peers.get_mut(d) else {
                continue;
            };
            let obstacles: Vec<PlanObstacle> = r.obstacles.iter().map(PlanObstacle::from).collect();
            let mut plan = match peer.plan(seq, &heard, r.delta_m, &obstacles, roster.len() - 1) {
                Ok(p) => p,
                Err(_) => continue, // the console flies this drone a hold
            };
            plan.heard = plan.heard.saturating_sub(assumed);
            plan.assumed = assumed;
            let msg = Plan {
                token: self.flight.token.clone(),
                agent: self.opts.name.clone(),
                seq,
                drone: d.clone(),
                plan,
            };
            let key = self.flight.agent_key(d, "plan");
            self.put(key, &msg)?;
        }
        Ok(())
    }
}
