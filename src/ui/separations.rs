//! Separations: the alarm banner (always on screen, one row under the header) and the panel
//! with every pairwise distance, closest first, and a chart of the minimum over time against Δ
//! and Δ + margin. Distances in metres; the mission's monitor decides the alarm level, the
//! panel only colours individual pairs with the same thresholds.

use ratatui::buffer::Buffer;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Block, Chart, Dataset, GraphType, Paragraph, Widget};

use super::theme;
use crate::mission::snapshot::{AlarmLevel, Snapshot};

/// The name of drone `i`, or `#i+1` when the snapshot has no such drone.
fn name(s: &Snapshot, i: usize) -> String {
    s.drones
        .get(i)
        .map(|d| d.name.clone())
        .unwrap_or_else(|| format!("#{}", i + 1))
}

fn pair_label(s: &Snapshot, a: usize, b: usize) -> String {
    format!("{}–{}", name(s, a), name(s, b))
}

/// Every pair, closest first (NaN distances last).
pub fn sorted_pairs(s: &Snapshot) -> Vec<(usize, usize, f64)> {
    let mut pairs = s.separations.pairs.clone();
    pairs.sort_by(|x, y| {
        let key = |d: f64| if d.is_nan() { f64::INFINITY } else { d };
        key(x.2).total_cmp(&key(y.2))
    });
    pairs
}

/// The banner text for the snapshot's alarm level.
pub fn banner_text(s: &Snapshot) -> String {
    let sep = &s.separations;
    let lowest = sep
        .min_so_far_m
        .map(|m| format!("   lowest so far {m:.2} m"))
        .unwrap_or_default();
    let closest = sep
        .min
        .map(|(a, b, d)| format!("{} {d:.2} m", pair_label(s, a, b)));
    match (sep.alarm, closest) {
        (AlarmLevel::Violation, c) => format!(
            " ■ SEPARATION VIOLATION  {} < Δ {:.2} m{lowest} ",
            c.unwrap_or_default(),
            s.delta_m
        ),
        (AlarmLevel::Warning, c) => format!(
            " ▲ SEPARATION WARNING  {} < Δ+margin {:.2} m (Δ {:.2} m){lowest} ",
            c.unwrap_or_default(),
            s.delta_m + s.alarm_margin_m,
            s.delta_m
        ),
        (AlarmLevel::Clear, Some(c)) => format!(
            " separation ok · closest {c} · Δ {:.2} m{lowest}",
            s.delta_m
        ),
        (AlarmLevel::Clear, None) => format!(" separation: no pairs yet · Δ {:.2} m", s.delta_m),
    }
}

pub fn render_banner(area: Rect, buf: &mut Buffer, s: &Snapshot) {
    if area.is_empty() {
        return;
    }
    let style = theme::alarm_banner(s.separations.alarm);
    if s.separations.alarm != AlarmLevel::Clear {
        buf.set_style(area, style);
    }
    Paragraph::new(Line::from(Span::styled(banner_text(s), style))).render(area, buf);
}

pub fn render_panel(area: Rect, buf: &mut Buffer, s: &Snapshot) {
    let border = match s.separations.alarm {
        AlarmLevel::Clear => theme::dim(),
        AlarmLevel::Warning => Style::new().fg(theme::WARN),
        AlarmLevel::Violation => Style::new().fg(theme::BAD),
    };
    let block = Block::bordered()
        .border_style(border)
        .title(Span::styled(" separations ", theme::title()));
    let inner = block.inner(area);
    Widget::render(block, area, buf);
    if inner.is_empty() {
        return;
    }
    let pairs = sorted_pairs(s);
    let chart_h = if inner.height >= 9 {
        inner.height * 3 / 5
    } else {
        0
    };
    let [list_area, chart_area] =
        Layout::vertical([Constraint::Fill(1), Constraint::Length(chart_h)]).areas(inner);

    let mut lines = vec![summary(s)];
    let room = usize::from(list_area.height).saturating_sub(1);
    let shown = if pairs.len() > room && room > 0 {
        room - 1
    } else {
        room
    };
    for &(a, b, d) in pairs.iter().take(shown) {
        let style = theme::separation(d, s.delta_m, s.alarm_margin_m);
        lines.push(Line::from(vec![
            Span::styled(format!("{:<11}", pair_label(s, a, b)), style),
            Span::styled(format!("{d:>6.2} m"), style),
            Span::styled(format!("  Δ{:+.2}", d - s.delta_m), theme::dim()),
        ]));
    }
    if pairs.len() > shown && room > 0 {
        lines.push(Line::from(Span::styled(
            format!("… {} more pairs", pairs.len() - shown),
            theme::dim(),
        )));
    }
    Paragraph::new(lines).render(list_area, buf);
    if chart_h > 0 {
        render_chart(chart_area, buf, s);
    }
}

/// `min 0.62 m · Δ 0.33 · warn < 0.38`
fn summary(s: &Snapshot) -> Line<'static> {
    let mut spans = vec![Span::raw("min ")];
    match s.separations.min {
        Some((_, _, d)) => spans.push(Span::styled(
            format!("{d:.2} m"),
            theme::separation(d, s.delta_m, s.alarm_margin_m)
                .add_modifier(ratatui::style::Modifier::BOLD),
        )),
        None => spans.push(Span::styled("-", theme::dim())),
    }
    spans.push(Span::styled(
        format!(
            " · Δ {:.2} · warn < {:.2}",
            s.delta_m,
            s.delta_m + s.alarm_margin_m
        ),
        theme::dim(),
    ));
    Line::from(spans)
}

fn render_chart(area: Rect, buf: &mut Buffer, s: &Snapshot) {
    let history: Vec<(f64, f64)> = s
        .separations
        .history
        .iter()
        .copied()
        .filter(|(t, d)| t.is_finite() && d.is_finite())
        .collect();
    let t0 = history.first().map(|p| p.0).unwrap_or(s.t_s - 1.0);
    let t1 = history.last().map(|p| p.0).unwrap_or(s.t_s).max(t0 + 1e-3);
    let warn_m = s.delta_m + s.alarm_margin_m;
    let top = history.iter().map(|p| p.1).fold(warn_m, f64::max).max(0.1) * 1.2;
    let delta_line = [(t0, s.delta_m), (t1, s.delta_m)];
    let warn_line = [(t0, warn_m), (t1, warn_m)];
    let datasets = vec![
        Dataset::default()
            .name("Δ")
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(Style::new().fg(theme::BAD))
            .data(&delta_line),
        Dataset::default()
            .name("Δ+m")
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(Style::new().fg(theme::WARN))
            .data(&warn_line),
        Dataset::default()
            .name("min")
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(Style::new().fg(Color::White))
            .data(&history),
    ];
    let [legend_area, chart_area] =
        Layout::vertical([Constraint::Length(1), Constraint::Fill(1)]).areas(area);
    Line::from(vec![
        Span::styled("min over time  ", theme::dim()),
        Span::styled("── min ", Style::new().fg(Color::White)),
        Span::styled("── Δ ", Style::new().fg(theme::BAD)),
        Span::styled("── Δ+margin", Style::new().fg(theme::WARN)),
    ])
    .render(legend_area, buf);
    let chart = Chart::new(datasets)
        .legend_position(None)
        .x_axis(
            Axis::default()
                .bounds([t0, t1])
                .style(theme::dim())
                .labels([format!("{:.0} s", t0 - t1), "now".to_string()]),
        )
        .y_axis(
            Axis::default()
                .bounds([0.0, top])
                .style(theme::dim())
                .labels([
                    "0".to_string(),
                    format!("{:.1}", top / 2.0),
                    format!("{top:.1} m"),
                ]),
        );
    chart.render(chart_area, buf);
}
