//! Wall-clock pacing of `fmi2DoStep` (`real_time`): a step from `t` by `h` returns when the
//! wall clock reaches `t + h` on the schedule anchored at the first step.

use std::time::{Duration, Instant};

/// The schedule: simulated time `anchor_time` is due at wall-clock `anchor_wall`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pacer {
    anchor: Option<(Instant, f64)>,
    /// Steps that ended after their due time.
    pub overruns: u32,
}

impl Pacer {
    /// When a step from `t` by `h` that starts at `now` is due to end. A step that starts
    /// after its end is due counts as an overrun and returns `None` (do not wait); more than
    /// a whole step late, the schedule is re-anchored at `now` instead of trying to catch up
    /// with a burst of unpaced steps.
    ///
    /// Anchored at the first step, not at initialization, so that a master that paces its
    /// own loop and starts it after initializing other FMUs stays in phase with this one.
    pub fn due(&mut self, now: Instant, t: f64, h: f64) -> Option<Instant> {
        let (wall, time) = *self.anchor.get_or_insert((now, t));
        let offset = Duration::try_from_secs_f64((t + h - time).max(0.0)).unwrap_or(Duration::MAX);
        let due = wall.checked_add(offset)?;
        if now <= due {
            return Some(due);
        }
        self.overruns = self.overruns.saturating_add(1);
        if now - due > Duration::try_from_secs_f64(h).unwrap_or(Duration::ZERO) {
            self.anchor = Some((now, t + h));
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const H: f64 = 0.03;

    fn ms(x: u64) -> Duration {
        Duration::from_millis(x)
    }

    #[test]
    fn steps_are_due_on_the_schedule_of_the_first_step() {
        let start = Instant::now();
        let mut pacer = Pacer::default();
        assert_eq!(pacer.due(start, 1.0, H), Some(start + ms(30)));
        // The second step starts a little late; it is still due at 60 ms, not 30 ms after it.
        assert_eq!(pacer.due(start + ms(31), 1.03, H), Some(start + ms(60)));
        assert_eq!(pacer.overruns, 0);
    }

    #[test]
    fn late_steps_count_and_a_long_stall_re_anchors() {
        let start = Instant::now();
        let mut pacer = Pacer::default();
        pacer.due(start, 0.0, H);
        // Due at 60 ms, starts at 70: an overrun, no wait, the schedule stays.
        assert_eq!(pacer.due(start + ms(70), 0.03, H), None);
        assert_eq!(pacer.due(start + ms(80), 0.06, H), Some(start + ms(90)));
        // Due at 120 ms, starts at 500: re-anchored, the next step is due 30 ms after 500.
        assert_eq!(pacer.due(start + ms(500), 0.09, H), None);
        assert_eq!(pacer.overruns, 2);
        assert_eq!(pacer.due(start + ms(505), 0.12, H), Some(start + ms(530)));
    }
}
