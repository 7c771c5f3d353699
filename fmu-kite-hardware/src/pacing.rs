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
    /// after its end was due is an overrun: the schedule moves so that this step ends `h`
    /// after `now` (the command it sent stays applied for a whole step, and a master that
    /// re-anchored its own schedule after a stall is followed at once, never run unpaced).
    ///
    /// Anchored at the first step, not at initialization, so that a master that paces its
    /// own loop and starts it after initializing other FMUs stays in phase with this one.
    pub fn due(&mut self, now: Instant, t: f64, h: f64) -> Instant {
        let step = Duration::try_from_secs_f64(h.max(0.0)).unwrap_or(Duration::ZERO);
        let (wall, time) = *self.anchor.get_or_insert((now, t));
        let offset = Duration::try_from_secs_f64((t + h - time).max(0.0)).ok();
        if let Some(due) = offset.and_then(|offset| wall.checked_add(offset)) {
            if now <= due {
                return due;
            }
        }
        self.overruns = self.overruns.saturating_add(1);
        self.anchor = Some((now, t));
        now.checked_add(step).unwrap_or(now)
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
        assert_eq!(pacer.due(start, 1.0, H), start + ms(30));
        // The second step starts a little late; it is still due at 60 ms, not 30 ms after it.
        assert_eq!(pacer.due(start + ms(31), 1.03, H), start + ms(60));
        assert_eq!(pacer.overruns, 0);
    }

    #[test]
    fn a_step_that_starts_after_its_end_was_due_re_anchors() {
        let start = Instant::now();
        let mut pacer = Pacer::default();
        pacer.due(start, 0.0, H);
        // Due to end at 60 ms, starts at 70 (a master stalled and moved its schedule):
        // an overrun, and this step ends a whole step later, at 100 ms.
        assert_eq!(pacer.due(start + ms(70), 0.03, H), start + ms(100));
        // The master's next step comes on its new schedule, a little after 100 ms: paced.
        assert_eq!(pacer.due(start + ms(101), 0.06, H), start + ms(130));
        assert_eq!(pacer.due(start + ms(131), 0.09, H), start + ms(160));
        assert_eq!(pacer.overruns, 1);
    }
}
