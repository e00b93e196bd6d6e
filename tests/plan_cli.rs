//! `cfswarm plan`, the real binary: a one-shot plan of the seed's configuration 1 and a
//! receding-horizon run of configuration 2, read back from `--json` and checked against the
//! physics (separation from the trajectories themselves, inputs within u_max, targets reached);
//! a file that is not a scenario is refused with its name and the offending key.

use std::process::Command;

fn cfswarm(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_cfswarm"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run cfswarm")
}

fn report(args: &[&str]) -> serde_json::Value {
    let out = cfswarm(args);
    assert!(
        out.status.success(),
        "cfswarm {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON report")
}

fn xy(v: &serde_json::Value) -> [f64; 2] {
    [v[0].as_f64().unwrap(), v[1].as_f64().unwrap()]
}

/// Minimum pairwise distance over the agents' trajectories, recomputed from the positions.
fn min_distance(r: &serde_json::Value) -> f64 {
    let agents = r["agents"].as_array().unwrap();
    let traj: Vec<Vec<[f64; 2]>> = agents
        .iter()
        .map(|a| {
            a["positions_m"]
                .as_array()
                .unwrap()
                .iter()
                .map(xy)
                .collect()
        })
        .collect();
    let steps = traj.iter().map(Vec::len).min().unwrap();
    let mut best = f64::INFINITY;
    for k in 0..steps {
        for i in 0..traj.len() {
            for j in i + 1..traj.len() {
                let d = (traj[i][k][0] - traj[j][k][0]).hypot(traj[i][k][1] - traj[j][k][1]);
                best = best.min(d);
            }
        }
    }
    best
}

fn check_flight(r: &serde_json::Value, u_max: f64) {
    let delta = r["delta_m"].as_f64().unwrap();
    let d = min_distance(r);
    // Linearised rows hold at the solver's tolerance.
    assert!(d >= delta - 1e-3, "closest approach {d:.4} m < Δ {delta} m");
    let reported = r["min_separation"]["distance_m"].as_f64().unwrap();
    assert!((reported - d).abs() < 1e-9, "reported {reported} vs {d}");
    let agents = r["agents"].as_array().unwrap();
    for a in agents {
        for u in a["inputs"].as_array().unwrap() {
            let u = xy(u);
            assert!(
                u[0].abs() <= u_max + 1e-6 && u[1].abs() <= u_max + 1e-6,
                "{u:?}"
            );
        }
        // Agents that share a target (configuration 2) settle side by side, Δ apart.
        let shared = agents
            .iter()
            .filter(|b| b["target_m"] == a["target_m"])
            .count()
            > 1;
        let allowed = if shared { delta / 2.0 + 0.05 } else { 0.05 };
        let e = a["final_distance_m"].as_f64().unwrap();
        assert!(e < allowed, "agent ended {e:.3} m from its target");
    }
}

#[test]
fn one_shot_plan_of_configuration_1() {
    let r = report(&["plan", "profiles/scenario-seed-1.toml", "--json"]);
    assert_eq!(r["mode"], "one_shot");
    assert_eq!(r["horizon"], 100);
    assert_eq!(r["agents"].as_array().unwrap().len(), 3);
    check_flight(&r, 1.0);
}

#[test]
fn receding_horizon_run_of_configuration_2_distributed() {
    let r = report(&[
        "plan",
        "profiles/scenario-seed-2.toml",
        "--solver",
        "distributed",
        "--mpc",
        "100",
        "--json",
    ]);
    assert_eq!(r["solver"], "distributed");
    assert_eq!(r["calls"], 100);
    assert!(
        r["agent_compute_ms"].is_object(),
        "{}",
        r["agent_compute_ms"]
    );
    check_flight(&r, 1.0);
}

#[test]
fn a_profile_is_not_a_scenario() {
    let out = cfswarm(&["plan", "profiles/sim-3.toml"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("profiles/sim-3.toml") && err.contains("arena"),
        "{err}"
    );
}
