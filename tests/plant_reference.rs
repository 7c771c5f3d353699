//! The kite plant FMU against an independent solution of the paper's Eq. 1-2 with the
//! input delay, and against two closed-form behaviours.
//!
//! Every run goes through the packaged `kite_plant.fmu` and the harness's fixed-step
//! master (system `open_loop`, component `plant`). The reference below shares no code
//! with `kite-core` or the FMU crates: it writes Eq. 1 again and integrates it with an
//! adaptive Dormand-Prince 5(4) pair at a tolerance of 1e-12.
//!
//! Input semantics (what a co-simulation master does): `u` is sampled at each
//! communication point `t_k` and held over `[t_k, t_{k+1})`; before `t0 + tau` the
//! delayed input is the value `u` had when initialization ended (`u(t0)`). In open loop
//! the delayed input is therefore known in advance and piecewise constant, switching at
//! the times `t_j + tau`; the reference integrates piece by piece between these times and
//! the communication points, so it never steps across a discontinuity of Eq. 1c.

use cosim_master::master::{InputOverride, ParamOverride};
use cosim_master::record::Table;
use cosim_master::{Outcome, RunOptions};
use std::f64::consts::{PI, TAU};

/// Two times closer than this are the same time \[s\] (rounding of `t_j + tau`).
const TIME_EPS: f64 = 1e-9;

/// Tolerance (relative and absolute) of the reference integrator.
const REFERENCE_TOL: f64 = 1e-12;

/// The communication step of every run \[s\].
const H: f64 = 0.03;

// ---------------------------------------------------------------------------------------
// The model, written again from the paper.

/// The parameters of the plant FMU, with its defaults.
#[derive(Clone, Copy, Debug)]
struct Kite {
    l: f64,
    e: f64,
    g: f64,
    w: f64,
    tau: f64,
    theta0: f64,
    phi0: f64,
    psi0: f64,
}

impl Default for Kite {
    fn default() -> Self {
        Kite {
            l: 25.0,
            e: 5.0,
            g: 1.2,
            w: 7.0,
            tau: 0.18,
            theta0: 0.4,
            phi0: 0.0,
            psi0: 0.0,
        }
    }
}

impl Kite {
    /// Eq. 1a-1c with Eq. 2, for the state `[theta, phi, psi]` and the delayed input.
    fn rates(&self, y: [f64; 3], u_delayed: f64) -> [f64; 3] {
        let [theta, _phi, psi] = y; // Eq. 1 does not depend on phi.
        let w_bar = self.w * self.e * theta.cos(); // Eq. 2
        let theta_dot = w_bar / self.l * (psi.cos() - theta.tan() / self.e); // Eq. 1a
        let phi_dot = -w_bar / (self.l * theta.sin()) * psi.sin(); // Eq. 1b
        let psi_dot = w_bar * self.g * u_delayed + phi_dot * theta.cos(); // Eq. 1c
        [theta_dot, phi_dot, psi_dot]
    }

    /// Every parameter as a `--param` override, so that the FMU and the reference use the
    /// same numbers by construction (Rust's `Display` of f64 round-trips).
    fn overrides(&self) -> Vec<ParamOverride> {
        [
            ("L", self.l),
            ("E", self.e),
            ("g", self.g),
            ("w", self.w),
            ("tau", self.tau),
            ("theta0", self.theta0),
            ("phi0", self.phi0),
            ("psi0", self.psi0),
        ]
        .iter()
        .map(|(name, value)| ParamOverride::parse(&format!("plant.{name}={value}")).unwrap())
        .collect()
    }

    /// Height over the ground divided by L (Eq. 18): `sin theta cos phi`.
    fn height(y: [f64; 3]) -> f64 {
        y[0].sin() * y[1].cos()
    }
}

// ---------------------------------------------------------------------------------------
// Inputs, mirrored from the harness's signal syntax.

/// An open-loop input signal: both its `--input` text and its value at a time.
#[derive(Clone, Copy, Debug)]
enum Input {
    Const(f64),
    /// `before` until `time`, `after` from `time` on.
    Step {
        time: f64,
        before: f64,
        after: f64,
    },
    /// `amplitude sin(2 pi frequency t)`.
    Sine {
        amplitude: f64,
        frequency: f64,
    },
}

impl Input {
    fn spec(&self) -> String {
        match *self {
            Input::Const(v) => format!("const:{v}"),
            Input::Step {
                time,
                before,
                after,
            } => format!("step:{time}:{before}:{after}"),
            Input::Sine {
                amplitude,
                frequency,
            } => format!("sine:{amplitude}:{frequency}"),
        }
    }

    fn at(&self, t: f64) -> f64 {
        match *self {
            Input::Const(v) => v,
            // The step is "from `time` on"; a communication point that misses `time` by
            // rounding (k * h) still counts as reaching it.
            Input::Step {
                time,
                before,
                after,
            } => {
                if t >= time - TIME_EPS {
                    after
                } else {
                    before
                }
            }
            Input::Sine {
                amplitude,
                frequency,
            } => amplitude * (TAU * frequency * t).sin(),
        }
    }
}

// ---------------------------------------------------------------------------------------
// The reference integrator: Dormand-Prince 5(4) with error control.

/// Dormand-Prince stage matrix, fifth-order weights and error weights (b - b*). The
/// nodes c are not needed: on each piece the right-hand side does not depend on time.
const DP_A: [[f64; 6]; 7] = [
    [0.0; 6],
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
        0.0,
        0.0,
    ],
    [
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
        0.0,
    ],
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
];
const DP_B: [f64; 7] = [
    35.0 / 384.0,
    0.0,
    500.0 / 1113.0,
    125.0 / 192.0,
    -2187.0 / 6784.0,
    11.0 / 84.0,
    0.0,
];
const DP_E: [f64; 7] = [
    71.0 / 57600.0,
    0.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
];

/// Integrates `y' = f(y)` (autonomous on the piece) from `a` to `b` with adaptive
/// Dormand-Prince steps at relative and absolute tolerance `tol`. `h` is the first step
/// to try and, on return, the step the controller would take next.
fn dormand_prince(
    f: impl Fn([f64; 3]) -> [f64; 3],
    mut y: [f64; 3],
    a: f64,
    b: f64,
    tol: f64,
    h: &mut f64,
) -> [f64; 3] {
    assert!(b > a, "empty piece [{a}, {b}]");
    let mut t = a;
    let mut rejected = 0usize;
    let mut accepted = 0usize;
    while t < b {
        let last = t + *h >= b;
        let dt = if last { b - t } else { *h };
        let mut k = [[0.0; 3]; 7];
        for s in 0..7 {
            let mut ys = y;
            for (j, kj) in k.iter().enumerate().take(s) {
                for i in 0..3 {
                    ys[i] += dt * DP_A[s][j] * kj[i];
                }
            }
            k[s] = f(ys);
        }
        let mut y_new = y;
        let mut err = [0.0; 3];
        for (s, ks) in k.iter().enumerate() {
            for i in 0..3 {
                y_new[i] += dt * DP_B[s] * ks[i];
                err[i] += dt * DP_E[s] * ks[i];
            }
        }
        let norm = (err
            .iter()
            .zip(y.iter().zip(&y_new))
            .map(|(e, (y0, y1))| (e / (tol + tol * y0.abs().max(y1.abs()))).powi(2))
            .sum::<f64>()
            / 3.0)
            .sqrt();
        assert!(norm.is_finite(), "non-finite error estimate at t = {t}");
        let factor = if norm == 0.0 {
            5.0
        } else {
            (0.9 * norm.powf(-0.2)).clamp(0.2, 5.0)
        };
        if norm <= 1.0 {
            y = y_new;
            t = if last { b } else { t + dt };
            accepted += 1;
            // A shortened last step says nothing about the step size the solution needs.
            if !last {
                *h = dt * factor;
            }
        } else {
            rejected += 1;
            *h = dt * factor.min(1.0);
            assert!(*h > 1e-14, "step size underflow at t = {t}");
        }
        assert!(
            accepted + rejected < 10_000_000,
            "reference integrator does not progress"
        );
    }
    y
}

/// The reference solution at the communication points.
#[derive(Clone, Debug)]
struct Reference {
    /// `[theta, phi, psi]` at each `t_k` (psi not wrapped).
    states: Vec<[f64; 3]>,
    /// Eq. 1c at each `t_k` with the delayed input that acts from `t_k` on.
    psi_dot: Vec<f64>,
    /// That delayed input.
    u_delayed: Vec<f64>,
}

/// Solves Eq. 1 with the delayed, held input over the communication points `times`
/// (`t_0 .. t_n`) at tolerance `tol`.
fn reference(kite: &Kite, input: Input, times: &[f64], tol: f64) -> Reference {
    let n = times.len() - 1;
    // u_j held over [t_j, t_{j+1}) for j < n; the master sets no input at t_n.
    let held: Vec<f64> = times[..n].iter().map(|&t| input.at(t)).collect();
    let initial = held[0];
    // u at time s from the inputs held at t_0 .. t_{known-1}, taking the value that
    // starts at s where one switches there (right limit, to within TIME_EPS).
    let u_at = |s: f64, known: usize| -> f64 {
        (0..known)
            .rev()
            .find(|&j| times[j] <= s + TIME_EPS)
            .map_or(initial, |j| held[j])
    };
    let mut states = vec![[kite.theta0, kite.phi0, kite.psi0]];
    let mut y = states[0];
    let mut h = 1e-3;
    for k in 0..n {
        let (a, b) = (times[k], times[k + 1]);
        // Knots of the piecewise-constant delayed input inside the step: t_j + tau.
        let mut knots: Vec<f64> = (0..n)
            .map(|j| times[j] + kite.tau)
            .filter(|&s| s > a + TIME_EPS && s < b - TIME_EPS)
            .collect();
        knots.sort_by(f64::total_cmp);
        knots.dedup_by(|x, y| (*x - *y).abs() <= TIME_EPS);
        knots.push(b);
        let mut start = a;
        for knot in knots {
            // No switch lies strictly inside (start, knot): its middle gives its input.
            let u = u_at(0.5 * (start + knot) - kite.tau, k + 1);
            y = dormand_prince(|s| kite.rates(s, u), y, start, knot, tol, &mut h);
            start = knot;
        }
        states.push(y);
    }
    // At t_k the FMU has been given u_0 .. u_{k-1} (u_0 already during initialization).
    let u_delayed: Vec<f64> = times
        .iter()
        .enumerate()
        .map(|(k, &t)| u_at(t - kite.tau, k.max(1)))
        .collect();
    let psi_dot = states
        .iter()
        .zip(&u_delayed)
        .map(|(s, &u)| kite.rates(*s, u)[2])
        .collect();
    Reference {
        states,
        psi_dot,
        u_delayed,
    }
}

/// `|a - b|` for angles, modulo 2 pi.
fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(TAU);
    d.min(TAU - d)
}

/// Theta of the climb with `u = 0` and `psi = 0` in closed form. Eq. 1a becomes
/// `theta' = (w/L)(E cos theta - sin theta) = (w R / L) cos(theta + alpha)` with
/// `R = sqrt(1 + E^2)`, `alpha = atan(1/E)`, whose solution is
/// `asinh(tan(theta + alpha)) = w R t / L + asinh(tan(theta0 + alpha))`.
fn closed_form_climb(kite: &Kite, t: f64) -> f64 {
    let r = kite.e.hypot(1.0);
    let alpha = (1.0 / kite.e).atan();
    let x = kite.w * r * t / kite.l + (kite.theta0 + alpha).tan().asinh();
    x.sinh().atan() - alpha
}

// ---------------------------------------------------------------------------------------
// Runs through the FMU.

/// One open-loop run of the plant FMU, its columns read back.
struct Run {
    time: Vec<f64>,
    theta: Vec<f64>,
    phi: Vec<f64>,
    psi: Vec<f64>,
    psi_dot: Vec<f64>,
    u_delayed: Vec<f64>,
    crashed: Vec<f64>,
}

fn run_fmu(kite: &Kite, input: Input, stop: f64) -> Run {
    let system = kitefmu_tests::open_loop_system();
    let dir = kitefmu_tests::scratch();
    let mut options = RunOptions::new(dir.path().join("out.csv"));
    options.start = Some(0.0);
    options.stop = Some(stop);
    options.step = Some(H);
    options.params = kite.overrides();
    options.inputs = vec![InputOverride::parse(&format!("plant.u={}", input.spec())).unwrap()];
    let (report, table) = kitefmu_tests::run(&system, &options);
    assert_eq!(
        report.outcome,
        Outcome::Completed,
        "{kite:?}, u = {}",
        input.spec()
    );
    let column = |table: &Table, name: &str| {
        table
            .column(name)
            .unwrap_or_else(|| panic!("no column {name} in {:?}", table.columns))
    };
    let run = Run {
        time: column(&table, "time"),
        theta: column(&table, "plant.theta"),
        phi: column(&table, "plant.phi"),
        psi: column(&table, "plant.psi"),
        psi_dot: column(&table, "plant.psi_dot"),
        u_delayed: column(&table, "plant.u_delayed"),
        crashed: column(&table, "plant.crashed"),
    };
    // The communication points are exactly start + k h, the last one the stop time.
    let n = run.time.len() - 1;
    assert_eq!(n, report.steps);
    assert_eq!(n, (stop / H * (1.0 - 1e-12)).ceil() as usize);
    for (k, t) in run.time[..n].iter().enumerate() {
        assert_eq!(*t, k as f64 * H, "communication point {k}");
    }
    assert_eq!(run.time[n], stop);
    assert!(
        run.crashed.iter().all(|c| *c == 0.0),
        "the kite crashed: {kite:?}, u = {}",
        input.spec()
    );
    for psi in &run.psi {
        assert!(
            *psi > -PI && *psi <= PI,
            "psi {psi} is not wrapped to (-pi, pi]"
        );
    }
    run
}

/// The largest differences of a run from a reference, and where they occur.
#[derive(Debug, Default)]
struct Errors {
    theta: (f64, f64),
    phi: (f64, f64),
    psi: (f64, f64),
    psi_dot: (f64, f64),
}

impl Errors {
    /// Max |difference| at every communication point: theta, phi and psi (the angles
    /// modulo 2 pi) in rad, psi_dot in rad/s.
    fn between(run: &Run, reference: &Reference) -> Self {
        let mut errors = Errors::default();
        for (k, &t) in run.time.iter().enumerate() {
            let r = reference.states[k];
            for (max, e) in [
                (&mut errors.theta, (run.theta[k] - r[0]).abs()),
                (&mut errors.phi, angle_diff(run.phi[k], r[1])),
                (&mut errors.psi, angle_diff(run.psi[k], r[2])),
                (
                    &mut errors.psi_dot,
                    (run.psi_dot[k] - reference.psi_dot[k]).abs(),
                ),
            ] {
                assert!(e.is_finite(), "non-finite output at t = {t}");
                if e > max.0 {
                    *max = (e, t);
                }
            }
        }
        errors
    }

    fn max(&self) -> f64 {
        self.theta
            .0
            .max(self.phi.0)
            .max(self.psi.0)
            .max(self.psi_dot.0)
    }
}

impl std::fmt::Display for Errors {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "theta {:.3e} (t = {:.2}), phi {:.3e} (t = {:.2}), psi {:.3e} (t = {:.2}), \
             psi_dot {:.3e} (t = {:.2})",
            self.theta.0,
            self.theta.1,
            self.phi.0,
            self.phi.1,
            self.psi.0,
            self.psi.1,
            self.psi_dot.0,
            self.psi_dot.1
        )
    }
}

/// Runs the FMU for 10 s, compares every communication point with the reference and
/// returns the run.
fn check_against_reference(label: &str, kite: Kite, input: Input) -> Run {
    const LIMIT: f64 = 1e-6;
    let run = run_fmu(&kite, input, 10.0);
    let fine = reference(&kite, input, &run.time, REFERENCE_TOL);
    // The reference at a 100 times looser tolerance agrees far below LIMIT: it has
    // converged, and its own error is no part of the differences below.
    let coarse = reference(&kite, input, &run.time, 100.0 * REFERENCE_TOL);
    let self_check = fine
        .states
        .iter()
        .zip(&coarse.states)
        .flat_map(|(f, c)| (0..3).map(move |i| (f[i] - c[i]).abs()))
        .fold(0.0, f64::max);
    assert!(
        self_check < 1e-8,
        "{label}: reference not converged: {self_check:e}"
    );
    let lowest = fine
        .states
        .iter()
        .map(|s| Kite::height(*s))
        .fold(f64::INFINITY, f64::min);
    assert!(
        lowest > 0.0,
        "{label}: the reference kite touches the ground"
    );
    for (k, &t) in run.time.iter().enumerate() {
        assert_eq!(
            run.u_delayed[k], fine.u_delayed[k],
            "{label}: u(t - tau) acting from t = {t}"
        );
    }
    let errors = Errors::between(&run, &fine);
    let last = run.time.len() - 1;
    println!(
        "{label} (u = {}, tau = {}): max |FMU - reference| over {} points: {errors}; \
         at t = {}: theta {:.3e}; reference self-check {self_check:.1e}; lowest height \
         {lowest:.3} L; limit {LIMIT:e}",
        input.spec(),
        kite.tau,
        run.time.len(),
        run.time[last],
        (run.theta[last] - fine.states[last][0]).abs(),
    );
    assert!(
        errors.max() <= LIMIT,
        "{label}: the FMU departs from the reference by more than {LIMIT:e}: {errors}"
    );
    run
}

// ---------------------------------------------------------------------------------------
// Tests.

/// The reference integrator itself reproduces the closed-form climb of Eq. 1a (u = 0,
/// psi = 0), so that the comparisons below measure the FMU, not the reference.
#[test]
fn reference_integrator_reproduces_closed_form_eq1a_climb() {
    let kite = Kite::default();
    let times: Vec<f64> = (0..=2000).map(|k| k as f64 * H).collect();
    let reference = reference(&kite, Input::Const(0.0), &times, REFERENCE_TOL);
    let error = times
        .iter()
        .zip(&reference.states)
        .map(|(t, s)| (s[0] - closed_form_climb(&kite, *t)).abs())
        .fold(0.0, f64::max);
    println!("reference vs closed-form climb over 60 s: max |theta error| {error:.3e}");
    assert!(error < 1e-10, "{error:e}");
}

/// Eq. 1 with a constant input: the delayed input is u from the start (the value at
/// initialization, not the start value 0 of `u`), so this pins Eq. 1a-1c and Eq. 2
/// themselves. (A constant 0.02 from the default start turns the kite into the ground
/// within 6 s; from theta0 = 1, psi0 = -1 it turns back up.)
#[test]
fn eq1_matches_reference_for_constant_input() {
    check_against_reference("constant", Kite::default(), Input::Const(0.005));
    let turned = Kite {
        theta0: 1.0,
        psi0: -1.0,
        ..Kite::default()
    };
    check_against_reference("constant, turned start", turned, Input::Const(0.02));
}

/// Eq. 1 with a sinusoidal input delayed by tau = 0.18 s = 6 h: every delayed switch
/// falls on a communication point.
#[test]
fn eq1_delayed_input_matches_reference_for_sine_with_tau_multiple_of_h() {
    let input = Input::Sine {
        amplitude: 0.05,
        frequency: 0.3,
    };
    let kite = Kite::default();
    let run = check_against_reference("sine, tau = 6 h", kite, input);
    // The comparison resolves the delay: the reference with a delay one step shorter or
    // longer is far from the FMU.
    for tau in [kite.tau - H, kite.tau + H] {
        let other = Kite { tau, ..kite };
        let errors = Errors::between(&run, &reference(&other, input, &run.time, REFERENCE_TOL));
        println!("  vs the reference with tau = {tau}: {errors}");
        assert!(errors.max() > 1e-3, "tau = {tau}: {errors}");
    }
}

/// Eq. 1 with a sinusoidal input delayed by tau = 0.1 s, not a multiple of h = 0.03 s:
/// the delayed input switches inside every step.
#[test]
fn eq1_delayed_input_matches_reference_for_sine_with_switches_inside_steps() {
    let kite = Kite {
        tau: 0.1,
        ..Kite::default()
    };
    let input = Input::Sine {
        amplitude: 0.05,
        frequency: 0.3,
    };
    check_against_reference("sine, tau = 0.1", kite, input);
}

/// A step in u delayed by tau = 0.1 s: one discontinuity of Eq. 1c inside a step
/// (at 1.6 s, inside [1.59, 1.62)), from a non-trivial initial state. Before tau the
/// delayed input is u(t0) = -0.02, not the start value 0 of `u`.
#[test]
fn eq1_delayed_input_matches_reference_for_step_switching_inside_a_step() {
    let kite = Kite {
        tau: 0.1,
        phi0: 0.2,
        psi0: 0.3,
        ..Kite::default()
    };
    let input = Input::Step {
        time: 1.5,
        before: -0.02,
        after: 0.02,
    };
    check_against_reference("step, tau = 0.1", kite, input);
}

/// Eq. 1 through two loops (a hard turn from a high start, then u = 0, with tau = 0.1):
/// psi passes pi twice, so the wrapped psi output is compared modulo 2 pi. (With the
/// default tau = 0.18 this turn ends on the ground.)
#[test]
fn eq1_matches_reference_through_loops_with_wrapped_psi() {
    let kite = Kite {
        tau: 0.1,
        theta0: 1.3,
        psi0: 2.0,
        ..Kite::default()
    };
    let input = Input::Step {
        time: 1.5,
        before: 0.3,
        after: 0.0,
    };
    let run = check_against_reference("loops", kite, input);
    let wraps = run
        .psi
        .windows(2)
        .filter(|w| (w[1] - w[0]).abs() > PI)
        .count();
    assert!(wraps >= 2, "psi wrapped {wraps} times, expected at least 2");
}

/// Eq. 1c with tau = 0: the input of each step acts over that step.
#[test]
fn eq1_matches_reference_without_delay() {
    let kite = Kite {
        tau: 0.0,
        ..Kite::default()
    };
    let input = Input::Sine {
        amplitude: 0.05,
        frequency: 0.3,
    };
    check_against_reference("sine, tau = 0", kite, input);
}

/// Eq. 1a-1b with u = 0 and psi = 0: phi_dot = 0 exactly, so phi stays phi0, psi stays 0,
/// and theta climbs (in closed form) to the equilibrium tan(theta) = E.
#[test]
fn eq1_zero_input_climbs_to_tan_theta_equal_e_with_phi_constant() {
    let kite = Kite {
        phi0: 0.3,
        ..Kite::default()
    };
    let run = run_fmu(&kite, Input::Const(0.0), 60.0);
    let mut closed_form_error = 0.0_f64;
    for k in 0..run.time.len() {
        let t = run.time[k];
        assert_eq!(run.phi[k], kite.phi0, "phi at t = {t}");
        assert_eq!(run.psi[k], 0.0, "psi at t = {t}");
        assert_eq!(run.psi_dot[k], 0.0, "psi_dot at t = {t}");
        closed_form_error =
            closed_form_error.max((run.theta[k] - closed_form_climb(&kite, t)).abs());
    }
    let last = run.time.len() - 1;
    let equilibrium = kite.e.atan();
    let final_error = (run.theta[last] - equilibrium).abs();
    println!(
        "climb, u = 0, phi0 = 0.3: theta(60 s) - atan(E) = {:.3e}; max |theta - closed \
         form| over {} points {closed_form_error:.3e}",
        run.theta[last] - equilibrium,
        run.time.len()
    );
    assert!(final_error <= 1e-6, "theta(60 s) {}", run.theta[last]);
    assert!(closed_form_error <= 1e-6, "{closed_form_error:e}");
    // The climb is not over early: at 1 s theta is still well below the equilibrium.
    let one_second = run.time.iter().position(|t| *t >= 1.0).unwrap();
    assert!(run.theta[one_second] < equilibrium - 0.1);
}

/// Eq. 1c's delay: after a step in u at T, psi_dot stays exactly what Eq. 1c gives with
/// u = 0 (here 0, since psi = 0) until T + tau, and jumps there to w E cos(theta) g du.
fn check_psi_dot_jumps_tau_after_step(tau: f64) {
    let kite = Kite {
        tau,
        ..Kite::default()
    };
    let (t_step, du) = (1.5, 0.1);
    let input = Input::Step {
        time: t_step,
        before: 0.0,
        after: du,
    };
    let run = run_fmu(&kite, input, 3.0);
    let first = run
        .psi_dot
        .iter()
        .position(|p| p.abs() > 1e-12)
        .expect("psi_dot never changes");
    let switch = run.time[first];
    for k in 0..first {
        let t = run.time[k];
        assert_eq!(run.psi_dot[k], 0.0, "psi_dot at t = {t}");
        assert_eq!(run.psi[k], 0.0, "psi at t = {t}");
        assert_eq!(run.u_delayed[k], 0.0, "u_delayed at t = {t}");
    }
    // At the switch psi is still 0 (phi_dot = 0), so Eq. 1c is w_bar g du alone.
    assert_eq!(run.psi[first], 0.0);
    assert_eq!(run.u_delayed[first], du);
    let expected = kite.w * kite.e * run.theta[first].cos() * kite.g * du;
    println!(
        "step at {t_step} s, tau = {tau}: psi_dot first nonzero at t = {switch} (T + tau = {}), \
         value {} vs w E cos(theta) g du = {expected} (diff {:.1e})",
        t_step + tau,
        run.psi_dot[first],
        (run.psi_dot[first] - expected).abs()
    );
    assert!(
        (switch - (t_step + tau)).abs() <= 1e-9,
        "psi_dot changes at {switch}, not at T + tau = {}",
        t_step + tau
    );
    assert!(
        (run.psi_dot[first] - expected).abs() <= 1e-12,
        "psi_dot {} vs {expected}",
        run.psi_dot[first]
    );
}

#[test]
fn eq1c_psi_dot_jumps_exactly_tau_after_a_step_in_u_with_tau_6h() {
    check_psi_dot_jumps_tau_after_step(0.18);
}

#[test]
fn eq1c_psi_dot_jumps_exactly_tau_after_a_step_in_u_with_tau_3h() {
    check_psi_dot_jumps_tau_after_step(0.09);
}
