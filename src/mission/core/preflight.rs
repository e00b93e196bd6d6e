//! Connect-time checks as plain decisions: what a drone reported when it connected
//! ([`PreflightFacts`]: firmware and CRTP protocol version, decks, battery, supervisor) judged
//! against the profile's rules ([`PreflightRules`]) into findings that block its take-off,
//! only warn, or just inform ([`Verdict`]); and the supervisor rules of arming and crash
//! recovery read from the `supervisor.info` bitfield.
//!
//! Facts from the firmware (crazyflie-firmware, read for the meaning of each value):
//! - `supervisor.info` bits (`src/modules/src/supervisor.c`, `updateLogData`): 0 can be armed,
//!   1 armed, 2 auto-arming, 3 can fly, 4 flying, 5 tumbled, 6 locked, 7 crashed, 8–10 the
//!   high-level commander, 11 deck fault.
//! - A build with `CONFIG_MOTORS_REQUIRE_ARMING` (the Crazyflie 2.1 Brushless,
//!   `configs/cf21bl_defconfig`) has auto-arming off: bit 2 clear, and the supervisor stays in
//!   "pre-flight checks passed" until a client arms it (`supervisorRequestArming`, accepted
//!   only in that state). A brushed Crazyflie 2.1 arms itself.
//! - Crash recovery (`supervisorRequestCrashRecovery`) only clears "crashed" once the drone
//!   is no longer tumbled (upright and level); "locked" needs a reboot.
//! - `pm.state` (`src/hal/interface/pm.h`): 0 battery, 1 charging, 2 charged, 3 low power,
//!   4 shut down.
//!
//! Units: volts. No I/O here: [`crate::mission::preflight`] reads the facts through
//! crazyflie-lib and acts on the verdict.

/// `supervisor.info` bit numbers (firmware `supervisor.c`).
pub mod bits {
    pub const CAN_BE_ARMED: u16 = 0;
    pub const ARMED: u16 = 1;
    pub const AUTO_ARM: u16 = 2;
    pub const CAN_FLY: u16 = 3;
    pub const FLYING: u16 = 4;
    pub const TUMBLED: u16 = 5;
    pub const LOCKED: u16 = 6;
    pub const CRASHED: u16 = 7;
    pub const DECK_FAULT: u16 = 11;
}

fn bit(raw: u16, n: u16) -> bool {
    raw & (1 << n) != 0
}

/// How a drone knows where it is; each needs its own deck (or none).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PositioningKind {
    /// Flow Deck (v2, or v1): optical flow and a ToF height, relative to the origin.
    #[default]
    FlowDeck,
    /// Lighthouse deck: absolute, from the base stations.
    Lighthouse,
    /// External position/pose from a motion-capture system: no deck needed.
    ExternalPose,
}

impl PositioningKind {
    /// The deck parameters (`deck.bc*`) of which at least one must read 1.
    pub fn required_decks(self) -> &'static [&'static str] {
        match self {
            PositioningKind::FlowDeck => &["deck.bcFlow2", "deck.bcFlow"],
            PositioningKind::Lighthouse => &["deck.bcLighthouse4"],
            PositioningKind::ExternalPose => &[],
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            PositioningKind::FlowDeck => "Flow Deck",
            PositioningKind::Lighthouse => "Lighthouse deck",
            PositioningKind::ExternalPose => "external pose",
        }
    }
}

/// What a drone reported at connect. `None` is "could not be read" (the request failed or
/// the firmware lacks the parameter/variable).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PreflightFacts {
    /// CRTP protocol version (platform port, checked by crazyflie-lib at connect).
    pub protocol_version: Option<u8>,
    /// Firmware version string (`2026.08`, `2026.08 +12` for a git build).
    pub firmware_version: Option<String>,
    /// Device type (`Crazyflie 2.1`, `Crazyflie 2.1 Brushless`).
    pub device_type: Option<String>,
    /// `firmware.revision0` (u32) and `firmware.revision1` (u16): the build's git hash.
    pub revision: Option<(u32, u16)>,
    /// `firmware.modified`: built from a tree with local changes.
    pub modified: Option<bool>,
    /// Every `deck.bc*` parameter of the drone's TOC with its value (1 = deck found).
    pub decks: Vec<(String, bool)>,
    /// `pm.vbat`, V.
    pub battery_v: Option<f64>,
    /// `pm.state`.
    pub pm_state: Option<i8>,
    /// `supervisor.info`.
    pub supervisor_bits: Option<u16>,
}

impl PreflightFacts {
    /// The decks present, by parameter name without `deck.` (`bcFlow2`).
    pub fn decks_present(&self) -> Vec<&str> {
        self.decks
            .iter()
            .filter(|(_, on)| *on)
            .map(|(n, _)| n.strip_prefix("deck.").unwrap_or(n))
            .collect()
    }
}

/// The profile's rules for the checks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PreflightRules {
    /// At rest below this, take-off is refused (the profile's `failsafe.battery_critical_v`:
    /// a battery already below the in-flight landing threshold on the floor would land at
    /// once), V.
    pub battery_critical_v: f64,
    /// At rest below this, a warning (`failsafe.battery_warning_v`), V.
    pub battery_warning_v: f64,
    pub positioning: PositioningKind,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Severity {
    Note,
    Warn,
    /// Take-off refused: the drone is reported failed, the others go on.
    Block,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Finding {
    pub severity: Severity,
    pub text: String,
}

/// The checks' outcome for one drone.
#[derive(Clone, Debug, PartialEq)]
pub struct Verdict {
    pub findings: Vec<Finding>,
    /// The drone arms only on request (auto-arming off): the console arms it at take-off.
    pub needs_arming: bool,
}

impl Verdict {
    /// The blocking findings joined, or `None` when the drone may fly.
    pub fn blocked(&self) -> Option<String> {
        let b: Vec<&str> = self
            .findings
            .iter()
            .filter(|f| f.severity == Severity::Block)
            .map(|f| f.text.as_str())
            .collect();
        (!b.is_empty()).then(|| b.join("; "))
    }

    pub fn warnings(&self) -> impl Iterator<Item = &str> {
        self.findings
            .iter()
            .filter(|f| f.severity == Severity::Warn)
            .map(|f| f.text.as_str())
    }
}

/// True when the drone must be armed by a request before it can fly: not armed and not
/// auto-arming (and not locked, which no arming cures).
pub fn needs_arming(raw: u16) -> bool {
    !bit(raw, bits::ARMED) && !bit(raw, bits::AUTO_ARM) && !bit(raw, bits::LOCKED)
}

/// True when the supervisor reports a crash (tumbled in flight, motors cut: `supervisor.c`).
pub fn crashed(raw: u16) -> bool {
    bit(raw, bits::CRASHED)
}

/// Why a drone in this supervisor state cannot take off now, or `None`.
pub fn takeoff_blocker(raw: u16) -> Option<&'static str> {
    if bit(raw, bits::LOCKED) {
        Some("the supervisor is locked (reboot the drone)")
    } else if bit(raw, bits::CRASHED) {
        Some("the drone crashed: put it upright and recover it (crash-recovery key)")
    } else if bit(raw, bits::TUMBLED) {
        Some("the drone is tumbled: put it upright and level")
    } else {
        None
    }
}

/// What a crash-recovery request can do in this state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Recovery {
    /// Crashed and upright: send the request.
    Send,
    /// Not crashed: nothing to recover.
    NotCrashed,
    /// Crashed and still tumbled: the firmware refuses until it is put upright.
    StillTumbled,
    /// Locked: only a reboot helps.
    Locked,
}

pub fn recovery(raw: u16) -> Recovery {
    if bit(raw, bits::LOCKED) {
        Recovery::Locked
    } else if !bit(raw, bits::CRASHED) {
        Recovery::NotCrashed
    } else if bit(raw, bits::TUMBLED) {
        Recovery::StillTumbled
    } else {
        Recovery::Send
    }
}

/// Judge `facts` against `rules`.
pub fn assess(facts: &PreflightFacts, rules: &PreflightRules) -> Verdict {
    let mut findings = Vec::new();
    let mut add = |severity, text: String| findings.push(Finding { severity, text });

    match (&facts.firmware_version, facts.protocol_version) {
        (Some(v), Some(p)) => add(Severity::Note, format!("firmware {v}, CRTP protocol {p}")),
        (None, Some(p)) => add(
            Severity::Warn,
            format!("firmware version not reported (CRTP protocol {p})"),
        ),
        (_, None) => add(Severity::Warn, "CRTP protocol version not reported".into()),
    }
    if facts.modified == Some(true) {
        add(
            Severity::Warn,
            "firmware built from a modified tree (firmware.modified = 1)".into(),
        );
    }

    // Positioning deck.
    let need = rules.positioning.required_decks();
    if !need.is_empty() {
        let known: Vec<&(String, bool)> = facts
            .decks
            .iter()
            .filter(|(n, _)| need.contains(&n.as_str()))
            .collect();
        if known.is_empty() {
            add(
                Severity::Warn,
                format!(
                    "cannot check the {}: the firmware has no {} parameter",
                    rules.positioning.name(),
                    need.join(" / ")
                ),
            );
        } else if !known.iter().any(|(_, on)| *on) {
            add(
                Severity::Block,
                format!(
                    "no {} detected ({} = 0), which this drone's positioning needs",
                    rules.positioning.name(),
                    need.join(" / ")
                ),
            );
        }
    }

    // Battery, at rest.
    match facts.battery_v {
        Some(v) if v < rules.battery_critical_v => add(
            Severity::Block,
            format!(
                "battery {v:.2} V below the critical {:.2} V",
                rules.battery_critical_v
            ),
        ),
        Some(v) if v < rules.battery_warning_v => add(
            Severity::Warn,
            format!(
                "battery {v:.2} V below the warning level {:.2} V",
                rules.battery_warning_v
            ),
        ),
        Some(_) => {}
        None => add(Severity::Warn, "battery voltage (pm.vbat) not read".into()),
    }
    match facts.pm_state {
        Some(3) => add(
            Severity::Block,
            "the firmware reports low power (pm.state = 3)".into(),
        ),
        Some(4) => add(
            Severity::Block,
            "the firmware reports shutting down (pm.state = 4)".into(),
        ),
        Some(1 | 2) => add(
            Severity::Warn,
            "on USB power or the charger (pm.state charging/charged)".into(),
        ),
        _ => {}
    }

    // Supervisor.
    let mut needs_arm = false;
    match facts.supervisor_bits {
        None => add(
            Severity::Warn,
            "supervisor state not read (firmware before CRTP protocol 12?)".into(),
        ),
        Some(raw) => {
            if bit(raw, bits::LOCKED) {
                add(
                    Severity::Block,
                    "the supervisor is locked: reboot the drone".into(),
                );
            } else if bit(raw, bits::TUMBLED) {
                add(
                    Severity::Block,
                    "the drone is tumbled: put it upright and level, then retry".into(),
                );
            } else if bit(raw, bits::CRASHED) {
                add(
                    Severity::Warn,
                    "the drone crashed earlier: recover it (crash-recovery key) before take-off"
                        .into(),
                );
            }
            if bit(raw, bits::DECK_FAULT) {
                add(Severity::Block, "a deck reports a hardware fault".into());
            }
            needs_arm = needs_arming(raw);
            if needs_arm {
                add(
                    Severity::Note,
                    "arming required (auto-arming off): the console arms it at take-off".into(),
                );
            } else if takeoff_blocker(raw).is_none() && !bit(raw, bits::CAN_FLY) {
                add(
                    Severity::Note,
                    "the supervisor does not let it fly yet (pre-flight checks running)".into(),
                );
            }
        }
    }
    Verdict {
        findings,
        needs_arming: needs_arm,
    }
}

/// One line for a drone's detail cell and the headless output:
/// `fw 2026.08 · CRTP 12 · Crazyflie 2.1 · decks bcFlow2 · 4.18 V · arm at take-off`.
pub fn summary(facts: &PreflightFacts, verdict: &Verdict) -> String {
    let mut parts = Vec::new();
    if let Some(v) = &facts.firmware_version {
        parts.push(format!("fw {v}"));
    }
    if let Some(p) = facts.protocol_version {
        parts.push(format!("CRTP {p}"));
    }
    if let Some(d) = &facts.device_type {
        parts.push(d.clone());
    }
    let decks = facts.decks_present();
    parts.push(if decks.is_empty() {
        "no decks".to_string()
    } else {
        format!("decks {}", decks.join(","))
    });
    if let Some(v) = facts.battery_v {
        parts.push(format!("{v:.2} V"));
    }
    if verdict.needs_arming {
        parts.push("arm at take-off".into());
    }
    let warns = verdict.warnings().count();
    if warns > 0 {
        parts.push(format!(
            "{warns} warning{}",
            if warns == 1 { "" } else { "s" }
        ));
    }
    if verdict.blocked().is_some() {
        parts.push("REFUSED".into());
    }
    parts.join(" · ")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A brushed Crazyflie 2.1 at boot: auto-armed, ready (bits 1, 2, 3), Flow Deck v2,
    /// full battery.
    fn good() -> PreflightFacts {
        PreflightFacts {
            protocol_version: Some(12),
            firmware_version: Some("2026.08".into()),
            device_type: Some("Crazyflie 2.1".into()),
            revision: Some((0xaa9d_4e9d, 0xc87b)),
            modified: Some(false),
            decks: vec![
                ("deck.bcFlow2".into(), true),
                ("deck.bcLighthouse4".into(), false),
            ],
            battery_v: Some(4.15),
            pm_state: Some(0),
            supervisor_bits: Some(0b1110),
        }
    }

    const RULES: PreflightRules = PreflightRules {
        battery_critical_v: 3.7,
        battery_warning_v: 3.8,
        positioning: PositioningKind::FlowDeck,
    };

    #[test]
    fn a_ready_brushed_drone_passes_with_only_the_version_note() {
        let v = assess(&good(), &RULES);
        assert_eq!(v.blocked(), None);
        assert_eq!(v.warnings().count(), 0, "{v:?}");
        assert!(!v.needs_arming);
        assert_eq!(
            summary(&good(), &v),
            "fw 2026.08 · CRTP 12 · Crazyflie 2.1 · decks bcFlow2 · 4.15 V"
        );
    }

    #[test]
    fn battery_below_critical_or_low_power_blocks_below_warning_warns() {
        let mut f = good();
        f.battery_v = Some(3.6);
        let v = assess(&f, &RULES);
        assert_eq!(
            v.blocked().as_deref(),
            Some("battery 3.60 V below the critical 3.70 V")
        );
        assert!(summary(&f, &v).ends_with("REFUSED"));
        f.battery_v = Some(3.75);
        let v = assess(&f, &RULES);
        assert_eq!(v.blocked(), None);
        assert_eq!(v.warnings().count(), 1);
        f.pm_state = Some(3);
        assert!(assess(&f, &RULES).blocked().unwrap().contains("low power"));
        f.pm_state = Some(1);
        f.battery_v = Some(4.2);
        let v = assess(&f, &RULES);
        assert_eq!(v.blocked(), None);
        assert!(v.warnings().next().unwrap().contains("charg"));
    }

    #[test]
    fn the_positioning_kind_decides_which_deck_is_needed() {
        let mut f = good();
        f.decks = vec![
            ("deck.bcFlow2".into(), false),
            ("deck.bcFlow".into(), false),
            ("deck.bcLighthouse4".into(), true),
        ];
        let v = assess(&f, &RULES);
        assert!(v.blocked().unwrap().contains("no Flow Deck"), "{v:?}");
        let lh = PreflightRules {
            positioning: PositioningKind::Lighthouse,
            ..RULES
        };
        assert_eq!(assess(&f, &lh).blocked(), None);
        let mocap = PreflightRules {
            positioning: PositioningKind::ExternalPose,
            ..RULES
        };
        f.decks.clear();
        assert_eq!(assess(&f, &mocap).blocked(), None);
        // A Flow Deck v1 counts as a Flow Deck.
        f.decks = vec![("deck.bcFlow".into(), true)];
        assert_eq!(assess(&f, &RULES).blocked(), None);
        // A firmware without the parameter: cannot check, so a warning, not a refusal.
        f.decks.clear();
        let v = assess(&f, &RULES);
        assert_eq!(v.blocked(), None);
        assert!(v.warnings().next().unwrap().contains("cannot check"));
    }

    #[test]
    fn supervisor_locked_tumbled_and_deck_fault_block_crashed_warns() {
        let with = |raw| {
            let mut f = good();
            f.supervisor_bits = Some(raw);
            assess(&f, &RULES)
        };
        assert!(with(1 << 6).blocked().unwrap().contains("locked"));
        assert!(with(1 << 5 | 0b110).blocked().unwrap().contains("tumbled"));
        assert!(with(0b1110 | 1 << 11).blocked().unwrap().contains("deck"));
        let crashed = with(1 << 7 | 0b100);
        assert_eq!(crashed.blocked(), None);
        assert!(crashed.warnings().any(|w| w.contains("recover")));
    }

    #[test]
    fn a_drone_without_auto_arming_needs_arming_until_armed() {
        // Brushless at boot: pre-flight checks passed, can be armed, nothing else.
        let mut f = good();
        f.supervisor_bits = Some(0b0001);
        let v = assess(&f, &RULES);
        assert!(v.needs_arming && v.blocked().is_none());
        assert!(summary(&f, &v).contains("arm at take-off"));
        assert!(needs_arming(0b0001));
        assert!(!needs_arming(0b1010), "armed and ready");
        assert!(
            !needs_arming(0b0100),
            "auto-arming: the firmware arms itself"
        );
        assert!(!needs_arming(1 << 6), "locked: arming cannot help");
    }

    #[test]
    fn take_off_and_recovery_follow_the_supervisor_bits() {
        assert_eq!(takeoff_blocker(0b1110), None);
        assert!(takeoff_blocker(1 << 7).unwrap().contains("crashed"));
        assert!(takeoff_blocker(1 << 5).unwrap().contains("tumbled"));
        assert!(takeoff_blocker(1 << 6 | 1 << 7).unwrap().contains("locked"));
        assert_eq!(recovery(0b1110), Recovery::NotCrashed);
        assert_eq!(recovery(1 << 7 | 1 << 5), Recovery::StillTumbled);
        assert_eq!(recovery(1 << 7), Recovery::Send);
        assert_eq!(recovery(1 << 7 | 1 << 6), Recovery::Locked);
    }

    #[test]
    fn missing_readings_warn_and_never_block() {
        let f = PreflightFacts::default();
        let v = assess(&f, &RULES);
        assert_eq!(v.blocked(), None);
        assert!(v.warnings().count() >= 3, "{v:?}");
    }
}
