//! Log review: turn a recorded flight ([`crate::record::FlightLog`]) into the console's
//! [`crate::mission::snapshot::Snapshot`]s at any log time, play them back under the review
//! keys, and serve `cfswarm review FILE.mcap`.
//!
//! - [`LogIndex`] lays the log out by time once (O(messages)); a frame anywhere is then a
//!   handful of binary searches ([`LogIndex::frame`]), so seeking in a long log is instant.
//! - [`Playback`] is the position / speed / play state; [`Player`] joins the two and applies
//!   [`crate::ui::ReviewAction`]s; [`drive`] is the task that publishes frames on a `watch`
//!   channel for [`crate::ui::run_review`].
//! - [`run_command`] is the `review` subcommand (summary, JSON, CSV, or the screen).
//!
//! Units: seconds of log time on the run clock (0 at the run's start), metres, radians, ms
//! where named `_ms`; world frame x forward, y left, z up.

mod command;
mod describe;
mod driver;
mod frame;
mod index;
mod playback;
mod player;
mod series;
mod timeline;

pub use command::{ReviewRequest, live_screen, run_command};
pub use describe::command as describe_setpoint;
pub use driver::drive;
pub use frame::{HISTORY_POINTS, HISTORY_S, MAX_EVENTS, STALE_S, TRAIL_POINTS, TRAIL_S};
pub use index::{DroneIndex, LogIndex, RunFacts, level_of};
pub use playback::{Playback, SPEEDS, STEP_S};
pub use player::Player;
