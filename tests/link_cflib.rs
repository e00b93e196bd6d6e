//! Bitcraze's own Python cflib (`pip install cflib`, ≥ 0.1.32 for its UDP driver) against a
//! spawned `cfswarm sim`: `tests/python/cflib_sim.py` scans for the drone, connects with
//! `SyncCrazyflie`, reads every parameter as cflib does at connect, reads and writes
//! parameters and streams `stateEstimate` through `SyncLogger`. Real time, separate
//! processes. Fails saying what to install when Python or cflib is missing.
//!
//! The `example_*` tests run `tests/python/cflib_examples.py`: the pip packages of cflib ship
//! no examples and Bitcraze's files may not be committed here, so that script is our own,
//! making the same cflib API calls as Bitcraze's examples (motion commander, high-level
//! commander with trajectory upload, swarm, logging, parameters, persistent parameters) and
//! grounded link system tests (`sys_test/single_cf_grounded`: echo latency/bandwidth bursts,
//! power switch), plus the names cfclient's tabs and cflib's examples read — each checked
//! against what the drones did.

mod link_support;

use std::process::Command;
use std::time::Duration;

use link_support::{CFLIB_SCAN_PORTS, SimProcess, TEST_PORTS, repo_path, run_bounded, temp_dir};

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

/// Run one scenario of `cflib_examples.py` against `drones` fresh virtual Crazyflies (all
/// given to the script) and return its figures.
fn example(scenario: &str, drones: u16) -> serde_json::Value {
    require_cflib();
    let server = SimProcess::start(drones, None, TEST_PORTS);
    let uris: Vec<String> = (0..drones as usize).map(|i| server.uri(i)).collect();
    let dir = temp_dir(&format!("cflib-{scenario}"));
    let run = run_bounded(
        Command::new("python3")
            .arg(repo_path("tests/python/cflib_examples.py"))
            .arg(scenario)
            .args(&uris)
            .current_dir(&dir),
        SCRIPT_LIMIT,
    );
    let (out, err) = (run.stdout, run.stderr);
    println!("{out}");
    let status = run
        .status
        .unwrap_or_else(|| panic!("{scenario} hung:\n{out}\n{err}"));
    match status.code() {
        Some(0) => {}
        Some(3) => panic!("{}", err.trim()),
        _ => panic!("cflib {scenario} against cfswarm sim failed ({status}):\n{out}\n{err}"),
    }
    let mut server = server;
    assert!(server.is_running(), "cfswarm sim survived {scenario}");
    out.lines()
        .find_map(|l| l.strip_prefix("figures: "))
        .and_then(|j| serde_json::from_str(j).ok())
        .expect("a figures line")
}

#[test]
fn example_names_cfclient_and_cflib_use_are_served_and_a_gain_sticks() {
    let f = example("names", 1);
    assert!(f["params"].as_u64().expect("count") > 300, "{f}");
    assert!(f["logs"].as_u64().expect("count") > 300, "{f}");
    assert_eq!(f["roll_kp_after_reconnect"], 215.5);
}

#[test]
fn example_parameters_and_persistent_parameters() {
    let f = example("params", 1);
    assert_eq!(f["unread"], 0);
    assert_eq!(f["cpu_flash"], "1024");
    let f = example("persistent", 1);
    assert!(f["persistent"].as_u64().expect("count") > 50, "{f}");
    assert_eq!(f["stored_after_reconnect"], 10);
}

#[test]
fn example_logging_async_and_sync() {
    let f = example("logging", 1);
    assert!(f["sync_rate_hz"].as_f64().expect("rate") > 60.0, "{f}");
}

#[test]
fn example_motion_commander_flies() {
    let f = example("motion", 1);
    let z = f["max_z"].as_f64().expect("z");
    assert!(z > 0.3 && z < 0.6, "{f}");
}

#[test]
fn example_high_level_trajectory_upload_flies_the_polynomials() {
    let f = example("trajectory", 1);
    for (k, lo, hi) in [
        ("max_x", 0.45, 0.75),
        ("max_y", 0.45, 0.75),
        ("max_z", 0.6, 0.8),
    ] {
        let v = f[k].as_f64().expect(k);
        assert!(v > lo && v < hi, "{k} = {v}: {f}");
    }
}

#[test]
fn example_swarm_of_three_takes_off_moves_and_lands() {
    let f = example("swarm", 3);
    assert_eq!(f["drones"], 3);
}

#[test]
fn grounded_link_tests_pass_over_udp() {
    let f = example("link", 1);
    println!(
        "echo bursts of 1000: {} / {} packets/s (4 / 28 B)",
        f["bandwidth_pps_s4"], f["bandwidth_pps_s28"]
    );
    assert!(f["bandwidth_pps_s4"].as_f64().expect("bw") > 450.0, "{f}");
}
