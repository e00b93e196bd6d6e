//! Builders for the visual topics, from plain inputs: `/scene` ([`update`]), `/tf`
//! ([`transforms`]), `/<drone>/plan` ([`plan`]) and `/separation` ([`separation`]).
//!
//! Frames: everything is in the world frame named by the caller (normally `world`); `/tf`
//! gives world → `<drone>` for each drone. Units: metres and radians. Drones are drawn as
//! spheres of diameter Δ (two spheres touch exactly when the drones are Δ apart).

use super::foxglove::{
    Color, CubePrimitive, FrameTransform, FrameTransforms, LinePrimitive, LineType, Point3, Pose,
    PosesInFrame, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, TextPrimitive, Time,
    Vector3,
};
use super::types::{DroneState, PairDistance, Separation};
use crate::time::Nanos;

/// One drone as the scene shows it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SceneDrone {
    pub name: String,
    pub position_m: [f64; 3],
    /// Current target, drawn as a small cube.
    pub target_m: Option<[f64; 3]>,
    /// Planned horizon, drawn as a line strip (empty: none).
    pub plan_m: Vec<[f64; 3]>,
}

/// Everything [`update`] needs for one `/scene` message.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneInput {
    pub t_ns: Nanos,
    /// Frame the positions are in (default `world`).
    pub frame_id: String,
    /// Minimum safe distance Δ, m: the diameter of each drone's safety sphere.
    pub delta_m: f64,
    /// Pairs closer than Δ + this margin get a separation line, m.
    pub alarm_margin_m: f64,
    pub drones: Vec<SceneDrone>,
}

impl Default for SceneInput {
    fn default() -> Self {
        Self {
            t_ns: 0,
            frame_id: "world".into(),
            delta_m: 0.3,
            alarm_margin_m: 0.05,
            drones: Vec::new(),
        }
    }
}

/// Distinct drone colours (cycled).
const PALETTE: [(f64, f64, f64); 8] = [
    (0.12, 0.47, 0.71),
    (1.00, 0.50, 0.05),
    (0.17, 0.63, 0.17),
    (0.58, 0.40, 0.74),
    (0.55, 0.34, 0.29),
    (0.89, 0.47, 0.76),
    (0.50, 0.50, 0.50),
    (0.09, 0.75, 0.81),
];
const RED: Color = Color::rgba(0.9, 0.1, 0.1, 0.9);
const AMBER: Color = Color::rgba(1.0, 0.7, 0.0, 0.9);

fn drone_color(i: usize, a: f64) -> Color {
    let (r, g, b) = PALETTE[i % PALETTE.len()];
    Color::rgba(r, g, b, a)
}

fn entity(t: Time, frame: &str, id: String) -> SceneEntity {
    SceneEntity {
        timestamp: t,
        frame_id: frame.to_string(),
        id,
        ..Default::default()
    }
}

/// The `/scene` update for this instant. Entities: `drone/<name>` (safety sphere + label),
/// `target/<name>`, `plan/<name>` and `separation` (lines between pairs closer than
/// Δ + margin: red below Δ, amber within the margin). Every entity is re-sent each time, so
/// an empty plan or a cleared target replaces the old one.
pub fn update(input: &SceneInput) -> SceneUpdate {
    let t = Time::from_ns(input.t_ns);
    let frame = input.frame_id.as_str();
    let d = input.delta_m.max(0.0);
    let mut entities = Vec::with_capacity(3 * input.drones.len() + 1);
    let sep = separation(
        input.t_ns,
        input
            .drones
            .iter()
            .map(|dr| (dr.name.as_str(), dr.position_m)),
        input.delta_m,
        input.alarm_margin_m,
    );
    let close: Vec<&PairDistance> = sep
        .pairs
        .iter()
        .filter(|p| p.distance_m < input.delta_m + input.alarm_margin_m)
        .collect();
    for (i, dr) in input.drones.iter().enumerate() {
        let in_alarm = close.iter().any(|p| p.a == dr.name || p.b == dr.name);
        let mut e = entity(t, frame, format!("drone/{}", dr.name));
        e.spheres.push(SpherePrimitive {
            pose: Pose::at(dr.position_m),
            size: Vector3::new(d, d, d),
            color: if in_alarm {
                Color { a: 0.45, ..RED }
            } else {
                drone_color(i, 0.35)
            },
        });
        let [x, y, z] = dr.position_m;
        e.texts.push(TextPrimitive {
            pose: Pose::at([x, y, z + d / 2.0 + 0.05]),
            billboard: true,
            font_size: 14.0,
            scale_invariant: true,
            color: Color::rgba(1.0, 1.0, 1.0, 1.0),
            text: dr.name.clone(),
        });
        entities.push(e);

        let mut e = entity(t, frame, format!("target/{}", dr.name));
        if let Some(p) = dr.target_m {
            e.cubes.push(CubePrimitive {
                pose: Pose::at(p),
                size: Vector3::new(0.05, 0.05, 0.05),
                color: drone_color(i, 0.9),
            });
        }
        entities.push(e);

        let mut e = entity(t, frame, format!("plan/{}", dr.name));
        if !dr.plan_m.is_empty() {
            e.lines.push(LinePrimitive {
                line_type: LineType::LineStrip,
                pose: Pose::default(),
                thickness: 2.0,
                scale_invariant: true,
                points: dr.plan_m.iter().map(|p| Point3::from_array(*p)).collect(),
                color: drone_color(i, 0.9),
                ..Default::default()
            });
        }
        entities.push(e);
    }
    let pos = |name: &str| {
        input
            .drones
            .iter()
            .find(|d| d.name == name)
            .map(|d| Point3::from_array(d.position_m))
    };
    let mut e = entity(t, frame, "separation".into());
    let mut line = LinePrimitive {
        line_type: LineType::LineList,
        pose: Pose::default(),
        thickness: 3.0,
        scale_invariant: true,
        color: AMBER,
        ..Default::default()
    };
    for p in &close {
        if let (Some(a), Some(b)) = (pos(&p.a), pos(&p.b)) {
            let c = if p.distance_m < input.delta_m {
                RED
            } else {
                AMBER
            };
            line.points.extend([a, b]);
            line.colors.extend([c, c]);
        }
    }
    if !line.points.is_empty() {
        e.lines.push(line);
    }
    entities.push(e);
    SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
}

/// `/tf`: world (`parent`) → each drone's body frame, from its state estimate.
pub fn transforms<'a>(
    t_ns: Nanos,
    parent: &str,
    drones: impl IntoIterator<Item = (&'a str, &'a DroneState)>,
) -> FrameTransforms {
    let t = Time::from_ns(t_ns);
    FrameTransforms {
        transforms: drones
            .into_iter()
            .map(|(name, s)| FrameTransform {
                timestamp: t,
                parent_frame_id: parent.to_string(),
                child_frame_id: name.to_string(),
                translation: s.position_m,
                rotation: Quaternion::from_rpy(s.roll_rad, s.pitch_rad, s.yaw_rad),
            })
            .collect(),
    }
}

/// `/<drone>/plan`: a planned horizon (positions, m) as poses with identity orientation.
pub fn plan(t_ns: Nanos, frame_id: &str, points_m: &[[f64; 3]]) -> PosesInFrame {
    PosesInFrame {
        timestamp: Time::from_ns(t_ns),
        frame_id: frame_id.to_string(),
        poses: points_m.iter().map(|p| Pose::at(*p)).collect(),
    }
}

/// `/separation`: every pairwise distance (pairs in input order, a before b), the minimum
/// and its pair, and whether it is below Δ + `alarm_margin_m`.
pub fn separation<'a>(
    t_ns: Nanos,
    drones: impl IntoIterator<Item = (&'a str, [f64; 3])>,
    delta_m: f64,
    alarm_margin_m: f64,
) -> Separation {
    let drones: Vec<(&str, Vector3)> = drones
        .into_iter()
        .map(|(n, p)| (n, Vector3::from_array(p)))
        .collect();
    let mut pairs = Vec::with_capacity(drones.len() * drones.len().saturating_sub(1) / 2);
    for (i, (a, pa)) in drones.iter().enumerate() {
        for (b, pb) in &drones[i + 1..] {
            pairs.push(PairDistance {
                a: a.to_string(),
                b: b.to_string(),
                distance_m: pa.distance(pb),
            });
        }
    }
    let min = pairs
        .iter()
        .filter(|p| p.distance_m.is_finite())
        .min_by(|x, y| x.distance_m.total_cmp(&y.distance_m));
    let (min_distance_m, min_a, min_b) = match min {
        Some(p) => (Some(p.distance_m), p.a.clone(), p.b.clone()),
        None => (None, String::new(), String::new()),
    };
    Separation {
        timestamp: Time::from_ns(t_ns),
        min_distance_m,
        min_a,
        min_b,
        delta_m,
        alarm_margin_m,
        clearance_m: min_distance_m.map(|m| m - delta_m),
        alarm: min_distance_m.is_some_and(|m| m < delta_m + alarm_margin_m),
        pairs,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn three() -> SceneInput {
        let dr = |name: &str, p: [f64; 3]| SceneDrone {
            name: name.into(),
            position_m: p,
            target_m: Some([p[0], p[1], 1.0]),
            plan_m: vec![p, [p[0] + 0.1, p[1], p[2]]],
        };
        SceneInput {
            t_ns: 2_000_000_000,
            delta_m: 0.3,
            alarm_margin_m: 0.05,
            drones: vec![
                dr("cf1", [0.0, 0.0, 1.0]),
                dr("cf2", [0.25, 0.0, 1.0]),
                dr("cf3", [2.0, 0.0, 1.0]),
            ],
            ..Default::default()
        }
    }

    #[test]
    fn separation_lists_every_pair_and_finds_the_minimum() {
        let s = separation(
            0,
            [
                ("a", [0.0, 0.0, 0.0]),
                ("b", [3.0, 4.0, 0.0]),
                ("c", [0.0, 1.0, 0.0]),
            ],
            0.3,
            0.1,
        );
        assert_eq!(s.pairs.len(), 3);
        assert_eq!(s.min_distance_m, Some(1.0));
        assert_eq!((s.min_a.as_str(), s.min_b.as_str()), ("a", "c"));
        assert!((s.clearance_m.unwrap() - 0.7).abs() < 1e-12);
        assert!(!s.alarm);
        let one = separation(0, [("a", [0.0; 3])], 0.3, 0.1);
        assert!(one.pairs.is_empty() && one.min_distance_m.is_none() && !one.alarm);
    }

    #[test]
    fn scene_draws_safety_spheres_of_diameter_delta_and_flags_close_pairs() {
        let u = update(&three());
        let ids: Vec<&str> = u.entities.iter().map(|e| e.id.as_str()).collect();
        assert!(ids.contains(&"drone/cf1") && ids.contains(&"plan/cf3"));
        assert!(ids.contains(&"target/cf2") && ids.contains(&"separation"));
        let cf1 = u.entities.iter().find(|e| e.id == "drone/cf1").unwrap();
        assert_eq!(cf1.spheres[0].size, Vector3::new(0.3, 0.3, 0.3));
        assert_eq!(cf1.texts[0].text, "cf1");
        assert_eq!(cf1.spheres[0].color.r, RED.r, "cf1 is 0.25 m from cf2 < Δ");
        let cf3 = u.entities.iter().find(|e| e.id == "drone/cf3").unwrap();
        assert_ne!(cf3.spheres[0].color.r, RED.r);
        let sep = u.entities.iter().find(|e| e.id == "separation").unwrap();
        assert_eq!(sep.lines[0].points.len(), 2, "one close pair, one segment");
        assert_eq!(sep.lines[0].colors[0], RED);
        assert_eq!(cf1.timestamp, Time { sec: 2, nsec: 0 });
    }

    #[test]
    fn transforms_and_plans_carry_positions_and_frames() {
        let s = DroneState {
            position_m: Vector3::new(1.0, 2.0, 0.5),
            yaw_rad: 0.3,
            ..Default::default()
        };
        let tf = transforms(5, "world", [("cf1", &s)]);
        assert_eq!(tf.transforms[0].child_frame_id, "cf1");
        assert_eq!(tf.transforms[0].translation, s.position_m);
        assert!((tf.transforms[0].rotation.z - (0.15f64).sin()).abs() < 1e-12);
        let p = plan(5, "world", &[[0.0, 0.0, 1.0], [0.1, 0.0, 1.0]]);
        assert_eq!(p.poses.len(), 2);
        assert_eq!(p.poses[1].position.x, 0.1);
    }
}
