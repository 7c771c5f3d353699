//! The robustness check through the FMUs: the realistic kite of
//! `harness/systems/closed_loop_realistic.ssd` (w = 4 m/s, τ = 0.18 s, 10 % turbulence,
//! 0.2° noise on the measured angles the controller gets, a 0.1 s steering lag, the
//! controller's g 20 % high, heading estimated from position, `tau_hat` = 0.18 s) over 50
//! seeds of 60 s.
//!
//! The paper's method as written (fixed wind estimate, prediction of `N_d` samples) does
//! not reach a median RMS below 3° here. Two documented additions do: the heading observer
//! estimates the wind scale (`observer_q_wind`, on by default: as good in the ideal case,
//! better with turbulence), and the prediction looks `prediction_extra` = 3 samples beyond
//! `N_d` with the last command held, a lead for the steering lag (off by default: it costs
//! the ideal loop accuracy).

use harness::master::ParamOverride;
use harness::sweep::{sweep, Axis, SweepOptions};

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
    let (_, stats) = sweep(&system, &options(&["controller.prediction_extra=3"])).unwrap();
    let (on, off) = (&stats[0], &stats[1]);
    println!(
        "{}",
        harness::sweep::stats_table(&options(&[]).axes, &stats)
    );
    assert_eq!(on.point, ["true"]);
    assert_eq!(
        (on.runs, on.crashed, on.failed),
        (50, 0, 0),
        "no crash with compensation"
    );
    assert!(on.median_rms < 3.0, "median RMS {} deg", on.median_rms);
    // Without compensation the same seeds crash or track measurably worse.
    assert!(
        off.crashed > 10 || off.median_rms > 1.5 * on.median_rms,
        "{off:?}"
    );
    // With the defaults alone (no look-ahead) it still never crashes.
    let (_, defaults) = sweep(&system, &options(&[])).unwrap();
    println!(
        "{}",
        harness::sweep::stats_table(&options(&[]).axes, &defaults)
    );
    assert_eq!(defaults[0].crashed, 0);
}
