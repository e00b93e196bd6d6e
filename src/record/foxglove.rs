//! Foxglove's well-known message types, as JSON: field names and shapes exactly as in
//! Foxglove's published `foxglove.*` JSON schemas, so the 3D, Log and Plot panels recognise
//! them. The MCAP schema name is the `foxglove.<Name>` string returned by each type's
//! [`WellKnown::SCHEMA_NAME`].
//!
//! Units: metres, unit quaternions (x, y, z, w), colours 0–1. Times are [`Time`]
//! `{sec, nsec}` on the run's clock (the same nanoseconds as the MCAP log time).
//! Enumerations (`LogLevel`, `LineType`, `SceneEntityDeletionType`) are JSON integers.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::time::Nanos;

/// Decode a JSON number, or `null` (how serde_json writes NaN and ±∞) as NaN.
pub(crate) fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// [`nan_if_null`] for `f32`.
pub(crate) fn nan_if_null_f32<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    Ok(Option::<f32>::deserialize(d)?.unwrap_or(f32::NAN))
}

/// A Foxglove well-known type: its exact MCAP schema name.
pub trait WellKnown {
    const SCHEMA_NAME: &'static str;
}

/// Foxglove `time`: seconds and nanoseconds since the run's epoch.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, JsonSchema,
)]
pub struct Time {
    pub sec: u32,
    #[schemars(range(max = 999_999_999))]
    pub nsec: u32,
}

impl Time {
    /// The time `ns` nanoseconds after the epoch (saturating at `u32::MAX` seconds).
    pub fn from_ns(ns: Nanos) -> Self {
        let sec = (ns / 1_000_000_000).min(u32::MAX as u64) as u32;
        Self {
            sec,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }

    /// Nanoseconds since the epoch.
    pub fn as_ns(&self) -> Nanos {
        self.sec as u64 * 1_000_000_000 + self.nsec as u64
    }
}

/// Foxglove `duration`. Zero lifetime means "until replaced or deleted".
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct Duration {
    pub sec: i32,
    #[schemars(range(max = 999_999_999))]
    pub nsec: u32,
}

/// `foxglove.Vector3` (also used for sizes and scales).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Vector3 {
    #[serde(deserialize_with = "nan_if_null")]
    pub x: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub y: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub z: f64,
}

impl Vector3 {
    pub fn new(x: f64, y: f64, z: f64) -> Self {
        Self { x, y, z }
    }
    pub fn from_array(p: [f64; 3]) -> Self {
        Self::new(p[0], p[1], p[2])
    }
    pub fn to_array(self) -> [f64; 3] {
        [self.x, self.y, self.z]
    }
    /// Euclidean distance to `other`.
    pub fn distance(&self, other: &Vector3) -> f64 {
        ((self.x - other.x).powi(2) + (self.y - other.y).powi(2) + (self.z - other.z).powi(2))
            .sqrt()
    }
}

/// `foxglove.Point3`.
pub type Point3 = Vector3;

/// `foxglove.Quaternion` (x, y, z, w).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Quaternion {
    #[serde(deserialize_with = "nan_if_null")]
    pub x: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub y: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub z: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub w: f64,
}

impl Default for Quaternion {
    /// The identity rotation.
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Quaternion {
    pub const IDENTITY: Quaternion = Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };

    /// Rotation from Z-Y-X Euler angles (yaw about z, then pitch about y, then roll about x),
    /// radians, right-handed (the crate's convention; legacy signs are undone at the boundary).
    pub fn from_rpy(roll_rad: f64, pitch_rad: f64, yaw_rad: f64) -> Self {
        let (sr, cr) = (roll_rad * 0.5).sin_cos();
        let (sp, cp) = (pitch_rad * 0.5).sin_cos();
        let (sy, cy) = (yaw_rad * 0.5).sin_cos();
        Self {
            w: cr * cp * cy + sr * sp * sy,
            x: sr * cp * cy - cr * sp * sy,
            y: cr * sp * cy + sr * cp * sy,
            z: cr * cp * sy - sr * sp * cy,
        }
    }
}

/// `foxglove.Pose`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Pose {
    pub position: Vector3,
    pub orientation: Quaternion,
}

impl Pose {
    /// A pose at `p` with identity orientation.
    pub fn at(p: [f64; 3]) -> Self {
        Self {
            position: Vector3::from_array(p),
            orientation: Quaternion::IDENTITY,
        }
    }
}

/// `foxglove.Color`, components 0–1.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Color {
    pub r: f64,
    pub g: f64,
    pub b: f64,
    pub a: f64,
}

impl Color {
    pub const fn rgba(r: f64, g: f64, b: f64, a: f64) -> Self {
        Self { r, g, b, a }
    }
}

/// `foxglove.KeyValuePair`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct KeyValuePair {
    pub key: String,
    pub value: String,
}

/// Defines a JSON-integer enumeration with a lenient decoder (unknown values map to `$fallback`)
/// and a `oneOf`/`const` JSON Schema like Foxglove's.
macro_rules! int_enum {
    ($(#[$m:meta])* $name:ident, $title:literal, fallback $fallback:ident,
     { $($(#[$vm:meta])* $variant:ident = $value:literal => $vtitle:literal),+ $(,)? }) => {
        $(#[$m])*
        #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub enum $name {
            #[default]
            $($(#[$vm])* $variant = $value),+
        }

        impl $name {
            /// The enumeration value for `v`; unknown values decode as the fallback.
            pub fn from_u8(v: u8) -> Self {
                match v {
                    $($value => Self::$variant,)+
                    _ => Self::$fallback,
                }
            }
        }

        impl Serialize for $name {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.serialize_u8(*self as u8)
            }
        }

        impl<'de> Deserialize<'de> for $name {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                let v = u64::deserialize(d)?;
                Ok(Self::from_u8(u8::try_from(v).unwrap_or(u8::MAX)))
            }
        }

        impl JsonSchema for $name {
            fn schema_name() -> std::borrow::Cow<'static, str> {
                $title.into()
            }
            fn json_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
                schemars::json_schema!({
                    "title": $title,
                    "oneOf": [ $({ "title": $vtitle, "const": $value }),+ ]
                })
            }
        }
    };
}

int_enum!(
    /// `foxglove.LogLevel`.
    LogLevel, "foxglove.LogLevel", fallback Unknown, {
        Unknown = 0 => "UNKNOWN",
        Debug = 1 => "DEBUG",
        Info = 2 => "INFO",
        Warning = 3 => "WARNING",
        Error = 4 => "ERROR",
        Fatal = 5 => "FATAL",
    }
);

int_enum!(
    /// `foxglove.LineType`.
    LineType, "foxglove.LineType", fallback LineStrip, {
        LineStrip = 0 => "LINE_STRIP",
        LineLoop = 1 => "LINE_LOOP",
        LineList = 2 => "LINE_LIST",
    }
);

int_enum!(
    /// `foxglove.SceneEntityDeletionType`.
    SceneEntityDeletionType, "foxglove.SceneEntityDeletionType", fallback MatchingId, {
        MatchingId = 0 => "MATCHING_ID",
        All = 1 => "ALL",
    }
);

/// `foxglove.ArrowPrimitive`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ArrowPrimitive {
    pub pose: Pose,
    pub shaft_length: f64,
    pub shaft_diameter: f64,
    pub head_length: f64,
    pub head_diameter: f64,
    pub color: Color,
}

/// `foxglove.CubePrimitive`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct CubePrimitive {
    pub pose: Pose,
    pub size: Vector3,
    pub color: Color,
}

/// `foxglove.SpherePrimitive`: `size` is the diameter along each axis.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SpherePrimitive {
    pub pose: Pose,
    pub size: Vector3,
    pub color: Color,
}

/// `foxglove.CylinderPrimitive`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct CylinderPrimitive {
    pub pose: Pose,
    pub size: Vector3,
    pub bottom_scale: f64,
    pub top_scale: f64,
    pub color: Color,
}

/// `foxglove.LinePrimitive`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LinePrimitive {
    #[serde(rename = "type")]
    pub line_type: LineType,
    pub pose: Pose,
    pub thickness: f64,
    pub scale_invariant: bool,
    pub points: Vec<Point3>,
    pub color: Color,
    pub colors: Vec<Color>,
    pub indices: Vec<u32>,
}

/// `foxglove.TriangleListPrimitive`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TriangleListPrimitive {
    pub pose: Pose,
    pub points: Vec<Point3>,
    pub color: Color,
    pub colors: Vec<Color>,
    pub indices: Vec<u32>,
}

/// `foxglove.TextPrimitive`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TextPrimitive {
    pub pose: Pose,
    pub billboard: bool,
    pub font_size: f64,
    pub scale_invariant: bool,
    pub color: Color,
    pub text: String,
}

/// `foxglove.ModelPrimitive` (`data` is base64; the console never embeds models).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ModelPrimitive {
    pub pose: Pose,
    pub scale: Vector3,
    pub color: Color,
    pub override_color: bool,
    pub url: String,
    pub media_type: String,
    #[schemars(extend("contentEncoding" = "base64"))]
    pub data: String,
}

/// `foxglove.SceneEntity`: replaces any prior entity with the same `id` on the topic.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SceneEntity {
    pub timestamp: Time,
    pub frame_id: String,
    pub id: String,
    pub lifetime: Duration,
    pub frame_locked: bool,
    pub metadata: Vec<KeyValuePair>,
    pub arrows: Vec<ArrowPrimitive>,
    pub cubes: Vec<CubePrimitive>,
    pub spheres: Vec<SpherePrimitive>,
    pub cylinders: Vec<CylinderPrimitive>,
    pub lines: Vec<LinePrimitive>,
    pub triangles: Vec<TriangleListPrimitive>,
    pub texts: Vec<TextPrimitive>,
    pub models: Vec<ModelPrimitive>,
}

/// `foxglove.SceneEntityDeletion`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SceneEntityDeletion {
    pub timestamp: Time,
    #[serde(rename = "type")]
    pub deletion_type: SceneEntityDeletionType,
    pub id: String,
}

/// `foxglove.SceneUpdate`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SceneUpdate {
    pub deletions: Vec<SceneEntityDeletion>,
    pub entities: Vec<SceneEntity>,
}

/// `foxglove.FrameTransform`: the pose of `child_frame_id` in `parent_frame_id`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FrameTransform {
    pub timestamp: Time,
    pub parent_frame_id: String,
    pub child_frame_id: String,
    pub translation: Vector3,
    pub rotation: Quaternion,
}

/// `foxglove.FrameTransforms`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FrameTransforms {
    pub transforms: Vec<FrameTransform>,
}

/// `foxglove.PoseInFrame`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PoseInFrame {
    pub timestamp: Time,
    pub frame_id: String,
    pub pose: Pose,
}

/// `foxglove.PosesInFrame`: here, a drone's planned horizon.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PosesInFrame {
    pub timestamp: Time,
    pub frame_id: String,
    pub poses: Vec<Pose>,
}

/// `foxglove.Log`: one line in Foxglove's Log panel.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Log {
    pub timestamp: Time,
    pub level: LogLevel,
    pub message: String,
    pub name: String,
    pub file: String,
    pub line: u32,
}

impl WellKnown for SceneUpdate {
    const SCHEMA_NAME: &'static str = "foxglove.SceneUpdate";
}
impl WellKnown for FrameTransforms {
    const SCHEMA_NAME: &'static str = "foxglove.FrameTransforms";
}
impl WellKnown for PosesInFrame {
    const SCHEMA_NAME: &'static str = "foxglove.PosesInFrame";
}
impl WellKnown for PoseInFrame {
    const SCHEMA_NAME: &'static str = "foxglove.PoseInFrame";
}
impl WellKnown for Log {
    const SCHEMA_NAME: &'static str = "foxglove.Log";
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_splits_nanoseconds() {
        let t = Time::from_ns(12_345_678_901);
        assert_eq!((t.sec, t.nsec), (12, 345_678_901));
        assert_eq!(t.as_ns(), 12_345_678_901);
    }

    #[test]
    fn yaw_quaternion_rotates_about_z() {
        let q = Quaternion::from_rpy(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!((q.z - h).abs() < 1e-12 && (q.w - h).abs() < 1e-12);
        assert!(q.x.abs() < 1e-12 && q.y.abs() < 1e-12);
    }

    #[test]
    fn non_finite_floats_are_written_as_null_and_read_back_as_nan() {
        let v = Vector3::new(f64::NAN, 1.0, f64::INFINITY);
        let json = serde_json::to_string(&v).unwrap();
        assert_eq!(json, r#"{"x":null,"y":1.0,"z":null}"#);
        let back: Vector3 = serde_json::from_str(&json).unwrap();
        assert!(back.x.is_nan() && back.z.is_nan() && back.y == 1.0);
    }

    #[test]
    fn enums_are_json_integers_and_unknown_values_fall_back() {
        let log = Log {
            level: LogLevel::Warning,
            ..Default::default()
        };
        let v = serde_json::to_value(&log).unwrap();
        assert_eq!(v["level"], 3);
        let back: LogLevel = serde_json::from_str("9").unwrap();
        assert_eq!(back, LogLevel::Unknown);
        let line = LinePrimitive::default();
        assert_eq!(serde_json::to_value(&line).unwrap()["type"], 0);
    }
}
