//! Wall-clock pacing of the master (real-time runs and flights) and the loop's
//! timing statistics.
//!
//! Step `k` is due to start at `wall_0 + (t_k - t_0)`. The master sleeps until then; how
//! late it actually starts is the step's jitter. A step whose components are still busy
//! [`OVERRUN_TOLERANCE`] after the next step is due is an overrun: an FMU that paces itself
//! (a hardware adapter on the wall clock) ends every step on that due time by design, so the
//! tolerance is the wake-up latency of a sleeping thread, not a share of the step. More than
//! a whole step late, the schedule moves to now: catching up with a burst of unpaced steps
//! would command hardware faster than it lives.

use std::time::{Duration, Instant};

/// How long after the next step is due a step may end without counting as an overrun.
pub const OVERRUN_TOLERANCE: Duration = Duration::from_millis(1);

/// The schedule and what it measured.
#[derive(Debug, Clone)]
pub struct Pacing {
    wall_0: Instant,
    t_0: f64,
    started: Option<Instant>,
    /// Start lateness of every step \[s\].
    lateness: Vec<f64>,
    /// Wall-clock duration of every step's work (all components) \[s\].
    busy: Vec<f64>,
    overruns: usize,
    re_anchors: usize,
}

/// Loop-timing statistics of a paced run.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopTiming {
    pub steps: usize,
    /// Start lateness (jitter) percentiles and maximum \[s\].
    pub jitter_p50: f64,
    pub jitter_p99: f64,
    pub jitter_max: f64,
    /// Longest step (every component's doStep, inputs and outputs; the time an FMU that
    /// paces itself waits included) \[s\].
    pub busy_max: f64,
    /// Steps still busy [`OVERRUN_TOLERANCE`] after the next one was due.
    pub overruns: usize,
    /// Times the schedule moved because the loop fell more than a step behind.
    pub re_anchors: usize,
}

impl std::fmt::Display for LoopTiming {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "loop timing over {} steps: jitter p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms; \
             longest step {:.3} ms; {} overruns, {} re-anchored",
            self.steps,
            self.jitter_p50 * 1e3,
            self.jitter_p99 * 1e3,
            self.jitter_max * 1e3,
            self.busy_max * 1e3,
            self.overruns,
            self.re_anchors
        )
    }
}

/// The `q`-quantile of sorted data (nearest rank); 0 for no data.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

fn seconds(x: f64) -> Duration {
    Duration::try_from_secs_f64(x.max(0.0)).unwrap_or(Duration::MAX)
}

impl Pacing {
    /// A schedule on which simulated time `t_0` is due now.
    pub fn start(t_0: f64) -> Self {
        Pacing {
            wall_0: Instant::now(),
            t_0,
            started: None,
            lateness: Vec::new(),
            busy: Vec::new(),
            overruns: 0,
            re_anchors: 0,
        }
    }

    fn due(&self, t: f64) -> Instant {
        // Past the clock's range (t ~ 1e300 s) the step is due now: nothing to wait for.
        self.wall_0
            .checked_add(seconds(t - self.t_0))
            .unwrap_or_else(Instant::now)
    }

    /// Sleeps until the step from `t` by `h` is due and records its lateness.
    pub fn wait_for_step(&mut self, t: f64, h: f64) {
        let due = self.due(t);
        let now = Instant::now();
        if now < due {
            std::thread::sleep(due - now);
        }
        let start = Instant::now();
        let late = start.saturating_duration_since(due).as_secs_f64();
        self.lateness.push(late);
        if late > h {
            self.wall_0 = start;
            self.t_0 = t;
            self.re_anchors += 1;
        }
        self.started = Some(start);
    }

    /// Records the end of the step whose next one starts at `t_next`.
    pub fn step_done(&mut self, t_next: f64) {
        let now = Instant::now();
        if let Some(start) = self.started.take() {
            self.busy.push((now - start).as_secs_f64());
        }
        if now > self.due(t_next) + OVERRUN_TOLERANCE {
            self.overruns += 1;
        }
    }

    /// The last step's start lateness \[s\] and the overruns so far; `None` before a step.
    pub fn last(&self) -> Option<(f64, usize)> {
        self.lateness.last().map(|late| (*late, self.overruns))
    }

    /// The statistics so far.
    pub fn timing(&self) -> LoopTiming {
        let mut sorted = self.lateness.clone();
        sorted.sort_by(f64::total_cmp);
        LoopTiming {
            steps: self.lateness.len(),
            jitter_p50: quantile(&sorted, 0.5),
            jitter_p99: quantile(&sorted, 0.99),
            jitter_max: sorted.last().copied().unwrap_or(0.0),
            busy_max: self.busy.iter().copied().fold(0.0, f64::max),
            overruns: self.overruns,
            re_anchors: self.re_anchors,
        }
    }

    /// Per-step lateness and work \[s\], in step order.
    pub fn samples(&self) -> (&[f64], &[f64]) {
        (&self.lateness, &self.busy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_quantiles() {
        let data: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(quantile(&data, 0.5), 50.0);
        assert_eq!(quantile(&data, 0.99), 99.0);
        assert_eq!(quantile(&data, 1.0), 100.0);
        assert_eq!(quantile(&[7.0], 0.99), 7.0);
        assert_eq!(quantile(&[], 0.5), 0.0);
    }

    #[test]
    fn paced_steps_keep_the_schedule() {
        // Ten steps of 2 ms with no work: the loop takes about 20 ms, never less, and every
        // step starts at or after its due time.
        let mut pacing = Pacing::start(0.0);
        let begin = Instant::now();
        for k in 0..10 {
            let t = f64::from(k) * 0.002;
            pacing.wait_for_step(t, 0.002);
            pacing.step_done(t + 0.002);
        }
        pacing.wait_for_step(0.02, 0.002);
        assert!(begin.elapsed() >= Duration::from_millis(20));
        let timing = pacing.timing();
        assert_eq!(timing.steps, 11);
        assert!(timing.jitter_p50 >= 0.0 && timing.jitter_max < 1.0);
    }
}
