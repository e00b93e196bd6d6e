//! Bitcraze's own Python cflib (`pip install cflib`, ≥ 0.1.32 for its UDP driver) against a
//! spawned `cfswarm sim`: `tests/python/cflib_sim.py` scans for the drone, connects with
//! `SyncCrazyflie`, reads every parameter as cflib does at connect, reads and writes
//! parameters and streams `stateEstimate` through `SyncLogger`. Real time, separate
//! processes. Fails saying what to install when Python or cflib is missing.

mod link_support;

use std::process::Command;
use std::time::Duration;

use link_support::{CFLIB_SCAN_PORTS, SimProcess, repo_path, run_bounded};

/// The script bounds itself at 60 s; this is the backstop.
const SCRIPT_LIMIT: Duration = Duration::from_secs(90);

fn require_cflib() {
    let probe = Command::new("python3")
        .args([
            "-c",
            "import cflib.crtp, importlib.metadata as m; print(m.version('cflib'))",
        ])
        .output();
    match probe {
        Err(e) => panic!("cannot run python3 ({e}): install Python 3, then `pip install cflib`"),
        Ok(out) if !out.status.success() => panic!(
            "Bitcraze's cflib is not importable: `pip install cflib` (≥ 0.1.32, for udp://)\n{}",
            String::from_utf8_lossy(&out.stderr)
        ),
        Ok(out) => println!("cflib {}", String::from_utf8_lossy(&out.stdout).trim()),
    }
}

#[test]
fn cflib_scans_connects_reads_writes_and_logs_against_cfswarm_sim() {
    require_cflib();
    // cflib's scan only probes 19850..19859, so the drone must be served in that range.
    let server = SimProcess::start(1, None, CFLIB_SCAN_PORTS);
    let uri = server.uri(0);
    let script = repo_path("tests/python/cflib_sim.py");
    let run = run_bounded(
        Command::new("python3")
            .arg(&script)
            .arg(&uri)
            .arg("--scan")
            // The scan looks on 127.0.0.1 unless told otherwise.
            .env_remove("SCAN_ADDRESS"),
        SCRIPT_LIMIT,
    );
    let (out, err) = (run.stdout, run.stderr);
    println!("{out}");
    let status = run
        .status
        .unwrap_or_else(|| panic!("cflib script hung:\n{out}\n{err}"));
    match status.code() {
        Some(0) => {}
        Some(3) => panic!("{}", err.trim()),
        _ => panic!("cflib against cfswarm sim failed ({status}):\n{out}\n{err}"),
    }
    let figures: serde_json::Value = out
        .lines()
        .find_map(|l| l.strip_prefix("figures: "))
        .and_then(|j| serde_json::from_str(j).ok())
        .expect("a figures line");
    let found = figures["scan_found"].as_array().expect("scan list");
    assert!(
        found.iter().any(|u| u.as_str() == Some(uri.as_str())),
        "{found:?}"
    );
    assert_eq!(figures["protocol_version"], 12);
    let rate = figures["log_rate_hz"].as_f64().expect("rate");
    assert!((rate - 100.0).abs() < 10.0, "{rate} Hz");
    let connect_s = figures["connect_s"].as_f64().expect("connect time");
    let params_s = figures["all_params_s"].as_f64().expect("param time");
    println!(
        "cflib over udp: connected in {connect_s:.3} s, every param read by {params_s:.3} s, \
         stateEstimate at {rate:.1} Hz"
    );
    assert!(connect_s < 5.0 && params_s < 10.0);
    let mut server = server;
    assert!(server.is_running(), "cfswarm sim survived cflib's session");
}
