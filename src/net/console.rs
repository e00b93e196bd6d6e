//! The console's side of remote agents: [`ZenohAgents`] publishes each drone's planning
//! request, collects the plans its agent sends back before the deadline, and refuses (and
//! notes, for the event log) every plan that is not from the drone's own agent of this
//! flight: a wrong or missing token, another agent than the one that owns the drone, an
//! unknown drone, a malformed message.
//!
//! Ownership: the first agent whose liveliness token the console sees for a drone (at the
//! start wait, or later) owns it; a second agent for the same drone is refused. When an
//! agent's tokens go (its process died or its session closed) the console notes which agent
//! is gone and its drones are silent from then on — the planner flies them a hold and the
//! mission lands them ([`crate::mission`]).
//!
//! Units: ms for waits; SI in the messages ([`super::wire`]).

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use zenoh::Wait;
use zenoh::sample::SampleKind;

use super::wire::{Obstacle, Plan, Request};
use super::{Flight, NetError};
use crate::plan::PlanError;
use crate::plan::remote::{RemoteAgents, RemoteAnswers, RemoteCall, RemotePlan};

#[derive(Default)]
struct State {
    /// The period being collected and its answers by drone name.
    seq: u64,
    answers: HashMap<String, (String, RemotePlan)>,
    /// Drone → the agent that owns it.
    owners: BTreeMap<String, String>,
    /// Agents whose tokens went.
    gone: BTreeSet<String>,
    /// For the event log.
    notes: Vec<String>,
    /// Refusals already noted (agent, drone, why), so a stream of them is one line.
    refused: BTreeSet<(String, String, &'static str)>,
    refused_count: u64,
    /// Drones that sent no plan in the last call: obstacles for the others in the next.
    silent_last: BTreeSet<String>,
}

struct Shared {
    flight: Flight,
    drones: Vec<String>,
    state: Mutex<State>,
    wake: Condvar,
}

/// Remote corridor agents over Zenoh (module docs).
pub struct ZenohAgents {
    shared: Arc<Shared>,
    session: zenoh::Session,
    _plans: zenoh::pubsub::Subscriber<()>,
    _agents: zenoh::pubsub::Subscriber<()>,
    _token: zenoh::liveliness::LivelinessToken,
    /// Request bytes published.
    bytes: std::sync::atomic::AtomicU64,
}

fn owner_of(key: &str, flight: &Flight) -> Option<(String, String)> {
    // cfswarm/<profile>/<id>/<drone>/agent/<name>
    let rest = key.strip_prefix(&flight.key(""))?;
    let mut parts = rest.split('/');
    let drone = parts.next()?.to_string();
    (parts.next()? == "agent").then_some(())?;
    let name = parts.next()?.to_string();
    parts.next().is_none().then_some((drone, name))
}

impl ZenohAgents {
    /// Opens the console's session side for `drones` (profile order) of `flight`.
    pub fn new(
        session: zenoh::Session,
        flight: Flight,
        drones: Vec<String>,
    ) -> Result<Self, NetError> {
        for d in &drones {
            super::check_chunk("drone name", d)?;
        }
        let shared = Arc::new(Shared {
            flight: flight.clone(),
            drones,
            state: Mutex::new(State::default()),
            wake: Condvar::new(),
        });
        let z = |e: zenoh::Error| NetError::Zenoh(e.to_string());
        let s = shared.clone();
        let plans = session
            .declare_subscriber(flight.key("*/agent/plan"))
            .callback(move |sample| {
                let bytes = sample.payload().to_bytes();
                s.on_plan(sample.key_expr().as_str(), &bytes);
            })
            .wait()
            .map_err(z)?;
        let s = shared.clone();
        let agents = session
            .liveliness()
            .declare_subscriber(flight.key("*/agent/*"))
            .callback(move |sample| {
                let Some((drone, name)) = owner_of(sample.key_expr().as_str(), &s.flight) else {
                    return;
                };
                s.on_token(drone, name, sample.kind() == SampleKind::Put);
            })
            .wait()
            .map_err(z)?;
        let token = session
            .liveliness()
            .declare_token(flight.key("console"))
            .wait()
            .map_err(z)?;
        Ok(Self {
            shared,
            session,
            _plans: plans,
            _agents: agents,
            _token: token,
            bytes: Default::default(),
        })
    }

    /// Waits until every drone has an agent (or `timeout`); returns the drones without one.
    pub fn wait_for_agents(&self, timeout: Duration) -> Vec<String> {
        let until = Instant::now() + timeout;
        loop {
            // The liveliness subscriber sees tokens declared from now on; a query sees the
            // ones already there.
            if let Ok(replies) = self
                .session
                .liveliness()
                .get(self.shared.flight.key("*/agent/*"))
                .timeout(Duration::from_millis(500))
                .wait()
            {
                while let Ok(r) = replies.recv() {
                    if let Ok(sample) = r.result()
                        && let Some((d, n)) =
                            owner_of(sample.key_expr().as_str(), &self.shared.flight)
                    {
                        self.shared.on_token(d, n, true);
                    }
                }
            }
            let missing: Vec<String> = {
                let st = self.shared.state.lock().unwrap_or_else(|e| e.into_inner());
                self.shared
                    .drones
                    .iter()
                    .filter(|d| !st.owners.contains_key(*d))
                    .cloned()
                    .collect()
            };
            if missing.is_empty() || Instant::now() >= until {
                return missing;
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    /// Drone → agent, as the console sees it now.
    pub fn owners(&self) -> BTreeMap<String, String> {
        let st = self.shared.state.lock().unwrap_or_else(|e| e.into_inner());
        st.owners.clone()
    }

    /// Plans refused so far.
    pub fn refused(&self) -> u64 {
        let st = self.shared.state.lock().unwrap_or_else(|e| e.into_inner());
        st.refused_count
    }

    /// Request bytes published so far.
    pub fn bytes_out(&self) -> u64 {
        self.bytes.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// The session (the live sink shares it).
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }
}

impl Shared {
    fn note_refusal(&self, st: &mut State, agent: &str, drone: &str, why: &'static str) {
        st.refused_count += 1;
        if st
            .refused
            .insert((agent.to_string(), drone.to_string(), why))
        {
            st.notes.push(format!(
                "refused a plan for {drone} from agent {agent:?}: {why} (further ones counted, not logged)"
            ));
        }
    }

    fn on_token(&self, drone: String, name: String, alive: bool) {
        let mut st = self.state.lock().unwrap_or_else(|e| e.into_inner());
        if !self.drones.contains(&drone) {
            return;
        }
        if alive {
            match st.owners.get(&drone) {
                None => {
                    st.gone.remove(&name);
                    st.owners.insert(drone, name);
                }
                Some(owner) if *owner != name => {
                    let owner = owner.clone();
                    st.notes.push(format!(
                        "refused agent {name:?} for {drone}: it is planned by agent {owner:?}"
                    ));
                }
                Some(_) => {}
            }
        } else if st.owners.get(&drone) == Some(&name) && st.gone.insert(name.clone()) {
            let drones: Vec<String> = st
                .owners
                .iter()
                .filter(|(_, a)| **a == name)
                .map(|(d, _)| d.clone())
                .collect();
            st.notes.push(format!(
                "agent {name:?} is gone ({}): its drones fly their last plans on to rest, then land",
                drones.join(", ")
            ));
        }
    }

    fn on_plan(&self, key: &str, bytes: &[u8]) {
        let mut st = self.state.lock().unwrap_or_else(|e| e.into_inner());
        let drone_of_key = key
            .strip_prefix(&self.flight.key(""))
            .and_then(|r| r.strip_suffix("/agent/plan"))
            .unwrap_or("?")
            .to_string();
        let plan: Plan = match serde_json::from_slice(bytes) {
            Ok(p) => p,
            Err(_) => {
                self.note_refusal(&mut st, "?", &drone_of_key, "not a plan message");
                return;
            }
        };
        if plan.token != self.flight.token {
            self.note_refusal(&mut st, &plan.agent, &drone_of_key, "wrong flight token");
            return;
        }
        if plan.drone != drone_of_key || !self.drones.contains(&plan.drone) {
            self.note_refusal(&mut st, &plan.agent, &drone_of_key, "not this key's drone");
            return;
        }
        match st.owners.get(&plan.drone) {
            Some(o) if *o == plan.agent && !st.gone.contains(o) => {}
            _ => {
                self.note_refusal(&mut st, &plan.agent, &plan.drone, "not the drone's agent");
                return;
            }
        }
        if plan.seq != st.seq {
            return; // late: the period is over
        }
        st.answers
            .insert(plan.drone.clone(), (plan.agent, plan.plan));
        self.wake.notify_all();
    }
}

impl RemoteAgents for ZenohAgents {
    fn solve(&self, call: &RemoteCall) -> Result<RemoteAnswers, PlanError> {
        let names: Vec<String> = call
            .drones
            .iter()
            .map(|&d| {
                self.shared.drones.get(d).cloned().ok_or_else(|| {
                    PlanError::Request(format!("drone index {d} is not in the flight"))
                })
            })
            .collect::<Result<_, _>>()?;
        let seq = {
            let mut st = self.shared.state.lock().unwrap_or_else(|e| e.into_inner());
            st.seq += 1;
            st.answers.clear();
            st.seq
        };
        let wait_ms = call
            .deadline
            .saturating_duration_since(Instant::now())
            .as_secs_f64()
            * 1e3;
        let obstacles: Vec<Obstacle> = call.obstacles.iter().map(Obstacle::from).collect();
        let mut silent_obstacles: Vec<(&str, Obstacle)> = Vec::new();
        // A drone whose agent was silent last call is an obstacle for the others: along the
        // path it flies if silent again (its last plan, shifted on: `RemoteCall::continuing_m`),
        // or, with none, where it holds (braking to rest), grown by how far it may still move
        // while braking (its speed times the step, at most 0.3 m).
        {
            let st = self.shared.state.lock().unwrap_or_else(|e| e.into_inner());
            for (i, name) in names.iter().enumerate() {
                if !st.silent_last.contains(name) {
                    continue;
                }
                if let Some(Some(path)) = call.continuing_m.get(i) {
                    silent_obstacles.push((
                        name,
                        Obstacle {
                            centre_m: path.clone(),
                            radius_m: vec![0.0; path.len()],
                        },
                    ));
                } else if call.s0[i].len() >= 4 {
                    let s = &call.s0[i];
                    let speed = s[2].hypot(s[3]);
                    silent_obstacles.push((
                        name,
                        Obstacle {
                            centre_m: vec![[s[0], s[1]]; call.horizon + 1],
                            radius_m: (0..=call.horizon)
                                .map(|k| (speed * call.period_s * k as f64).min(0.3))
                                .collect(),
                        },
                    ));
                }
            }
        }
        for (i, name) in names.iter().enumerate() {
            let req = Request {
                seq,
                drone: name.clone(),
                roster: names.clone(),
                s0: call.s0[i].clone(),
                target_m: call.target_m[i],
                delta_m: call.delta_m,
                // A late (not dead) agent is not sent its own drone as an obstacle.
                obstacles: obstacles
                    .iter()
                    .cloned()
                    .chain(
                        silent_obstacles
                            .iter()
                            .filter(|(d, _)| d != name)
                            .map(|(_, o)| o.clone()),
                    )
                    .collect(),
                wait_ms,
            };
            let bytes = serde_json::to_vec(&req).map_err(|e| PlanError::Network(e.to_string()))?;
            self.bytes
                .fetch_add(bytes.len() as u64, std::sync::atomic::Ordering::Relaxed);
            self.session
                .put(self.shared.flight.agent_key(name, "request"), bytes)
                .wait()
                .map_err(|e| PlanError::Network(format!("zenoh put: {e}")))?;
        }
        let mut st = self.shared.state.lock().unwrap_or_else(|e| e.into_inner());
        loop {
            if names.iter().all(|n| st.answers.contains_key(n)) {
                break;
            }
            let left = call.deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            st = self
                .shared
                .wake
                .wait_timeout(st, left)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
        let plans: Vec<Option<RemotePlan>> = names
            .iter()
            .map(|n| st.answers.get(n).map(|(_, p)| p.clone()))
            .collect();
        st.silent_last = names
            .iter()
            .zip(&plans)
            .filter(|(_, p)| p.is_none())
            .map(|(n, _)| n.clone())
            .collect();
        // Which agents are silent, and their drones.
        let mut silent: BTreeMap<String, Vec<String>> = BTreeMap::new();
        for (n, p) in names.iter().zip(&plans) {
            if p.is_none() {
                let agent = st.owners.get(n).cloned().unwrap_or_else(|| "(none)".into());
                silent.entry(agent).or_default().push(n.clone());
            }
        }
        let silent_reason = (!silent.is_empty()).then(|| {
            silent
                .iter()
                .map(|(a, ds)| {
                    let gone = if st.gone.contains(a) {
                        "gone"
                    } else {
                        "silent"
                    };
                    format!(
                        "agent {a:?} {gone}: {} fly their last plans on",
                        ds.join(", ")
                    )
                })
                .collect::<Vec<_>>()
                .join("; ")
        });
        Ok(RemoteAnswers {
            plans,
            silent_reason,
        })
    }

    fn notes(&self) -> Vec<String> {
        let mut st = self.shared.state.lock().unwrap_or_else(|e| e.into_inner());
        std::mem::take(&mut st.notes)
    }
}
