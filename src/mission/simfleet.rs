//! The virtual Crazyflies of a profile: one per `sim://NAME` drone, booted on the current
//! tokio runtime at the drone's start position (where it "sits on the floor"), with the
//! profile's `[vehicle]`, `[firmware]`, `[sim]` settings and the drone's own faults. Provides
//! the [`crate::link::SimOpener`] that connects `sim://NAME` to them, and the true states
//! (for tests and the console's truth check). Like a real drone, a virtual one outlives its
//! links: a retry reconnects to the same, still running, drone. Drones whose URIs name the
//! same radio (`sim://NAME?radio=N`, default 0) share one virtual Crazyradio
//! ([`crate::sim::VirtualRadio`]): its transactions, its airtime.

use std::collections::BTreeMap;
use std::sync::Arc;

use crate::link::SimOpener;
use crate::link::sim::open_connection;
use crate::profile::{LinkUri, Profile};
use crate::sim::{TruthState, VirtualHandle, VirtualParams, VirtualRadio, spawn_on_radio};

/// Running virtual Crazyflies, by name.
#[derive(Clone, Default)]
pub struct SimFleet {
    drones: Arc<BTreeMap<String, VirtualHandle>>,
    radios: Arc<BTreeMap<u8, VirtualRadio>>,
}

impl SimFleet {
    /// Boot a virtual Crazyflie for every `sim://` drone of `profile`. Must run inside a
    /// tokio runtime.
    pub fn boot(profile: &Profile) -> Self {
        let mut drones = BTreeMap::new();
        let mut radios: BTreeMap<u8, VirtualRadio> = BTreeMap::new();
        for d in &profile.drones {
            if let LinkUri::Sim { name, radio } = &d.uri {
                let params = VirtualParams {
                    name: name.clone(),
                    vehicle: profile.vehicle.clone(),
                    gains: profile.firmware.clone(),
                    sim: profile.sim.clone(),
                    faults: d
                        .faults
                        .clone()
                        .unwrap_or_else(|| profile.sim.default_faults.clone()),
                    start_position_m: d.start_m,
                    start_yaw_rad: d.start_yaw_rad,
                    deck: super::positioning::sim_deck(d.positioning),
                };
                let radio = radios.entry(*radio).or_default();
                drones.insert(name.clone(), spawn_on_radio(params, radio));
            }
        }
        Self {
            drones: Arc::new(drones),
            radios: Arc::new(radios),
        }
    }

    /// True if the profile had no virtual drones.
    pub fn is_empty(&self) -> bool {
        self.drones.is_empty()
    }

    /// The opener for `sim://NAME` links.
    pub fn opener(&self) -> SimOpener {
        let drones = self.drones.clone();
        Arc::new(move |name: &str| {
            let handle = drones.get(name).ok_or_else(|| {
                format!(
                    "there is no virtual Crazyflie called `{name}` (known: {})",
                    drones.keys().cloned().collect::<Vec<_>>().join(", ")
                )
            })?;
            if !handle.is_running() {
                return Err(format!("virtual Crazyflie `{name}` has shut down"));
            }
            Ok(open_connection(handle))
        })
    }

    /// The virtual radios, by number.
    pub fn radios(&self) -> &BTreeMap<u8, VirtualRadio> {
        &self.radios
    }

    /// The handle of virtual drone `name`.
    pub fn handle(&self, name: &str) -> Option<&VirtualHandle> {
        self.drones.get(name)
    }

    /// True state of virtual drone `name`, now.
    pub fn truth(&self, name: &str) -> Option<TruthState> {
        self.drones.get(name).map(|h| h.truth_now())
    }

    /// Stop every virtual drone.
    pub fn shutdown(&self) {
        for h in self.drones.values() {
            h.shutdown();
        }
    }
}
