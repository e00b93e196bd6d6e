//! The planner panel: running or stopped, the last outcome (and a HOLDING flag when a fallback
//! holds the drones), solve times last / p50 / p99 in ms against the planning period,
//! iterations, calls, deadline misses and, for the distributed solver, the ADMM residuals;
//! with room, the live model check per airborne drone (RMS of measured − predicted over
//! its window, in mm; a drone whose model no longer describes it is marked).

use ratatui::buffer::Buffer;
use ratatui::layout::Rect;
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Paragraph, Widget};

use super::{format, theme};
use crate::mission::snapshot::{PlannerView, Snapshot};

/// Colour of a solve time against the period: red over budget, yellow over half of it.
fn budget(ms: f64, period_ms: f64) -> Style {
    if period_ms <= 0.0 {
        Style::new()
    } else if ms > period_ms {
        Style::new().fg(theme::BAD).add_modifier(Modifier::BOLD)
    } else if ms > 0.5 * period_ms {
        Style::new().fg(theme::WARN)
    } else {
        Style::new().fg(theme::OK)
    }
}

/// The state / outcome line.
pub fn state_line(p: &PlannerView) -> Line<'static> {
    let mut spans = vec![if p.running {
        Span::styled(
            "RUNNING ",
            Style::new().fg(theme::OK).add_modifier(Modifier::BOLD),
        )
    } else {
        Span::styled("STOPPED ", theme::dim().add_modifier(Modifier::BOLD))
    }];
    if p.holding {
        spans.push(Span::styled(
            " HOLDING ",
            Style::new()
                .fg(Color::Black)
                .bg(theme::WARN)
                .add_modifier(Modifier::BOLD),
        ));
        spans.push(Span::raw(" "));
    }
    let status = if p.status.is_empty() {
        "-"
    } else {
        p.status.as_str()
    };
    spans.push(Span::styled(
        status.to_string(),
        if p.holding {
            Style::new().fg(theme::WARN)
        } else {
            Style::new()
        },
    ));
    Line::from(spans)
}

fn timing_line(p: &PlannerView) -> Line<'static> {
    Line::from(vec![
        Span::raw("solve "),
        Span::styled(format!("{:.1}", p.last_ms), budget(p.last_ms, p.period_ms)),
        Span::styled(" p50 ", theme::dim()),
        Span::styled(format!("{:.1}", p.p50_ms), budget(p.p50_ms, p.period_ms)),
        Span::styled(" p99 ", theme::dim()),
        Span::styled(format!("{:.1}", p.p99_ms), budget(p.p99_ms, p.period_ms)),
        Span::raw(format!("/{:.0}ms", p.period_ms)),
    ])
}

fn counts_line(p: &PlannerView) -> Line<'static> {
    let warn = |n: u64| {
        if n > 0 {
            Style::new().fg(theme::WARN).add_modifier(Modifier::BOLD)
        } else {
            Style::new()
        }
    };
    Line::from(vec![
        Span::styled("iter ", theme::dim()),
        Span::raw(p.iterations.to_string()),
        Span::styled(" calls ", theme::dim()),
        Span::raw(format::count(p.calls)),
        Span::styled(" late ", theme::dim()),
        Span::styled(format::count(p.deadline_misses), warn(p.deadline_misses)),
        Span::styled(" over ", theme::dim()),
        Span::styled(format::count(p.over_budget), warn(p.over_budget)),
    ])
}

fn residual_line(p: &PlannerView) -> Option<Line<'static>> {
    if p.primal_residual.is_none() && p.dual_residual.is_none() {
        return None;
    }
    Some(Line::from(vec![
        Span::styled("ADMM r_p ", theme::dim()),
        Span::raw(format::sci(p.primal_residual)),
        Span::styled(" r_d ", theme::dim()),
        Span::raw(format::sci(p.dual_residual)),
    ]))
}

/// The model check line: `model mm cf1 3 cf2 4 cf3 41!` (warned drones in the warning style).
pub fn model_line(p: &PlannerView) -> Option<Line<'static>> {
    if p.model.is_empty() {
        return None;
    }
    let mut spans = vec![Span::styled("model mm", theme::dim())];
    for (name, rms, warned) in &p.model {
        spans.push(Span::styled(format!(" {name} "), theme::dim()));
        let text = rms.map_or("-".to_string(), |r| format!("{:.0}", r * 1e3));
        if *warned {
            spans.push(Span::styled(
                format!("{text}!"),
                Style::new().fg(theme::WARN).add_modifier(Modifier::BOLD),
            ));
        } else {
            spans.push(Span::raw(text));
        }
    }
    Some(Line::from(spans))
}

pub fn render(area: Rect, buf: &mut Buffer, s: &Snapshot) {
    let p = &s.planner;
    let border = if p.holding {
        Style::new().fg(theme::WARN)
    } else {
        theme::dim()
    };
    let block = Block::bordered()
        .border_style(border)
        .title(Span::styled(" planner ", theme::title()));
    let inner_h = block.inner(area).height;
    let mut lines = Vec::with_capacity(4);
    if inner_h >= 3 {
        lines.push(state_line(p));
        lines.push(timing_line(p));
        let mut counts = counts_line(p);
        match residual_line(p) {
            Some(r) if inner_h >= 4 => {
                lines.push(counts);
                lines.push(r);
            }
            Some(r) => {
                counts.spans.push(Span::raw("  "));
                counts.spans.extend(r.spans);
                lines.push(counts);
            }
            None => lines.push(counts),
        }
    } else {
        // Two lines: state + timing, then counts + residuals.
        let mut first = state_line(p);
        first.spans.push(Span::raw("  "));
        first.spans.extend(timing_line(p).spans);
        let mut second = counts_line(p);
        if let Some(r) = residual_line(p) {
            second.spans.push(Span::raw("  "));
            second.spans.extend(r.spans);
        }
        lines.push(first);
        lines.push(second);
    }
    if let Some(m) = model_line(p)
        && (lines.len() as u16) < inner_h
    {
        lines.push(m);
    }
    Paragraph::new(lines).block(block).render(area, buf);
}
