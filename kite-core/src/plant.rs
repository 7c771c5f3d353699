//! The kite plant: Eq. 1 with the input delay, integrated over one communication step.
//!
//! Within a step the delayed input `u(t - τ)` is piecewise constant (see [`crate::delay`]).
//! The step is split at every switching time, and each piece is integrated with fixed-step
//! RK4 at no more than `h / substeps`, so the integrator never steps across a discontinuity
//! of its right-hand side and keeps its fourth order.

use crate::delay::InputDelay;
use crate::model::{self, DomainExit, KiteParams, KiteState};

/// Bisection steps that locate a crash inside an RK4 sub-step (to `dt / 2^48`).
const CRASH_BISECTIONS: u32 = 48;

/// The kite plant's state over time.
#[derive(Clone, Debug, PartialEq)]
pub struct Plant {
    /// Model parameters.
    pub params: KiteParams,
    /// RK4 sub-steps per communication step (at least 1).
    pub substeps: u32,
    /// The state at [`Plant::time`].
    pub state: KiteState,
    /// Held inputs and the delay τ.
    pub delay: InputDelay,
    /// The time of [`Plant::state`] [s].
    pub time: f64,
}

/// How a call to [`Plant::advance`] ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Advance {
    /// The kite flew through the whole step.
    Flying,
    /// The kite left the domain at `time`; the state is the one at that time.
    Crashed {
        /// The time of the crash [s].
        time: f64,
        /// Where the kite went.
        exit: DomainExit,
    },
}

/// What the plant FMU reports at a communication point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantOutputs {
    /// θ [rad].
    pub theta: f64,
    /// φ [rad].
    pub phi: f64,
    /// ψ wrapped to (-π, π] [rad].
    pub psi: f64,
    /// Eq. 1c with the delayed input that acts from this time on [rad/s].
    pub psi_dot: f64,
    /// The velocity angle, Eq. 3 [rad].
    pub gamma: f64,
    /// Position, Eq. 18 times L [m].
    pub xyz: [f64; 3],
    /// Speed over the sphere [m/s].
    pub speed: f64,
    /// The delayed input `u(t - τ)` that acts from this time on.
    pub u_delayed: f64,
}

impl Plant {
    /// A plant at `state` at time `t0`, whose input was `u_initial` at all earlier times.
    pub fn new(
        params: KiteParams,
        tau: f64,
        substeps: u32,
        state: KiteState,
        t0: f64,
        u_initial: f64,
    ) -> Self {
        Plant {
            params,
            substeps: substeps.max(1),
            state,
            delay: InputDelay::new(tau, u_initial),
            time: t0,
        }
    }

    /// Holds `u` over `[t, t + h)` and integrates to `t + h`, or to the crash.
    pub fn advance(&mut self, t: f64, h: f64, u: f64) -> Advance {
        self.delay.hold(t, u);
        let end = t + h;
        let dt_max = h / f64::from(self.substeps);
        let mut knots = self.delay.switches_in(t, end);
        knots.push(end);
        let mut start = t;
        for knot in knots {
            let length = knot - start;
            let u_piece = self.delay.delayed_on(start, knot);
            // The small allowance keeps a piece of exactly h/substeps at one sub-step.
            let n = ((length / dt_max) * (1.0 - 1e-12)).ceil().max(1.0) as u32;
            let dt = length / f64::from(n);
            for i in 0..n {
                let sub_start = start + f64::from(i) * dt;
                let next = model::rk4_step(&self.params, &self.state, u_piece, dt);
                if let Some(exit) = model::domain_exit(&next) {
                    let (crash_dt, crash_state) = self.locate_crash(u_piece, dt);
                    self.state = crash_state;
                    self.time = sub_start + crash_dt;
                    return Advance::Crashed {
                        time: self.time,
                        exit: model::domain_exit(&crash_state).unwrap_or(exit),
                    };
                }
                self.state = next;
            }
            start = knot;
        }
        self.time = end;
        self.delay.forget_before(end);
        Advance::Flying
    }

    /// The first time within `(0, dt]` at which an RK4 step from the current state leaves
    /// the domain, by bisection, with the state there.
    fn locate_crash(&self, u: f64, dt: f64) -> (f64, KiteState) {
        let (mut inside, mut outside) = (0.0, dt);
        for _ in 0..CRASH_BISECTIONS {
            let mid = 0.5 * (inside + outside);
            let s = model::rk4_step(&self.params, &self.state, u, mid);
            if model::domain_exit(&s).is_some() {
                outside = mid;
            } else {
                inside = mid;
            }
        }
        (
            outside,
            model::rk4_step(&self.params, &self.state, u, outside),
        )
    }

    /// The outputs at [`Plant::time`].
    pub fn outputs(&self) -> PlantOutputs {
        let p = &self.params;
        let s = &self.state;
        let u_delayed = self.delay.delayed_after(self.time);
        PlantOutputs {
            theta: s.theta,
            phi: s.phi,
            psi: model::wrap_angle(s.psi),
            psi_dot: model::rates(p, s, u_delayed).psi_dot,
            gamma: model::velocity_angle(p, s),
            xyz: model::position(s, p.l),
            speed: model::speed(p, s),
            u_delayed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: KiteParams = KiteParams {
        l: 25.0,
        e: 5.0,
        g: 1.2,
        w: 7.0,
    };

    fn start() -> KiteState {
        KiteState {
            theta: 0.4,
            phi: 0.0,
            psi: 0.0,
        }
    }

    #[test]
    fn with_zero_input_the_kite_climbs_to_tan_theta_equal_e() {
        let mut plant = Plant::new(P, 0.18, 10, start(), 0.0, 0.0);
        for k in 0..2000 {
            assert_eq!(plant.advance(k as f64 * 0.03, 0.03, 0.0), Advance::Flying);
        }
        assert!(
            (plant.state.theta - 5f64.atan()).abs() < 1e-9,
            "{:?}",
            plant.state
        );
        assert_eq!(plant.state.phi, 0.0);
    }

    #[test]
    fn psi_dot_changes_exactly_tau_after_a_step_in_u() {
        let mut plant = Plant::new(P, 0.18, 10, start(), 0.0, 0.0);
        let mut switched_at = None;
        for k in 0..40 {
            let t = k as f64 * 0.03;
            plant.advance(t, 0.03, if k >= 10 { 0.1 } else { 0.0 });
            let psi_dot = plant.outputs().psi_dot;
            if switched_at.is_none() && psi_dot.abs() > 1e-12 {
                switched_at = Some(plant.time);
            }
        }
        let expected = 10.0 * 0.03 + 0.18;
        assert!(
            (switched_at.unwrap() - expected).abs() < 1e-9,
            "{switched_at:?}"
        );
    }

    #[test]
    fn a_switch_inside_a_step_is_integrated_piecewise() {
        // τ = 0.1 is not a multiple of h = 0.03: the step [0.12, 0.15) splits at 0.13.
        let mut a = Plant::new(P, 0.1, 10, start(), 0.0, 0.0);
        let mut b = Plant::new(P, 0.1, 1000, start(), 0.0, 0.0);
        for k in 0..100 {
            let u = if k >= 1 { 0.2 } else { 0.0 };
            a.advance(k as f64 * 0.03, 0.03, u);
            b.advance(k as f64 * 0.03, 0.03, u);
        }
        assert!(
            (a.state.psi - b.state.psi).abs() < 1e-7,
            "{} vs {}",
            a.state.psi,
            b.state.psi
        );
    }

    #[test]
    fn a_dive_ends_at_the_ground_with_the_crash_time() {
        let mut plant = Plant::new(P, 0.0, 10, start(), 0.0, 0.0);
        let mut crash = None;
        for k in 0..2000 {
            if let Advance::Crashed { time, exit } = plant.advance(k as f64 * 0.03, 0.03, 0.3) {
                crash = Some((time, exit));
                break;
            }
        }
        let (time, exit) = crash.expect("a hard turn that never ends crashes");
        assert_eq!(exit, DomainExit::Ground);
        let z = plant.outputs().xyz[2];
        assert!(z <= 0.0 && z > -1e-9, "z at the crash {z}");
        assert_eq!(time, plant.time);
    }
}
