//! Text on the map, drawn over the canvas: metre ticks along the bottom and left edges, each
//! target (`×`), and each drone's marker `●` at its position with its number beside it. When
//! drones are close the number moves to a free neighbouring cell, so every drone stays readable
//! exactly when separation matters. Cells come from [`MapProjection::cell`], the same rule the
//! canvas paints by.

use std::collections::HashSet;

use ratatui::buffer::Buffer;
use ratatui::style::{Modifier, Style};

use super::map::MapProjection;
use super::{UiState, format, theme};
use crate::mission::snapshot::{LinkState, Snapshot};

/// Where a number of `width` cells may go relative to its marker at `(x, y)`, best first.
fn candidates(x: i32, y: i32, width: i32) -> [(i32, i32); 8] {
    [
        (x + 1, y),
        (x - width, y),
        (x + 1, y - 1),
        (x + 1, y + 1),
        (x - width, y - 1),
        (x - width, y + 1),
        (x, y - 1),
        (x, y + 1),
    ]
}

/// The first candidate start whose `width` cells are inside `proj` and not taken.
fn place(
    proj: &MapProjection,
    taken: &HashSet<(u16, u16)>,
    (x, y): (u16, u16),
    width: u16,
) -> (u16, u16) {
    let inner = proj.inner;
    let fits = |&(cx, cy): &(i32, i32)| {
        cy >= i32::from(inner.y)
            && cy < i32::from(inner.bottom())
            && cx >= i32::from(inner.x)
            && cx + i32::from(width) <= i32::from(inner.right())
            && (0..i32::from(width)).all(|k| !taken.contains(&((cx + k) as u16, cy as u16)))
    };
    candidates(i32::from(x), i32::from(y), i32::from(width))
        .into_iter()
        .find(fits)
        .map(|(cx, cy)| (cx as u16, cy as u16))
        .unwrap_or((x.saturating_add(1), y))
}

fn ticks(buf: &mut Buffer, proj: &MapProjection, step_m: f64) {
    let inner = proj.inner;
    let [left, right] = proj.x_bounds;
    let [bottom, top] = proj.y_bounds;
    let bottom_row = inner.bottom().saturating_sub(1);
    let mut free_from = inner.x + 3; // leave the corner to the y ticks
    let mut t = (left / step_m).ceil() * step_m;
    while t <= right {
        let text = format::trim_num(t);
        if let Some((x, _)) = proj.cell(t, bottom) {
            let end = x + text.chars().count() as u16;
            if x >= free_from && end <= inner.right() {
                buf.set_string(x, bottom_row, &text, theme::dim());
                free_from = end + 1;
            }
        }
        t += step_m;
    }
    let mut t = (bottom / step_m).ceil() * step_m;
    while t <= top {
        if let Some((_, y)) = proj.cell(left, t)
            && y > inner.y
            && y + 1 < inner.bottom()
        {
            buf.set_string(inner.x, y, format::trim_num(t), theme::dim());
        }
        t += step_m;
    }
}

pub fn render(buf: &mut Buffer, proj: &MapProjection, s: &Snapshot, ui: &UiState, step_m: f64) {
    if proj.inner.width < 4 || proj.inner.height < 2 {
        return;
    }
    ticks(buf, proj, step_m);
    for (i, d) in s.drones.iter().enumerate() {
        if let Some((x, y)) = d.target_m.and_then(|[x, y]| proj.cell(x, y)) {
            buf.set_string(x, y, "×", Style::new().fg(theme::drone_colour(i)));
        }
    }
    let styles: Vec<Style> = s
        .drones
        .iter()
        .enumerate()
        .map(|(i, d)| {
            let mut style = Style::new()
                .fg(theme::drone_colour(i))
                .add_modifier(Modifier::BOLD);
            match d.link {
                LinkState::Failed(_) | LinkState::Lost(_) => style = style.fg(theme::BAD),
                LinkState::Excluded => style = style.fg(theme::DIM),
                _ => {}
            }
            if ui.selected == Some(i) {
                style = style.add_modifier(Modifier::REVERSED);
            }
            style
        })
        .collect();
    let markers: Vec<Option<(u16, u16)>> = s
        .drones
        .iter()
        .map(|d| d.position_m.and_then(|p| proj.cell(p[0], p[1])))
        .collect();
    let mut taken: HashSet<(u16, u16)> = markers.iter().flatten().copied().collect();
    for (i, cell) in markers.iter().enumerate() {
        let Some((x, y)) = *cell else { continue };
        buf.set_string(x, y, "●", styles[i]);
        let number = (i + 1).to_string();
        let width = number.chars().count() as u16;
        let (nx, ny) = place(proj, &taken, (x, y), width);
        for k in 0..width {
            taken.insert((nx + k, ny));
        }
        buf.set_stringn(
            nx,
            ny,
            &number,
            usize::from(proj.inner.right().saturating_sub(nx)),
            styles[i],
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ratatui::layout::Rect;

    fn proj() -> MapProjection {
        MapProjection {
            x_bounds: [0.0, 1.0],
            y_bounds: [0.0, 1.0],
            inner: Rect::new(0, 0, 20, 10),
        }
    }

    #[test]
    fn numbers_go_right_of_the_marker_when_free() {
        let taken: HashSet<_> = [(5, 5)].into_iter().collect();
        assert_eq!(place(&proj(), &taken, (5, 5), 1), (6, 5));
    }

    #[test]
    fn numbers_step_aside_for_a_close_neighbour() {
        // Two markers side by side: the second number cannot go on the first marker.
        let taken: HashSet<_> = [(5, 5), (6, 5)].into_iter().collect();
        assert_eq!(place(&proj(), &taken, (5, 5), 1), (4, 5));
        let taken: HashSet<_> = [(5, 5), (6, 5), (4, 5)].into_iter().collect();
        assert_eq!(place(&proj(), &taken, (5, 5), 1), (6, 4));
    }

    #[test]
    fn numbers_stay_inside_the_map() {
        let taken: HashSet<_> = [(19, 0)].into_iter().collect();
        assert_eq!(place(&proj(), &taken, (19, 0), 1), (18, 0));
    }
}
