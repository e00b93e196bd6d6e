//! Console panels rendered through `ui::draw` on a `TestBackend`: what each panel shows for
//! known snapshots.

mod ui_support;

use cfswarm::mission::snapshot::{
    AlarmLevel, DroneView, EstimatorView, EventLevel, LinkState, Phase,
};
use cfswarm::profile::FlightMode;
use cfswarm::ui::{MapProjection, UiState, plan_layout};
use ratatui::layout::Rect;
use ratatui::style::Color;
use ui_support::*;

#[test]
fn fleet_rows_show_state_reason_stage_and_exclusion() {
    let mut s = sample();
    s.drones[0].link = LinkState::Failed("no ack after 3 tries".into());
    s.drones[1].link = LinkState::Connecting("TOC log 120/300".into());
    s.drones[2].link = LinkState::Excluded;
    let buf = render(&s, &UiState::default(), 100, 30);

    let row = row_with(&buf, "1 cf1 ").expect("cf1 row");
    assert!(
        row.contains("FAILED") && row.contains("no ack after 3 tries"),
        "{row}"
    );
    let row = row_with(&buf, "2 cf2 ").expect("cf2 row");
    assert!(
        row.contains("connecting") && row.contains("TOC log 120/300"),
        "{row}"
    );
    let row = row_with(&buf, " cf3 ").expect("cf3 row");
    assert!(
        row.contains("excluded") && row.contains("x 3 takes it back"),
        "{row}"
    );
    assert!(screen(&buf).contains("0/3 connected 1 down"));

    // A failed drone's name and state are red; an excluded row is greyed out.
    let (x, y) = find(&buf, "FAILED").expect("FAILED cell");
    assert_eq!(buf[(x, y)].fg, Color::Red);
    let (x, y) = find(&buf, "excluded").expect("excluded cell");
    assert_eq!(buf[(x, y)].fg, Color::DarkGray);
}

#[test]
fn fleet_rows_show_link_battery_and_command_with_units() {
    let mut s = sample();
    s.drones[1].battery_v = Some(3.05);
    s.drones[1].battery_state = "low".into();
    s.drones[2].ack_rate = Some(0.71);
    s.drones[2].latency_ms = Some(14.2);
    s.drones[2].estimator = EstimatorView::TimedOut;
    let buf = render(&s, &UiState::default(), 160, 48);

    let row = row_with(&buf, " cf1 ").expect("cf1 row");
    for part in [
        "sim://0",
        "connected",
        "98%",
        "3.2ms",
        "120/310",
        "3.92V",
        "flying",
        "ok",
    ] {
        assert!(row.contains(part), "{part:?} missing in {row}");
    }
    assert!(row.contains("v (0.21, -0.10) m/s z 0.50 m"), "{row}");
    assert!(row.contains("-0.60  0.00 0.50"), "position in m: {row}");

    let (x, y) = find(&buf, "3.05V").expect("low battery cell");
    assert_eq!(buf[(x, y)].fg, Color::Yellow, "low battery is yellow");
    let (x, y) = find(&buf, "71%").expect("weak ack cell");
    assert_eq!(buf[(x, y)].fg, Color::Yellow, "weak link is yellow");
    let (x, y) = find(&buf, "14ms").expect("slow link cell");
    assert_eq!(buf[(x, y)].fg, Color::Yellow);
    assert!(row_with(&buf, " cf3 ").is_some_and(|r| r.contains("TIMEOUT")));
}

#[test]
fn selected_drone_is_marked_in_the_fleet_and_named_in_the_key_bar() {
    let s = sample();
    let ui = UiState {
        selected: Some(1),
        ..UiState::default()
    };
    let buf = render(&s, &ui, 100, 30);
    assert!(row_with(&buf, " cf2 ").is_some_and(|r| r.contains("▶2")));
    assert!(row_with(&buf, " cf1 ").is_some_and(|r| !r.contains('▶')));
    assert!(lines(&buf)[29].contains("selected cf2"));
}

/// One drone on a quiet map, for exact geometry.
fn lone_drone(pos: [f64; 3]) -> cfswarm::mission::snapshot::Snapshot {
    let mut s = sample();
    let mut d = flying("cf1", "sim://0", pos, [pos[0], pos[1]]);
    d.plan_m.clear();
    d.trail_m.clear();
    d.target_m = None;
    s.drones = vec![d];
    s.separations = separations(&s.drones, s.delta_m, s.alarm_margin_m);
    s
}

#[test]
fn map_puts_labels_where_the_positions_are() {
    let s = sample();
    let buf = render(&s, &UiState::default(), 160, 48);
    let map = plan_layout(Rect::new(0, 0, 160, 48), 3)
        .map
        .expect("map shown");
    let proj = MapProjection::new(&s, map);
    let mut cells = Vec::new();
    for (i, d) in s.drones.iter().enumerate() {
        let p = d.position_m.expect("sample drones have positions");
        let (x, y) = proj.cell(p[0], p[1]).expect("inside the map");
        assert_eq!(buf[(x, y)].symbol(), "●", "drone {i} marker");
        assert_eq!(
            buf[(x + 1, y)].symbol(),
            format!("{}", i + 1),
            "drone {i} number"
        );
        let colours = [Color::Cyan, Color::Magenta, Color::LightBlue];
        assert_eq!(buf[(x, y)].fg, colours[i], "drone {i} colour");
        cells.push((x, y));
    }
    // cf1 (x −0.6) is left of cf2 (x 0.4); cf2 (y 0.5) is above cf3 (y −0.4).
    assert!(cells[0].0 < cells[1].0);
    assert!(cells[1].1 < cells[2].1);
    // Targets are marked.
    let (tx, ty) = proj.cell(-0.8, 0.4).expect("target inside");
    assert_eq!(buf[(tx, ty)].symbol(), "×");
    // Axis names and the scale bar.
    let text = screen(&buf);
    assert!(text.contains("x→ y↑"));
    assert!(text.contains("┤ 1 m"), "scale bar in metres");
}

#[test]
fn map_metres_are_square_on_screen() {
    let s = sample();
    for (w, h) in [(80, 24), (160, 48), (120, 60)] {
        let map = plan_layout(Rect::new(0, 0, w, h), 3)
            .map
            .expect("map shown");
        let proj = MapProjection::new(&s, map);
        let ratio = proj.m_per_row() / proj.m_per_col();
        assert!((ratio - 2.0).abs() < 1e-9, "{w}x{h}: {ratio}");
        // The whole arena is in view.
        assert!(proj.x_bounds[0] <= -1.5 && proj.x_bounds[1] >= 1.5);
        assert!(proj.y_bounds[0] <= -1.5 && proj.y_bounds[1] >= 1.5);
    }
}

fn is_braille(sym: &str) -> bool {
    sym.chars()
        .next()
        .is_some_and(|c| ('\u{2801}'..='\u{28FF}').contains(&c))
}

/// A braille cell of colour `fg` within one cell of `(x, y)`.
fn braille_near(buf: &ratatui::buffer::Buffer, (x, y): (u16, u16), fg: Color) -> bool {
    (x.saturating_sub(1)..=x + 1).any(|cx| {
        (y.saturating_sub(1)..=y + 1).any(|cy| {
            let c = &buf[(cx, cy)];
            is_braille(c.symbol()) && c.fg == fg
        })
    })
}

#[test]
fn map_draws_both_safety_circles_around_a_drone() {
    let s = lone_drone([0.5, 0.5, 0.5]);
    let buf = render(&s, &UiState::default(), 160, 48);
    let map = plan_layout(Rect::new(0, 0, 160, 48), 1)
        .map
        .expect("map shown");
    let proj = MapProjection::new(&s, map);
    let delta = s.delta_m;
    // Δ (keep-out, grey while clear) and Δ/2 (the drone's own disc, its colour), left and right.
    for dx in [delta, -delta] {
        let cell = proj.cell(0.5 + dx, 0.5).expect("inside");
        assert!(
            braille_near(&buf, cell, Color::DarkGray),
            "Δ circle at dx {dx}"
        );
    }
    for dx in [delta / 2.0, -delta / 2.0] {
        let cell = proj.cell(0.5 + dx, 0.5).expect("inside");
        assert!(
            braille_near(&buf, cell, Color::Cyan),
            "Δ/2 circle at dx {dx}"
        );
    }
    // Between the circles there is nothing.
    let (x, y) = proj.cell(0.5 + 0.75 * delta, 0.5).expect("inside");
    assert_eq!(buf[(x, y)].symbol(), " ", "gap between Δ/2 and Δ");
}

#[test]
fn map_colours_the_keep_out_circle_of_drones_in_a_violating_pair() {
    let mut s = sample();
    s.drones[1].position_m = Some([0.5, -0.2, 0.5]); // 0.2 m from cf3
    s.separations = separations(&s.drones, s.delta_m, s.alarm_margin_m);
    assert_eq!(s.separations.alarm, AlarmLevel::Violation);
    let buf = render(&s, &UiState::default(), 160, 48);
    let map = plan_layout(Rect::new(0, 0, 160, 48), 3)
        .map
        .expect("map shown");
    let proj = MapProjection::new(&s, map);
    let cell = proj.cell(-0.6 - s.delta_m, 0.0).expect("inside");
    assert!(braille_near(&buf, cell, Color::DarkGray), "cf1 is clear");
    let cell = proj.cell(0.5 + s.delta_m, -0.4).expect("inside");
    assert!(braille_near(&buf, cell, Color::Red), "cf3 is in violation");
}

#[test]
fn heights_show_each_drone_against_the_flight_height() {
    let mut s = sample();
    s.drones[1].position_m = Some([0.4, 0.5, 0.0]); // on the floor
    let buf = render(&s, &UiState::default(), 160, 48);
    let area = plan_layout(Rect::new(0, 0, 160, 48), 3)
        .heights
        .expect("heights shown");
    let text: Vec<String> = lines(&buf)
        .iter()
        .map(|l| {
            l.chars()
                .skip(area.x as usize)
                .take(area.width as usize)
                .collect()
        })
        .collect();
    let panel = text[area.y as usize..(area.y + area.height) as usize].join("\n");
    assert!(panel.contains("z m"));
    assert!(
        panel.contains("0.5╌"),
        "flight height line labelled 0.5 m:\n{panel}"
    );
    assert!(panel.contains("1 2 3"), "drone numbers:\n{panel}");
    // Bars: drones 1 and 3 reach above the floor row, drone 2 does not.
    let floor_row = &text[(area.y + area.height - 3) as usize];
    let bars: Vec<char> = floor_row.chars().collect();
    let col = |i: usize| bars[5 + 1 + 2 * i];
    assert_eq!(col(0), '█');
    assert_eq!(col(1), ' ');
    assert_eq!(col(2), '█');
}

#[test]
fn separations_list_closest_pair_first_with_a_chart() {
    let s = sample();
    let buf = render(&s, &UiState::default(), 160, 48);
    let text = screen(&buf);
    let rows: Vec<usize> = ["cf2–cf3", "cf1–cf2", "cf1–cf3"]
        .iter()
        .map(|p| {
            lines(&buf)
                .iter()
                .position(|l| l.contains(&format!("{p}  ")))
                .unwrap_or_else(|| panic!("{p} listed:\n{text}"))
        })
        .collect();
    assert!(
        rows[0] < rows[1] && rows[1] < rows[2],
        "sorted closest first: {rows:?}"
    );
    assert!(row_with(&buf, "cf2–cf3  ").is_some_and(|r| r.contains("0.91 m")));
    assert!(text.contains("min 0.91 m · Δ 0.33 · warn < 0.38"));
    assert!(text.contains("min over time"), "chart legend");
    assert!(
        text.contains("-42 s") && text.contains("now"),
        "chart time axis"
    );
    // The Δ line is drawn in red inside the chart.
    let sep = plan_layout(Rect::new(0, 0, 160, 48), 3)
        .separations
        .expect("panel");
    let red_braille = (sep.y..sep.bottom())
        .flat_map(|y| (sep.x..sep.right()).map(move |x| (x, y)))
        .any(|(x, y)| is_braille(buf[(x, y)].symbol()) && buf[(x, y)].fg == Color::Red);
    assert!(red_braille, "Δ line in the chart");
}

#[test]
fn banner_raises_warning_and_violation() {
    let mut s = sample();
    s.drones[1].position_m = Some([0.5, -0.05, 0.52]); // 0.35 m from cf3: warning
    s.separations = separations(&s.drones, s.delta_m, s.alarm_margin_m);
    assert_eq!(s.separations.alarm, AlarmLevel::Warning);
    let buf = render(&s, &UiState::default(), 80, 24);
    let banner = &lines(&buf)[2];
    assert!(
        banner.contains("SEPARATION WARNING") && banner.contains("cf2–cf3 0.35 m"),
        "{banner}"
    );
    assert_eq!(buf[(0, 2)].bg, Color::Yellow);
    assert_eq!(buf[(79, 2)].bg, Color::Yellow, "the whole row");

    s.drones[1].position_m = Some([0.5, -0.25, 0.52]); // 0.15 m: violation
    s.separations = separations(&s.drones, s.delta_m, s.alarm_margin_m);
    let buf = render(&s, &UiState::default(), 80, 24);
    let banner = &lines(&buf)[2];
    assert!(
        banner.contains("SEPARATION VIOLATION") && banner.contains("< Δ 0.33 m"),
        "{banner}"
    );
    assert_eq!(buf[(0, 2)].bg, Color::Red);

    let s = sample();
    let buf = render(&s, &UiState::default(), 80, 24);
    assert!(lines(&buf)[2].contains("separation ok"));
    assert_eq!(buf[(0, 2)].bg, Color::Reset);
}

#[test]
fn planner_panel_shows_holding_timing_and_residuals() {
    let mut s = sample();
    s.planner.holding = true;
    s.planner.status = "infeasible (holding)".into();
    s.planner.deadline_misses = 3;
    s.planner.primal_residual = Some(1.2e-3);
    s.planner.dual_residual = Some(3.4e-4);
    let buf = render(&s, &UiState::default(), 160, 48);
    let text = screen(&buf);
    assert!(
        text.contains("RUNNING  HOLDING  infeasible (holding)"),
        "{text}"
    );
    assert!(text.contains("solve 12.3 p50 10.1 p99 25.0/100ms"));
    assert!(text.contains("iter 14 calls 1 234 late 3"));
    assert!(text.contains("ADMM r_p 1.2e-3 r_d 3.4e-4"));
    let (x, y) = find(&buf, "HOLDING").expect("holding flag");
    assert_eq!(buf[(x, y)].bg, Color::Yellow);

    s.planner.running = false;
    s.planner.holding = false;
    let buf = render(&s, &UiState::default(), 80, 24);
    assert!(screen(&buf).contains("STOPPED"));
}

#[test]
fn header_keeps_mode_visible_at_every_width() {
    let mut s = sample();
    for w in [40, 60, 80, 160] {
        let buf = render(&s, &UiState::default(), w, 24);
        assert!(
            lines(&buf)[0].contains("ON-BOARD"),
            "{w} cols: {}",
            lines(&buf)[0]
        );
    }
    s.mode = FlightMode::Offboard;
    s.phase = Phase::Stopped;
    let buf = render(&s, &UiState::default(), 80, 24);
    let top = &lines(&buf)[0];
    assert!(
        top.contains("OFF-BOARD") && top.contains("STOPPED") && top.contains("t 00:42.1"),
        "{top}"
    );
    let second = &lines(&buf)[1];
    assert!(
        second.contains("formation 2/4 triangle 4.2/10 s"),
        "{second}"
    );
    assert!(second.contains("REC 123 456 msg 0 drop"), "{second}");
}

#[test]
fn events_show_the_newest_lines_coloured_by_level() {
    let mut s = sample();
    s.events
        .push(event(41.0, EventLevel::Error, "cf3 link lost"));
    let buf = render(&s, &UiState::default(), 80, 24);
    let text = screen(&buf);
    assert!(text.contains("00:41.0 ERROR cf3 link lost"), "{text}");
    assert!(
        !text.contains("cf1 connected (TOC"),
        "oldest lines give way"
    );
    let (x, y) = find(&buf, "cf3 link lost").expect("error line");
    assert_eq!(buf[(x, y)].fg, Color::Red);
}

#[test]
fn help_overlay_lists_every_key() {
    let ui = UiState {
        help_open: true,
        ..UiState::default()
    };
    let s = sample();
    let buf = render(&s, &ui, 100, 40);
    let text = screen(&buf);
    assert!(text.contains("keys: live flight"));
    for b in cfswarm::ui::LIVE_KEYS.iter().filter(|b| b.in_overlay) {
        let row =
            row_with(&buf, b.help).unwrap_or_else(|| panic!("{:?} in overlay:\n{text}", b.help));
        assert!(row.contains(b.label), "{row}");
    }
    // The banner stays visible above the overlay.
    assert!(lines(&buf)[2].contains("separation ok"));

    let mut review = sample();
    review.review = Some(Default::default());
    let buf = render(&review, &ui, 100, 40);
    assert!(screen(&buf).contains("keys: review"));
    for b in cfswarm::ui::REVIEW_KEYS.iter().filter(|b| b.in_overlay) {
        assert!(row_with(&buf, b.help).is_some(), "{:?}", b.help);
    }
}

#[test]
fn unknown_drone_indices_and_empty_fleets_do_not_break_drawing() {
    let mut s = sample();
    s.separations.pairs.push((7, 9, f64::NAN));
    s.separations.min = Some((7, 9, 0.1));
    s.drones.push(DroneView::default());
    s.separations.history.push((f64::NAN, 1.0));
    let buf = render(
        &s,
        &UiState {
            selected: Some(12),
            ..UiState::default()
        },
        80,
        24,
    );
    assert!(screen(&buf).contains("#8–#10"));
    let mut empty = sample();
    empty.drones.clear();
    empty.separations = Default::default();
    empty.arena = None;
    let buf = render(&empty, &UiState::default(), 80, 24);
    assert!(screen(&buf).contains("no drones in this profile"));
    for (w, h) in [(1, 1), (10, 3), (20, 8)] {
        let _ = render(&s, &UiState::default(), w, h);
    }
}
