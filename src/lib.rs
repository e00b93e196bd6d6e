//! # cfswarm — a terminal flight-control console for Crazyflie swarms
//!
//! Library first, thin binary: `src/main.rs` only parses the command line and hands off to
//! [`cli`]. Every module owns one thing; its `//!` header says what, with units and frames.
//!
//! Conventions used everywhere inside the crate:
//! - SI units and radians; conversions (degrees, legacy pitch/yaw signs, 16-bit thrust, mm)
//!   happen only at the Crazyflie boundary (the CRTP codecs in [`sim`] and the command
//!   senders in [`mission`]).
//! - World frame: x forward, y left, z up (ENU-like, as the Crazyflie firmware uses);
//!   body frame: x forward, y left, z up. Yaw 0 faces +x.
//! - Time: `u64` nanoseconds ([`time::Nanos`]) on one clock per run; durations in names
//!   carry their unit (`period_ms`, `hold_s`).
//!
//! Module map:
//! - [`profile`]  raw TOML → validated [`profile::Profile`] (a swarm is data)
//! - [`vehicle`]  physical parameters and the stock firmware's controller gains
//! - [`sim`]      the virtual Crazyflie: CRTP server, firmware, physics, estimator, faults
//! - [`link`]     `sim://`, `udp://`, `radio://`/`usb://` → `crazyflie_lib::Crazyflie`
//! - [`model`]    linearised models (4.7)–(4.9), (6.9); c2d, DARE, LQR
//! - [`control`]  host-side controllers: off-board LQR/LQI, thrust maps, boundary conversions
//! - [`plan`]     centralised MPC (6.26) and decentralised ADMM (Algorithm 1) on clarabel
//! - [`mission`]  fleet connect + origin, control loops, safety, ladder test, headless runs
//! - [`record`]   MCAP recording, reading, review summaries
//! - [`net`]      agents in other processes and live topics over Zenoh (`cfswarm agent`)
//! - [`ui`]       ratatui screens: fleet, map, separations, review
//! - [`contain`]  panics of third-party decoders (mcap, crazyflie-lib) as errors

pub mod cli;
pub mod config;
pub mod contain;
pub mod control;
pub mod link;
pub mod mission;
pub mod model;
pub mod net;
pub mod places;
pub mod plan;
pub mod profile;
pub mod record;
pub mod sim;
pub mod time;
pub mod ui;
pub mod vehicle;
