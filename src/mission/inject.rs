//! Test-only fault injection, hidden from `--help`: the environment variable
//! `CFSWARM_INJECT_FAULT=KIND@SECONDS` makes a real fault happen in a running flight so the
//! safety tests can drive the binary through its exit paths. Inert unless set (and only read
//! by `cfswarm fly` and `cfswarm ladder`); a malformed value is an error, never ignored.
//!
//! Kinds (SECONDS counts from the first take-off, on the run clock, so virtual in `--fast`):
//! - `planner-panic`: the planner's next solve panics on its own thread (`cfswarm-planner`);
//! - `recorder-error`: the MCAP writer thread fails as on a write error; later records are
//!   dropped, the file still gets its summary and index when the flight ends;
//! - `planner-late`: the planner's next [`LATE_SOLVES`] solves take [`LATE_EXTRA_MS`] longer
//!   (slept on its thread in real time, charged to the virtual clock in `--fast`), so their
//!   results miss their deadline — a run of late calls several seconds long, as an
//!   overloaded solver's: the drones fly the last plan's checked continuation
//!   ([`crate::plan::continuation`]) for those periods.

/// The environment variable.
pub const ENV_VAR: &str = "CFSWARM_INJECT_FAULT";

/// Which fault.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FaultKind {
    PlannerPanic,
    RecorderError,
    PlannerLate,
}

/// `planner-late`: how many solves are slowed (three times the horizon of the default
/// profiles: longer than any plan lasts, so the fallback must go on beyond it) …
pub const LATE_SOLVES: u32 = 30;
/// … and by how much each, ms (more than a period of 100 ms).
pub const LATE_EXTRA_MS: f64 = 150.0;

/// A fault to inject `after_takeoff_s` seconds after the first take-off.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InjectedFault {
    pub kind: FaultKind,
    pub after_takeoff_s: f64,
}

impl InjectedFault {
    /// Parse `planner-panic@5s` / `recorder-error@2.5` (the `s` is optional).
    pub fn parse(text: &str) -> Result<Self, String> {
        let bad = |why: &str| {
            format!(
                "{ENV_VAR}={text:?}: {why} (expected planner-panic@SECONDS, planner-late@SECONDS or recorder-error@SECONDS)"
            )
        };
        let (kind, at) = text.split_once('@').ok_or_else(|| bad("no `@`"))?;
        let kind = match kind.trim() {
            "planner-panic" => FaultKind::PlannerPanic,
            "recorder-error" => FaultKind::RecorderError,
            "planner-late" => FaultKind::PlannerLate,
            _ => return Err(bad("unknown fault")),
        };
        let at = at.trim();
        let at = at.strip_suffix('s').unwrap_or(at);
        let after_takeoff_s: f64 = at.parse().map_err(|_| bad("bad time"))?;
        if !(after_takeoff_s.is_finite() && after_takeoff_s >= 0.0) {
            return Err(bad("time must be ≥ 0"));
        }
        Ok(Self {
            kind,
            after_takeoff_s,
        })
    }

    /// The fault the environment asks for, if any.
    pub fn from_env() -> Result<Option<Self>, String> {
        match std::env::var(ENV_VAR) {
            Ok(v) if !v.trim().is_empty() => Self::parse(&v).map(Some),
            _ => Ok(None),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_both_kinds_and_rejects_the_rest() {
        assert_eq!(
            InjectedFault::parse("planner-panic@5s"),
            Ok(InjectedFault {
                kind: FaultKind::PlannerPanic,
                after_takeoff_s: 5.0
            })
        );
        assert_eq!(
            InjectedFault::parse("recorder-error@2.5").map(|f| f.kind),
            Ok(FaultKind::RecorderError)
        );
        assert_eq!(
            InjectedFault::parse("planner-late@3").map(|f| f.kind),
            Ok(FaultKind::PlannerLate)
        );
        for bad in [
            "planner-panic",
            "disk-full@1s",
            "planner-panic@-1s",
            "planner-panic@x",
        ] {
            let e = InjectedFault::parse(bad).unwrap_err();
            assert!(e.contains(ENV_VAR), "{e}");
        }
    }
}
