//! Reproducible random numbers for the disturbance models.
//!
//! A counter-based generator: the n-th number of stream `s` under seed `seed` is
//! SplitMix64 of `(seed, s, n)`. Its whole state is one counter per stream, so an FMU
//! state saves and restores it exactly, and every process (turbulence, each sensor, gusts)
//! draws from its own stream whatever the others do.

/// One stream of uniform and Gaussian numbers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Stream {
    key: u64,
    /// How many 64-bit words were drawn.
    pub counter: u64,
}

/// SplitMix64's output function (Steele, Lea, Flood 2014).
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl Stream {
    /// Stream number `stream` of `seed`, at its start.
    pub fn new(seed: u64, stream: u64) -> Self {
        Stream {
            key: mix(seed ^ mix(stream.wrapping_add(0x9e37_79b9_7f4a_7c15))),
            counter: 0,
        }
    }

    /// The same stream at a saved position.
    pub fn at(seed: u64, stream: u64, counter: u64) -> Self {
        Stream {
            counter,
            ..Stream::new(seed, stream)
        }
    }

    fn next_u64(&mut self) -> u64 {
        self.counter = self.counter.wrapping_add(1);
        mix(self
            .key
            .wrapping_add(self.counter.wrapping_mul(0x9e37_79b9_7f4a_7c15)))
    }

    /// Uniform on the open interval (0, 1).
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// Standard normal (Box-Muller; two words per number, the second value discarded so
    /// that the stream position is a plain count of draws).
    pub fn normal(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * crate::trig::ln(a)).sqrt() * crate::trig::cos(std::f64::consts::TAU * b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normals_have_zero_mean_unit_variance_and_no_correlation() {
        let mut s = Stream::new(42, 0);
        let n = 200_000;
        let x: Vec<f64> = (0..n).map(|_| s.normal()).collect();
        let mean = x.iter().sum::<f64>() / n as f64;
        let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64;
        let lag1 = x
            .windows(2)
            .map(|w| (w[0] - mean) * (w[1] - mean))
            .sum::<f64>()
            / (n as f64 * var);
        // Standard errors: 1/sqrt(n) = 0.0022 for the mean and the correlation.
        assert!(
            mean.abs() < 0.01 && (var - 1.0).abs() < 0.01 && lag1.abs() < 0.01,
            "{mean} {var} {lag1}"
        );
        let fourth = x.iter().map(|v| (v - mean).powi(4)).sum::<f64>() / n as f64 / (var * var);
        assert!((fourth - 3.0).abs() < 0.06, "kurtosis {fourth}");
    }

    #[test]
    fn streams_are_reproducible_independent_and_resumable() {
        let draw = |mut s: Stream| (0..5).map(|_| s.uniform()).collect::<Vec<_>>();
        assert_eq!(draw(Stream::new(7, 1)), draw(Stream::new(7, 1)));
        assert_ne!(draw(Stream::new(7, 1)), draw(Stream::new(7, 2)));
        assert_ne!(draw(Stream::new(7, 1)), draw(Stream::new(8, 1)));
        let mut s = Stream::new(7, 1);
        s.uniform();
        s.uniform();
        let resumed = Stream::at(7, 1, s.counter);
        assert_eq!(draw(s), draw(resumed));
    }
}
