//! Scenario generators: rings, seeded random crossings and grids of any size, so that the
//! scaling figures (issue: 3, 10, 25, 50 agents) can be reproduced from a short spec instead
//! of hand-written agent lists. `cfswarm plan --generate SPEC` or `generate = "SPEC"` in a
//! scenario file.
//!
//! Spec: `KIND:M[,key=value…]`:
//! - `ring:M` — M agents evenly on a circle, each flying to the diametrically opposite point
//!   (every straight path goes through the centre). Keys: `radius` (m; default: the larger of
//!   1.5 m and the radius that puts neighbours `spacing` apart), `spacing` (m, default 2Δ),
//!   `turn` (deg, default 0: targets rotated about the centre by this, so that paths miss
//!   the centre).
//! - `random:M` — starts and targets drawn uniformly in a square (ChaCha8, `seed`), every two
//!   starts and every two targets at least `spacing` apart (default 2Δ). Keys: `seed`
//!   (default 1), `side` (m, default √M·1.0 m, at least 2 m), `spacing`.
//! - `grid:M` — a ⌈√M⌉-wide grid, `spacing` apart (default 1.0 m), each agent flying to the
//!   point mirrored through the grid's centre (rows and columns swap ends). Keys: `spacing`.
//!
//! Positions in metres, world frame, centred on the origin; agents start at rest.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::PlanError;
use super::scenario::ScenarioAgent;

/// Δ of generated scenarios unless the file says otherwise, m (the figures).
pub const DEFAULT_DELTA_M: f64 = 0.33;
/// Most agents a generator makes (the planner's own limit).
const MAX_AGENTS: usize = 200;

/// What a spec describes.
#[derive(Clone, Debug, PartialEq)]
pub struct Generated {
    /// e.g. `ring-25`.
    pub name: String,
    /// The spec and the parameters used, in words.
    pub description: String,
    pub agents: Vec<ScenarioAgent>,
}

/// Parses `spec` and builds the agents; `delta_m` sets the default spacings.
pub fn generate(spec: &str, delta_m: f64) -> Result<Generated, PlanError> {
    let bad = |why: String| PlanError::Scenario(format!("generate = \"{spec}\": {why}"));
    let (kind, rest) = spec
        .split_once(':')
        .ok_or_else(|| bad("expected KIND:M, e.g. ring:25, random:10,seed=3 or grid:16".into()))?;
    let mut parts = rest.split(',');
    let count_text = parts.next().unwrap_or_default().trim();
    let m: usize = count_text
        .parse()
        .map_err(|_| bad(format!("agent count `{count_text}` is not a number")))?;
    if m == 0 || m > MAX_AGENTS {
        return Err(bad(format!("{m} agents; expected 1 ..= {MAX_AGENTS}")));
    }
    let mut keys: Vec<(String, f64)> = Vec::new();
    for p in parts {
        let (k, v) = p
            .split_once('=')
            .ok_or_else(|| bad(format!("`{p}` is not key=value")))?;
        let value: f64 = v
            .trim()
            .parse()
            .map_err(|_| bad(format!("{}: `{v}` is not a number", k.trim())))?;
        if !value.is_finite() {
            return Err(bad(format!("{}: `{v}` is not finite", k.trim())));
        }
        keys.push((k.trim().to_string(), value));
    }
    let allowed: &[&str] = match kind {
        "ring" => &["radius", "spacing", "turn"],
        "random" => &["seed", "side", "spacing"],
        "grid" => &["spacing"],
        other => {
            return Err(bad(format!(
                "unknown kind `{other}`; expected ring, random or grid"
            )));
        }
    };
    if let Some((k, _)) = keys.iter().find(|(k, _)| !allowed.contains(&k.as_str())) {
        return Err(bad(format!(
            "unknown key `{k}` for {kind}; expected one of {}",
            allowed.join(", ")
        )));
    }
    let get = |k: &str| keys.iter().find(|(n, _)| n == k).map(|(_, v)| *v);
    let positive = |k: &str, default: f64| -> Result<f64, PlanError> {
        let v = get(k).unwrap_or(default);
        if v > 0.0 && v <= 1e3 {
            Ok(v)
        } else {
            Err(bad(format!(
                "{k} = {v} is out of range; expected (0, 1000]"
            )))
        }
    };
    let agents = match kind {
        "ring" => {
            let spacing = positive("spacing", 2.0 * delta_m)?;
            let natural = if m > 1 {
                spacing / (2.0 * (std::f64::consts::PI / m as f64).sin())
            } else {
                0.0
            };
            let radius = positive("radius", natural.max(1.5))?;
            let turn = get("turn").unwrap_or(0.0).to_radians();
            let agents = ring(m, radius, turn);
            let desc = format!(
                "{m} agents on a {radius:.3} m circle flying to the opposite point{}",
                if turn != 0.0 {
                    format!(" turned by {:.1}°", turn.to_degrees())
                } else {
                    String::new()
                }
            );
            (agents, desc)
        }
        "random" => {
            let spacing = positive("spacing", 2.0 * delta_m)?;
            let side = positive("side", (m as f64).sqrt().max(2.0))?;
            let seed = get("seed").unwrap_or(1.0);
            if seed < 0.0 || seed.fract() != 0.0 {
                return Err(bad(format!("seed = {seed} is not a whole number ≥ 0")));
            }
            let agents = random(m, side, spacing, seed as u64).ok_or_else(|| {
                bad(format!(
                    "{m} points {spacing} m apart do not fit a {side} m square; raise side"
                ))
            })?;
            let desc = format!(
                "{m} agents crossing a {side:.2} m square (seed {seed}, starts and targets ≥ {spacing:.2} m apart)"
            );
            (agents, desc)
        }
        _ => {
            let spacing = positive("spacing", 1.0)?;
            let (agents, cols) = grid(m, spacing);
            let desc = format!(
                "{m} agents on a {cols}-wide grid {spacing} m apart flying to the mirrored point"
            );
            (agents, desc)
        }
    };
    Ok(Generated {
        name: format!("{kind}-{m}"),
        description: format!("generated `{spec}`: {}", agents.1),
        agents: agents.0,
    })
}

fn ring(m: usize, radius: f64, turn: f64) -> Vec<ScenarioAgent> {
    (0..m)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / m as f64;
            let b = a + std::f64::consts::PI + turn;
            ScenarioAgent {
                start_m: [round_mm(radius * a.cos()), round_mm(radius * a.sin())],
                target_m: [round_mm(radius * b.cos()), round_mm(radius * b.sin())],
            }
        })
        .collect()
}

/// `m` points in a `side` square at least `spacing` apart (rejection sampling), or `None`
/// after many failed draws.
fn points(rng: &mut ChaCha8Rng, m: usize, side: f64, spacing: f64) -> Option<Vec<[f64; 2]>> {
    let mut out: Vec<[f64; 2]> = Vec::with_capacity(m);
    let mut tries = 0;
    while out.len() < m {
        tries += 1;
        if tries > 200 * m + 1000 {
            return None;
        }
        let p = [
            round_mm((rng.random::<f64>() - 0.5) * side),
            round_mm((rng.random::<f64>() - 0.5) * side),
        ];
        if out
            .iter()
            .all(|q| (p[0] - q[0]).hypot(p[1] - q[1]) >= spacing)
        {
            out.push(p);
        }
    }
    Some(out)
}

fn random(m: usize, side: f64, spacing: f64, seed: u64) -> Option<Vec<ScenarioAgent>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let starts = points(&mut rng, m, side, spacing)?;
    let targets = points(&mut rng, m, side, spacing)?;
    Some(
        starts
            .into_iter()
            .zip(targets)
            .map(|(start_m, target_m)| ScenarioAgent { start_m, target_m })
            .collect(),
    )
}

fn grid(m: usize, spacing: f64) -> (Vec<ScenarioAgent>, usize) {
    let cols = (m as f64).sqrt().ceil() as usize;
    let rows = m.div_ceil(cols);
    let at = |r: usize, c: usize| {
        [
            round_mm((c as f64 - (cols - 1) as f64 / 2.0) * spacing),
            round_mm((r as f64 - (rows - 1) as f64 / 2.0) * spacing),
        ]
    };
    let agents = (0..m)
        .map(|n| {
            let (r, c) = (n / cols, n % cols);
            let start = at(r, c);
            ScenarioAgent {
                start_m: start,
                target_m: [-start[0], -start[1]],
            }
        })
        .collect();
    (agents, cols)
}

/// Rounded to a millimetre, so printed scenarios read back identically.
fn round_mm(v: f64) -> f64 {
    (v * 1e3).round() / 1e3 + 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
        (a[0] - b[0]).hypot(a[1] - b[1])
    }

    fn min_pairwise(points: &[[f64; 2]]) -> f64 {
        let mut best = f64::INFINITY;
        for i in 0..points.len() {
            for j in i + 1..points.len() {
                best = best.min(dist(points[i], points[j]));
            }
        }
        best
    }

    #[test]
    fn rings_swap_through_the_centre_with_neighbours_spaced() {
        let g = generate("ring:50", 0.33).expect("ring");
        assert_eq!(g.name, "ring-50");
        assert_eq!(g.agents.len(), 50);
        let starts: Vec<_> = g.agents.iter().map(|a| a.start_m).collect();
        assert!(
            min_pairwise(&starts) >= 0.66 - 2e-3,
            "{}",
            min_pairwise(&starts)
        );
        for a in &g.agents {
            // Opposite point: the midpoint of start and target is the centre.
            assert!(
                (a.start_m[0] + a.target_m[0]).abs() < 2e-3
                    && (a.start_m[1] + a.target_m[1]).abs() < 2e-3
            );
        }
        let small = generate("ring:3,radius=2", 0.33).expect("ring");
        assert!((dist(small.agents[0].start_m, [0.0; 2]) - 2.0).abs() < 1e-9);
        let turned = generate("ring:4,turn=90", 0.33).expect("ring");
        assert!(dist(turned.agents[0].target_m, [0.0, -1.5]) < 2e-3);
    }

    #[test]
    fn random_crossings_are_seeded_and_spaced() {
        let a = generate("random:25,seed=7", 0.33).expect("random");
        let b = generate("random:25,seed=7", 0.33).expect("random");
        let c = generate("random:25,seed=8", 0.33).expect("random");
        assert_eq!(a, b);
        assert_ne!(a.agents, c.agents);
        let starts: Vec<_> = a.agents.iter().map(|x| x.start_m).collect();
        let targets: Vec<_> = a.agents.iter().map(|x| x.target_m).collect();
        assert!(min_pairwise(&starts) >= 0.66 && min_pairwise(&targets) >= 0.66);
        assert!(
            starts
                .iter()
                .all(|p| p[0].abs() <= 2.5 && p[1].abs() <= 2.5)
        );
    }

    #[test]
    fn grids_mirror_through_the_centre() {
        let g = generate("grid:9,spacing=0.8", 0.33).expect("grid");
        assert_eq!(g.agents[0].start_m, [-0.8, -0.8]);
        assert_eq!(g.agents[0].target_m, [0.8, 0.8]);
        assert_eq!(g.agents[4].target_m, [0.0, 0.0]);
    }

    #[test]
    fn bad_specs_name_the_problem() {
        for (spec, says) in [
            ("ring", "KIND:M"),
            ("ring:x", "not a number"),
            ("ring:0", "1 ..= 200"),
            ("hex:5", "unknown kind"),
            ("ring:5,seed=1", "unknown key `seed`"),
            ("random:5,seed=1.5", "whole number"),
            ("grid:4,spacing=-1", "out of range"),
            ("random:100,side=1", "do not fit"),
        ] {
            let err = generate(spec, 0.33).unwrap_err().to_string();
            assert!(err.contains(spec) && err.contains(says), "{spec}: {err}");
        }
    }
}
