//! Motion-capture poses: where they come from ([`PoseFeed`], a board of the latest pose of
//! each rigid body, filled by a pluggable source) and how the console forwards them to a
//! drone ([`forward`]: the CRTP localization port's external pose or external position
//! packets through `crazyflie_lib`, at `positioning.mocap.rate_hz`).
//!
//! Sources (`[positioning.mocap] source`):
//! - `virtual`: the virtual drones' true poses, sampled at the forwarding rate with white
//!   noise (`noise_m`, `noise_rad`) — a simulated mocap. The estimate still reaches the drone
//!   only through the packets crazyflie-lib sends, as with a real system.
//! - `udp`: JSON datagrams on `listen`, one object per datagram:
//!   `{"bodies": [{"name": "cf1", "position_m": [x, y, z], "quat_xyzw": [qx, qy, qz, qw]}]}`
//!   (metres, the mocap's frame = the world frame, z up; `quat_xyzw` optional: without it
//!   only the position is forwarded). A bridge from NatNet (OptiTrack), VRPN (Vicon, Qualisys)
//!   or Zenoh writes these; see the README.
//!
//! A pose older than `stale_ms` is not forwarded (the firmware's Kalman then only predicts
//! and the estimate drifts); the drone's task says so once, and again when poses return
//! ([`DroneEvent::PoseLost`]); a drone in flight without poses for `positioning.lost_land_s` is landed by
//! the mission (`flying.rs`).
//! Units: m, rad, s; quaternions (x, y, z, w), body → world.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use crazyflie_lib::Crazyflie;
use serde::Deserialize;
use tokio::sync::mpsc;
use tokio::time::Instant;

use super::bringup::DroneEvent;
use super::simfleet::SimFleet;
use crate::profile::{LinkUri, MocapConfig, MocapSend, MocapSource, PositioningSystem, Profile};

/// One pose of a rigid body, as the source gave it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyPose {
    pub position_m: [f64; 3],
    /// Attitude (x, y, z, w), if the source gives one.
    pub quat_xyzw: Option<[f64; 4]>,
    /// When the console received it (tokio time).
    pub received: Instant,
}

/// A forwarded pose, for the flight log (`/<drone>/mocap`).
#[derive(Clone, Debug, PartialEq)]
pub struct ForwardedPose {
    pub rigid_body: String,
    pub position_m: [f64; 3],
    pub quat_xyzw: Option<[f64; 4]>,
    /// Age of the pose when it was sent, s.
    pub age_s: f64,
}

/// The latest pose of every rigid body, filled by the source's task(s). Cloning shares it;
/// the source tasks end when the last clone is dropped.
#[derive(Clone)]
pub struct PoseFeed {
    board: Arc<Mutex<HashMap<String, BodyPose>>>,
    cfg: MocapConfig,
    /// Why the source could not start (the mocap drones fail with it), if it could not.
    error: Option<String>,
    /// The UDP source's bound address.
    local_addr: Option<std::net::SocketAddr>,
    _tasks: Arc<Tasks>,
}

struct Tasks(Vec<tokio::task::JoinHandle<()>>);

impl Drop for Tasks {
    fn drop(&mut self) {
        for t in &self.0 {
            t.abort();
        }
    }
}

/// One UDP datagram of the `udp` source.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Datagram {
    bodies: Vec<DatagramBody>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DatagramBody {
    name: String,
    position_m: [f64; 3],
    #[serde(default)]
    quat_xyzw: Option<[f64; 4]>,
}

/// One body of a datagram: (rigid body, position m, attitude (x, y, z, w) if given).
pub type DatagramPose = (String, [f64; 3], Option<[f64; 4]>);

/// Parse one datagram into its bodies' poses; non-finite values and a zero quaternion are
/// errors (a source's bug must not reach a drone).
pub fn parse_datagram(data: &[u8]) -> Result<Vec<DatagramPose>, String> {
    let d: Datagram = serde_json::from_slice(data).map_err(|e| e.to_string())?;
    d.bodies
        .into_iter()
        .map(|b| {
            if b.position_m.iter().any(|v| !v.is_finite()) {
                return Err(format!("{}: position is not finite", b.name));
            }
            let quat = match b.quat_xyzw {
                Some(q) => {
                    let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
                    if !n.is_finite() || n < 1e-6 {
                        return Err(format!("{}: quaternion {q:?} is not a rotation", b.name));
                    }
                    Some(q.map(|c| c / n))
                }
                None => None,
            };
            Ok((b.name, b.position_m, quat))
        })
        .collect()
}

impl PoseFeed {
    /// A feed with no source (tests and tools publish into it).
    pub fn manual(cfg: MocapConfig) -> Self {
        Self {
            board: Default::default(),
            cfg,
            error: None,
            local_addr: None,
            _tasks: Arc::new(Tasks(Vec::new())),
        }
    }

    /// Start the profile's mocap source, if any drone uses mocap (`None` otherwise). A source
    /// that cannot start gives a feed carrying the reason. Must run inside a tokio runtime.
    pub async fn start(profile: &Profile, sim: &SimFleet) -> Option<Self> {
        let mocap: Vec<_> = profile
            .drones
            .iter()
            .filter(|d| d.positioning == PositioningSystem::Mocap)
            .collect();
        if mocap.is_empty() {
            return None;
        }
        let cfg = profile.positioning.mocap.clone();
        let mut feed = Self::manual(cfg.clone());
        let task = match cfg.source {
            MocapSource::Virtual => {
                let bodies: Vec<VirtualBody> = mocap
                    .iter()
                    .filter_map(|d| match &d.uri {
                        LinkUri::Sim { name, .. } => Some(VirtualBody {
                            body: d.rigid_body.clone(),
                            drone: name.clone(),
                            lost_at_s: d
                                .faults
                                .as_ref()
                                .unwrap_or(&profile.sim.default_faults)
                                .mocap_lost_at_s,
                        }),
                        _ => None,
                    })
                    .collect();
                let f = feed.clone_board();
                let sim = sim.clone();
                let seed = profile.sim.seed;
                tokio::spawn(virtual_source(f, sim, bodies, cfg, seed))
            }
            MocapSource::Udp => {
                let addr = cfg.listen.clone().unwrap_or_default();
                match tokio::net::UdpSocket::bind(&addr).await {
                    Ok(socket) => {
                        feed.local_addr = socket.local_addr().ok();
                        tokio::spawn(udp_source(feed.clone_board(), socket))
                    }
                    Err(e) => {
                        feed.error = Some(format!("cannot listen for mocap poses on {addr}: {e}"));
                        return Some(feed);
                    }
                }
            }
        };
        feed._tasks = Arc::new(Tasks(vec![task]));
        Some(feed)
    }

    fn clone_board(&self) -> Arc<Mutex<HashMap<String, BodyPose>>> {
        self.board.clone()
    }

    /// The settings it runs with.
    pub fn config(&self) -> &MocapConfig {
        &self.cfg
    }

    /// The address the UDP source listens on (`None` for other sources).
    pub fn local_addr(&self) -> Option<std::net::SocketAddr> {
        self.local_addr
    }

    /// Why the source is not running, if it is not.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// Record a pose of `body` received now.
    pub fn publish(&self, body: &str, position_m: [f64; 3], quat_xyzw: Option<[f64; 4]>) {
        publish(&self.board, body, position_m, quat_xyzw);
    }

    /// The latest pose of `body`, if it is younger than `stale_ms`.
    pub fn fresh(&self, body: &str) -> Option<BodyPose> {
        let stale = Duration::from_millis(u64::from(self.cfg.stale_ms));
        self.board
            .lock()
            .ok()?
            .get(body)
            .copied()
            .filter(|p| p.received.elapsed() <= stale)
    }
}

fn publish(
    board: &Mutex<HashMap<String, BodyPose>>,
    body: &str,
    position_m: [f64; 3],
    quat_xyzw: Option<[f64; 4]>,
) {
    if let Ok(mut b) = board.lock() {
        b.insert(
            body.to_string(),
            BodyPose {
                position_m,
                quat_xyzw,
                received: Instant::now(),
            },
        );
    }
}

/// A rigid body the virtual mocap tracks: its virtual drone, and when it loses sight of it
/// (fault `mocap_lost_at_s`, s since that drone's boot).
struct VirtualBody {
    body: String,
    drone: String,
    lost_at_s: Option<f64>,
}

/// The virtual mocap: each rigid body's virtual drone's true pose with white noise, at the
/// forwarding rate.
async fn virtual_source(
    board: Arc<Mutex<HashMap<String, BodyPose>>>,
    sim: SimFleet,
    bodies: Vec<VirtualBody>,
    cfg: MocapConfig,
    seed: u64,
) {
    let mut rngs: Vec<_> = bodies
        .iter()
        .map(|b| crate::sim::rng::SimRng::new(seed, &b.drone, "mocap"))
        .collect();
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / cfg.rate_hz));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        tick.tick().await;
        for (b, rng) in bodies.iter().zip(&mut rngs) {
            let (body, name) = (&b.body, &b.drone);
            let Some(t) = sim.truth(name) else { continue };
            if !t.link_up {
                continue; // a cut drone's mocap still sees it, but nobody reaches it
            }
            if b.lost_at_s.is_some_and(|at| t.time_ns as f64 * 1e-9 >= at) {
                continue; // occluded: the mocap publishes nothing of it
            }
            let p = t.position_m.map(|v| v + rng.normal(cfg.noise_m));
            let rpy = t.rpy_rad.map(|a| a + rng.normal(cfg.noise_rad));
            let q = nalgebra::UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]);
            publish(&board, body, p, Some([q.i, q.j, q.k, q.w]));
        }
    }
}

/// The UDP source: every valid datagram updates its bodies; an invalid one is skipped.
async fn udp_source(board: Arc<Mutex<HashMap<String, BodyPose>>>, socket: tokio::net::UdpSocket) {
    let mut buf = vec![0u8; 65_536];
    loop {
        let Ok((n, _)) = socket.recv_from(&mut buf).await else {
            continue;
        };
        if let Ok(bodies) = parse_datagram(&buf[..n]) {
            for (name, p, q) in bodies {
                publish(&board, &name, p, q);
            }
        }
    }
}

/// Forward `body`'s poses from `feed` to drone `index` at the feed's rate until the link or
/// the receiver is gone, reporting each forwarded pose as [`DroneEvent::Mocap`] and a pose
/// going stale (or coming back) as a warning (info).
pub async fn forward(
    index: usize,
    cf: Arc<Crazyflie>,
    feed: PoseFeed,
    body: String,
    events: mpsc::UnboundedSender<DroneEvent>,
) {
    let cfg = feed.config().clone();
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / cfg.rate_hz));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut stale = false;
    loop {
        tick.tick().await;
        let Some(pose) = feed.fresh(&body) else {
            if !stale {
                stale = true;
                if events.send(DroneEvent::PoseLost(index, true)).is_err() {
                    return;
                }
                let msg = format!(
                    "no mocap pose of rigid body `{body}` for {} ms: not forwarding; the drone's estimate only predicts (drifts)",
                    cfg.stale_ms
                );
                if events.send(DroneEvent::Warning(index, msg)).is_err() {
                    return;
                }
            }
            continue;
        };
        if stale {
            stale = false;
            if events.send(DroneEvent::PoseLost(index, false)).is_err() {
                return;
            }
            let msg = format!("mocap poses of `{body}` are back: forwarding");
            if events.send(DroneEvent::Info(index, msg)).is_err() {
                return;
            }
        }
        let p = pose.position_m.map(|v| v as f32);
        let sent = match (cfg.send, pose.quat_xyzw) {
            (MocapSend::Pose, Some(q)) => {
                cf.localization
                    .external_pose
                    .send_external_pose(p, q.map(|v| v as f32))
                    .await
            }
            _ => {
                cf.localization
                    .external_pose
                    .send_external_position(p)
                    .await
            }
        };
        if sent.is_err() {
            return; // the link is gone
        }
        let fwd = ForwardedPose {
            rigid_body: body.clone(),
            position_m: pose.position_m,
            quat_xyzw: match cfg.send {
                MocapSend::Pose => pose.quat_xyzw,
                MocapSend::Position => None,
            },
            age_s: pose.received.elapsed().as_secs_f64(),
        };
        if events.send(DroneEvent::Mocap(index, fwd)).is_err() {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn datagrams_parse_and_bad_ones_are_refused() {
        let ok =
            br#"{"bodies": [{"name": "cf1", "position_m": [1, 2, 0.5], "quat_xyzw": [0, 0, 0, 2]},
                                 {"name": "cf2", "position_m": [0, 0, 0]}]}"#;
        let b = parse_datagram(ok).unwrap();
        assert_eq!(b.len(), 2);
        assert_eq!(b[0].0, "cf1");
        assert_eq!(b[0].2, Some([0.0, 0.0, 0.0, 1.0]), "normalised");
        assert_eq!(b[1].2, None);
        assert!(parse_datagram(br#"{"bodies": [{"name": "a", "position_m": [0, 0]}]}"#).is_err());
        assert!(
            parse_datagram(br#"{"bodies": [{"name": "a", "position_m": [0, 0, 0], "quat_xyzw": [0, 0, 0, 0]}]}"#)
                .is_err()
        );
        assert!(parse_datagram(br#"{"bodies": [], "extra": 1}"#).is_err());
    }

    #[tokio::test(start_paused = true)]
    async fn a_pose_goes_stale() {
        let feed = PoseFeed::manual(MocapConfig::default());
        feed.publish("cf1", [0.0, 0.0, 0.0], None);
        assert!(feed.fresh("cf1").is_some());
        assert!(feed.fresh("cf2").is_none());
        tokio::time::sleep(Duration::from_millis(300)).await;
        assert!(feed.fresh("cf1").is_none(), "older than stale_ms = 250");
    }
}
