//! Colours and health thresholds of the console, in one place so every panel means the same
//! thing by red and yellow: red = failed, lost, violation, stopped; yellow = degraded (low
//! battery, weak link, warning, holding); green = healthy; dark grey = excluded or idle.
//! Drone colours avoid red and yellow so alarms stand out on the map.

use ratatui::style::{Color, Modifier, Style};

use crate::mission::snapshot::{AlarmLevel, EstimatorView, EventLevel, LinkState};

/// Link ack rate below which a link is shown degraded (Crazyswarm2 warns under 0.9).
pub const WEAK_ACK_RATE: f64 = 0.9;
/// Link latency above which a link is shown degraded, ms (Crazyswarm2 warns over 10 ms).
pub const SLOW_LATENCY_MS: f64 = 10.0;
/// Battery voltage under which a battery is shown low when its state does not say so, V.
pub const LOW_BATTERY_V: f64 = 3.3;

pub const OK: Color = Color::Green;
pub const WARN: Color = Color::Yellow;
pub const BAD: Color = Color::Red;
pub const DIM: Color = Color::DarkGray;
pub const ACCENT: Color = Color::Cyan;

const DRONE_COLOURS: [Color; 8] = [
    Color::Cyan,
    Color::Magenta,
    Color::LightBlue,
    Color::LightGreen,
    Color::White,
    Color::LightCyan,
    Color::LightMagenta,
    Color::Blue,
];

/// The map colour of drone `i`.
pub fn drone_colour(i: usize) -> Color {
    DRONE_COLOURS[i % DRONE_COLOURS.len()]
}

pub fn dim() -> Style {
    Style::new().fg(DIM)
}

pub fn bold() -> Style {
    Style::new().add_modifier(Modifier::BOLD)
}

/// Panel titles.
pub fn title() -> Style {
    Style::new().fg(ACCENT).add_modifier(Modifier::BOLD)
}

/// The state word of a link and its colour.
pub fn link(state: &LinkState) -> (&'static str, Style) {
    match state {
        LinkState::Connected => ("connected", Style::new().fg(OK)),
        LinkState::Connecting(_) => ("connecting", Style::new().fg(ACCENT)),
        LinkState::Failed(_) => ("FAILED", Style::new().fg(BAD).add_modifier(Modifier::BOLD)),
        LinkState::Lost(_) => ("LOST", Style::new().fg(BAD).add_modifier(Modifier::BOLD)),
        LinkState::Excluded => ("excluded", dim()),
        LinkState::Idle => ("idle", dim()),
    }
}

/// True for links the operator must look at.
pub fn link_is_bad(state: &LinkState) -> bool {
    matches!(state, LinkState::Failed(_) | LinkState::Lost(_))
}

/// Colour of an ack rate (0..1).
pub fn ack(rate: f64) -> Style {
    if rate < WEAK_ACK_RATE {
        Style::new().fg(if rate < 0.5 { BAD } else { WARN })
    } else {
        Style::new()
    }
}

/// Colour of a round-trip latency, ms.
pub fn latency(ms: f64) -> Style {
    if ms > SLOW_LATENCY_MS {
        Style::new().fg(WARN)
    } else {
        Style::new()
    }
}

/// Colour of a battery by its state word and voltage.
pub fn battery(state: &str, volts: Option<f64>) -> Style {
    let s = state.to_ascii_lowercase();
    if s.contains("crit") || s.contains("shutdown") || s.contains("empty") {
        Style::new().fg(BAD).add_modifier(Modifier::BOLD)
    } else if s.contains("low") || volts.is_some_and(|v| v < LOW_BATTERY_V) {
        Style::new().fg(WARN)
    } else if s.contains("charg") {
        Style::new().fg(ACCENT)
    } else {
        Style::new()
    }
}

/// Colour of a supervisor state word.
pub fn supervisor(state: &str) -> Style {
    let s = state.to_ascii_lowercase();
    if ["tumbl", "crash", "lock", "fault", "emergency", "stop"]
        .iter()
        .any(|w| s.contains(w))
    {
        Style::new().fg(BAD).add_modifier(Modifier::BOLD)
    } else if s.contains("fly") {
        Style::new().fg(OK)
    } else if s.contains("land") || s.contains("warn") {
        Style::new().fg(WARN)
    } else {
        Style::new()
    }
}

/// The estimator word and its colour.
pub fn estimator(est: &EstimatorView) -> (String, Style) {
    match est {
        EstimatorView::Unknown => ("-".into(), dim()),
        EstimatorView::Converging { spread } => (format!("~{spread:.0e}"), Style::new().fg(WARN)),
        EstimatorView::Converged => ("ok".into(), Style::new().fg(OK)),
        EstimatorView::TimedOut => (
            "TIMEOUT".into(),
            Style::new().fg(BAD).add_modifier(Modifier::BOLD),
        ),
    }
}

/// Colour of an event line.
pub fn event(level: EventLevel) -> Style {
    match level {
        EventLevel::Debug => dim(),
        EventLevel::Info => Style::new(),
        EventLevel::Warning => Style::new().fg(WARN),
        EventLevel::Error => Style::new().fg(BAD).add_modifier(Modifier::BOLD),
    }
}

/// Colour of a separation `d_m` against Δ and the warning margin.
pub fn separation(d_m: f64, delta_m: f64, margin_m: f64) -> Style {
    match classify(d_m, delta_m, margin_m) {
        AlarmLevel::Violation => Style::new().fg(BAD).add_modifier(Modifier::BOLD),
        AlarmLevel::Warning => Style::new().fg(WARN),
        AlarmLevel::Clear => Style::new().fg(OK),
    }
}

/// The alarm level one separation would raise (the mission's monitor is the authority; this is
/// only for colouring individual pairs).
pub fn classify(d_m: f64, delta_m: f64, margin_m: f64) -> AlarmLevel {
    if d_m < delta_m {
        AlarmLevel::Violation
    } else if d_m < delta_m + margin_m {
        AlarmLevel::Warning
    } else {
        AlarmLevel::Clear
    }
}

/// The banner style of an alarm level.
pub fn alarm_banner(level: AlarmLevel) -> Style {
    match level {
        AlarmLevel::Clear => Style::new().fg(OK),
        AlarmLevel::Warning => Style::new()
            .fg(Color::Black)
            .bg(WARN)
            .add_modifier(Modifier::BOLD),
        AlarmLevel::Violation => Style::new()
            .fg(Color::White)
            .bg(BAD)
            .add_modifier(Modifier::BOLD | Modifier::SLOW_BLINK),
    }
}
