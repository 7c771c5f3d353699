//! The realistic plant through its FMU: reproducible from its seed, and its sensors have
//! the statistics they claim.

use cosim_master::master::ParamOverride;
use cosim_master::record::Table;
use cosim_master::RunOptions;

fn run(params: &[&str], dir: &std::path::Path, name: &str) -> Table {
    let mut options = RunOptions::new(dir.join(name));
    options.stop = Some(30.0);
    options.params = params
        .iter()
        .map(|p| ParamOverride::parse(p).unwrap())
        .collect();
    kitefmu_tests::run(&harness::default_system(), &options).1
}

const REALISTIC: [&str; 6] = [
    "plant.turbulence_intensity=0.1",
    "plant.noise_std=0.0035",
    "plant.steering_lag=0.05",
    "plant.gust_amplitude=0.1",
    "controller.observer_sigma=0.0035",
    "plant.encoder_resolution=0.0001",
];

#[test]
fn the_same_seed_gives_bit_identical_runs_and_another_seed_another_run() {
    kitefmu_tests::fmu_dir();
    let dir = kitefmu_tests::scratch();
    fn with_seed(seed: &'static str) -> Vec<&'static str> {
        let mut params = REALISTIC.to_vec();
        params.push(seed);
        params
    }
    let a = run(&with_seed("plant.seed=5"), dir.path(), "a.csv");
    let b = run(&with_seed("plant.seed=5"), dir.path(), "b.csv");
    let c = run(&with_seed("plant.seed=6"), dir.path(), "c.csv");
    let bits = |t: &Table| {
        t.rows
            .iter()
            .flatten()
            .map(|x| x.to_bits())
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&a), bits(&b));
    assert_ne!(a.column("plant.wind_speed"), c.column("plant.wind_speed"));
    assert_ne!(a.column("plant.theta_m"), c.column("plant.theta_m"));
}

#[test]
fn measured_angles_carry_the_declared_noise_and_the_true_ones_none() {
    kitefmu_tests::fmu_dir();
    let dir = kitefmu_tests::scratch();
    let table = run(
        &["plant.noise_std=0.0035", "plant.noise_bias_phi=0.002"],
        dir.path(),
        "n.csv",
    );
    let column = |name: &str| table.column(name).unwrap();
    for (measured, truth, bias) in [
        ("plant.theta_m", "plant.theta", 0.0),
        ("plant.phi_m", "plant.phi", 0.002),
    ] {
        let errors: Vec<f64> = column(measured)
            .iter()
            .zip(column(truth))
            .map(|(m, t)| m - t)
            .collect();
        let n = errors.len() as f64;
        let mean = errors.iter().sum::<f64>() / n;
        let std = (errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n).sqrt();
        // 1001 samples: standard errors 1.1e-4 on the mean, 2.2 % on the deviation.
        assert!((mean - bias).abs() < 4e-4, "{measured}: mean error {mean}");
        assert!(
            (std - 0.0035).abs() < 0.0035 * 0.08,
            "{measured}: std {std}"
        );
    }
    let clean = run(&[], dir.path(), "clean.csv");
    assert_eq!(clean.column("plant.theta_m"), clean.column("plant.theta"));
}

/// The paper's Fig. 5 analogue: on the realistic run, the LMS with a look-back of 20
/// samples models the turn rate better than a single gain (l_lms = 1) after 100 iterations
/// (the paper: mean / max |error| 0.77 / 3.51 against 1.01 / 4.17).
#[test]
fn a_longer_lms_lookback_models_the_lagged_turn_rate_better() {
    kitefmu_tests::fmu_dir();
    let dir = kitefmu_tests::scratch();
    let realistic = harness::systems_dir().join("closed_loop_realistic.ssd");
    let errors = |l: &str, heading: &str| {
        let mut options = RunOptions::new(dir.path().join(format!("lms-{l}-{heading}.csv")));
        options.params = [
            format!("controller.l_lms={l}"),
            format!("controller.use_measured_heading={heading}"),
        ]
        .iter()
        .map(|p| ParamOverride::parse(p).unwrap())
        .collect();
        let table = kitefmu_tests::run(&realistic, &options).1;
        let e: Vec<f64> = table.column("controller.lms_error").unwrap()[101..]
            .iter()
            .map(|x| x.abs())
            .collect();
        let mean = e.iter().sum::<f64>() / e.len() as f64;
        let max = e.iter().copied().fold(0.0, f64::max);
        println!(
            "l_lms = {l}, measured heading {heading}: mean |e| {mean:.3}, max |e| {max:.3} rad/s"
        );
        (mean, max)
    };
    for heading in ["true", "false"] {
        let (one, twenty) = (errors("1", heading), errors("20", heading));
        assert!(
            twenty.0 < one.0 && twenty.1 < one.1,
            "l_lms = 20 {twenty:?} against l_lms = 1 {one:?}"
        );
    }
}
