//! Whole-screen renders: nothing essential is cut on 80×24, larger terminals give the map and
//! charts more room, and review snapshots draw with their own header and keys.

mod ui_support;

use cfswarm::mission::snapshot::{AlarmLevel, LinkState, ReviewView};
use cfswarm::ui::{MapProjection, UiState, plan_layout};
use ratatui::layout::Rect;
use ui_support::*;

#[test]
fn small_terminal_keeps_everything_essential() {
    let mut s = sample();
    s.drones[0].link = LinkState::Lost("no packets for 1.2 s".into());
    s.drones[1].position_m = Some([0.5, -0.25, 0.52]);
    s.separations = separations(&s.drones, s.delta_m, s.alarm_margin_m);
    assert_eq!(s.separations.alarm, AlarmLevel::Violation);
    let buf = render(&s, &UiState::default(), 80, 24);
    let rows = lines(&buf);
    let text = screen(&buf);

    assert!(
        rows[0].contains("ON-BOARD") && rows[0].contains("FLYING"),
        "{}",
        rows[0]
    );
    assert!(rows[0].contains("t 00:42.1"));
    assert!(rows[2].contains("SEPARATION VIOLATION"), "{}", rows[2]);
    for (i, name) in ["cf1", "cf2", "cf3"].iter().enumerate() {
        assert!(
            rows.iter()
                .any(|r| r.contains(&format!("{} {name} ", i + 1))),
            "fleet row of {name}:\n{text}"
        );
    }
    assert!(
        row_with(&buf, "1 cf1 ").is_some_and(|r| r.contains("LOST") && r.contains("no packets"))
    );
    assert!(rows[23].contains("space = STOP ALL"), "{}", rows[23]);
    assert!(
        rows[23].contains("? help") && rows[23].contains("q quit"),
        "{}",
        rows[23]
    );
    for title in [" map ", " z m ", " separations ", " planner ", " events "] {
        assert!(text.contains(title), "{title} panel:\n{text}");
    }
    // Every drone is on the map with its number next to its marker, even the two that are
    // 0.15 m apart (closer than one cell here).
    let map = plan_layout(Rect::new(0, 0, 80, 24), 3)
        .map
        .expect("map shown");
    let proj = MapProjection::new(&s, map);
    for (i, d) in s.drones.iter().enumerate() {
        let p = d.position_m.expect("positions");
        let (x, y) = proj.cell(p[0], p[1]).expect("inside the map");
        assert_eq!(
            buf[(x, y)].symbol(),
            "●",
            "marker of drone {}\n{text}",
            i + 1
        );
        let digit = (i + 1).to_string();
        let near = (x.saturating_sub(1)..=x + 1)
            .any(|cx| (y.saturating_sub(1)..=y + 1).any(|cy| buf[(cx, cy)].symbol() == digit));
        assert!(near, "number {digit} beside its marker:\n{text}");
    }
}

#[test]
fn nine_drones_fit_on_a_small_terminal() {
    let mut s = sample();
    s.drones = (0..9)
        .map(|i| {
            let x = -1.2 + 0.3 * i as f64;
            flying(
                &format!("cf{}", i + 1),
                &format!("sim://{i}"),
                [x, 0.0, 0.5],
                [x, 0.5],
            )
        })
        .collect();
    s.separations = separations(&s.drones, s.delta_m, s.alarm_margin_m);
    let buf = render(&s, &UiState::default(), 80, 24);
    let rows = lines(&buf);
    for i in 0..9 {
        assert!(
            rows.iter()
                .any(|r| r.contains(&format!("{} cf{} ", i + 1, i + 1))),
            "row of cf{}:\n{}",
            i + 1,
            screen(&buf)
        );
    }
    assert!(rows[2].contains("SEPARATION"), "banner stays: {}", rows[2]);
    assert!(rows[23].contains("STOP ALL"));
}

#[test]
fn large_terminal_grows_the_map_and_shows_the_wide_columns() {
    let s = sample();
    let small = plan_layout(Rect::new(0, 0, 80, 24), 3);
    let large = plan_layout(Rect::new(0, 0, 160, 48), 3);
    let area = |r: Option<Rect>| r.map(|r| r.area()).unwrap_or(0);
    assert!(area(large.map) > 4 * area(small.map));
    assert!(area(large.separations) > 2 * area(small.separations));

    let buf = render(&s, &UiState::default(), 160, 48);
    let text = screen(&buf);
    for col in ["uri", "pps up/dn", "battery", "x,y,z m"] {
        assert!(text.contains(col), "{col} column");
    }
    assert!(text.contains("min over time"), "chart on a large terminal");
    assert!(lines(&buf)[47].contains("x N exclude"), "full key bar");
}

#[test]
fn review_snapshot_draws_playback_state() {
    let mut s = sample();
    s.review = Some(ReviewView {
        file: "logs/flight-20260101-120000.mcap".into(),
        duration_s: 100.0,
        playing: false,
        speed: 0.5,
    });
    for (w, h) in [(80, 24), (160, 48)] {
        let buf = render(&s, &UiState::default(), w, h);
        let rows = lines(&buf);
        assert!(
            rows[0].contains("review") && rows[0].contains("ON-BOARD"),
            "{}",
            rows[0]
        );
        assert!(rows[1].contains("‖ paused ×0.50"), "{}", rows[1]);
        assert!(rows[1].contains("00:42.1 / 01:40.0"), "{}", rows[1]);
        let keys = &rows[usize::from(h) - 1];
        assert!(
            keys.contains("space play/pause") && !keys.contains("STOP ALL"),
            "{keys}"
        );
        assert!(keys.contains("q quit"));
        assert!(row_with(&buf, "1 cf1 ").is_some(), "fleet rows in review");
    }
    let mut playing = s.clone();
    if let Some(r) = playing.review.as_mut() {
        r.playing = true;
        r.speed = 4.0;
    }
    let buf = render(&playing, &UiState::default(), 80, 24);
    assert!(lines(&buf)[1].contains("▶ playing ×4.00"));
}

#[test]
fn print_sample_screens() {
    // Not an assertion of looks: the renders the report quotes, and a check they are complete.
    for (w, h) in [(80u16, 24u16), (160, 48)] {
        let buf = render(&sample(), &UiState::default(), w, h);
        let text = screen(&buf);
        println!("--- {w}x{h} ---\n{text}");
        assert_eq!(lines(&buf).len(), usize::from(h));
        assert!(text.contains("cf3"));
    }
}
