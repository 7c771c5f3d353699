//! The effective loop delay, found on-line: the number of samples `N_d` after which a
//! command starts to turn the kite (Eq. 5), chosen among candidates by how well each
//! explains the measured positions over a sliding window (multiple-model selection).
//!
//! The paper identifies `N_d` offline (Eq. 17) from differentiated headings. Here the
//! evidence is the measured θ, φ themselves, which position noise does not swamp the way it
//! swamps a twice-differentiated heading: over a window of `W` samples a wrong delay shifts
//! the turns in time and moves the kite by degrees, against sensor noise of a fraction of
//! one.
//!
//! **One evaluation** (every `every` samples, on the last `W` samples):
//! 1. Eq. 1 is linearised about the observer's estimates `x̂_i = (θ, φ, ψ, c)` of the
//!    window, sample by sample (the sample maps' Jacobians `Φ_i`, `B_i`), with the turns
//!    `τ_i` its model flew and the corrections the measurements made to it. The estimates
//!    follow the measurements whatever the delay in use, so the candidate that is right
//!    stays close to them, where the linearisation holds.
//! 2. For every candidate delay `n`, the positions it predicts are the estimates plus the
//!    linear response to its own turns `α u_{k-n}` in place of the model's. Its free
//!    parameters, the start state `(θ, φ, ψ, c)` and the turn gain `α`, are fitted to the
//!    measured positions by least squares with weak priors (the observer's covariance,
//!    inflated, and `g`). The fitted start state makes the score independent of the
//!    observer's own errors, which were made with the delay in use and would otherwise
//!    confirm it.
//! 3. The residual sum of squares, divided by the residual variance of the best candidate
//!    (estimated, so that a wrong `observer_sigma` does not matter), is the candidate's
//!    negative log-likelihood for the window; the scores add up with a forgetting time.
//!
//! **Selection.** The delay in use changes only when another candidate's accumulated
//! log-likelihood beats it by [`DelaySearchTuning::switch_threshold`] (hysteresis: no
//! chatter between two delays that fit alike). The confidence is the posterior probability
//! of the delay in use under a flat prior. A window in which the input does not change
//! gives every candidate the same score and changes nothing.
//!
//! What the search finds is the delay that matters to the prediction: the physical delay
//! plus what acts like one (a steering lag, a master that adds a sample).

use crate::lms::InputHistory;
use crate::model::{self, KiteParams, KiteState};
use crate::trig;
use nalgebra::{Matrix3, Matrix4, Matrix5x3, Vector3, Vector4, Vector5};
use std::collections::VecDeque;
use std::ops::AddAssign;

/// One candidate's fit to a window.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Fit {
    /// Residual sum of squares \[rad²\].
    sse: f64,
    /// The fitted turn gain `α`.
    gain: f64,
    /// Degrees of freedom of the residual.
    dof: f64,
}

impl Fit {
    /// A fit that failed (its normal equations not positive definite).
    fn unusable(g: f64, dof: f64) -> Self {
        Fit {
            sse: f64::INFINITY,
            gain: g,
            dof,
        }
    }

    fn usable(&self) -> bool {
        self.sse.is_finite() && self.gain.is_finite()
    }
}

/// The search's tuning, in seconds where it is a time.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct DelaySearchTuning {
    /// Length of the sliding window \[s\].
    pub window: f64,
    /// Time between evaluations \[s\].
    pub every: f64,
    /// Time constant of the scores' forgetting \[s\].
    pub memory: f64,
    /// Time constant of the average of each candidate's fitted turn gain \[s\].
    pub gain_memory: f64,
    /// Log-likelihood by which a candidate must beat the delay in use to replace it.
    pub switch_threshold: f64,
    /// Prior standard deviation of the turn gain `α`, relative to `g`.
    pub sigma_gain: f64,
    /// Least prior standard deviation of the start heading \[rad\].
    pub sigma_heading: f64,
    /// Least prior standard deviation of the start wind scale.
    pub sigma_wind_scale: f64,
}

impl Default for DelaySearchTuning {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl DelaySearchTuning {
    /// The defaults (the FMU's start values where it exposes them).
    pub const DEFAULT: DelaySearchTuning = DelaySearchTuning {
        window: 0.45,
        every: 0.09,
        memory: 3.0,
        gain_memory: 10.0,
        switch_threshold: 4.0,
        sigma_gain: 0.5,
        sigma_heading: 0.1,
        sigma_wind_scale: 0.1,
    };
}

/// What the search keeps of one sample: the observer's estimate after its correction
/// and the measurement, if the sample had one.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct WindowSample {
    /// `(θ, φ, ψ, c)`.
    pub state: Vector4<f64>,
    /// Its covariance.
    pub covariance: Matrix4<f64>,
    /// The measured `(θ, φ)`.
    pub measured: Option<(f64, f64)>,
    /// The turn `h^T u` (Eq. 6) the observer's model flew over the interval that ends at
    /// this sample.
    pub turn: f64,
}

/// The model's step from one window sample to the next, as the fit linearises it: the
/// observer's model run from the earlier estimate (`prior`), and the step's Jacobians at
/// the midpoint (`phi`, `b`; see `linearise`). It depends only on the two samples, so it is
/// computed once, when the later one is recorded.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Transition {
    /// The earlier estimate run over the step.
    pub prior: Vector4<f64>,
    /// `Φ`, the step's Jacobian in the state.
    pub phi: Matrix4<f64>,
    /// `B`, its response to the turn.
    pub b: Vector4<f64>,
}

impl Transition {
    fn between(model: &KiteParams, from: &WindowSample, to: &WindowSample, h: f64) -> Self {
        let prior = step(model, &from.state, to.turn, h);
        let (phi, b) = linearise(model, &(0.5 * (from.state + prior)), to.turn, h);
        Transition { prior, phi, b }
    }
}

/// The on-line delay search (see the module documentation).
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct DelaySearch {
    /// The model: L, E and `ŵ` (its `g` is the gain prior).
    pub model: KiteParams,
    /// Sample period \[s\].
    pub ts: f64,
    /// The least and the greatest candidate \[samples\].
    pub n_min: usize,
    /// See `n_min`.
    pub n_max: usize,
    /// Samples between candidates (1 unless the range holds more than [`MAX_CANDIDATES`]).
    pub stride: usize,
    /// Window length \[samples\].
    pub window: usize,
    /// Samples between evaluations.
    pub every: usize,
    /// The tuning it was made with.
    pub tuning: DelaySearchTuning,
    /// The last `window + 1` samples, oldest first.
    pub samples: VecDeque<WindowSample>,
    /// `transitions[i]`: from `samples[i]` to `samples[i + 1]`.
    pub(crate) transitions: VecDeque<Transition>,
    /// Accumulated negative log-likelihood of each candidate.
    pub scores: Vec<f64>,
    /// Each candidate's turn gain `α`: its fits averaged over
    /// [`DelaySearchTuning::gain_memory`], from `g`.
    pub gains: Vec<f64>,
    /// Residual variance per coordinate of the best candidate \[rad²\].
    pub noise_variance: f64,
    /// [`DelaySearch::confidence`], computed when the scores change (the controller
    /// reports it every sample).
    confidence: f64,
    /// The delay in use \[samples\].
    pub in_use: usize,
    /// Samples recorded since the last evaluation.
    pub since: usize,
    /// Evaluations done.
    pub evaluations: u64,
    /// Times the delay in use changed.
    pub switches: u64,
}

/// Sensor noise below this is taken as this \[rad\]: keeps the likelihoods finite on
/// noise-free data.
const MIN_SIGMA: f64 = 1e-5;

/// The most candidates scored: a wider range (in samples) is searched with a stride (up to
/// the last multiple of it within the range).
pub const MAX_CANDIDATES: usize = 41;

/// The residual variance is taken as at most this \[rad²\]: a fit worse than 1 rad is no
/// fit, and keeps the scores' scale finite.
pub const MAX_VARIANCE: f64 = 1.0;

/// A fitted turn gain `α` is kept within `[g / GAIN_RANGE, g · GAIN_RANGE]`: a kite
/// steers the way `g` says, at some rate near it.
pub const GAIN_RANGE: f64 = 10.0;

/// The confidence from which a delay in use at an end of the range counts as found there.
const EDGE_CONFIDENCE: f64 = 0.9;

/// The parameters each candidate fits: the start state `(θ, φ, ψ, c)` and the gain.
pub const PARAMETERS: usize = 5;

/// The fewest samples in a window, whatever the sample period.
const MIN_WINDOW: usize = 8;

impl DelaySearch {
    /// A search over `n_min ..= n_max` samples (with a stride if that is more than
    /// [`MAX_CANDIDATES`]) starting at the candidate nearest `n_start`;
    /// `sigma_measurement` \[rad\] is the first guess of the residual's standard deviation.
    pub fn new(
        model: KiteParams,
        ts: f64,
        n_min: usize,
        n_max: usize,
        n_start: usize,
        sigma_measurement: f64,
        tuning: DelaySearchTuning,
    ) -> Self {
        let span = n_max.saturating_sub(n_min);
        let stride = span.div_ceil(MAX_CANDIDATES - 1).max(1);
        let n_max = n_min + stride * (span / stride);
        let window = ((tuning.window / ts).round() as usize).max(MIN_WINDOW);
        let every = ((tuning.every / ts).round() as usize).clamp(1, window);
        let n_start =
            n_min + stride * ((n_start.clamp(n_min, n_max) - n_min + stride / 2) / stride);
        DelaySearch {
            model,
            ts,
            n_min,
            n_max,
            stride,
            window,
            every,
            tuning,
            samples: VecDeque::with_capacity(window + 1),
            transitions: VecDeque::with_capacity(window),
            scores: vec![0.0; (n_max - n_min) / stride + 1],
            gains: vec![model.g; (n_max - n_min) / stride + 1],
            noise_variance: sigma_measurement.max(MIN_SIGMA).powi(2),
            confidence: 0.0,
            in_use: n_start,
            since: 0,
            evaluations: 0,
            switches: 0,
        }
    }

    /// Checks the invariants a restored state must keep: the scores finite, >= 0 and
    /// normalised to a least of 0, the gains within [`GAIN_RANGE`] of `g`, the residual
    /// variance within its bounds, the delay in use a candidate, at most a window of
    /// samples.
    pub fn check(&self) -> Result<(), &'static str> {
        let count = (self.n_max - self.n_min) / self.stride + 1;
        let g = self.model.g;
        if self.scores.len() != count
            || self.scores.iter().any(|s| !(s.is_finite() && *s >= 0.0))
            || !self.scores.contains(&0.0)
        {
            return Err("delay search scores");
        }
        let gain_ok = |a: &f64| (g / GAIN_RANGE..=g * GAIN_RANGE).contains(a);
        if self.gains.len() != count || !self.gains.iter().all(gain_ok) {
            return Err("delay search gains");
        }
        if !(MIN_SIGMA * MIN_SIGMA..=MAX_VARIANCE).contains(&self.noise_variance) {
            return Err("delay search residual variance");
        }
        if !self.is_candidate(self.in_use) {
            return Err("delay search candidate");
        }
        if self.samples.len() > self.window + 1 {
            return Err("delay search window");
        }
        if self.confidence.to_bits() != self.posterior_of_in_use().to_bits() {
            return Err("delay search confidence");
        }
        // The transitions are the samples' (derived, saved so that a restored search
        // continues bit for bit): recomputed, they must come out the same.
        let pairs = self.samples.iter().zip(self.samples.iter().skip(1));
        if self.transitions.len() != self.samples.len().saturating_sub(1)
            || pairs
                .zip(&self.transitions)
                .any(|((from, to), t)| Transition::between(&self.model, from, to, self.ts) != *t)
        {
            return Err("delay search transitions");
        }
        Ok(())
    }

    /// Whether a measurement every `samples` samples leaves a window enough of them to
    /// score the candidates (one per fitted parameter, each with two coordinates).
    pub fn can_score_steps_of(&self, samples: usize) -> bool {
        self.window / samples.max(1) >= PARAMETERS
    }

    /// Whether `n` is one of the candidates.
    pub fn is_candidate(&self, n: usize) -> bool {
        (self.n_min..=self.n_max).contains(&n) && self.n_min + self.stride * self.index(n) == n
    }

    /// The candidates, least first.
    pub fn candidates(&self) -> impl Iterator<Item = usize> {
        (self.n_min..=self.n_max).step_by(self.stride)
    }

    fn index(&self, n: usize) -> usize {
        (n - self.n_min) / self.stride
    }

    /// Inputs the history must hold for an evaluation.
    pub fn history_needed(&self) -> usize {
        self.window + self.n_max + 1
    }

    /// Records one sample (in order, every sample, with or without a measurement).
    pub fn record(&mut self, sample: WindowSample) {
        if self.samples.len() > self.window {
            self.samples.pop_front();
            self.transitions.pop_front();
        }
        if let Some(last) = self.samples.back() {
            let transition = Transition::between(&self.model, last, &sample, self.ts);
            self.transitions.push_back(transition);
        }
        self.samples.push_back(sample);
        self.since = self.since.saturating_add(1);
    }

    /// The posterior probability of the delay in use (flat prior over the candidates).
    pub fn confidence(&self) -> f64 {
        self.confidence
    }

    /// [`DelaySearch::confidence`] from the scores.
    fn posterior_of_in_use(&self) -> f64 {
        if self.evaluations == 0 {
            return 0.0;
        }
        let best = self.scores.iter().copied().fold(f64::INFINITY, f64::min);
        let total: f64 = self.scores.iter().map(|s| trig::exp(best - s)).sum();
        trig::exp(best - self.scores[self.index(self.in_use)]) / total
    }

    /// The candidate with the best accumulated score (the delay in use on a tie, as
    /// before any evidence).
    pub fn best(&self) -> usize {
        let in_use = self.scores[self.index(self.in_use)];
        match self
            .scores
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
        {
            Some((i, score)) if *score < in_use => self.n_min + self.stride * i,
            _ => self.in_use,
        }
    }

    /// Whether the delay in use is the least (other than 0) or the greatest candidate.
    pub fn in_use_is_edge(&self) -> bool {
        (self.in_use == self.n_min && self.n_min > 0) || self.in_use == self.n_max
    }

    /// Whether the delay in use, confirmed by the evidence (confidence above 0.9), is the
    /// least (other than 0) or the greatest candidate: the true delay may lie outside the
    /// range searched.
    pub fn in_use_at_edge(&self) -> bool {
        self.in_use_is_edge() && self.evaluations > 0 && self.confidence() > EDGE_CONFIDENCE
    }

    /// The turn gain `α` fitted for the delay in use.
    pub fn gain(&self) -> f64 {
        self.gains[self.index(self.in_use)]
    }

    /// Evaluates the window when one is due; `history.ago(0)` must be the command of the
    /// sample before the newest recorded one. Returns the new delay in use when it changed.
    pub fn evaluate(&mut self, history: &InputHistory) -> Option<usize> {
        if self.since < self.every || self.samples.len() <= self.window {
            return None;
        }
        // Evaluations come every `every` samples, or later when a master's steps are longer.
        let since = std::mem::replace(&mut self.since, 0);
        let fits = self.fit_window(history)?;
        // A window the fit cannot use (a prior that is not positive definite, say, from a
        // restored state) is skipped whole rather than scored in part.
        if fits.iter().any(|f| !f.usable()) {
            return None;
        }
        let (best_sse, dof) = fits
            .iter()
            .map(|f| (f.sse, f.dof))
            .min_by(|a, b| a.0.total_cmp(&b.0))?;
        // Residual variance of the best fit, averaged over evaluations.
        let variance = (best_sse / dof).clamp(MIN_SIGMA * MIN_SIGMA, MAX_VARIANCE);
        let weight = if self.evaluations == 0 { 1.0 } else { 0.1 };
        self.noise_variance += weight * (variance - self.noise_variance);
        // Overlapping windows see each sample window/since times.
        let overlap = (self.window as f64 / since as f64).max(1.0);
        let forget = trig::exp(-(since as f64) * self.ts / self.tuning.memory);
        let gain_forget = trig::exp(-(since as f64) * self.ts / self.tuning.gain_memory);
        let evidence = |fit: &Fit| 0.5 * fit.sse / self.noise_variance / overlap;
        if !fits.iter().all(|fit| evidence(fit).is_finite()) {
            return None;
        }
        for (i, fit) in fits.iter().enumerate() {
            self.scores[i] = forget * self.scores[i] + evidence(fit);
            // The gain, a property of the kite, is averaged over a longer memory, from g:
            // the first windows' fits are biased, linearised about an observer that still
            // flies the starting delay.
            self.gains[i] += (1.0 - gain_forget) * (fit.gain - self.gains[i]);
        }
        let low = self.scores.iter().copied().fold(f64::INFINITY, f64::min);
        for score in &mut self.scores {
            *score -= low;
        }
        self.evaluations = self.evaluations.saturating_add(1);
        let best = self.best();
        let margin = self.scores[self.index(self.in_use)] - self.scores[self.index(best)];
        let switched = (best != self.in_use && margin > self.tuning.switch_threshold).then(|| {
            self.in_use = best;
            self.switches = self.switches.saturating_add(1);
            best
        });
        self.confidence = self.posterior_of_in_use();
        switched
    }

    /// Every candidate's fit to the window, or `None` when the window holds too few
    /// measurements.
    ///
    /// Each candidate's trajectory is linearised about the observer's estimates
    /// `x̂_i` (near the truth whatever the delay in use, since they follow the
    /// measurements): with the sample maps `Φ_i`, `B_i` there, the model's own turns `τ_i`
    /// and the observer's corrections `c_i = x̂_{i+1} - F(x̂_i, τ_i)`, a candidate `n` with
    /// gain `α` and start `x̂_0 + δ` is at `x̂_i + S_i δ + α b_i(n) - q_i`, where
    /// `S_{i+1} = Φ_i S_i`, `b_{i+1} = Φ_i b_i + B_i u_{i-n}` and
    /// `q_{i+1} = Φ_i q_i + B_i τ_i + c_{i+1}`.
    fn fit_window(&self, history: &InputHistory) -> Option<Vec<Fit>> {
        let w = self.window;
        let start = self.samples.front()?;
        // The inputs the window's candidates read, newest first: window sample i delayed by
        // n acts with u_{k-1-(w-1-i+n)}.
        let commands: Vec<f64> = history.since(0).take(w + self.n_max).collect();
        // Each step's (θ, φ, ψ) block of Φ and of B, and whether its end was measured: only
        // (θ, φ, ψ) respond to a turn (it does not move the wind scale: Φ's last row is the
        // identity's, B's last entry 0), so a response's fourth component stays 0 and Φ's
        // fourth column is never needed.
        let mut steps: Vec<(Matrix3<f64>, Vector3<f64>, bool)> = Vec::with_capacity(w);
        let mut y: Vec<f64> = Vec::with_capacity(2 * w);
        let mut q = Vector4::<f64>::zeros();
        for i in 0..w {
            let to = &self.samples[i + 1];
            let turn = to.turn;
            let Transition { prior, phi, b } = self.transitions[i];
            // The correction the measurement made (angles wrapped: a measured heading
            // jumps by 2π where it is wrapped).
            let mut correction = to.state - prior;
            correction[1] = model::wrap_angle(correction[1]);
            correction[2] = model::wrap_angle(correction[2]);
            q = phi * q + b * turn + correction;
            steps.push((
                phi.fixed_view::<3, 3>(0, 0).into(),
                b.fixed_rows::<3>(0).into(),
                to.measured.is_some(),
            ));
            if !q.iter().all(|v| v.is_finite()) {
                return None;
            }
            if let Some((theta, phi_m)) = to.measured {
                y.push(theta - to.state[0] + q[0]);
                y.push(model::wrap_angle(phi_m - to.state[1]) + q[1]);
            }
        }
        let rows = y.len();
        if rows < 2 * PARAMETERS {
            return None;
        }
        // Sensitivity of the measured positions to the start state.
        let mut sensitivity = Matrix4::<f64>::identity();
        let mut g_rows: Vec<Vector4<f64>> = Vec::with_capacity(rows);
        for (transition, (_, _, measured)) in self.transitions.iter().zip(&steps) {
            sensitivity = transition.phi * sensitivity;
            if *measured {
                for r in 0..2 {
                    g_rows.push(sensitivity.row(r).transpose());
                }
            }
        }
        let sums = self.responses(&steps, &g_rows, &y, &commands);
        let sigma2 = self.noise_variance;
        // Priors: the observer's covariance with floors on the heading and the wind scale
        // (it was estimated with the delay in use); the gain around g.
        let mut prior = start.covariance;
        prior[(2, 2)] = prior[(2, 2)].max(self.tuning.sigma_heading.powi(2));
        prior[(3, 3)] = prior[(3, 3)].max(self.tuning.sigma_wind_scale.powi(2));
        for i in 0..2 {
            prior[(i, i)] = prior[(i, i)].max(sigma2);
        }
        let state_precision = prior.try_inverse()?;
        let sigma_gain = self.tuning.sigma_gain * self.model.g;
        let mut gtg = Matrix4::<f64>::zeros();
        let mut gty = Vector4::<f64>::zeros();
        for (v, yr) in g_rows.iter().zip(&y) {
            gtg += v * v.transpose();
            gty += v * *yr;
        }
        let yty: f64 = y.iter().map(|v| v * v).sum();
        let dof = (rows - PARAMETERS) as f64;
        // Each candidate's normal equations in (δ, α) are [[A, c], [cᵀ, d]] [δ; α] =
        // [r; s] with the state block A and r the same for all: A is factored once and
        // eliminated (block Gaussian elimination), leaving each candidate its gain's
        // equation, the Schur complement d - cᵀA⁻¹c > 0 (positive definite as a whole).
        let state_block = gtg / sigma2 + state_precision;
        let state_rhs = gty / sigma2;
        let gain_precision = 1.0 / (sigma_gain * sigma_gain);
        let unusable = || {
            Some(
                self.candidates()
                    .map(|_| Fit::unusable(self.model.g, dof))
                    .collect(),
            )
        };
        let Some(state_factor) = state_block.cholesky() else {
            return unusable();
        };
        let state_only = state_factor.solve(&state_rhs);
        // A = L Lᵀ: with L⁻¹ once, each candidate's solves are products, no division in
        // their chain, and its Schur complement d - |L⁻¹c|² is the last pivot of the whole
        // system's Cholesky factor.
        let Some(l_inverse) = state_factor
            .l()
            .solve_lower_triangular(&Matrix4::identity())
        else {
            return unusable();
        };
        let fits = self
            .candidates()
            .zip(sums)
            .map(|(_, (gtb, btb, bty))| {
                let coupling = gtb / sigma2;
                let reduced = l_inverse * coupling;
                let along = l_inverse.tr_mul(&reduced);
                let schur = btb / sigma2 + gain_precision - reduced.norm_squared();
                if schur.is_nan() || schur <= 0.0 {
                    return Fit::unusable(self.model.g, dof);
                }
                let alpha = (bty / sigma2 + self.model.g * gain_precision
                    - coupling.dot(&state_only))
                    / schur;
                let ps = state_only - along * alpha;
                let gain = alpha.clamp(self.model.g / GAIN_RANGE, self.model.g * GAIN_RANGE);
                // |y - G δ - α b|² expanded with the sums above.
                let sse = yty - 2.0 * (ps.dot(&gty) + gain * bty)
                    + (ps.transpose() * gtg * ps)[0]
                    + 2.0 * gain * ps.dot(&gtb)
                    + gain * gain * btb;
                Fit {
                    // Rounding can make a perfect fit slightly negative; NaN stays NaN.
                    sse: if sse < 0.0 { 0.0 } else { sse },
                    gain,
                    dof,
                }
            })
            .collect();
        Some(fits)
    }

    /// Every candidate's response `b(n)` of the measured positions to its turns
    /// `u_{k-n}` with unit gain, as the sums its normal equations need: `Gᵀb`, `bᵀb`,
    /// `bᵀy` (`steps`: each step's `(θ, φ, ψ)` blocks of `Φ` and `B` and whether its end
    /// was measured; `g_rows`, `y`: the measured rows; `commands`: the inputs, newest
    /// first).
    ///
    /// `Gᵀb` and `bᵀy` are linear in the inputs: `Σ_i a_i u_{i-n}` with weights `a_i`
    /// that no candidate changes, found once by the adjoint recursion
    /// `Λ_i = M_i + Λ_{i+1} Φ_{i+1}`, `a_i = Λ_i B_i` (`M_i` maps a response at step
    /// `i`'s end to its measured rows' terms). Only `bᵀb` needs each response itself,
    /// `z_{i+1} = Φ_i z_i + B_i u_{i-n}`: the candidates run side by side, step by step,
    /// independent of one another, so that the processor overlaps their operations.
    fn responses(
        &self,
        steps: &[(Matrix3<f64>, Vector3<f64>, bool)],
        g_rows: &[Vector4<f64>],
        y: &[f64],
        commands: &[f64],
    ) -> Vec<(Vector4<f64>, f64, f64)> {
        let w = steps.len();
        // a_i: four weights of Gᵀb, one of bᵀy.
        let mut weights = vec![Vector5::<f64>::zeros(); w];
        let mut adjoint = Matrix5x3::<f64>::zeros();
        let mut row = g_rows.len();
        for i in (0..w).rev() {
            let (_, b, measured) = &steps[i];
            if let Some((phi, _, _)) = steps.get(i + 1) {
                adjoint *= phi;
            }
            if *measured {
                row -= 2;
                for r in 0..2 {
                    let mut column = adjoint.column_mut(r);
                    column.fixed_rows_mut::<4>(0).add_assign(g_rows[row + r]);
                    column[4] += y[row + r];
                }
            }
            weights[i] = adjoint * b;
        }
        let count = self.scores.len();
        debug_assert!(
            count <= MAX_CANDIDATES,
            "at most MAX_CANDIDATES, as `new` makes them"
        );
        let stride = self.stride;
        let mut z = [[0.0; MAX_CANDIDATES]; 3];
        let mut btb = [0.0; MAX_CANDIDATES];
        let mut linear = [[0.0; MAX_CANDIDATES]; 5];
        for (i, ((phi, b, measured), a)) in steps.iter().zip(&weights).enumerate() {
            // Candidate c reads u_{k-1-(w-1-i+n)} with n = n_min + c · stride.
            let inputs = &commands[w - 1 - i + self.n_min..];
            for c in 0..count {
                let u = inputs[c * stride];
                let (z0, z1, z2) = (z[0][c], z[1][c], z[2][c]);
                for r in 0..3 {
                    z[r][c] = phi[(r, 0)] * z0 + phi[(r, 1)] * z1 + phi[(r, 2)] * z2 + b[r] * u;
                }
                if *measured {
                    btb[c] += z[0][c] * z[0][c] + z[1][c] * z[1][c];
                }
                for r in 0..5 {
                    linear[r][c] += a[r] * u;
                }
            }
        }
        (0..count)
            .map(|c| {
                let gtb = Vector4::new(linear[0][c], linear[1][c], linear[2][c], linear[3][c]);
                (gtb, btb[c], linear[4][c])
            })
            .collect()
    }
}

/// One sample of Eq. 1 for `(θ, φ, ψ, c)` with the wind `c ŵ` and the turn `α u`, as the
/// observer flies it ([`crate::predict::advance`]).
fn step(model: &KiteParams, x: &Vector4<f64>, turn: f64, h: f64) -> Vector4<f64> {
    let p = KiteParams {
        w: model.w * x[3],
        ..*model
    };
    // The observer's own sample map: its correction is then measurement, not the
    // difference of two integrators.
    let s = crate::predict::advance(
        &p,
        &KiteState {
            theta: x[0],
            phi: x[1],
            psi: x[2],
        },
        turn,
        h,
    );
    Vector4::new(s.theta, s.phi, s.psi, x[3])
}

/// The sample map's Jacobians at the midpoint `x` of a step: `Φ = I + A h + (A h)² / 2`
/// with `A = ∂f/∂(θ, φ, ψ, c)` of Eq. 1 ([`model::rates_jacobian`]), and
/// `B = (I + A h / 2) ∂f/∂turn h`.
fn linearise(
    model: &KiteParams,
    x: &Vector4<f64>,
    turn: f64,
    h: f64,
) -> (Matrix4<f64>, Vector4<f64>) {
    let c = x[3];
    let p = KiteParams {
        w: model.w * c,
        ..*model
    };
    let angles = model::Angles::of(&KiteState {
        theta: x[0],
        phi: x[1],
        psi: x[2],
    });
    let rates = model::rates_at(&p, &angles, turn);
    let ah = model::rates_jacobian(&p, &angles, &rates, turn, c) * h;
    let phi = Matrix4::identity() + ah + 0.5 * ah * ah;
    // ∂ψ̇/∂turn is the airspeed w̄ (Eq. 1c, 2).
    let b = Vector4::new(0.0, 0.0, model::airspeed_at(&p, &angles) * h, 0.0);
    (phi, b + 0.5 * ah * b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::{Controller, ControllerConfig};
    use crate::path::{FigureEight, Path};
    use crate::plant::{Advance, Plant};

    fn params() -> KiteParams {
        KiteParams {
            l: 25.0,
            e: 5.0,
            g: 1.2,
            w: 7.0,
        }
    }

    /// The controller told the true delay `tau` (no search, the measured heading) and the
    /// kite with that delay, engaged on the built-in eight.
    fn told(tau: f64) -> (Controller, Plant) {
        let p = params();
        let path = Path::figure_eight(&FigureEight::default()).unwrap();
        let config = ControllerConfig {
            tau_hat: tau,
            delay_search: false,
            use_measured_heading: true,
            ..ControllerConfig::default()
        };
        let plant = Plant::new(p, tau, 10, path.engaged_state(0.0, p.e), 0.0, 0.0);
        (Controller::new(config, path).unwrap(), plant)
    }

    /// The kite flown on the built-in eight by the controller told the true delay `tau`;
    /// the search is fed the true states. Returns it after `seconds`.
    fn fly(tau: f64, seconds: f64, start_guess: usize) -> DelaySearch {
        let (p, ts) = (params(), 0.03);
        let (mut controller, mut plant) = told(tau);
        let mut search = DelaySearch::new(
            p,
            ts,
            0,
            20,
            start_guess,
            1e-3,
            DelaySearchTuning::default(),
        );
        let mut history = InputHistory::new(100, 0.0);
        for k in 0..(seconds / ts) as usize {
            let s = plant.state;
            // The heading wrapped, as a sensor gives it.
            search.record(WindowSample {
                state: Vector4::new(s.theta, s.phi, model::wrap_angle(s.psi), 1.0),
                covariance: Matrix4::from_diagonal(&Vector4::new(1e-6, 1e-6, 1e-4, 1e-4)),
                measured: Some((s.theta, s.phi)),
                turn: p.g * history.ago((tau / ts).round() as usize),
            });
            search.evaluate(&history);
            let o = plant.outputs();
            let u = controller.step(&o.measurement()).u;
            assert_eq!(plant.advance(k as f64 * ts, ts, u), Advance::Flying);
            history.push(u);
        }
        search
    }

    #[test]
    fn with_exact_states_the_true_delay_is_found() {
        for n in [0, 3, 6, 12, 14] {
            let search = fly(n as f64 * 0.03, 3.0, 9);
            println!(
                "{n}: best {} scores {:?} sigma {}",
                search.best(),
                search.scores,
                search.noise_variance.sqrt()
            );
            assert_eq!(search.in_use, n);
        }
    }

    /// Every candidate's fit by the definitions in `fit_window`'s documentation, with no
    /// elimination: the trajectory's sensitivity and each candidate's response run sample
    /// by sample in all four coordinates, the measured rows stacked into one matrix
    /// `[G b]`, and the regularised normal equations in `(δ, α)` solved whole.
    fn direct_fits(search: &DelaySearch, history: &InputHistory) -> Vec<(f64, f64)> {
        let w = search.window;
        let (samples, transitions) = (&search.samples, &search.transitions);
        let sigma2 = search.noise_variance;
        let mut q = Vector4::zeros();
        let mut sensitivity = Matrix4::identity();
        let mut rows: Vec<(Vector4<f64>, f64, usize, usize)> = Vec::new();
        for i in 0..w {
            let (to, t) = (&samples[i + 1], &transitions[i]);
            let mut correction = to.state - t.prior;
            correction[1] = model::wrap_angle(correction[1]);
            correction[2] = model::wrap_angle(correction[2]);
            q = t.phi * q + t.b * to.turn + correction;
            sensitivity = t.phi * sensitivity;
            if let Some((theta, phi)) = to.measured {
                let y = [
                    theta - to.state[0] + q[0],
                    model::wrap_angle(phi - to.state[1]) + q[1],
                ];
                for (r, y) in y.into_iter().enumerate() {
                    rows.push((sensitivity.row(r).transpose(), y, i, r));
                }
            }
        }
        let mut prior = samples[0].covariance;
        prior[(2, 2)] = prior[(2, 2)].max(search.tuning.sigma_heading.powi(2));
        prior[(3, 3)] = prior[(3, 3)].max(search.tuning.sigma_wind_scale.powi(2));
        for i in 0..2 {
            prior[(i, i)] = prior[(i, i)].max(sigma2);
        }
        let precision = prior.try_inverse().unwrap();
        let g = search.model.g;
        let sigma_gain = search.tuning.sigma_gain * g;
        search
            .candidates()
            .map(|n| {
                // The response to u_{k-n} with unit gain, all four coordinates.
                let mut z = Vector4::zeros();
                let mut response = Vec::new();
                for (i, t) in transitions.iter().enumerate() {
                    z = t.phi * z + t.b * history.ago(w - 1 - i + n);
                    response.push(z);
                }
                let h = nalgebra::DMatrix::from_fn(rows.len(), PARAMETERS, |k, c| {
                    let (sens, _, i, r) = rows[k];
                    if c < 4 {
                        sens[c]
                    } else {
                        response[i][r]
                    }
                });
                let y = nalgebra::DVector::from_fn(rows.len(), |k, _| rows[k].1);
                let mut normal = h.transpose() * &h / sigma2;
                let mut rhs = h.transpose() * &y / sigma2;
                for a in 0..4 {
                    for b in 0..4 {
                        normal[(a, b)] += precision[(a, b)];
                    }
                }
                normal[(4, 4)] += 1.0 / (sigma_gain * sigma_gain);
                rhs[4] += g / (sigma_gain * sigma_gain);
                let mut x = normal.cholesky().unwrap().solve(&rhs);
                // The gain kept within its range, the start state fitted with the gain
                // the solution had (as the search scores it).
                x[4] = x[4].clamp(g / GAIN_RANGE, g * GAIN_RANGE);
                ((y - h * &x).norm_squared(), x[4])
            })
            .collect()
    }

    #[test]
    fn each_candidates_fit_is_the_direct_least_squares_solution() {
        // 13 candidates one sample apart, and 41 of 0 to 80 samples with a stride of 2.
        for (n_min, n_max, stride) in [(2, 14, 1), (0, 80, 2)] {
            fits_match_the_direct_solution(n_min, n_max, stride);
        }
    }

    fn fits_match_the_direct_solution(n_min: usize, n_max: usize, stride: usize) {
        let (p, ts) = (params(), 0.03);
        let (mut controller, mut plant) = told(0.18);
        let mut search =
            DelaySearch::new(p, ts, n_min, n_max, 9, 1e-3, DelaySearchTuning::default());
        assert_eq!(search.stride, stride);
        let mut history = InputHistory::new(search.history_needed(), 0.0);
        let mut rng = crate::random::Stream::new(17, 3);
        let mut compared = 0;
        for k in 0..200 {
            let s = plant.state;
            // Estimates off the truth by what an observer leaves, one position in four
            // unmeasured, a wind scale that is not 1.
            let mut noise = || 1e-3 * rng.normal();
            search.record(WindowSample {
                state: Vector4::new(s.theta + noise(), s.phi + noise(), s.psi + noise(), 1.1),
                covariance: Matrix4::from_diagonal(&Vector4::new(2e-6, 3e-6, 1e-4, 4e-4)),
                measured: (k % 4 != 1).then(|| (s.theta + noise(), s.phi + noise())),
                turn: p.g * history.ago(6) * 0.9,
            });
            if k > 40 && k % 7 == 0 && search.samples.len() > search.window {
                let fits = search.fit_window(&history).unwrap();
                let direct = direct_fits(&search, &history);
                assert_eq!(fits.len(), direct.len());
                for (fit, (sse, gain)) in fits.iter().zip(&direct) {
                    let scale = sse.max(1e-12);
                    assert!((fit.sse - sse).abs() < 1e-6 * scale, "{k}: {fit:?} {sse}");
                    assert!(
                        (fit.gain - gain).abs() < 1e-8 * gain.abs(),
                        "{k}: {fit:?} {gain}"
                    );
                }
                compared += 1;
            }
            let o = plant.outputs();
            let u = controller.step(&o.measurement()).u;
            assert_eq!(plant.advance(k as f64 * ts, ts, u), Advance::Flying);
            history.push(u);
        }
        assert!(compared > 15);
    }

    #[test]
    fn a_window_without_excitation_changes_nothing() {
        // A constant input (a steady turn): every candidate explains it alike.
        let p = params();
        let ts = 0.03;
        let start = KiteState {
            theta: 0.5,
            phi: 0.0,
            psi: 0.3,
        };
        let u = 0.04;
        let mut plant = Plant::new(p, 0.0, 10, start, 0.0, u);
        let mut search = DelaySearch::new(p, ts, 0, 20, 6, 1e-3, DelaySearchTuning::default());
        let history = InputHistory::new(100, u);
        for k in 0..60 {
            let s = plant.state;
            search.record(WindowSample {
                state: Vector4::new(s.theta, s.phi, s.psi, 1.0),
                covariance: Matrix4::from_diagonal(&Vector4::new(1e-6, 1e-6, 1e-4, 1e-4)),
                measured: Some((s.theta, s.phi)),
                turn: p.g * u,
            });
            assert_eq!(search.evaluate(&history), None);
            assert_eq!(plant.advance(k as f64 * ts, ts, u), Advance::Flying);
        }
        assert!(search.evaluations > 5);
        // Identical responses give identical scores.
        assert!(
            search.scores.iter().all(|s| *s == 0.0),
            "{:?}",
            search.scores
        );
        assert_eq!(search.in_use, 6);
        assert!((search.confidence() - 1.0 / 21.0).abs() < 1e-12);
        assert!(!search.in_use_at_edge());
    }

    #[test]
    fn a_range_of_more_samples_than_candidates_is_searched_with_a_stride() {
        // 0 to 0.6 s at Ts = 5 ms is 121 delays: every third, 41 candidates.
        let search = DelaySearch::new(
            params(),
            0.005,
            0,
            120,
            37,
            1e-3,
            DelaySearchTuning::default(),
        );
        assert_eq!(search.stride, 3);
        assert_eq!(search.candidates().count(), MAX_CANDIDATES);
        assert_eq!(search.in_use, 36, "the candidate nearest 37");
        assert!(search.is_candidate(120) && search.is_candidate(0) && !search.is_candidate(37));
        assert_eq!(search.window, 90, "0.45 s");
        // At Ts = 0.1 s the window keeps its least length in samples.
        let coarse = DelaySearch::new(params(), 0.1, 0, 6, 2, 1e-3, DelaySearchTuning::default());
        assert_eq!((coarse.stride, coarse.window), (1, 8));
    }

    #[test]
    fn seeded_random_samples_never_give_a_non_finite_score_or_a_panic() {
        use crate::random::Stream;
        let mut rng = Stream::new(2026, 9);
        let mut uniform = |lo: f64, hi: f64| lo + (hi - lo) * rng.uniform();
        for case in 0..200 {
            let mut search =
                DelaySearch::new(params(), 0.03, 0, 20, 6, 1e-3, DelaySearchTuning::default());
            let mut history = InputHistory::new(search.history_needed(), 0.0);
            for _ in 0..80 {
                let scale = if case % 4 == 0 { 1e6 } else { 1.0 };
                let mut covariance = Matrix4::from_fn(|_, _| uniform(-1.0, 1.0) * scale);
                if case % 2 == 0 {
                    covariance = covariance * covariance.transpose();
                }
                search.record(WindowSample {
                    state: Vector4::new(
                        uniform(0.01, 1.56),
                        uniform(-1.5, 1.5),
                        uniform(-20.0, 20.0),
                        uniform(0.2, 5.0),
                    ),
                    covariance,
                    measured: (uniform(0.0, 1.0) < 0.8)
                        .then(|| (uniform(0.01, 1.56), uniform(-1.5, 1.5))),
                    turn: uniform(-50.0, 50.0),
                });
                search.evaluate(&history);
                history.push(uniform(-1.0, 1.0));
                assert!(
                    search.scores.iter().all(|s| s.is_finite() && *s >= 0.0),
                    "case {case}: {:?}",
                    search.scores
                );
                assert!(search.gains.iter().all(|g| g.is_finite()));
                assert!(search.noise_variance.is_finite() && search.noise_variance > 0.0);
                let c = search.confidence();
                assert!((0.0..=1.0).contains(&c), "case {case}: confidence {c}");
                assert!(search.is_candidate(search.in_use));
            }
        }
    }
}
