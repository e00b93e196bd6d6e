//! The connect-time checks, arming and crash recovery, through crazyflie-lib: reads what
//! [`core::preflight`](super::core::preflight) judges (firmware and CRTP protocol version,
//! device type, `firmware.*`, every `deck.bc*` parameter of the drone's TOC, `pm.vbat`,
//! `pm.state`, `supervisor.info`), arms a drone that needs it and waits until the supervisor
//! lets it fly, and sends a crash-recovery request and checks its effect.
//!
//! crazyflie-lib 0.8.2's `send_arming_request` / `send_crash_recovery_request` are
//! fire-and-forget: the effect is read back from the supervisor bitfield (streamed by a
//! short-lived log block), every wait is bounded, and a request that got lost is sent again. Each reading is bounded too: a drone
//! that does not answer fails with the reading it was at, never hangs the swarm.
//!
//! Units: volts, seconds.

use std::time::Duration;

use crazyflie_lib::Crazyflie;

use super::bringup::{DroneEvent, next_sample, start_block};
use super::core::preflight::{
    self as rules, PositioningKind, PreflightFacts, PreflightRules, Recovery, Severity, Verdict,
};
use crate::profile::{DroneConfig, Profile};

/// How long arming may take before it counts as failed (the firmware's spin-up on a
/// Brushless is `supervisor.spinupTimeout`, 1 s by default), s.
pub const ARM_TIMEOUT_S: f64 = 3.0;
/// How long a crash recovery may take to show in the bitfield, s.
pub const RECOVER_TIMEOUT_S: f64 = 2.0;
/// Re-send a fire-and-forget supervisor request this often while waiting for its effect.
const RESEND: Duration = Duration::from_millis(300);
/// Poll the bitfield this often (crazyflie-lib caches it for 100 ms).
const POLL: Duration = Duration::from_millis(100);

/// The positioning a drone uses. The one place where the profile's positioning setting
/// becomes the checks' [`PositioningKind`]; the Flow Deck is the default.
pub fn positioning_of(drone: &DroneConfig) -> PositioningKind {
    use crate::profile::PositioningSystem;
    match drone.positioning {
        PositioningSystem::Flowdeck => PositioningKind::FlowDeck,
        PositioningSystem::Lighthouse => PositioningKind::Lighthouse,
        PositioningSystem::Mocap => PositioningKind::ExternalPose,
    }
}

/// The checks' rules from the profile (battery thresholds of `[failsafe]`).
pub fn rules_of(profile: &Profile) -> PreflightRulesBase {
    PreflightRulesBase {
        battery_critical_v: profile.failsafe.battery_critical_v,
        battery_warning_v: profile.failsafe.battery_warning_v,
    }
}

/// The profile-wide part of [`PreflightRules`] (the positioning is per drone).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PreflightRulesBase {
    pub battery_critical_v: f64,
    pub battery_warning_v: f64,
}

impl Default for PreflightRulesBase {
    /// The `[failsafe]` defaults.
    fn default() -> Self {
        let f = crate::profile::FailsafeConfig::default();
        Self {
            battery_critical_v: f.battery_critical_v,
            battery_warning_v: f.battery_warning_v,
        }
    }
}

impl PreflightRulesBase {
    pub fn for_drone(&self, drone: &DroneConfig) -> PreflightRules {
        PreflightRules {
            battery_critical_v: self.battery_critical_v,
            battery_warning_v: self.battery_warning_v,
            positioning: positioning_of(drone),
        }
    }
}

/// `future` within `limit`, `None` on silence, an error or a panic inside crazyflie-lib.
async fn within<T, E>(
    limit: Duration,
    future: impl std::future::Future<Output = Result<T, E>>,
) -> Option<T> {
    match tokio::time::timeout(limit, crate::contain::guard(future)).await {
        Ok(Ok(Ok(v))) => Some(v),
        _ => None,
    }
}

/// Read everything the checks judge. Each reading is bounded by `limit`; a reading that
/// fails is `None` in the facts (the verdict says so).
pub async fn read_facts(cf: &Crazyflie, limit: Duration) -> PreflightFacts {
    let mut f = PreflightFacts {
        protocol_version: within(limit, cf.platform.protocol_version()).await,
        firmware_version: within(limit, cf.platform.firmware_version())
            .await
            .map(|s| s.trim_end_matches('\0').trim().to_string()),
        device_type: within(limit, cf.platform.device_type_name())
            .await
            .map(|s| s.trim_end_matches('\0').trim().to_string()),
        ..Default::default()
    };
    let names = cf.param.names();
    let has = |n: &str| names.iter().any(|x| x == n);
    if has("firmware.revision0") && has("firmware.revision1") {
        let r0 = within(limit, cf.param.get_lossy("firmware.revision0")).await;
        let r1 = within(limit, cf.param.get_lossy("firmware.revision1")).await;
        if let (Some(a), Some(b)) = (r0, r1) {
            f.revision = Some((a as u32, b as u16));
        }
    }
    if has("firmware.modified") {
        f.modified = within(limit, cf.param.get_lossy("firmware.modified"))
            .await
            .map(|v| v != 0.0);
    }
    let mut decks: Vec<&String> = names.iter().filter(|n| n.starts_with("deck.bc")).collect();
    decks.sort();
    for n in decks {
        if let Some(v) = within(limit, cf.param.get_lossy(n)).await {
            f.decks.push((n.clone(), v >= 1.0));
        }
    }
    // One sample of the battery and the supervisor from a short-lived log block.
    let vars: Vec<&str> = ["pm.vbat", "pm.state", "supervisor.info"]
        .into_iter()
        .filter(|v| cf.log.get_type(v).is_ok())
        .collect();
    if !vars.is_empty()
        && let Ok(Ok(stream)) = tokio::time::timeout(limit, start_block(cf, &vars, 10)).await
    {
        if let Ok(Ok(Some(s))) = tokio::time::timeout(limit, next_sample(&stream)).await {
            let get = |k: &str| s.data.get(k).map(|v| v.to_f64_lossy());
            f.battery_v = get("pm.vbat").filter(|v| v.is_finite());
            f.pm_state = get("pm.state").map(|v| v as i8);
            f.supervisor_bits = get("supervisor.info").map(|v| v as u16);
        }
        let _ = tokio::time::timeout(limit, stream.stop()).await;
    }
    if f.supervisor_bits.is_none() {
        f.supervisor_bits = within(limit, cf.supervisor.read_bitfield())
            .await
            .map(|i| i.raw);
    }
    f
}

/// The connect-time checks of drone `index`: read, judge, report ([`DroneEvent::Preflight`]),
/// and `Err` with the blocking findings when its take-off is refused.
pub async fn run_checks(
    index: usize,
    cf: &Crazyflie,
    rules: &PreflightRules,
    limit: Duration,
    events: &tokio::sync::mpsc::UnboundedSender<DroneEvent>,
) -> Result<Verdict, String> {
    let facts = read_facts(cf, limit).await;
    let verdict = rules::assess(&facts, rules);
    let summary = rules::summary(&facts, &verdict);
    let _ = events.send(DroneEvent::Preflight(
        index,
        Box::new(PreflightReport {
            summary,
            facts,
            verdict: verdict.clone(),
        }),
    ));
    match verdict.blocked() {
        Some(why) => Err(format!("pre-flight check refused take-off: {why}")),
        None => Ok(verdict),
    }
}

/// What [`run_checks`] found, for the mission (event log, screen, headless output).
#[derive(Clone, Debug, PartialEq)]
pub struct PreflightReport {
    /// One line (`fw 2026.08 · CRTP 12 · … · 4.18 V`).
    pub summary: String,
    pub facts: PreflightFacts,
    pub verdict: Verdict,
}

impl PreflightReport {
    /// Event lines: the summary first, then each finding above a note, most severe first.
    pub fn lines(&self) -> Vec<(Severity, String)> {
        let worst = self
            .verdict
            .findings
            .iter()
            .map(|f| f.severity)
            .max()
            .unwrap_or(Severity::Note);
        let mut out = vec![(worst, format!("pre-flight: {}", self.summary))];
        let mut rest: Vec<_> = self
            .verdict
            .findings
            .iter()
            .filter(|f| f.severity > Severity::Note || f.text.starts_with("arming"))
            .collect();
        rest.sort_by_key(|f| std::cmp::Reverse(f.severity));
        for f in rest {
            let tag = match f.severity {
                Severity::Block => "refused",
                Severity::Warn => "warning",
                Severity::Note => "note",
            };
            out.push((f.severity, format!("pre-flight {tag}: {}", f.text)));
        }
        out
    }
}

/// The supervisor bitfield as the drone streams it: a short-lived log block of
/// `supervisor.info` every 20 ms. (crazyflie-lib's `read_bitfield` caches its answer for
/// 100 ms of wall-clock time, which on a paused test clock is any number of simulated
/// seconds: a wait for a change would read the same stale bits.)
struct BitsWatch {
    stream: Option<crazyflie_lib::subsystems::log::LogStream>,
}

impl BitsWatch {
    async fn start(cf: &Crazyflie) -> Self {
        let stream = if cf.log.get_type("supervisor.info").is_ok() {
            tokio::time::timeout(
                Duration::from_secs(1),
                start_block(cf, &["supervisor.info"], BITS_PERIOD_MS),
            )
            .await
            .ok()
            .and_then(Result::ok)
        } else {
            None
        };
        Self { stream }
    }

    /// The next bits (bounded), from the log block, else from `read_bitfield`.
    async fn next(&self, cf: &Crazyflie) -> Result<u16, String> {
        let unread = || "the supervisor state could not be read".to_string();
        match &self.stream {
            Some(stream) => loop {
                match tokio::time::timeout(Duration::from_secs(1), next_sample(stream)).await {
                    Ok(Ok(Some(s))) => {
                        if let Some(v) = s.data.get("supervisor.info") {
                            return Ok(v.to_f64_lossy() as u16);
                        }
                    }
                    Ok(Err(_)) => continue, // a malformed packet: wait for the next
                    _ => return Err(unread()),
                }
            },
            None => {
                tokio::time::sleep(POLL).await;
                within(Duration::from_secs(1), cf.supervisor.read_bitfield())
                    .await
                    .map(|i| i.raw)
                    .ok_or_else(unread)
            }
        }
    }

    async fn stop(self) {
        if let Some(stream) = self.stream {
            let _ = tokio::time::timeout(Duration::from_secs(1), stream.stop()).await;
        }
    }
}

/// The period of [`BitsWatch`]'s log block, ms.
const BITS_PERIOD_MS: u64 = 20;

/// Arm the drone if it needs arming and wait until the supervisor lets it fly (armed and
/// "can fly"), re-sending the request while waiting; bounded by [`ARM_TIMEOUT_S`]. `Ok(true)`
/// when it was armed here, `Ok(false)` when it needed no arming.
pub async fn arm_if_needed(cf: &Crazyflie) -> Result<bool, String> {
    let watch = BitsWatch::start(cf).await;
    let r = arm_watched(cf, &watch).await;
    watch.stop().await;
    r
}

async fn arm_watched(cf: &Crazyflie, watch: &BitsWatch) -> Result<bool, String> {
    let first = watch.next(cf).await?;
    if let Some(why) = rules::takeoff_blocker(first) {
        return Err(why.to_string());
    }
    if !rules::needs_arming(first) {
        return Ok(false);
    }
    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(ARM_TIMEOUT_S);
    let mut last_sent: Option<tokio::time::Instant> = None;
    let mut raw = first;
    loop {
        let armed = raw & (1 << rules::bits::ARMED) != 0;
        let can_fly = raw & (1 << rules::bits::CAN_FLY) != 0;
        if armed && can_fly {
            return Ok(true);
        }
        if let Some(why) = rules::takeoff_blocker(raw) {
            return Err(format!("arming failed: {why}"));
        }
        let now = tokio::time::Instant::now();
        if now >= deadline {
            return Err(format!(
                "arming failed: not armed and ready {ARM_TIMEOUT_S:.0} s after the request \
                 (supervisor bits {raw:#06x})"
            ));
        }
        if !armed && last_sent.is_none_or(|t| now - t >= RESEND) {
            cf.supervisor
                .send_arming_request(true)
                .await
                .map_err(|e| format!("arming failed: {e}"))?;
            last_sent = Some(now);
        }
        raw = watch.next(cf).await?;
    }
}

/// The outcome of a crash-recovery request.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RecoverOutcome {
    Recovered,
    NotCrashed,
    /// Refused or not taken: why, in words.
    Refused(String),
}

/// Send a crash recovery if the drone is crashed and upright, and wait until the bitfield
/// shows it no longer crashed (bounded by [`RECOVER_TIMEOUT_S`]).
pub async fn recover(cf: &Crazyflie) -> RecoverOutcome {
    let watch = BitsWatch::start(cf).await;
    let r = recover_watched(cf, &watch).await;
    watch.stop().await;
    r
}

async fn recover_watched(cf: &Crazyflie, watch: &BitsWatch) -> RecoverOutcome {
    let raw = match watch.next(cf).await {
        Ok(b) => b,
        Err(e) => return RecoverOutcome::Refused(e),
    };
    match rules::recovery(raw) {
        Recovery::NotCrashed => return RecoverOutcome::NotCrashed,
        Recovery::Locked => {
            return RecoverOutcome::Refused("locked: only a reboot helps".into());
        }
        Recovery::StillTumbled => {
            return RecoverOutcome::Refused(
                "still tumbled: put it upright and level first (the firmware refuses)".into(),
            );
        }
        Recovery::Send => {}
    }
    // Recovered, the supervisor goes on to ReadyToFly, where the stabilizer runs the active
    // setpoint unchanged (`supervisorOverrideSetpoint` only nulls it in the other states):
    // the last setpoint flown before the crash would spin the motors up, and with it 2 s
    // stale the commander watchdog then locks the drone (`supervisor.c`,
    // `COMMANDER_WDT_TIMEOUT_SHUTDOWN`). So the active setpoint is made a stop first, and
    // control handed back to the high-level commander, whose idle null setpoints follow.
    if !super::control::send_stop(cf).await {
        return RecoverOutcome::Refused(
            "the stop setpoint before the recovery was not sent".into(),
        );
    }
    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(RECOVER_TIMEOUT_S);
    let mut last_sent: Option<tokio::time::Instant> = None;
    loop {
        let now = tokio::time::Instant::now();
        if last_sent.is_none_or(|t| now - t >= RESEND) {
            if let Err(e) = cf.supervisor.send_crash_recovery_request().await {
                return RecoverOutcome::Refused(e.to_string());
            }
            last_sent = Some(now);
        }
        let raw = match watch.next(cf).await {
            Ok(b) => b,
            Err(e) => return RecoverOutcome::Refused(e),
        };
        match rules::recovery(raw) {
            Recovery::NotCrashed => return RecoverOutcome::Recovered,
            Recovery::Send => {}
            Recovery::StillTumbled => {
                return RecoverOutcome::Refused("tumbled again: put it upright".into());
            }
            Recovery::Locked => return RecoverOutcome::Refused("locked".into()),
        }
        if tokio::time::Instant::now() >= deadline {
            return RecoverOutcome::Refused(format!(
                "still crashed {RECOVER_TIMEOUT_S:.0} s after the request"
            ));
        }
    }
}

/// One drone's line of `cfswarm check --connect`: its report, or why it could not be
/// checked.
pub struct FleetCheck {
    pub name: String,
    pub uri: String,
    pub result: Result<PreflightReport, String>,
}

impl FleetCheck {
    /// May this drone fly (connected, and no blocking finding)?
    pub fn passed(&self) -> bool {
        self.result
            .as_ref()
            .is_ok_and(|r| r.verdict.blocked().is_none())
    }
}

/// Connect to every drone of `profile` at once (through crazyflie-lib, as a flight
/// would), run the checks, disconnect; nothing is armed, no parameter is written. A drone
/// that does not answer within `[flight] connect_timeout_s` is reported, the others are not
/// held up. Virtual (`sim://`) drones are reached through `env`.
pub async fn check_fleet(profile: &Profile, env: &crate::link::LinkEnv) -> Vec<FleetCheck> {
    let base = rules_of(profile);
    let limit = Duration::from_secs_f64(profile.flight.connect_timeout_s);
    let tasks: Vec<_> = profile
        .drones
        .iter()
        .map(|d| {
            let d = d.clone();
            let env = env.clone();
            let rules = base.for_drone(&d);
            tokio::spawn(async move {
                let result = async {
                    let (conn, probe) =
                        tokio::time::timeout(limit, crate::link::open(&d.uri, &env))
                            .await
                            .map_err(|_| "opening the link timed out".to_string())?
                            .map_err(|e| e.to_string())?;
                    let cf =
                        crate::link::connect_link(&d.uri, conn, &probe, limit, env.toc_cache())
                            .await
                            .map_err(|e| e.to_string())?;
                    let facts = read_facts(&cf, limit).await;
                    let _ = tokio::time::timeout(limit, cf.disconnect()).await;
                    let verdict = rules::assess(&facts, &rules);
                    Ok(PreflightReport {
                        summary: rules::summary(&facts, &verdict),
                        facts,
                        verdict,
                    })
                }
                .await;
                FleetCheck {
                    name: d.name.clone(),
                    uri: d.uri.to_string(),
                    result,
                }
            })
        })
        .collect();
    let mut out = Vec::new();
    for (t, d) in tasks.into_iter().zip(&profile.drones) {
        out.push(t.await.unwrap_or_else(|e| FleetCheck {
            name: d.name.clone(),
            uri: d.uri.to_string(),
            result: Err(format!("the check failed: {e}")),
        }));
    }
    out
}
