//! `cfswarm watch`: a flight followed from another process or machine, view only. A
//! [`LiveFeed`] subscribes to the flight's live topics (`cfswarm/<ns>/<topic>`, the MCAP
//! channels' JSON, see [`super`]), decodes every message with the file reader's decoder into
//! the same [`Stamped`] records a recording holds, and [`LiveFeed::log`] turns what has come
//! so far into a [`FlightLog`] — so the review screen, `--summary` and `--json` show a live
//! flight exactly as they show a file. The agents' keys (`*/agent/**`) are never read, and
//! nothing is ever published: a watcher cannot command a drone.
//!
//! Times: each message's log time (run clock, ns) comes from its attachment (8 bytes, little
//! endian, the console's [`crate::record::LiveMessage::log_time_ns`]); a message without one
//! gets its arrival time on the watcher's clock since the first message. The flight is over
//! when the console's liveliness token goes.

use std::collections::BTreeSet;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use zenoh::Wait;
use zenoh::sample::SampleKind;

use super::{Endpoints, NetError, ROOT};
use crate::record::{FlightLog, Kind, Record, RunInfo, Stamped};

#[derive(Default)]
struct Inbox {
    /// The namespace followed (`<profile>/<flight id>`), once known.
    namespace: Option<String>,
    messages: Vec<Stamped>,
    drones: BTreeSet<String>,
    /// Messages that did not decode, and messages of other flights ignored.
    undecoded: u64,
    other_flights: u64,
    first: Option<Instant>,
}

/// A live flight's records as they come (module docs).
pub struct LiveFeed {
    inbox: Arc<Mutex<Inbox>>,
    console_gone: Arc<AtomicBool>,
    received: Arc<AtomicU64>,
    _session: zenoh::Session,
    _records: zenoh::pubsub::Subscriber<()>,
    _console: zenoh::pubsub::Subscriber<()>,
}

/// What a watcher asks for: `<profile>` (the first flight of that profile seen) or
/// `<profile>/<flight id>` (that flight).
fn split_target(target: &str) -> Result<(String, Option<String>), NetError> {
    let mut parts = target.splitn(2, '/');
    let profile = parts.next().unwrap_or_default().to_string();
    super::check_chunk("profile name", &profile)?;
    let id = parts.next().map(str::to_string);
    if let Some(id) = &id {
        super::check_chunk("flight id", id)?;
    }
    Ok((profile, id))
}

/// `cfswarm/<profile>/<id>/<rest…>` → (`<profile>/<id>`, `/<rest…>`).
fn topic_of(key: &str) -> Option<(String, String)> {
    let rest = key.strip_prefix(ROOT)?.strip_prefix('/')?;
    let mut parts = rest.splitn(3, '/');
    let (profile, id, topic) = (parts.next()?, parts.next()?, parts.next()?);
    Some((format!("{profile}/{id}"), format!("/{topic}")))
}

/// Decodes one live message of `topic`; `None` for keys that are not records (the agents'
/// exchange, the console's token).
fn decode(topic: &str, payload: &[u8]) -> Option<Result<Record, String>> {
    let chunks: Vec<&str> = topic.split('/').collect();
    if chunks.get(2) == Some(&"agent") || topic == "/console" {
        return None;
    }
    let (kind, _) = Kind::of_topic(topic);
    Some(Record::decode(topic, kind.schema_name(), payload))
}

impl LiveFeed {
    /// Subscribes to `target` (see [`split_target`]) through `endpoints` (connect to the
    /// console's, or a router's; nothing is listened on beyond a local port).
    pub fn open(target: &str, endpoints: &Endpoints) -> Result<Self, NetError> {
        let (profile, id) = split_target(target)?;
        let mut endpoints = endpoints.clone();
        if endpoints.listen.is_empty() {
            endpoints.listen.push("tcp/127.0.0.1:0".into());
        }
        let session = super::open(&endpoints)?;
        let z = |e: zenoh::Error| NetError::Zenoh(e.to_string());
        let inbox = Arc::new(Mutex::new(Inbox {
            namespace: id.map(|i| format!("{profile}/{i}")),
            ..Inbox::default()
        }));
        let received = Arc::new(AtomicU64::new(0));
        let (i, r) = (inbox.clone(), received.clone());
        let records = session
            .declare_subscriber(format!("{ROOT}/{profile}/*/**"))
            .callback(move |s| {
                let Some((ns, topic)) = topic_of(s.key_expr().as_str()) else {
                    return;
                };
                let log_time = s
                    .attachment()
                    .and_then(|a| <[u8; 8]>::try_from(a.to_bytes().as_ref()).ok())
                    .map(u64::from_le_bytes);
                let Some(decoded) = decode(&topic, &s.payload().to_bytes()) else {
                    return;
                };
                let mut st = i.lock().unwrap_or_else(|e| e.into_inner());
                match &st.namespace {
                    Some(n) if *n != ns => {
                        st.other_flights += 1;
                        return;
                    }
                    Some(_) => {}
                    None => st.namespace = Some(ns),
                }
                r.fetch_add(1, Ordering::Relaxed);
                let first = *st.first.get_or_insert_with(Instant::now);
                let t_ns = log_time.unwrap_or_else(|| first.elapsed().as_nanos() as u64);
                match decoded {
                    Ok(record) => {
                        // Drones are what has a state (a radio has link records too).
                        if let Record::State { drone, .. } = &record {
                            st.drones.insert(drone.clone());
                        }
                        st.messages.push(Stamped::new(t_ns, record));
                    }
                    Err(_) => st.undecoded += 1,
                }
            })
            .wait()
            .map_err(z)?;
        let gone = Arc::new(AtomicBool::new(false));
        let (g, i) = (gone.clone(), inbox.clone());
        let console = session
            .liveliness()
            .declare_subscriber(format!("{ROOT}/{profile}/*/console"))
            .callback(move |s| {
                if s.kind() != SampleKind::Delete {
                    return;
                }
                let st = i.lock().unwrap_or_else(|e| e.into_inner());
                let ours = topic_of(s.key_expr().as_str())
                    .is_some_and(|(ns, _)| st.namespace.as_ref().is_none_or(|n| *n == ns));
                if ours {
                    g.store(true, Ordering::Relaxed);
                }
            })
            .wait()
            .map_err(z)?;
        Ok(Self {
            inbox,
            console_gone: gone,
            received,
            _session: session,
            _records: records,
            _console: console,
        })
    }

    /// The flight followed, once a message has come.
    pub fn namespace(&self) -> Option<String> {
        let st = self.inbox.lock().unwrap_or_else(|e| e.into_inner());
        st.namespace.clone()
    }

    /// Messages received so far (decoded or not).
    pub fn received(&self) -> u64 {
        self.received.load(Ordering::Relaxed)
    }

    /// Has the console of the flight gone (the flight ended, or the console died)?
    pub fn console_gone(&self) -> bool {
        self.console_gone.load(Ordering::Relaxed)
    }

    /// Everything so far as a flight log (`label` stands for the file name). Messages that
    /// did not decode, and other flights' messages, are said in the log's warnings.
    pub fn log(&self, label: &str) -> FlightLog {
        let st = self.inbox.lock().unwrap_or_else(|e| e.into_inner());
        let ns = st.namespace.clone().unwrap_or_default();
        let profile = ns.split('/').next().unwrap_or_default().to_string();
        let mut run = RunInfo::new(profile.clone(), 0);
        run.profile_file = format!("{profile}.toml");
        run.mode = "watch".into();
        run.drones = st.drones.iter().cloned().collect();
        let mut warnings = Vec::new();
        if st.undecoded > 0 {
            warnings.push(format!(
                "{} live messages did not decode against their schemas",
                st.undecoded
            ));
        }
        if st.other_flights > 0 {
            warnings.push(format!(
                "{} messages of other flights of {profile} were ignored",
                st.other_flights
            ));
        }
        let mut messages = st.messages.clone();
        // Arrival order is not quite log order across topics.
        messages.sort_by_key(|m| m.log_time_ns);
        FlightLog::live(
            format!("{label} (live {ns})").into(),
            run,
            messages,
            warnings,
            self.console_gone(),
        )
    }
}

/// How `cfswarm watch` runs.
#[derive(Clone, Debug)]
pub struct WatchOptions {
    /// `<profile>` or `<profile>/<flight id>`.
    pub target: String,
    pub endpoints: Endpoints,
    /// How long to wait for the first message.
    pub first_wait: std::time::Duration,
    /// Print the flight's summary (or JSON) when it ends instead of showing the screen.
    pub summary: bool,
    pub json: bool,
    pub frame_rate_hz: f64,
}

/// Runs `cfswarm watch`: the review screen following the flight on a terminal; otherwise a
/// progress line on stderr every 2 s and, when the console goes, the summary (or JSON) of
/// what was seen on stdout. Errors: nothing heard within the wait, or a bad target.
pub fn run(opts: &WatchOptions) -> anyhow::Result<()> {
    use std::io::{IsTerminal, Write};
    let feed = LiveFeed::open(&opts.target, &opts.endpoints)?;
    let until = Instant::now() + opts.first_wait;
    while feed.received() == 0 {
        if Instant::now() >= until {
            anyhow::bail!(
                "no live message of {} within {:.0} s through {} (is its console flying with \
                 --agents zenoh, and is that endpoint the console's?)",
                opts.target,
                opts.first_wait.as_secs_f64(),
                opts.endpoints.connect.join(", ")
            );
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let label = "cfswarm watch";
    let ns = feed.namespace().unwrap_or_default();
    if std::io::stdout().is_terminal() && !opts.summary && !opts.json {
        let feed = Arc::new(feed);
        let f = feed.clone();
        let mut seen = feed.received();
        return crate::ui::review::live_screen(feed.log(label), opts.frame_rate_hz, move || {
            let now = f.received();
            (now != seen).then(|| {
                seen = now;
                f.log(label)
            })
        });
    }
    eprintln!("cfswarm watch: following flight {ns}");
    let mut last_line = Instant::now();
    while !feed.console_gone() {
        std::thread::sleep(std::time::Duration::from_millis(100));
        if last_line.elapsed().as_secs_f64() >= 2.0 {
            last_line = Instant::now();
            let st = feed.inbox.lock().unwrap_or_else(|e| e.into_inner());
            let t_s = st.messages.iter().map(|m| m.log_time_ns).max().unwrap_or(0) as f64 * 1e-9;
            eprintln!(
                "cfswarm watch: {ns}: {} messages, {} drones, flight time {t_s:.1} s",
                st.messages.len(),
                st.drones.len()
            );
        }
    }
    // The last records may still be on their way.
    std::thread::sleep(std::time::Duration::from_millis(500));
    let log = feed.log(label);
    eprintln!(
        "cfswarm watch: the console of {ns} is gone; {} messages seen",
        log.messages().len()
    );
    let mut out = std::io::stdout().lock();
    if opts.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&log.review())?)?;
    } else {
        writeln!(out, "{}", log.review())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_map_to_the_files_topics_and_the_agents_keys_are_not_records() {
        assert_eq!(
            topic_of("cfswarm/sim-10/0000abcd/cf1/state"),
            Some(("sim-10/0000abcd".into(), "/cf1/state".into()))
        );
        assert_eq!(
            topic_of("cfswarm/sim-10/0000abcd/separation"),
            Some(("sim-10/0000abcd".into(), "/separation".into()))
        );
        assert_eq!(topic_of("other/sim-10/x/cf1/state"), None);
        assert!(decode("/cf1/agent/plan", b"{}").is_none());
        assert!(decode("/console", b"{}").is_none());
        assert!(decode("/cf1/state", b"not json").unwrap().is_err());
    }

    #[test]
    fn a_target_is_a_profile_or_a_profile_and_flight() {
        assert_eq!(split_target("sim-3").unwrap(), ("sim-3".into(), None));
        assert_eq!(
            split_target("sim-3/0badf00d").unwrap(),
            ("sim-3".into(), Some("0badf00d".into()))
        );
        assert!(split_target("sim 3").is_err());
        assert!(split_target("sim-3/a/b").is_err());
    }
}
