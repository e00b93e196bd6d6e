//! The radio budget: what a profile asks of each Crazyradio, before anything flies.
//!
//! Drones share a radio when their URIs say so: `radio://N/…` (dongle N, crazyflie-link's
//! `LinkContext::get_radio(N)`), `sim://NAME?radio=N` (virtual radio N, default 0). UDP links
//! have no shared radio. crazyflie-link serves the links of one dongle in turn and polls
//! every open link continuously (`crate::sim::radio`), so each of `n` drones gets `C / n`
//! transactions per second, `C` the radio's rate (`[sim.radio] transaction_us`; for a real
//! dongle the same 1000/s default). Each transaction carries at most one packet each way, so
//! a drone needs max(uplink, downlink) packets/s of its share:
//!
//! - downlink: the state log block every `flight.telemetry_period_ms`, the status block every
//!   [`STATUS_PERIOD_MS`], one echo per second ([`PING_HZ`]);
//! - uplink: on-board, the setpoint stream at `flight.setpoint_rate_hz`; off-board, one
//!   rate-and-thrust setpoint per control tick (100 Hz); the echo.
//!
//! A share is used up to [`UTILISATION_LIMIT`] (the rest absorbs retransmits and keeps the
//! firmware's TX queue, and with it the telemetry latency, short). Over that, [`fit`] raises
//! the telemetry period to the shortest that fits (a multiple of 10 ms: the firmware's log
//! period unit), or says what else must give.

use std::collections::BTreeMap;
use std::fmt;

use crate::profile::{FlightMode, LinkUri, Profile};

/// The status log block's period (`mission::bringup`), ms.
pub const STATUS_PERIOD_MS: f64 = 100.0;
/// Echo requests per second (`mission::bringup`'s link check).
pub const PING_HZ: f64 = 1.0;
/// Off-board setpoints per second (`mission::runner::CONTROL_PERIOD_S` = 10 ms).
pub const OFFBOARD_SETPOINT_HZ: f64 = 100.0;
/// Fraction of a drone's share of the radio the profile may plan to use.
pub const UTILISATION_LIMIT: f64 = 0.8;
/// Transactions per second of a real Crazyradio (see `crate::sim::radio` for the figures).
pub const REAL_RADIO_TRANSACTIONS_PER_S: f64 = 1000.0;
/// The longest telemetry period the fit will choose, ms (10 Hz: the planner's period).
pub const MAX_TELEMETRY_PERIOD_MS: u32 = 100;

/// Which radio a link uses.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum RadioKey {
    Virtual(u8),
    Dongle(u8),
}

impl fmt::Display for RadioKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Virtual(n) => write!(f, "virtual radio {n}"),
            Self::Dongle(n) => write!(f, "Crazyradio {n}"),
        }
    }
}

impl RadioKey {
    /// The radio `uri` goes through (`None`: no shared radio, e.g. UDP or USB).
    pub fn of(uri: &LinkUri) -> Option<Self> {
        match uri {
            LinkUri::Sim { radio, .. } => Some(Self::Virtual(*radio)),
            LinkUri::Radio(s) => s
                .strip_prefix("radio://")
                .and_then(|r| r.split('/').next())
                .and_then(|n| n.parse().ok())
                .map(Self::Dongle),
            _ => None,
        }
    }

    /// A short name for topics and columns (`radio0`, `dongle0`).
    pub fn tag(&self) -> String {
        match self {
            Self::Virtual(n) => format!("radio{n}"),
            Self::Dongle(n) => format!("dongle{n}"),
        }
    }
}

/// Packets per second one drone asks for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Demand {
    pub uplink_pps: f64,
    pub downlink_pps: f64,
}

impl Demand {
    /// Transactions per second it needs (each carries one packet each way).
    pub fn transactions_per_s(&self) -> f64 {
        self.uplink_pps.max(self.downlink_pps)
    }
}

/// The period a log block really runs at: the firmware counts log periods in 10 ms units
/// (`log.c`; crazyflie-lib's `LogPeriod` truncates to them), ms.
pub fn effective_period_ms(period_ms: f64) -> f64 {
    ((period_ms / 10.0).floor() * 10.0).max(10.0)
}

/// What one drone asks for with `telemetry_period_ms` under `profile`'s other rates.
pub fn demand(profile: &Profile, telemetry_period_ms: f64) -> Demand {
    let telemetry_period_ms = effective_period_ms(telemetry_period_ms);
    let setpoints = match profile.mode {
        FlightMode::Onboard => profile.flight.setpoint_rate_hz,
        FlightMode::Offboard => OFFBOARD_SETPOINT_HZ,
    };
    Demand {
        uplink_pps: setpoints + PING_HZ,
        downlink_pps: 1000.0 / telemetry_period_ms
            + 1000.0 / STATUS_PERIOD_MS
            + PING_HZ
            + extra_log_pps(profile)
            + positioning_watch_pps(profile),
    }
}

/// Packets per second of the in-flight positioning watch for the drone that has one (a
/// Lighthouse drone's state block, `mission::positioning`).
pub fn positioning_watch_pps(profile: &Profile) -> f64 {
    let lighthouse = profile
        .drones
        .iter()
        .any(|d| d.positioning == crate::profile::PositioningSystem::Lighthouse);
    if lighthouse {
        1000.0 / crate::mission::positioning::LIGHTHOUSE_WATCH_PERIOD_MS as f64
    } else {
        0.0
    }
}

/// Packets per second of the profile's extra log variables (`[firmware_logging]`) for the
/// drone that logs the most: one packet per block per period, blocks of at most 26 data
/// bytes (`mission::bringup::LOG_BLOCK_DATA_BYTES`), counting every variable as 4 bytes
/// (the widest log type; the TOC's real types are known only at connect).
pub fn extra_log_pps(profile: &Profile) -> f64 {
    let most = profile
        .drones
        .iter()
        .map(|d| d.log_variables.len())
        .max()
        .unwrap_or(0);
    if most == 0 {
        return 0.0;
    }
    let per_block = crate::mission::bringup::LOG_BLOCK_DATA_BYTES / 4;
    let blocks = most.div_ceil(per_block);
    blocks as f64 * 1000.0 / effective_period_ms(f64::from(profile.firmware_logging.period_ms))
}

/// One radio's budget.
#[derive(Clone, Debug, PartialEq)]
pub struct RadioBudget {
    pub radio: RadioKey,
    pub drones: Vec<String>,
    /// The radio's transactions per second.
    pub capacity_per_s: f64,
    /// What each drone asks at the profile's rates.
    pub demand: Demand,
    /// Demand over the usable share, as a fraction (1.0 = exactly the limit).
    pub load: f64,
    /// The telemetry period that fits, if the profile's does not (`None`: it fits, or
    /// nothing the fit may change makes it fit).
    pub fitted_period_ms: Option<u32>,
}

impl RadioBudget {
    /// Each drone's share of the radio, transactions per second.
    pub fn share_per_s(&self) -> f64 {
        self.capacity_per_s / self.drones.len().max(1) as f64
    }

    pub fn fits(&self) -> bool {
        self.load <= 1.0
    }

    /// The line `cfswarm check` and the console show.
    pub fn describe(&self, telemetry_period_ms: u32) -> String {
        let share = self.share_per_s();
        let need = self.demand.transactions_per_s();
        let head = format!(
            "{}: {} drone{} ({}), {:.0} transactions/s, {:.0}/s each; each asks {:.0}/s \
             (state {:.0}/s at {} ms + status + echo down, {:.0}/s up) = {:.0} % of its share",
            self.radio,
            self.drones.len(),
            if self.drones.len() == 1 { "" } else { "s" },
            self.drones.join(", "),
            self.capacity_per_s,
            share,
            need,
            1000.0 / telemetry_period_ms as f64,
            telemetry_period_ms,
            self.demand.uplink_pps,
            100.0 * need / share,
        );
        if self.fits() {
            return format!("{head}: fits (limit {:.0} %)", 100.0 * UTILISATION_LIMIT);
        }
        let over = 100.0 * (self.load - 1.0);
        match self.fitted_period_ms {
            Some(p) => format!(
                "{head}: OVER BUDGET by {over:.0} % (limit {:.0} %); telemetry_period_ms {} → {p} \
                 ({:.0} Hz) fits",
                100.0 * UTILISATION_LIMIT,
                telemetry_period_ms,
                1000.0 / p as f64
            ),
            None => format!(
                "{head}: OVER BUDGET by {over:.0} % (limit {:.0} %) and a slower telemetry \
                 does not fit: lower setpoint_rate_hz, fly on-board, or spread the drones over \
                 more radios (sim://NAME?radio=1, radio://1/…)",
                100.0 * UTILISATION_LIMIT
            ),
        }
    }
}

/// The budget of every shared radio of `profile`.
pub fn budgets(profile: &Profile) -> Vec<RadioBudget> {
    let mut groups: BTreeMap<RadioKey, Vec<String>> = BTreeMap::new();
    for d in &profile.drones {
        if let Some(k) = RadioKey::of(&d.uri) {
            groups.entry(k).or_default().push(d.name.clone());
        }
    }
    let period = profile.flight.telemetry_period_ms as f64;
    groups
        .into_iter()
        .map(|(radio, drones)| {
            let capacity_per_s = match radio {
                RadioKey::Virtual(_) => profile.sim.radio.transactions_per_s(),
                RadioKey::Dongle(_) => REAL_RADIO_TRANSACTIONS_PER_S,
            };
            let usable = UTILISATION_LIMIT * capacity_per_s / drones.len().max(1) as f64;
            let d = demand(profile, period);
            let load = d.transactions_per_s() / usable;
            let fitted_period_ms = (load > 1.0)
                .then(|| {
                    (profile.flight.telemetry_period_ms.max(1)..=MAX_TELEMETRY_PERIOD_MS)
                        .filter(|p| p % 10 == 0)
                        .find(|p| demand(profile, *p as f64).transactions_per_s() <= usable)
                })
                .flatten();
            RadioBudget {
                radio,
                drones,
                capacity_per_s,
                demand: d,
                load,
                fitted_period_ms,
            }
        })
        .collect()
}

/// Can `profile`'s radios carry a flight in `mode` (telemetry at the profile's — already
/// fitted — period)? Off-board, every drone sends a setpoint per control tick
/// ([`OFFBOARD_SETPOINT_HZ`]) and no slower telemetry makes room for that: a radio whose
/// share is smaller cannot fly its drones off-board — their rate commands would queue behind
/// each other and arrive tens of ms late, which the host loop does not survive. `Err` says
/// which radio, by how much, and what would fit.
pub fn mode_fits(profile: &Profile, mode: FlightMode) -> Result<(), String> {
    let mut p = profile.clone();
    p.mode = mode;
    let over: Vec<String> = budgets(&p)
        .into_iter()
        .filter(|b| !b.fits() && b.fitted_period_ms.is_none())
        .map(|b| {
            let need = b.demand.transactions_per_s();
            let usable = UTILISATION_LIMIT * b.capacity_per_s;
            let per_radio = (usable / need).floor().max(0.0) as usize;
            let spread = if per_radio == 0 {
                "no radio carries even one such drone".to_string()
            } else {
                format!(
                    "at most {per_radio} such drone{} per radio: spread them over {} radios \
                     (sim://NAME?radio=N, radio://N/…)",
                    if per_radio == 1 { "" } else { "s" },
                    b.drones.len().div_ceil(per_radio)
                )
            };
            format!(
                "{} cannot carry {} drones {mode}: each needs {need:.0} transactions/s \
                 ({:.0}/s of setpoints up) of a {:.0}/s usable share ({:.0} % over); fly \
                 on-board, or {spread}",
                b.radio,
                b.drones.len(),
                b.demand.uplink_pps,
                UTILISATION_LIMIT * b.share_per_s(),
                100.0 * (b.load - 1.0)
            )
        })
        .collect();
    if over.is_empty() {
        Ok(())
    } else {
        Err(over.join("; "))
    }
}

/// What [`fit`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct FitReport {
    pub budgets: Vec<RadioBudget>,
    /// The telemetry period the profile asked for and the one it flies with, ms.
    pub asked_period_ms: u32,
    pub flown_period_ms: u32,
}

impl FitReport {
    /// Every radio's line, at the period asked for.
    pub fn lines(&self) -> Vec<(bool, String)> {
        self.budgets
            .iter()
            .map(|b| (b.fits(), b.describe(self.asked_period_ms)))
            .collect()
    }

    /// True if some radio is over budget even after the fit.
    pub fn still_over(&self) -> bool {
        self.budgets
            .iter()
            .any(|b| !b.fits() && b.fitted_period_ms.is_none())
    }
}

/// Fit `profile`'s telemetry to its radios: the telemetry period becomes the longest period
/// any radio needs (one period for the whole swarm, as the profile has one).
pub fn fit(profile: &mut Profile) -> FitReport {
    let budgets = budgets(profile);
    let asked = profile.flight.telemetry_period_ms;
    let flown = budgets
        .iter()
        .filter_map(|b| b.fitted_period_ms)
        .max()
        .unwrap_or(asked)
        .max(asked);
    profile.flight.telemetry_period_ms = flown;
    FitReport {
        budgets,
        asked_period_ms: asked,
        flown_period_ms: flown,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn profile(n: usize, radio_of: impl Fn(usize) -> u8, period_ms: u32) -> Profile {
        let mut text = format!(
            "name = \"t\"\n[flight]\ntelemetry_period_ms = {period_ms}\nsafety_radius_m = 0.2\n"
        );
        for i in 0..n {
            text.push_str(&format!(
                "[[drone]]\nname = \"cf{i}\"\nuri = \"sim://cf{i}?radio={}\"\nstart = [{}, 0.0]\n",
                radio_of(i),
                i as f64 * 0.5
            ));
        }
        crate::profile::load_str(&text, "t.toml", None).expect("valid profile")
    }

    #[test]
    fn ten_drones_on_one_radio_cannot_fly_off_board_and_it_says_what_fits() {
        let mut p = profile(10, |_| 0, 20);
        assert_eq!(mode_fits(&p, FlightMode::Onboard), Ok(()));
        let why = mode_fits(&p, FlightMode::Offboard).unwrap_err();
        // 101 setpoints + echo up of an 80/s usable share; 800/101 → 7 per radio.
        assert!(
            why.contains("virtual radio 0 cannot carry 10 drones off-board"),
            "{why}"
        );
        assert!(why.contains("at most 7 such drones per radio"), "{why}");
        assert!(why.contains("over 2 radios"), "{why}");
        // Spread over two radios of five it fits.
        p = profile(10, |i| (i % 2) as u8, 20);
        assert_eq!(mode_fits(&p, FlightMode::Offboard), Ok(()));
    }

    #[test]
    fn three_drones_at_100_hz_fit_one_radio() {
        let b = budgets(&profile(3, |_| 0, 10));
        assert_eq!(b.len(), 1);
        // 100 + 10 + 1 down per drone of a 333/s share, limit 80 %.
        assert!((b[0].demand.downlink_pps - 111.0).abs() < 1e-9);
        assert!(b[0].fits(), "{:?}", b[0]);
        assert!(b[0].describe(10).contains("fits"));
    }

    #[test]
    fn ten_drones_at_100_hz_are_over_and_the_fit_says_by_how_much() {
        let mut p = profile(10, |_| 0, 10);
        let r = fit(&mut p);
        let b = &r.budgets[0];
        // Share 100/s, usable 80/s, asked 111/s: 39 % over.
        assert!((b.load - 111.0 / 80.0).abs() < 1e-9);
        // 1000/p + 11 ≤ 80 → p ≥ 14.5 ms, and log periods come in 10 ms units.
        assert_eq!(b.fitted_period_ms, Some(20));
        assert_eq!(p.flight.telemetry_period_ms, 20);
        let line = b.describe(r.asked_period_ms);
        assert!(line.contains("OVER BUDGET by 39 %"), "{line}");
        assert!(line.contains("10 → 20"), "{line}");
        // A period between units runs at the unit below it.
        assert_eq!(demand(&p, 15.0), demand(&p, 10.0));
        // Two radios of five fit as they are.
        let mut p2 = profile(10, |i| (i % 2) as u8, 10);
        let r2 = fit(&mut p2);
        assert_eq!(r2.budgets.len(), 2);
        assert!(r2.budgets.iter().all(|b| b.fits()));
        assert_eq!(p2.flight.telemetry_period_ms, 10);
    }

    #[test]
    fn what_telemetry_cannot_fix_is_named() {
        let mut p = profile(10, |_| 0, 10);
        p.mode = FlightMode::Offboard;
        let r = fit(&mut p);
        assert!(r.still_over());
        assert!(r.budgets[0].describe(10).contains("spread the drones"));
    }

    #[test]
    fn radio_keys_from_uris() {
        let k = |s: &str| RadioKey::of(&LinkUri::parse(s).unwrap());
        assert_eq!(k("radio://1/80/2M/E7E7E7E701"), Some(RadioKey::Dongle(1)));
        assert_eq!(k("sim://cf2?radio=3"), Some(RadioKey::Virtual(3)));
        assert_eq!(k("udp://127.0.0.1:19850"), None);
    }
}
