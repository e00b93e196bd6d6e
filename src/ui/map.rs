//! The map: a top-down view of the world frame with world x to the right and world y up (a
//! right-handed view from above). Shows the arena box, each drone (`●N`, its number), its safety
//! circles Δ/2 (its own disc: two discs touch at separation Δ) and Δ (the keep-out radius, in
//! the alarm colour when the drone is in a warning or violating pair), its planned horizon, its
//! target (`×`), its trail, metre ticks on the edges and a scale bar in the bottom border.
//! Text on the map (numbers, ticks, targets) is placed by [`super::map_labels`].
//!
//! The aspect ratio is honest: [`fit_bounds`] widens the shorter world range so one metre spans
//! the same physical length across and down, taking a terminal cell as [`CELL_ASPECT`] times
//! taller than wide (braille dots, 2×4 per cell, are then square).

use ratatui::buffer::Buffer;
use ratatui::layout::Rect;
use ratatui::style::{Color, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::canvas::{Canvas, Circle, Line as CanvasLine, Points, Rectangle};
use ratatui::widgets::{Block, Widget};

use super::{UiState, format, map_labels, theme};
use crate::mission::snapshot::{AlarmLevel, Snapshot};

/// Height of a terminal cell over its width (typical monospace fonts).
pub const CELL_ASPECT: f64 = 2.0;

/// World bounds `(x, y)` covering `x_m × y_m` on a `cols × rows` canvas with equal metres per
/// unit of physical length on both axes; the shorter range is widened about its centre.
pub fn fit_bounds(x_m: [f64; 2], y_m: [f64; 2], cols: u16, rows: u16) -> ([f64; 2], [f64; 2]) {
    let cols = f64::from(cols.max(1));
    let rows = f64::from(rows.max(1));
    let xr = (x_m[1] - x_m[0]).abs().max(1e-3);
    let yr = (y_m[1] - y_m[0]).abs().max(1e-3);
    let (xc, yc) = ((x_m[0] + x_m[1]) / 2.0, (y_m[0] + y_m[1]) / 2.0);
    // Metres per column must equal metres per row / CELL_ASPECT.
    let (xr, yr) = if yr / rows < CELL_ASPECT * xr / cols {
        (xr, CELL_ASPECT * xr * rows / cols)
    } else {
        (yr * cols / (rows * CELL_ASPECT), yr)
    };
    (
        [xc - xr / 2.0, xc + xr / 2.0],
        [yc - yr / 2.0, yc + yr / 2.0],
    )
}

/// How world metres land on the map's cells.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapProjection {
    pub x_bounds: [f64; 2],
    pub y_bounds: [f64; 2],
    /// The drawing area inside the border.
    pub inner: Rect,
}

impl MapProjection {
    /// The projection for `s` drawn in `area` (the panel including its border): the arena and
    /// every drone, target and plan point, padded by Δ.
    pub fn new(s: &Snapshot, area: Rect) -> Self {
        let inner = Block::bordered().inner(area);
        let mut xs: Vec<f64> = Vec::new();
        let mut ys: Vec<f64> = Vec::new();
        if let Some(a) = &s.arena {
            xs.extend(a.x_m);
            ys.extend(a.y_m);
        }
        for d in &s.drones {
            let pts = d
                .position_m
                .map(|p| [p[0], p[1]])
                .into_iter()
                .chain(d.target_m)
                .chain(d.plan_m.iter().copied());
            for [x, y] in pts {
                if x.is_finite() && y.is_finite() {
                    xs.push(x);
                    ys.push(y);
                }
            }
        }
        let pad = s.delta_m.max(0.2);
        let span = |v: &[f64]| -> [f64; 2] {
            let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            if lo.is_finite() && hi.is_finite() {
                [lo - pad, hi + pad]
            } else {
                [-1.0, 1.0]
            }
        };
        let (x_bounds, y_bounds) = fit_bounds(span(&xs), span(&ys), inner.width, inner.height);
        Self {
            x_bounds,
            y_bounds,
            inner,
        }
    }

    /// The buffer cell the canvas paints world `(x, y)` into (braille: 2 × 4 dots a cell), or
    /// `None` outside the map.
    pub fn cell(&self, x: f64, y: f64) -> Option<(u16, u16)> {
        let [left, right] = self.x_bounds;
        let [bottom, top] = self.y_bounds;
        if !(left..=right).contains(&x) || !(bottom..=top).contains(&y) || self.inner.is_empty() {
            return None;
        }
        let dots_x = f64::from(self.inner.width) * 2.0 - 1.0;
        let dots_y = f64::from(self.inner.height) * 4.0 - 1.0;
        let dx = ((x - left) * dots_x / (right - left)).round() as u16;
        let dy = ((top - y) * dots_y / (top - bottom)).round() as u16;
        Some((self.inner.x + dx / 2, self.inner.y + dy / 4))
    }

    /// Metres per terminal column.
    pub fn m_per_col(&self) -> f64 {
        (self.x_bounds[1] - self.x_bounds[0]) / f64::from(self.inner.width.max(1))
    }

    /// Metres per terminal row.
    pub fn m_per_row(&self) -> f64 {
        (self.y_bounds[1] - self.y_bounds[0]) / f64::from(self.inner.height.max(1))
    }
}

/// The largest round length whose bar fits in `max_cols` columns, and its width in columns.
fn scale_bar(m_per_col: f64, max_cols: f64) -> (f64, usize) {
    const STEPS: [f64; 10] = [0.05, 0.1, 0.2, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0];
    let len = STEPS
        .iter()
        .copied()
        .rev()
        .find(|l| l / m_per_col <= max_cols)
        .unwrap_or(STEPS[0]);
    (len, (len / m_per_col).round().max(2.0) as usize)
}

/// Tick spacing (m) so that ticks are at least `min_cols` columns apart.
pub(super) fn tick_step(m_per_col: f64, min_cols: f64) -> f64 {
    [0.5, 1.0, 2.0, 5.0, 10.0, 20.0]
        .into_iter()
        .find(|s| s / m_per_col >= min_cols)
        .unwrap_or(50.0)
}

/// The worst alarm level of any pair each drone is in.
fn drone_alarms(s: &Snapshot) -> Vec<AlarmLevel> {
    let mut levels = vec![AlarmLevel::Clear; s.drones.len()];
    for &(a, b, d) in &s.separations.pairs {
        let level = theme::classify(d, s.delta_m, s.alarm_margin_m);
        for i in [a, b] {
            if let Some(l) = levels.get_mut(i) {
                *l = (*l).max(level);
            }
        }
    }
    levels
}

pub fn render(area: Rect, buf: &mut Buffer, s: &Snapshot, ui: &UiState) {
    let proj = MapProjection::new(s, area);
    let (len_m, bar_cols) = scale_bar(proj.m_per_col(), f64::from(proj.inner.width / 4).max(3.0));
    let bar = format!(
        "├{}┤ {} m ",
        "─".repeat(bar_cols.saturating_sub(2)),
        format::trim_num(len_m)
    );
    let block = Block::bordered()
        .border_style(theme::dim())
        .title(Line::from(vec![
            Span::styled(" map ", theme::title()),
            Span::styled("top view  x→ y↑ ", theme::dim()),
        ]))
        .title_bottom(Line::from(Span::styled(bar, Style::new().fg(Color::Gray))));
    if proj.inner.width < 4 || proj.inner.height < 2 {
        Widget::render(block, area, buf);
        return;
    }
    let alarms = drone_alarms(s);
    let step = tick_step(proj.m_per_col(), 6.0);
    let half = s.delta_m / 2.0;
    let trails: Vec<Vec<(f64, f64)>> = s
        .drones
        .iter()
        .map(|d| d.trail_m.iter().map(|p| (p[0], p[1])).collect())
        .collect();
    let [left, right] = proj.x_bounds;
    let [bottom, top] = proj.y_bounds;

    let canvas = Canvas::default()
        .block(block)
        .marker(Marker::Braille)
        .x_bounds(proj.x_bounds)
        .y_bounds(proj.y_bounds)
        .paint(|ctx| {
            // Frame of reference: world axes and the arena box.
            ctx.draw(&CanvasLine::new(left, 0.0, right, 0.0, Color::DarkGray));
            ctx.draw(&CanvasLine::new(0.0, bottom, 0.0, top, Color::DarkGray));
            if let Some(a) = &s.arena {
                ctx.draw(&Rectangle {
                    x: a.x_m[0],
                    y: a.y_m[0],
                    width: a.x_m[1] - a.x_m[0],
                    height: a.y_m[1] - a.y_m[0],
                    color: Color::Gray,
                });
            }
            ctx.layer();
            for (i, trail) in trails.iter().enumerate() {
                ctx.draw(&Points {
                    coords: trail,
                    color: theme::drone_colour(i),
                });
            }
            for (i, d) in s.drones.iter().enumerate() {
                let colour = theme::drone_colour(i);
                if let (Some(p), Some(first)) = (d.position_m, d.plan_m.first()) {
                    ctx.draw(&CanvasLine::new(p[0], p[1], first[0], first[1], colour));
                }
                for w in d.plan_m.windows(2) {
                    ctx.draw(&CanvasLine::new(w[0][0], w[0][1], w[1][0], w[1][1], colour));
                }
            }
            ctx.layer();
            for (i, d) in s.drones.iter().enumerate() {
                let Some(p) = d.position_m else { continue };
                let keep_out = match alarms.get(i) {
                    Some(AlarmLevel::Violation) => theme::BAD,
                    Some(AlarmLevel::Warning) => theme::WARN,
                    _ => Color::DarkGray,
                };
                ctx.draw(&Circle {
                    x: p[0],
                    y: p[1],
                    radius: s.delta_m,
                    color: keep_out,
                });
                ctx.draw(&Circle {
                    x: p[0],
                    y: p[1],
                    radius: half,
                    color: theme::drone_colour(i),
                });
            }
        });
    Widget::render(canvas, area, buf);
    map_labels::render(buf, &proj, s, ui, step);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fitted_bounds_keep_metres_square() {
        for (cols, rows) in [(40u16, 10u16), (90, 40), (20, 30)] {
            let (x, y) = fit_bounds([-2.0, 2.0], [-1.0, 1.0], cols, rows);
            let m_per_col = (x[1] - x[0]) / f64::from(cols);
            let m_per_row = (y[1] - y[0]) / f64::from(rows);
            assert!((m_per_row / m_per_col - CELL_ASPECT).abs() < 1e-9);
            // The requested region stays inside.
            assert!(x[0] <= -2.0 && x[1] >= 2.0 && y[0] <= -1.0 && y[1] >= 1.0);
        }
    }

    #[test]
    fn scale_bar_picks_a_round_length_that_fits() {
        let (len, cols) = scale_bar(0.1, 12.0);
        assert_eq!(len, 1.0);
        assert_eq!(cols, 10);
        let (len, cols) = scale_bar(0.04, 10.0);
        assert_eq!(len, 0.25);
        assert!(cols <= 10);
    }
}
