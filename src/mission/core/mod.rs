//! The mission core: the decisions of a flight as plain code — no links, no tokio, no
//! crazyflie-lib. Inputs are mission time, the drones' estimates, telemetry ages and
//! battery readings, and the operator's actions; outputs are new flight states, height
//! references and what changed. The runner ([`super::runner`]) does the I/O around it.
//!
//! - [`flight`]: one drone's flight state machine (take-off, flying, landing confirmed by
//!   telemetry, the firmware's landing when it cannot be);
//! - [`failsafe`]: battery, stale telemetry, geofence and lost-drone rules;
//! - [`actions`]: what each operator action does, the mission's phase, when it is over;
//! - [`model_check`]: the model checked live — measured state against the mode's model.
//! - [`preflight`]: the connect-time checks, arming and crash-recovery rules.

pub mod actions;
pub mod failsafe;
pub mod flight;
pub mod model_check;
pub mod preflight;

pub use flight::{DroneFlight, FlightChange, FlightRules, Fresh};
