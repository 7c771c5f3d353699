//! The wind the realistic plant flies in: mean speed, turbulence, gusts and a slowly
//! turning direction.
//!
//! - **Turbulence**: the relative speed deviation `x` is an Ornstein-Uhlenbeck process,
//!   `dx = -x/T dt + σ sqrt(2/T) dW`, with intensity σ (`turbulence_intensity`, e.g. 0.1 =
//!   10 %) and correlation time T (`turbulence_time_constant`): stationary standard
//!   deviation σ, autocorrelation `exp(-|Δt|/T)`. It is advanced by its exact discretisation
//!   `x ← a x + σ sqrt(1 - a²) n`, `a = exp(-Δt/T)`, and starts in its stationary law.
//! - **Gusts**: "1 - cos" gusts of relative amplitude `gust_amplitude` and length
//!   `gust_duration`, starting at the events of a Poisson process of mean interval
//!   `gust_interval`.
//! - **Direction**: the wind turns at `direction_rate` [rad/s] about `e_z`, so the wind
//!   window rotates under a controller that assumes the wind along `e_x`.
//!
//! The speed is `w (1 + x + gust)`, never below zero.

use crate::random::Stream;
use crate::trig;

/// Stream numbers of the wind's random processes under the plant's seed.
const TURBULENCE_STREAM: u64 = 1;
const GUST_STREAM: u64 = 2;

/// The wind's parameters (all disturbances zero: a constant wind `w` along `e_x`).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct WindParams {
    /// Mean speed `w` [m/s].
    pub w: f64,
    /// Turbulence intensity σ [-].
    pub turbulence_intensity: f64,
    /// Turbulence correlation time T \[s\].
    pub turbulence_time_constant: f64,
    /// Gust amplitude, relative to `w` [-].
    pub gust_amplitude: f64,
    /// Mean time between gust starts \[s\].
    pub gust_interval: f64,
    /// Gust length \[s\].
    pub gust_duration: f64,
    /// Rate at which the wind direction turns about `e_z` [rad/s].
    pub direction_rate: f64,
}

impl WindParams {
    /// A steady wind of speed `w`.
    pub fn steady(w: f64) -> Self {
        WindParams {
            w,
            turbulence_intensity: 0.0,
            turbulence_time_constant: 1.0,
            gust_amplitude: 0.0,
            gust_interval: 10.0,
            gust_duration: 2.0,
            direction_rate: 0.0,
        }
    }
}

/// The wind's state.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Wind {
    /// Parameters.
    pub params: WindParams,
    /// The turbulence deviation `x`.
    pub turbulence: f64,
    /// The start of the current or next gust \[s\].
    pub gust_start: f64,
    /// The turbulence's random stream.
    pub turbulence_stream: Stream,
    /// The gusts' random stream.
    pub gust_stream: Stream,
}

/// The turbulence's first-order process over one time step: `x ← decay x + gain n` with
/// `decay = exp(-dt/T)`, `gain = σ √(1 - decay²)` and `n` a standard normal draw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TurbulenceStep {
    decay: f64,
    gain: f64,
}

impl Wind {
    /// The wind at `t0`, its random processes drawn from `seed`.
    pub fn new(params: WindParams, seed: u64, t0: f64) -> Self {
        let mut turbulence_stream = Stream::new(seed, TURBULENCE_STREAM);
        let mut gust_stream = Stream::new(seed, GUST_STREAM);
        let turbulence = if params.turbulence_intensity > 0.0 {
            params.turbulence_intensity * turbulence_stream.normal()
        } else {
            0.0
        };
        let gust_start = t0 + Self::interval(&params, &mut gust_stream);
        Wind {
            params,
            turbulence,
            gust_start,
            turbulence_stream,
            gust_stream,
        }
    }

    fn interval(params: &WindParams, stream: &mut Stream) -> f64 {
        if params.gust_amplitude == 0.0 {
            return f64::INFINITY;
        }
        -params.gust_interval * trig::ln(stream.uniform())
    }

    /// Advances the random processes from `t` to `t + dt`.
    pub fn advance(&mut self, t: f64, dt: f64) {
        let step = self.turbulence_step(dt);
        self.advance_by(t, dt, &step);
    }

    /// The turbulence's exact discretisation over `dt` (the same for every sub-step of a
    /// plant step: computed once for them).
    pub fn turbulence_step(&self, dt: f64) -> TurbulenceStep {
        let p = &self.params;
        let a = trig::exp(-dt / p.turbulence_time_constant);
        TurbulenceStep {
            decay: a,
            gain: p.turbulence_intensity * (1.0 - a * a).sqrt(),
        }
    }

    /// [`Wind::advance`] with `step` = [`Wind::turbulence_step`] of `dt`.
    pub fn advance_by(&mut self, t: f64, dt: f64, step: &TurbulenceStep) {
        let p = &self.params;
        if p.turbulence_intensity > 0.0 {
            let n = self.turbulence_stream.normal();
            self.turbulence = step.decay * self.turbulence + step.gain * n;
        }
        while self.gust_start + p.gust_duration < t + dt {
            let next = Self::interval(p, &mut self.gust_stream);
            self.gust_start += p.gust_duration + next;
        }
    }

    /// The relative gust at time `t`.
    fn gust(&self, t: f64) -> f64 {
        let p = &self.params;
        let since = t - self.gust_start;
        if p.gust_amplitude == 0.0 || !(0.0..=p.gust_duration).contains(&since) {
            return 0.0;
        }
        0.5 * p.gust_amplitude * (1.0 - trig::cos(std::f64::consts::TAU * since / p.gust_duration))
    }

    /// The wind speed at time `t` [m/s] (exactly `w` without disturbances).
    pub fn speed(&self, t: f64) -> f64 {
        let disturbance = self.turbulence + self.gust(t);
        if disturbance == 0.0 {
            self.params.w
        } else {
            (self.params.w * (1.0 + disturbance)).max(0.0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn turbulence_has_the_claimed_deviation_and_correlation_time() {
        let params = WindParams {
            turbulence_intensity: 0.1,
            turbulence_time_constant: 2.0,
            ..WindParams::steady(7.0)
        };
        let dt = 0.03;
        let mut wind = Wind::new(params, 3, 0.0);
        let n = 400_000; // 12 000 s: 6000 correlation times
        let mut x = Vec::with_capacity(n);
        for k in 0..n {
            x.push(wind.speed(k as f64 * dt) / 7.0 - 1.0);
            wind.advance(k as f64 * dt, dt);
        }
        let mean = x.iter().sum::<f64>() / n as f64;
        let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64;
        // Autocorrelation at lag T should be e^-1.
        let lag = (2.0 / dt) as usize;
        let r = x
            .windows(lag + 1)
            .map(|w| (w[0] - mean) * (w[lag] - mean))
            .sum::<f64>()
            / ((n - lag) as f64 * var);
        // With 6000 correlation times the standard errors are about σ/sqrt(3000) for the
        // mean and a few percent for the variance and the correlation.
        assert!(mean.abs() < 0.006, "mean {mean}");
        assert!((var.sqrt() - 0.1).abs() < 0.005, "std {}", var.sqrt());
        assert!((r - (-1f64).exp()).abs() < 0.03, "correlation at T: {r}");
    }

    #[test]
    fn gusts_have_their_amplitude_and_mean_interval() {
        let params = WindParams {
            gust_amplitude: 0.3,
            gust_interval: 5.0,
            gust_duration: 2.0,
            ..WindParams::steady(5.0)
        };
        let dt = 0.01;
        let mut wind = Wind::new(params, 11, 0.0);
        let (mut peak, mut starts, mut inside) = (0.0f64, 0, false);
        let n = 200_000; // 2000 s
        for k in 0..n {
            let t = k as f64 * dt;
            let g = wind.speed(t) / 5.0 - 1.0;
            peak = peak.max(g);
            if g > 0.0 && !inside {
                starts += 1;
            }
            inside = g > 0.0;
            wind.advance(t, dt);
        }
        assert!((peak - 0.3).abs() < 1e-3, "peak {peak}");
        // A gust every duration + mean interval = 7 s: about 286 in 2000 s (± 6 %).
        assert!((260..=310).contains(&starts), "{starts} gusts");
    }

    #[test]
    fn without_disturbances_the_wind_is_exactly_w() {
        let mut wind = Wind::new(WindParams::steady(7.0), 1, 0.0);
        for k in 0..100 {
            assert_eq!(wind.speed(k as f64 * 0.03), 7.0);
            wind.advance(k as f64 * 0.03, 0.03);
        }
    }
}
