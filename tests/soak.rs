//! A few seeds of the fault soak (`cfswarm soak`) on the paused clock: randomised crossing
//! missions through a virtual radio losing 20 % of the attempts each way with 30 ms latency
//! and 10 ms jitter; every drone connects, reaches every target and lands, estimated
//! separation ≥ Δ, true ≥ 0.95 Δ; and two seeds over UDP with 5 % datagram loss. The full 50
//! seeds: `cfswarm soak --seeds 50`, `cfswarm soak --udp`.

use cfswarm::mission::soak::{SoakLink, run_seed};

#[test]
fn three_seeds_through_the_lossy_radio() {
    for seed in [1, 4, 13] {
        let r = run_seed(seed, SoakLink::Sim).expect("runtime");
        println!("{}", r.line());
        assert!(r.passed(), "{}", r.line());
        assert!(
            r.radio_ack_rate.is_some_and(|a| a < 0.999),
            "loss shows in the ack rate"
        );
    }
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
