//! The "setting origin" step of a drone's bring-up, by its positioning system
//! (`crate::profile::PositioningSystem`):
//!
//! - Flow Deck (the default): write the Kalman origin from the profile's start position,
//!   reset, wait for the variances to settle (`bringup::set_origin`, unchanged).
//! - Lighthouse: the estimate is absolute, in the base stations' frame (the lab's world
//!   frame), so no origin is written. The console checks the deck (`deck.bcLighthouse4`), the
//!   base-station state the firmware reports (`lighthouse.status`, `bsReceive`, `bsActive`,
//!   `bsGeoVal`, `bsCalVal`: `lighthouse_core.c`, `lighthouse_position_est.c`), that enough
//!   base stations are active (`positioning.min_base_stations`), that the estimate is steady,
//!   and that it lies within `positioning.start_tolerance_m` of the profile's start (a drone
//!   on the wrong spot is refused). From then on a small log block watches the state in
//!   flight: a lost fix is reported ([`DroneEvent::PoseLost`]) and the mission lands the
//!   drone after `positioning.lost_land_s`.
//! - Motion capture: wait for the rigid body's first pose, check it against the start, start
//!   forwarding poses ([`super::mocap::forward`]), write the Kalman origin from the pose and
//!   reset (as Crazyswarm does), and wait until the estimate follows the poses.
//!
//! Units: m, rad, s; the world frame of the profile (for Lighthouse and mocap: their frame).

use std::sync::Arc;
use std::time::Duration;

use crazyflie_lib::Crazyflie;
use tokio::sync::mpsc;

use super::bringup::{DroneEvent, next_sample, start_block};
use super::mocap::PoseFeed;
use crate::profile::{DroneConfig, FlightConfig, PositioningConfig, PositioningSystem};
use crate::sim::PositioningDeck;

/// The deck parameter that must read 1 for `system` (`None`: no deck needed — a mocap drone
/// carries markers only). For the connect-time deck check.
pub fn required_deck(system: PositioningSystem) -> Option<&'static str> {
    match system {
        PositioningSystem::Flowdeck => Some("deck.bcFlow2"),
        PositioningSystem::Lighthouse => Some("deck.bcLighthouse4"),
        PositioningSystem::Mocap => None,
    }
}

/// The deck a virtual Crazyflie of a drone with `system` carries.
pub fn sim_deck(system: PositioningSystem) -> PositioningDeck {
    match system {
        PositioningSystem::Flowdeck => PositioningDeck::Flow,
        PositioningSystem::Lighthouse => PositioningDeck::Lighthouse,
        PositioningSystem::Mocap => PositioningDeck::Markers,
    }
}

/// What the bring-ups of a run share about positioning: the profile's settings and the
/// mocap feed (if any drone uses mocap).
#[derive(Clone, Default)]
pub struct PositioningEnv {
    pub config: PositioningConfig,
    pub feed: Option<PoseFeed>,
}

/// Log period of the watch blocks, ms, and the samples of the steadiness window.
const WATCH_PERIOD_MS: u64 = 100;
const WATCH_WINDOW: usize = 10;
/// The estimate counts as steady when each axis varied by less than this over the window, m
/// (a Lighthouse fix is a few mm of noise: the range of 10 samples is ~3σ ≈ 1 cm; a drifting
/// estimate moves more).
const STEADY_SPREAD_M: f64 = 0.03;
/// Mocap: the estimate follows the poses when this close to the latest one, m.
const FOLLOWS_POSE_M: f64 = 0.05;

/// Lighthouse watch block: status, bitfields and the position estimate (21 bytes).
const LIGHTHOUSE_VARIABLES: [&str; 8] = [
    "lighthouse.status",
    "lighthouse.bsReceive",
    "lighthouse.bsActive",
    "lighthouse.bsGeoVal",
    "lighthouse.bsCalVal",
    "stateEstimate.x",
    "stateEstimate.y",
    "stateEstimate.z",
];
const POSITION_VARIABLES: [&str; 3] = ["stateEstimate.x", "stateEstimate.y", "stateEstimate.z"];

/// In flight, the Lighthouse state is watched with a block of its own (3 bytes) every
/// [`LIGHTHOUSE_WATCH_PERIOD_MS`]: fewer than `min_base_stations` active, or
/// `lighthouse.status` below 2, is a lost fix ([`DroneEvent::PoseLost`]).
const LIGHTHOUSE_WATCH_VARIABLES: [&str; 2] = ["lighthouse.status", "lighthouse.bsActive"];
/// Its period, ms (5 packets/s on the radio: `link::budget` counts them).
pub const LIGHTHOUSE_WATCH_PERIOD_MS: u64 = 200;

/// Report the Lighthouse fix lost / back on each change, until the stream ends.
async fn watch_lighthouse(
    index: usize,
    stream: crazyflie_lib::subsystems::log::LogStream,
    min_base_stations: u32,
    events: mpsc::UnboundedSender<DroneEvent>,
) {
    let mut lost = false;
    loop {
        let sample = match next_sample(&stream).await {
            Ok(Some(s)) => s,
            Ok(None) => return,
            Err(_) => continue,
        };
        let get = |n: &str| sample.data.get(n).map_or(f64::NAN, |v| v.to_f64_lossy());
        let status = get("lighthouse.status");
        let active = (get("lighthouse.bsActive") as u16).count_ones();
        let now_lost = !(status >= 2.0 && active >= min_base_stations);
        if now_lost != lost {
            lost = now_lost;
            let text = if lost {
                format!(
                    "Lighthouse fix lost (lighthouse.status = {status}, {active} base station(s) active): the estimate only predicts (drifts)"
                )
            } else {
                format!("Lighthouse fix back ({active} base station(s) active)")
            };
            let sent = if lost {
                events.send(DroneEvent::Warning(index, text))
            } else {
                events.send(DroneEvent::Info(index, text))
            };
            if sent.is_err() || events.send(DroneEvent::PoseLost(index, lost)).is_err() {
                return;
            }
        }
    }
}

/// The outcome of the step: whether the estimator converged (a Flow Deck that did not is
/// reported by the caller, as before) and the tasks it leaves running (the mocap
/// forwarder), aborted if dropped before the caller takes them.
pub struct Positioned {
    pub converged: bool,
    pub tasks: Vec<tokio::task::JoinHandle<()>>,
}

impl Drop for Positioned {
    fn drop(&mut self) {
        for t in &self.tasks {
            t.abort();
        }
    }
}

/// Set up drone `index`'s position estimate by its positioning system (see the module
/// documentation). Every wait is bounded by `flight.origin_timeout_s`.
pub async fn establish(
    index: usize,
    cf: &Arc<Crazyflie>,
    drone: &DroneConfig,
    penv: Option<&PositioningEnv>,
    flight: &FlightConfig,
    events: &mpsc::UnboundedSender<DroneEvent>,
) -> Result<Positioned, String> {
    let timeout = Duration::from_secs_f64(flight.origin_timeout_s);
    let default_env = PositioningEnv::default();
    let penv = penv.unwrap_or(&default_env);
    match drone.positioning {
        PositioningSystem::Flowdeck => {
            let converged = tokio::time::timeout(
                timeout + Duration::from_secs(2),
                super::bringup::set_origin(index, cf, drone, timeout, events),
            )
            .await
            .map_err(|_| {
                "setting the Kalman origin timed out (no answer to parameter writes)".to_string()
            })??;
            Ok(Positioned {
                converged,
                tasks: Vec::new(),
            })
        }
        PositioningSystem::Lighthouse => {
            let text = tokio::time::timeout(
                timeout + Duration::from_secs(2),
                lighthouse(index, cf, drone, &penv.config, timeout, events),
            )
            .await
            .map_err(|_| "checking the Lighthouse state timed out (no answer)".to_string())??;
            let _ = events.send(DroneEvent::Info(index, text));
            let stream = tokio::time::timeout(
                timeout,
                start_block(cf, &LIGHTHOUSE_WATCH_VARIABLES, LIGHTHOUSE_WATCH_PERIOD_MS),
            )
            .await
            .map_err(|_| "starting the Lighthouse watch block timed out (no answer)".to_string())?
            .map_err(|e| format!("cannot start the Lighthouse watch block: {e}"))?;
            let min = penv.config.min_base_stations;
            let tx = events.clone();
            Ok(Positioned {
                converged: true,
                tasks: vec![tokio::spawn(watch_lighthouse(index, stream, min, tx))],
            })
        }
        PositioningSystem::Mocap => {
            let feed = penv
                .feed
                .clone()
                .ok_or("no motion-capture source in this command")?;
            if let Some(e) = feed.error() {
                return Err(e.to_string());
            }
            let mut positioned = Positioned {
                converged: false,
                tasks: Vec::new(),
            };
            let text = tokio::time::timeout(
                timeout + Duration::from_secs(2),
                mocap(
                    index,
                    cf,
                    drone,
                    &penv.config,
                    feed,
                    timeout,
                    events,
                    &mut positioned.tasks,
                ),
            )
            .await
            .map_err(|_| "setting up the mocap estimate timed out (no answer)".to_string())??;
            let _ = events.send(DroneEvent::Info(index, text));
            positioned.converged = true;
            Ok(positioned)
        }
    }
}

/// How far `p` is from `start`, m (3-D).
fn distance(p: [f64; 3], start: [f64; 3]) -> f64 {
    (0..3)
        .map(|i| (p[i] - start[i]).powi(2))
        .sum::<f64>()
        .sqrt()
}

fn far_from_start(drone: &DroneConfig, p: [f64; 3], seen_by: &str, tol_m: f64) -> String {
    let s = drone.start_m;
    format!(
        "{} is {:.2} m from its start position ({seen_by} ({:.2}, {:.2}, {:.2}) m, the profile starts it at ({:.2}, {:.2}, {:.2}) m; positioning.start_tolerance_m = {tol_m} m): place it on its start",
        drone.name,
        distance(p, s),
        p[0],
        p[1],
        p[2],
        s[0],
        s[1],
        s[2]
    )
}

/// Largest (max − min) per axis over the window.
fn spread(window: &[[f64; 3]]) -> f64 {
    (0..3)
        .map(|i| {
            let (lo, hi) = window
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                    (lo.min(p[i]), hi.max(p[i]))
                });
            hi - lo
        })
        .fold(0.0, f64::max)
}

/// What the Lighthouse watch block reported last.
#[derive(Clone, Copy, Debug, Default)]
struct LighthouseState {
    status: u8,
    received: u16,
    active: u16,
    geometry: u16,
    calibration: u16,
    position_m: [f64; 3],
}

impl LighthouseState {
    /// Why it is not ready, in words, or `None`.
    fn problem(&self, min_base_stations: u32) -> Option<String> {
        let bits = format!(
            "bsReceive 0x{:04x}, bsActive 0x{:04x}, bsGeoVal 0x{:04x}, bsCalVal 0x{:04x}",
            self.received, self.active, self.geometry, self.calibration
        );
        match self.status {
            0 => Some(format!(
                "no Lighthouse base station seen (lighthouse.status = 0; {bits}): are the base stations on and in view?"
            )),
            1 => Some(format!(
                "base stations received but geometry or calibration missing (lighthouse.status = 1; {bits}): run the base-station geometry estimation"
            )),
            _ if self.active.count_ones() < min_base_stations => Some(format!(
                "{} base station(s) active, the profile needs {min_base_stations} (positioning.min_base_stations; {bits})",
                self.active.count_ones()
            )),
            _ => None,
        }
    }
}

async fn lighthouse(
    index: usize,
    cf: &Crazyflie,
    drone: &DroneConfig,
    cfg: &PositioningConfig,
    timeout: Duration,
    events: &mpsc::UnboundedSender<DroneEvent>,
) -> Result<String, String> {
    let _ = events.send(DroneEvent::Stage(index, "checking Lighthouse".into()));
    match cf.param.get_lossy("deck.bcLighthouse4").await {
        Ok(v) if v >= 1.0 => {}
        Ok(_) => {
            return Err(
                "no Lighthouse deck detected (deck.bcLighthouse4 = 0): this drone cannot use positioning = \"lighthouse\""
                    .into(),
            );
        }
        Err(_) => {
            return Err(
                "firmware has no deck.bcLighthouse4 parameter: no Lighthouse support".into(),
            );
        }
    }
    let stream = start_block(cf, &LIGHTHOUSE_VARIABLES, WATCH_PERIOD_MS)
        .await
        .map_err(|e| format!("cannot start the Lighthouse log block: {e}"))?;
    let mut last = LighthouseState::default();
    let mut window: Vec<[f64; 3]> = Vec::new();
    let watch = async {
        loop {
            let sample = match next_sample(&stream).await {
                Ok(Some(s)) => s,
                Ok(None) => return Err(crazyflie_lib::Error::Disconnected.to_string()),
                Err(_) => continue,
            };
            let get = |n: &str| sample.data.get(n).map_or(f64::NAN, |v| v.to_f64_lossy());
            last = LighthouseState {
                status: get("lighthouse.status") as u8,
                received: get("lighthouse.bsReceive") as u16,
                active: get("lighthouse.bsActive") as u16,
                geometry: get("lighthouse.bsGeoVal") as u16,
                calibration: get("lighthouse.bsCalVal") as u16,
                position_m: POSITION_VARIABLES.map(get),
            };
            if last.problem(cfg.min_base_stations).is_some() {
                window.clear();
                continue;
            }
            window.push(last.position_m);
            if window.len() > WATCH_WINDOW {
                window.remove(0);
            }
            let s = spread(&window);
            let _ = events.send(DroneEvent::Converging(index, s));
            if window.len() == WATCH_WINDOW && s < STEADY_SPREAD_M {
                return Ok(last);
            }
        }
    };
    let result = tokio::time::timeout(timeout, watch).await;
    let _ = stream.stop().await;
    let state = match result {
        Ok(r) => r?,
        Err(_) => {
            return Err(match last.problem(cfg.min_base_stations) {
                Some(p) => format!("{p} ({:.1} s)", timeout.as_secs_f64()),
                None => format!(
                    "the Lighthouse estimate did not settle within {:.1} s (moves more than {STEADY_SPREAD_M} m in {:.1} s)",
                    timeout.as_secs_f64(),
                    WATCH_WINDOW as f64 * WATCH_PERIOD_MS as f64 / 1000.0
                ),
            });
        }
    };
    let p = state.position_m;
    if distance(p, drone.start_m) > cfg.start_tolerance_m {
        return Err(far_from_start(
            drone,
            p,
            "its Lighthouse estimate is",
            cfg.start_tolerance_m,
        ));
    }
    Ok(format!(
        "Lighthouse: {} base station(s) active (bsActive 0x{:04x}), no origin written (absolute frame); estimate ({:.2}, {:.2}, {:.2}) m, {:.3} m from the start",
        state.active.count_ones(),
        state.active,
        p[0],
        p[1],
        p[2],
        distance(p, drone.start_m)
    ))
}

#[allow(clippy::too_many_arguments)]
async fn mocap(
    index: usize,
    cf: &Arc<Crazyflie>,
    drone: &DroneConfig,
    cfg: &PositioningConfig,
    feed: PoseFeed,
    timeout: Duration,
    events: &mpsc::UnboundedSender<DroneEvent>,
    tasks: &mut Vec<tokio::task::JoinHandle<()>>,
) -> Result<String, String> {
    let body = drone.rigid_body.clone();
    let _ = events.send(DroneEvent::Stage(
        index,
        format!("waiting for mocap `{body}`"),
    ));
    let first = tokio::time::timeout(timeout, async {
        loop {
            if let Some(p) = feed.fresh(&body) {
                return p;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await
    .map_err(|_| {
        format!(
            "no mocap pose of rigid body `{body}` within {:.1} s (is it tracked, and named `{body}` in the stream?)",
            timeout.as_secs_f64()
        )
    })?;
    if distance(first.position_m, drone.start_m) > cfg.start_tolerance_m {
        return Err(far_from_start(
            drone,
            first.position_m,
            "the mocap sees it at",
            cfg.start_tolerance_m,
        ));
    }
    tasks.push(tokio::spawn(super::mocap::forward(
        index,
        cf.clone(),
        feed.clone(),
        body.clone(),
        events.clone(),
    )));
    // The estimator starts from the pose (Crazyswarm writes the initial position the same way).
    let yaw = first.quat_xyzw.map_or(drone.start_yaw_rad, |[x, y, z, w]| {
        nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z))
            .euler_angles()
            .2
    });
    let [x, y, z] = first.position_m;
    for (name, value) in [
        ("kalman.initialX", x),
        ("kalman.initialY", y),
        ("kalman.initialZ", z),
        ("kalman.initialYaw", yaw),
        ("kalman.resetEstimation", 1.0),
    ] {
        cf.param
            .set_lossy(name, value)
            .await
            .map_err(|e| format!("cannot set {name}: {e}"))?;
    }
    tokio::time::sleep(Duration::from_millis(100)).await;
    cf.param
        .set_lossy("kalman.resetEstimation", 0.0)
        .await
        .map_err(|e| format!("cannot set kalman.resetEstimation: {e}"))?;

    let stream = start_block(cf, &POSITION_VARIABLES, WATCH_PERIOD_MS)
        .await
        .map_err(|e| format!("cannot start the position log block: {e}"))?;
    let mut window: Vec<[f64; 3]> = Vec::new();
    let mut gap = f64::NAN;
    let watch = async {
        loop {
            let sample = match next_sample(&stream).await {
                Ok(Some(s)) => s,
                Ok(None) => return Err(crazyflie_lib::Error::Disconnected.to_string()),
                Err(_) => continue,
            };
            let p = POSITION_VARIABLES
                .map(|n| sample.data.get(n).map_or(f64::NAN, |v| v.to_f64_lossy()));
            let Some(pose) = feed.fresh(&body) else {
                window.clear();
                continue;
            };
            gap = distance(p, pose.position_m);
            window.push(p);
            if window.len() > WATCH_WINDOW {
                window.remove(0);
            }
            let s = spread(&window);
            let _ = events.send(DroneEvent::Converging(index, s.max(gap)));
            if window.len() == WATCH_WINDOW && s < STEADY_SPREAD_M && gap < FOLLOWS_POSE_M {
                return Ok(p);
            }
        }
    };
    let result = tokio::time::timeout(timeout, watch).await;
    let _ = stream.stop().await;
    let p = match result {
        Ok(r) => r?,
        Err(_) => {
            return Err(match feed.fresh(&body) {
                None => format!("the mocap poses of `{body}` stopped while the estimator settled"),
                Some(_) => format!(
                    "the estimate did not follow the mocap poses within {:.1} s ({gap:.3} m from the latest pose)",
                    timeout.as_secs_f64()
                ),
            });
        }
    };
    Ok(format!(
        "mocap: forwarding `{body}` at {} Hz ({}); Kalman origin from the first pose; estimate ({:.2}, {:.2}, {:.2}) m, {gap:.3} m from the pose",
        feed.config().rate_hz,
        match feed.config().send {
            crate::profile::MocapSend::Pose => "external pose",
            crate::profile::MocapSend::Position => "external position",
        },
        p[0],
        p[1],
        p[2]
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decks_by_system() {
        assert_eq!(
            required_deck(PositioningSystem::Flowdeck),
            Some("deck.bcFlow2")
        );
        assert_eq!(
            required_deck(PositioningSystem::Lighthouse),
            Some("deck.bcLighthouse4")
        );
        assert_eq!(required_deck(PositioningSystem::Mocap), None);
        assert_eq!(sim_deck(PositioningSystem::Mocap), PositioningDeck::Markers);
    }

    #[test]
    fn lighthouse_problems_in_words() {
        let mut s = LighthouseState::default();
        assert!(
            s.problem(2)
                .unwrap()
                .contains("no Lighthouse base station seen")
        );
        s.status = 1;
        s.received = 3;
        assert!(
            s.problem(2)
                .unwrap()
                .contains("geometry or calibration missing")
        );
        s.status = 2;
        s.active = 1;
        assert!(s.problem(2).unwrap().contains("1 base station(s) active"));
        s.active = 3;
        assert!(s.problem(2).is_none());
    }
}
