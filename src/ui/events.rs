//! The event log panel: the newest event lines that fit (newest at the bottom, as a log reads),
//! each with its mission time and level, coloured by level.

use ratatui::buffer::Buffer;
use ratatui::layout::Rect;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Paragraph, Widget};

use super::{format, theme};
use crate::mission::snapshot::{EventLevel, Snapshot};

fn level_word(level: EventLevel) -> &'static str {
    match level {
        EventLevel::Debug => "debug",
        EventLevel::Info => "info ",
        EventLevel::Warning => "WARN ",
        EventLevel::Error => "ERROR",
    }
}

pub fn render(area: Rect, buf: &mut Buffer, s: &Snapshot) {
    // Short panels keep only the top rule, so two lines fit in three rows.
    let block = if area.height <= 4 {
        Block::new().borders(Borders::TOP)
    } else {
        Block::bordered()
    }
    .border_style(theme::dim())
    .title(Span::styled(" events ", theme::title()));
    let rows = usize::from(block.inner(area).height);
    let skip = s.events.len().saturating_sub(rows);
    let lines: Vec<Line> = s.events[skip..]
        .iter()
        .map(|e| {
            let style = theme::event(e.level);
            Line::from(vec![
                Span::styled(format!("{} ", format::clock(e.t_s)), theme::dim()),
                Span::styled(format!("{} ", level_word(e.level)), style),
                Span::styled(e.text.clone(), style),
            ])
        })
        .collect();
    Paragraph::new(lines).block(block).render(area, buf);
}
