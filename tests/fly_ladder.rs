//! The ladder step test on a virtual Crazyflie through crazyflie-lib (rate mode, sensor noise
//! on, virtual time): with plain LQR the height error after settling stays within 2 cm at
//! heights ≥ 30 cm (the seed's Figure 4.7 claim), within 1 cm with integral action — both on
//! the estimate the console reads (`stateEstimateZ`, 1 mm resolution) — and, on the virtual
//! drone's true height, within 5 mm with either; the model-predicted response tracks the
//! measured one; the metrics (estimated and true) land in the MCAP log.

mod common;

use cfswarm::mission::ladder::{self, LadderOptions, LadderReport};
use cfswarm::profile::{LadderMode, Profile};
use cfswarm::record;

fn run(integral: bool, mode: LadderMode, tag: &str) -> (LadderReport, std::path::PathBuf) {
    let mut profile = Profile::embedded_ladder().unwrap();
    assert!(profile.sim.noise.height_std_m > 0.0, "noise on");
    profile.lqr.integral = integral;
    profile.ladder.mode = mode;
    let dir = common::temp_dir(tag);
    let opts = LadderOptions {
        virtual_time: true,
        record: true,
        record_dir: dir.clone(),
        foxglove: None,
        print: false,
        exits: None,
        toc_cache: common::toc_cache(),
    };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .start_paused(true)
        .build()
        .unwrap();
    let mut reports = rt.block_on(ladder::run(&profile, &opts));
    assert_eq!(reports.len(), 1);
    (reports.remove(0), dir)
}

fn check_common(r: &LadderReport) {
    assert!(r.failures.is_empty(), "{r}");
    assert_eq!(r.steps.len(), 5, "{r}");
    for s in &r.steps {
        let m = &s.metrics;
        assert!(
            m.rise_time_s.is_some() && m.settling_time_s.is_some(),
            "{r}"
        );
        // The model predicts the flight: a few millimetres RMS per step.
        let rms = s.prediction_rms_m.expect("prediction");
        assert!(rms < 0.01, "step {} model RMS {rms:.4} m\n{r}", s.index);
        assert!(
            s.true_metrics.is_some(),
            "a virtual drone has its truth\n{r}"
        );
    }
    assert_eq!(r.true_heights_m.len(), r.trace.len());
    assert!(r.true_heights_m.iter().all(Option::is_some), "{r}");
    assert!(
        (r.loop_period_mean_ms - 10.0).abs() < 0.05,
        "100 Hz loop: {r}"
    );
}

#[test]
fn plain_lqr_keeps_the_height_error_within_2_cm() {
    let (r, dir) = run(false, LadderMode::Offboard, "ladder-lqr");
    println!("{r}");
    check_common(&r);
    assert!(!r.integral_action);
    let worst = r.max_error_after_settling_m.unwrap();
    assert!(worst <= 0.02, "max error after settling {worst:.3} m\n{r}");
    let true_worst = r.max_true_error_after_settling_m.unwrap();
    assert!(
        true_worst <= 0.005,
        "max true height error after settling {true_worst:.4} m\n{r}"
    );

    // The recording carries the run and every step's metrics.
    let file = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .expect("a ladder recording");
    let log = record::open(&file).unwrap();
    assert!(log.is_complete());
    let summary = log.summary();
    assert_eq!(summary.ladder_steps.len(), 5, "{summary}");
    for (logged, step) in summary.ladder_steps.iter().zip(&r.steps) {
        assert_eq!(
            logged.max_error_after_settling_m,
            step.metrics.max_error_after_settling_m
        );
        assert_eq!(
            logged.true_max_error_after_settling_m,
            step.true_metrics
                .as_ref()
                .map(|t| t.max_error_after_settling_m)
        );
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn integral_action_keeps_it_within_1_cm() {
    let (r, dir) = run(true, LadderMode::Offboard, "ladder-lqi");
    println!("{r}");
    check_common(&r);
    assert!(r.integral_action);
    let worst = r.max_error_after_settling_m.unwrap();
    assert!(worst <= 0.01, "max error after settling {worst:.3} m\n{r}");
    let true_worst = r.max_true_error_after_settling_m.unwrap();
    assert!(
        true_worst <= 0.005,
        "max true height error after settling {true_worst:.4} m\n{r}"
    );
    for s in &r.steps[1..] {
        assert!(
            s.metrics.steady_state_error_m.abs() < 0.005,
            "step {}: steady-state error {:.4} m\n{r}",
            s.index,
            s.metrics.steady_state_error_m
        );
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn the_onboard_ladder_runs_for_comparison() {
    let (r, dir) = run(true, LadderMode::Onboard, "ladder-onboard");
    println!("{r}");
    assert!(r.failures.is_empty(), "{r}");
    assert_eq!(r.mode, "on-board");
    assert_eq!(r.steps.len(), 5);
    // The firmware's PID reaches every step (its slow height integrator shows as a larger
    // steady-state error than the host LQI's).
    for s in &r.steps {
        assert!(s.metrics.steady_state_error_m.abs() < 0.03, "{r}");
        assert!(s.prediction_rms_m.is_some());
    }
    let _ = std::fs::remove_dir_all(dir);
}
