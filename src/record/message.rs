//! One logged record ([`Record`], with its log time in [`Stamped`]): its topic, schema name,
//! JSON encoding and decoding. Topic patterns and schemas belong to its [`Kind`].
//!
//! Times are [`Nanos`] on the run clock (MCAP log time = publish time).

use serde::Serialize;
use serde::de::DeserializeOwned;

use super::foxglove::{FrameTransforms, Log, LogLevel, PosesInFrame, SceneUpdate, Time};
pub use super::kind::{EventKind, Kind};
use super::types::{
    ConsoleLine, DroneState, DroneStatus, LadderSample, LinkStats, LogVariables, MocapPose,
    PlannerCall, PredictionCheck, Separation, Setpoint, Target, TruthSample,
};
use crate::time::Nanos;

/// A record with its MCAP log time (= publish time), ns on the run clock.
#[derive(Clone, Debug, PartialEq)]
pub struct Stamped {
    pub log_time_ns: Nanos,
    pub record: Record,
}

impl Stamped {
    pub fn new(log_time_ns: Nanos, record: Record) -> Self {
        Self {
            log_time_ns,
            record,
        }
    }

    /// Log time in seconds since the run's start.
    pub fn t_s(&self) -> f64 {
        self.log_time_ns as f64 * 1e-9
    }
}

/// Everything the console logs. Per-drone variants carry the drone's name (the topic's
/// first segment); it is not repeated inside the JSON.
#[derive(Clone, Debug, PartialEq)]
pub enum Record {
    State {
        drone: String,
        msg: DroneState,
    },
    Setpoint {
        drone: String,
        msg: Setpoint,
    },
    Target {
        drone: String,
        msg: Target,
    },
    Link {
        drone: String,
        msg: LinkStats,
    },
    Status {
        drone: String,
        msg: DroneStatus,
    },
    Console {
        drone: String,
        msg: ConsoleLine,
    },
    /// The drone's planned horizon.
    Plan {
        drone: String,
        msg: PosesInFrame,
    },
    Planner(PlannerCall),
    Separation(Separation),
    Scene(SceneUpdate),
    Tf(FrameTransforms),
    Event(Log),
    Ladder(LadderSample),
    /// `/<drone>/truth`: a virtual drone's true state.
    Truth {
        drone: String,
        msg: TruthSample,
    },
    /// `/<drone>/log`: the profile's extra firmware log variables.
    Vars {
        drone: String,
        msg: LogVariables,
    },
    /// `/<drone>/prediction`: the live model check.
    Prediction {
        drone: String,
        msg: PredictionCheck,
    },
    /// `/<drone>/mocap`: a motion-capture pose forwarded to the drone.
    Mocap {
        drone: String,
        msg: MocapPose,
    },
    /// A message this version does not know how to type (foreign topic, or a payload that
    /// did not decode); kept as JSON so nothing read is thrown away.
    Other {
        topic: String,
        schema_name: String,
        json: serde_json::Value,
    },
}

impl Record {
    /// An `/events` entry. `drone`, if given, prefixes the message (`cf2: battery low`).
    pub fn event(
        t_ns: Nanos,
        level: LogLevel,
        kind: EventKind,
        drone: Option<&str>,
        text: impl Into<String>,
    ) -> Record {
        let text = text.into();
        let message = match drone {
            Some(d) => format!("{d}: {text}"),
            None => text,
        };
        Record::Event(Log {
            timestamp: Time::from_ns(t_ns),
            level,
            message,
            name: kind.as_str().to_string(),
            file: String::new(),
            line: 0,
        })
    }

    pub fn kind(&self) -> Kind {
        match self {
            Record::State { .. } => Kind::State,
            Record::Setpoint { .. } => Kind::Setpoint,
            Record::Target { .. } => Kind::Target,
            Record::Link { .. } => Kind::Link,
            Record::Status { .. } => Kind::Status,
            Record::Console { .. } => Kind::Console,
            Record::Plan { .. } => Kind::Plan,
            Record::Planner(_) => Kind::Planner,
            Record::Separation(_) => Kind::Separation,
            Record::Scene(_) => Kind::Scene,
            Record::Tf(_) => Kind::Tf,
            Record::Event(_) => Kind::Events,
            Record::Ladder(_) => Kind::Ladder,
            Record::Truth { .. } => Kind::Truth,
            Record::Vars { .. } => Kind::Vars,
            Record::Prediction { .. } => Kind::Prediction,
            Record::Mocap { .. } => Kind::Mocap,
            Record::Other { .. } => Kind::Other,
        }
    }

    /// A radio's own link record (`/radio0/link`: the drones sharing a radio summed; its
    /// `radio` field names itself): not a drone's.
    pub fn is_radio_link(&self) -> bool {
        matches!(self, Record::Link { drone, msg } if msg.radio.as_deref() == Some(drone.as_str()))
    }

    /// The drone a per-drone record belongs to.
    pub fn drone(&self) -> Option<&str> {
        match self {
            Record::State { drone, .. }
            | Record::Setpoint { drone, .. }
            | Record::Target { drone, .. }
            | Record::Link { drone, .. }
            | Record::Status { drone, .. }
            | Record::Console { drone, .. }
            | Record::Plan { drone, .. }
            | Record::Truth { drone, .. }
            | Record::Vars { drone, .. }
            | Record::Prediction { drone, .. }
            | Record::Mocap { drone, .. } => Some(drone),
            _ => None,
        }
    }

    /// The MCAP topic this record is written to.
    pub fn topic(&self) -> String {
        if let Record::Other { topic, .. } = self {
            return topic.clone();
        }
        let kind = self.kind();
        match (self.drone(), kind.drone_suffix(), kind.fleet_topic()) {
            (Some(d), Some(s), _) => format!("/{d}/{s}"),
            (_, _, Some(t)) => t.to_string(),
            _ => String::new(),
        }
    }

    /// The MCAP schema name of this record's topic.
    pub fn schema_name(&self) -> &str {
        match self {
            Record::Other { schema_name, .. } => schema_name,
            r => r.kind().schema_name(),
        }
    }

    /// The JSON message body.
    pub fn to_json(&self) -> serde_json::Result<Vec<u8>> {
        match self {
            Record::State { msg, .. } => serde_json::to_vec(msg),
            Record::Setpoint { msg, .. } => serde_json::to_vec(msg),
            Record::Target { msg, .. } => serde_json::to_vec(msg),
            Record::Link { msg, .. } => serde_json::to_vec(msg),
            Record::Status { msg, .. } => serde_json::to_vec(msg),
            Record::Console { msg, .. } => serde_json::to_vec(msg),
            Record::Plan { msg, .. } => serde_json::to_vec(msg),
            Record::Planner(m) => serde_json::to_vec(m),
            Record::Separation(m) => serde_json::to_vec(m),
            Record::Scene(m) => serde_json::to_vec(m),
            Record::Tf(m) => serde_json::to_vec(m),
            Record::Event(m) => serde_json::to_vec(m),
            Record::Ladder(m) => serde_json::to_vec(m),
            Record::Truth { msg, .. } => serde_json::to_vec(msg),
            Record::Vars { msg, .. } => serde_json::to_vec(msg),
            Record::Prediction { msg, .. } => serde_json::to_vec(msg),
            Record::Mocap { msg, .. } => serde_json::to_vec(msg),
            Record::Other { json, .. } => serde_json::to_vec(json),
        }
    }

    /// The JSON message body as a value (for CSV export and generic viewers).
    pub fn to_value(&self) -> serde_json::Value {
        fn v<T: Serialize>(m: &T) -> serde_json::Value {
            serde_json::to_value(m).unwrap_or(serde_json::Value::Null)
        }
        match self {
            Record::State { msg, .. } => v(msg),
            Record::Setpoint { msg, .. } => v(msg),
            Record::Target { msg, .. } => v(msg),
            Record::Link { msg, .. } => v(msg),
            Record::Status { msg, .. } => v(msg),
            Record::Console { msg, .. } => v(msg),
            Record::Plan { msg, .. } => v(msg),
            Record::Planner(m) => v(m),
            Record::Separation(m) => v(m),
            Record::Scene(m) => v(m),
            Record::Tf(m) => v(m),
            Record::Event(m) => v(m),
            Record::Ladder(m) => v(m),
            Record::Truth { msg, .. } => v(msg),
            Record::Vars { msg, .. } => v(msg),
            Record::Prediction { msg, .. } => v(msg),
            Record::Mocap { msg, .. } => v(msg),
            Record::Other { json, .. } => json.clone(),
        }
    }

    /// Decode a message read from `topic` with schema `schema_name`. A known topic whose
    /// schema name differs from ours, or whose payload does not decode, is an error (the
    /// reader then keeps it as [`Record::Other`] and warns).
    pub fn decode(topic: &str, schema_name: &str, data: &[u8]) -> Result<Record, String> {
        let (kind, drone) = Kind::of_topic(topic);
        if kind == Kind::Other {
            return Ok(Record::Other {
                topic: topic.to_string(),
                schema_name: schema_name.to_string(),
                json: serde_json::from_slice(data).map_err(|e| e.to_string())?,
            });
        }
        if schema_name != kind.schema_name() {
            return Err(format!(
                "schema `{schema_name}` where `{}` was expected",
                kind.schema_name()
            ));
        }
        fn de<T: DeserializeOwned>(data: &[u8]) -> Result<T, String> {
            serde_json::from_slice(data).map_err(|e| e.to_string())
        }
        let d = || drone.unwrap_or_default().to_string();
        Ok(match kind {
            Kind::State => Record::State {
                drone: d(),
                msg: de(data)?,
            },
            Kind::Setpoint => Record::Setpoint {
                drone: d(),
                msg: de(data)?,
            },
            Kind::Target => Record::Target {
                drone: d(),
                msg: de(data)?,
            },
            Kind::Link => Record::Link {
                drone: d(),
                msg: de(data)?,
            },
            Kind::Status => Record::Status {
                drone: d(),
                msg: de(data)?,
            },
            Kind::Console => Record::Console {
                drone: d(),
                msg: de(data)?,
            },
            Kind::Plan => Record::Plan {
                drone: d(),
                msg: de(data)?,
            },
            Kind::Planner => Record::Planner(de(data)?),
            Kind::Separation => Record::Separation(de(data)?),
            Kind::Scene => Record::Scene(de(data)?),
            Kind::Tf => Record::Tf(de(data)?),
            Kind::Events => Record::Event(de(data)?),
            Kind::Ladder => Record::Ladder(de(data)?),
            Kind::Truth => Record::Truth {
                drone: d(),
                msg: de(data)?,
            },
            Kind::Vars => Record::Vars {
                drone: d(),
                msg: de(data)?,
            },
            Kind::Prediction => Record::Prediction {
                drone: d(),
                msg: de(data)?,
            },
            Kind::Mocap => Record::Mocap {
                drone: d(),
                msg: de(data)?,
            },
            Kind::Other => unreachable!("handled above"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_round_trip_through_their_kind() {
        let r = Record::State {
            drone: "cf3".into(),
            msg: DroneState::default(),
        };
        assert_eq!(r.topic(), "/cf3/state");
        assert_eq!(Kind::of_topic("/cf3/state"), (Kind::State, Some("cf3")));
        assert_eq!(Kind::of_topic("/events"), (Kind::Events, None));
        assert_eq!(Kind::of_topic("/cf3/unknown"), (Kind::Other, None));
        assert_eq!(Kind::of_topic("//state"), (Kind::Other, None));
        for k in Kind::TYPED {
            assert_eq!(Kind::TYPED[k.index()], k);
        }
    }

    #[test]
    fn every_schema_is_an_object_schema_titled_with_its_name() {
        for k in Kind::TYPED {
            let v: serde_json::Value = serde_json::from_slice(&k.schema_json()).unwrap();
            assert_eq!(v["type"], "object", "{k:?}");
            assert_eq!(v["title"], k.schema_name(), "{k:?}");
            assert!(
                !v.to_string().contains("$ref"),
                "{k:?} schema is not self-contained"
            );
        }
    }

    #[test]
    fn a_state_with_nan_stays_a_typed_state() {
        let r = Record::State {
            drone: "cf1".into(),
            msg: DroneState {
                roll_rad: f64::NAN,
                ..Default::default()
            },
        };
        let data = r.to_json().unwrap();
        let Ok(Record::State { msg, .. }) =
            Record::decode("/cf1/state", "cfswarm.DroneState", &data)
        else {
            panic!("a diverged estimate must still decode as a state");
        };
        assert!(msg.roll_rad.is_nan());
    }

    #[test]
    fn decode_reverses_encode_and_rejects_a_foreign_schema() {
        let r = Record::event(
            1_500_000_000,
            LogLevel::Warning,
            EventKind::Alarm,
            Some("cf1"),
            "close",
        );
        let data = r.to_json().unwrap();
        let back = Record::decode("/events", "foxglove.Log", &data).unwrap();
        assert_eq!(back, r);
        assert!(Record::decode("/events", "other.Log", &data).is_err());
        let Record::Event(log) = back else { panic!() };
        assert_eq!(
            (log.name.as_str(), log.message.as_str()),
            ("alarm", "cf1: close")
        );
        assert_eq!(
            log.timestamp,
            Time {
                sec: 1,
                nsec: 500_000_000
            }
        );
    }
}
