//! `harness sweep` through the FMUs: independent, reproducible runs; a failed run is a
//! row, not the end of the sweep.

use kite_analysis::sweep::{sweep, Axis, SweepOptions};

fn options(axes: Vec<Axis>, seeds: Vec<i64>) -> SweepOptions {
    SweepOptions {
        axes,
        seeds,
        seed_parameter: "plant.seed".into(),
        params: ["plant.turbulence_intensity=0.1", "plant.noise_std=0.0035"]
            .iter()
            .map(|p| cosim_master::master::ParamOverride::parse(p).unwrap())
            .collect(),
        stop: Some(15.0),
        jobs: None,
        settle: 5.0,
    }
}

#[test]
fn a_sweep_is_reproducible_run_by_run_and_independent_of_the_thread_count() {
    kitefmu_tests::fmu_dir();
    let axes = vec![Axis::parse("controller.k_p=12,16").unwrap()];
    let parallel = sweep(
        &harness::default_system(),
        &options(axes.clone(), vec![1, 2, 3]),
    )
    .unwrap()
    .0;
    let mut one_thread = options(axes, vec![1, 2, 3]);
    one_thread.jobs = Some(1);
    let serial = sweep(&harness::default_system(), &one_thread).unwrap().0;
    assert_eq!(parallel.len(), 6);
    for (a, b) in parallel.iter().zip(&serial) {
        assert_eq!((&a.point, a.seed, a.outcome), (&b.point, b.seed, b.outcome));
        assert_eq!(a.metrics, b.metrics, "run {:?} seed {}", a.point, a.seed);
    }
    let rms = |i: usize| parallel[i].metrics.as_ref().unwrap().rms_deg;
    assert_ne!(rms(0), rms(1), "another seed, another turbulence");
}

#[test]
fn a_failed_run_is_reported_and_the_others_go_on() {
    kitefmu_tests::fmu_dir();
    // tau = 9 s is outside the plant's declared range: those runs fail at set-up.
    let axes = vec![Axis::parse("plant.tau=0.18,9").unwrap()];
    let (runs, stats) = sweep(&harness::default_system(), &options(axes, vec![4, 5])).unwrap();
    assert_eq!(runs.len(), 4);
    for run in &runs[..2] {
        assert_eq!(run.outcome, "completed");
    }
    for run in &runs[2..] {
        assert_eq!(run.outcome, "failed");
        assert!(
            run.message.contains("\"tau\" = 9 is above its max 5"),
            "{}",
            run.message
        );
    }
    assert_eq!((stats[1].runs, stats[1].failed), (2, 2));
    let csv = kite_analysis::sweep::summary_csv(&[Axis::parse("plant.tau=0.18,9").unwrap()], &runs);
    assert_eq!(csv.lines().count(), 5);
    assert!(csv
        .lines()
        .next()
        .unwrap()
        .starts_with("plant.tau,seed,outcome,rms_deg"));
}
