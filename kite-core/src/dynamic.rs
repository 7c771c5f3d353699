//! An inertial kite: a point mass on a tether of fixed length with lift, drag and gravity,
//! steered by rolling its lift vector (for the next issue's `kite_plant_dynamic`).
//!
//! Geometry from the paper's Appendix (Eq. 18): position `L p(θ, φ)`, local basis
//! `e_θ`, `e_φ` ([`crate::sphere`]). The tether keeps the radius fixed, so only the
//! tangential forces move the kite; with `u_θ = L θ̇`, `u_φ = L sin θ φ̇` the tangential
//! accelerations on the sphere are (standard spherical coordinates about `e_x`)
//!
//! ```text
//! L θ̈       = F_θ / m + L sin θ cos θ φ̇²
//! L sin θ φ̈ = F_φ / m − 2 L cos θ θ̇ φ̇
//! ```
//!
//! with `F` the aerodynamic and gravitational forces. The apparent wind is
//! `v_a = w(z) e_x − v`; drag `½ ρ A C_D |v_a| v_a` acts along it, lift `½ ρ A C_L |v_a|²`
//! perpendicular to it in the plane of `v_a` and the tether, rolled about `v_a` by the
//! roll angle ρ: the point-mass kite of the airborne-wind-energy literature (e.g. the
//! models of M. Diehl's and L. Fagiano's work, and the Appendix's geometry here). The
//! roll follows the delayed input as `sin ρ = 2 m g u / (ρ_air A C_L)`: the lateral lift
//! then bends the path with geodesic curvature `g u |v_a|² / |v|²` [1/m], which is the
//! kinematic model's `κ = L g u` on the unit sphere (Eq. 16) when the kite flies much
//! faster than the wind, so the same controller gains apply.

use crate::model::KiteState;
use crate::sphere::{self, Vec3};
use crate::trig;

/// The longest RK4 sub-step of the inertial plant \[s\]: its aerodynamic time constant,
/// `m / (ρ A C_L |v_a|)`, is about 10 ms for the default kite, and RK4 is stable below
/// 2.8 of them (at half of one its relative error is near 3e-4 per sub-step); a step
/// longer than `substeps` of these is cut finer.
pub const MAX_SUBSTEP: f64 = 0.005;

/// The inertial kite's parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct DynamicParams {
    /// Tether length L \[m\].
    pub l: f64,
    /// Mass m \[kg\].
    pub mass: f64,
    /// Projected area A \[m²\].
    pub area: f64,
    /// Lift coefficient C_L [-].
    pub c_l: f64,
    /// Lift-to-drag ratio E = C_L / C_D [-].
    pub e: f64,
    /// Steering gain g [1/m]: path curvature per unit input.
    pub g: f64,
    /// Air density ρ [kg/m³].
    pub rho: f64,
    /// Gravity [m/s²] (0: none).
    pub gravity: f64,
    /// Wind at the reference height [m/s], along `e_x`.
    pub w: f64,
    /// Power-law exponent of the wind profile `w (z / z_ref)^α` (0: uniform).
    pub shear_exponent: f64,
    /// Reference height z_ref \[m\].
    pub reference_height: f64,
}

/// The state: position angles and their rates.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct DynamicState {
    /// θ \[rad\].
    pub theta: f64,
    /// φ \[rad\].
    pub phi: f64,
    /// θ̇ [rad/s].
    pub theta_dot: f64,
    /// φ̇ [rad/s].
    pub phi_dot: f64,
}

impl DynamicParams {
    /// The wind speed at height `z` \[m\].
    pub fn wind_at(&self, z: f64) -> f64 {
        if self.shear_exponent == 0.0 {
            self.w
        } else {
            self.w * trig::powf(z.max(0.01) / self.reference_height, self.shear_exponent)
        }
    }

    /// The velocity `v` of the kite [m/s].
    pub fn velocity(&self, s: &DynamicState) -> Vec3 {
        sphere::e_theta(s.theta, s.phi) * (self.l * s.theta_dot)
            + sphere::e_phi(s.phi) * (self.l * trig::sin(s.theta) * s.phi_dot)
    }

    /// The apparent wind `v_a = w(z) e_x − v` [m/s].
    pub fn apparent_wind(&self, s: &DynamicState) -> Vec3 {
        let p = sphere::position(s.theta, s.phi);
        Vec3::new(self.wind_at(self.l * p.z), 0.0, 0.0) - self.velocity(s)
    }

    /// The roll angle for input `u`.
    pub fn roll(&self, u: f64) -> f64 {
        trig::asin(
            (2.0 * self.mass * self.g * u / (self.rho * self.area * self.c_l)).clamp(-1.0, 1.0),
        )
    }

    /// The time derivative of the state with the roll `roll`.
    pub fn derivative(&self, s: &DynamicState, roll: f64) -> DynamicState {
        let p = sphere::position(s.theta, s.phi);
        let (e_theta, e_phi) = (sphere::e_theta(s.theta, s.phi), sphere::e_phi(s.phi));
        let v_a = self.apparent_wind(s);
        let speed = v_a.norm();
        let mut force = Vec3::new(0.0, 0.0, -self.mass * self.gravity);
        if speed > 1e-9 {
            let along = v_a / speed;
            let q = 0.5 * self.rho * self.area * speed * speed;
            // Lift: perpendicular to the apparent wind, outwards along the tether, rolled.
            let outward = p - along * p.dot(&along);
            let n0 = if outward.norm() > 1e-12 {
                outward.normalize()
            } else {
                e_theta
            };
            let lift_direction = n0 * trig::cos(roll) + along.cross(&n0) * trig::sin(roll);
            force += lift_direction * (q * self.c_l) + along * (q * self.c_l / self.e);
        }
        let (f_theta, f_phi) = (force.dot(&e_theta), force.dot(&e_phi));
        let (st, ct) = trig::sin_cos(s.theta);
        DynamicState {
            theta: s.theta_dot,
            phi: s.phi_dot,
            theta_dot: (f_theta / self.mass + self.l * st * ct * s.phi_dot * s.phi_dot) / self.l,
            phi_dot: (f_phi / self.mass - 2.0 * self.l * ct * s.theta_dot * s.phi_dot)
                / (self.l * st),
        }
    }

    /// One RK4 step of `dt` with the roll held.
    pub fn rk4_step(&self, s: &DynamicState, roll: f64, dt: f64) -> DynamicState {
        let add = |a: &DynamicState, k: &DynamicState, f: f64| DynamicState {
            theta: a.theta + f * k.theta,
            phi: a.phi + f * k.phi,
            theta_dot: a.theta_dot + f * k.theta_dot,
            phi_dot: a.phi_dot + f * k.phi_dot,
        };
        let k1 = self.derivative(s, roll);
        let k2 = self.derivative(&add(s, &k1, dt / 2.0), roll);
        let k3 = self.derivative(&add(s, &k2, dt / 2.0), roll);
        let k4 = self.derivative(&add(s, &k3, dt), roll);
        let mean = |a: f64, b: f64, c: f64, d: f64| (a + 2.0 * b + 2.0 * c + d) / 6.0;
        DynamicState {
            theta: s.theta + dt * mean(k1.theta, k2.theta, k3.theta, k4.theta),
            phi: s.phi + dt * mean(k1.phi, k2.phi, k3.phi, k4.phi),
            theta_dot: s.theta_dot
                + dt * mean(k1.theta_dot, k2.theta_dot, k3.theta_dot, k4.theta_dot),
            phi_dot: s.phi_dot + dt * mean(k1.phi_dot, k2.phi_dot, k3.phi_dot, k4.phi_dot),
        }
    }

    /// The kinematic view of a state: θ, φ and the heading ψ of the kite's nose, which
    /// points into the apparent wind's tangential part (the velocity direction when the
    /// kite flies much faster than the wind).
    pub fn kinematic(&self, s: &DynamicState) -> KiteState {
        let p = sphere::position(s.theta, s.phi);
        let v_a = self.apparent_wind(s);
        let nose = -(v_a - p * p.dot(&v_a));
        KiteState {
            theta: s.theta,
            phi: s.phi,
            psi: sphere::heading_towards(&p, &(p + nose * 1e-6)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> DynamicParams {
        DynamicParams {
            l: 25.0,
            mass: 1.0,
            area: 3.0,
            c_l: 0.8,
            e: 5.0,
            g: 1.2,
            rho: 1.225,
            gravity: 0.0,
            w: 7.0,
            shear_exponent: 0.0,
            reference_height: 10.0,
        }
    }

    /// A tiny step is at most `substeps` sub-steps (h / substeps would underflow).
    #[test]
    fn a_tiny_step_is_bounded_work() {
        let start = KiteState {
            theta: 0.5,
            phi: 0.0,
            psi: 1.0,
        };
        for h in [5e-324, 1e-300] {
            let mut kite = DynamicPlant::new(params(), 0.18, 20, &start, 0.0, 0.0);
            assert_eq!(kite.advance(0.0, h, 0.1), crate::plant::Advance::Flying);
        }
    }

    /// The crash report names where the kite went: z = 0 for the ground, θ = π/2 for
    /// the zenith, even when a long sub-step passes one on the way to the other.
    #[test]
    fn a_crash_is_reported_where_it_happened() {
        let mut p = params();
        p.gravity = 9.81;
        let mut crashes = 0;
        for (w, h, u) in [
            (3.0, 5.0, 1.0),
            (7.0, 5.0, -1.0),
            (7.0, 0.1, 1.0),
            (15.0, 5.0, 0.3),
        ] {
            p.w = w;
            let start = KiteState {
                theta: 1.4,
                phi: 0.0,
                psi: 0.0,
            };
            let mut kite = DynamicPlant::new(p, 0.18, 20, &start, 0.0, 0.0);
            for k in 0..(60.0 / h) as usize {
                if let crate::plant::Advance::Crashed { exit, .. } =
                    kite.advance(k as f64 * h, h, u)
                {
                    let (theta, phi) = (kite.state.theta, kite.state.phi);
                    let z = theta.sin() * phi.cos();
                    match exit {
                        crate::model::DomainExit::Ground => {
                            assert!(z.abs() < 1e-6 || theta.abs() < 1e-6, "ground at z/L = {z}")
                        }
                        crate::model::DomainExit::Zenith => assert!(
                            (theta - std::f64::consts::FRAC_PI_2).abs() < 1e-6,
                            "zenith at theta = {theta}"
                        ),
                        crate::model::DomainExit::NotFinite => panic!("a finite flight"),
                    }
                    crashes += 1;
                    break;
                }
            }
        }
        assert_eq!(crashes, 4, "every one of these flights crashes");
    }

    /// Kites so light that RK4 blows up at the longest sub-step: each is a crash at a
    /// finite state (the bisection finds where the blow-up leaves the domain).
    #[test]
    fn a_state_that_blows_up_crashes_at_a_finite_state() {
        let start = KiteState {
            theta: 0.5,
            phi: 0.0,
            psi: 1.0,
        };
        for mass in [1e-3, 1e-6, 1e-9, 1e-12] {
            let p = DynamicParams { mass, ..params() };
            let mut kite = DynamicPlant::new(p, 0.18, 1, &start, 0.0, 0.0);
            let crashed = (0..100).any(|k| {
                let advance = kite.advance(k as f64 * 0.03, 0.03, 0.1);
                matches!(advance, crate::plant::Advance::Crashed { .. })
            });
            let s = kite.state;
            assert!(crashed, "mass {mass}: no crash");
            let finite = [s.theta, s.phi, s.theta_dot, s.phi_dot];
            assert!(finite.iter().all(|x| x.is_finite()), "mass {mass}: {s:?}");
        }
    }

    #[test]
    fn without_gravity_steady_crosswind_flight_has_the_kinematic_speed() {
        // Start across the wind at θ = 0.3 flying along +φ at the kinematic speed, let the
        // point mass settle with u = 0, and compare its speed over the next 0.2 s with
        // w E cos θ at its θ of the moment.
        let p = params();
        let theta: f64 = 0.3;
        let v0 = p.w * p.e * theta.cos();
        let mut s = DynamicState {
            theta,
            phi: -0.6,
            theta_dot: 0.0,
            phi_dot: v0 / (p.l * theta.sin()),
        };
        let dt = 0.001;
        let mut worst: f64 = 0.0;
        for k in 0..400 {
            s = p.rk4_step(&s, 0.0, dt);
            if k > 200 {
                let speed = p.velocity(&s).norm();
                let kinematic = p.w * p.e * s.theta.cos();
                worst = worst.max((speed / kinematic - 1.0).abs());
            }
        }
        assert!(
            worst < 0.05,
            "speed off the kinematic w E cos theta by {:.1} %",
            100.0 * worst
        );
    }

    #[test]
    fn the_roll_bends_the_path_with_geodesic_curvature_g_u() {
        // Without gravity, the rolled lift bends the flight path on the sphere with
        // geodesic curvature κ_g = p̂ · (v × a) / |v|³ = g u |v_a|² / |v|² [1/m]: the
        // kinematic model's L g u on the unit sphere when the kite flies much faster than
        // the wind (|v_a| ≈ |v|).
        let p = params();
        let u = 0.1;
        let theta: f64 = 0.5;
        let v0 = p.w * p.e * theta.cos();
        let mut s = DynamicState {
            theta,
            phi: -0.3,
            theta_dot: 0.0,
            phi_dot: v0 / (p.l * theta.sin()),
        };
        let roll = p.roll(u);
        let dt = 0.0005;
        for _ in 0..400 {
            s = p.rk4_step(&s, roll, dt);
        }
        let v = p.velocity(&s);
        let next = p.rk4_step(&s, roll, 1e-5);
        let a = (p.velocity(&next) - v) / 1e-5;
        let up = sphere::position(s.theta, s.phi);
        let kappa = up.dot(&v.cross(&a)) / v.norm().powi(3);
        let expected = p.g * u * (p.apparent_wind(&s).norm() / v.norm()).powi(2);
        assert!(
            (kappa - expected).abs() < 0.02 * expected,
            "geodesic curvature {kappa} vs {expected}"
        );
    }
}

/// The inertial kite over time, with the input delay of Eq. 1c and the crash detection of
/// [`crate::plant::Plant`].
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct DynamicPlant {
    /// Parameters.
    pub params: DynamicParams,
    /// RK4 sub-steps per communication step.
    pub substeps: u32,
    /// The state at `time`.
    pub state: DynamicState,
    /// Held inputs and the delay τ.
    pub delay: crate::delay::InputDelay,
    /// The time of `state` \[s\].
    pub time: f64,
}

impl DynamicPlant {
    /// Checks a restored state's invariants: every number finite, L, mass, area, C_L, E,
    /// g, ρ and z_ref > 0, gravity, w and the shear exponent >= 0.
    pub fn check(&self) -> Result<(), String> {
        let p = &self.params;
        let s = &self.state;
        for (name, x, ok) in [
            ("L", p.l, p.l > 0.0),
            ("mass", p.mass, p.mass > 0.0),
            ("area", p.area, p.area > 0.0),
            ("c_l", p.c_l, p.c_l > 0.0),
            ("E", p.e, p.e > 0.0),
            ("g", p.g, p.g > 0.0),
            ("rho", p.rho, p.rho > 0.0),
            ("gravity", p.gravity, p.gravity >= 0.0),
            ("w", p.w, p.w >= 0.0),
            ("shear_exponent", p.shear_exponent, p.shear_exponent >= 0.0),
            (
                "reference_height",
                p.reference_height,
                p.reference_height > 0.0,
            ),
            ("theta", s.theta, true),
            ("phi", s.phi, true),
            ("theta_dot", s.theta_dot, true),
            ("phi_dot", s.phi_dot, true),
            ("time", self.time, true),
        ] {
            if !(x.is_finite() && ok) {
                return Err(format!("{name} = {x} is outside its range"));
            }
        }
        self.delay.check()?;
        Ok(())
    }

    /// A kite at (θ, φ) flying with velocity angle ψ (Eq. 3's γ ≈ ψ) at the kinematic
    /// speed `w E cos θ`, whose input was `u_initial` before `t0`.
    pub fn new(
        params: DynamicParams,
        tau: f64,
        substeps: u32,
        start: &KiteState,
        t0: f64,
        u_initial: f64,
    ) -> Self {
        let speed = params.w * params.e * start.theta.cos();
        let direction = sphere::direction(start.theta, start.phi, start.psi) * speed;
        let theta_dot = direction.dot(&sphere::e_theta(start.theta, start.phi)) / params.l;
        let phi_dot = direction.dot(&sphere::e_phi(start.phi)) / (params.l * start.theta.sin());
        DynamicPlant {
            params,
            substeps: substeps.max(1),
            state: DynamicState {
                theta: start.theta,
                phi: start.phi,
                theta_dot,
                phi_dot,
            },
            delay: crate::delay::InputDelay::new(tau, u_initial),
            time: t0,
        }
    }

    /// The longest step \[s\] [`DynamicPlant::advance`] takes in at most
    /// [`crate::plant::MAX_SUBSTEPS_PER_STEP`] sub-steps of at most [`MAX_SUBSTEP`].
    pub fn max_step() -> f64 {
        MAX_SUBSTEP * crate::plant::MAX_SUBSTEPS_PER_STEP
    }

    /// Holds `u` over `[t, t + h)` and integrates to `t + h`, or to the crash.
    pub fn advance(&mut self, t: f64, h: f64, u: f64) -> crate::plant::Advance {
        use crate::plant::Advance;
        self.delay.hold(t, u);
        let end = t + h;
        let mut knots = self.delay.switches_in(t, end);
        knots.push(end);
        let mut start = t;
        for knot in knots {
            let roll = self.params.roll(self.delay.delayed_on(start, knot));
            let n = crate::plant::substeps_for(knot - start, h, self.substeps, MAX_SUBSTEP);
            let dt = (knot - start) / f64::from(n);
            for i in 0..n {
                let next = self.params.rk4_step(&self.state, roll, dt);
                let kinematic = KiteState {
                    theta: next.theta,
                    phi: next.phi,
                    psi: 0.0,
                };
                let finite = next.theta_dot.is_finite() && next.phi_dot.is_finite();
                let exit = crate::model::domain_exit(&kinematic)
                    .or((!finite).then_some(crate::model::DomainExit::NotFinite));
                if let Some(exit) = exit {
                    // Bisection for the crash time within the sub-step.
                    let (mut inside, mut outside) = (0.0, dt);
                    for _ in 0..crate::plant::CRASH_BISECTIONS {
                        let mid = 0.5 * (inside + outside);
                        let s = self.params.rk4_step(&self.state, roll, mid);
                        let k = KiteState {
                            theta: s.theta,
                            phi: s.phi,
                            psi: 0.0,
                        };
                        if crate::model::domain_exit(&k).is_some() {
                            outside = mid;
                        } else {
                            inside = mid;
                        }
                    }
                    self.state = self.params.rk4_step(&self.state, roll, outside);
                    self.time = start + f64::from(i) * dt + outside;
                    // The reason is the crash state's: a long sub-step can end below the
                    // ground after passing the zenith first.
                    let crashed_at = KiteState {
                        theta: self.state.theta,
                        phi: self.state.phi,
                        psi: 0.0,
                    };
                    return Advance::Crashed {
                        time: self.time,
                        exit: crate::model::domain_exit(&crashed_at).unwrap_or(exit),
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

    /// The outputs at `time`, as the kinematic plant reports them.
    pub fn outputs(&self) -> crate::plant::PlantOutputs {
        let p = &self.params;
        let s = &self.state;
        let u_delayed = self.delay.delayed_after(self.time);
        let roll = p.roll(u_delayed);
        let here = p.kinematic(s);
        // ψ̇ by a short look ahead along the motion.
        let dt = 1e-4;
        let ahead = p.kinematic(&p.rk4_step(s, roll, dt));
        let psi_dot = crate::model::wrap_angle(ahead.psi - here.psi) / dt;
        let position = sphere::position(s.theta, s.phi);
        let v = p.velocity(s);
        crate::plant::PlantOutputs {
            theta: s.theta,
            phi: s.phi,
            psi: crate::model::wrap_angle(here.psi),
            psi_dot,
            gamma: sphere::heading_towards(&position, &(position + v * 1e-6)),
            xyz: crate::model::position(&here, p.l),
            speed: v.norm(),
            u_delayed,
            u_effective: u_delayed,
            wind_speed: p.wind_at(p.l * position.z),
            wind_direction: 0.0,
            theta_m: s.theta,
            phi_m: s.phi,
        }
    }
}
