//! The arithmetic of one controller sample, counted: the floor under its cost.
//!
//! Each block of [`Controller::step`] is counted from its code, as a formula in the sizes
//! the controller has now: the delay `N_d`, the LMS length `l`, the RK4 sub-steps, the
//! delay search's window `W`, its candidates `C` and samples between evaluations (the
//! search's evaluation is spread over them: the count is the average sample's). An
//! addition, subtraction, multiplication, division, comparison used as a `min`/`max`, or
//! square root is one arithmetic operation; nalgebra's dense products count at their
//! full size (a 4×4 by 4×4 product is 64 multiplications and 48 additions).
//! Library calls count apart: `sin_cos`, the other elementary functions (`sin`, `cos`,
//! `tan`, `atan2`, `acos`, `exp`), and `floor` (a call into libm on the baseline x86-64
//! target the FMUs are built for, which has no rounding instruction).
//!
//! The path searches (the guidance's scan for the circle's intersection, Eq. 11, and the
//! closest point of the `cross_track` output) depend on where the kite is; they are
//! counted at the sizes measured on the default flight (calls counted by temporary
//! counters in `Path::point`, the searches' sample distances, the scan's side test and
//! `sphere::distance`, over the default closed loop from 10 s to 60 s: per sample 24 path
//! points interpolated, 62 stored samples' distances, 10 side tests of the scan, 6
//! geodesic distances).
//!
//! `harness bench` divides the measured cost of a sample by what these operations cost at
//! the machine's own measured rates (independent multiply-adds, `sin_cos`, `atan2` and
//! `floor` calls).

use crate::controller::Controller;
use crate::predict;
use std::ops::{Add, Mul};

/// Operations, by kind (fractional: an average sample).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Operations {
    /// Arithmetic operations.
    pub arithmetic: f64,
    /// `sin_cos` calls.
    pub sin_cos: f64,
    /// Other elementary-function calls.
    pub elementary: f64,
    /// `floor` calls.
    pub floor: f64,
}

impl Operations {
    const fn new(arithmetic: f64, sin_cos: f64, elementary: f64) -> Self {
        Operations {
            arithmetic,
            sin_cos,
            elementary,
            floor: 0.0,
        }
    }

    const fn with_floors(self, floor: f64) -> Self {
        Operations {
            floor: self.floor + floor,
            ..self
        }
    }

    const fn arithmetic(arithmetic: f64) -> Self {
        Operations::new(arithmetic, 0.0, 0.0)
    }

    const fn plus(self, o: Operations) -> Operations {
        Operations {
            arithmetic: self.arithmetic + o.arithmetic,
            sin_cos: self.sin_cos + o.sin_cos,
            elementary: self.elementary + o.elementary,
            floor: self.floor + o.floor,
        }
    }
}

impl Add for Operations {
    type Output = Operations;
    fn add(self, o: Operations) -> Operations {
        self.plus(o)
    }
}

impl Mul<f64> for Operations {
    type Output = Operations;
    fn mul(self, n: f64) -> Operations {
        Operations {
            arithmetic: self.arithmetic * n,
            sin_cos: self.sin_cos * n,
            elementary: self.elementary * n,
            floor: self.floor * n,
        }
    }
}

/// Eq. 1 at one state (`model::rates_with_turn`): the angles' `sin_cos`, 15 operations.
const RATES: Operations = Operations::new(15.0, 2.0, 0.0);
/// `model::rk4_step_with_turn`: four rates, three stage states (6 each), the weighted
/// means and the update (8 per coordinate), `dt / 2`.
const RK4_STEP: Operations = Operations::new(
    4.0 * RATES.arithmetic + 18.0 + 24.0 + 2.0,
    4.0 * RATES.sin_cos,
    0.0,
);
/// `model::rates_jacobian`.
const JACOBIAN: f64 = 31.0;
/// A 4×4 by 4×4 product.
const PRODUCT_4X4: f64 = 112.0;
/// A 4×4 matrix by a vector.
const PRODUCT_4X4_VECTOR: f64 = 28.0;
/// An elementwise operation of 4×4 matrices.
const ELEMENTWISE_4X4: f64 = 16.0;
/// `model::rk4_step_with_jacobian`: the step, each stage's Jacobian times its tangent,
/// the three stage tangents (a scale and a sum each) and the weighted sum.
const RK4_TANGENT_STEP: Operations = Operations::new(
    RK4_STEP.arithmetic
        + 4.0 * (JACOBIAN + PRODUCT_4X4)
        + 3.0 * 2.0 * ELEMENTWISE_4X4
        + 7.0 * ELEMENTWISE_4X4,
    RK4_STEP.sin_cos,
    0.0,
);
/// `predict::substeps` (a `sin`) and the sub-step length.
const SUBSTEPS: Operations = Operations::new(10.0, 0.0, 1.0);
/// `model::wrap_angle`.
const WRAP: Operations = Operations::new(6.0, 0.0, 0.0).with_floors(1.0);
/// `HeadingObserver::correct` (Joseph form): `H P Hᵀ + R`, its inverse, the gain, the
/// update, `(I - K H) P (I - K H)ᵀ + K R Kᵀ`.
const OBSERVER_CORRECTION: Operations = Operations::new(
    88.0 + 11.0 + 80.0 + 2.0 + 16.0 + 2.0 + 64.0 + 224.0 + 88.0 + 16.0,
    0.0,
    0.0,
)
.plus(WRAP);
/// The LMS target of the interval just finished (two rates, two airspeeds).
const LMS_TARGET: Operations = Operations::new(2.0 * RATES.arithmetic + 14.0, 4.0, 4.0);
/// `delay_search::Transition::between`: one sample of the model, the midpoint, and
/// `linearise` (rates, Jacobian, `Φ = I + Ah + (Ah)²/2`, `B`).
const TRANSITION_LINEARISATION: Operations = Operations::new(
    8.0 + RATES.arithmetic
        + JACOBIAN
        + ELEMENTWISE_4X4
        + PRODUCT_4X4
        + 3.0 * ELEMENTWISE_4X4
        + 52.0,
    2.0,
    0.0,
);
/// Per window sample of an evaluation: the corrections' recursion (`Φ q + B τ + c`, two
/// wraps), the measured rows, the sensitivity `Φ S`, the rows' `GᵀG`, `Gᵀy`, `yᵀy`; the
/// adjoint's step `Λ Φ + M` (5×3 by 3×3, two columns added) and its weights `Λ B`.
const SEARCH_PER_WINDOW_SAMPLE: Operations = Operations::arithmetic(
    PRODUCT_4X4_VECTOR + 26.0 + 12.0 + PRODUCT_4X4 + 80.0 + 4.0 + 75.0 + 10.0 + 25.0,
)
.with_floors(3.0);
/// Per candidate and window sample: the response `Φ b + B u` in (θ, φ, ψ), its `bᵀb`
/// over the two measured rows, and the weighted inputs of `Gᵀb` and `bᵀy` (five).
const SEARCH_PER_CANDIDATE_SAMPLE: f64 = 21.0 + 4.0 + 10.0;
/// Per candidate: its gain's Schur complement and residual (the coupling times `L⁻¹`
/// and `L⁻ᵀ`, 28 each, where two triangular solves were 32), its score and gain updates,
/// its share of the confidence (an `exp`).
const SEARCH_PER_CANDIDATE: Operations = Operations::new(154.0 + 10.0 + 2.0, 0.0, 1.0);
/// Per evaluation: the priors' inverse, the state block's Cholesky factor and its solve,
/// `L⁻¹` (30, its structure counted), the residual variance, the forgetting factors (two
/// `exp`).
const SEARCH_PER_EVALUATION: Operations = Operations::new(350.0, 0.0, 2.0);
/// Both velocity angles (Eq. 3: `sin`, `cos`, `tan`, `atan2` each), the steering law and
/// its filter, the output's rates and the wrapped headings.
const OUTPUTS_AND_STEERING: Operations = Operations::new(
    2.0 * 3.0 + 16.0 + RATES.arithmetic + 2.0 * 6.0,
    2.0,
    2.0 * 4.0,
)
.with_floors(3.0);
/// The path searches at the default flight's measured sizes (see the module
/// documentation): 24 interpolated points (25 operations and two `floor` each), 62
/// stored samples' distances (10), 10 side tests (7), 6 geodesic distances (20 and an
/// `atan2`), the heading towards the VTP (15, three `sin_cos`, three others), two
/// positions (3 and two `sin_cos`) and the cross-track's side (34).
const PATH_SEARCHES: Operations = Operations::new(
    24.0 * 25.0 + 62.0 * 10.0 + 10.0 * 7.0 + 6.0 * 20.0 + 15.0 + 2.0 * 3.0 + 34.0,
    3.0 + 2.0 * 2.0,
    6.0 + 3.0,
)
.with_floors(24.0 * 2.0);

/// The operations of the controller's next sample, counted for its present sizes (the
/// sub-steps at its present estimate). A controller without its observer or its delay
/// search counts without them.
pub fn controller_sample(controller: &Controller) -> Operations {
    let config = &controller.config;
    let ts = config.ts;
    let l = controller.lms.len() as f64;
    let model = controller.flight_model();
    let turn = controller.lms.turn(&controller.history, controller.n_d);
    let substeps =
        |state: &crate::model::KiteState| f64::from(predict::substeps(&model, state, turn, ts));
    let lms_turn = Operations::arithmetic(2.0 * l);
    let mut total = OUTPUTS_AND_STEERING + PATH_SEARCHES;
    // The LMS: its update (prediction, energy, step) and the turns read by the observer,
    // the delay search and the outputs.
    total = total + Operations::arithmetic(6.0 * l + 3.0) + lms_turn * 3.0 + LMS_TARGET;
    if let Some(observer) = controller
        .observer
        .as_ref()
        .filter(|_| !config.use_measured_heading)
    {
        let n = substeps(&observer.state);
        total = total
            + SUBSTEPS
            + RK4_TANGENT_STEP * n
            + Operations::arithmetic(2.0 * PRODUCT_4X4 + 2.0 * ELEMENTWISE_4X4)
            + OBSERVER_CORRECTION;
    }
    let estimate = controller.observer.as_ref().map_or(
        crate::model::KiteState {
            theta: 0.5,
            phi: 0.0,
            psi: 0.0,
        },
        |o| o.state,
    );
    let n = substeps(&estimate);
    if config.delay_compensation {
        let samples = (controller.n_d + config.prediction_extra) as f64;
        total = total + (SUBSTEPS + RK4_STEP * n + lms_turn) * samples;
    }
    if let Some(search) = &controller.search {
        let (w, c) = (search.window as f64, search.scores.len() as f64);
        let evaluation = SEARCH_PER_EVALUATION
            + SEARCH_PER_WINDOW_SAMPLE * w
            + Operations::arithmetic(SEARCH_PER_CANDIDATE_SAMPLE * c * w)
            + SEARCH_PER_CANDIDATE * c;
        // Every sample: the transition to the new sample, and the best candidate for the
        // `delay_best` output (a comparison per candidate).
        total = total
            + SUBSTEPS
            + RK4_STEP * n
            + TRANSITION_LINEARISATION
            + Operations::arithmetic(c)
            + evaluation * (1.0 / search.every as f64);
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::ControllerConfig;
    use crate::path::{FigureEight, Path};

    /// The default controller's count, summed by hand from the blocks' counts above: checks
    /// which blocks the count composes, how often, and with which sizes (l = 20, N_d = 9
    /// at the start, one sub-step, W = 15 samples, C = 21 candidates, an evaluation every 3
    /// samples). The blocks' own counts are read from their code.
    #[test]
    fn the_default_sample_counts_as_the_formulas_say() {
        let path = Path::figure_eight(&FigureEight::default()).unwrap();
        let mut controller = Controller::new(ControllerConfig::default(), path).unwrap();
        // The observer from the second fix on.
        for theta in [0.5, 0.5001] {
            controller.step(&crate::controller::Measurement {
                theta,
                phi: 0.0,
                psi: f64::NAN,
                psi_dot: f64::NAN,
            });
        }
        let search = controller.search.as_ref().unwrap();
        assert_eq!(
            (search.window, search.scores.len(), search.every),
            (15, 21, 3)
        );
        assert_eq!((controller.lms.len(), controller.n_d), (20, 9));
        let counted = controller_sample(&controller);
        // Outputs 49 + paths 1465 + LMS 123 + 120 + 44 + observer 10 + 884 + 256 + 597,
        // prediction 9 × (10 + 104 + 40), search 10 + 104 + 282 + 21 + (350 + 15 × 372 +
        // 21 × 15 × 35 + 21 × 166) / 3 (Eq. 1 at one state: 15 operations).
        let by_hand = 49.0
            + 1465.0
            + 123.0
            + 120.0
            + 44.0
            + 10.0
            + 884.0
            + 256.0
            + 597.0
            + 9.0 * 154.0
            + 10.0
            + 104.0
            + 282.0
            + 21.0
            + (350.0 + 15.0 * 372.0 + 21.0 * 15.0 * 35.0 + 21.0 * 166.0) / 3.0;
        assert!(
            (counted.arithmetic - by_hand).abs() < 1e-9,
            "{counted:?} vs {by_hand}"
        );
        // sin_cos: outputs 2, paths 7, target 4, observer 8, prediction 72, search 8 + 2.
        assert!((counted.sin_cos - 103.0).abs() < 1e-9, "{counted:?}");
        // Others: outputs 8, paths 9, target 4, observer 1, prediction 9, search 1 +
        // (21 + 2) / 3; floors: outputs 3, paths 48, observer 1, search 15 × 3 / 3.
        assert!(
            (counted.elementary - (32.0 + 23.0 / 3.0)).abs() < 1e-9,
            "{counted:?}"
        );
        assert!((counted.floor - 67.0).abs() < 1e-9, "{counted:?}");
    }
}
