//! A few seeds of the fault soak (`cfswarm soak`) on the paused clock: randomised crossing
//! missions through a virtual radio losing 20 % of the attempts each way with 30 ms latency
//! and 10 ms jitter; every drone connects, reaches every target and lands, estimated
//! separation ≥ Δ, true ≥ 0.95 Δ. The full 50 seeds: `cfswarm soak --seeds 50`.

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
