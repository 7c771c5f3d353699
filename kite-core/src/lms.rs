//! The adaptive turn-rate law, Eq. 5-8: an FIR filter over delayed inputs whose weights a
//! (normalised) LMS algorithm adapts to the measured corrected turn rate.
//!
//! Decisions beyond the paper, each for a stated reason:
//! - **Airspeed scaling.** Eq. 5 says the corrected turn rate is `w̄_k g u_{k-N_d}`: the gain
//!   `w̄_k = w E cos θ_k` (Eq. 2) changes with every position. The filter here models
//!   `ψ̄̇_k / ŵ̄_k = h^T u_k`, with `ŵ̄_k` from the fixed wind estimate, so that its weights
//!   are the steering gain `g` and its lag, which do not change along the path. With
//!   `ŵ = w`, the exact weights of the ideal model are `h = [g, 0, ..., 0]`.
//! - **Normalised LMS.** `h += μ ē u / (ε + u^T u)`: with |u| <= 0.3 the plain update of
//!   Eq. 8 takes steps of `μ |u|² ≈ 0.005 μ`, so the paper's μ learns in minutes; the
//!   normalised update makes μ the fraction of the error corrected per sample, stable for
//!   `0 < μ < 2` whatever the input scale.

use std::collections::VecDeque;

/// Regularisation of the normalised step (keeps the update finite at u = 0).
const EPSILON: f64 = 1e-4;

/// The FIR turn-rate model with its LMS adaptation.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct TurnRateLms {
    /// Weights `ĥ` [1/m per unit input].
    pub weights: Vec<f64>,
    /// Step size μ of the normalised update.
    pub mu: f64,
}

impl TurnRateLms {
    /// `l` weights, starting at `initial` (the paper starts at zero).
    pub fn new(initial: Vec<f64>, mu: f64) -> Self {
        TurnRateLms {
            weights: initial,
            mu,
        }
    }

    /// The filter length `l`.
    pub fn len(&self) -> usize {
        self.weights.len()
    }

    /// Whether the filter has no weights.
    pub fn is_empty(&self) -> bool {
        self.weights.is_empty()
    }

    /// Eq. 6: the modelled `ψ̄̇ / ŵ̄` for the lifted regressor `regressor[i] = u_{k-N_d-i}`.
    pub fn predict(&self, regressor: &[f64]) -> f64 {
        self.weights.iter().zip(regressor).map(|(h, u)| h * u).sum()
    }

    /// [`TurnRateLms::predict`] on `history.regressor(lag, self.len())`, without building
    /// the regressor (the same products summed in the same order).
    pub fn turn(&self, history: &InputHistory, lag: usize) -> f64 {
        self.weights
            .iter()
            .zip(history.since(lag))
            .map(|(h, u)| h * u)
            .sum()
    }

    /// Eq. 7-8 (normalised): adapts to the target `ψ̄̇_k / ŵ̄_k` and returns the error before
    /// the update.
    pub fn update(&mut self, regressor: &[f64], target: f64) -> f64 {
        let error = target - self.predict(regressor);
        let energy: f64 = regressor.iter().map(|u| u * u).sum();
        let gain = self.mu * error / (EPSILON + energy);
        for (h, u) in self.weights.iter_mut().zip(regressor) {
            *h += gain * u;
        }
        error
    }
}

/// The inputs the controller has commanded, newest first: `history[j] = u_{k-1-j}`.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct InputHistory {
    inputs: VecDeque<f64>,
    capacity: usize,
}

impl InputHistory {
    /// Keeps `capacity` inputs; older ones (and the time before the first) read `initial`.
    pub fn new(capacity: usize, initial: f64) -> Self {
        InputHistory {
            inputs: std::iter::repeat_n(initial, capacity.max(1)).collect(),
            capacity: capacity.max(1),
        }
    }

    /// Records `u_k` once it is commanded.
    pub fn push(&mut self, u: f64) {
        self.inputs.push_front(u);
        self.inputs.truncate(self.capacity);
    }

    /// Whether it holds as many inputs as it keeps (always, unless restored from bad bytes).
    pub fn is_full(&self) -> bool {
        self.inputs.len() == self.capacity && self.capacity >= 1
    }

    /// How many inputs it keeps.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// `u_{k-1-j}`: `j = 0` is the last command.
    pub fn ago(&self, j: usize) -> f64 {
        self.inputs
            .get(j)
            .or(self.inputs.back())
            .copied()
            .unwrap_or_default()
    }

    /// The lifted regressor of Eq. 6 `[u_{k-1-lag}, ..., u_{k-1-lag-l+1}]`: the inputs
    /// that act, delayed by `N_d` samples, over the interval `[t_{k-1+N_d-lag}, t_{k+N_d-lag})`.
    /// `lag = N_d` is the interval just finished (the LMS update); `lag = N_d - 1 - j` the
    /// j-th interval of the prediction.
    pub fn regressor(&self, lag: usize, l: usize) -> Vec<f64> {
        self.since(lag).take(l).collect()
    }

    /// `ago(lag)`, `ago(lag + 1)`, ... without end (the oldest input repeats), read in
    /// order from the buffer rather than looked up one by one.
    pub fn since(&self, lag: usize) -> impl Iterator<Item = f64> + '_ {
        let oldest = self.inputs.back().copied().unwrap_or_default();
        self.inputs
            .range(lag.min(self.inputs.len())..)
            .copied()
            .chain(std::iter::repeat(oldest))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nlms_converges_to_a_known_fir_on_synthetic_data() {
        // y = 1.0 u_{k-3} + 0.4 u_{k-4} - 0.2 u_{k-5} (lag 2), u a small pseudo-random sequence.
        let truth = [1.0, 0.4, -0.2, 0.0, 0.0];
        let mut lms = TurnRateLms::new(vec![0.0; 5], 0.2);
        let mut history = InputHistory::new(32, 0.0);
        let mut seed = 12345u64;
        let mut last_error = f64::NAN;
        for _ in 0..3000 {
            let regressor = history.regressor(2, 5);
            let target: f64 = truth.iter().zip(&regressor).map(|(h, u)| h * u).sum();
            last_error = lms.update(&regressor, target);
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            history.push(0.3 * (((seed >> 33) as f64 / (1u64 << 31) as f64) - 1.0));
        }
        for (h, t) in lms.weights.iter().zip(truth) {
            assert!((h - t).abs() < 1e-6, "{:?}", lms.weights);
        }
        assert!(last_error.abs() < 1e-6);
    }

    #[test]
    fn plain_lms_would_step_by_mu_u_squared_the_normalised_one_by_mu() {
        // One update from zero weights with a single tap: the normalised step corrects the
        // fraction μ of the error (up to ε), whatever the input scale.
        for u in [0.01, 0.3] {
            let mut lms = TurnRateLms::new(vec![0.0], 0.5);
            lms.update(&[u], 2.0 * u);
            let corrected = lms.predict(&[u]) / (2.0 * u);
            assert!((corrected - 0.5 * u * u / (EPSILON + u * u)).abs() < 1e-12);
        }
    }

    #[test]
    fn the_lifted_regressor_starts_lag_samples_before_the_last_command() {
        let mut h = InputHistory::new(10, 0.0);
        for k in 1..=6 {
            h.push(k as f64); // u_0 = 1 ... u_5 = 6, now k = 6
        }
        // lag 1: [u_{6-1-1}, u_{6-1-2}, u_{6-1-3}] = [u_4, u_3, u_2] = [5, 4, 3]
        assert_eq!(h.regressor(1, 3), vec![5.0, 4.0, 3.0]);
        assert_eq!(h.ago(0), 6.0);
        assert_eq!(h.ago(20), 0.0, "before the first command");
        let read: Vec<f64> = h.since(4).take(9).collect();
        assert_eq!(read, (4..13).map(|j| h.ago(j)).collect::<Vec<_>>());
        assert_eq!(read, [2.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    }
}
