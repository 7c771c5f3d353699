//! The line-angle sensors of the ground station: what the controller gets instead of the
//! true θ, φ. Each measurement is the true angle `latency` seconds ago (linear
//! interpolation between communication points), plus a constant bias and Gaussian noise,
//! quantised to the encoder resolution.

use crate::random::Stream;
use std::collections::VecDeque;

const THETA_STREAM: u64 = 3;
const PHI_STREAM: u64 = 4;

/// The sensors' parameters (all zero: exact measurements).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SensorParams {
    /// Standard deviation of the noise on θ and φ \[rad\].
    pub noise_std: f64,
    /// Constant bias of θ \[rad\].
    pub bias_theta: f64,
    /// Constant bias of φ \[rad\].
    pub bias_phi: f64,
    /// Encoder resolution \[rad\]; 0: no quantisation.
    pub resolution: f64,
    /// Measurement latency \[s\].
    pub latency: f64,
}

/// The sensors' state.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Sensors {
    /// Parameters.
    pub params: SensorParams,
    /// The noise streams of θ and φ.
    pub streams: [Stream; 2],
    /// True `(t, θ, φ)` at past communication points, oldest first (for the latency).
    pub history: VecDeque<(f64, f64, f64)>,
}

impl Sensors {
    /// Sensors with noise drawn from `seed`.
    pub fn new(params: SensorParams, seed: u64) -> Self {
        Sensors {
            params,
            streams: [
                Stream::new(seed, THETA_STREAM),
                Stream::new(seed, PHI_STREAM),
            ],
            history: VecDeque::new(),
        }
    }

    /// Records the true angles at `t` and returns the measured ones.
    pub fn measure(&mut self, t: f64, theta: f64, phi: f64) -> (f64, f64) {
        let p = self.params;
        self.history.push_back((t, theta, phi));
        let (theta_l, phi_l) = if p.latency > 0.0 {
            let then = t - p.latency;
            while self.history.len() > 2 && self.history[1].0 <= then {
                self.history.pop_front();
            }
            let (t0, a0, b0) = self.history[0];
            match self.history.get(1) {
                Some(&(t1, a1, b1)) if then > t0 && t1 > t0 => {
                    let f = ((then - t0) / (t1 - t0)).min(1.0);
                    (a0 + f * (a1 - a0), b0 + f * (b1 - b0))
                }
                _ => (a0, b0),
            }
        } else {
            self.history.clear();
            (theta, phi)
        };
        let quantise = |x: f64| {
            if p.resolution > 0.0 {
                (x / p.resolution).round() * p.resolution
            } else {
                x
            }
        };
        let noisy = |x: f64, bias: f64, stream: &mut Stream| {
            if p.noise_std > 0.0 {
                x + bias + p.noise_std * stream.normal()
            } else {
                x + bias
            }
        };
        let [s_theta, s_phi] = &mut self.streams;
        (
            quantise(noisy(theta_l, p.bias_theta, s_theta)),
            quantise(noisy(phi_l, p.bias_phi, s_phi)),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_has_its_deviation_and_bias_and_is_white() {
        let params = SensorParams {
            noise_std: 0.0035,
            bias_theta: 0.01,
            ..SensorParams::default()
        };
        let mut sensors = Sensors::new(params, 9);
        let n = 100_000;
        let errors: Vec<f64> = (0..n)
            .map(|k| sensors.measure(k as f64 * 0.03, 0.5, 0.0).0 - 0.5)
            .collect();
        let mean = errors.iter().sum::<f64>() / n as f64;
        let var = errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n as f64;
        let lag1 = errors
            .windows(2)
            .map(|w| (w[0] - mean) * (w[1] - mean))
            .sum::<f64>()
            / (n as f64 * var);
        assert!((mean - 0.01).abs() < 5e-5, "bias {mean}");
        assert!((var.sqrt() - 0.0035).abs() < 5e-5, "std {}", var.sqrt());
        assert!(lag1.abs() < 0.015, "lag-1 correlation {lag1}");
    }

    #[test]
    fn latency_delays_and_the_encoder_quantises() {
        let params = SensorParams {
            latency: 0.045,
            resolution: 0.001,
            ..SensorParams::default()
        };
        let mut sensors = Sensors::new(params, 1);
        let mut last = (0.0, 0.0);
        for k in 0..20 {
            let t = k as f64 * 0.03;
            last = sensors.measure(t, 0.5 + 0.1 * t, 0.2 * t);
        }
        // At t = 0.57 the measurement is the truth at 0.525, to the 0.001 rad grid.
        let then: f64 = 0.57 - 0.045;
        assert!((last.0 - ((0.5 + 0.1 * then) / 0.001).round() * 0.001).abs() < 1e-12);
        assert!((last.1 - ((0.2 * then) / 0.001).round() * 0.001).abs() < 1e-12);
    }
}
