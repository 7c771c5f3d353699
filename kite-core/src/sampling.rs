//! The sample clock of a controller with period `T_s` driven by communication steps of
//! any length: sample `k` (k ≥ 1) falls at `t0 + k·T_s`, and a step `(t, t + h]` runs the
//! samples that fall inside it. A step that holds none leaves the outputs as they are.

/// Sample times closer than this fraction of `T_s` to a step's end fall in that step: a
/// master that sums steps of `T_s` drifts from `k·T_s` by rounding, about 1e-8 s after
/// 10^5 steps of 30 ms; 1e-4 `T_s` (3 µs there) is far beyond that and far below a sample.
pub const SAMPLE_TOLERANCE: f64 = 1e-4;

/// How many samples of a clock started at `start` with period `ts` have fallen due by
/// `time`: the largest `k` with `start + k·ts <= time`, to within [`SAMPLE_TOLERANCE`]
/// of `ts` (or 8 ulps of the times, where those are larger). 0 before the first sample
/// and for non-finite arguments; saturates at `u64::MAX`.
pub fn samples_due(start: f64, ts: f64, time: f64) -> u64 {
    let scale = time.abs().max(start.abs());
    let ulp = f64::from_bits(scale.to_bits().saturating_add(1)) - scale;
    let slack = (SAMPLE_TOLERANCE * ts).max(8.0 * ulp);
    // `as` saturates, and takes NaN to 0.
    ((time - start + slack) / ts).floor() as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_of_ts_run_one_sample_each() {
        // The master's grid t0 + k h, and the FMU's own sum of steps, both land on k.
        let (t0, ts) = (0.0, 0.03);
        let mut summed = t0;
        for k in 1..=100_000u64 {
            summed += ts;
            assert_eq!(samples_due(t0, ts, t0 + k as f64 * ts), k);
            assert_eq!(samples_due(t0, ts, summed), k, "after {k} summed steps");
        }
    }

    #[test]
    fn a_step_that_ends_between_samples_runs_none() {
        // Steps of 0.02 s against samples of 0.03 s: samples at 0.03, 0.06, 0.09 ...
        let due: Vec<u64> = (0..=6)
            .map(|k| samples_due(0.0, 0.03, k as f64 * 0.02))
            .collect();
        assert_eq!(due, [0, 0, 1, 2, 2, 3, 4]);
        // Started at 10 s: nothing is due before 10.03 s.
        assert_eq!(samples_due(10.0, 0.03, 10.029), 0);
        assert_eq!(samples_due(10.0, 0.03, 10.03), 1);
        assert_eq!(samples_due(10.0, 0.03, 9.0), 0);
    }

    #[test]
    fn nonsense_gives_zero_or_saturates() {
        assert_eq!(samples_due(0.0, 0.03, f64::NAN), 0);
        assert_eq!(samples_due(f64::NAN, 0.03, 1.0), 0);
        assert_eq!(samples_due(0.0, 1e-300, 1e300), u64::MAX);
    }
}
