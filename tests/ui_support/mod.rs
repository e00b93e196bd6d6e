//! Shared fixtures of the console tests: a sample three-drone snapshot, a renderer into a
//! `TestBackend` and buffer search helpers.
#![allow(dead_code)] // each test file uses its own subset

use cfswarm::mission::snapshot::{
    AlarmLevel, DroneView, EstimatorView, EventLevel, EventLine, FormationView, LinkState, Phase,
    PlannerView, RecordingView, SeparationView, Snapshot,
};
use cfswarm::profile::{Arena, FlightMode};
use cfswarm::ui::{self, UiState};
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use ratatui::buffer::Buffer;

/// A connected, flying drone at `pos` heading for `target`.
pub fn flying(name: &str, uri: &str, pos: [f64; 3], target: [f64; 2]) -> DroneView {
    let plan = (1..=8)
        .map(|k| {
            let f = k as f64 / 8.0;
            [
                pos[0] + f * (target[0] - pos[0]),
                pos[1] + f * (target[1] - pos[1]),
            ]
        })
        .collect();
    let trail = (0..20)
        .map(|k| {
            let f = k as f64 / 20.0;
            [pos[0] - 0.3 * (1.0 - f), pos[1] - 0.2 * (1.0 - f)]
        })
        .collect();
    DroneView {
        name: name.into(),
        uri: uri.into(),
        link: LinkState::Connected,
        ack_rate: Some(0.98),
        latency_ms: Some(3.2),
        up_pps: 120.0,
        down_pps: 310.0,
        battery_v: Some(3.92),
        battery_state: "ok".into(),
        supervisor: "flying".into(),
        estimator: EstimatorView::Converged,
        position_m: Some(pos),
        velocity_mps: Some([0.1, 0.05, 0.0]),
        yaw_rad: Some(0.0),
        target_m: Some(target),
        plan_m: plan,
        trail_m: trail,
        command: "v (0.21, -0.10) m/s z 0.50 m".into(),
        note: String::new(),
        checks: String::new(),
    }
}

/// Every pair's distance in the horizontal plane, the closest pair and its alarm level.
pub fn separations(drones: &[DroneView], delta_m: f64, margin_m: f64) -> SeparationView {
    let mut pairs = Vec::new();
    for a in 0..drones.len() {
        for b in a + 1..drones.len() {
            if let (Some(p), Some(q)) = (drones[a].position_m, drones[b].position_m) {
                let d =
                    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
                pairs.push((a, b, d));
            }
        }
    }
    let min = pairs.iter().copied().min_by(|x, y| x.2.total_cmp(&y.2));
    let alarm = match min {
        Some((_, _, d)) if d < delta_m => AlarmLevel::Violation,
        Some((_, _, d)) if d < delta_m + margin_m => AlarmLevel::Warning,
        _ => AlarmLevel::Clear,
    };
    let history = (0..=84)
        .map(|k| {
            let t = k as f64 * 0.5;
            (t, 0.45 + 0.4 * (t / 6.0).cos().abs())
        })
        .collect();
    SeparationView {
        pairs,
        min,
        history,
        alarm,
        min_so_far_m: Some(0.45),
    }
}

/// The sample: three drones flying a triangle on the embedded sim profile.
pub fn sample() -> Snapshot {
    let drones = vec![
        flying("cf1", "sim://0", [-0.6, 0.0, 0.50], [-0.8, 0.4]),
        flying("cf2", "sim://1", [0.4, 0.5, 0.48], [0.6, 0.8]),
        flying("cf3", "sim://2", [0.5, -0.4, 0.52], [0.8, -0.8]),
    ];
    let seps = separations(&drones, 0.33, 0.05);
    Snapshot {
        t_s: 42.1,
        profile_name: "sim-3".into(),
        mode: FlightMode::Onboard,
        solver: "centralised".into(),
        phase: Phase::Flying,
        delta_m: 0.33,
        alarm_margin_m: 0.05,
        flight_height_m: 0.5,
        arena: Some(Arena {
            x_m: [-1.5, 1.5],
            y_m: [-1.5, 1.5],
            z_max_m: 2.0,
        }),
        drones,
        radios: Vec::new(),
        formation: Some(FormationView {
            index: 1,
            count: 4,
            name: "triangle".into(),
            elapsed_s: 4.2,
            hold_s: 10.0,
            auto: false,
        }),
        planner: PlannerView {
            running: true,
            status: "solved".into(),
            holding: false,
            last_ms: 12.3,
            p50_ms: 10.1,
            p99_ms: 25.0,
            iterations: 14,
            primal_residual: None,
            dual_residual: None,
            calls: 1234,
            deadline_misses: 0,
            over_budget: 0,
            period_ms: 100.0,
            model: Vec::new(),
            model_threshold_m: 0.03,
        },
        separations: seps,
        events: vec![
            event(0.2, EventLevel::Info, "cf1 connected (TOC from cache)"),
            event(0.4, EventLevel::Info, "cf2 connected"),
            event(0.5, EventLevel::Info, "cf3 connected"),
            event(6.1, EventLevel::Info, "origins set; estimators converged"),
            event(30.0, EventLevel::Warning, "cf2 ack rate 0.86 for 2 s"),
            event(37.9, EventLevel::Info, "formation 2/4 triangle"),
        ],
        recording: Some(RecordingView {
            path: "logs/flight-20260101-120000.mcap".into(),
            messages: 123_456,
            drops: 0,
        }),
        review: None,
    }
}

pub fn event(t_s: f64, level: EventLevel, text: &str) -> EventLine {
    EventLine {
        t_s,
        level,
        text: text.into(),
    }
}

/// Render `s` with `ui` on a `w × h` test terminal.
pub fn render(s: &Snapshot, ui: &UiState, w: u16, h: u16) -> Buffer {
    let mut terminal = Terminal::new(TestBackend::new(w, h)).expect("test backend");
    terminal
        .draw(|f| ui::draw(f, s, ui))
        .expect("drawing on a test backend");
    terminal.backend().buffer().clone()
}

/// The buffer as lines of text.
pub fn lines(buf: &Buffer) -> Vec<String> {
    (0..buf.area.height)
        .map(|y| {
            (0..buf.area.width)
                .map(|x| buf[(x, y)].symbol().to_string())
                .collect::<String>()
        })
        .collect()
}

/// The whole screen as one string, a line per row.
pub fn screen(buf: &Buffer) -> String {
    lines(buf).join("\n")
}

/// Where `needle` first appears: (column, row), counting cells (one per character here).
pub fn find(buf: &Buffer, needle: &str) -> Option<(u16, u16)> {
    for (y, line) in lines(buf).iter().enumerate() {
        let chars: Vec<char> = line.chars().collect();
        let n: Vec<char> = needle.chars().collect();
        if n.len() > chars.len() {
            continue;
        }
        for x in 0..=chars.len() - n.len() {
            if chars[x..x + n.len()] == n[..] {
                return Some((x as u16, y as u16));
            }
        }
    }
    None
}

/// The row that contains `needle`.
pub fn row_with(buf: &Buffer, needle: &str) -> Option<String> {
    lines(buf).into_iter().find(|l| l.contains(needle))
}
