//! Loading: TOML text → [`ProfileFile`] (serde, unknown keys rejected) → validated
//! [`Profile`]. Every failure becomes a [`ProfileError`] that names the file, the dotted key
//! and the reason, with the line and column: from the TOML parser for syntax and type errors,
//! and for range and cross-field problems from the position of the key they name (or, for a
//! key left at its default, of the nearest enclosing table that is written).

use std::path::{Path, PathBuf};

use super::{DroneConfig, Formation, LinkUri, Profile, ProfileFile};
use crate::config::ConfigProblem;

/// Why a profile could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    /// The file could not be read.
    #[error("{file}: cannot read profile: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    /// TOML syntax or type error.
    #[error("{file}{}: {key}: {reason}", at(.line, .column))]
    Parse {
        file: String,
        key: String,
        reason: String,
        line: Option<usize>,
        column: Option<usize>,
    },
    /// Values that parse but are not acceptable (ranges, cross-field rules).
    #[error("{file}: {} problem{} in the profile:\n{}", .problems.len(),
        if .problems.len() == 1 { "" } else { "s" }, list(.file, .problems))]
    Invalid {
        file: String,
        problems: Vec<Located>,
    },
}

/// A [`ConfigProblem`] and where in the file its key is (1-based line and column), if the
/// key or a table enclosing it is written there.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Located {
    pub problem: ConfigProblem,
    pub line: Option<usize>,
    pub column: Option<usize>,
}

fn at(line: &Option<usize>, column: &Option<usize>) -> String {
    match (line, column) {
        (Some(l), Some(c)) => format!(":{l}:{c}"),
        (Some(l), None) => format!(":{l}"),
        _ => String::new(),
    }
}

fn list(file: &str, problems: &[Located]) -> String {
    problems
        .iter()
        .map(|p| format!("  - {file}{}: {}", at(&p.line, &p.column), p.problem))
        .collect::<Vec<_>>()
        .join("\n")
}

impl ProfileError {
    /// The dotted keys this error is about (for tests and tooling).
    pub fn keys(&self) -> Vec<String> {
        match self {
            Self::Io { .. } => vec![],
            Self::Parse { key, .. } => vec![key.clone()],
            Self::Invalid { problems, .. } => {
                problems.iter().map(|p| p.problem.key.clone()).collect()
            }
        }
    }
}

/// Load and validate a profile file.
pub fn load_file(path: &Path) -> Result<Profile, ProfileError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ProfileError::Io {
        file: file.clone(),
        source,
    })?;
    load_str(&text, &file, Some(path.to_path_buf()))
}

/// Load and validate profile text; `file` names it in errors.
pub fn load_str(text: &str, file: &str, path: Option<PathBuf>) -> Result<Profile, ProfileError> {
    let raw = parse(text, file)?;
    let default_name = path
        .as_ref()
        .and_then(|p| p.file_stem())
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| super::DEFAULT_PROFILE_NAME.to_string());
    validate(raw, text, file, path, default_name)
}

fn parse(text: &str, file: &str) -> Result<ProfileFile, ProfileError> {
    let parse_error = |key: String, err: &toml::de::Error| {
        let (line, column) = match err.span() {
            Some(span) => {
                let (l, c) = line_col(text, span.start);
                (Some(l), Some(c))
            }
            None => (None, None),
        };
        ProfileError::Parse {
            file: file.to_string(),
            key,
            reason: err.message().trim().to_string(),
            line,
            column,
        }
    };
    let de = toml::Deserializer::parse(text).map_err(|e| parse_error("(syntax)".into(), &e))?;
    serde_path_to_error::deserialize(de).map_err(|e| {
        let key = e.path().to_string();
        let key = if key == "." || key.is_empty() {
            "(top level)".to_string()
        } else {
            key
        };
        parse_error(key, e.inner())
    })
}

/// Where the dotted `key` (`mpc.horizon`, `drone[1].faults.cut_at_s`,
/// `formation[0].targets.cf3`, `lqr.q_position[2]`) is written in `text`: the deepest part of it
/// that is, as a 1-based (line, column). `None` when not even its first part is written.
fn locate(text: &str, key: &str) -> Option<(usize, usize)> {
    use toml::de::{DeTable, DeValue};
    let root = DeTable::parse(text).ok()?;
    let mut table: &DeTable<'_> = root.get_ref();
    let mut found: Option<usize> = None;
    for part in key.split('.') {
        let (name, indices) = part.split_once('[').unwrap_or((part, ""));
        let Some((k, mut value)) = table.get_key_value(name) else {
            break;
        };
        found = Some(k.span().start);
        let mut complete = true;
        for index in indices.split('[').filter(|i| !i.is_empty()) {
            let element =
                index
                    .trim_end_matches(']')
                    .parse::<usize>()
                    .ok()
                    .and_then(|i| match value.get_ref() {
                        DeValue::Array(a) => a.get(i),
                        _ => None,
                    });
            match element {
                Some(e) => {
                    found = Some(e.span().start);
                    value = e;
                }
                None => {
                    complete = false;
                    break;
                }
            }
        }
        match value.get_ref() {
            DeValue::Table(t) if complete => table = t,
            _ => break,
        }
    }
    found.map(|pos| line_col(text, pos))
}

/// 1-based line and column of byte offset `pos` in `text`.
fn line_col(text: &str, pos: usize) -> (usize, usize) {
    let before = &text[..pos.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

fn validate(
    raw: ProfileFile,
    text: &str,
    file: &str,
    path: Option<PathBuf>,
    default_name: String,
) -> Result<Profile, ProfileError> {
    let mut problems = Vec::new();
    raw.flight.validate(&mut problems);
    raw.vehicle.validate("vehicle", &mut problems);
    raw.firmware.validate("firmware", &mut problems);
    raw.ladder.validate(&mut problems);
    raw.lqr.validate("lqr", &mut problems);
    raw.record.validate("record", &mut problems);
    raw.mpc.validate("mpc", &mut problems);
    raw.sim.validate("sim", &mut problems);
    raw.failsafe.validate(&mut problems);
    raw.firmware_logging.validate(&mut problems);
    raw.agents.validate(&mut problems);
    raw.positioning.validate(&mut problems);
    let delta = raw.flight.safety_radius_m;

    if let Some(arena) = &raw.arena {
        if arena.x_m[0] >= arena.x_m[1] {
            problems.push(ConfigProblem::new(
                "arena.x_m",
                "expected [min, max] with min < max",
            ));
        }
        if arena.y_m[0] >= arena.y_m[1] {
            problems.push(ConfigProblem::new(
                "arena.y_m",
                "expected [min, max] with min < max",
            ));
        }
        if arena.z_max_m <= raw.flight.height_m {
            problems.push(ConfigProblem::new(
                "arena.z_max_m",
                format!(
                    "ceiling {} m is not above the flight height {} m",
                    arena.z_max_m, raw.flight.height_m
                ),
            ));
        }
    }

    if raw.drones.is_empty() {
        problems.push(ConfigProblem::new(
            "drone",
            "the profile has no [[drone]] entries; add at least one with name, uri and start",
        ));
    }
    let shared_params =
        super::params::parse(&raw.firmware_params, "firmware_params", &mut problems);
    let mut drones = Vec::new();
    let mut shelved = Vec::new();
    for (i, d) in raw.drones.iter().enumerate() {
        let key = format!("drone[{i}]");
        if d.name.trim().is_empty()
            || !d
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            problems.push(ConfigProblem::new(
                format!("{key}.name"),
                format!(
                    "`{}`: a drone name uses letters, digits, - or _ (it becomes an MCAP topic)",
                    d.name
                ),
            ));
        }
        let uri = match LinkUri::parse(&d.uri) {
            Ok(u) => Some(u),
            Err(reason) => {
                problems.push(ConfigProblem::new(format!("{key}.uri"), reason));
                None
            }
        };
        let start = match d.start.as_slice() {
            [x, y] => Some([*x, *y, 0.0]),
            [x, y, z] => Some([*x, *y, *z]),
            _ => {
                problems.push(ConfigProblem::new(
                    format!("{key}.start"),
                    format!(
                        "expected [x, y] or [x, y, z] in metres, got {} numbers",
                        d.start.len()
                    ),
                ));
                None
            }
        };
        if let Some(s) = start {
            if s.iter().any(|v| !v.is_finite()) {
                problems.push(ConfigProblem::new(format!("{key}.start"), "must be finite"));
            }
            if !(0.0..=0.5).contains(&s[2]) {
                problems.push(ConfigProblem::new(
                    format!("{key}.start"),
                    format!(
                        "start height {} m: drones start on (or near) the floor, 0–0.5 m",
                        s[2]
                    ),
                ));
            }
            if let Some(arena) = raw.arena.as_ref().filter(|a| !a.contains_xy(s[0], s[1])) {
                problems.push(ConfigProblem::new(
                    format!("{key}.start"),
                    format!(
                        "({}, {}) m is outside the arena x {:?} m, y {:?} m",
                        s[0], s[1], arena.x_m, arena.y_m
                    ),
                ));
            }
        }
        if !d.start_yaw_rad.is_finite() || d.start_yaw_rad.abs() > std::f64::consts::PI + 1e-9 {
            problems.push(ConfigProblem::new(
                format!("{key}.start_yaw_rad"),
                format!("{} rad: expected −π ..= π", d.start_yaw_rad),
            ));
        }
        if let Some(f) = &d.faults {
            f.validate(&format!("{key}.faults"), &mut problems);
        }
        let own_params = super::params::parse(
            &d.firmware_params,
            &format!("{key}.firmware_params"),
            &mut problems,
        );
        super::check_log_names(
            &d.firmware_logging,
            &format!("{key}.firmware_logging"),
            &mut problems,
        );
        if !d.enabled {
            shelved.push(d.name.clone());
        } else if let (Some(uri), Some(start)) = (uri, start) {
            drones.push(DroneConfig {
                name: d.name.clone(),
                uri,
                start_m: start,
                start_yaw_rad: d.start_yaw_rad,
                faults: d.faults.clone(),
                firmware_params: super::params::merge(&shared_params, &own_params),
                log_variables: raw
                    .firmware_logging
                    .variables
                    .iter()
                    .chain(&d.firmware_logging)
                    .fold(Vec::new(), |mut v, n| {
                        if !v.contains(n) {
                            v.push(n.clone());
                        }
                        v
                    }),
                log_period_ms: raw.firmware_logging.period_ms,
                positioning: d.positioning.unwrap_or(raw.positioning.system),
                rigid_body: d.rigid_body.clone().unwrap_or_else(|| d.name.clone()),
            });
        }
    }
    let placed: Vec<super::positioning::DronePositioning<'_>> = raw
        .drones
        .iter()
        .enumerate()
        .filter(|(_, d)| d.enabled)
        .map(|(i, d)| super::positioning::DronePositioning {
            key: format!("drone[{i}]"),
            system: d.positioning.unwrap_or(raw.positioning.system),
            rigid_body: d.rigid_body.as_deref().unwrap_or(&d.name),
            is_sim: d.uri.starts_with("sim://"),
        })
        .collect();
    super::positioning::check_drones(&raw.positioning, &placed, &mut problems);
    for i in 0..raw.drones.len() {
        for j in 0..i {
            if raw.drones[i].name == raw.drones[j].name {
                problems.push(ConfigProblem::new(
                    format!("drone[{i}].name"),
                    format!(
                        "`{}` is also the name of drone[{j}]; names must be unique",
                        raw.drones[i].name
                    ),
                ));
            }
        }
    }
    for i in 0..drones.len() {
        for j in 0..i {
            let same_sim = matches!(
                (&drones[i].uri, &drones[j].uri),
                (LinkUri::Sim { name: a, .. }, LinkUri::Sim { name: b, .. }) if a == b
            );
            if drones[i].uri == drones[j].uri || same_sim {
                problems.push(ConfigProblem::new(
                    format!("drone[{}].uri", raw_index(&raw, &drones[i].name)),
                    format!(
                        "`{}` is also the URI of drone `{}`; each drone needs its own link",
                        drones[i].uri, drones[j].name
                    ),
                ));
            }
            let (a, b) = (drones[i].start_m, drones[j].start_m);
            let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
            if d < delta {
                problems.push(ConfigProblem::new(
                    format!("drone[{}].start", raw_index(&raw, &drones[i].name)),
                    format!(
                        "{:.3} m from drone `{}`: start positions must be at least Δ = {} m apart",
                        d, drones[j].name, delta
                    ),
                ));
            }
        }
    }

    let mut formations = Vec::new();
    let mut current: Vec<[f64; 2]> = drones
        .iter()
        .map(|d| [d.start_m[0], d.start_m[1]])
        .collect();
    for (k, f) in raw.formations.iter().enumerate() {
        let key = format!("formation[{k}]");
        if !(f.hold_s.is_finite() && (1.0..=600.0).contains(&f.hold_s)) {
            problems.push(ConfigProblem::new(
                format!("{key}.hold_s"),
                format!("{} s is out of range; expected 1 ..= 600 s", f.hold_s),
            ));
        }
        for (name, target) in &f.targets {
            let tkey = format!("{key}.targets.{name}");
            let Some(idx) = drones.iter().position(|d| &d.name == name) else {
                if shelved.contains(name) {
                    continue; // on the shelf: its targets wait for the day it flies
                }
                problems.push(ConfigProblem::new(
                    tkey,
                    format!("there is no drone called `{name}` in this profile"),
                ));
                continue;
            };
            match target.as_slice() {
                [x, y] if x.is_finite() && y.is_finite() => {
                    if raw.arena.as_ref().is_some_and(|a| !a.contains_xy(*x, *y)) {
                        problems.push(ConfigProblem::new(
                            tkey.clone(),
                            format!("({x}, {y}) m is outside the arena"),
                        ));
                    }
                    current[idx] = [*x, *y];
                }
                _ => problems.push(ConfigProblem::new(
                    tkey,
                    "expected [x, y] in metres (the height is flight.height_m)",
                )),
            }
        }
        formations.push(Formation {
            name: f.name.clone(),
            hold_s: f.hold_s,
            targets_m: current.clone(),
        });
    }

    if !raw.drones.is_empty() && raw.drones.iter().all(|d| !d.enabled) {
        problems.push(ConfigProblem::new(
            "drone",
            "every [[drone]] has enabled = false: nothing would fly; enable at least one",
        ));
    }
    if let Some(name) = raw.ladder.drone.as_ref().filter(|n| shelved.contains(*n)) {
        problems.push(ConfigProblem::new(
            "ladder.drone",
            format!("`{name}` is on the shelf (enabled = false)"),
        ));
    }
    if let Some(name) = raw
        .ladder
        .drone
        .as_ref()
        .filter(|n| !raw.drones.iter().any(|d| &d.name == *n))
    {
        problems.push(ConfigProblem::new(
            "ladder.drone",
            format!("there is no drone called `{name}` in this profile"),
        ));
    }

    if !problems.is_empty() {
        let problems = problems
            .into_iter()
            .map(|problem| {
                let at = locate(text, &problem.key);
                Located {
                    line: at.map(|a| a.0),
                    column: at.map(|a| a.1),
                    problem,
                }
            })
            .collect();
        return Err(ProfileError::Invalid {
            file: file.to_string(),
            problems,
        });
    }
    Ok(Profile {
        name: raw.name.unwrap_or(default_name),
        path,
        source: text.to_string(),
        description: raw.description,
        mode: raw.mode,
        flight: raw.flight,
        arena: raw.arena,
        drones,
        shelved,
        formations,
        vehicle: raw.vehicle,
        firmware: raw.firmware,
        ladder: raw.ladder,
        record: raw.record,
        mpc: raw.mpc,
        lqr: raw.lqr,
        sim: raw.sim,
        failsafe: raw.failsafe,
        firmware_logging: raw.firmware_logging,
        agents: raw.agents,
        positioning: raw.positioning,
    })
}

fn raw_index(raw: &ProfileFile, name: &str) -> usize {
    raw.drones.iter().position(|d| d.name == name).unwrap_or(0)
}
