//! Screen layout: where each panel goes for a terminal size and a fleet size. Pure (a `Rect`
//! in, `Rect`s out) so sizes are tested without drawing.
//!
//! Priorities, top to bottom: header, separation banner, fleet rows and key bar are always
//! placed (the fleet gets every row it needs before anything else); the map, heights,
//! separations, planner and events share what is left and are dropped when too small.
//! From [`WIDE_COLS`] columns the side column widens and the events move beside the map.

use ratatui::layout::{Constraint, Layout, Rect};

/// Terminal width from which the wide arrangement is used, columns.
pub const WIDE_COLS: u16 = 120;

/// Where every panel goes; `None` = not shown at this size.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Areas {
    pub header: Rect,
    pub banner: Rect,
    pub fleet: Rect,
    pub map: Option<Rect>,
    pub heights: Option<Rect>,
    pub separations: Option<Rect>,
    pub planner: Option<Rect>,
    pub events: Option<Rect>,
    pub keys: Rect,
}

/// Lay out the console for `area` and `n_drones` fleet rows.
pub fn plan_layout(area: Rect, n_drones: usize) -> Areas {
    let header_h = if area.height >= 16 { 2 } else { 1 };
    let fixed = header_h + 2; // banner + key bar
    let fleet_want = (n_drones.max(1) as u16).saturating_add(3); // borders + column header
    let fleet_h = fleet_want.min(area.height.saturating_sub(fixed));
    let [header, banner, fleet, body, keys] = Layout::vertical([
        Constraint::Length(header_h),
        Constraint::Length(1),
        Constraint::Length(fleet_h),
        Constraint::Fill(1),
        Constraint::Length(1),
    ])
    .areas(area);
    let mut areas = Areas {
        header,
        banner,
        fleet,
        keys,
        ..Areas::default()
    };
    if body.height < 5 || body.width < 20 {
        return areas;
    }
    if area.width >= WIDE_COLS {
        wide_body(body, n_drones, &mut areas);
    } else {
        compact_body(body, n_drones, &mut areas);
    }
    areas
}

/// Side panel width for the heights view of `n` drones, columns.
fn heights_width(n: usize) -> u16 {
    (2 * n.clamp(1, 12) as u16 + 7).max(11)
}

/// Split a map area into map + heights when wide enough.
fn with_heights(map: Rect, n: usize, areas: &mut Areas) {
    let hw = heights_width(n);
    if map.width >= hw + 24 && map.height >= 6 {
        let [m, h] = Layout::horizontal([Constraint::Fill(1), Constraint::Length(hw)]).areas(map);
        areas.map = Some(m);
        areas.heights = Some(h);
    } else {
        areas.map = Some(map);
    }
}

fn compact_body(body: Rect, n: usize, areas: &mut Areas) {
    let events_h = match body.height {
        h if h >= 16 => 5,
        h if h >= 12 => 3,
        _ => 0,
    };
    let [top, events] =
        Layout::vertical([Constraint::Fill(1), Constraint::Length(events_h)]).areas(body);
    if events_h > 0 {
        areas.events = Some(events);
    }
    let side_w = (body.width * 9 / 20).clamp(30, 46);
    if body.width < side_w + 24 {
        // Too narrow for a map beside the lists: lists only.
        stack_side(top, areas);
        return;
    }
    let [map, side] =
        Layout::horizontal([Constraint::Fill(1), Constraint::Length(side_w)]).areas(top);
    with_heights(map, n, areas);
    stack_side(side, areas);
}

/// Separations above the planner in a side column.
fn stack_side(side: Rect, areas: &mut Areas) {
    if side.height >= 8 {
        let [sep, plan] =
            Layout::vertical([Constraint::Fill(1), Constraint::Length(5)]).areas(side);
        areas.separations = Some(sep);
        areas.planner = Some(plan);
    } else {
        areas.separations = Some(side);
    }
}

fn wide_body(body: Rect, n: usize, areas: &mut Areas) {
    let side_w = (body.width * 2 / 5).clamp(50, 72);
    let [map, side] =
        Layout::horizontal([Constraint::Fill(1), Constraint::Length(side_w)]).areas(body);
    with_heights(map, n, areas);
    let events_h = (side.height / 4).clamp(4, 14);
    let [sep, plan, events] = Layout::vertical([
        Constraint::Fill(1),
        Constraint::Length(6),
        Constraint::Length(events_h),
    ])
    .areas(side);
    areas.separations = Some(sep);
    areas.planner = Some(plan);
    areas.events = Some(events);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn contains(outer: Rect, inner: Rect) -> bool {
        inner.x >= outer.x
            && inner.y >= outer.y
            && inner.right() <= outer.right()
            && inner.bottom() <= outer.bottom()
    }

    #[test]
    fn small_terminal_keeps_every_fleet_row_and_the_banner() {
        let area = Rect::new(0, 0, 80, 24);
        let a = plan_layout(area, 3);
        assert_eq!(a.fleet.height, 6, "3 rows + header + 2 borders");
        assert_eq!(a.banner.height, 1);
        assert_eq!(a.keys.y, 23);
        assert!(a.map.is_some() && a.separations.is_some() && a.planner.is_some());
        for r in [a.map, a.heights, a.separations, a.planner, a.events]
            .into_iter()
            .flatten()
        {
            assert!(contains(area, r), "{r:?} outside the screen");
        }
    }

    #[test]
    fn nine_drones_on_a_small_terminal_still_get_their_rows() {
        let a = plan_layout(Rect::new(0, 0, 80, 24), 9);
        assert_eq!(a.fleet.height, 12);
        assert_eq!(a.keys.y, 23);
    }

    #[test]
    fn panels_never_overlap() {
        for (w, h, n) in [
            (80, 24, 3),
            (160, 48, 3),
            (120, 30, 6),
            (60, 16, 2),
            (200, 60, 9),
        ] {
            let a = plan_layout(Rect::new(0, 0, w, h), n);
            let all: Vec<Rect> = [
                Some(a.header),
                Some(a.banner),
                Some(a.fleet),
                a.map,
                a.heights,
            ]
            .into_iter()
            .chain([a.separations, a.planner, a.events, Some(a.keys)])
            .flatten()
            .filter(|r| !r.is_empty())
            .collect();
            for (i, r) in all.iter().enumerate() {
                for s in &all[i + 1..] {
                    assert!(!r.intersects(*s), "{w}x{h}: {r:?} overlaps {s:?}");
                }
            }
        }
    }

    #[test]
    fn tiny_terminal_drops_the_body_not_the_essentials() {
        let a = plan_layout(Rect::new(0, 0, 40, 10), 3);
        assert_eq!(a.header.height, 1);
        assert_eq!(a.banner.height, 1);
        assert_eq!(a.fleet.height, 6);
        assert!(a.map.is_none());
    }
}
