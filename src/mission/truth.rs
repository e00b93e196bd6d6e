//! The virtual drones' true states, for the flight log and the end-of-flight report: every
//! control tick the mission samples each `sim://` drone's truth (simulator, read-only) into
//! `/<drone>/truth`, and keeps per drone whether it ended on the floor with its motors off
//! and how fast it touched down (the vertical speed of the last airborne sample before it
//! came to rest, m/s). Real drones have no truth; they are simply absent here.
//!
//! Units: m, m/s, world frame.

use crate::record::Record;
use crate::record::foxglove::{Time, Vector3};
use crate::record::types::TruthSample;
use crate::sim::TruthState;

use super::simfleet::SimFleet;

/// One drone's true end of flight.
#[derive(Clone, Debug, PartialEq)]
pub struct TruthEnd {
    pub name: String,
    pub position_m: [f64; 3],
    pub on_ground: bool,
    pub motors_off: bool,
    pub supervisor: String,
    /// Largest touchdown vertical speed over the flight, m/s (None: never touched down from
    /// the air).
    pub touchdown_mps: Option<f64>,
}

impl std::fmt::Display for TruthEnd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}: true z {:.3} m, {}, motors {}, supervisor {}, touchdown {}",
            self.name,
            self.position_m[2],
            if self.on_ground {
                "on the floor"
            } else {
                "IN THE AIR"
            },
            if self.motors_off { "off" } else { "ON" },
            self.supervisor,
            self.touchdown_mps
                .map_or("-".into(), |v| format!("{v:.2} m/s")),
        )
    }
}

struct Tracked {
    name: String,
    last: Option<TruthState>,
    touchdown_mps: Option<f64>,
}

/// See the module docs.
pub struct TruthWatch {
    sim: SimFleet,
    drones: Vec<Tracked>,
}

impl TruthWatch {
    /// Watch the virtual drones called `names` (those `sim` knows).
    pub fn new(sim: SimFleet, names: impl Iterator<Item = String>) -> Self {
        let drones = names
            .filter(|n| sim.handle(n).is_some())
            .map(|name| Tracked {
                name,
                last: None,
                touchdown_mps: None,
            })
            .collect();
        Self { sim, drones }
    }

    pub fn is_empty(&self) -> bool {
        self.drones.is_empty()
    }

    /// Sample every drone now; returns the `/truth` records to log at `t_ns`.
    pub fn sample(&mut self, t_ns: u64) -> Vec<Record> {
        let mut out = Vec::with_capacity(self.drones.len());
        for d in &mut self.drones {
            let Some(t) = self.sim.truth(&d.name) else {
                continue;
            };
            if let Some(prev) = &d.last
                && !prev.on_ground
                && t.on_ground
            {
                let v = prev.velocity_mps[2].abs().max(t.velocity_mps[2].abs());
                d.touchdown_mps = Some(d.touchdown_mps.map_or(v, |w: f64| w.max(v)));
            }
            out.push(Record::Truth {
                drone: d.name.clone(),
                msg: TruthSample {
                    timestamp: Time::from_ns(t_ns),
                    position_m: Vector3::from_array(t.position_m),
                    velocity_mps: Vector3::from_array(t.velocity_mps),
                    on_ground: t.on_ground,
                    motors_off: t.motor_cmd == [0; 4],
                    motor_cmd: t.motor_cmd,
                    supervisor_state: format!("{:?}", t.supervisor),
                },
            });
            d.last = Some(t);
        }
        out
    }

    /// The last true state sampled of drone `name` (`None`: not a watched virtual drone, or
    /// not sampled yet).
    pub fn latest(&self, name: &str) -> Option<&TruthState> {
        self.drones
            .iter()
            .find(|d| d.name == name)
            .and_then(|d| d.last.as_ref())
    }

    /// True if every watched drone is at rest on the floor with its motors off.
    pub fn all_down(&self) -> bool {
        self.drones.iter().all(|d| {
            d.last
                .as_ref()
                .is_some_and(|t| t.on_ground && t.motor_cmd == [0; 4])
        })
    }

    /// Each drone's last sample.
    pub fn ends(&self) -> Vec<TruthEnd> {
        self.drones
            .iter()
            .filter_map(|d| {
                let t = d.last.as_ref()?;
                Some(TruthEnd {
                    name: d.name.clone(),
                    position_m: t.position_m,
                    on_ground: t.on_ground,
                    motors_off: t.motor_cmd == [0; 4],
                    supervisor: format!("{:?}", t.supervisor),
                    touchdown_mps: d.touchdown_mps,
                })
            })
            .collect()
    }
}
