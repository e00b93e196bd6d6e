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
/// Without a subcommand, `cfswarm` flies the embedded default profile (three virtual drones).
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
    /// Serve virtual Crazyflies over UDP (one port each) for cflib, cfclient or another cfswarm.
    Sim(SimArgs),
    /// Validate profiles without flying; exits non-zero and names file, key and reason on error.
    Check {
        /// Profile files to check.
        #[arg(required = true)]
        profiles: Vec<PathBuf>,
    },
}

/// Which profile a command uses.
#[derive(Debug, Args, Clone)]
pub struct ProfileArg {
    /// Profile file (TOML). Default: the embedded `profiles/sim-3.toml` (three virtual drones).
    pub profile: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct FlyArgs {
    #[command(flatten)]
    pub profile: ProfileArg,
    /// Fly the profile's mission script (take off, formations, land) with no screen; print
    /// progress and a summary; exit non-zero if separation was lost or a drone failed.
    #[arg(long)]
    pub headless: bool,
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

/// Load the profile named on the command line, or the embedded default.
pub fn load_profile(path: Option<&Path>) -> Result<Profile, profile::ProfileError> {
    match path {
        Some(p) => profile::load_file(p),
        None => Profile::embedded_default(),
    }
}

/// Entry point used by `src/main.rs`.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let command = cli.command.unwrap_or(Command::Fly(FlyArgs {
        profile: ProfileArg { profile: None },
        headless: false,
    }));
    match run(command) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("cfswarm: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(command: Command) -> anyhow::Result<ExitCode> {
    match command {
        Command::Check { profiles } => Ok(check(&profiles)),
        Command::Fly(_) | Command::Sim(_) => {
            anyhow::bail!("this command is not built yet in this version")
        }
    }
}

fn check(paths: &[PathBuf]) -> ExitCode {
    let mut ok = true;
    for path in paths {
        match profile::load_file(path) {
            Ok(p) => println!(
                "{}: ok — profile `{}`, {} drone{}, {} formation{}, mode {}",
                path.display(),
                p.name,
                p.drones.len(),
                if p.drones.len() == 1 { "" } else { "s" },
                p.formations.len(),
                if p.formations.len() == 1 { "" } else { "s" },
                p.mode
            ),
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
