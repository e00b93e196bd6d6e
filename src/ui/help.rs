//! The key bar (bottom row) and the `?` overlay, both generated from the key tables in
//! [`super::keys`]. The bar always starts with STOP ALL (red) on the live screen and keeps
//! quit and help when space runs short; the right end shows what the UI is waiting for
//! (a pending `x`, quitting, a hint answering the last key, the selected drone).

use ratatui::buffer::Buffer;
use ratatui::layout::{Constraint, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Cell, Clear, Row, Table, Widget};

use super::keys::{self, KeyBinding, KeyCommand, ReviewAction};
use super::{UiState, theme};
use crate::mission::snapshot::{Action, Snapshot};

fn is_stop(b: &KeyBinding) -> bool {
    b.command == KeyCommand::Send(Action::StopAll)
}

fn key_style(b: &KeyBinding) -> Style {
    if is_stop(b) {
        Style::new()
            .fg(Color::White)
            .bg(theme::BAD)
            .add_modifier(Modifier::BOLD)
    } else {
        Style::new().fg(theme::ACCENT).add_modifier(Modifier::BOLD)
    }
}

fn entry(b: &KeyBinding) -> Vec<Span<'static>> {
    let (key, text) = b.bar.unwrap_or((b.label, b.help));
    if is_stop(b) {
        vec![
            Span::styled(format!(" {key} = {text} "), key_style(b)),
            Span::raw(" "),
        ]
    } else {
        vec![
            Span::styled(key.to_string(), key_style(b)),
            Span::raw(format!(" {text}  ")),
        ]
    }
}

fn width(spans: &[Span]) -> usize {
    spans.iter().map(|s| s.width()).sum()
}

/// What the right end of the bar says, if anything.
fn status(s: &Snapshot, ui: &UiState) -> Option<(String, Style)> {
    let warn = Style::new().fg(theme::WARN).add_modifier(Modifier::BOLD);
    if ui.quitting && s.review.is_none() {
        return Some((format!("quitting ({}) ", s.phase), warn));
    }
    if ui.pending_exclude {
        return Some(("x: press the drone's number ".into(), warn));
    }
    if let Some(h) = &ui.hint {
        return Some((format!("{h} "), warn));
    }
    ui.selected
        .and_then(|i| s.drones.get(i))
        .map(|d| (format!("selected {} ", d.name), theme::bold()))
}

pub fn render_bar(area: Rect, buf: &mut Buffer, s: &Snapshot, ui: &UiState) {
    if area.is_empty() {
        return;
    }
    let table = keys::table_for(s.review.is_some());
    let right = status(s, ui);
    let right_w = right.as_ref().map(|(t, _)| t.chars().count()).unwrap_or(0);
    let budget = usize::from(area.width).saturating_sub(right_w);
    let bar: Vec<(usize, &KeyBinding)> = table
        .iter()
        .enumerate()
        .filter(|(_, b)| b.bar.is_some())
        .collect();
    // Priority: STOP ALL (or the first key), quit, help, then table order.
    let rank = |b: &KeyBinding, i: usize| -> usize {
        if i == 0 {
            0
        } else if matches!(
            b.command,
            KeyCommand::Send(Action::Quit) | KeyCommand::Review(ReviewAction::Quit)
        ) {
            1
        } else if b.command == KeyCommand::ToggleHelp {
            2
        } else {
            3
        }
    };
    let mut order: Vec<(usize, &KeyBinding)> = bar.clone();
    order.sort_by_key(|(i, b)| (rank(b, *i), *i));
    let mut chosen: Vec<usize> = Vec::new();
    let mut used = 1;
    for (i, b) in order {
        let w = width(&entry(b));
        if used + w <= budget {
            used += w;
            chosen.push(i);
        }
    }
    let mut spans = vec![Span::raw(" ")];
    for (i, b) in bar {
        if chosen.contains(&i) {
            spans.extend(entry(b));
        }
    }
    Line::from(spans).render(area, buf);
    if let Some((text, style)) = right {
        let x = area.right().saturating_sub(right_w as u16).max(area.x);
        buf.set_stringn(x, area.y, text, right_w, style);
    }
}

/// The `?` overlay listing every key of the screen's table, centred in the body.
pub fn render_overlay(screen: Rect, buf: &mut Buffer, s: &Snapshot) {
    let table = keys::table_for(s.review.is_some());
    let w = screen.width.saturating_sub(2).min(68);
    let shown: Vec<&KeyBinding> = table.iter().filter(|b| b.in_overlay).collect();
    // Below the header and the separation banner (they stay visible), above the key bar.
    let room = Rect::new(
        screen.x,
        screen.y + 3,
        screen.width,
        screen.height.saturating_sub(4),
    );
    let h = (shown.len() as u16 + 2).min(room.height);
    if w < 20 || h < 4 {
        return;
    }
    let area = Rect::new(
        room.x + (room.width - w) / 2,
        room.y + (room.height - h) / 2,
        w,
        h,
    );
    let screen_name = if s.review.is_some() {
        "review"
    } else {
        "live flight"
    };
    // Whose keys these are: the operator's own map is named, so a rebound key is no surprise.
    let title = match super::keymap::active().source {
        Some(p) => format!(
            " keys: {screen_name} · your map {} ",
            p.file_name()
                .map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into())
        ),
        None => format!(" keys: {screen_name} "),
    };
    let rows: Vec<Row> = shown
        .iter()
        .map(|b| {
            let style = if is_stop(b) {
                Style::new().fg(theme::BAD).add_modifier(Modifier::BOLD)
            } else {
                Style::new()
            };
            Row::new(vec![
                Cell::from(Span::styled(
                    b.label.to_string(),
                    Style::new().fg(theme::ACCENT).add_modifier(Modifier::BOLD),
                )),
                Cell::from(Span::styled(b.help.to_string(), style)),
            ])
        })
        .collect();
    let block = Block::bordered()
        .border_style(Style::new().fg(theme::ACCENT))
        .title(Span::styled(title, theme::title()))
        .title_bottom(Line::from(Span::styled(" ? or Esc closes ", theme::dim())));
    Clear.render(area, buf);
    Widget::render(
        Table::new(rows, [Constraint::Length(10), Constraint::Fill(1)])
            .column_spacing(1)
            .block(block),
        area,
        buf,
    );
}
