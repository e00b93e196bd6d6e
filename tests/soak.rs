//! A few seeds of the fault soak (`cfswarm soak`) on the paused clock: randomised crossing
//! missions through a virtual radio losing 20 % of the attempts each way with 30 ms latency
//! and 10 ms jitter; every drone connects, reaches every target and lands, estimated
//! separation ≥ Δ, true ≥ 0.95 Δ; one seed flown twice gives the same figures; and two
//! seeds over UDP with 5 % datagram loss. The full 50
//! seeds: `cfswarm soak --seeds 50`, `cfswarm soak --udp`.

use cfswarm::mission::soak::{SoakLink, run_seed};

#[test]
fn three_seeds_through_the_lossy_radio() {
    // Seed 10 (6 drones) lost Δ late in its flight before the latency prediction ran the
    // whole state through the firmware's loop (`mission::latency`).
    for seed in [1, 10, 13] {
        let r = run_seed(seed, SoakLink::Sim).expect("runtime");
        println!("{}", r.line());
        assert!(r.passed(), "{}", r.line());
        assert!(
            r.radio_ack_rate.is_some_and(|a| a < 0.999),
            "loss shows in the ack rate"
        );
        let (t, a, b) = r.min_true_at.clone().expect("the true minimum is placed");
        assert!(a != b && t > 0.0 && t <= r.flight_s, "{}", r.line());
    }
}

/// A seed on virtual time gives the same figures every run, whatever else the machine does
/// (the echo round trip and the planner's budget are timed on simulated time and CPU time).
#[test]
fn a_seed_on_virtual_time_repeats_exactly() {
    let a = run_seed(4, SoakLink::Sim).expect("runtime");
    let b = run_seed(4, SoakLink::Sim).expect("runtime");
    println!("{}\n{}", a.line(), b.line());
    assert_eq!(
        (a.min_estimated_m, a.min_true_m, a.targets, a.radio_ack_rate),
        (b.min_estimated_m, b.min_true_m, b.targets, b.radio_ack_rate),
    );
    assert_eq!(a.flight_s, b.flight_s);
}

/// Two seeds of `cfswarm soak --udp`: drones served over UDP as `cfswarm sim` serves them,
/// 5 % of the datagrams lost each way, real time. The full 50: `cfswarm soak --udp`.
#[test]
fn two_seeds_over_udp_with_datagram_loss() {
    for seed in [1, 2] {
        let r = run_seed(seed, SoakLink::Udp).expect("sockets");
        println!("{}", r.line());
        assert!(r.passed(), "{}", r.line());
    }
}
