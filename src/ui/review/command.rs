//! `cfswarm review FILE.mcap`: read the recording (as far as it is valid), say on stderr what
//! a damaged file lost before anything else, then print the summary (`--summary`), the same
//! as JSON (`--json`), export every topic to CSV (`--csv DIR`, saying what was written), or —
//! with none of these and a terminal on stdout — open the review screen, with a [`Player`]
//! publishing frames at the frame rate. Without a terminal on stdout and without an output
//! flag it says so and prints the summary instead of failing to enter raw mode.
//!
//! Exit codes: 0 done; 1 for a file that is missing, empty or not MCAP, or a CSV export that
//! fails (the caller prints the error); clap's 2 for usage errors.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;
use tokio::sync::{mpsc, watch};

use crate::record::{self, FlightLog};
use crate::ui::format;

use super::driver::{drive, drive_live};
use super::player::Player;

/// What `cfswarm review` was asked to do (the CLI's arguments, without clap).
#[derive(Clone, Debug, PartialEq)]
pub struct ReviewRequest {
    pub file: PathBuf,
    pub summary: bool,
    pub json: bool,
    pub csv: Option<PathBuf>,
    /// Review screen frame rate, Hz.
    pub frame_rate_hz: f64,
}

/// Run `cfswarm review`. Errors are for files that cannot be reviewed at all and for
/// broken plumbing (CSV directory, terminal); a damaged but readable file is not an error.
pub fn run_command(req: &ReviewRequest) -> anyhow::Result<ExitCode> {
    let log = record::open(&req.file)?;
    warn_about_damage(&log);
    let mut stdout = std::io::stdout().lock();
    if let Some(dir) = &req.csv {
        let report = csv_report(&log, dir)?;
        if req.json {
            eprint!("{report}"); // keep stdout pure JSON
        } else {
            let _ = write!(stdout, "{report}");
        }
    }
    if req.json {
        let json = serde_json::to_string_pretty(&log.review()).context("encoding the review")?;
        let _ = writeln!(stdout, "{json}");
    } else if req.summary {
        let _ = writeln!(stdout, "{}", log.review());
    } else if req.csv.is_none() {
        if !stdout.is_terminal() {
            eprintln!(
                "cfswarm review: stdout is not a terminal, so no review screen; printing the \
                 summary (choose with --summary, --json or --csv DIR)"
            );
            let _ = writeln!(stdout, "{}", log.review());
        } else {
            drop(stdout);
            screen(log, req.frame_rate_hz)?;
            return Ok(ExitCode::SUCCESS);
        }
    }
    let _ = stdout.flush();
    Ok(ExitCode::SUCCESS)
}

/// Warnings about a damaged file, on stderr, with what was lost and what is left.
fn warn_about_damage(log: &FlightLog) {
    if log.warnings().is_empty() && log.is_complete() {
        return;
    }
    let path = log.path().display();
    for w in log.warnings() {
        eprintln!("warning: {path}: {w}");
    }
    let n = format::count(log.messages().len() as u64);
    match log.end_ns() {
        Some(end) if !log.is_complete() => eprintln!(
            "warning: {path}: the file is cut short: whatever was recorded after log time {} \
             is lost; reviewing the {n} messages before it",
            format::clock(end as f64 * 1e-9)
        ),
        None => eprintln!("warning: {path}: no messages could be read"),
        Some(_) => eprintln!("warning: {path}: reviewing the {n} messages that could be read"),
    }
}

/// Export every topic to CSV in `dir`; the text lists the files and their rows.
fn csv_report(log: &FlightLog, dir: &Path) -> anyhow::Result<String> {
    let files = record::export_csv(log, dir)?;
    let rows: Vec<usize> = log.topics().map(|(_, n)| n).collect();
    let total: usize = rows.iter().sum();
    let mut text = format!(
        "wrote {} CSV file{} ({} rows) to {}\n",
        files.len(),
        if files.len() == 1 { "" } else { "s" },
        format::count(total as u64),
        dir.display()
    );
    for (k, f) in files.iter().enumerate() {
        let name = f
            .file_name()
            .map(|n| n.to_string_lossy())
            .unwrap_or_default();
        let n = rows.get(k).copied().unwrap_or(0);
        text.push_str(&format!("  {name}  {} rows\n", format::count(n as u64)));
    }
    Ok(text)
}

/// The review screen: the driver task publishes frames, the console draws them and sends
/// the keys back, until `q`.
fn screen(log: FlightLog, frame_rate_hz: f64) -> anyhow::Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .context("starting the review runtime")?;
    runtime.block_on(async move {
        let player = Player::new(log);
        let (snap_tx, snap_rx) = watch::channel(player.snapshot());
        let (action_tx, action_rx) = mpsc::channel(64);
        let driver = tokio::spawn(drive(player, action_rx, snap_tx, frame_rate_hz));
        let shown = crate::ui::run_review(snap_rx, action_tx, frame_rate_hz).await;
        // The console dropped its action sender, so the driver ends.
        let _ = driver.await;
        shown
    })
}

/// The review screen over a live flight (`cfswarm watch`): `first` is what has come so far;
/// `latest` is asked every second for a newer log (`None`: nothing new).
pub fn live_screen(
    first: FlightLog,
    frame_rate_hz: f64,
    latest: impl FnMut() -> Option<FlightLog> + Send + 'static,
) -> anyhow::Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .context("starting the watch runtime")?;
    runtime.block_on(async move {
        let mut player = Player::new(first);
        let end = player.playback().end_s();
        player.seek_to(end);
        let (snap_tx, snap_rx) = watch::channel(player.snapshot());
        let (action_tx, action_rx) = mpsc::channel(64);
        let driver = tokio::spawn(drive_live(
            player,
            action_rx,
            snap_tx,
            frame_rate_hz,
            1.0,
            latest,
        ));
        let shown = crate::ui::run_review(snap_rx, action_tx, frame_rate_hz).await;
        let _ = driver.await;
        shown
    })
}
