//! The fleet panel: one row per drone — number (the key that selects it), name, link state,
//! link quality (ack %, latency ms, packets/s up/down), battery, supervisor, estimator and what
//! is being commanded (with units). A drone that is not connected shows, from the quality
//! columns on, why: its connect stage, its failure or loss reason, or that it is left out —
//! the stale telemetry of such a drone is not worth the operator's attention. Rows are coloured
//! by health; wide terminals add the URI, packet rates, battery state and position (m, world).
//!
//! Rows are laid out by hand (not ratatui's `Table`) so a reason can span the quality columns.

use ratatui::buffer::Buffer;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Widget};

use super::UiState;
use super::format;
use super::theme;
use crate::mission::snapshot::{DroneView, LinkState, Snapshot};

/// Fleet width from which the extra columns are shown, columns.
const WIDE_COLS: u16 = 110;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Col {
    Num,
    Name,
    Uri,
    Link,
    Ack,
    Latency,
    Pps,
    Battery,
    BatteryState,
    Supervisor,
    Estimator,
    Position,
    Detail,
}

impl Col {
    fn title(self) -> &'static str {
        match self {
            Col::Num => "#",
            Col::Name => "name",
            Col::Uri => "uri",
            Col::Link => "link",
            Col::Ack => "ack",
            Col::Latency => "lat",
            Col::Pps => "pps up/dn",
            Col::Battery => "batt",
            Col::BatteryState => "battery",
            Col::Supervisor => "superv.",
            Col::Estimator => "est.",
            Col::Position => "x,y,z m",
            Col::Detail => "command / detail",
        }
    }
}

fn columns(wide: bool, s: &Snapshot) -> Vec<(Col, Constraint)> {
    let longest = |f: fn(&DroneView) -> &str, lo: usize, hi: usize| -> u16 {
        s.drones
            .iter()
            .map(|d| f(d).chars().count())
            .max()
            .unwrap_or(lo)
            .clamp(lo, hi) as u16
    };
    let mut cols = vec![
        (Col::Num, Constraint::Length(2)),
        (Col::Name, Constraint::Length(longest(|d| &d.name, 4, 12))),
    ];
    if wide {
        cols.push((Col::Uri, Constraint::Length(longest(|d| &d.uri, 3, 28))));
    }
    cols.extend([
        (Col::Link, Constraint::Length(10)),
        (Col::Ack, Constraint::Length(4)),
        (Col::Latency, Constraint::Length(5)),
    ]);
    if wide {
        cols.push((Col::Pps, Constraint::Length(9)));
    }
    cols.push((Col::Battery, Constraint::Length(5)));
    if wide {
        cols.push((Col::BatteryState, Constraint::Length(8)));
    }
    cols.extend([
        (Col::Supervisor, Constraint::Length(7)),
        (Col::Estimator, Constraint::Length(7)),
    ]);
    if wide {
        cols.push((Col::Position, Constraint::Length(17)));
    }
    cols.push((Col::Detail, Constraint::Fill(1)));
    cols
}

pub fn render(area: Rect, buf: &mut Buffer, s: &Snapshot, ui: &UiState) {
    if area.height < 3 {
        return;
    }
    let connected = s
        .drones
        .iter()
        .filter(|d| d.link == LinkState::Connected)
        .count();
    let down = s
        .drones
        .iter()
        .filter(|d| theme::link_is_bad(&d.link))
        .count();
    let mut title = vec![
        Span::styled(" fleet ", theme::title()),
        Span::raw(format!("{connected}/{} connected ", s.drones.len())),
    ];
    if down > 0 {
        title.push(Span::styled(
            format!("{down} down "),
            Style::new().fg(theme::BAD).add_modifier(Modifier::BOLD),
        ));
    }
    for r in &s.radios {
        title.push(Span::styled(format!("· {r} "), theme::dim()));
    }
    let block = Block::bordered()
        .title(Line::from(title))
        .border_style(theme::dim());
    let inner = block.inner(area);
    block.render(area, buf);

    let cols = columns(area.width >= WIDE_COLS, s);
    let rects = Layout::horizontal(cols.iter().map(|c| c.1))
        .spacing(1)
        .split(Rect::new(inner.x, 0, inner.width, 1));
    let put = |buf: &mut Buffer, i: usize, y: u16, line: &Line| {
        buf.set_line(rects[i].x, y, line, rects[i].width);
    };
    let header = theme::dim().add_modifier(Modifier::BOLD);
    for (i, (col, _)) in cols.iter().enumerate() {
        put(buf, i, inner.y, &Line::styled(col.title(), header));
    }
    if s.drones.is_empty() {
        buf.set_string(
            inner.x,
            inner.y + 1,
            "no drones in this profile",
            theme::dim(),
        );
        return;
    }
    // The first column a not-connected drone's reason may take over.
    let span_from = cols.iter().position(|c| c.0 == Col::Ack).unwrap_or(0);
    for (i, d) in s.drones.iter().enumerate() {
        let y = inner.y + 1 + i as u16;
        if y >= inner.bottom() {
            break;
        }
        let selected = ui.selected == Some(i);
        let live = d.link == LinkState::Connected;
        for (c, (col, _)) in cols.iter().enumerate() {
            if !live && c >= span_from {
                let x = rects[span_from].x;
                buf.set_line(x, y, &reason(d, i), inner.right().saturating_sub(x));
                break;
            }
            put(buf, c, y, &cell(*col, i, d, selected));
        }
        if d.link == LinkState::Excluded {
            buf.set_style(Rect::new(inner.x, y, inner.width, 1), theme::dim());
        }
    }
}

/// One cell of a connected drone's row (and the number, name, URI and link of any drone).
fn cell(col: Col, i: usize, d: &DroneView, selected: bool) -> Line<'static> {
    match col {
        Col::Num => Line::raw(format!("{}{}", if selected { "▶" } else { " " }, i + 1)),
        Col::Name => {
            let mut style = Style::new()
                .fg(theme::drone_colour(i))
                .add_modifier(Modifier::BOLD);
            if theme::link_is_bad(&d.link) {
                style = style.fg(theme::BAD);
            }
            if selected {
                style = style.add_modifier(Modifier::REVERSED);
            }
            Line::styled(d.name.clone(), style)
        }
        Col::Uri => Line::styled(d.uri.clone(), theme::dim()),
        Col::Link => {
            let (word, style) = theme::link(&d.link);
            Line::styled(word, style)
        }
        Col::Ack => match d.ack_rate {
            Some(r) if r.is_finite() => Line::styled(format!("{:.0}%", r * 100.0), theme::ack(r)),
            _ => Line::styled("-", theme::dim()),
        },
        Col::Latency => match d.latency_ms {
            Some(ms) if ms >= 9.95 => Line::styled(format!("{ms:.0}ms"), theme::latency(ms)),
            Some(ms) if ms.is_finite() => Line::styled(format!("{ms:.1}ms"), theme::latency(ms)),
            _ => Line::styled("-", theme::dim()),
        },
        Col::Pps => Line::raw(format!(
            "{}/{}",
            format::pps(d.up_pps),
            format::pps(d.down_pps)
        )),
        Col::Battery => Line::styled(
            format::opt(d.battery_v, 2, "V"),
            theme::battery(&d.battery_state, d.battery_v),
        ),
        Col::BatteryState => Line::styled(
            d.battery_state.clone(),
            theme::battery(&d.battery_state, d.battery_v),
        ),
        Col::Supervisor => {
            let word = if d.supervisor.is_empty() {
                "-"
            } else {
                d.supervisor.as_str()
            };
            Line::styled(word.to_string(), theme::supervisor(&d.supervisor))
        }
        Col::Estimator => {
            let (word, style) = theme::estimator(&d.estimator);
            Line::styled(word, style)
        }
        Col::Position => Line::raw(match d.position_m {
            Some([x, y, z]) => format!("{x:5.2} {y:5.2} {z:4.2}"),
            None => "-".into(),
        }),
        Col::Detail => {
            let mut spans = vec![Span::raw(d.command.clone())];
            if d.command.is_empty() && !d.checks.is_empty() {
                // On the floor: what the connect-time checks found.
                let style = if d.checks.contains("warning") {
                    Style::new().fg(theme::WARN)
                } else {
                    theme::dim()
                };
                spans = vec![Span::styled(d.checks.clone(), style)];
            }
            if !d.note.is_empty() {
                spans.push(Span::styled(
                    format!(" [{}]", d.note),
                    Style::new().fg(theme::WARN),
                ));
            }
            Line::from(spans)
        }
    }
}

/// What a drone that is not connected shows across its quality columns.
fn reason(d: &DroneView, i: usize) -> Line<'static> {
    let (text, style) = match &d.link {
        LinkState::Connected => (String::new(), Style::new()),
        LinkState::Connecting(stage) => (format!("… {stage}"), Style::new().fg(theme::ACCENT)),
        LinkState::Failed(why) => (format!("{why}  (c retries)"), Style::new().fg(theme::BAD)),
        LinkState::Lost(why) => (format!("{why}  (c retries)"), Style::new().fg(theme::BAD)),
        LinkState::Excluded => (
            format!("left out (x {} takes it back)", i + 1),
            theme::dim(),
        ),
        LinkState::Idle => ("not connected".into(), theme::dim()),
    };
    let mut spans = vec![Span::styled(text, style)];
    if !d.note.is_empty() {
        spans.push(Span::styled(
            format!(" [{}]", d.note),
            Style::new().fg(theme::WARN),
        ));
    }
    Line::from(spans)
}
