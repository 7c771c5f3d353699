//! The input delay of Eq. 1c: `u(t - τ)` from a buffer of inputs held over steps.
//!
//! A co-simulation master sets `u` before each step and holds it over the step, so the
//! input is piecewise constant: `u(t) = u_k` on `[t_k, t_{k+1})`. The delayed input on
//! `[t, t + h)` is then piecewise constant too, switching at the times `t_j + τ`. Before
//! `t0 + τ` the delayed input is the value `u` had when initialization ended.

use std::collections::VecDeque;

/// Two time points closer than this are the same switching time \[s\].
pub const TIME_EPS: f64 = 1e-9;

/// A buffer of held inputs, answering `u(t - τ)`.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct InputDelay {
    tau: f64,
    /// The value of `u` for all times before the first held input.
    initial: f64,
    /// `(t_j, u_j)`: `u_j` is held from `t_j` until the next entry; times increase.
    held: VecDeque<(f64, f64)>,
}

impl InputDelay {
    /// A delay of `tau` seconds whose past is `initial` everywhere.
    pub fn new(tau: f64, initial: f64) -> Self {
        InputDelay {
            tau,
            initial,
            held: VecDeque::new(),
        }
    }

    /// The delay τ \[s\].
    pub fn tau(&self) -> f64 {
        self.tau
    }

    /// The held inputs `(t_j, u_j)`, oldest first.
    pub fn held(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.held.iter().copied()
    }

    /// Checks what a restored buffer must satisfy: τ finite and >= 0, every number finite,
    /// the held inputs in time order.
    pub fn check(&self) -> Result<(), &'static str> {
        if !(self.tau.is_finite() && self.tau >= 0.0 && self.initial.is_finite()) {
            return Err("delay or initial input not finite and >= 0");
        }
        if self
            .held
            .iter()
            .any(|(t, u)| !(t.is_finite() && u.is_finite()))
        {
            return Err("input history not pairs of finite numbers");
        }
        if self
            .held
            .iter()
            .zip(self.held.iter().skip(1))
            .any(|(a, b)| b.0 <= a.0)
        {
            return Err("input history out of time order");
        }
        Ok(())
    }

    /// Holds `u` from `t` on. An input at the same time as the last one replaces it.
    pub fn hold(&mut self, t: f64, u: f64) {
        if let Some(last) = self.held.back_mut() {
            if (last.0 - t).abs() <= TIME_EPS {
                last.1 = u;
                return;
            }
        }
        self.held.push_back((t, u));
    }

    /// `u` at time `s` (not delayed), taking the value that starts at `s` where an input
    /// switches there (right limit, to within [`TIME_EPS`]).
    fn input_at(&self, s: f64) -> f64 {
        self.held
            .iter()
            .rev()
            .find(|(t, _)| *t <= s + TIME_EPS)
            .map_or(self.initial, |(_, u)| *u)
    }

    /// The delayed input `u(t - τ)` just after `t` (right limit): the one that acts from
    /// `t` on. The latest held input is taken to extend into the future.
    pub fn delayed_after(&self, t: f64) -> f64 {
        self.input_at(t - self.tau)
    }

    /// The delayed input on an open interval `(a, b)` that contains no switching time.
    pub fn delayed_on(&self, a: f64, b: f64) -> f64 {
        let mid = 0.5 * (a + b) - self.tau;
        self.held
            .iter()
            .rev()
            .find(|(t, _)| *t <= mid)
            .map_or(self.initial, |(_, u)| *u)
    }

    /// The times `t_j + τ` strictly inside `(a, b)`, more than [`TIME_EPS`] from either
    /// end, at which the delayed input changes value, in increasing order.
    pub fn switches_in(&self, a: f64, b: f64) -> Vec<f64> {
        let mut previous = self.initial;
        let mut switches = Vec::new();
        for &(t, u) in &self.held {
            let s = t + self.tau;
            if u != previous && s > a + TIME_EPS && s < b - TIME_EPS {
                switches.push(s);
            }
            previous = u;
        }
        switches
    }

    /// Drops inputs that no time after `t` can need.
    pub fn forget_before(&mut self, t: f64) {
        let horizon = t - self.tau - TIME_EPS;
        while self.held.len() >= 2 && self.held[1].0 <= horizon {
            self.held.pop_front();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn before_tau_the_delayed_input_is_the_initial_value() {
        let mut d = InputDelay::new(0.18, 0.05);
        d.hold(0.0, 0.2);
        assert_eq!(d.delayed_after(0.0), 0.05);
        assert_eq!(d.delayed_on(0.1, 0.17), 0.05);
        assert_eq!(d.delayed_after(0.18), 0.2);
    }

    #[test]
    fn a_step_switches_exactly_tau_later_even_with_rounding() {
        let mut d = InputDelay::new(0.18, 0.0);
        for k in 0..10 {
            d.hold(k as f64 * 0.03, if k >= 2 { 1.0 } else { 0.0 });
        }
        // 0.06 + 0.18 = 0.24 is not exactly 8 * 0.03 in floating point.
        assert_eq!(d.delayed_after(8.0 * 0.03), 1.0);
        assert_eq!(d.delayed_on(7.0 * 0.03, 8.0 * 0.03), 0.0);
        assert!(d.switches_in(7.0 * 0.03, 8.0 * 0.03).is_empty());
        let inside = d.switches_in(0.2, 0.25);
        assert_eq!(inside.len(), 1);
        assert!((inside[0] - 0.24).abs() < 1e-15);
    }

    #[test]
    fn zero_delay_uses_the_input_of_the_current_step() {
        let mut d = InputDelay::new(0.0, 0.0);
        d.hold(0.0, 0.3);
        assert_eq!(d.delayed_on(0.0, 0.03), 0.3);
        assert_eq!(d.delayed_after(0.03), 0.3);
    }

    #[test]
    fn a_restored_buffer_is_checked() {
        let mut d = InputDelay::new(0.18, 0.1);
        for k in 0..5 {
            d.hold(k as f64 * 0.03, k as f64);
        }
        assert_eq!(d.check(), Ok(()));
        let mut out_of_order = d.clone();
        out_of_order.held.swap(1, 2);
        assert!(out_of_order.check().is_err());
        let mut nan = d.clone();
        nan.held[3].1 = f64::NAN;
        assert!(nan.check().is_err());
        assert!(InputDelay::new(-1.0, 0.0).check().is_err());
    }

    #[test]
    fn forgetting_keeps_what_is_still_needed() {
        let mut d = InputDelay::new(0.1, 0.0);
        for k in 0..100 {
            d.hold(k as f64 * 0.01, k as f64);
        }
        d.forget_before(0.99);
        assert_eq!(d.delayed_after(0.99), 89.0);
        assert!(d.held().count() <= 12);
    }
}
