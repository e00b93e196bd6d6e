//! What the operator's [`Action`]s do, and the mission's phase, as plain decisions over the
//! drones' facts: which drones take off or land, what may change only on the floor, who is
//! retried or left out, where a nudge puts a target, which formation is next, and whether
//! the mission is over. The runner carries the decisions out (links, setpoints, events).
//!
//! [`Action`]: crate::mission::snapshot::Action

use crate::profile::{Arena, FlightMode};

use super::super::snapshot::Phase;
use super::flight::DroneFlight;

/// What the rules need to know about one drone.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DroneFacts {
    pub flight: DroneFlight,
    /// Connected and not left out.
    pub active: bool,
    /// Bring-up still running.
    pub connecting: bool,
    pub excluded: bool,
    /// The estimator converged after the origin reset.
    pub converged: bool,
    /// The link failed or was lost (a retry may help).
    pub link_down: bool,
}

/// Why an action did nothing, in words for the event log.
pub type Refusal = &'static str;

fn any_airborne(d: &[DroneFacts]) -> bool {
    d.iter().any(|f| f.flight.airborne())
}

/// Take off: the drones ready to go, or why none.
pub fn take_off(phase: Phase, drones: &[DroneFacts]) -> Result<Vec<usize>, String> {
    if !matches!(phase, Phase::Ready | Phase::Landed) {
        return Err(format!("cannot take off while {phase}"));
    }
    let ready: Vec<usize> = (0..drones.len())
        .filter(|&i| {
            let d = &drones[i];
            d.active && matches!(d.flight, DroneFlight::Idle | DroneFlight::Landed) && d.converged
        })
        .collect();
    if ready.is_empty() {
        return Err("no connected drone is ready to take off".into());
    }
    Ok(ready)
}

/// Land: the host-flown drones to land now, and the drones preparing whose take-off is
/// called off.
pub fn land(drones: &[DroneFacts]) -> (Vec<usize>, Vec<usize>) {
    let mut land = Vec::new();
    let mut cancel = Vec::new();
    for (i, d) in drones.iter().enumerate() {
        match d.flight {
            DroneFlight::TakingOff { .. } | DroneFlight::Flying => land.push(i),
            DroneFlight::Preparing => cancel.push(i),
            _ => {}
        }
    }
    (land, cancel)
}

/// The longest a landing of the swarm keeps the planned drones at their height while the
/// planner stops them, s: then they descend wherever they are (still planned).
pub const LANDING_BRAKE_MAX_S: f64 = 1.0;
/// A planned drone slower than this is stopped, m/s …
pub const LANDING_REST_SPEED_MPS: f64 = 0.05;
/// … once every one of them has been for this long, s (a drone turning round passes zero
/// speed with its tilt still pushing it on).
pub const LANDING_REST_HOLD_S: f64 = 0.2;

/// How long drone `i` of a swarm landing (the operator's land, a quit, an exit or a fatal
/// fault) keeps its height before its descent ramp, s. A drone the planner flies keeps it
/// until the swarm is stopped ([`LandingStop`]), at most [`LANDING_BRAKE_MAX_S`], and stays
/// planned — its target where it is — to the floor: left to brake on their own, two drones
/// closing mid-crossing come on for the few tenths of a second their velocity loops need,
/// and nothing keeps the pair's Δ; the planner's separation rows do. A drone not planned
/// (no planner running, or its plans predate an obstacle and the drones hold already)
/// descends at once on the hold law. STOP ALL is not a landing: it never waits.
pub fn landing_wait_s(planned: bool) -> f64 {
    if planned { LANDING_BRAKE_MAX_S } else { 0.0 }
}

/// A swarm landing's planned drones: kept at their height until the planner has them at
/// rest ([`Self::descend`]), planned until they are down ([`Self::keep`]).
#[derive(Clone, Debug, PartialEq)]
pub struct LandingStop {
    /// The drones the planner goes on flying (profile indices).
    pub drones: Vec<usize>,
    /// When the landing began, s.
    pub since_s: f64,
    /// Since when every drone has been slower than [`LANDING_REST_SPEED_MPS`], s.
    pub rest_since_s: Option<f64>,
    /// When the descent began, s.
    pub descent_s: Option<f64>,
}

impl LandingStop {
    pub fn new(drones: Vec<usize>, now_s: f64) -> Self {
        Self {
            drones,
            since_s: now_s,
            rest_since_s: None,
            descent_s: None,
        }
    }

    /// Whether the planner still flies drone `i`.
    pub fn plans(&self, i: usize) -> bool {
        self.drones.contains(&i)
    }

    /// Keep only the drones still on the host's landing (`landing(i)`); false once none is
    /// (the planner may stop).
    pub fn keep(&mut self, landing: impl Fn(usize) -> bool) -> bool {
        self.drones.retain(|&i| landing(i));
        !self.drones.is_empty()
    }

    /// Take in the drones' horizontal speeds at `now_s`, in [`Self::drones`] order (`None`:
    /// no fresh estimate, cannot be seen at rest); true once, when they descend: all at rest
    /// for [`LANDING_REST_HOLD_S`], or [`LANDING_BRAKE_MAX_S`] after the landing began.
    pub fn descend(&mut self, now_s: f64, speeds_mps: &[Option<f64>]) -> bool {
        if self.descent_s.is_some() {
            return false;
        }
        let rest = speeds_mps
            .iter()
            .all(|v| v.is_some_and(|v| v < LANDING_REST_SPEED_MPS));
        if rest {
            self.rest_since_s.get_or_insert(now_s);
        } else {
            self.rest_since_s = None;
        }
        let at_rest = self
            .rest_since_s
            .is_some_and(|t| now_s - t >= LANDING_REST_HOLD_S - 1e-9);
        if at_rest || now_s - self.since_s >= LANDING_BRAKE_MAX_S - 1e-9 {
            self.descent_s = Some(now_s);
            return true;
        }
        false
    }

    /// The descent began with the drones at rest (else at the cap, still moving).
    pub fn stopped_at_rest(&self) -> bool {
        self.rest_since_s
            .zip(self.descent_s)
            .is_some_and(|(r, d)| d - r >= LANDING_REST_HOLD_S - 1e-9)
    }
}

/// STOP ALL: the new flight state of every drone (everything not on the floor idle is
/// stopped: motors cut, firmware locked).
pub fn stop_all(flight: DroneFlight) -> DroneFlight {
    if flight == DroneFlight::Idle {
        DroneFlight::Idle
    } else {
        DroneFlight::Stopped
    }
}

/// Switch on-board ↔ off-board: only with every drone on the floor.
pub fn toggle_mode(mode: FlightMode, drones: &[DroneFacts]) -> Result<FlightMode, Refusal> {
    if any_airborne(drones) {
        return Err("the mode can only change on the floor");
    }
    Ok(match mode {
        FlightMode::Onboard => FlightMode::Offboard,
        FlightMode::Offboard => FlightMode::Onboard,
    })
}

/// Switch the solver: only with no drone flown by the planner's agents changing mid-air is
/// not needed (a new planner is built at the next tick), so this is always allowed.
pub fn toggle_solver(s: crate::plan::SolverKind) -> crate::plan::SolverKind {
    s.next()
}

/// The most drones the seed's ADMM is flown with (its own setting, configuration 1).
pub const ADMM_SEED_DRONES: usize = 3;

/// A warning for flying `config`'s solver with `drones` drones, if there is one: the seed's
/// ADMM as written (`admm_guard = "none"`) beyond its three drones rarely reaches a
/// collision-free consensus, and a sim-10 flight with it lost Δ (README, Known limits). The
/// guarded ADMM (the default) is not warned of.
pub fn solver_warning(config: &crate::plan::MpcConfig, drones: usize) -> Option<String> {
    (config.solver == crate::plan::SolverKind::Distributed
        && config.admm_guard == crate::plan::AdmmGuard::None
        && drones > ADMM_SEED_DRONES)
        .then(|| {
            format!(
                "the seed's ADMM as written (`admm_guard = \"none\"`) is its \
                 {ADMM_SEED_DRONES}-drone reproduction: with {drones} drones it rarely reaches a \
                 collision-free consensus, its drones hold and its fallbacks can lose Δ; fly it \
                 with `admm_guard = \"corridors\"` (the default), or `corridors` or \
                 `centralised`"
            )
        })
}

/// Retry: the drones whose link failed or was lost, on the floor and not left out.
pub fn retry(drones: &[DroneFacts]) -> Vec<usize> {
    (0..drones.len())
        .filter(|&i| {
            let d = &drones[i];
            d.link_down && !d.flight.airborne() && !d.excluded && !d.connecting
        })
        .collect()
}

/// Leave drone `i` out (or back in): the new `excluded`, or why not.
pub fn toggle_exclude(drones: &[DroneFacts], i: usize) -> Result<bool, Refusal> {
    let Some(d) = drones.get(i) else {
        return Err("there is no such drone");
    };
    if d.flight.airborne() {
        return Err("cannot leave out a drone in the air; land first");
    }
    Ok(!d.excluded)
}

/// Nudge a flying drone's target by (dx, dy) m, kept inside the arena. `None`: the drone is
/// not flying (the nudge is ignored).
pub fn nudge(
    flight: DroneFlight,
    target_m: [f64; 2],
    dx_m: f64,
    dy_m: f64,
    arena: Option<&Arena>,
) -> Option<[f64; 2]> {
    if flight != DroneFlight::Flying {
        return None;
    }
    let mut t = [target_m[0] + dx_m, target_m[1] + dy_m];
    if let Some(a) = arena {
        t[0] = t[0].clamp(a.x_m[0], a.x_m[1]);
        t[1] = t[1].clamp(a.y_m[0], a.y_m[1]);
    }
    Some(t)
}

/// The next formation (wrapping), or why not.
pub fn next_formation(
    phase: Phase,
    current: Option<usize>,
    count: usize,
) -> Result<usize, Refusal> {
    if phase != Phase::Flying {
        return Err("formations are flown once the drones are flying");
    }
    if count == 0 {
        return Err("this profile has no formations");
    }
    Ok(current.map_or(0, |f| (f + 1) % count))
}

/// The planner may start only while the mission is flying.
pub fn start_planner(phase: Phase) -> Result<(), Refusal> {
    if phase == Phase::Flying {
        Ok(())
    } else {
        Err("the planner runs once the drones are flying")
    }
}

/// A change of the mission's phase worth an event.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PhaseEvent {
    /// Bring-up over: `ok` of `n` drones ready.
    Connected {
        ok: usize,
        n: usize,
    },
    Airborne,
    AllDown,
}

/// The mission's phase from the drones' flights.
pub fn mission_phase(phase: Phase, drones: &[DroneFacts]) -> (Phase, Option<PhaseEvent>) {
    match phase {
        Phase::Stopped => return (phase, None),
        Phase::Connecting => {
            if drones.iter().all(|d| !d.connecting) {
                let ok = drones.iter().filter(|d| d.active).count();
                return (
                    Phase::Ready,
                    Some(PhaseEvent::Connected {
                        ok,
                        n: drones.len(),
                    }),
                );
            }
            return (phase, None);
        }
        _ => {}
    }
    let any = |f: &dyn Fn(DroneFlight) -> bool| drones.iter().any(|d| f(d.flight));
    if any(&|f| matches!(f, DroneFlight::TakingOff { .. } | DroneFlight::Preparing)) {
        (Phase::TakingOff, None)
    } else if any(&|f| f == DroneFlight::Flying) {
        let ev = (phase != Phase::Flying).then_some(PhaseEvent::Airborne);
        (Phase::Flying, ev)
    } else if any(&|f| {
        matches!(
            f,
            DroneFlight::Landing { .. } | DroneFlight::FirmwareLanding { .. }
        )
    }) {
        (Phase::Landing, None)
    } else if matches!(phase, Phase::Landing | Phase::Flying | Phase::TakingOff) {
        (Phase::Landed, Some(PhaseEvent::AllDown))
    } else {
        (phase, None)
    }
}

/// Every drone that flew is down (or stopped, or given up on), and nothing is in the air or
/// about to be: a quit may end the mission.
pub fn finished(phase: Phase, drones: &[DroneFacts]) -> bool {
    matches!(phase, Phase::Stopped | Phase::Landed | Phase::Ready)
        && !drones
            .iter()
            .any(|d| d.flight.airborne() || d.flight == DroneFlight::Preparing)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::SolverKind;

    fn drone(flight: DroneFlight) -> DroneFacts {
        DroneFacts {
            flight,
            active: true,
            connecting: false,
            excluded: false,
            converged: true,
            link_down: false,
        }
    }

    const FLYING: DroneFlight = DroneFlight::Flying;
    const IDLE: DroneFlight = DroneFlight::Idle;

    #[test]
    fn a_swarm_landing_descends_once_the_planner_has_the_planned_drones_at_rest() {
        // Planned drones wait (at most the cap), the others go down at once.
        assert_eq!(landing_wait_s(true), LANDING_BRAKE_MAX_S);
        assert_eq!(landing_wait_s(false), 0.0);
        // Closing: not yet; a drone passing zero speed while turning round: not yet either.
        let mut s = LandingStop::new(vec![1, 2], 10.0);
        assert!(s.plans(1) && s.plans(2) && !s.plans(0));
        assert!(!s.descend(10.0, &[Some(0.4), Some(0.3)]));
        assert!(!s.descend(10.1, &[Some(0.01), Some(0.3)]));
        assert!(!s.descend(10.2, &[Some(0.01), Some(0.02)]));
        assert!(
            !s.descend(10.3, &[Some(0.2), Some(0.02)]),
            "the streak broke"
        );
        assert_eq!(s.rest_since_s, None);
        // At rest for the hold: down, once.
        assert!(!s.descend(10.4, &[Some(0.01), Some(0.02)]));
        assert!(!s.descend(10.5, &[Some(0.01), Some(0.02)]));
        assert!(s.descend(10.6, &[Some(0.01), Some(0.02)]));
        assert!(s.stopped_at_rest());
        assert!(!s.descend(10.7, &[Some(0.01), Some(0.02)]), "once");
        // Planned to the floor: a drone leaves when it is down, the planner stops with the
        // last.
        assert!(s.keep(|i| i == 2));
        assert!(!s.plans(1) && s.plans(2));
        assert!(!s.keep(|_| false));
        // A drone that cannot be seen is not at rest; the cap keeps the landing prompt.
        let mut s = LandingStop::new(vec![0, 1], 0.0);
        for k in 0..10 {
            assert!(!s.descend(k as f64 * 0.1, &[Some(0.0), None]), "{k}");
        }
        assert!(s.descend(LANDING_BRAKE_MAX_S, &[Some(0.0), None]));
        assert!(!s.stopped_at_rest());
        // Still moving at the cap: down all the same.
        let mut s = LandingStop::new(vec![0], 0.0);
        assert!(s.descend(LANDING_BRAKE_MAX_S, &[Some(0.5)]));
        assert!(!s.stopped_at_rest());
    }

    #[test]
    fn stop_all_stops_a_drone_that_waits_to_descend() {
        let mut f = FLYING;
        assert!(f.land_after(1.0, 0.5, landing_wait_s(true)));
        assert!(f.waits_to_descend(1.1));
        assert_eq!(stop_all(f), DroneFlight::Stopped);
    }

    #[test]
    fn take_off_needs_ready_converged_connected_drones_on_the_floor() {
        let mut d = vec![
            drone(IDLE),
            drone(DroneFlight::Landed),
            drone(IDLE),
            drone(IDLE),
        ];
        d[2].converged = false;
        d[3].active = false;
        assert_eq!(take_off(Phase::Ready, &d), Ok(vec![0, 1]));
        assert_eq!(take_off(Phase::Landed, &d), Ok(vec![0, 1]));
        assert_eq!(
            take_off(Phase::Flying, &d),
            Err("cannot take off while flying".to_string())
        );
        assert!(take_off(Phase::Ready, &d[2..]).is_err());
    }

    #[test]
    fn land_lands_the_host_flown_and_calls_off_preparing() {
        let d = [
            drone(FLYING),
            drone(DroneFlight::TakingOff {
                t0_s: 0.0,
                from_z_m: 0.0,
            }),
            drone(DroneFlight::Preparing),
            drone(IDLE),
            drone(DroneFlight::FirmwareLanding {
                t0_s: 0.0,
                until_s: 1.0,
                touchdown: Default::default(),
            }),
        ];
        assert_eq!(land(&d), (vec![0, 1], vec![2]));
    }

    #[test]
    fn stop_all_stops_everything_but_the_idle() {
        assert_eq!(stop_all(IDLE), IDLE);
        for f in [FLYING, DroneFlight::Landed, DroneFlight::Preparing] {
            assert_eq!(stop_all(f), DroneFlight::Stopped);
        }
    }

    #[test]
    fn mode_changes_only_on_the_floor_solver_always() {
        let floor = [drone(IDLE), drone(DroneFlight::Landed)];
        assert_eq!(
            toggle_mode(FlightMode::Onboard, &floor),
            Ok(FlightMode::Offboard)
        );
        assert_eq!(
            toggle_mode(FlightMode::Offboard, &floor),
            Ok(FlightMode::Onboard)
        );
        assert!(toggle_mode(FlightMode::Onboard, &[drone(IDLE), drone(FLYING)]).is_err());
        assert_eq!(
            toggle_solver(SolverKind::Centralised),
            SolverKind::Distributed
        );
        assert_eq!(
            toggle_solver(SolverKind::Distributed),
            SolverKind::Corridors
        );
        assert_eq!(
            toggle_solver(SolverKind::Corridors),
            SolverKind::Centralised
        );
    }

    #[test]
    fn the_seeds_admm_beyond_its_three_drones_is_warned_of() {
        use crate::plan::{AdmmGuard, MpcConfig};
        let config = |solver, admm_guard| MpcConfig {
            solver,
            admm_guard,
            ..MpcConfig::default()
        };
        let seed = config(SolverKind::Distributed, AdmmGuard::None);
        assert!(solver_warning(&seed, 3).is_none());
        let w = solver_warning(&seed, 4).expect("a warning");
        assert!(w.contains("4 drones") && w.contains("corridors"), "{w}");
        for s in [
            SolverKind::Centralised,
            SolverKind::Corridors,
            SolverKind::Distributed,
        ] {
            assert!(solver_warning(&config(s, AdmmGuard::Corridors), 25).is_none());
        }
    }

    #[test]
    fn retry_and_exclude_respect_the_air() {
        let mut d = vec![drone(IDLE), drone(FLYING), drone(IDLE), drone(IDLE)];
        for x in &mut d {
            x.link_down = true;
        }
        d[2].excluded = true;
        d[3].connecting = true;
        assert_eq!(retry(&d), vec![0]);
        assert_eq!(toggle_exclude(&d, 0), Ok(true));
        assert_eq!(toggle_exclude(&d, 2), Ok(false));
        assert!(toggle_exclude(&d, 1).is_err());
        assert!(toggle_exclude(&d, 9).is_err());
    }

    #[test]
    fn nudge_moves_only_flying_targets_and_stays_in_the_arena() {
        let a = Arena {
            x_m: [-1.0, 1.0],
            y_m: [-1.0, 1.0],
            z_max_m: 2.0,
        };
        assert_eq!(
            nudge(FLYING, [0.0, 0.0], 0.1, -0.1, Some(&a)),
            Some([0.1, -0.1])
        );
        assert_eq!(
            nudge(FLYING, [0.95, 0.0], 0.1, 0.0, Some(&a)),
            Some([1.0, 0.0])
        );
        assert_eq!(
            nudge(FLYING, [0.95, 0.0], 0.1, 0.0, None),
            Some([1.05, 0.0])
        );
        assert_eq!(nudge(IDLE, [0.0, 0.0], 0.1, 0.0, None), None);
    }

    #[test]
    fn formations_advance_and_wrap_while_flying() {
        assert_eq!(next_formation(Phase::Flying, None, 3), Ok(0));
        assert_eq!(next_formation(Phase::Flying, Some(1), 3), Ok(2));
        assert_eq!(next_formation(Phase::Flying, Some(2), 3), Ok(0));
        assert!(next_formation(Phase::Flying, None, 0).is_err());
        assert!(next_formation(Phase::Ready, None, 3).is_err());
        assert!(start_planner(Phase::Flying).is_ok());
        assert!(start_planner(Phase::Landing).is_err());
    }

    #[test]
    fn mission_phase_follows_the_drones() {
        let mut c = vec![drone(IDLE), drone(IDLE)];
        c[1].connecting = true;
        assert_eq!(
            mission_phase(Phase::Connecting, &c),
            (Phase::Connecting, None)
        );
        c[1].connecting = false;
        c[1].active = false;
        assert_eq!(
            mission_phase(Phase::Connecting, &c),
            (Phase::Ready, Some(PhaseEvent::Connected { ok: 1, n: 2 }))
        );
        let climbing = drone(DroneFlight::TakingOff {
            t0_s: 0.0,
            from_z_m: 0.0,
        });
        assert_eq!(
            mission_phase(Phase::Ready, &[climbing, drone(FLYING)]).0,
            Phase::TakingOff
        );
        assert_eq!(
            mission_phase(Phase::TakingOff, &[drone(FLYING)]),
            (Phase::Flying, Some(PhaseEvent::Airborne))
        );
        assert_eq!(
            mission_phase(Phase::Flying, &[drone(FLYING)]),
            (Phase::Flying, None)
        );
        let fw = drone(DroneFlight::FirmwareLanding {
            t0_s: 0.0,
            until_s: 1.0,
            touchdown: Default::default(),
        });
        assert_eq!(mission_phase(Phase::Flying, &[fw]).0, Phase::Landing);
        assert_eq!(
            mission_phase(Phase::Landing, &[drone(DroneFlight::Landed)]),
            (Phase::Landed, Some(PhaseEvent::AllDown))
        );
        assert_eq!(
            mission_phase(Phase::Ready, &[drone(IDLE)]),
            (Phase::Ready, None)
        );
        assert_eq!(
            mission_phase(Phase::Stopped, &[drone(FLYING)]),
            (Phase::Stopped, None)
        );
    }

    #[test]
    fn finished_once_nothing_is_in_the_air() {
        assert!(finished(
            Phase::Landed,
            &[drone(DroneFlight::Landed), drone(DroneFlight::Unconfirmed)]
        ));
        assert!(finished(Phase::Stopped, &[drone(DroneFlight::Stopped)]));
        assert!(!finished(Phase::Landed, &[drone(DroneFlight::Preparing)]));
        assert!(!finished(Phase::Stopped, &[drone(FLYING)]));
        assert!(!finished(Phase::Connecting, &[drone(IDLE)]));
        assert!(!finished(Phase::Flying, &[drone(IDLE)]));
    }
}
