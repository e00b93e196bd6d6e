//! What a mission needs to plan with agents in other processes (`cfswarm fly --agents
//! zenoh`): the door to them ([`crate::plan::remote::RemoteAgents`]) and, optionally, a live
//! sink that sees every record ([`crate::record::live::LiveSink`]). A drone whose agent sends
//! no plan is flown a hold by the planner; after [`SILENT_LAND_S`] of it the mission lands it
//! (`super::planning`, `super::plan_tick`).
//!
//! Units: s.

use std::sync::{Arc, Mutex};

use crate::plan::remote::RemoteAgents;
use crate::record::live::LiveSink;

/// A drone whose agent has been silent this long lands, s (it holds until then).
pub const SILENT_LAND_S: f64 = 1.0;

/// Remote agents and a live sink, as [`super::runner::MissionOptions`] carries them.
#[derive(Clone)]
pub struct RemoteHookup {
    pub agents: Arc<dyn RemoteAgents>,
    live: Arc<Mutex<Option<Box<dyn LiveSink>>>>,
}

impl RemoteHookup {
    pub fn new(agents: Arc<dyn RemoteAgents>, live: Option<Box<dyn LiveSink>>) -> Self {
        Self {
            agents,
            live: Arc::new(Mutex::new(live)),
        }
    }

    /// The live sink, once.
    pub fn take_live(&self) -> Option<Box<dyn LiveSink>> {
        self.live.lock().ok()?.take()
    }
}

impl std::fmt::Debug for RemoteHookup {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RemoteHookup").finish_non_exhaustive()
    }
}
