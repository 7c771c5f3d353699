//! The robustness check through the FMUs: the realistic kite of
//! `harness/systems/closed_loop_realistic.ssd` (w = 4 m/s, τ = 0.18 s, 10 % turbulence,
//! 0.2° noise on the measured angles the controller gets, a 0.1 s steering lag, the
//! controller's g 20 % high, heading estimated from position, `tau_hat` = 0.18 s) over 50
//! seeds of 60 s.
//!
//! The paper's method as written (fixed wind estimate, prediction of `tau_hat / Ts`
//! samples) does not reach a median RMS below 3° here: the steering lag adds to the delay
//! that matters. With the defaults (the observer estimates the wind scale, the delay search
//! finds the effective delay, about 0.27 s) it flies as well as the controller told that
//! delay.

use cosim_master::master::ParamOverride;
use kite_analysis::sweep::{sweep, Axis, SweepOptions};

fn options(params: &[&str]) -> SweepOptions {
    SweepOptions {
        axes: vec![Axis::parse("controller.delay_compensation=true,false").unwrap()],
        seeds: (1..=50).collect(),
        seed_parameter: "plant.seed".into(),
        params: params
            .iter()
            .map(|p| ParamOverride::parse(p).unwrap())
            .collect(),
        stop: Some(60.0),
        jobs: None,
        settle: 10.0,
    }
}

#[test]
fn over_50_seeds_the_realistic_kite_never_crashes_and_compensation_is_what_flies_it() {
    kitefmu_tests::fmu_dir();
    let system = harness::systems_dir().join("closed_loop_realistic.ssd");
    // As shipped (the observer told the sensors' 0.2 deg), and with the observer's
    // default noise model (a user who does not know the sensors).
    for params in [&[][..], &["controller.observer_sigma=0.001"][..]] {
        let (_, stats) = sweep(&system, &options(params)).unwrap();
        let (on, off) = (&stats[0], &stats[1]);
        println!(
            "{params:?}\n{}",
            kite_analysis::sweep::stats_table(&options(&[]).axes, &stats)
        );
        assert_eq!(on.point, ["true"]);
        assert_eq!(
            (on.runs, on.crashed, on.failed),
            (50, 0, 0),
            "no crash with compensation"
        );
        assert!(on.median_rms <= 1.0, "median RMS {} deg", on.median_rms);
        assert!(on.p95_rms <= 1.5, "95th percentile RMS {} deg", on.p95_rms);
        // Without compensation the same seeds crash or track measurably worse.
        assert!(
            off.crashed > 10 || off.median_rms > 2.0 * on.median_rms,
            "{off:?}"
        );
    }
}
