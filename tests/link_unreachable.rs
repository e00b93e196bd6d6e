//! One drone out of three cannot be reached: it is reported by name with a reason naming its
//! link, the other two connect and fly their formations, and the flight counts as failed.
//! Three ways to be unreachable: a `udp://` port with nothing listening (ICMP "port
//! unreachable" fails it at once), a `udp://` peer that is there but never answers (only
//! `flight.connect_timeout_s` ends it), and a virtual drone whose link is cut from boot (the
//! radio-style link gives up after 1 s without acknowledgements). The others never wait
//! longer than the failing drone takes. Headless, via the library, on virtual time
//! (`tests/common`).

mod common;
mod link_support;

use cfswarm::mission::headless::HeadlessOutcome;
use cfswarm::mission::runner::MissionOptions;
use cfswarm::profile;

/// `flight.connect_timeout_s` in the test profiles, s.
const CONNECT_TIMEOUT_S: f64 = 3.0;

/// sim-3 with a short connect timeout and cf3's `uri = "sim://cf3"` line replaced by `cf3`.
fn sim3_with_cf3(cf3: &str, tag: &str) -> profile::Profile {
    let text = std::fs::read_to_string(common::profile_path("profiles/sim-3.toml")).expect("sim-3");
    let line = "uri = \"sim://cf3\"";
    assert_eq!(text.matches(line).count(), 1);
    let text = text.replace(line, cf3).replace(
        "[flight]\n",
        &format!("[flight]\nconnect_timeout_s = {CONNECT_TIMEOUT_S}\n"),
    );
    let dir = common::temp_dir(tag);
    let path = dir.join("profile.toml");
    std::fs::write(&path, text).expect("write profile");
    profile::load_file(&path).unwrap_or_else(|e| panic!("test profile: {e}"))
}

/// Fly `profile` on virtual time; returns the outcome, the time each of cf1 and cf2 first
/// left the floor (s) and cf3's highest true z if it is a virtual drone.
fn fly(profile: profile::Profile, tag: &str) -> (HeadlessOutcome, [f64; 2], Option<f64>) {
    let mut opts = MissionOptions::from_profile(&profile);
    opts.record = true;
    opts.record_dir = common::temp_dir(tag);
    let (out, truth) = common::fly_virtual(profile, opts);
    let mut lift = [f64::INFINITY; 2];
    let mut cf3_top: Option<f64> = None;
    for (t, states) in &truth.samples {
        for s in states {
            match s.name.as_str() {
                "cf1" | "cf2" => {
                    let k = usize::from(s.name == "cf2");
                    if s.position_m[2] > 0.02 && lift[k].is_infinite() {
                        lift[k] = *t;
                    }
                }
                "cf3" => cf3_top = Some(cf3_top.unwrap_or(0.0).max(s.position_m[2])),
                _ => {}
            }
        }
    }
    (out, lift, cf3_top)
}

/// cf3 failed with `reason_has`, the flight failed, cf1 and cf2 reached every formation
/// target; returns the time of cf3's failure event, s.
fn check_cf3_failed_others_flew(out: &HeadlessOutcome, reason_has: &[&str]) -> f64 {
    let report = &out.report;
    assert_eq!(report.failed.len(), 1, "{:?}", report.failed);
    let (name, reason) = &report.failed[0];
    assert_eq!(name, "cf3");
    for s in reason_has {
        assert!(reason.contains(s), "reason `{reason}` names `{s}`");
    }
    assert!(
        out.failures.iter().any(|f| f.starts_with("cf3 failed: ")),
        "the outcome counts as failed: {:?}",
        out.failures
    );
    assert!(report.all_down, "every drone that flew is down");

    for d in report.summary.drones.iter().filter(|d| d.name != "cf3") {
        let goals: Vec<_> = d
            .segments
            .iter()
            .filter(|s| s.source == "formation")
            .collect();
        assert_eq!(goals.len(), 2, "{}: {goals:?}", d.name);
        for s in goals {
            let e = s.final_error_m.expect("samples in the segment");
            assert!(e <= 0.05, "{} missed {:?} by {e:.3} m", d.name, s.target_m);
        }
    }
    let cf3 = report.summary.drones.iter().find(|d| d.name == "cf3");
    assert!(
        cf3.is_none_or(|d| d.state_samples == 0),
        "no telemetry from cf3"
    );
    // The failure is an error event naming the drone.
    let err = report
        .summary
        .errors
        .iter()
        .find(|e| e.message.contains("cf3") && e.message.contains("failed"))
        .unwrap_or_else(|| panic!("an error event for cf3: {:?}", report.summary.errors));
    println!("cf3 failure event at {:.3} s: {}", err.t_s, err.message);
    err.t_s
}

#[test]
fn a_udp_drone_with_nothing_listening_fails_fast_and_the_others_fly() {
    let port = link_support::closed_port();
    let uri = format!("udp://127.0.0.1:{port}");
    let profile = sim3_with_cf3(&format!("uri = \"{uri}\""), "unreachable-udp");
    let (out, lift, _) = fly(profile, "unreachable-udp-log");
    let t_fail = check_cf3_failed_others_flew(&out, &[&uri, "nothing is listening"]);
    println!(
        "cf1, cf2 left the floor at {:.2} s, {:.2} s",
        lift[0], lift[1]
    );
    assert!(
        t_fail < 0.5,
        "port unreachable fails at once, not by the timeout: {t_fail:.3} s"
    );
    // Nobody waited for cf3's connect timeout.
    for t in lift {
        assert!(t < CONNECT_TIMEOUT_S, "took off at {t:.2} s");
    }
}

/// The others take off once cf3 has failed and they are ready themselves (connected, their
/// pre-flight checks done: the `connected on` events of the recording), not later than a
/// take-off command's worth after the later of the two: nobody waits for cf3 any longer.
fn check_others_waited_no_longer_than(out: &HeadlessOutcome, t_fail: f64, lift: [f64; 2]) {
    let path = match &out.report.recording {
        Some(Ok(r)) => r.path.clone(),
        other => panic!(
            "a recording: {:?}",
            other.as_ref().map(|r| r.as_ref().err())
        ),
    };
    let log = cfswarm::record::open(&path).expect("the recording");
    let ready_s = log
        .events()
        .iter()
        .filter(|e| e.message.contains("connected on sim://"))
        .map(|e| e.t_ns as f64 * 1e-9)
        .fold(0.0_f64, f64::max);
    assert!(ready_s > 0.0, "cf1 and cf2 connected");
    let start = t_fail.max(ready_s);
    println!(
        "cf1, cf2 ready at {ready_s:.2} s, left the floor at {:.2} s, {:.2} s",
        lift[0], lift[1]
    );
    for t in lift {
        assert!(
            // A take-off command's worth, plus one resend round of the connect retry layer
            // (200 ms, `link/retry.rs`).
            t >= t_fail && t < start + 1.2,
            "took off at {t:.2} s, cf3 failed at {t_fail:.2} s, the others ready at {ready_s:.2} s"
        );
    }
}

#[test]
fn a_silent_udp_peer_fails_by_the_connect_timeout_and_the_others_fly() {
    // Bound but never answering: no ICMP, no replies, only the connect timeout can end it.
    let silent = std::net::UdpSocket::bind("127.0.0.1:0").expect("bind");
    let port = silent.local_addr().expect("addr").port();
    let uri = format!("udp://127.0.0.1:{port}");
    let profile = sim3_with_cf3(&format!("uri = \"{uri}\""), "unreachable-silent");
    let (out, lift, _) = fly(profile, "unreachable-silent-log");
    let t_fail = check_cf3_failed_others_flew(
        &out,
        &[
            &uri,
            &format!("no answer within {CONNECT_TIMEOUT_S:.1} s"),
            "protocol version",
        ],
    );
    assert!(
        (t_fail - CONNECT_TIMEOUT_S).abs() < 0.1,
        "fails by flight.connect_timeout_s: {t_fail:.3} s"
    );
    check_others_waited_no_longer_than(&out, t_fail, lift);
    let mut buf = [0u8; 64];
    silent.set_nonblocking(true).expect("nonblocking");
    let n = silent
        .recv(&mut buf)
        .expect("the lib asked for the protocol version");
    assert_eq!(
        &buf[..n],
        &[0xD1, 0x00],
        "platform port, version channel, command 0"
    );
}

#[test]
fn a_virtual_drone_cut_from_boot_fails_by_the_radio_timeout_and_the_others_fly() {
    // `sim://` behaves like a Crazyradio link: no acknowledgement for 1 s ends the link
    // ("Connection timeout"), which is before the connect timeout.
    let profile = sim3_with_cf3(
        "uri = \"sim://cf3\"\nfaults = { cut_at_s = 0.0 }",
        "unreachable-cut",
    );
    let (out, lift, cf3_top) = fly(profile, "unreachable-cut-log");
    let t_fail = check_cf3_failed_others_flew(&out, &["sim://cf3", "Connection timeout"]);
    let ack_s = cfswarm::link::sim::ACK_TIMEOUT.as_secs_f64();
    assert!(
        t_fail >= ack_s && t_fail < ack_s + 0.2 && t_fail < CONNECT_TIMEOUT_S,
        "fails by the link's ack timeout ({ack_s} s): {t_fail:.3} s"
    );
    check_others_waited_no_longer_than(&out, t_fail, lift);
    assert_eq!(cf3_top, Some(0.0), "cf3 never left the floor");
}
