//! The fleet guard: a copy of every drone's link and whether it is in the air, kept by the
//! mission each tick, so that when the mission cannot finish the flight itself — it panicked,
//! or the process is shutting down on an error — the caller can still bring every drone down:
//! airborne drones descend on hover setpoints at their current position and then stop;
//! the rest get a stop setpoint. Nothing here depends on the mission's state being sane.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use crazyflie_lib::Crazyflie;

#[derive(Clone)]
struct Entry {
    cf: Option<Arc<Crazyflie>>,
    airborne: bool,
    position_m: Option<[f64; 3]>,
}

/// Shared between the mission (writer) and its caller (who lands the fleet on a failure).
#[derive(Clone, Default)]
pub struct FleetGuard {
    inner: Arc<Mutex<Vec<Entry>>>,
}

impl FleetGuard {
    pub fn new() -> Self {
        Self::default()
    }

    /// Replace the picture: (link, airborne, position) per drone.
    pub fn update(
        &self,
        drones: impl Iterator<Item = (Option<Arc<Crazyflie>>, bool, Option<[f64; 3]>)>,
    ) {
        let entries: Vec<Entry> = drones
            .map(|(cf, airborne, position_m)| Entry {
                cf,
                airborne,
                position_m,
            })
            .collect();
        *self.inner.lock().unwrap_or_else(|p| p.into_inner()) = entries;
    }

    /// The mission ended cleanly: nothing left to guard.
    pub fn clear(&self) {
        self.inner.lock().unwrap_or_else(|p| p.into_inner()).clear();
    }

    /// Number of drones the guard believes are in the air.
    pub fn airborne(&self) -> usize {
        self.inner
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .iter()
            .filter(|e| e.airborne && e.cf.is_some())
            .count()
    }

    /// Bring every guarded drone down: descend over `land_s` at 10 Hz, then stop. Returns
    /// how many drones were landed (the others were only stopped).
    pub async fn land_all(&self, land_s: f64) -> usize {
        let entries = self.inner.lock().unwrap_or_else(|p| p.into_inner()).clone();
        let flying: Vec<(Arc<Crazyflie>, [f64; 3])> = entries
            .iter()
            .filter(|e| e.airborne)
            .filter_map(|e| Some((e.cf.clone()?, e.position_m.unwrap_or([0.0, 0.0, 0.3]))))
            .collect();
        let steps = (land_s.max(0.5) * 10.0).ceil() as usize;
        for k in 0..=steps {
            let f = k as f64 / steps as f64;
            for (cf, p) in &flying {
                let z = (p[2] * (1.0 - f)).max(0.0);
                let _ = cf.commander.setpoint_hover(0.0, 0.0, 0.0, z as f32).await;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        for e in &entries {
            if let Some(cf) = &e.cf {
                let _ = cf.commander.setpoint_stop().await;
                let _ = cf.commander.notify_setpoint_stop(0).await;
            }
        }
        // Give the uplink a moment to flush before the links are dropped.
        tokio::time::sleep(Duration::from_millis(100)).await;
        self.clear();
        flying.len()
    }
}
