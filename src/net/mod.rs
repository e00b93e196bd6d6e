//! Agents and live telemetry across processes and machines, over Zenoh.
//!
//! Owns the key expressions, the wire messages, the flight's namespace and identity, and the
//! Zenoh sessions of the console (`cfswarm fly --agents zenoh`: [`console::ZenohAgents`],
//! [`live::ZenohLive`]) and of the agent processes (`cfswarm agent`: [`agent::run`]).
//!
//! **Key expressions** (`<ns>` = `<profile>/<flight id>`, see [`Flight`]):
//! - `cfswarm/<ns>/<drone>/agent/request` — console → the drone's agent, once per planning
//!   period: the delay-compensated start state, target, Δ, obstacles and the period's roster
//!   ([`wire::Request`]).
//! - `cfswarm/<ns>/<drone>/agent/intent` — agent → every agent: the corridor planner's phase-1
//!   message ([`crate::plan::corridor::CorridorMessage`] in a [`wire::Intent`]).
//! - `cfswarm/<ns>/<drone>/agent/plan` — agent → console: the drone's plan ([`wire::Plan`]).
//! - `cfswarm/<ns>/<drone>/agent/<agent name>` — liveliness token of the agent that plans the
//!   drone (a second agent for the same drone is refused at start; the console sees an agent
//!   go the moment its process dies).
//! - `cfswarm/<ns>/console` — liveliness token of the console (agents stop when it goes).
//! - `cfswarm/<ns>/<topic>` — every record of the flight with the MCAP channel's JSON
//!   (`/cf1/state` → `cfswarm/<ns>/cf1/state`, `/separation`, `/events`, …);
//!   the schema name is the key's last chunk's [`crate::record::Kind`]; the log time rides in
//!   the attachment. `cfswarm watch` ([`watch`]) reads them.
//!
//! **Identity**: the console makes a random flight id and a random 128-bit token per flight
//! and writes them, with the endpoints to connect to, to a ticket file readable only by the
//! user ([`Ticket`]); agents read it. Every agent message carries the token; the console flies
//! only plans with the token from the drone's own agent, and refuses (and logs) anything
//! else. With a credentials file (`[agents] credentials_file`, [`Credentials`]) every link
//! between the flight's processes is authenticated by Zenoh's user-password scheme; where a
//! Zenoh router is used, its own dictionary and access control come on top.
//!
//! **On this host by default**: peer mode, multicast scouting off, the console listening on
//! `tcp/127.0.0.1:7447`, agents listening on `tcp/127.0.0.1:0` (gossip lets the agents find
//! each other through the console). Other endpoints come from the profile's `[agents]`
//! section or the flags. Only the TCP transport is built in.
//!
//! Units: SI in every message (m, m/s, rad); times in ms unless a name says otherwise.

pub mod agent;
pub mod console;
pub mod live;
pub mod setup;
pub mod watch;
pub mod wire;

use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::{Deserialize, Serialize};

/// The console's default listening endpoint.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";
/// The first chunk of every key.
pub const ROOT: &str = "cfswarm";
/// The console's user in a flight's credentials file ([`Credentials`]).
pub const CONSOLE_USER: &str = "console";

/// Bad input or an unreachable network.
#[derive(Debug, thiserror::Error)]
pub enum NetError {
    /// An endpoint (`tcp/HOST:PORT`) cannot be reached or parsed.
    #[error("zenoh endpoint {endpoint}: {reason}")]
    Endpoint { endpoint: String, reason: String },
    /// Zenoh refused the configuration or could not open a session.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// The ticket file cannot be read, written or parsed.
    #[error("flight ticket {path}: {reason}")]
    Ticket { path: PathBuf, reason: String },
    /// The credentials file cannot be read or has no entry for this process.
    #[error("zenoh credentials {path}: {reason}")]
    Credentials { path: PathBuf, reason: String },
    /// A name that cannot be a key chunk, a duplicate agent, an unknown drone.
    #[error("{0}")]
    Refused(String),
}

/// Where a session listens and connects.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Endpoints {
    /// Zenoh endpoints to listen on (`tcp/127.0.0.1:7447`).
    pub listen: Vec<String>,
    /// Zenoh endpoints to connect to (another peer or a router); each must be reachable.
    pub connect: Vec<String>,
    /// Multicast scouting of the local network (off unless asked for).
    pub multicast_scouting: bool,
    /// Zenoh user-password authentication ([`Credentials`]); none: no authentication.
    #[serde(skip)]
    pub credentials: Option<Credentials>,
}

/// Zenoh's user-password authentication for the processes of a flight: one credentials file of
/// `user:password` lines (Zenoh's dictionary format), shared by the console and its agents —
/// or the lab router's — and readable only by the lab user. Every session presents its own
/// user's password from it (the console `console`, an agent its name) and takes the file as
/// its dictionary, so every link of the flight's network, between any two of its processes,
/// is authenticated both ways: a process not in the file cannot join (its session fails to
/// open, naming the endpoint, or it is refused by the others). With a router, the router's
/// dictionary and access control (which user may put on which key expression) decide.
#[derive(Clone, Debug, PartialEq)]
pub struct Credentials {
    /// The `user:password` file.
    pub file: PathBuf,
    /// Which of its users this process is.
    pub user: String,
}

impl Credentials {
    /// This process's password from the file; a clear error naming the file (and line, or
    /// user) if it cannot be read, a line is not `user:password`, or the user is not in it.
    pub fn password(&self) -> Result<String, NetError> {
        let err = |reason: String| NetError::Credentials {
            path: self.file.clone(),
            reason,
        };
        let text = std::fs::read_to_string(&self.file).map_err(|e| err(e.to_string()))?;
        let mut found = None;
        for (n, line) in text.lines().enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            match line.split_once(':') {
                Some((u, p)) if !u.is_empty() && !p.is_empty() => {
                    if u == self.user {
                        found = Some(p.to_string());
                    }
                }
                _ => {
                    return Err(err(format!(
                        "line {}: expected user:password (both non-empty)",
                        n + 1
                    )));
                }
            }
        }
        found.ok_or_else(|| err(format!("no line for user {:?}", self.user)))
    }
}

/// A flight's namespace and identity, as the console made them and the agents read them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Ticket {
    /// `<profile>/<flight id>`.
    pub namespace: String,
    /// The flight's secret: every agent message carries it.
    pub token: String,
    /// Where agents connect.
    pub connect: Vec<String>,
}

/// The namespace and identity in use.
#[derive(Clone, Debug, PartialEq)]
pub struct Flight {
    pub namespace: String,
    pub token: String,
}

impl Flight {
    /// A new flight of `profile`: random id and token.
    pub fn new(profile: &str) -> Result<Self, NetError> {
        check_chunk("profile name", profile)?;
        let id: u32 = random_u64() as u32;
        Ok(Self {
            namespace: format!("{profile}/{id:08x}"),
            token: format!("{:016x}{:016x}", random_u64(), random_u64()),
        })
    }

    /// `cfswarm/<ns>/<rest>`.
    pub fn key(&self, rest: &str) -> String {
        format!("{ROOT}/{}/{rest}", self.namespace)
    }

    /// `cfswarm/<ns>/<drone>/agent/<what>`.
    pub fn agent_key(&self, drone: &str, what: &str) -> String {
        self.key(&format!("{drone}/agent/{what}"))
    }

    /// The live key of an MCAP topic (`/cf1/state` → `cfswarm/<ns>/cf1/state`).
    pub fn live_key(&self, topic: &str) -> String {
        self.key(topic.trim_start_matches('/'))
    }
}

fn random_u64() -> u64 {
    use rand::RngExt;
    rand::rng().random::<u64>()
}

/// A name used as one key chunk: letters, digits, `-`, `_`, `.`.
pub fn check_chunk(what: &str, name: &str) -> Result<(), NetError> {
    let ok = !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if ok {
        Ok(())
    } else {
        Err(NetError::Refused(format!(
            "{what} {name:?} cannot be a Zenoh key chunk (letters, digits, '-', '_', '.')"
        )))
    }
}

impl Ticket {
    /// Writes the ticket (readable by the user only).
    pub fn write(&self, path: &Path) -> Result<(), NetError> {
        let err = |reason: String| NetError::Ticket {
            path: path.to_path_buf(),
            reason,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| err(e.to_string()))?;
        }
        let text = serde_json::to_string_pretty(self).map_err(|e| err(e.to_string()))?;
        let tmp = path.with_extension("tmp");
        {
            use std::io::Write;
            #[cfg(unix)]
            use std::os::unix::fs::OpenOptionsExt;
            let mut o = std::fs::OpenOptions::new();
            o.write(true).create(true).truncate(true);
            #[cfg(unix)]
            o.mode(0o600);
            let mut f = o.open(&tmp).map_err(|e| err(e.to_string()))?;
            f.write_all(text.as_bytes())
                .map_err(|e| err(e.to_string()))?;
        }
        std::fs::rename(&tmp, path).map_err(|e| err(e.to_string()))
    }

    /// Reads a ticket, waiting up to `wait` for the file to appear (agents may start before
    /// the console).
    pub fn read(path: &Path, wait: Duration) -> Result<Self, NetError> {
        let err = |reason: String| NetError::Ticket {
            path: path.to_path_buf(),
            reason,
        };
        let until = std::time::Instant::now() + wait;
        let text = loop {
            match std::fs::read_to_string(path) {
                Ok(t) => break t,
                Err(e) if std::time::Instant::now() >= until => {
                    return Err(err(format!("{e} (waited {:.0} s)", wait.as_secs_f64())));
                }
                Err(_) => std::thread::sleep(Duration::from_millis(100)),
            }
        };
        let t: Ticket = serde_json::from_str(&text).map_err(|e| err(e.to_string()))?;
        if t.token.len() < 16 || t.namespace.split('/').count() != 2 {
            return Err(err("no namespace `profile/id` or a short token".into()));
        }
        Ok(t)
    }

    pub fn flight(&self) -> Flight {
        Flight {
            namespace: self.namespace.clone(),
            token: self.token.clone(),
        }
    }
}

/// The ticket's default place: `<log dir>/<profile>.flight.json`.
pub fn default_ticket(log_dir: &Path, profile: &str) -> PathBuf {
    log_dir.join(format!("{profile}.flight.json"))
}

/// Checks that a `tcp/HOST:PORT` endpoint answers (a clear error naming it if not).
pub fn check_reachable(endpoint: &str, timeout: Duration) -> Result<(), NetError> {
    let err = |reason: String| NetError::Endpoint {
        endpoint: endpoint.to_string(),
        reason,
    };
    let addr = endpoint
        .strip_prefix("tcp/")
        .ok_or_else(|| err("only tcp/HOST:PORT endpoints are built in".into()))?;
    let addr = addr.split('#').next().unwrap_or(addr);
    let addrs: Vec<SocketAddr> = addr
        .to_socket_addrs()
        .map_err(|e| err(format!("not an address: {e}")))?
        .collect();
    let mut last = String::from("no address");
    for a in addrs {
        match TcpStream::connect_timeout(&a, timeout) {
            Ok(_) => return Ok(()),
            Err(e) => last = e.to_string(),
        }
    }
    Err(err(format!("unreachable ({last})")))
}

/// Opens a peer-mode session on `endpoints` (module docs: multicast scouting off unless
/// asked; every connect endpoint checked first).
pub fn open(endpoints: &Endpoints) -> Result<zenoh::Session, NetError> {
    use zenoh::Wait;
    for e in &endpoints.connect {
        check_reachable(e, Duration::from_secs(2))?;
    }
    for e in &endpoints.listen {
        if !e.starts_with("tcp/") {
            return Err(NetError::Endpoint {
                endpoint: e.clone(),
                reason: "only tcp/HOST:PORT endpoints are built in".into(),
            });
        }
    }
    let mut config = zenoh::Config::default();
    let json = |v: &Vec<String>| serde_json::to_string(v).unwrap_or_else(|_| "[]".into());
    let set = |c: &mut zenoh::Config, key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(|e| NetError::Zenoh(format!("{key} = {value}: {e}")))
    };
    set(&mut config, "mode", "\"peer\"".into())?;
    set(&mut config, "listen/endpoints", json(&endpoints.listen))?;
    set(&mut config, "connect/endpoints", json(&endpoints.connect))?;
    set(
        &mut config,
        "scouting/multicast/enabled",
        endpoints.multicast_scouting.to_string(),
    )?;
    if let Some(c) = &endpoints.credentials {
        let password = c.password()?;
        let string = |v: &str| serde_json::to_string(v).unwrap_or_else(|_| "\"\"".into());
        set(&mut config, "transport/auth/usrpwd/user", string(&c.user))?;
        set(
            &mut config,
            "transport/auth/usrpwd/password",
            string(&password),
        )?;
        set(
            &mut config,
            "transport/auth/usrpwd/dictionary_file",
            string(&c.file.to_string_lossy()),
        )?;
        // A connect endpoint that refuses the credentials fails the open, with Zenoh's reason,
        // instead of being retried in the background.
        set(&mut config, "connect/timeout_ms", "0".into())?;
        set(&mut config, "connect/exit_on_failure", "true".into())?;
    }
    zenoh::open(config).wait().map_err(|e| {
        let what = endpoints
            .listen
            .iter()
            .map(|l| format!("listen {l}"))
            .chain(endpoints.connect.iter().map(|c| format!("connect {c}")))
            .collect::<Vec<_>>()
            .join(", ");
        NetError::Zenoh(format!("cannot open a session ({what}): {e}"))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flights_get_their_own_namespace_and_token_and_keys_follow_the_topics() {
        let a = Flight::new("sim-10").unwrap();
        let b = Flight::new("sim-10").unwrap();
        assert_ne!(a.namespace, b.namespace);
        assert_ne!(a.token, b.token);
        assert_eq!(a.token.len(), 32);
        assert!(a.namespace.starts_with("sim-10/"));
        assert_eq!(
            a.live_key("/cf1/state"),
            format!("cfswarm/{}/cf1/state", a.namespace)
        );
        assert_eq!(
            a.agent_key("cf2", "plan"),
            format!("cfswarm/{}/cf2/agent/plan", a.namespace)
        );
        assert!(Flight::new("a/b").is_err());
        assert!(check_chunk("drone", "cf*").is_err());
    }

    #[test]
    fn a_ticket_round_trips_and_an_unreachable_endpoint_is_named() {
        let dir = std::env::temp_dir().join(format!("cfswarm-ticket-{}", std::process::id()));
        let path = dir.join("t.flight.json");
        let f = Flight::new("p").unwrap();
        let t = Ticket {
            namespace: f.namespace.clone(),
            token: f.token.clone(),
            connect: vec![DEFAULT_ENDPOINT.into()],
        };
        t.write(&path).unwrap();
        assert_eq!(Ticket::read(&path, Duration::ZERO).unwrap(), t);
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(&path).unwrap().permissions().mode();
            assert_eq!(mode & 0o077, 0, "the ticket is the user's only");
        }
        let _ = std::fs::remove_dir_all(&dir);
        // A port nobody listens on: bind one, then free it.
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let e = format!("tcp/127.0.0.1:{port}");
        let Err(err) = open(&Endpoints {
            connect: vec![e.clone()],
            ..Default::default()
        }) else {
            panic!("{e} answered");
        };
        assert!(err.to_string().contains(&e), "{err}");
    }
}
