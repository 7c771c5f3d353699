//! The heading estimate from position (Sec. IV-A: only the line angles are measured).
//!
//! The paper differentiates θ and φ smoothly, which adds the filter's lag to the delay
//! the prediction must cover. This observer avoids the lag instead: an extended Kalman
//! filter on `(θ, φ, ψ)` whose process model is Eq. 1 driven by the controller's own
//! (delayed) commands through the adaptive turn-rate law, and whose measurements are θ and
//! φ. It needs no derivative of the measurements and weighs sensor noise against the model.

use crate::model::{wrap_angle, KiteParams, KiteState};
use crate::predict;
use nalgebra::{Matrix2, Matrix2x4, Matrix4, Matrix4x2, Vector2, Vector4};

/// The observer's noise model.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ObserverTuning {
    /// Standard deviation of the θ and φ measurements \[rad\].
    pub sigma_measurement: f64,
    /// Process noise density of θ and φ [rad²/s].
    pub q_position: f64,
    /// Process noise density of ψ [rad²/s]: how far the turn-rate law may be wrong.
    pub q_heading: f64,
    /// Process noise density of the wind scale `c` [1/s] (the wind is `c ŵ`); 0 keeps the
    /// paper's fixed wind estimate (`c = 1`). The default, 0.01, lets `c` follow a 10 %
    /// turbulence of a few seconds' correlation time.
    pub q_wind: f64,
}

impl Default for ObserverTuning {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl ObserverTuning {
    /// The defaults (the FMU's start values where it exposes them).
    pub const DEFAULT: ObserverTuning = ObserverTuning {
        sigma_measurement: 1e-3,
        q_position: 1e-6,
        q_heading: 1e-2,
        q_wind: 1e-2,
    };
}

/// An extended Kalman filter on `(θ, φ, ψ, c)`, `c` the scale of the wind estimate.
///
/// The position moves with the airspeed `c ŵ E cos θ` (Eq. 1a-1b, 2): with a wind
/// different from `ŵ` (turbulence, a wrong estimate) a filter that keeps `c = 1` can only
/// explain the speed by bending ψ. With `q_wind > 0` it estimates `c` from the speed along
/// the path instead.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct HeadingObserver {
    /// The estimate.
    pub state: KiteState,
    /// The wind scale `c`.
    pub wind_scale: f64,
    /// The covariance of `(θ, φ, ψ, c)`.
    pub covariance: Matrix4<f64>,
    /// The noise model.
    pub tuning: ObserverTuning,
}

fn to_vector(s: &KiteState, c: f64) -> Vector4<f64> {
    Vector4::new(s.theta, s.phi, s.psi, c)
}

fn to_state(v: &Vector4<f64>) -> KiteState {
    KiteState {
        theta: v[0],
        phi: v[1],
        psi: v[2],
    }
}

/// Standard deviation of the initial wind scale when it is estimated.
const SIGMA_WIND_SCALE: f64 = 0.2;

impl HeadingObserver {
    /// An observer at a first fix `(θ, φ)` with an unknown heading `psi_guess` of
    /// standard deviation `sigma_psi`.
    pub fn new(
        tuning: ObserverTuning,
        theta: f64,
        phi: f64,
        psi_guess: f64,
        sigma_psi: f64,
    ) -> Self {
        let r = tuning.sigma_measurement.powi(2);
        let sigma_c = if tuning.q_wind > 0.0 {
            SIGMA_WIND_SCALE
        } else {
            0.0
        };
        HeadingObserver {
            state: KiteState {
                theta,
                phi,
                psi: psi_guess,
            },
            wind_scale: 1.0,
            covariance: Matrix4::from_diagonal(&Vector4::new(
                r,
                r,
                sigma_psi * sigma_psi,
                sigma_c * sigma_c,
            )),
            tuning,
        }
    }

    /// Propagates the estimate over one sample with the turn law `ψ̄̇ = ŵ̄ · turn`
    /// (see [`predict::advance`], with the wind `c ŵ`) and the covariance with the
    /// model's Jacobian.
    pub fn predict(&mut self, model: &KiteParams, turn: f64, ts: f64) {
        let (next, jacobian) =
            predict::advance_with_jacobian(model, &self.state, self.wind_scale, turn, ts);
        let t = &self.tuning;
        let q = Matrix4::from_diagonal(&Vector4::new(
            t.q_position,
            t.q_position,
            t.q_heading,
            t.q_wind,
        )) * ts;
        self.state = next;
        self.covariance = jacobian * self.covariance * jacobian.transpose() + q;
    }

    /// Corrects the estimate with measured `(θ, φ)` (Joseph form, which keeps the
    /// covariance symmetric and positive).
    pub fn correct(&mut self, theta: f64, phi: f64) {
        let h = Matrix2x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
        let r = Matrix2::identity() * self.tuning.sigma_measurement.powi(2);
        let p = self.covariance;
        let s = h * p * h.transpose() + r;
        let Some(s_inv) = s.try_inverse() else {
            return;
        };
        let k: Matrix4x2<f64> = p * h.transpose() * s_inv;
        let innovation = Vector2::new(theta - self.state.theta, wrap_angle(phi - self.state.phi));
        let x = to_vector(&self.state, self.wind_scale) + k * innovation;
        self.state = to_state(&x);
        // The wind scale stays physical (a kite in the air has some wind).
        self.wind_scale = x[3].clamp(0.2, 5.0);
        let i_kh = Matrix4::identity() - k * h;
        self.covariance = i_kh * p * i_kh.transpose() + k * r * k.transpose();
    }

    /// The standard deviation of the heading estimate \[rad\].
    pub fn sigma_psi(&self) -> f64 {
        self.covariance[(2, 2)].max(0.0).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::Plant;

    #[test]
    fn with_the_wind_scale_estimated_a_wrong_wind_estimate_is_found() {
        // The true wind is 6 m/s, the estimate 7: the filter finds c = 6/7 and the heading.
        let truth = KiteParams {
            l: 25.0,
            e: 5.0,
            g: 1.2,
            w: 6.0,
        };
        let estimate = KiteParams { w: 7.0, ..truth };
        let ts = 0.03;
        let mut plant = Plant::new(
            truth,
            0.0,
            10,
            KiteState {
                theta: 0.5,
                phi: 0.0,
                psi: 1.2,
            },
            0.0,
            0.0,
        );
        let tuning = ObserverTuning {
            q_wind: 0.01,
            ..ObserverTuning::default()
        };
        let mut observer = HeadingObserver::new(tuning, 0.5, 0.0, 1.2, 0.1);
        let u = |k: usize| 0.02 * (0.5 * k as f64).sin();
        let mut worst_late: f64 = 0.0;
        for k in 0..150 {
            assert_eq!(
                plant.advance(k as f64 * ts, ts, u(k)),
                crate::plant::Advance::Flying
            );
            observer.predict(&estimate, truth.g * u(k), ts);
            observer.correct(plant.state.theta, plant.state.phi);
            if k >= 60 {
                worst_late = worst_late.max(wrap_angle(observer.state.psi - plant.state.psi).abs());
            }
        }
        assert!(
            (observer.wind_scale - 6.0 / 7.0).abs() < 0.01,
            "wind scale {}",
            observer.wind_scale
        );
        assert!(worst_late < 0.02, "heading error {worst_late}");
    }

    #[test]
    fn the_heading_converges_from_a_wrong_guess_without_lag() {
        let p = KiteParams {
            l: 25.0,
            e: 5.0,
            g: 1.2,
            w: 7.0,
        };
        let ts = 0.03;
        let start = KiteState {
            theta: 0.5,
            phi: 0.0,
            psi: 1.2,
        };
        let mut plant = Plant::new(p, 0.0, 10, start, 0.0, 0.0);
        let mut observer = HeadingObserver::new(ObserverTuning::default(), 0.5, 0.0, 0.0, 1.5);
        let u = |k: usize| 0.02 * (0.5 * k as f64).sin();
        let mut worst_late: f64 = 0.0;
        for k in 0..100 {
            let flying = plant.advance(k as f64 * ts, ts, u(k));
            assert_eq!(flying, crate::plant::Advance::Flying, "sample {k}");
            observer.predict(&p, p.g * u(k), ts);
            observer.correct(plant.state.theta, plant.state.phi);
            let error = wrap_angle(observer.state.psi - plant.state.psi).abs();
            if k >= 20 {
                worst_late = worst_late.max(error);
            }
        }
        // With the exact model and no noise the estimate locks on within 20 samples (0.06°).
        assert!(worst_late < 1e-3, "heading error after 0.6 s: {worst_late}");
    }
}
