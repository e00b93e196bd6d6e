//! The mission: connecting the fleet and setting origins, the control loops (on-board
//! velocity setpoints from the MPC, off-board LQR), safety (separation alarms, watchdogs,
//! failsafes), the ladder test and headless runs. It owns the fleet's state and publishes
//! [`snapshot::Snapshot`]s; the UI sends [`snapshot::Action`]s.

pub mod bringup;
pub mod console;
pub mod control;
pub mod core;
mod drone_events;
mod ending;
pub mod estop;
pub mod exits;
pub mod fleet;
mod flying;
pub mod guard;
pub mod headless;
pub mod inject;
pub mod ladder;
pub mod latency;
mod logging;
pub mod mocap;
mod model_watch;
mod operator;
mod plan_tick;
pub mod planning;
pub mod positioning;
pub mod predict;
pub mod preflight;
pub mod radios;
pub mod remote;
pub mod runner;
pub mod separation;
pub mod simfleet;
pub mod snapshot;
pub mod soak;
pub mod step_metrics;
pub mod telemetry;
pub mod truth;
mod view;
pub mod worker;
