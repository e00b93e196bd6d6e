//! Record kinds: each fixes a topic pattern, an MCAP schema name and a JSON Schema; and the
//! event categories written on `/events`.
//!
//! Topics: per drone `/<name>/{state,setpoint,target,link,status,console,plan,truth,log,prediction,mocap}`
//! (`mocap`: the motion-capture poses forwarded to the drone)
//! (`log`: the profile's extra firmware log variables; `prediction`: the live model check,
//! measured state against the mode's model)
//! (`truth`: a virtual drone's true state, from the simulator, never from a real drone); fleet-wide
//! `/planner`, `/separation`, `/scene`, `/tf`, `/events`, `/ladder`. Schemas are generated
//! from the serde types in [`super::types`] and [`super::foxglove`] (self-contained, titled
//! with the schema name), so a message can never disagree with its schema.

use schemars::JsonSchema;
use schemars::generate::{Contract, SchemaSettings};

use super::foxglove::{FrameTransforms, Log, PosesInFrame, SceneUpdate, WellKnown};
use super::types::{
    ConsoleLine, DroneState, DroneStatus, LadderSample, LinkStats, LogVariables, MocapPose,
    PlannerCall, PredictionCheck, Separation, Setpoint, Target, TruthSample,
};

/// The kind of a record: fixes its topic pattern and schema.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Kind {
    State,
    Setpoint,
    Target,
    Link,
    Status,
    Console,
    Plan,
    Planner,
    Separation,
    Scene,
    Tf,
    Events,
    Ladder,
    /// A virtual drone's true state (simulator only).
    Truth,
    /// The profile's extra firmware log variables.
    Vars,
    /// The live model check of one drone.
    Prediction,
    /// A motion-capture pose forwarded to the drone.
    Mocap,
    Other,
}

impl Kind {
    /// Every kind with a schema of its own (all but `Other`).
    pub const TYPED: [Kind; 17] = [
        Kind::State,
        Kind::Setpoint,
        Kind::Target,
        Kind::Link,
        Kind::Status,
        Kind::Console,
        Kind::Plan,
        Kind::Planner,
        Kind::Separation,
        Kind::Scene,
        Kind::Tf,
        Kind::Events,
        Kind::Ladder,
        Kind::Truth,
        Kind::Vars,
        Kind::Prediction,
        Kind::Mocap,
    ];

    /// Index into per-kind counters (0..18).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The last topic segment of a per-drone kind (`state` for `/cf1/state`).
    pub fn drone_suffix(self) -> Option<&'static str> {
        Some(match self {
            Kind::State => "state",
            Kind::Setpoint => "setpoint",
            Kind::Target => "target",
            Kind::Link => "link",
            Kind::Status => "status",
            Kind::Console => "console",
            Kind::Plan => "plan",
            Kind::Truth => "truth",
            Kind::Vars => "log",
            Kind::Prediction => "prediction",
            Kind::Mocap => "mocap",
            _ => return None,
        })
    }

    /// The topic of a fleet-wide kind.
    pub fn fleet_topic(self) -> Option<&'static str> {
        Some(match self {
            Kind::Planner => "/planner",
            Kind::Separation => "/separation",
            Kind::Scene => "/scene",
            Kind::Tf => "/tf",
            Kind::Events => "/events",
            Kind::Ladder => "/ladder",
            _ => return None,
        })
    }

    /// The MCAP schema name (exact `foxglove.*` names for the well-known types).
    pub fn schema_name(self) -> &'static str {
        match self {
            Kind::State => "cfswarm.DroneState",
            Kind::Setpoint => "cfswarm.Setpoint",
            Kind::Target => "cfswarm.Target",
            Kind::Link => "cfswarm.LinkStats",
            Kind::Status => "cfswarm.DroneStatus",
            Kind::Console => "cfswarm.ConsoleLine",
            Kind::Plan => PosesInFrame::SCHEMA_NAME,
            Kind::Planner => "cfswarm.PlannerCall",
            Kind::Separation => "cfswarm.Separation",
            Kind::Scene => SceneUpdate::SCHEMA_NAME,
            Kind::Tf => FrameTransforms::SCHEMA_NAME,
            Kind::Events => Log::SCHEMA_NAME,
            Kind::Ladder => "cfswarm.LadderSample",
            Kind::Truth => "cfswarm.TruthState",
            Kind::Vars => "cfswarm.LogVariables",
            Kind::Prediction => "cfswarm.PredictionCheck",
            Kind::Mocap => "cfswarm.MocapPose",
            Kind::Other => "",
        }
    }

    /// The JSON Schema (encoding `jsonschema`) of this kind's messages; empty for `Other`.
    pub fn schema_json(self) -> Vec<u8> {
        match self {
            Kind::State => schema_of::<DroneState>(self),
            Kind::Setpoint => schema_of::<Setpoint>(self),
            Kind::Target => schema_of::<Target>(self),
            Kind::Link => schema_of::<LinkStats>(self),
            Kind::Status => schema_of::<DroneStatus>(self),
            Kind::Console => schema_of::<ConsoleLine>(self),
            Kind::Plan => schema_of::<PosesInFrame>(self),
            Kind::Planner => schema_of::<PlannerCall>(self),
            Kind::Separation => schema_of::<Separation>(self),
            Kind::Scene => schema_of::<SceneUpdate>(self),
            Kind::Tf => schema_of::<FrameTransforms>(self),
            Kind::Events => schema_of::<Log>(self),
            Kind::Ladder => schema_of::<LadderSample>(self),
            Kind::Truth => schema_of::<TruthSample>(self),
            Kind::Vars => schema_of::<LogVariables>(self),
            Kind::Prediction => schema_of::<PredictionCheck>(self),
            Kind::Mocap => schema_of::<MocapPose>(self),
            Kind::Other => Vec::new(),
        }
    }

    /// The kind and drone name a topic belongs to (`Other` for topics we do not know).
    pub fn of_topic(topic: &str) -> (Kind, Option<&str>) {
        if let Some(k) = Kind::TYPED.iter().find(|k| k.fleet_topic() == Some(topic)) {
            return (*k, None);
        }
        let parts: Vec<&str> = topic.split('/').collect();
        if let ["", drone, suffix] = parts.as_slice()
            && !drone.is_empty()
            && let Some(k) = Kind::TYPED
                .iter()
                .find(|k| k.drone_suffix() == Some(*suffix))
        {
            return (*k, Some(drone));
        }
        (Kind::Other, None)
    }
}

/// A self-contained JSON Schema (subschemas inlined, as Foxglove prefers) titled with the
/// schema name.
fn schema_of<T: JsonSchema>(kind: Kind) -> Vec<u8> {
    let settings = SchemaSettings::draft2020_12().with(|s| {
        s.inline_subschemas = true;
        s.contract = Contract::Serialize;
    });
    let mut schema = settings.into_generator().into_root_schema_for::<T>();
    schema.insert("title".into(), kind.schema_name().into());
    serde_json::to_vec(&schema).unwrap_or_default()
}

/// The event categories the console logs on `/events` (the `foxglove.Log` `name` field).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum EventKind {
    Connect,
    Disconnect,
    Origin,
    Takeoff,
    Land,
    Mode,
    Formation,
    Alarm,
    Failsafe,
    Error,
    /// The recorder itself (e.g. records dropped because the queue was full).
    Recorder,
    /// The live model check: a drone's model no longer describes it (or does again).
    Model,
    /// The connect-time checks (firmware, decks, battery, supervisor), arming and crash
    /// recovery.
    Preflight,
    Info,
}

impl EventKind {
    pub const ALL: [EventKind; 14] = [
        EventKind::Connect,
        EventKind::Disconnect,
        EventKind::Origin,
        EventKind::Takeoff,
        EventKind::Land,
        EventKind::Mode,
        EventKind::Formation,
        EventKind::Alarm,
        EventKind::Failsafe,
        EventKind::Error,
        EventKind::Recorder,
        EventKind::Model,
        EventKind::Preflight,
        EventKind::Info,
    ];

    /// The `name` written into `foxglove.Log`.
    pub fn as_str(self) -> &'static str {
        match self {
            EventKind::Connect => "connect",
            EventKind::Disconnect => "disconnect",
            EventKind::Origin => "origin",
            EventKind::Takeoff => "takeoff",
            EventKind::Land => "land",
            EventKind::Mode => "mode",
            EventKind::Formation => "formation",
            EventKind::Alarm => "alarm",
            EventKind::Failsafe => "failsafe",
            EventKind::Error => "error",
            EventKind::Recorder => "recorder",
            EventKind::Model => "model",
            EventKind::Preflight => "preflight",
            EventKind::Info => "info",
        }
    }

    /// The kind named `name`, if it is one of ours.
    pub fn parse(name: &str) -> Option<EventKind> {
        EventKind::ALL.into_iter().find(|k| k.as_str() == name)
    }
}
