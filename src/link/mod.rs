//! Links: every way of reaching a Crazyflie ends in a `crazyflie_lib::Crazyflie`.
//! - `sim://NAME` — an in-process virtual Crazyflie behind our own `ConnectionTrait` ([`sim`]);
//! - `udp://HOST:PORT` — one CRTP packet per datagram, as cflib ≥ 0.1.32 and CrazySim use
//!   ([`udp`]); [`server`] serves virtual Crazyflies that way (`cfswarm sim`);
//! - `radio://…`, `usb://…` — real hardware through crazyflie-link's `LinkContext`.
//!
//! Every link is wrapped in a [`retry::RetryConnection`] (lost requests are sent again, so a
//! lost reply costs time, not the connect) and an [`observe::ObservedConnection`] (packet
//! counters, connect progress, close reason, radio statistics). `crazyflie_lib` waits forever
//! for a missing reply at connect, so [`connect`] bounds it with a timeout and fails fast
//! when the link itself ends. TOCs are cached on disk ([`toc_cache`]) by their CRC.

pub mod budget;
pub mod observe;
pub mod retry;
pub mod server;
pub mod sim;
pub mod toc_cache;
pub mod udp;

use std::sync::Arc;
use std::time::Duration;

use crazyflie_lib::Crazyflie;
use crazyflie_lib::crazyflie_link::{Connection, LinkContext};

use crate::profile::LinkUri;
pub use observe::{ConnectStage, LinkCounters, LinkProbe, ObservedConnection};
pub use toc_cache::DiskTocCache;

/// Why a link could not be brought up.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("{uri}: cannot open link: {reason}")]
    Open { uri: String, reason: String },
    #[error(
        "{uri}: no answer within {after_s:.1} s (stuck at: {stage}; {total_s:.1} s after the start)"
    )]
    Timeout {
        uri: String,
        stage: ConnectStage,
        /// The stall that ended the connect: this long without a new answer.
        after_s: f64,
        /// Since the connect began.
        total_s: f64,
    },
    #[error("{uri}: link closed while connecting: {reason}")]
    Closed { uri: String, reason: String },
    #[error("{uri}: {reason}")]
    Protocol { uri: String, reason: String },
}

/// Opens in-process virtual Crazyflies by name (`sim://NAME`), provided by the mission.
pub type SimOpener = Arc<dyn Fn(&str) -> Result<Connection, String> + Send + Sync>;

/// What opening links needs: the Crazyradio context (created on first use: it scans USB),
/// the opener for virtual Crazyflies and the TOC cache.
#[derive(Clone)]
pub struct LinkEnv {
    radio: Arc<std::sync::OnceLock<LinkContext>>,
    sim: Option<SimOpener>,
    toc_cache: DiskTocCache,
    /// The run's positioning settings and mocap feed (what a bring-up's origin step needs).
    positioning: Option<Arc<crate::mission::positioning::PositioningEnv>>,
}

impl Default for LinkEnv {
    /// No virtual Crazyflies; the user's TOC cache ([`DiskTocCache::from_env`]).
    fn default() -> Self {
        Self {
            radio: Default::default(),
            sim: None,
            toc_cache: DiskTocCache::from_env(),
            positioning: None,
        }
    }
}

impl LinkEnv {
    /// An environment that can open `sim://` links with `opener`.
    pub fn with_sim(opener: SimOpener) -> Self {
        Self {
            sim: Some(opener),
            ..Self::default()
        }
    }

    /// The same environment with TOCs cached in `cache` instead.
    pub fn with_toc_cache(mut self, cache: DiskTocCache) -> Self {
        self.toc_cache = cache;
        self
    }

    pub fn toc_cache(&self) -> &DiskTocCache {
        &self.toc_cache
    }

    /// The same environment with the run's positioning settings and mocap feed.
    pub fn with_positioning(mut self, p: crate::mission::positioning::PositioningEnv) -> Self {
        self.positioning = Some(Arc::new(p));
        self
    }

    /// The run's positioning settings and mocap feed, if given.
    pub fn positioning(&self) -> Option<&crate::mission::positioning::PositioningEnv> {
        self.positioning.as_deref()
    }

    fn radio(&self) -> &LinkContext {
        self.radio.get_or_init(LinkContext::new)
    }
}

/// Open the raw link for `uri` (no CRTP exchange yet), wrapped for observation.
pub async fn open(uri: &LinkUri, env: &LinkEnv) -> Result<(Connection, LinkProbe), LinkError> {
    let text = uri.to_string();
    let open_err = |reason: String| LinkError::Open {
        uri: text.clone(),
        reason,
    };
    let raw = match uri {
        LinkUri::Sim { name, .. } => {
            let opener = env.sim.as_ref().ok_or_else(|| {
                open_err("virtual Crazyflies are not available in this command".into())
            })?;
            opener(name).map_err(open_err)?
        }
        LinkUri::Udp { host, port } => {
            let conn = udp::UdpConnection::open(host, *port)
                .await
                .map_err(|e| open_err(e.to_string()))?;
            Connection::new(Box::new(conn))
        }
        LinkUri::Radio(s) | LinkUri::Usb(s) => env.radio().open_link(s).await.map_err(|e| {
            open_err(format!(
                "{e} (is a Crazyradio plugged in, with udev rules?)"
            ))
        })?,
    };
    let retrying = retry::RetryConnection::new(raw);
    let (observed, probe) = ObservedConnection::new(Connection::new(Box::new(retrying)));
    Ok((Connection::new(Box::new(observed)), probe))
}

/// Open `uri` and run crazyflie-lib's connect sequence (protocol version, log/param TOC,
/// memory) within `timeout`. Watch `probe.stage` of the returned probe for progress while
/// it runs by using [`open`] + [`connect_link`] instead.
pub async fn connect(
    uri: &LinkUri,
    env: &LinkEnv,
    timeout: Duration,
) -> Result<(Crazyflie, LinkProbe), LinkError> {
    let (conn, probe) = open(uri, env).await?;
    let cf = connect_link(uri, conn, &probe, timeout, env.toc_cache()).await?;
    Ok((cf, probe))
}

/// Run crazyflie-lib's connect sequence on an opened link until it completes, failing when
/// `stall` passes without a new answer from the drone ([`until_stalled`]) or at once if the
/// link ends.
///
/// A stall bound, not a total one: a cold connect fetches every TOC item one request at a
/// time (crazyflie-lib fetches the log and parameter TOCs side by side: the real firmware's
/// 523 log variables are 523 round trips, 27 s at a 50 ms round trip), so the time a healthy
/// connect takes grows with the link's round trip and the firmware's TOC size, while a drone that stops answering is given up after
/// `stall` wherever it was. The progress shows in `probe.stage` (TOC items received of
/// advertised); a TOC cache hit ([`toc_cache`]) skips the item fetch.
pub async fn connect_link(
    uri: &LinkUri,
    conn: Connection,
    probe: &LinkProbe,
    stall: Duration,
    toc_cache: &DiskTocCache,
) -> Result<Crazyflie, LinkError> {
    let text = uri.to_string();
    let connecting = Crazyflie::connect_from_link(conn, toc_cache.clone());
    let result = tokio::select! {
        r = until_stalled(connecting, &probe.counters, stall) => r,
        reason = probe.wait_closed() => {
            return Err(LinkError::Closed { uri: text, reason });
        }
    };
    match result {
        Ok(Ok(cf)) => Ok(cf),
        // The lib only says `Disconnected` when the link ended under it (e.g. an ICMP
        // "port unreachable" on udp://): the link's own reason says why.
        Ok(Err(_)) if probe.closed.borrow().is_some() => Err(LinkError::Closed {
            uri: text,
            reason: probe.closed.borrow().clone().unwrap_or_default(),
        }),
        Ok(Err(e)) => Err(LinkError::Protocol {
            uri: text,
            reason: e.to_string(),
        }),
        Err(total) => Err(LinkError::Timeout {
            uri: text,
            stage: probe.stage.borrow().clone(),
            after_s: stall.as_secs_f64(),
            total_s: total.as_secs_f64(),
        }),
    }
}

/// Run `work` to its end unless `stall` passes without a new answer on the link
/// (`counters.answers`); then `Err` with the time since the start.
pub async fn until_stalled<F: std::future::Future>(
    work: F,
    counters: &LinkCounters,
    stall: Duration,
) -> Result<F::Output, Duration> {
    // How late a new answer may push the deadline on (its resolution).
    let check = (stall / 20).clamp(Duration::from_millis(10), Duration::from_millis(250));
    let start = tokio::time::Instant::now();
    let mut seen = counters.answers();
    let mut deadline = start + stall;
    tokio::pin!(work);
    loop {
        let wake = deadline.min(tokio::time::Instant::now() + check);
        tokio::select! {
            r = &mut work => return Ok(r),
            _ = tokio::time::sleep_until(wake) => {
                let now = tokio::time::Instant::now();
                let answers = counters.answers();
                if answers != seen {
                    seen = answers;
                    deadline = now + stall;
                } else if now >= deadline {
                    return Err(now - start);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::Ordering::Relaxed;

    /// Work that sees an answer every 100 ms for `answers` times, then goes silent or ends.
    async fn answering(counters: Arc<LinkCounters>, answers: u32, then_end: bool) -> u32 {
        for _ in 0..answers {
            tokio::time::sleep(Duration::from_millis(100)).await;
            counters.answers.fetch_add(1, Relaxed);
        }
        if !then_end {
            std::future::pending::<()>().await;
        }
        answers
    }

    #[tokio::test(start_paused = true)]
    async fn a_connect_that_keeps_answering_outlasts_the_stall_bound_and_a_silent_one_fails() {
        let stall = Duration::from_secs(1);
        let c = Arc::new(LinkCounters::default());
        // 5 s of answers, five times the bound: completes.
        let t0 = tokio::time::Instant::now();
        let r = until_stalled(answering(c.clone(), 50, true), &c, stall).await;
        assert_eq!(r, Ok(50));
        assert!(t0.elapsed() >= Duration::from_secs(5));
        // Answers for 2 s, then silence: fails one bound after the last answer.
        let c = Arc::new(LinkCounters::default());
        let t0 = tokio::time::Instant::now();
        let r = until_stalled(answering(c.clone(), 20, false), &c, stall).await;
        let took = r.expect_err("stalls");
        assert_eq!(took, t0.elapsed());
        assert!(
            took >= Duration::from_secs(3) && took <= Duration::from_millis(3050),
            "{took:?}"
        );
        // Silent from the start: fails at the bound.
        let c = Arc::new(LinkCounters::default());
        let r = until_stalled(answering(c.clone(), 0, false), &c, stall).await;
        assert_eq!(r, Err(stall));
    }
}
