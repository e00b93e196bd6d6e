//! What a recording says about its run: profile, mode, solver, drones and the wall-clock
//! start, stored as the MCAP metadata record `cfswarm.run` (plus the profile text as an
//! attachment). Also UTC formatting of Unix nanoseconds, for file names and summaries.
//!
//! Times: `start_unix_ns` is the Unix time of the run clock's epoch
//! ([`crate::time::RunClock::start_unix_ns`]); log times inside the file are ns after it.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// Name of the metadata record written at the start of every recording.
pub const RUN_METADATA: &str = "cfswarm.run";
/// Name of the metadata record written when a recording is finished.
pub const END_METADATA: &str = "cfswarm.end";

/// The run a recording belongs to.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// Profile name (file stem), e.g. `sim-3`.
    pub profile_name: String,
    /// The profile's file name as loaded, e.g. `sim-3.toml` (the attachment's name).
    pub profile_file: String,
    /// The profile's TOML text, attached to the recording.
    #[serde(skip)]
    pub profile_text: String,
    /// What the console was doing: `fly`, `ladder`, `headless`, …
    pub mode: String,
    /// Planner in use: `centralised`, `admm`, `none`, …
    pub solver: String,
    pub drones: Vec<String>,
    /// Unix time of the run's epoch, ns.
    pub start_unix_ns: u64,
    /// cfswarm version that wrote the file.
    pub software_version: String,
}

impl RunInfo {
    /// A run of `profile_name` started at `start_unix_ns`, written by this cfswarm version.
    pub fn new(profile_name: impl Into<String>, start_unix_ns: u64) -> Self {
        Self {
            profile_name: profile_name.into(),
            start_unix_ns,
            software_version: env!("CARGO_PKG_VERSION").to_string(),
            ..Default::default()
        }
    }

    /// The run's start as ISO 8601 UTC (`2026-12-13T10:45:12.345Z`).
    pub fn start_utc(&self) -> String {
        utc_iso(self.start_unix_ns)
    }

    /// The metadata map stored in the file.
    pub fn to_metadata(&self) -> BTreeMap<String, String> {
        BTreeMap::from([
            ("software_version".into(), self.software_version.clone()),
            ("profile".into(), self.profile_name.clone()),
            ("profile_file".into(), self.profile_file.clone()),
            ("start_utc".into(), self.start_utc()),
            ("start_unix_ns".into(), self.start_unix_ns.to_string()),
            ("mode".into(), self.mode.clone()),
            ("solver".into(), self.solver.clone()),
            ("drones".into(), self.drones.join(",")),
        ])
    }

    /// Rebuild from a metadata map (missing keys stay empty; the profile text comes from
    /// the attachment).
    pub fn from_metadata(m: &BTreeMap<String, String>) -> Self {
        let get = |k: &str| m.get(k).cloned().unwrap_or_default();
        Self {
            profile_name: get("profile"),
            profile_file: get("profile_file"),
            profile_text: String::new(),
            mode: get("mode"),
            solver: get("solver"),
            drones: get("drones")
                .split(',')
                .filter(|s| !s.is_empty())
                .map(str::to_string)
                .collect(),
            start_unix_ns: get("start_unix_ns").parse().unwrap_or(0),
            software_version: get("software_version"),
        }
    }
}

/// Civil date (year, month 1–12, day 1–31) of a day count since 1970-01-01
/// (the proleptic Gregorian calendar, computed in 400-year eras).
fn civil_from_days(days: i64) -> (i64, u32, u32) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let month = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let year = yoe + era * 400 + i64::from(month <= 2);
    (year, month, day)
}

/// (year, month, day, hour, minute, second, millisecond) of a Unix time in ns, UTC.
fn utc_parts(unix_ns: u64) -> (i64, u32, u32, u32, u32, u32, u32) {
    let secs = (unix_ns / 1_000_000_000) as i64;
    let ms = ((unix_ns % 1_000_000_000) / 1_000_000) as u32;
    let (y, mo, d) = civil_from_days(secs.div_euclid(86_400));
    let sod = secs.rem_euclid(86_400) as u32;
    (y, mo, d, sod / 3600, sod / 60 % 60, sod % 60, ms)
}

/// `2026-12-13T10:45:12.345Z`.
pub fn utc_iso(unix_ns: u64) -> String {
    let (y, mo, d, h, mi, s, ms) = utc_parts(unix_ns);
    format!("{y:04}-{mo:02}-{d:02}T{h:02}:{mi:02}:{s:02}.{ms:03}Z")
}

/// `20261213T104512Z` (the recording file-name stamp).
pub fn utc_compact(unix_ns: u64) -> String {
    let (y, mo, d, h, mi, s, _) = utc_parts(unix_ns);
    format!("{y:04}{mo:02}{d:02}T{h:02}{mi:02}{s:02}Z")
}

/// A profile name made safe for a file name (anything but `A-Za-z0-9._-` becomes `_`).
pub fn file_safe(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-') {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() { "run".into() } else { s }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_formatting_matches_known_instants() {
        assert_eq!(utc_iso(0), "1970-01-01T00:00:00.000Z");
        // 2000-02-29 (a leap day in a century leap year) 12:34:56.789 UTC.
        let t = 951_827_696_789_000_000;
        assert_eq!(utc_iso(t), "2000-02-29T12:34:56.789Z");
        // 2026-12-13 10:45:12 UTC.
        assert_eq!(utc_compact(1_797_158_712_000_000_000), "20261213T104512Z");
    }

    #[test]
    fn run_info_round_trips_through_metadata() {
        let mut r = RunInfo::new("sim-3", 1_797_158_712_000_000_000);
        r.mode = "fly".into();
        r.solver = "admm".into();
        r.drones = vec!["cf1".into(), "cf2".into()];
        r.profile_file = "sim-3.toml".into();
        let back = RunInfo::from_metadata(&r.to_metadata());
        assert_eq!(back, r);
        assert_eq!(r.to_metadata()["start_utc"], "2026-12-13T10:45:12.000Z");
    }

    #[test]
    fn file_names_are_sanitised() {
        assert_eq!(file_safe("sim 3/x"), "sim_3_x");
        assert_eq!(file_safe(""), "run");
    }
}
