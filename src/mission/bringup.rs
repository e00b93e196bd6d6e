//! Bringing one drone up: open its link, run crazyflie-lib's connect sequence, run the
//! connect-time checks ([`super::preflight`]), set its Kalman
//! origin from the profile's start position and wait for the estimator to converge, then
//! start telemetry. Each step reports progress as a [`DroneEvent`]; every step is bounded by
//! a timeout, so a silent drone fails with a reason instead of hanging the swarm.
//!
//! Runs as one task per drone, all in parallel; a failure ends only this drone's task.
//! Units: the origin is metres and radians in the shared world frame.

use std::sync::Arc;
use std::time::Duration;

use crazyflie_lib::Crazyflie;
use crazyflie_lib::subsystems::log::{LogData, LogPeriod, LogStream};
use futures::StreamExt;
use tokio::sync::mpsc;

use super::preflight;
use super::telemetry::{
    self, STATE_VARIABLES, STATUS_VARIABLES, SampleScreen, StateSample, StatusSample,
    TelemetryError, VARIANCE_VARIABLES,
};
use crate::link::{self, LinkEnv, LinkProbe};
use crate::profile::{DroneConfig, FirmwareParam, FlightConfig};

/// What a drone's tasks report to the mission.
#[derive(Debug)]
pub enum DroneEvent {
    /// Connect progress in words (`opening link`, `TOC log 80/210 param 0/?`, `origin`).
    Stage(usize, String),
    /// The link is up and telemetry is flowing.
    Ready(usize, Box<DroneLink>),
    /// Bring-up failed; the reason.
    Failed(usize, String),
    /// Estimator variance spread while the origin converges (max − min over the window).
    Converging(usize, f64),
    /// The origin is set and the estimator converged (true) or timed out (false).
    OriginSet(usize, bool),
    /// The estimator reset after a crash recovery, at (x, y, z) m: converged, or why not.
    OriginReset(usize, [f64; 3], Result<bool, String>),
    State(usize, StateSample),
    Status(usize, StatusSample),
    Console(usize, String),
    /// Echo round trip (ms) or `None` when the echo was lost.
    Ping(usize, Option<f64>),
    /// The link ended after being up; the reason.
    Lost(usize, String),
    /// A non-fatal problem worth an event line.
    Warning(usize, String),
    /// Something done at bring-up worth an event line (parameters set and read back).
    Info(usize, String),
    /// The connect-time checks' readings and verdict (before the origin is set).
    Preflight(usize, Box<preflight::PreflightReport>),
    /// The outcome of a crash-recovery request (the operator's key).
    Recovery(usize, preflight::RecoverOutcome),
    /// A sample of the profile's extra log variables: the drone's timestamp (ms since
    /// boot) and (name, value) in firmware units.
    Vars(usize, u32, Vec<(String, f64)>),
    /// Its absolute positioning was lost (`true`: no mocap pose for `stale_ms`, or the
    /// Lighthouse deck no longer sees enough base stations) or came back.
    PoseLost(usize, bool),
    /// A motion-capture pose forwarded to the drone.
    Mocap(usize, super::mocap::ForwardedPose),
}

/// A drone whose link is up.
pub struct DroneLink {
    pub cf: Arc<Crazyflie>,
    pub probe: LinkProbe,
    /// Tasks streaming this drone's telemetry (aborted when the link is dropped).
    pub tasks: Vec<tokio::task::JoinHandle<()>>,
}

impl std::fmt::Debug for DroneLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("DroneLink")
    }
}

impl Drop for DroneLink {
    fn drop(&mut self) {
        for t in &self.tasks {
            t.abort();
        }
    }
}

/// The estimator counts as converged when every watched variance varied by less than this
/// over the window (cflib's criterion).
pub const VARIANCE_SPREAD_LIMIT: f64 = 1e-3;
/// Samples in the convergence window, and their period.
pub const VARIANCE_WINDOW: usize = 10;
pub const VARIANCE_PERIOD_MS: u64 = 100;

/// Bring drone `index` up and report through `events`. Returns when the drone is ready or
/// has failed (both reported).
pub async fn bring_up(
    index: usize,
    drone: DroneConfig,
    env: LinkEnv,
    flight: FlightConfig,
    checks: preflight::PreflightRulesBase,
    events: mpsc::UnboundedSender<DroneEvent>,
) {
    let result = bring_up_inner(index, &drone, &env, &flight, &checks, &events).await;
    match result {
        Ok(link) => {
            let _ = events.send(DroneEvent::Ready(index, Box::new(link)));
        }
        Err(reason) => {
            let _ = events.send(DroneEvent::Failed(index, reason));
        }
    }
}

async fn bring_up_inner(
    index: usize,
    drone: &DroneConfig,
    env: &LinkEnv,
    flight: &FlightConfig,
    checks: &preflight::PreflightRulesBase,
    events: &mpsc::UnboundedSender<DroneEvent>,
) -> Result<DroneLink, String> {
    let stage = |s: &str| {
        let _ = events.send(DroneEvent::Stage(index, s.to_string()));
    };
    stage("opening link");
    let connect_timeout = Duration::from_secs_f64(flight.connect_timeout_s);
    let (conn, probe) = tokio::time::timeout(connect_timeout, link::open(&drone.uri, env))
        .await
        .map_err(|_| format!("{}: opening the link timed out", drone.uri))?
        .map_err(|e| e.to_string())?;

    // Forward connect progress while the lib fetches the TOCs.
    let mut stage_rx = probe.stage.clone();
    let progress_events = events.clone();
    let progress = tokio::spawn(async move {
        while stage_rx.changed().await.is_ok() {
            let s = stage_rx.borrow_and_update().to_string();
            let _ = progress_events.send(DroneEvent::Stage(index, s));
        }
    });
    let connected =
        link::connect_link(&drone.uri, conn, &probe, connect_timeout, env.toc_cache()).await;
    progress.abort();
    let cf = Arc::new(connected.map_err(|e| e.to_string())?);

    stage("pre-flight checks");
    // Firmware, protocol, decks, battery and supervisor: bounded readings; a blocking
    // finding fails this drone only (`mission::preflight`).
    preflight::run_checks(
        index,
        &cf,
        &checks.for_drone(drone),
        connect_timeout,
        events,
    )
    .await?;

    if !drone.firmware_params.is_empty() {
        stage("setting parameters");
        let done = tokio::time::timeout(connect_timeout, apply_params(&cf, &drone.firmware_params))
            .await
            .map_err(|_| "setting the profile's firmware parameters timed out".to_string())??;
        let _ = events.send(DroneEvent::Info(
            index,
            format!("firmware parameters set and read back: {done}"),
        ));
    }

    stage("setting origin");
    // By the drone's positioning system: the Flow Deck's origin from the start position
    // (`set_origin`), the Lighthouse's checks, or the mocap's forwarded poses.
    let mut positioned =
        super::positioning::establish(index, &cf, drone, env.positioning(), flight, events).await?;
    let converged = positioned.converged;
    let _ = events.send(DroneEvent::OriginSet(index, converged));
    if !converged {
        return Err(format!(
            "the estimator did not converge within {:.1} s after the origin reset",
            flight.origin_timeout_s
        ));
    }

    stage("starting telemetry");
    let state_stream = start_block_within(
        connect_timeout,
        "state log block",
        start_block(&cf, &STATE_VARIABLES, flight.telemetry_period_ms as u64),
    )
    .await?;
    let status_stream = start_block_within(
        connect_timeout,
        "status log block",
        start_block(&cf, &STATUS_VARIABLES, 100),
    )
    .await?;

    let mut tasks = vec![
        tokio::spawn(forward_state(index, state_stream, events.clone())),
        tokio::spawn(forward_status(index, status_stream, events.clone())),
    ];
    tasks.append(&mut positioned.tasks);
    if !drone.log_variables.is_empty() {
        let blocks = plan_blocks(&cf, &drone.log_variables)?;
        let n = blocks.len();
        for vars in blocks {
            let names: Vec<&str> = vars.iter().map(String::as_str).collect();
            let stream = tokio::time::timeout(
                connect_timeout,
                start_block(&cf, &names, u64::from(drone.log_period_ms)),
            )
            .await
            .map_err(|_| {
                format!(
                    "starting the profile's log block ({}) timed out (no answer)",
                    vars.join(", ")
                )
            })?
            .map_err(|e| {
                format!(
                    "cannot start the profile's log block ({}): {e}",
                    vars.join(", ")
                )
            })?;
            tasks.push(tokio::spawn(forward_vars(index, stream, events.clone())));
        }
        let _ = events.send(DroneEvent::Info(
            index,
            format!(
                "logging {} extra variable(s) every {} ms in {n} block(s): {}",
                drone.log_variables.len(),
                drone.log_period_ms,
                drone.log_variables.join(", ")
            ),
        ));
    }
    let tx = events.clone();
    let console_cf = cf.clone();
    tasks.push(tokio::spawn(async move {
        let mut lines = console_cf.console.line_stream().await;
        while let Some(line) = lines.next().await {
            if tx.send(DroneEvent::Console(index, line)).is_err() {
                break;
            }
        }
    }));
    let tx = events.clone();
    let ping_cf = cf.clone();
    tasks.push(tokio::spawn(async move {
        let mut tick = tokio::time::interval(Duration::from_secs(1));
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        loop {
            tick.tick().await;
            // Timed here on tokio's clock, not by crazyflie-lib (which times it on the wall
            // clock): in real time the same, in virtual time the round trip the simulated
            // link really took instead of a few microseconds of this machine's scheduling,
            // which made the latency compensation (`super::latency`) and so every `--fast`
            // flight differ from run to run.
            let sent = tokio::time::Instant::now();
            let rtt = ping_cf
                .link_service
                .ping()
                .await
                .ok()
                .map(|_| sent.elapsed().as_secs_f64() * 1e3);
            if tx.send(DroneEvent::Ping(index, rtt)).is_err() {
                break;
            }
        }
    }));
    let tx = events.clone();
    let mut closed = probe.closed.clone();
    tasks.push(tokio::spawn(async move {
        loop {
            if let Some(reason) = closed.borrow_and_update().clone() {
                let _ = tx.send(DroneEvent::Lost(index, reason));
                break;
            }
            if closed.changed().await.is_err() {
                break;
            }
        }
    }));

    Ok(DroneLink { cf, probe, tasks })
}

/// Bytes of variable data one log block can carry: a CRTP packet's 30-byte payload less the
/// block id (1) and the 24-bit timestamp (3) (firmware `log.c`, `LOG_MAX_LEN`-bounded blocks).
pub const LOG_BLOCK_DATA_BYTES: usize = 26;

/// The profile's extra variables grouped into log blocks that fit
/// [`LOG_BLOCK_DATA_BYTES`], in order. A name the drone's log TOC lacks is an error with
/// the near names.
pub fn plan_blocks(cf: &Crazyflie, names: &[String]) -> Result<Vec<Vec<String>>, String> {
    let toc = cf.log.names();
    let mut blocks: Vec<Vec<String>> = Vec::new();
    let mut used = LOG_BLOCK_DATA_BYTES;
    for n in names {
        let Ok(t) = cf.log.get_type(n) else {
            return Err(format!(
                "log variable `{n}` is not in this drone's TOC{}",
                near_names(&toc, n)
            ));
        };
        let size = t.byte_length();
        if used + size > LOG_BLOCK_DATA_BYTES {
            blocks.push(Vec::new());
            used = 0;
        }
        used += size;
        blocks.last_mut().expect("pushed above").push(n.clone());
    }
    Ok(blocks)
}

/// Forward one block of the profile's extra variables as [`DroneEvent::Vars`].
async fn forward_vars(index: usize, stream: LogStream, tx: mpsc::UnboundedSender<DroneEvent>) {
    loop {
        match next_sample(&stream).await {
            Ok(Some(s)) => {
                let mut vars: Vec<(String, f64)> = s
                    .data
                    .iter()
                    .map(|(k, v)| (k.clone(), v.to_f64_lossy()))
                    .collect();
                vars.sort_by(|a, b| a.0.cmp(&b.0));
                if tx.send(DroneEvent::Vars(index, s.timestamp, vars)).is_err() {
                    return;
                }
            }
            Ok(None) => return,
            Err(_) => continue, // a malformed packet: counted by the state stream's screen
        }
    }
}

/// Write the profile's firmware parameters and read each back (the firmware stores a value
/// in the parameter's TOC type, so 2.5 written to a `uint8_t` reads back 2: a mismatch is an
/// error, as is a name the drone's TOC does not have (with its near names) or a read-only
/// one). Returns `name = value, …` as read back.
pub async fn apply_params(cf: &Crazyflie, params: &[FirmwareParam]) -> Result<String, String> {
    let names = cf.param.names();
    let mut done = Vec::new();
    for p in params {
        if !names.iter().any(|n| n == &p.name) {
            return Err(format!(
                "firmware parameter `{}` is not in this drone's TOC{}",
                p.name,
                near_names(&names, &p.name)
            ));
        }
        if !cf.param.is_writable(&p.name).unwrap_or(false) {
            return Err(format!("firmware parameter `{}` is read-only", p.name));
        }
        cf.param
            .set_lossy(&p.name, p.value)
            .await
            .map_err(|e| format!("cannot set firmware parameter `{}`: {e}", p.name))?;
        let read = cf
            .param
            .get_lossy(&p.name)
            .await
            .map_err(|e| format!("cannot read back firmware parameter `{}`: {e}", p.name))?;
        // Floats are stored as f32: equal to f32 precision counts as equal.
        if (read - p.value).abs() > 1e-6 * p.value.abs().max(1.0) {
            return Err(format!(
                "firmware parameter `{}`: wrote {}, reads back {read} (its type cannot hold the value)",
                p.name, p.value
            ));
        }
        done.push(format!("{} = {read}", p.name));
    }
    Ok(done.join(", "))
}

/// "; did you mean `a`, `b`?" for up to three names of `names` close to `name`, or "".
fn near_names(names: &[String], name: &str) -> String {
    let mut scored: Vec<(f64, &String)> = names
        .iter()
        .map(|n| {
            (
                strsim::jaro_winkler(&n.to_lowercase(), &name.to_lowercase()),
                n,
            )
        })
        .filter(|(s, _)| *s > 0.85)
        .collect();
    scored.sort_by(|a, b| b.0.total_cmp(&a.0));
    if scored.is_empty() {
        return String::new();
    }
    let list: Vec<String> = scored
        .iter()
        .take(3)
        .map(|(_, n)| format!("`{n}`"))
        .collect();
    format!("; did you mean {}?", list.join(", "))
}

/// The next sample of `stream`: `Ok(None)` when the link is gone, `Err` for a packet that could
/// not be decoded. crazyflie-lib (0.8.2, `LogStream::decode_packet`) slices a log data packet by
/// the block's variable sizes without checking its length, so a short packet panics inside it;
/// that panic is contained here ([`crate::contain`]) and the packet counted as malformed.
pub async fn next_sample(stream: &LogStream) -> Result<Option<LogData>, TelemetryError> {
    match crate::contain::guard(stream.next()).await {
        Ok(Ok(sample)) => Ok(Some(sample)),
        Ok(Err(crazyflie_lib::Error::Disconnected)) => Ok(None),
        Ok(Err(e)) => Err(TelemetryError::Malformed(e.to_string())),
        Err(panic) => Err(TelemetryError::Malformed(format!(
            "crazyflie-lib failed on it: {panic}"
        ))),
    }
}

/// Forward drone `index`'s state block as [`DroneEvent::State`] until the link or the
/// receiver is gone. Samples that fail [`telemetry::decode_state`] are not forwarded (the
/// drone's state goes stale); [`SampleScreen`] decides which rejections become warnings.
pub async fn forward_state(index: usize, stream: LogStream, tx: mpsc::UnboundedSender<DroneEvent>) {
    forward(index, &stream, &tx, "state", |s| {
        telemetry::decode_state(s.timestamp, &s.data).map(|s| DroneEvent::State(index, s))
    })
    .await
}

/// [`forward_state`] for the status block.
pub async fn forward_status(
    index: usize,
    stream: LogStream,
    tx: mpsc::UnboundedSender<DroneEvent>,
) {
    forward(index, &stream, &tx, "status", |s| {
        telemetry::decode_status(s.timestamp, &s.data).map(|s| DroneEvent::Status(index, s))
    })
    .await
}

async fn forward(
    index: usize,
    stream: &LogStream,
    tx: &mpsc::UnboundedSender<DroneEvent>,
    what: &str,
    decode: impl Fn(&LogData) -> Result<DroneEvent, TelemetryError>,
) {
    let mut screen = SampleScreen::default();
    loop {
        let event = match next_sample(stream).await {
            Ok(None) => return,
            Ok(Some(sample)) => decode(&sample),
            Err(e) => Err(e),
        };
        let (note, event) = match event {
            Ok(event) => (screen.accepted(what), Some(event)),
            Err(e) => (screen.rejected(what, &e), None),
        };
        let sent = note.is_none_or(|n| tx.send(DroneEvent::Warning(index, n)).is_ok())
            && event.is_none_or(|e| tx.send(e).is_ok());
        if !sent {
            return;
        }
    }
}

/// `start` (a [`start_block`]) within `limit`, its failure or silence in words.
async fn start_block_within(
    limit: Duration,
    what: &str,
    start: impl std::future::Future<Output = Result<LogStream, crazyflie_lib::Error>>,
) -> Result<LogStream, String> {
    tokio::time::timeout(limit, start)
        .await
        .map_err(|_| format!("starting the {what} timed out (no answer)"))?
        .map_err(|e| format!("cannot start the {what}: {e}"))
}

/// Create and start a log block with `variables` at `period_ms`.
pub async fn start_block(
    cf: &Crazyflie,
    variables: &[&str],
    period_ms: u64,
) -> Result<LogStream, crazyflie_lib::Error> {
    let mut block = cf.log.create_block().await?;
    for v in variables {
        block.add_variable(v).await?;
    }
    block.start(LogPeriod::from_millis(period_ms)?).await
}

/// Write the Kalman origin, reset the estimator, and wait (up to `timeout`) until the
/// variances settle. Returns whether they converged. (The Flow Deck's step; the others are
/// in [`super::positioning`].)
pub(super) async fn set_origin(
    index: usize,
    cf: &Crazyflie,
    drone: &DroneConfig,
    timeout: Duration,
    events: &mpsc::UnboundedSender<DroneEvent>,
) -> Result<bool, String> {
    let param_err = |name: &str, e: crazyflie_lib::Error| format!("cannot set {name}: {e}");
    let [x, y, z] = drone.start_m;
    for (name, value) in [
        ("kalman.initialX", x),
        ("kalman.initialY", y),
        ("kalman.initialZ", z),
        ("kalman.initialYaw", drone.start_yaw_rad),
    ] {
        cf.param
            .set_lossy(name, value)
            .await
            .map_err(|e| param_err(name, e))?;
    }
    // As cflib does: raise the flag, give the estimator a moment, lower it.
    cf.param
        .set_lossy("kalman.resetEstimation", 1.0)
        .await
        .map_err(|e| param_err("kalman.resetEstimation", e))?;
    tokio::time::sleep(Duration::from_millis(100)).await;
    cf.param
        .set_lossy("kalman.resetEstimation", 0.0)
        .await
        .map_err(|e| param_err("kalman.resetEstimation", e))?;

    let stream = start_block(cf, &VARIANCE_VARIABLES, VARIANCE_PERIOD_MS)
        .await
        .map_err(|e| format!("cannot start the variance log block: {e}"))?;
    let mut windows: [Vec<f64>; 3] = Default::default();
    let watch = async {
        loop {
            let sample = match next_sample(&stream).await {
                Ok(Some(sample)) => sample,
                Ok(None) => return Err(crazyflie_lib::Error::Disconnected.to_string()),
                Err(_) => continue, // a malformed packet: wait for the next one
            };
            for (w, name) in windows.iter_mut().zip(VARIANCE_VARIABLES) {
                let v = sample.data.get(name).map_or(f64::NAN, |v| v.to_f64_lossy());
                w.push(v);
                if w.len() > VARIANCE_WINDOW {
                    w.remove(0);
                }
            }
            let spread = variance_spread(&windows);
            let _ = events.send(DroneEvent::Converging(index, spread));
            if windows[0].len() == VARIANCE_WINDOW && spread < VARIANCE_SPREAD_LIMIT {
                return Ok::<bool, String>(true);
            }
        }
    };
    let converged = match tokio::time::timeout(timeout, watch).await {
        Ok(r) => r?,
        Err(_) => false,
    };
    let _ = stream.stop().await;
    Ok(converged)
}

/// Largest (max − min) over the variance windows; NaN-safe (NaN counts as not converged).
fn variance_spread(windows: &[Vec<f64>; 3]) -> f64 {
    windows
        .iter()
        .map(|w| {
            let (lo, hi) = w
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                    (lo.min(*v), hi.max(*v))
                });
            if w.iter().any(|v| v.is_nan()) || w.is_empty() {
                f64::INFINITY
            } else {
                hi - lo
            }
        })
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_needs_all_windows_flat() {
        let flat = vec![0.1; VARIANCE_WINDOW];
        let mut w = [flat.clone(), flat.clone(), flat.clone()];
        assert!(variance_spread(&w) < VARIANCE_SPREAD_LIMIT);
        w[1][3] = 0.2;
        assert!((variance_spread(&w) - 0.1).abs() < 1e-12);
        w[2][0] = f64::NAN;
        assert!(variance_spread(&w).is_infinite());
    }
}
