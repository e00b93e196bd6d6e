//! Command-line interface: `clap` definitions and dispatch to the library's subcommands.
//! Owns argument parsing, loading the profile a command names, and exit codes; every
//! subcommand's work lives in its own module.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};

use crate::profile::{self, Profile};

/// cfswarm — fly Crazyflie swarms from a terminal.
///
/// Connects to several Crazyflies (Crazyradio `radio://`, firmware-in-the-loop `udp://`, or
/// built-in virtual Crazyflies `sim://`), gives them a common Flow Deck Kalman origin from
/// their known start positions, and flies them with a live multi-agent MPC (centralised with
/// collision avoidance, or decentralised ADMM) in on-board (velocity setpoints) or off-board
/// (host LQR over rates and thrust) mode. Every flight is recorded to an MCAP file.
///
/// Without a subcommand, `cfswarm` is `cfswarm fly --auto`: the console flies the embedded
/// default profile (three virtual drones swap across the arena and back) by itself.
#[derive(Debug, Parser)]
#[command(name = "cfswarm", version, about, long_about, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Open the flight console and fly a profile (default: the embedded sim-3 profile).
    Fly(FlyArgs),
    /// Run the height ladder step test of the off-board LQR (and/or on-board PID) on one drone.
    ///
    /// Takes off, steps the height reference through `[ladder] heights_m` (default 0.3 → 0.5 →
    /// 0.7 → 0.9 → 0.5 m, `hold_s` each), lands, and prints per-step metrics (rise time,
    /// overshoot, settling time, steady-state error, max error after settling), the model's
    /// predicted response next to the measured one, and a chart. Default profile: the
    /// embedded `profiles/ladder.toml` (one virtual drone).
    Ladder(LadderArgs),
    /// Serve virtual Crazyflies over UDP (one port each) for cflib, cfclient or another cfswarm.
    Sim(SimArgs),
    /// Print the linearised models (A, B, C; discrete A_d, B_d), eigenvalues and LQR gains.
    ///
    /// The outer-loop hover model (4.7a)/(4.8a), the 16-state on-board closed-loop model (4.9)
    /// built from the firmware gains, and the reduced planning model (6.9) the MPC uses,
    /// discretised with the MPC period; plus the off-board LQR of (4.12) from `[lqr]`.
    Model {
        /// Profile whose [vehicle], [firmware] and [lqr] settings to use (default: sim-3).
        #[arg(long)]
        profile: Option<PathBuf>,
        /// Discretisation step T, s.
        #[arg(long, default_value_t = 0.1)]
        period_s: f64,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Review a recorded flight: the review screen, or its summary, JSON or CSV.
    ///
    /// A file cut short (or with corrupt chunks) is read as far as it is valid; what was lost
    /// is printed on stderr first. Without a terminal on stdout, prints the summary.
    Review(ReviewArgs),
    /// Plan a scenario offline with the MPC planner: one shot or a receding-horizon run.
    ///
    /// One shot (default): a single plan over N = 100 steps, as the seed's Sections 6.3/7.2.
    /// With `--mpc STEPS`: the closed loop on the planning model for STEPS periods, as the
    /// seed's Figures 6.5/7.3. Prints per-agent trajectories and inputs, objective, iterations,
    /// timings and the minimum pairwise separation (when, which pair). Scenarios:
    /// `profiles/scenario-*.toml`.
    Plan(PlanArgs),
    /// The fault soak: randomised missions (3–6 drones, crossing paths) flown headless through
    /// a lossy link, one per seed; exits non-zero if any run fails.
    ///
    /// Default: `sim://` drones on one virtual radio losing 20 % of the radio attempts each
    /// way, with 30 ms latency and 10 ms jitter, on simulated time. `--udp`: drones served
    /// over UDP on this machine losing 5 % of the datagrams each way, in real time. Every run
    /// must connect every drone, reach every target, land, keep the estimated separation ≥ Δ
    /// and the true separation ≥ 0.95 Δ.
    Soak(SoakArgs),
    /// Print the console's keys (the built-in ones, or your key map applied to them).
    ///
    /// Your key map is `keys.toml` in your config directory (`$XDG_CONFIG_HOME/cfswarm/`,
    /// `~/.config/cfswarm/` on Linux) or the file given with `--keys`; it rebinds commands by
    /// name (`[live] take_off = "T"`). An invalid map is reported with file, line, command and
    /// reason, and the console refuses to start with it.
    Keys {
        /// Key map file (default: your config directory's `cfswarm/keys.toml`, if any).
        #[arg(long, value_name = "FILE")]
        keys: Option<PathBuf>,
    },
    /// Print a shell completion script: `cfswarm completions bash > ~/.local/share/bash-completion/completions/cfswarm`.
    Completions {
        /// The shell.
        shell: clap_complete::Shell,
    },
    /// Print the manual page (roff): `cfswarm man > cfswarm.1; man ./cfswarm.1`.
    Man,
    /// Run the planning agents of some drones of a flight in this process, over Zenoh.
    ///
    /// The console (`cfswarm fly PROFILE --agents zenoh`) writes a ticket (the flight's
    /// namespace, token and endpoint); the agent reads it, refuses a drone another agent
    /// already plans, exchanges the corridor planner's messages with the other agents, sends
    /// each drone's plan to the console, and stops when the console goes.
    Agent(AgentArgs),
    /// Follow a flight live from another process or machine, view only.
    ///
    /// Reads the live topics a console flying with `--agents zenoh` publishes
    /// (`cfswarm/<profile>/<flight id>/…`, the MCAP channels' JSON) and shows them on the
    /// review screen as they come; without a terminal, or with --summary/--json, prints the
    /// flight's summary when its console goes. Never publishes anything.
    Watch(WatchArgs),
    /// Validate profiles without flying; exits non-zero and names file, key and reason on error.
    Check {
        /// Profile files to check.
        #[arg(required = true)]
        profiles: Vec<PathBuf>,
        /// Also connect to every drone (virtual ones are booted) and run the connect-time
        /// checks: firmware and CRTP protocol version, decks, battery, supervisor. Nothing
        /// is armed or written; exits non-zero when a drone cannot connect or would be
        /// refused take-off.
        #[arg(long)]
        connect: bool,
    },
}

#[derive(Debug, Args)]
pub struct AgentArgs {
    #[command(flatten)]
    pub profile: ProfileArg,
    /// The drones this agent plans, comma separated (`cf1,cf2,cf3`).
    #[arg(long, value_delimiter = ',', required = true)]
    pub drones: Vec<String>,
    /// The agent's name in the flight (default: `agent-<pid>`).
    #[arg(long)]
    pub name: Option<String>,
    /// The console's ticket (default: `<log dir>/<profile>.flight.json`).
    #[arg(long, value_name = "FILE")]
    pub ticket: Option<PathBuf>,
    /// Wait this long for the ticket to appear, s.
    #[arg(long, default_value_t = 60.0)]
    pub wait_s: f64,
    /// Log directory the default ticket is in (default: the profile's [record] dir).
    #[arg(long)]
    pub log_dir: Option<PathBuf>,
    /// Extra Zenoh endpoints to connect to (a router), besides the ticket's.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Zenoh endpoint to listen on (default `tcp/127.0.0.1:0`).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Print a progress line every this many periods (0: none).
    #[arg(long, default_value_t = 100)]
    pub report_every: u64,
}

#[derive(Debug, Args)]
pub struct WatchArgs {
    /// `<profile>` (its first flight seen) or `<profile>/<flight id>` (as the console prints).
    pub flight: String,
    /// The console's (or a router's) Zenoh endpoint.
    #[arg(long, value_name = "ENDPOINT", default_value = crate::net::DEFAULT_ENDPOINT)]
    pub connect: Vec<String>,
    /// Wait this long for the first message, s.
    #[arg(long, default_value_t = 60.0)]
    pub wait_s: f64,
    /// Print the summary when the flight ends instead of showing the screen.
    #[arg(long)]
    pub summary: bool,
    /// … as JSON.
    #[arg(long)]
    pub json: bool,
    /// Screen frame rate, Hz.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// The flight's Zenoh credentials file (`user:password` lines), if it uses one.
    #[arg(long, value_name = "FILE")]
    pub credentials: Option<PathBuf>,
    /// … and the user this watcher is in it.
    #[arg(long, default_value = "watch", requires = "credentials")]
    pub user: String,
}

#[derive(Debug, Args)]
pub struct SoakArgs {
    /// How many seeds (runs).
    #[arg(long, default_value_t = 50)]
    pub seeds: u64,
    /// The first seed.
    #[arg(long, default_value_t = 1)]
    pub first_seed: u64,
    /// Fly over UDP with datagram loss instead of the virtual radio.
    #[arg(long)]
    pub udp: bool,
}

/// Which profile a command uses.
#[derive(Debug, Args, Clone, Default)]
pub struct ProfileArg {
    /// Profile file (TOML). Default: the embedded `profiles/sim-3.toml` (three virtual drones).
    pub profile: Option<PathBuf>,
}

#[derive(Debug, Args, Default)]
pub struct FlyArgs {
    #[command(flatten)]
    pub profile: ProfileArg,
    /// Fly the profile's mission script (take off, formations, land) with no screen; print
    /// progress and a summary; exit non-zero if separation was lost or a drone failed.
    #[arg(long)]
    pub headless: bool,
    /// Fly virtual drones on simulated time, as fast as the machine allows (headless; every
    /// drone must be sim://).
    #[arg(long)]
    pub fast: bool,
    /// Autopilot: the console flies the profile's mission script by itself (take off, each
    /// formation for its hold time, land) while you watch; every key still works.
    #[arg(long)]
    pub auto: bool,
    /// Override the profile's mode.
    #[arg(long, value_parser = ["onboard", "offboard"])]
    pub mode: Option<String>,
    /// Override the profile's planner.
    #[arg(long, value_parser = ["centralised", "distributed", "corridors"])]
    pub solver: Option<String>,
    /// Write the MCAP recording into this directory (default: the profile's [record] dir).
    #[arg(long)]
    pub log_dir: Option<PathBuf>,
    /// Do not record.
    #[arg(long)]
    pub no_record: bool,
    /// Key map file (default: your config directory's `cfswarm/keys.toml`, if any; see
    /// `cfswarm keys --help`).
    #[arg(long, value_name = "FILE")]
    pub keys: Option<PathBuf>,
    /// Who plans: the console's own planner (`inprocess`) or `cfswarm agent` processes over
    /// Zenoh (`zenoh`: corridors, real time; every record is also published live on
    /// `cfswarm/<profile>/<flight id>/…`). Default: the profile's `[agents] mode`.
    #[arg(long, value_parser = ["inprocess", "zenoh"])]
    pub agents: Option<String>,
    /// Zenoh endpoint the console listens on (default: the profile's `[agents] listen`, else
    /// `tcp/127.0.0.1:7447`).
    #[arg(long, value_name = "ENDPOINT")]
    pub zenoh_listen: Vec<String>,
    /// Zenoh endpoints to connect to (a router; default: the profile's `[agents] connect`).
    #[arg(long, value_name = "ENDPOINT")]
    pub zenoh_connect: Vec<String>,
    /// Where the flight's ticket goes (default: `<log dir>/<profile>.flight.json`).
    #[arg(long, value_name = "FILE")]
    pub ticket: Option<PathBuf>,
    /// Wait this long for an agent per drone before flying, s (default: the profile's
    /// `[agents] wait_s`, 60 s).
    #[arg(long)]
    pub agents_wait_s: Option<f64>,
    /// Serve the flight live to Foxglove over its WebSocket protocol (publish only), on
    /// ADDR (HOST:PORT; default 127.0.0.1:8765, this machine only; port 0: any free port).
    /// The bound address is in the event log. Same topics and schemas as the MCAP file;
    /// works with --no-record too.
    #[arg(long, value_name = "ADDR", num_args = 0..=1,
          default_missing_value = crate::record::foxglove_ws::DEFAULT_ADDR)]
    pub foxglove: Option<String>,
}

#[derive(Debug, Args)]
pub struct LadderArgs {
    /// Profile file (TOML). Default: the embedded `profiles/ladder.toml` (one virtual drone).
    pub profile: Option<PathBuf>,
    /// No live chart: print progress lines and the results only.
    #[arg(long)]
    pub headless: bool,
    /// Print the results as JSON (implies --headless; progress goes to stderr).
    #[arg(long)]
    pub json: bool,
    /// Fly a virtual drone on simulated time (as fast as the machine allows).
    #[arg(long)]
    pub fast: bool,
    /// Override `[ladder] mode`.
    #[arg(long, value_parser = ["offboard", "onboard", "both"])]
    pub mode: Option<String>,
    /// Off-board: plain LQR (no integral action), as in the seed.
    #[arg(long)]
    pub no_integral: bool,
    /// Write the MCAP recording into this directory (default: the profile's [record] dir).
    #[arg(long)]
    pub log_dir: Option<PathBuf>,
    /// Do not record.
    #[arg(long)]
    pub no_record: bool,
    /// Serve the run live to Foxglove (as `cfswarm fly --foxglove`).
    #[arg(long, value_name = "ADDR", num_args = 0..=1,
          default_missing_value = crate::record::foxglove_ws::DEFAULT_ADDR)]
    pub foxglove: Option<String>,
}

#[derive(Debug, Args)]
pub struct PlanArgs {
    /// Scenario file (TOML): start and target per agent (or `generate = "…"`), Δ, `[mpc]`.
    #[arg(required_unless_present = "generate", conflicts_with = "generate")]
    pub scenario: Option<PathBuf>,
    /// Generate the scenario instead: `ring:M`, `random:M[,seed=S]`, `grid:M` (keys: see
    /// `generate` in the plan module docs), Δ = 0.33 m unless `--delta`.
    #[arg(long, value_name = "SPEC")]
    pub generate: Option<String>,
    /// Δ of a generated scenario, m.
    #[arg(long, requires = "generate")]
    pub delta: Option<f64>,
    /// Override the scenario's planner.
    #[arg(long, value_parser = ["centralised", "distributed", "corridors"])]
    pub solver: Option<String>,
    /// Horizon N, steps (default: 100 one shot, the scenario's `[mpc] horizon` with --mpc).
    #[arg(long)]
    pub horizon: Option<usize>,
    /// Run the receding-horizon loop for this many periods instead of one plan.
    #[arg(long, value_name = "STEPS")]
    pub mpc: Option<usize>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct SimArgs {
    /// Number of virtual Crazyflies to serve.
    #[arg(long, default_value_t = 3)]
    pub count: usize,
    /// UDP port of the first drone; drone i listens on base-port + i.
    #[arg(long, default_value_t = 19850)]
    pub base_port: u16,
    /// Address to bind (127.0.0.1 keeps the drones local to this machine).
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// Profile whose [vehicle] and [sim] settings (and drone start positions) the drones use.
    #[arg(long)]
    pub profile: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct ReviewArgs {
    /// The recording (`.mcap`).
    pub file: PathBuf,
    /// Print the flight summary instead of opening the review screen.
    #[arg(long, conflicts_with = "json")]
    pub summary: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Export every topic to CSV files in DIR (one file per topic).
    #[arg(long, value_name = "DIR")]
    pub csv: Option<PathBuf>,
    /// Review screen frame rate, Hz.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Key map file (default: your config directory's `cfswarm/keys.toml`, if any; see
    /// `cfswarm keys --help`).
    #[arg(long, value_name = "FILE")]
    pub keys: Option<PathBuf>,
}

/// Load the profile named on the command line, or the embedded default.
/// A bare name that is no file here is looked for among the user's profiles
/// ([`crate::places`]).
pub fn load_profile(path: Option<&Path>) -> anyhow::Result<Profile> {
    match path {
        Some(p) => load_named(p),
        None => Ok(Profile::embedded_default()?),
    }
}

fn load_named(arg: &Path) -> anyhow::Result<Profile> {
    let path = crate::places::resolve_profile(arg);
    profile::load_file(&path).map_err(|e| match crate::places::user_profile_hint(&path) {
        Some(hint) => anyhow::anyhow!("{e} ({hint})"),
        None => e.into(),
    })
}

/// Entry point used by `src/main.rs`.
pub fn main() -> ExitCode {
    use clap::{CommandFactory, FromArgMatches};
    // The console's keys, from the same tables the screen uses.
    let command = Cli::command()
        .mut_subcommand("fly", |c| {
            c.after_long_help(format!(
                "Keys in the console:\n{}",
                crate::ui::keys::help_text(crate::ui::keys::LIVE_KEYS)
            ))
        })
        .mut_subcommand("review", |c| {
            c.after_long_help(format!(
                "Keys on the review screen:\n{}",
                crate::ui::keys::help_text(crate::ui::keys::REVIEW_KEYS)
            ))
        });
    let cli = match Cli::from_arg_matches(&command.get_matches()) {
        Ok(cli) => cli,
        Err(e) => e.exit(),
    };
    // No subcommand: the demo — the default profile, flown by the autopilot in the console.
    let command = cli.command.unwrap_or(Command::Fly(FlyArgs {
        auto: true,
        ..FlyArgs::default()
    }));
    match run(command) {
        Ok(code) => code,
        Err(e) => {
            // Not eprintln!: it panics when the terminal is gone (hung up).
            crate::mission::exits::say(&format!("cfswarm: {e:#}"));
            ExitCode::FAILURE
        }
    }
}

fn run(command: Command) -> anyhow::Result<ExitCode> {
    match command {
        Command::Check { profiles, connect } => Ok(check(&profiles, connect)),
        Command::Keys { keys } => {
            let tables = crate::ui::keymap::resolve(keys.as_deref())?;
            out(&match tables.source {
                Some(p) => format!("key map: {}", p.display()),
                None => "key map: built in (no keys.toml found)".to_string(),
            });
            out(&format!(
                "\nlive flight:\n{}",
                crate::ui::keys::help_text(tables.live)
            ));
            out(&format!(
                "\nreview:\n{}",
                crate::ui::keys::help_text(tables.review)
            ));
            Ok(ExitCode::SUCCESS)
        }
        Command::Completions { shell } => {
            use clap::CommandFactory;
            let mut buf = Vec::new();
            clap_complete::generate(shell, &mut Cli::command(), "cfswarm", &mut buf);
            out(String::from_utf8_lossy(&buf).trim_end());
            Ok(ExitCode::SUCCESS)
        }
        Command::Man => {
            use clap::CommandFactory;
            let mut buf = Vec::new();
            clap_mangen::Man::new(Cli::command()).render(&mut buf)?;
            out(String::from_utf8_lossy(&buf).trim_end());
            Ok(ExitCode::SUCCESS)
        }
        Command::Soak(a) => soak(&a),
        Command::Model {
            profile,
            period_s,
            json,
        } => {
            let p = load_profile(profile.as_deref())?;
            if !(period_s.is_finite() && (0.001..=1.0).contains(&period_s)) {
                anyhow::bail!("--period-s {period_s}: expected 0.001 ..= 1.0 s");
            }
            let report = crate::model::report(&p.vehicle, &p.firmware, &p.lqr, period_s)?;
            if json {
                out(&serde_json::to_string_pretty(&report)?);
            } else {
                out(&report.to_string());
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Review(a) => {
            crate::ui::keymap::install(crate::ui::keymap::resolve(a.keys.as_deref())?);
            review(a)
        }
        Command::Fly(args) => {
            // Headless flights read no keys: only a map asked for by name must be valid.
            if args.keys.is_some() || !(args.headless || args.fast) {
                crate::ui::keymap::install(crate::ui::keymap::resolve(args.keys.as_deref())?);
            }
            fly(args)
        }
        Command::Sim(args) => serve_sim(args),
        Command::Agent(args) => agent(args),
        Command::Watch(a) => {
            for e in &a.connect {
                crate::net::check_reachable(e, std::time::Duration::from_secs(3))?;
            }
            crate::net::watch::run(&crate::net::watch::WatchOptions {
                target: a.flight,
                endpoints: crate::net::Endpoints {
                    listen: Vec::new(),
                    connect: a.connect,
                    multicast_scouting: false,
                    credentials: a
                        .credentials
                        .map(|file| crate::net::Credentials { file, user: a.user }),
                },
                first_wait: std::time::Duration::from_secs_f64(a.wait_s.max(0.0)),
                summary: a.summary,
                json: a.json,
                frame_rate_hz: a.fps,
            })?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Ladder(args) => ladder(args),
        Command::Plan(args) => plan(args),
    }
}

fn review(a: ReviewArgs) -> anyhow::Result<ExitCode> {
    crate::ui::review::run_command(&crate::ui::review::ReviewRequest {
        file: a.file,
        summary: a.summary,
        json: a.json,
        csv: a.csv,
        frame_rate_hz: a.fps,
    })
}

fn plan(args: PlanArgs) -> anyhow::Result<ExitCode> {
    use crate::plan::{OfflineOptions, Scenario, run_offline};

    let scenario = match (&args.scenario, &args.generate) {
        (_, Some(spec)) => Scenario::generated(spec, args.delta)?,
        (Some(path), None) => Scenario::load(path)?,
        (None, None) => anyhow::bail!("give a scenario file or --generate SPEC"),
    };
    if args.horizon == Some(0) {
        anyhow::bail!("--horizon 0: expected at least one step");
    }
    if args.mpc == Some(0) {
        anyhow::bail!("--mpc 0: expected at least one period");
    }
    let options = OfflineOptions {
        solver: args
            .solver
            .as_deref()
            .map(str::parse::<crate::plan::SolverKind>)
            .transpose()
            .map_err(anyhow::Error::msg)?,
        horizon: args.horizon,
        mpc_steps: args.mpc,
    };
    let report = run_offline(&scenario, &options)?;
    if args.json {
        out(&serde_json::to_string_pretty(&report)?);
    } else {
        out(&report.to_string());
    }
    Ok(ExitCode::SUCCESS)
}

fn fly(args: FlyArgs) -> anyhow::Result<ExitCode> {
    use crate::mission::runner::MissionOptions;
    use std::io::IsTerminal;

    let profile = load_profile(args.profile.profile.as_deref())?;
    let mut opts = MissionOptions::from_profile(&profile);
    if let Some(m) = &args.mode {
        opts.mode = if m == "offboard" {
            crate::profile::FlightMode::Offboard
        } else {
            crate::profile::FlightMode::Onboard
        };
    }
    if let Some(s) = &args.solver {
        opts.solver = s.parse().map_err(anyhow::Error::msg)?;
    }
    opts.record_dir = crate::places::log_dir(args.log_dir.as_deref(), &profile.record.dir);
    if args.no_record {
        opts.record = false;
    }
    if let Some(addr) = &args.foxglove {
        opts.foxglove = Some(crate::record::foxglove_ws::parse_addr(addr)?);
    }
    if args.fast && !profile.drones.iter().all(|d| d.uri.is_sim()) {
        anyhow::bail!(
            "--fast flies on simulated time, which only virtual drones (sim://) can follow; \
             {} has real links",
            profile.name
        );
    }
    let mut headless = args.headless || args.fast;
    if !headless && !std::io::stdout().is_terminal() {
        eprintln!("cfswarm: stdout is not a terminal; flying headless (use --headless to say so)");
        headless = true;
    }
    opts.virtual_time = args.fast;
    let mut ticket = None;
    let agents = &profile.agents;
    let zenoh = match args.agents.as_deref() {
        Some(a) => a == "zenoh",
        None => agents.mode == crate::profile::AgentsMode::Zenoh,
    };
    if zenoh {
        if args.fast {
            anyhow::bail!("--agents zenoh flies in real time: the agents keep the wall clock");
        }
        let path = args
            .ticket
            .clone()
            .unwrap_or_else(|| crate::net::default_ticket(&opts.record_dir, &profile.name));
        let net = crate::net::setup::console(
            &profile,
            crate::net::Endpoints {
                listen: pick(&args.zenoh_listen, &agents.listen),
                connect: pick(&args.zenoh_connect, &agents.connect),
                multicast_scouting: agents.multicast_scouting,
                credentials: agents
                    .credentials_file
                    .clone()
                    .map(|file| crate::net::Credentials {
                        file,
                        user: crate::net::CONSOLE_USER.into(),
                    }),
            },
            path,
            std::time::Duration::from_secs_f64(
                args.agents_wait_s.unwrap_or(agents.wait_s).max(0.0),
            ),
            &mut |line: &str| crate::mission::exits::say(line),
        )?;
        opts.solver = crate::plan::SolverKind::Corridors;
        opts.remote = Some(net.hookup);
        ticket = Some(net.ticket);
    }
    let _ticket = TicketGuard(ticket);
    opts.inject = crate::mission::inject::InjectedFault::from_env().map_err(anyhow::Error::msg)?;
    opts.run_kind = if headless {
        "headless".into()
    } else {
        "fly".into()
    };
    let runtime = if args.fast {
        tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .start_paused(true)
            .build()?
    } else {
        tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()?
    };
    // Signals, a lost terminal and panics anywhere land the fleet (mission::exits).
    let exits = crate::mission::exits::ExitWatch::install();
    let listener = exits.clone();
    if headless {
        let outcome = runtime.block_on(async move {
            tokio::spawn(listener.listen());
            crate::mission::headless::fly_watched(profile, opts, true, None, Some(exits)).await
        });
        Ok(if outcome.failures.is_empty() {
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        })
    } else {
        let code = runtime.block_on(async move {
            tokio::spawn(listener.listen());
            crate::mission::console::fly(profile, opts, args.auto, Some(exits)).await
        });
        // Dropping the runtime would wait for every blocking thread: a screen thread stuck
        // on a dead terminal must not keep the process alive after the flight ended.
        runtime.shutdown_timeout(std::time::Duration::from_secs(1));
        code
    }
}

/// Removes the flight's ticket when the flight ends.
struct TicketGuard(Option<PathBuf>);

impl Drop for TicketGuard {
    fn drop(&mut self) {
        if let Some(p) = &self.0 {
            let _ = std::fs::remove_file(p);
        }
    }
}

/// The flag's values if any were given, else the profile's.
fn pick(flag: &[String], profile: &[String]) -> Vec<String> {
    if flag.is_empty() {
        profile.to_vec()
    } else {
        flag.to_vec()
    }
}

fn agent(args: AgentArgs) -> anyhow::Result<ExitCode> {
    let profile = load_profile(args.profile.profile.as_deref())?;
    for d in &args.drones {
        if profile.drone_index(d).is_none() {
            anyhow::bail!(
                "--drones: {d} is not a drone of {} ({})",
                profile.name,
                profile
                    .drones
                    .iter()
                    .map(|d| d.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    let (mpc, model) = crate::net::setup::planning(&profile)?;
    let log_dir = crate::places::log_dir(args.log_dir.as_deref(), &profile.record.dir);
    let name = args
        .name
        .unwrap_or_else(|| format!("agent-{}", std::process::id()));
    let credentials = profile
        .agents
        .credentials_file
        .clone()
        .map(|file| crate::net::Credentials {
            file,
            user: name.clone(),
        });
    let opts = crate::net::agent::AgentOptions {
        name,
        drones: args.drones,
        ticket: args
            .ticket
            .unwrap_or_else(|| crate::net::default_ticket(&log_dir, &profile.name)),
        ticket_wait: std::time::Duration::from_secs_f64(args.wait_s.max(0.0)),
        endpoints: crate::net::Endpoints {
            listen: args.listen,
            connect: pick(&args.connect, &profile.agents.connect),
            multicast_scouting: profile.agents.multicast_scouting,
            credentials,
        },
        intent_share: 0.4,
        report_every: args.report_every,
    };
    crate::net::agent::run(&opts, &mpc, &model, &mut |line: &str| {
        crate::mission::exits::say(line)
    })?;
    Ok(ExitCode::SUCCESS)
}

fn ladder(args: LadderArgs) -> anyhow::Result<ExitCode> {
    use crate::mission::ladder::{self, LadderOptions};
    use crate::profile::LadderMode;

    let mut profile = match args.profile.as_deref() {
        Some(p) => load_named(p)?,
        None => Profile::embedded_ladder()?,
    };
    if let Some(m) = &args.mode {
        profile.ladder.mode = match m.as_str() {
            "onboard" => LadderMode::Onboard,
            "both" => LadderMode::Both,
            _ => LadderMode::Offboard,
        };
    }
    if args.no_integral {
        profile.lqr.integral = false;
    }
    let drone = profile
        .ladder
        .drone
        .as_ref()
        .and_then(|n| profile.drone_index(n))
        .unwrap_or(0);
    if args.fast && !profile.drones[drone].uri.is_sim() {
        anyhow::bail!(
            "--fast flies on simulated time, which only a virtual drone (sim://) can follow"
        );
    }
    let opts = LadderOptions {
        virtual_time: args.fast,
        record: profile.record.enabled && !args.no_record,
        record_dir: crate::places::log_dir(args.log_dir.as_deref(), &profile.record.dir),
        foxglove: match &args.foxglove {
            Some(a) => Some(crate::record::foxglove_ws::parse_addr(a)?),
            None => profile
                .record
                .foxglove
                .as_deref()
                .and_then(|a| crate::record::foxglove_ws::parse_addr(a).ok()),
        },
        print: !args.json,
        exits: Some(crate::mission::exits::ExitWatch::install()),
        toc_cache: crate::link::DiskTocCache::from_env(),
    };
    let runtime = if args.fast {
        tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .start_paused(true)
            .build()?
    } else {
        tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()?
    };
    let listener = opts.exits.clone();
    let reports = runtime.block_on(async {
        if let Some(l) = listener {
            tokio::spawn(l.listen());
        }
        ladder::run(&profile, &opts).await
    });
    let failed = reports.iter().any(|r| !r.failures.is_empty());
    if args.json {
        out(&serde_json::to_string_pretty(&reports)?);
    } else {
        for r in &reports {
            out("");
            out(&r.to_string());
            if !r.trace.is_empty() {
                let title = format!(
                    " {} ladder, {}: reference / model / measured ",
                    r.drone, r.mode
                );
                out(&crate::ui::ladder_chart::render(&r.trace, &title, 100, 24));
            }
        }
    }
    Ok(if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}

fn serve_sim(args: SimArgs) -> anyhow::Result<ExitCode> {
    use crate::sim::VirtualParams;

    if args.count == 0 || args.count > 64 {
        anyhow::bail!("--count {}: expected 1 ..= 64 drones", args.count);
    }
    let profile = load_profile(args.profile.as_deref())?;
    let params: Vec<VirtualParams> = (0..args.count)
        .map(|i| {
            let (name, start, yaw, faults) = match profile.drones.get(i) {
                Some(d) => (
                    d.name.clone(),
                    d.start_m,
                    d.start_yaw_rad,
                    d.faults
                        .clone()
                        .unwrap_or_else(|| profile.sim.default_faults.clone()),
                ),
                // More drones than the profile names: a row along y, 0.5 m apart.
                None => (
                    format!("cf{}", i + 1),
                    [0.0, 0.5 * i as f64, 0.0],
                    0.0,
                    profile.sim.default_faults.clone(),
                ),
            };
            VirtualParams {
                name,
                vehicle: profile.vehicle.clone(),
                gains: profile.firmware.clone(),
                sim: profile.sim.clone(),
                faults,
                start_position_m: start,
                start_yaw_rad: yaw,
                deck: profile.drones.get(i).map_or(Default::default(), |d| {
                    crate::mission::positioning::sim_deck(d.positioning)
                }),
            }
        })
        .collect();
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    runtime.block_on(async {
        let server =
            crate::link::server::SimServer::start(&args.host, args.base_port, params).await?;
        for (h, addr) in &server.drones {
            let t = h.truth_now();
            println!(
                "{}: udp://{addr}  start ({:.2}, {:.2}) m",
                h.name(),
                t.position_m[0],
                t.position_m[1]
            );
        }
        println!(
            "serving {} virtual Crazyflie(s); Ctrl-C to stop",
            server.drones.len()
        );
        tokio::signal::ctrl_c().await?;
        server.shutdown();
        println!("stopped");
        Ok::<_, anyhow::Error>(ExitCode::SUCCESS)
    })
}

/// Print a report to stdout; a closed pipe (`cfswarm model | head`) is not an error.
fn out(text: &str) {
    use std::io::Write;
    let mut stdout = std::io::stdout().lock();
    let _ = writeln!(stdout, "{text}").and_then(|_| stdout.flush());
}

fn soak(a: &SoakArgs) -> anyhow::Result<ExitCode> {
    use crate::mission::soak::{self, SoakLink, SoakSummary};
    let link = if a.udp { SoakLink::Udp } else { SoakLink::Sim };
    let faults = if a.udp {
        "UDP, 5 % datagram loss each way"
    } else {
        "virtual radio, 20 % loss each way, 30 ms latency + 10 ms jitter"
    };
    out(&format!(
        "fault soak: {} seeds from {}, {faults}",
        a.seeds, a.first_seed
    ));
    let mut runs = Vec::new();
    for seed in a.first_seed..a.first_seed + a.seeds {
        let r = soak::run_seed(seed, link)?;
        out(&r.line());
        runs.push(r);
    }
    let summary = SoakSummary::of(&runs);
    out(&summary.text());
    Ok(if summary.passed == summary.runs {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// `check --connect`: connect to every drone of `profile` and print its checks; false when
/// one cannot connect or would be refused.
fn check_connect(profile: &crate::profile::Profile) -> bool {
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
    {
        Ok(r) => r,
        Err(e) => {
            crate::mission::exits::say(&format!("cfswarm: cannot start the runtime: {e}"));
            return false;
        }
    };
    let checks = runtime.block_on(async {
        let sim = crate::mission::simfleet::SimFleet::boot(profile);
        let env = if sim.is_empty() {
            crate::link::LinkEnv::default()
        } else {
            crate::link::LinkEnv::with_sim(sim.opener())
        };
        let checks = crate::mission::preflight::check_fleet(profile, &env).await;
        sim.shutdown();
        checks
    });
    runtime.shutdown_timeout(std::time::Duration::from_secs(1));
    let mut ok = true;
    for c in &checks {
        ok &= c.passed();
        match &c.result {
            Ok(r) => {
                out(&format!("  {} ({}): {}", c.name, c.uri, r.summary));
                for (_, line) in r.lines().iter().skip(1) {
                    out(&format!("    {line}"));
                }
            }
            Err(e) => out(&format!("  {} ({}): cannot connect: {e}", c.name, c.uri)),
        }
    }
    let passed = checks.iter().filter(|c| c.passed()).count();
    out(&format!(
        "  connect-time checks: {passed}/{} drone{} may fly",
        checks.len(),
        if checks.len() == 1 { "" } else { "s" }
    ));
    ok
}

fn check(paths: &[PathBuf], connect: bool) -> ExitCode {
    let mut ok = true;
    for path in paths {
        match load_named(path) {
            Ok(p) => {
                println!(
                    "{}: ok — profile `{}`, {} drone{}, {} formation{}, mode {}",
                    crate::places::resolve_profile(path).display(),
                    p.name,
                    p.drones.len(),
                    if p.drones.len() == 1 { "" } else { "s" },
                    p.formations.len(),
                    if p.formations.len() == 1 { "" } else { "s" },
                    p.mode
                );
                if !p.shelved.is_empty() {
                    println!(
                        "  on the shelf (enabled = false, not flown): {}",
                        p.shelved.join(", ")
                    );
                }
                let mut fitted = p.clone();
                let fit = crate::link::budget::fit(&mut fitted);
                for (fits, line) in fit.lines() {
                    let tag = if fits { "radio" } else { "radio WARNING" };
                    println!("  {tag}: {line}");
                }
                if fit.flown_period_ms != fit.asked_period_ms {
                    println!(
                        "  the console will fly telemetry at {} ms instead of {} ms",
                        fit.flown_period_ms, fit.asked_period_ms
                    );
                }
                // Both modes: the mode can be switched on the floor (and by --mode).
                for mode in [
                    crate::profile::FlightMode::Onboard,
                    crate::profile::FlightMode::Offboard,
                ] {
                    if let Err(why) = crate::link::budget::mode_fits(&fitted, mode) {
                        println!("  radio WARNING: no {mode} take-off: {why}");
                    }
                }
                if connect {
                    ok &= check_connect(&p);
                }
            }
            Err(e) => {
                eprintln!("{e}");
                ok = false;
            }
        }
    }
    if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}
