//! The kite plant: Eq. 1 with the input delay, integrated over one communication step,
//! and the imperfections of a real kite that the realistic plant adds (all off by default).
//!
//! Within a step the delayed input `u(t - τ)` is piecewise constant (see [`crate::delay`]).
//! The step is split at every switching time, and each piece is integrated with fixed-step
//! RK4 at no more than `h / substeps` and [`MAX_SUBSTEP`], so the integrator never steps across a discontinuity
//! of its right-hand side and keeps its fourth order.
//!
//! Imperfections ([`Disturbances`]): the wind of [`crate::wind`] (turbulence, gusts, a
//! turning direction), the sensors of [`crate::sensor`], and steering dynamics
//! ([`SteeringParams`]): a first-order lag between the delayed input and the effective
//! steering δ (the membrane's inertia, Sec. III-A), an offset, an asymmetry, a saturating
//! turn-rate law, and a turn-rate gain that depends on the airspeed. The turn rate is then
//! `ψ̇ = w̄ g (w̄ / w̄_0)^n S(A(δ) + offset) + φ̇ cos θ` instead of Eq. 1c, with
//! `w̄_0 = w E` the airspeed at θ = 0 in the mean wind, `A` the asymmetry and `S` the
//! saturation. With every imperfection off the plant computes exactly Eq. 1.

use crate::delay::InputDelay;
use crate::model::{self, Angles, DomainExit, KiteParams, KiteRates, KiteState};
use crate::sensor::{SensorParams, Sensors};
use crate::sphere::{self, Vec3};
use crate::trig;
use crate::wind::{Wind, WindParams};

/// Bisection steps that locate a crash inside an RK4 sub-step (to `dt / 2^48`).
pub(crate) const CRASH_BISECTIONS: u32 = 48;

/// The longest RK4 sub-step of the kinematic plant \[s\]: a step longer than `substeps` of
/// these is cut finer (a 30 s step in 10 sub-steps of 3 s reported crashes at made-up
/// times). The kite turns at a few rad/s; RK4's error at this length is below 1e-8 rad.
pub const MAX_SUBSTEP: f64 = 0.01;

/// The most RK4 sub-steps in one step of a plant: the bound of work per step (well under a
/// second of CPU time). A step that would need more is refused ([`Plant::max_step`]).
pub const MAX_SUBSTEPS_PER_STEP: f64 = 1e6;

/// Sub-steps for a piece of length `length` of a step `h`: its share of `substeps`, as a
/// fraction of `h` (not over `h / substeps`, which underflows to 0 for a tiny `h`), at
/// least one and at least `length / max_substep`. The small allowance keeps a piece of
/// exactly `h / substeps` at one sub-step.
pub(crate) fn substeps_for(length: f64, h: f64, substeps: u32, max_substep: f64) -> u32 {
    let share = ((length / h * f64::from(substeps)) * (1.0 - 1e-12))
        .ceil()
        .clamp(1.0, f64::from(substeps));
    let fine = ((length / max_substep) * (1.0 - 1e-12)).ceil();
    share.max(fine).min(MAX_SUBSTEPS_PER_STEP) as u32
}

/// The least airspeed ratio `w̄ / w̄_0` of the gain law [`SteeringParams::airspeed_exponent`]
/// (below it the gain is held).
pub const MIN_AIRSPEED_RATIO: f64 = 0.05;

/// The steering's imperfections (all zero: Eq. 1c).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SteeringParams {
    /// Time constant of the first-order lag from `u(t - τ)` to the effective steering \[s\].
    pub lag: f64,
    /// Offset added to the effective steering [-] (a trim error of the lines).
    pub offset: f64,
    /// Asymmetry `a`: positive steering acts `(1 + a)` times, negative `(1 - a)` times.
    pub asymmetry: f64,
    /// Saturation `s` of the turn-rate law, `S(x) = s tanh(x / s)`; 0: linear.
    pub saturation: f64,
    /// Exponent `n` of the airspeed dependence of the gain, `g (w̄ / w̄_0)^n`; 0: constant g.
    pub airspeed_exponent: f64,
}

impl SteeringParams {
    fn is_ideal(&self) -> bool {
        *self == SteeringParams::default()
    }

    /// `S(A(δ) + offset)`.
    fn shape(&self, delta: f64) -> f64 {
        let skewed = if delta > 0.0 {
            delta * (1.0 + self.asymmetry)
        } else {
            delta * (1.0 - self.asymmetry)
        };
        let x = skewed + self.offset;
        if self.saturation > 0.0 {
            self.saturation * trig::tanh(x / self.saturation)
        } else {
            x
        }
    }

    /// `g (w̄ / w̄_0)^n`, the ratio held at [`MIN_AIRSPEED_RATIO`] or above: for a negative
    /// `n` the law would give an infinite gain in a lull that stops the wind (turbulence
    /// of 100 %), and a kite without airspeed does not steer at all.
    fn gain(&self, g: f64, w_bar: f64, w_bar_0: f64) -> f64 {
        if self.airspeed_exponent == 0.0 || w_bar_0 <= 0.0 {
            g
        } else {
            let ratio = (w_bar / w_bar_0).max(MIN_AIRSPEED_RATIO);
            g * trig::powf(ratio, self.airspeed_exponent)
        }
    }
}

/// Everything the realistic plant adds to Eq. 1, reproducible from `seed`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Disturbances {
    /// Seed of every random process.
    pub seed: u64,
    /// The wind (its `w` is the mean wind speed).
    pub wind: WindParams,
    /// The steering's imperfections.
    pub steering: SteeringParams,
    /// The line-angle sensors.
    pub sensors: SensorParams,
}

impl Disturbances {
    /// None: the ideal plant in a steady wind `w`.
    pub fn none(w: f64) -> Self {
        Disturbances {
            seed: 1,
            wind: WindParams::steady(w),
            steering: SteeringParams::default(),
            sensors: SensorParams::default(),
        }
    }
}

/// The kite plant's state over time.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Plant {
    /// Model parameters (`w` is the mean wind speed).
    pub params: KiteParams,
    /// RK4 sub-steps per communication step (at least 1).
    pub substeps: u32,
    /// The state at [`Plant::time`], in the wind frame (`e_x` along the wind).
    pub state: KiteState,
    /// Held inputs and the delay τ.
    pub delay: InputDelay,
    /// The time of [`Plant::state`] \[s\].
    pub time: f64,
    /// The steering's imperfections.
    pub steering: SteeringParams,
    /// The effective steering δ (follows `u(t - τ)` through the lag).
    pub delta: f64,
    /// The wind.
    pub wind: Wind,
    /// How far the wind direction has turned about `e_z` since the start \[rad\]: the wind
    /// frame is the ground frame turned by this angle.
    pub direction: f64,
    /// The sensors.
    pub sensors: Sensors,
    /// The last measurement `(θ_m, φ_m)`, in the ground frame.
    pub measured: (f64, f64),
}

/// How a call to [`Plant::advance`] ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Advance {
    /// The kite flew through the whole step.
    Flying,
    /// The kite left the domain at `time`; the state is the one at that time.
    Crashed {
        /// The time of the crash \[s\].
        time: f64,
        /// Where the kite went.
        exit: DomainExit,
    },
}

/// What the plant FMU reports at a communication point (ground frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantOutputs {
    /// θ \[rad\].
    pub theta: f64,
    /// φ \[rad\].
    pub phi: f64,
    /// ψ wrapped to (-π, π] \[rad\].
    pub psi: f64,
    /// The turn rate with the steering that acts from this time on [rad/s] (Eq. 1c for
    /// the ideal plant).
    pub psi_dot: f64,
    /// The velocity angle, Eq. 3 \[rad\].
    pub gamma: f64,
    /// Position, Eq. 18 times L \[m\].
    pub xyz: [f64; 3],
    /// Speed over the sphere [m/s].
    pub speed: f64,
    /// The delayed input `u(t - τ)` that acts from this time on.
    pub u_delayed: f64,
    /// The effective steering `S(A(δ) + offset)` that acts from this time on.
    pub u_effective: f64,
    /// The wind speed now [m/s].
    pub wind_speed: f64,
    /// The wind direction now, from `e_x` about `e_z` \[rad\].
    pub wind_direction: f64,
    /// Measured θ \[rad\].
    pub theta_m: f64,
    /// Measured φ \[rad\].
    pub phi_m: f64,
}

impl PlantOutputs {
    /// The true angles, heading and turn rate, as an ideal sensor gives them to the
    /// controller.
    pub fn measurement(&self) -> crate::controller::Measurement {
        crate::controller::Measurement {
            theta: self.theta,
            phi: self.phi,
            psi: self.psi,
            psi_dot: self.psi_dot,
        }
    }

    /// The log line of a crash: when, why and where (these outputs are the crash's).
    pub fn crash_report(&self, exit: DomainExit, time: f64) -> String {
        let [x, y, z] = self.xyz;
        format!(
            "the kite {} at t = {time:.6} s: theta = {:.6}, phi = {:.6} rad, x = {x:.3}, y = {y:.3}, z = {z:.3} m",
            exit.describe(),
            self.theta,
            self.phi
        )
    }
}

/// A state turned about `e_z` by `angle`: position and nose direction turn together.
fn turned(s: &KiteState, angle: f64) -> KiteState {
    if angle == 0.0 {
        return *s;
    }
    let (sin_a, cos_a) = trig::sin_cos(angle);
    let turn = |v: Vec3| Vec3::new(cos_a * v.x - sin_a * v.y, sin_a * v.x + cos_a * v.y, v.z);
    let p = turn(sphere::position(s.theta, s.phi));
    let nose = turn(sphere::direction(s.theta, s.phi, s.psi));
    let (theta, phi) = sphere::angles(&p);
    let psi = sphere::heading_towards(&p, &(p + nose * 1e-6));
    KiteState {
        theta,
        phi,
        psi: s.psi + model::wrap_angle(psi - s.psi),
    }
}

impl Plant {
    /// The ideal plant at `state` at time `t0`, whose input was `u_initial` at all earlier
    /// times.
    pub fn new(
        params: KiteParams,
        tau: f64,
        substeps: u32,
        state: KiteState,
        t0: f64,
        u_initial: f64,
    ) -> Self {
        Self::with_disturbances(
            params,
            tau,
            substeps,
            state,
            t0,
            u_initial,
            &Disturbances::none(params.w),
        )
    }

    /// The realistic plant: as [`Plant::new`], with `disturbances` (whose wind's `w` is
    /// replaced by `params.w`).
    pub fn with_disturbances(
        params: KiteParams,
        tau: f64,
        substeps: u32,
        state: KiteState,
        t0: f64,
        u_initial: f64,
        disturbances: &Disturbances,
    ) -> Self {
        let wind_params = WindParams {
            w: params.w,
            ..disturbances.wind
        };
        let mut sensors = Sensors::new(disturbances.sensors, disturbances.seed);
        let measured = sensors.measure(t0, state.theta, state.phi);
        Plant {
            params,
            substeps: substeps.max(1),
            state,
            delay: InputDelay::new(tau, u_initial),
            time: t0,
            steering: disturbances.steering,
            delta: u_initial,
            wind: Wind::new(wind_params, disturbances.seed, t0),
            direction: 0.0,
            sensors,
            measured,
        }
    }

    /// The rates of θ, φ, ψ and δ with wind `p.w`, delayed input `u`, steering state `delta`,
    /// at a state with the angles `a`.
    fn rates(&self, p: &KiteParams, a: &Angles, delta: f64, u: f64) -> (KiteRates, f64) {
        let st = &self.steering;
        let acting = if st.lag > 0.0 { delta } else { u };
        let w_bar = model::airspeed_at(p, a);
        let gain = st.gain(p.g, w_bar, self.params.w * p.e);
        let rates = model::rates_at(p, a, gain * st.shape(acting));
        let delta_dot = if st.lag > 0.0 {
            (u - delta) / st.lag
        } else {
            0.0
        };
        (rates, delta_dot)
    }

    /// One RK4 sub-step with wind `p.w` and the delayed input `u` held.
    fn substep(
        &self,
        p: &KiteParams,
        s: &KiteState,
        delta: f64,
        u: f64,
        dt: f64,
    ) -> (KiteState, f64) {
        if self.steering.is_ideal() {
            return (model::rk4_step(p, s, u, dt), u);
        }
        let at = |k: &KiteRates, f: f64| Angles::of(&model::rk4_stage(s, k, f));
        let (k1, d1) = self.rates(p, &Angles::of(s), delta, u);
        let (k2, d2) = self.rates(p, &at(&k1, dt / 2.0), delta + dt / 2.0 * d1, u);
        let (k3, d3) = self.rates(p, &at(&k2, dt / 2.0), delta + dt / 2.0 * d2, u);
        let (k4, d4) = self.rates(p, &at(&k3, dt), delta + dt * d3, u);
        let state = model::rk4_update(s, [&k1, &k2, &k3, &k4], dt);
        let delta = if self.steering.lag > 0.0 {
            delta + dt * model::rk4_mean(d1, d2, d3, d4)
        } else {
            u
        };
        (state, delta)
    }

    /// Checks the invariants the constructor establishes (and [`Plant::advance`] keeps),
    /// for a restored state: every number finite, the parameters physical (L, E, g > 0,
    /// w >= 0, time constants and durations > 0, noise, resolution, latency, lag >= 0,
    /// asymmetry in (-1, 1)), the next gust no earlier than one gust before `time` and
    /// no later than 1000 mean intervals after it, the sensor history not after `time`.
    pub fn check(&self) -> Result<(), String> {
        let finite = |name: &str, x: f64| {
            if x.is_finite() {
                Ok(())
            } else {
                Err(format!("{name} = {x} is not finite"))
            }
        };
        let within = |name: &str, x: f64, ok: bool| {
            if x.is_finite() && ok {
                Ok(())
            } else {
                Err(format!("{name} = {x} is outside its range"))
            }
        };
        let p = &self.params;
        within("L", p.l, p.l > 0.0)?;
        within("E", p.e, p.e > 0.0)?;
        within("g", p.g, p.g > 0.0)?;
        within("w", p.w, p.w >= 0.0)?;
        let s = &self.state;
        for (name, x) in [("theta", s.theta), ("phi", s.phi), ("psi", s.psi)] {
            finite(name, x)?;
        }
        finite("time", self.time)?;
        self.delay.check()?;
        finite("delta", self.delta)?;
        finite("direction", self.direction)?;
        finite("theta_m", self.measured.0)?;
        finite("phi_m", self.measured.1)?;
        let st = &self.steering;
        within("steering_lag", st.lag, st.lag >= 0.0)?;
        finite("steering_offset", st.offset)?;
        within("steering_asymmetry", st.asymmetry, st.asymmetry.abs() < 1.0)?;
        within("steering_saturation", st.saturation, st.saturation >= 0.0)?;
        finite("gain_airspeed_exponent", st.airspeed_exponent)?;
        let w = &self.wind;
        let wp = &w.params;
        within(
            "turbulence_intensity",
            wp.turbulence_intensity,
            wp.turbulence_intensity >= 0.0,
        )?;
        within(
            "turbulence_time_constant",
            wp.turbulence_time_constant,
            wp.turbulence_time_constant > 0.0,
        )?;
        within(
            "gust_amplitude",
            wp.gust_amplitude,
            wp.gust_amplitude >= 0.0,
        )?;
        within("gust_interval", wp.gust_interval, wp.gust_interval > 0.0)?;
        within("gust_duration", wp.gust_duration, wp.gust_duration > 0.0)?;
        finite("wind_direction_rate", wp.direction_rate)?;
        finite("turbulence", w.turbulence)?;
        if wp.gust_amplitude > 0.0 {
            let earliest = self.time - 2.0 * wp.gust_duration;
            let latest = self.time + 1000.0 * (wp.gust_interval + wp.gust_duration);
            within(
                "the next gust's start",
                w.gust_start,
                (earliest..=latest).contains(&w.gust_start),
            )?;
        }
        let sp = &self.sensors.params;
        within("noise_std", sp.noise_std, sp.noise_std >= 0.0)?;
        finite("noise_bias_theta", sp.bias_theta)?;
        finite("noise_bias_phi", sp.bias_phi)?;
        within("encoder_resolution", sp.resolution, sp.resolution >= 0.0)?;
        within("measurement_latency", sp.latency, sp.latency >= 0.0)?;
        for (t, theta, phi) in &self.sensors.history {
            within("a sensor history time", *t, *t <= self.time + 1e-9)?;
            finite("a sensor history theta", *theta)?;
            finite("a sensor history phi", *phi)?;
        }
        Ok(())
    }

    /// Holds `u` over `[t, t + h)` and integrates to `t + h`, or to the crash.
    pub fn advance(&mut self, t: f64, h: f64, u: f64) -> Advance {
        self.delay.hold(t, u);
        let end = t + h;
        // The input's switches inside the step, then its end (without a switch, as in most
        // steps, nothing is allocated).
        let knots = self.delay.switches_in(t, end).into_iter().chain([end]);
        let turn_rate = self.wind.params.direction_rate;
        let mut start = t;
        for knot in knots {
            let length = knot - start;
            let u_piece = self.delay.delayed_on(start, knot);
            let n = substeps_for(length, h, self.substeps, MAX_SUBSTEP);
            let dt = length / f64::from(n);
            let turbulence = self.wind.turbulence_step(dt);
            for i in 0..n {
                let sub_start = start + f64::from(i) * dt;
                let p = KiteParams {
                    w: self.wind.speed(sub_start),
                    ..self.params
                };
                let (next, delta) = self.substep(&p, &self.state, self.delta, u_piece, dt);
                if let Some(exit) = model::domain_exit(&next) {
                    let (crash_dt, crash_state, crash_delta) = self.locate_crash(&p, u_piece, dt);
                    self.state = crash_state;
                    self.delta = crash_delta;
                    self.time = sub_start + crash_dt;
                    self.measure();
                    return Advance::Crashed {
                        time: self.time,
                        exit: model::domain_exit(&crash_state).unwrap_or(exit),
                    };
                }
                self.state = next;
                self.delta = delta;
                self.wind.advance_by(sub_start, dt, &turbulence);
                if turn_rate != 0.0 {
                    // The wind frame turns under the kite: its coordinates turn back.
                    self.state = turned(&self.state, -turn_rate * dt);
                    self.direction += turn_rate * dt;
                }
            }
            start = knot;
        }
        self.time = end;
        self.delay.forget_before(end);
        self.measure();
        Advance::Flying
    }

    /// Takes the sensors' measurement of the current (ground-frame) position.
    fn measure(&mut self) {
        let ground = turned(&self.state, self.direction);
        self.measured = self.sensors.measure(self.time, ground.theta, ground.phi);
    }

    /// The first time within `(0, dt]` at which an RK4 step from the current state leaves
    /// the domain, by bisection, with the state there.
    fn locate_crash(&self, p: &KiteParams, u: f64, dt: f64) -> (f64, KiteState, f64) {
        let (mut inside, mut outside) = (0.0, dt);
        for _ in 0..CRASH_BISECTIONS {
            let mid = 0.5 * (inside + outside);
            let (s, _) = self.substep(p, &self.state, self.delta, u, mid);
            if model::domain_exit(&s).is_some() {
                outside = mid;
            } else {
                inside = mid;
            }
        }
        let (s, delta) = self.substep(p, &self.state, self.delta, u, outside);
        (outside, s, delta)
    }

    /// The longest step \[s\] [`Plant::advance`] takes in at most
    /// [`MAX_SUBSTEPS_PER_STEP`] sub-steps of at most [`MAX_SUBSTEP`].
    pub fn max_step() -> f64 {
        MAX_SUBSTEP * MAX_SUBSTEPS_PER_STEP
    }

    /// The outputs at [`Plant::time`], in the ground frame.
    pub fn outputs(&self) -> PlantOutputs {
        let p = KiteParams {
            w: self.wind.speed(self.time),
            ..self.params
        };
        let s = &self.state;
        // One sin_cos each of θ and ψ for the rates, γ and the speed.
        let angles = Angles::of(s);
        let u_delayed = self.delay.delayed_after(self.time);
        let (rates, _) = self.rates(&p, &angles, self.delta, u_delayed);
        let acting = if self.steering.lag > 0.0 {
            self.delta
        } else {
            u_delayed
        };
        let ground = turned(s, self.direction);
        let gamma = if self.direction == 0.0 {
            model::velocity_angle_at(&p, &angles)
        } else {
            let velocity = turned(
                &KiteState {
                    psi: model::velocity_angle_at(&p, &angles),
                    ..*s
                },
                self.direction,
            );
            velocity.psi
        };
        PlantOutputs {
            theta: ground.theta,
            phi: ground.phi,
            psi: model::wrap_angle(ground.psi),
            psi_dot: rates.psi_dot,
            gamma: model::wrap_angle(gamma),
            xyz: model::position(&ground, p.l),
            speed: p.l * trig::hypot(rates.theta_dot, rates.phi_dot * angles.sin_theta),
            u_delayed,
            u_effective: self.steering.shape(acting),
            wind_speed: p.w,
            wind_direction: self.direction,
            theta_m: self.measured.0,
            phi_m: self.measured.1,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wind::WindParams;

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

    /// A step of the least positive h (or any tiny one) takes at most `substeps`
    /// sub-steps: h / substeps would underflow to 0 and ask for u32::MAX of them.
    #[test]
    fn a_tiny_step_is_bounded_work() {
        for h in [5e-324, 1e-300, 1e-12] {
            let mut plant = Plant::new(P, 0.18, 10, start(), 0.0, 0.0);
            assert_eq!(plant.advance(0.0, h, 0.1), Advance::Flying);
            let s = plant.state;
            assert!((s.theta - 0.4).abs() < 1e-9 && s.phi.abs() < 1e-9, "{s:?}");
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
    fn the_steering_lag_is_a_first_order_step_response() {
        let disturbances = Disturbances {
            steering: SteeringParams {
                lag: 0.1,
                ..SteeringParams::default()
            },
            ..Disturbances::none(P.w)
        };
        let mut plant = Plant::with_disturbances(P, 0.0, 10, start(), 0.0, 0.0, &disturbances);
        for k in 0..20 {
            plant.advance(k as f64 * 0.03, 0.03, 0.05);
            let t = (k + 1) as f64 * 0.03;
            let expected = 0.05 * (1.0 - (-t / 0.1).exp());
            assert!(
                (plant.delta - expected).abs() < 1e-9,
                "t = {t}: {} vs {expected}",
                plant.delta
            );
        }
    }

    #[test]
    fn the_steering_shape_applies_asymmetry_offset_and_saturation() {
        let st = SteeringParams {
            offset: 0.01,
            asymmetry: 0.2,
            saturation: 0.2,
            ..SteeringParams::default()
        };
        assert!((st.shape(0.1) - 0.2 * (0.13f64 / 0.2).tanh()).abs() < 1e-15);
        assert!((st.shape(-0.1) - 0.2 * (-0.07f64 / 0.2).tanh()).abs() < 1e-15);
        let gain = SteeringParams {
            airspeed_exponent: 1.0,
            ..SteeringParams::default()
        };
        assert!((gain.gain(1.2, 17.5, 35.0) - 0.6).abs() < 1e-15);
    }

    #[test]
    fn turning_a_state_turns_its_position_and_nose_about_e_z() {
        let s = KiteState {
            theta: 0.7,
            phi: -0.3,
            psi: 1.1,
        };
        let t = turned(&s, 0.4);
        let (p, q) = (
            sphere::position(s.theta, s.phi),
            sphere::position(t.theta, t.phi),
        );
        assert!((p.z - q.z).abs() < 1e-15, "height kept");
        assert!(
            (q.y.atan2(q.x) - p.y.atan2(p.x) - 0.4).abs() < 1e-12,
            "azimuth turned"
        );
        let (n, m) = (
            sphere::direction(s.theta, s.phi, s.psi),
            sphere::direction(t.theta, t.phi, t.psi),
        );
        assert!(
            (n.z - m.z).abs() < 1e-9 && (m.y.atan2(m.x) - n.y.atan2(n.x) - 0.4).abs() < 1e-9,
            "nose turned"
        );
        let back = turned(&t, -0.4);
        assert!(
            (back.theta - s.theta).abs() < 1e-12
                && (back.phi - s.phi).abs() < 1e-12
                && (back.psi - s.psi).abs() < 1e-9
        );
    }

    #[test]
    fn with_a_turning_wind_the_outputs_are_the_wind_frame_state_turned_back() {
        let disturbances = Disturbances {
            wind: WindParams {
                direction_rate: 0.02,
                ..WindParams::steady(P.w)
            },
            ..Disturbances::none(P.w)
        };
        let mut plant = Plant::with_disturbances(P, 0.0, 10, start(), 0.0, 0.0, &disturbances);
        for k in 0..300 {
            assert_eq!(plant.advance(k as f64 * 0.03, 0.03, 0.0), Advance::Flying);
        }
        let o = plant.outputs();
        assert!((o.wind_direction - 0.18).abs() < 1e-9);
        let ground = turned(&plant.state, plant.direction);
        assert_eq!((o.theta, o.phi), (ground.theta, ground.phi));
        assert_eq!(
            (o.theta_m, o.phi_m),
            (ground.theta, ground.phi),
            "exact sensors"
        );
        let wind_frame = model::position(&plant.state, P.l);
        assert!(
            (o.xyz[2] - wind_frame[2]).abs() < 1e-12,
            "the height does not depend on the frame"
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
