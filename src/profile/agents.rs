//! Where the planning agents run: profile section `[agents]`. In this process by default;
//! `mode = "zenoh"` hands planning to `cfswarm agent` processes over Zenoh ([`crate::net`]),
//! with the endpoints the console listens on and connects to (a router, or a peer on another
//! machine). The `cfswarm fly` flags (`--agents`, `--zenoh-listen`, `--zenoh-connect`,
//! `--agents-wait-s`) override it; `cfswarm agent` connects to the section's `connect`
//! endpoints besides the ticket's.
//!
//! Units: s for waits.

use serde::Deserialize;

use crate::config::{ConfigProblem, check_range};

/// Where agents run.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum AgentsMode {
    /// In the console's process (every solver).
    #[default]
    Inprocess,
    /// In `cfswarm agent` processes, over Zenoh (the corridor planner, real time).
    Zenoh,
}

/// Profile section `[agents]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct AgentsConfig {
    pub mode: AgentsMode,
    /// Zenoh endpoints the console listens on (`tcp/HOST:PORT`; default
    /// `tcp/127.0.0.1:7447`, this host only).
    pub listen: Vec<String>,
    /// Zenoh endpoints to connect to (a router or another peer); each must be reachable.
    pub connect: Vec<String>,
    /// Multicast scouting of the lab network (default off: nothing is announced).
    pub multicast_scouting: bool,
    /// How long the console waits for an agent per drone before take-off, s.
    pub wait_s: f64,
    /// A `user:password` file for Zenoh's authentication ([`crate::net::Credentials`]): the
    /// console is user `console`, an agent its `--name`. Relative paths are from the working
    /// directory. None: no authentication (the flight token alone).
    pub credentials_file: Option<std::path::PathBuf>,
}

impl Default for AgentsConfig {
    fn default() -> Self {
        Self {
            mode: AgentsMode::Inprocess,
            listen: Vec::new(),
            connect: Vec::new(),
            multicast_scouting: false,
            wait_s: 60.0,
            credentials_file: None,
        }
    }
}

/// `tcp/HOST:PORT` (the only transport built in), without resolving the host.
fn endpoint_problem(endpoint: &str) -> Option<String> {
    let Some(addr) = endpoint.strip_prefix("tcp/") else {
        return Some(format!(
            "{endpoint:?}: only tcp/HOST:PORT endpoints are built in"
        ));
    };
    let addr = addr.split('#').next().unwrap_or(addr);
    match addr.rsplit_once(':') {
        Some((host, port)) if !host.is_empty() && port.parse::<u16>().is_ok() => None,
        _ => Some(format!("{endpoint:?}: expected tcp/HOST:PORT")),
    }
}

impl AgentsConfig {
    /// Checks, reported under `agents.…`.
    pub fn validate(&self, problems: &mut Vec<ConfigProblem>) {
        for (key, list) in [("listen", &self.listen), ("connect", &self.connect)] {
            for e in list {
                if let Some(why) = endpoint_problem(e) {
                    problems.push(ConfigProblem::new(format!("agents.{key}"), why));
                }
            }
        }
        check_range(problems, "agents.wait_s", self.wait_s, 0.0, 3600.0, "s");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_must_be_tcp_host_port() {
        assert_eq!(endpoint_problem("tcp/127.0.0.1:7447"), None);
        assert_eq!(endpoint_problem("tcp/lab-pc.local:7447"), None);
        assert!(endpoint_problem("udp/127.0.0.1:7447").is_some());
        assert!(endpoint_problem("tcp/127.0.0.1").is_some());
        assert!(endpoint_problem("tcp/:7447").is_some());
        assert!(endpoint_problem("tcp/host:99999").is_some());
        let mut problems = Vec::new();
        AgentsConfig {
            connect: vec!["quic/10.0.0.1:7447".into()],
            wait_s: -1.0,
            ..AgentsConfig::default()
        }
        .validate(&mut problems);
        let keys: Vec<&str> = problems.iter().map(|p| p.key.as_str()).collect();
        assert_eq!(keys, ["agents.connect", "agents.wait_s"]);
    }
}
