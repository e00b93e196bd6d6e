//! A text chart of a ladder run: reference, measured and model-predicted height against time,
//! rendered with ratatui's `Chart` into an off-screen buffer and returned as lines, so
//! `cfswarm ladder` can print the seed's Figure 4.7 in any terminal or log.
//!
//! Axes: time s (x), height m (y).

use ratatui::Terminal;
use ratatui::backend::TestBackend;
use ratatui::layout::Constraint;
use ratatui::style::{Color, Style};
use ratatui::symbols::Marker;
use ratatui::text::Line;
use ratatui::widgets::{Axis, Block, Chart, Dataset, GraphType, LegendPosition};

/// Render `trace` — (t s, reference m, measured m, predicted m) — into `width` × `height`
/// characters of text.
pub fn render(
    trace: &[(f64, f64, f64, Option<f64>)],
    title: &str,
    width: u16,
    height: u16,
) -> String {
    let reference: Vec<(f64, f64)> = trace.iter().map(|(t, r, _, _)| (*t, *r)).collect();
    let measured: Vec<(f64, f64)> = trace.iter().map(|(t, _, z, _)| (*t, *z)).collect();
    let predicted: Vec<(f64, f64)> = trace
        .iter()
        .filter_map(|(t, _, _, p)| p.map(|p| (*t, p)))
        .collect();
    let t_max = trace.last().map_or(1.0, |s| s.0).max(1.0);
    let z_max = trace
        .iter()
        .flat_map(|(_, r, z, p)| [*r, *z, p.unwrap_or(0.0)])
        .fold(0.1_f64, f64::max)
        * 1.1;
    let backend = TestBackend::new(width.max(40), height.max(12));
    let mut terminal = match Terminal::new(backend) {
        Ok(t) => t,
        Err(never) => match never {},
    };
    let _ = terminal.draw(|f| {
        let datasets = vec![
            Dataset::default()
                .name("reference")
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::default().fg(Color::Blue))
                .data(&reference),
            Dataset::default()
                .name("model")
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::default().fg(Color::Red))
                .data(&predicted),
            Dataset::default()
                .name("measured")
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::default().fg(Color::Yellow))
                .data(&measured),
        ];
        let chart = Chart::new(datasets)
            .block(Block::bordered().title(title.to_string()))
            .legend_position(Some(LegendPosition::BottomRight))
            .hidden_legend_constraints((Constraint::Ratio(1, 2), Constraint::Ratio(1, 2)))
            .x_axis(Axis::default().title("t s").bounds([0.0, t_max]).labels([
                Line::from("0"),
                Line::from(format!("{:.0}", t_max / 2.0)),
                Line::from(format!("{t_max:.0}")),
            ]))
            .y_axis(Axis::default().title("z m").bounds([0.0, z_max]).labels([
                Line::from("0"),
                Line::from(format!("{:.2}", z_max / 2.0)),
                Line::from(format!("{z_max:.2}")),
            ]));
        f.render_widget(chart, f.area());
    });
    let buf = terminal.backend().buffer();
    let mut out = String::new();
    for y in 0..buf.area.height {
        let line: String = (0..buf.area.width)
            .map(|x| buf[(x, y)].symbol().to_string())
            .collect();
        out.push_str(line.trim_end());
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chart_has_title_axes_and_legend() {
        let trace: Vec<_> = (0..500)
            .map(|k| {
                let t = k as f64 * 0.02;
                (
                    t,
                    if t < 5.0 { 0.3 } else { 0.5 },
                    0.3 + 0.2 * (t > 5.5) as u8 as f64,
                    Some(0.3),
                )
            })
            .collect();
        let text = render(&trace, "ladder cf1", 80, 20);
        assert!(text.contains("ladder cf1"));
        assert!(text.contains("reference") && text.contains("measured") && text.contains("model"));
        assert!(text.contains("t s") && text.contains("z m"));
        assert_eq!(text.lines().count(), 20);
    }
}
