//! Eq. 17 end to end: the plant FMU flown open loop through the harness with a known delay
//! and gain and a rich input, then `kite_analysis::identify::identify_csv` on the result CSV.
//!
//! **The input column.** The harness records outputs only, and the open-loop plant has no
//! output for its input `u` (only `u_delayed = u(t - τ)`). The test writes the input as a
//! table (`csv:FILE`, columns time,value, one row per communication point `k h`), which the
//! master samples at each `t_k` and holds over `[t_k, t_{k+1})`. It then re-samples that
//! table at the result's times with the harness's own [`Signal::value_at`] and appends it
//! to the result CSV as the column `input.u`: row `k` holds the input applied from `t_k`
//! on, so it is read with `u_recorded_after_step = false`. The plant's `u_delayed` confirms
//! this pairing: it equals `input.u` exactly `N_d` rows earlier.
//!
//! **Flight.** Open loop, the kite is flown where it stays up: from the equilibrium
//! `tan θ = E`, `ψ = 0` (where Eq. 1c's coupling term turns ψ back to 0), with zero-mean
//! inputs of at most 0.05 and periods under 2 s. The airspeed `w̄ = w E cos θ` then varies
//! little along the log, so that the constant `ḡ` of Eq. 17 is close to the mean `w̄ g`.
//!
//! A third test runs the closed loop and identifies with the default options (columns
//! and the one-row lag of the recorded `controller.u`).

use cosim_master::master::{InputOverride, ParamOverride};
use cosim_master::record::Table;
use cosim_master::signal::Signal;
use cosim_master::{Outcome, RunOptions};
use kite_analysis::identify::{identify_csv, IdentifyOptions, IdentifyReport};
use std::f64::consts::TAU;
use std::io::Write;
use std::path::Path;

/// The communication step \[s\].
const H: f64 = 0.03;
/// The plant's wind speed and glide ratio (its defaults, set explicitly).
const W: f64 = 7.0;
const E: f64 = 5.0;

/// One open-loop experiment.
struct Experiment {
    label: &'static str,
    tau: f64,
    g: f64,
    /// The applied input at `k h`, `k = 0 ..= n`.
    input: Vec<f64>,
    /// Identify from `plant.psi_dot` (else from differences of `plant.psi`).
    measured_psi_dot: bool,
}

/// A multi-sine: five tones between 0.55 and 2.7 Hz, 0.01 each (peak below 0.05).
fn multi_sine(n: usize) -> Vec<f64> {
    let tones = [(0.55, 0.3), (0.85, 1.9), (1.3, 4.0), (1.9, 2.6), (2.7, 5.5)];
    (0..=n)
        .map(|k| {
            let t = k as f64 * H;
            tones
                .iter()
                .map(|(f, phase)| 0.01 * (TAU * f * t + phase).sin())
                .sum()
        })
        .collect()
}

/// Random doublets: `+a` for m samples then `-a` for m samples (random sign first, m from
/// 2 to 11), so the input's integral, and with it the heading, returns to zero after each.
fn random_doublets(n: usize, a: f64, mut seed: u64) -> Vec<f64> {
    let mut next = || {
        // xorshift64
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    let mut u = Vec::with_capacity(n + 24);
    while u.len() <= n {
        let sign = if next() % 2 == 0 { a } else { -a };
        let m = 2 + (next() % 10) as usize;
        u.extend(std::iter::repeat_n(sign, m));
        u.extend(std::iter::repeat_n(-sign, m));
    }
    u.truncate(n + 1);
    u
}

/// The input as a table at the master's communication points `times`.
fn write_input_table(path: &Path, times: &[f64], input: &[f64]) {
    let mut file = std::fs::File::create(path).unwrap();
    writeln!(file, "time,value").unwrap();
    for (t, u) in times.iter().zip(input) {
        writeln!(file, "{t},{u}").unwrap();
    }
}

/// Writes `table` with the extra column `name` (values per row) to `path`.
fn write_with_column(path: &Path, table: &Table, name: &str, values: &[f64]) {
    let mut file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    writeln!(file, "{},{name}", table.columns.join(",")).unwrap();
    for (row, v) in table.rows.iter().zip(values) {
        let fields: Vec<String> = row.iter().map(f64::to_string).collect();
        writeln!(file, "{},{v}", fields.join(",")).unwrap();
    }
}

fn column(table: &Table, name: &str) -> Vec<f64> {
    table
        .column(name)
        .unwrap_or_else(|| panic!("no column {name} in {:?}", table.columns))
}

/// The mean of `w̄ g = w E cos θ g` over the samples the identification used, from the
/// logged θ with the true w, E and g: at the rows (measured ψ̇) or as the mean of both
/// ends of each interval (differenced ψ), as the fit pairs them.
fn true_mean_w_bar_g(theta: &[f64], report: &IdentifyReport, g: f64) -> (f64, f64, f64) {
    let id = &report.identification;
    let w_bar: Vec<f64> = (id.first_sample..id.first_sample + id.samples_used)
        .map(|k| {
            if id.measured_turn_rate {
                W * E * theta[k].cos()
            } else {
                0.5 * W * E * (theta[k].cos() + theta[k + 1].cos())
            }
        })
        .collect();
    let mean = w_bar.iter().sum::<f64>() / w_bar.len() as f64;
    let lo = w_bar.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = w_bar.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (mean * g, lo, hi)
}

/// A 30 s open-loop flight from the equilibrium with `input` (at `k h`) as a `csv:` table:
/// the scratch folder, the result and the applied input at each result row.
fn fly(label: &str, tau: f64, g: f64, input: &[f64]) -> (tempfile::TempDir, Table, Vec<f64>) {
    let stop = 30.0;
    let dir = kitefmu_tests::scratch();
    let table_path = dir.path().join("u.csv");
    let grid = cosim_master::master::time_grid(0.0, stop, H).unwrap();
    assert_eq!(input.len(), grid.len());
    write_input_table(&table_path, &grid, input);

    let system = kitefmu_tests::open_loop_system();
    let mut options = RunOptions::new(dir.path().join("out.csv"));
    options.start = Some(0.0);
    options.stop = Some(stop);
    options.step = Some(H);
    options.params = [
        ("tau", tau),
        ("g", g),
        ("w", W),
        ("E", E),
        ("theta0", E.atan()),
        ("phi0", 0.0),
        ("psi0", 0.0),
    ]
    .iter()
    .map(|(name, value)| ParamOverride::parse(&format!("plant.{name}={value}")).unwrap())
    .collect();
    options.inputs =
        vec![InputOverride::parse(&format!("plant.u=csv:{}", table_path.display())).unwrap()];
    let (report, table) = kitefmu_tests::run(&system, &options);
    assert_eq!(report.outcome, Outcome::Completed, "{label}");
    let time = column(&table, "time");
    assert_eq!(time, grid);
    let crashed = column(&table, "plant.crashed");
    assert!(
        crashed.iter().all(|c| *c == 0.0),
        "{label}: the kite crashed"
    );
    // The applied input at each result time, sampled as the master samples it.
    let signal = Signal::from_csv(&table_path).unwrap();
    let applied: Vec<f64> = time.iter().map(|t| signal.value_at(*t)).collect();
    assert_eq!(applied, input, "{label}: the table re-samples to itself");
    (dir, table, applied)
}

fn run_open_loop(experiment: &Experiment) {
    let Experiment {
        label,
        tau,
        g,
        input,
        ..
    } = experiment;
    let (tau, g) = (*tau, *g);
    let (dir, table, applied) = fly(label, tau, g, input);
    // u_delayed from t_k on is the input applied N_d rows earlier (before t0 + tau: u_0).
    let n_d = (tau / H).round() as usize;
    let u_delayed = column(&table, "plant.u_delayed");
    for k in 0..applied.len() {
        let expected = if k >= n_d {
            applied[k - n_d]
        } else {
            applied[0]
        };
        assert_eq!(u_delayed[k], expected, "{label}: u_delayed at row {k}");
    }

    let with_input = dir.path().join("out_with_input.csv");
    write_with_column(&with_input, &table, "input.u", &applied);
    let options = IdentifyOptions {
        u: "input.u".into(),
        u_recorded_after_step: false,
        psi_dot: experiment
            .measured_psi_dot
            .then(|| "plant.psi_dot".to_string()),
        n_max: 20,
        wind: Some(W),
        glide_ratio: Some(E),
        ..IdentifyOptions::default()
    };
    let identified = identify_csv(&with_input, &options).unwrap();
    let theta = column(&table, "plant.theta");
    let (truth, w_lo, w_hi) = true_mean_w_bar_g(&theta, &identified, g);
    let id = &identified.identification;
    let normalised = id.normalised.expect("w and E given");
    let g_bar_error = id.g_bar / truth - 1.0;
    let g_error = normalised.g / g - 1.0;
    println!("--- {label}: tau = {tau}, g = {g}\n{identified}");
    println!(
        "{label}: N_d {} (true {n_d}); g_bar {:.6} vs true mean w_bar g {truth:.6}: error \
         {:+.3e}; g {:.6} vs {g}: error {:+.3e}; w_bar from {w_lo:.4} to {w_hi:.4} m/s; \
         residual {:.3e} of {:.3e}",
        id.n_d, id.g_bar, g_bar_error, normalised.g, g_error, id.residual, id.turn_rate_l1
    );
    assert_eq!(
        identified.psi_dot_column.is_some(),
        experiment.measured_psi_dot
    );
    assert_eq!(id.n_d, n_d, "{label}");
    assert!((id.tau - tau).abs() < 1e-9, "{label}: tau {}", id.tau);
    assert_eq!(normalised.n_d, n_d, "{label}");
    assert!(
        g_bar_error.abs() < 0.02,
        "{label}: g_bar error {g_bar_error}"
    );
    assert!(g_error.abs() < 0.02, "{label}: g error {g_error}");
    // The minimum is clear: the next-best delay leaves many times the residual.
    let runner_up = id.runner_up().unwrap();
    assert!(
        runner_up.residual > 10.0 * id.residual,
        "{label}: {runner_up:?}"
    );
}

#[test]
fn open_loop_multi_sine_with_measured_psi_dot() {
    run_open_loop(&Experiment {
        label: "multi-sine, psi_dot column",
        tau: 0.18,
        g: 1.2,
        input: multi_sine(1000),
        measured_psi_dot: true,
    });
}

#[test]
fn open_loop_random_doublets_with_differenced_psi() {
    run_open_loop(&Experiment {
        label: "random doublets, differenced psi",
        tau: 0.27,
        g: 0.8,
        input: random_doublets(1000, 0.04, 0x9e37_79b9_7f4a_7c15),
        measured_psi_dot: false,
    });
}

#[test]
fn open_loop_random_doublets_with_measured_psi_dot() {
    // Inputs that jump: the central difference of φ at a jump is first order (see
    // kite_core::identify); the result must still hold.
    run_open_loop(&Experiment {
        label: "random doublets, psi_dot column",
        tau: 0.18,
        g: 1.2,
        input: random_doublets(1000, 0.04, 0x2545_f491_4f6c_dd1d),
        measured_psi_dot: true,
    });
}

/// Without delay the plant's `psi_dot` at `t_k` is that of the step just finished (its
/// outputs change only in `fmi2DoStep`), one step behind the pairing Eq. 17 expects: that
/// column gives `N_d = 1`, the differenced heading the true 0 (documented in
/// `kite_analysis::identify`).
#[test]
fn open_loop_without_delay_psi_dot_column_is_one_step_late() {
    let input = random_doublets(1000, 0.04, 0x51_7cc1_b727_220a);
    let (dir, table, applied) = fly("tau = 0", 0.0, 1.2, &input);
    let with_input = dir.path().join("out_with_input.csv");
    write_with_column(&with_input, &table, "input.u", &applied);
    let options = IdentifyOptions {
        u: "input.u".into(),
        u_recorded_after_step: false,
        wind: Some(W),
        glide_ratio: Some(E),
        ..IdentifyOptions::default()
    };
    let measured = identify_csv(&with_input, &options).unwrap();
    let differenced = identify_csv(
        &with_input,
        &IdentifyOptions {
            psi_dot: None,
            ..options
        },
    )
    .unwrap();
    println!("--- tau = 0, psi_dot column\n{measured}\n--- tau = 0, differenced\n{differenced}");
    assert_eq!(measured.identification.n_d, 1);
    assert_eq!(differenced.identification.n_d, 0);
    let g = differenced.identification.normalised.unwrap().g;
    assert!((g / 1.2 - 1.0).abs() < 0.02, "{g}");
}

/// The closed loop of `harness/systems/closed_loop.ssd` identified with the default
/// options: `controller.u` is recorded one row after the step it drove, the default
/// `u_recorded_after_step` accounts for it, and `N_d = τ / T_s` comes out.
#[test]
fn closed_loop_with_default_options() {
    kitefmu_tests::fmu_dir();
    let system = harness::systems_dir().join("closed_loop.ssd");
    let dir = kitefmu_tests::scratch();
    let mut options = RunOptions::new(dir.path().join("closed.csv"));
    options.stop = Some(30.0);
    options.step = Some(H);
    let (report, table) = kitefmu_tests::run(&system, &options);
    assert_eq!(report.outcome, Outcome::Completed);
    assert!(column(&table, "plant.crashed").iter().all(|c| *c == 0.0));
    for measured in [true, false] {
        let options = IdentifyOptions {
            psi_dot: measured.then(|| "plant.psi_dot".to_string()),
            wind: Some(W),
            glide_ratio: Some(E),
            ..IdentifyOptions::default()
        };
        let identified = identify_csv(
            report.output.as_deref().expect("the run wrote a CSV"),
            &options,
        )
        .unwrap();
        let id = &identified.identification;
        let normalised = id.normalised.unwrap();
        let theta = column(&table, "plant.theta");
        let (truth, w_lo, w_hi) = true_mean_w_bar_g(&theta, &identified, 1.2);
        println!("--- closed loop, measured psi_dot: {measured}\n{identified}");
        println!(
            "closed loop ({}): N_d {}; g_bar {:.6} vs true mean w_bar g {truth:.6}: error \
             {:+.3e}; g {:.6}: error {:+.3e}; w_bar from {w_lo:.3} to {w_hi:.3} m/s",
            if measured {
                "psi_dot"
            } else {
                "differenced psi"
            },
            id.n_d,
            id.g_bar,
            id.g_bar / truth - 1.0,
            normalised.g,
            normalised.g / 1.2 - 1.0
        );
        assert_eq!(id.n_d, 6);
        assert_eq!(normalised.n_d, 6);
        assert!((normalised.g / 1.2 - 1.0).abs() < 0.02, "{}", normalised.g);
    }
}
