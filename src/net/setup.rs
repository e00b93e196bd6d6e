//! Setting a flight up for remote agents: the console's session, ticket, agents and live
//! sink (`cfswarm fly --agents zenoh`), and the planning settings an agent process builds
//! from the same profile as the console (`cfswarm agent`).
//!
//! Units: s for waits.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use super::console::ZenohAgents;
use super::live::ZenohLive;
use super::{DEFAULT_ENDPOINT, Endpoints, Flight, NetError, Ticket};
use crate::mission::remote::RemoteHookup;
use crate::plan::{ArenaBounds, MpcConfig, PlanModel, SolverKind};
use crate::profile::Profile;

/// The console's side, set up and with every agent present.
pub struct ConsoleNet {
    pub hookup: RemoteHookup,
    pub flight: Flight,
    pub ticket: PathBuf,
    /// Drone → agent at the start.
    pub owners: std::collections::BTreeMap<String, String>,
}

/// Opens the console's session on `endpoints` (listen default [`DEFAULT_ENDPOINT`]), writes
/// the ticket to `ticket`, and waits up to `wait` for an agent per drone (`say` reports).
pub fn console(
    profile: &Profile,
    mut endpoints: Endpoints,
    ticket: PathBuf,
    wait: Duration,
    say: &mut dyn FnMut(&str),
) -> Result<ConsoleNet, NetError> {
    if endpoints.listen.is_empty() {
        endpoints.listen.push(DEFAULT_ENDPOINT.into());
    }
    let flight = Flight::new(&profile.name)?;
    let session = super::open(&endpoints)?;
    let names: Vec<String> = profile.drones.iter().map(|d| d.name.clone()).collect();
    let agents = ZenohAgents::new(session.clone(), flight.clone(), names)?;
    Ticket {
        namespace: flight.namespace.clone(),
        token: flight.token.clone(),
        connect: endpoints.listen.clone(),
    }
    .write(&ticket)?;
    say(&format!(
        "zenoh: flight {} on {}; ticket {} (start agents: cfswarm agent PROFILE --drones NAMES --ticket {})",
        flight.key(""),
        endpoints.listen.join(", "),
        ticket.display(),
        ticket.display()
    ));
    let missing = agents.wait_for_agents(wait);
    if !missing.is_empty() {
        let _ = std::fs::remove_file(&ticket);
        return Err(NetError::Refused(format!(
            "no agent for {} after {:.0} s",
            missing.join(", "),
            wait.as_secs_f64()
        )));
    }
    let owners = agents.owners();
    let mut by_agent: std::collections::BTreeMap<&str, Vec<&str>> = Default::default();
    for (d, a) in &owners {
        by_agent.entry(a).or_default().push(d);
    }
    say(&format!(
        "zenoh: agents {}",
        by_agent
            .iter()
            .map(|(a, ds)| format!("{a} ({})", ds.join(", ")))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    let live = ZenohLive::new(session, flight.clone());
    Ok(ConsoleNet {
        hookup: RemoteHookup::new(Arc::new(agents), Some(Box::new(live))),
        flight,
        ticket,
        owners,
    })
}

/// The `[mpc]` settings and planning model a mission of `profile` plans with, corridors
/// solver (as `crate::mission::runner` builds them).
pub fn planning(profile: &Profile) -> Result<(MpcConfig, PlanModel), NetError> {
    let mut mpc = profile.mpc.clone();
    mpc.solver = SolverKind::Corridors;
    if mpc.arena.is_none() {
        mpc.arena = profile.arena.as_ref().map(|a| ArenaBounds {
            x_m: a.x_m,
            y_m: a.y_m,
        });
    }
    let model = PlanModel::crazyflie(&profile.vehicle, &profile.firmware, mpc.period_s)
        .map_err(|e| NetError::Refused(format!("planning model: {e}")))?;
    Ok((mpc, model))
}
