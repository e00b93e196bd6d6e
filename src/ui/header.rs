//! The header: what is flying and how — mode (on-board / off-board, always visible and in
//! colour), phase, profile, solver and the mission clock on the first row; the formation and
//! the recording (or, in review, the playback position, state and speed) on the second.
//! One row on very short terminals, with the same items in priority order.

use ratatui::buffer::Buffer;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::Widget;

use super::format;
use super::theme;
use crate::mission::snapshot::{Phase, Snapshot};
use crate::profile::FlightMode;

const SEP: &str = " │ ";

pub fn render(area: Rect, buf: &mut Buffer, s: &Snapshot) {
    if area.height == 0 {
        return;
    }
    let clock = format!(" t {} ", format::clock(s.t_s));
    let rows = Layout::vertical([Constraint::Length(1), Constraint::Length(1)]).split(area);
    let [left, right] = Layout::horizontal([
        Constraint::Fill(1),
        Constraint::Length(clock.chars().count() as u16),
    ])
    .areas(rows[0]);
    let mut first = identity(s);
    if area.height < 2 {
        first.push(Span::raw(SEP));
        first.extend(second_row(s));
    }
    Line::from(first).render(left, buf);
    Line::from(Span::styled(clock, theme::bold())).render(right, buf);
    if area.height >= 2 {
        Line::from(second_row(s)).render(rows[1], buf);
    }
}

/// Mode, phase, profile, solver.
fn identity(s: &Snapshot) -> Vec<Span<'static>> {
    let title = if s.review.is_some() {
        " cfswarm review "
    } else {
        " cfswarm "
    };
    vec![
        Span::styled(title, theme::title()),
        Span::styled(format!(" {} ", mode_word(s.mode)), mode_style(s.mode)),
        Span::raw(" "),
        Span::styled(format!(" {} ", phase_word(s.phase)), phase_style(s.phase)),
        Span::raw(SEP),
        Span::styled(s.profile_name.clone(), theme::bold()),
        Span::raw(SEP),
        Span::raw(if s.solver.is_empty() {
            "solver -".to_string()
        } else {
            s.solver.clone()
        }),
    ]
}

fn mode_word(mode: FlightMode) -> &'static str {
    match mode {
        FlightMode::Onboard => "ON-BOARD",
        FlightMode::Offboard => "OFF-BOARD",
    }
}

fn mode_style(mode: FlightMode) -> Style {
    let bg = match mode {
        FlightMode::Onboard => Color::Blue,
        FlightMode::Offboard => Color::Magenta,
    };
    Style::new()
        .fg(Color::White)
        .bg(bg)
        .add_modifier(Modifier::BOLD)
}

fn phase_word(phase: Phase) -> String {
    phase.to_string().to_uppercase()
}

fn phase_style(phase: Phase) -> Style {
    let s = Style::new().add_modifier(Modifier::BOLD);
    match phase {
        Phase::Stopped => s.fg(Color::White).bg(theme::BAD),
        Phase::Flying => s.fg(Color::Black).bg(theme::OK),
        Phase::TakingOff | Phase::Landing => s.fg(Color::Black).bg(theme::WARN),
        Phase::Connecting => s.fg(Color::Black).bg(theme::ACCENT),
        Phase::Ready | Phase::Landed => s.fg(Color::Black).bg(Color::Gray),
    }
}

/// Formation and recording, or the review position.
fn second_row(s: &Snapshot) -> Vec<Span<'static>> {
    let mut spans = vec![Span::raw(" ")];
    if let Some(r) = &s.review {
        let state = if r.playing {
            "▶ playing"
        } else {
            "‖ paused"
        };
        spans.push(Span::styled(
            format!("{state} ×{:.2}", r.speed),
            theme::bold().fg(if r.playing { theme::OK } else { theme::WARN }),
        ));
        spans.push(Span::raw(SEP));
        spans.push(Span::raw(format!(
            "{} / {} ",
            format::clock(s.t_s),
            format::clock(r.duration_s)
        )));
        spans.push(Span::styled(
            progress_bar(s.t_s, r.duration_s, 12),
            theme::dim().fg(theme::ACCENT),
        ));
        spans.push(Span::raw(SEP));
        spans.push(Span::raw(format!("log {}", format::file_name(&r.file))));
        return spans;
    }
    match &s.formation {
        Some(f) => {
            spans.push(Span::raw(format!("formation {}/{} ", f.index + 1, f.count)));
            spans.push(Span::styled(f.name.clone(), theme::bold()));
            spans.push(Span::raw(format!(
                " {:.1}/{:.0} s{}",
                f.elapsed_s,
                f.hold_s,
                if f.auto { " auto" } else { "" }
            )));
        }
        None => spans.push(Span::styled("no formation", theme::dim())),
    }
    spans.push(Span::raw(SEP));
    match &s.recording {
        Some(r) => {
            spans.push(Span::styled(
                "● REC ",
                Style::new().fg(theme::BAD).add_modifier(Modifier::BOLD),
            ));
            spans.push(Span::raw(format!("{} msg ", format::count(r.messages))));
            let drops = format!("{} drop", format::count(r.drops));
            spans.push(if r.drops > 0 {
                Span::styled(
                    drops,
                    Style::new().fg(theme::WARN).add_modifier(Modifier::BOLD),
                )
            } else {
                Span::styled(drops, theme::dim())
            });
            spans.push(Span::raw(format!(" {}", format::file_name(&r.path))));
        }
        None => spans.push(Span::styled("not recording", theme::dim())),
    }
    spans
}

/// A `width`-cell bar of `pos / total`.
fn progress_bar(pos: f64, total: f64, width: usize) -> String {
    let frac = if total > 0.0 && pos.is_finite() {
        (pos / total).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let filled = (frac * width as f64).round() as usize;
    let mut bar = String::with_capacity(width * 3 + 2);
    bar.push('[');
    bar.extend(std::iter::repeat_n('█', filled));
    bar.extend(std::iter::repeat_n('─', width - filled));
    bar.push(']');
    bar
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn progress_bar_is_fixed_width_and_clamped() {
        assert_eq!(progress_bar(5.0, 10.0, 4), "[██──]");
        assert_eq!(progress_bar(50.0, 10.0, 4), "[████]");
        assert_eq!(progress_bar(1.0, 0.0, 4), "[────]");
    }
}
