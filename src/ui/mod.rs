//! The operator console: full-screen ratatui screens for `cfswarm fly` and for log review.
//!
//! The console renders immutable [`Snapshot`]s (published by the mission task on a `watch`
//! channel) and emits intent — [`Action`]s while flying, [`ReviewAction`]s while reviewing —
//! through key tables ([`keys`]). It never reaches into the mission, never locks fleet state and
//! never waits on the control loops; its only state of its own is [`UiState`] (selected drone,
//! overlay open, pending key prefix).
//!
//! Drawing ([`draw`]) is a pure function of `(Snapshot, UiState)` into a ratatui `Frame`, so it
//! is tested with `TestBackend`; the terminal (raw mode, alternate screen, panic hook) lives in
//! [`terminal`] and the frame loop in [`run`].
//!
//! Units and frames as in the snapshot: metres, seconds, volts, `_ms` milliseconds; world frame
//! x forward, y left, z up. The map is drawn top-down with world x to the right and world y up
//! (a right-handed view from above), so the arrow keys nudge a target along the screen axes.

mod events;
mod fleet;
mod format;
mod header;
mod heights;
mod help;
mod key_tables;
pub mod keymap;
pub mod keys;
pub mod ladder_chart;
mod layout;
mod map;
mod map_labels;
mod planner;
pub mod review;
mod run;
mod separations;
mod state;
pub mod terminal;
mod theme;

use ratatui::Frame;

pub use crate::mission::snapshot::{Action, Snapshot};
pub use keys::{
    KeyBinding, KeyCommand, KeySpec, LIVE_KEYS, NUDGE_STEP_M, REVIEW_KEYS, ReviewAction,
};
pub use layout::{Areas, plan_layout};
pub use map::{MapProjection, fit_bounds};
pub use run::{EventSource, Output, TerminalLost, run, run_loop, run_review};
pub use state::{KeyOutcome, UiState};

/// Draw one frame of the console for `snapshot` (live or review, as `snapshot.review` says).
///
/// Pure: reads only its arguments, so the same call renders to a real terminal or a
/// `TestBackend`. Panels collapse on small terminals; the header, the separation banner, the
/// fleet rows and the key bar are always drawn.
pub fn draw(frame: &mut Frame, snapshot: &Snapshot, ui: &UiState) {
    let areas = plan_layout(frame.area(), snapshot.drones.len());
    let buf = frame.buffer_mut();
    header::render(areas.header, buf, snapshot);
    separations::render_banner(areas.banner, buf, snapshot);
    fleet::render(areas.fleet, buf, snapshot, ui);
    if let Some(area) = areas.map {
        map::render(area, buf, snapshot, ui);
    }
    if let Some(area) = areas.heights {
        heights::render(area, buf, snapshot);
    }
    if let Some(area) = areas.separations {
        separations::render_panel(area, buf, snapshot);
    }
    if let Some(area) = areas.planner {
        planner::render(area, buf, snapshot);
    }
    if let Some(area) = areas.events {
        events::render(area, buf, snapshot);
    }
    help::render_bar(areas.keys, buf, snapshot, ui);
    if ui.help_open {
        help::render_overlay(frame.area(), frame.buffer_mut(), snapshot);
    }
}
