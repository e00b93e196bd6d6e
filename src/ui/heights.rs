//! The height view beside the map: one vertical bar per drone (its world z, m, in eighth-cell
//! steps) against the flight height line, with the drone numbers underneath. The scale runs
//! from the floor to a little above the flight height (or the highest drone); a bar above the
//! arena ceiling turns red.

use ratatui::buffer::Buffer;
use ratatui::layout::Rect;
use ratatui::style::{Color, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Widget};

use super::theme;
use crate::mission::snapshot::Snapshot;

const EIGHTHS: [&str; 9] = [" ", "▁", "▂", "▃", "▄", "▅", "▆", "▇", "█"];
/// Columns of scale labels left of the bars.
const LABEL_COLS: u16 = 4;

/// Top of the scale, m.
pub fn scale_top_m(s: &Snapshot) -> f64 {
    let max_z = s
        .drones
        .iter()
        .filter_map(|d| d.position_m.map(|p| p[2]))
        .filter(|z| z.is_finite())
        .fold(0.0, f64::max);
    (s.flight_height_m * 1.6).max(max_z * 1.15).max(0.3)
}

/// The cell of a bar of height `z_m` in row `row` (0 = top) of `rows` spanning 0..`top_m`.
fn bar_cell(z_m: f64, row: u16, rows: u16, top_m: f64) -> &'static str {
    let per_row = top_m / f64::from(rows);
    let row_bottom = per_row * f64::from(rows - row - 1);
    let fill = ((z_m - row_bottom) / per_row).clamp(0.0, 1.0);
    EIGHTHS[(fill * 8.0).round() as usize]
}

pub fn render(area: Rect, buf: &mut Buffer, s: &Snapshot) {
    let block = Block::bordered()
        .border_style(theme::dim())
        .title(Span::styled(" z m ", theme::title()));
    let inner = block.inner(area);
    Widget::render(block, area, buf);
    if inner.height < 3 || inner.width < LABEL_COLS + 2 {
        return;
    }
    let rows = inner.height - 1;
    let top_m = scale_top_m(s);
    let per_row = top_m / f64::from(rows);
    // The row whose span holds the flight height.
    let h_row =
        (rows as f64 - (s.flight_height_m / per_row).ceil()).clamp(0.0, f64::from(rows - 1)) as u16;
    let ceiling = s.arena.as_ref().map(|a| a.z_max_m);
    let label = |v: f64| {
        format!(
            "{:>4}",
            format!("{v:.2}")
                .trim_end_matches('0')
                .trim_end_matches('.')
        )
    };
    buf.set_string(inner.x, inner.y, label(top_m), theme::dim());
    buf.set_string(
        inner.x,
        inner.y + rows - 1,
        format!("{:>4}", "0"),
        theme::dim(),
    );
    if s.flight_height_m > 0.0 {
        buf.set_string(
            inner.x,
            inner.y + h_row,
            label(s.flight_height_m),
            Style::new().fg(theme::WARN),
        );
        for x in inner.x + LABEL_COLS..inner.right() {
            buf.set_string(x, inner.y + h_row, "╌", Style::new().fg(Color::DarkGray));
        }
    }
    for (i, d) in s.drones.iter().enumerate() {
        let x = inner.x + LABEL_COLS + 1 + 2 * i as u16;
        if x >= inner.right() {
            break;
        }
        let colour = match (d.position_m, ceiling) {
            (Some(p), Some(c)) if p[2] > c => theme::BAD,
            _ => theme::drone_colour(i),
        };
        if let Some(p) = d.position_m.filter(|p| p[2].is_finite()) {
            for row in 0..rows {
                let cell = bar_cell(p[2], row, rows, top_m);
                if cell != " " {
                    buf.set_string(x, inner.y + row, cell, Style::new().fg(colour));
                }
            }
        }
        let n = Line::from(Span::styled(
            format!("{}", (i + 1) % 10),
            Style::new().fg(theme::drone_colour(i)),
        ));
        buf.set_line(x, inner.y + rows, &n, 1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bars_fill_from_the_floor() {
        // 4 rows over 0..1 m: 0.6 m fills the two bottom rows and 40 % of the third.
        let cells: Vec<&str> = (0..4).map(|r| bar_cell(0.6, r, 4, 1.0)).collect();
        assert_eq!(cells, vec![" ", "▃", "█", "█"]);
        assert_eq!(bar_cell(0.0, 3, 4, 1.0), " ");
        assert_eq!(bar_cell(5.0, 0, 4, 1.0), "█");
    }
}
