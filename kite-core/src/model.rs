//! The three-state kite model of the paper's Section II (after Erhard and Strauch).
//!
//! Conventions (Appendix, Eq. 18): `p = [cos θ, sin θ sin φ, sin θ cos φ]` on the unit
//! sphere, `e_x` downwind, `e_z` up, so the height is `L sin θ cos φ` and the ground is
//! `z <= 0`. θ is the angle from the wind axis, φ the angle of the tether's projection on
//! the `yz` plane from the vertical, ψ the kite's heading.

use crate::trig;
use nalgebra::Matrix4;
use std::f64::consts::FRAC_PI_2;

/// The parameters of Eq. 1-2.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct KiteParams {
    /// Tether length `L` \[m\].
    pub l: f64,
    /// Glide ratio `E` [-].
    pub e: f64,
    /// Steering gain `g` [1/m] (turn rate per unit of input per airspeed).
    pub g: f64,
    /// Wind speed `w` [m/s], along `e_x`.
    pub w: f64,
}

impl KiteParams {
    /// The kite of the paper's Table I: `L` = 25 m, `E` = 5, `g` = 1.2 1/m, `w` = 7 m/s;
    /// the plant's and the controller's defaults.
    pub const PAPER: KiteParams = KiteParams {
        l: 25.0,
        e: 5.0,
        g: 1.2,
        w: 7.0,
    };
}

/// The kite's state: position angles θ, φ and heading ψ \[rad\].
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct KiteState {
    /// θ \[rad\].
    pub theta: f64,
    /// φ \[rad\].
    pub phi: f64,
    /// ψ \[rad\] (not wrapped: the integrator keeps it continuous).
    pub psi: f64,
}

/// The time derivatives of a [`KiteState`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KiteRates {
    /// dθ/dt [rad/s].
    pub theta_dot: f64,
    /// dφ/dt [rad/s].
    pub phi_dot: f64,
    /// dψ/dt [rad/s].
    pub psi_dot: f64,
}

/// Airflow along the kite's roll axis, Eq. 2: `w̄ = w E cos θ` [m/s].
pub fn airspeed(p: &KiteParams, theta: f64) -> f64 {
    p.w * p.e * trig::cos(theta)
}

/// [`airspeed`] from the state's [`Angles`].
pub fn airspeed_at(p: &KiteParams, a: &Angles) -> f64 {
    p.w * p.e * a.cos_theta
}

/// Eq. 1a-1c with the (already delayed) input `u_delayed = u(t - τ)`.
pub fn rates(p: &KiteParams, s: &KiteState, u_delayed: f64) -> KiteRates {
    rates_with_turn(p, s, p.g * u_delayed)
}

/// Eq. 1a-1c with the steering term given as `g u(t - τ)` (so that a turn-rate model
/// other than Eq. 1c, such as the adaptive filter of Eq. 6, can drive the same equations).
pub fn rates_with_turn(p: &KiteParams, s: &KiteState, g_u: f64) -> KiteRates {
    rates_at(p, &Angles::of(s), g_u)
}

/// The sines and cosines of θ and ψ, which Eq. 1 and its Jacobian share.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Angles {
    /// sin θ.
    pub sin_theta: f64,
    /// cos θ.
    pub cos_theta: f64,
    /// sin ψ.
    pub sin_psi: f64,
    /// cos ψ.
    pub cos_psi: f64,
}

impl Angles {
    /// The angles of `s`.
    pub fn of(s: &KiteState) -> Self {
        let (sin_theta, cos_theta) = trig::sin_cos(s.theta);
        let (sin_psi, cos_psi) = trig::sin_cos(s.psi);
        Angles {
            sin_theta,
            cos_theta,
            sin_psi,
            cos_psi,
        }
    }
}

/// [`rates_with_turn`] from the state's [`Angles`].
pub fn rates_at(p: &KiteParams, a: &Angles, g_u: f64) -> KiteRates {
    // Eq. 1a with w_bar tan θ / E = w sin θ, and one division for 1a and 1b (a third of
    // the divisions: they are the dearest operations of the plant's sub-steps).
    let w_bar = airspeed_at(p, a);
    let over_l_sin_theta = 1.0 / (p.l * a.sin_theta);
    let theta_dot = (w_bar * a.cos_psi - p.w * a.sin_theta) * a.sin_theta * over_l_sin_theta;
    let phi_dot = -w_bar * a.sin_psi * over_l_sin_theta;
    let psi_dot = w_bar * g_u + phi_dot * a.cos_theta;
    KiteRates {
        theta_dot,
        phi_dot,
        psi_dot,
    }
}

/// The Jacobian of Eq. 1 (with the turn `g_u` given, as [`rates_with_turn`]) in
/// `(θ, φ, ψ, c)`, where the wind is `c ŵ` and `p.w` is already `c ŵ` (so `rates` are
/// proportional to `c`, and their derivative in `c` is `rates / c`); the last row, `ċ = 0`,
/// is zero.
pub fn rates_jacobian(
    p: &KiteParams,
    a: &Angles,
    rates: &KiteRates,
    g_u: f64,
    c: f64,
) -> Matrix4<f64> {
    let Angles {
        sin_theta: st,
        cos_theta: ct,
        sin_psi: sp,
        cos_psi: cp,
    } = *a;
    let (w, e, l) = (p.w, p.e, p.l);
    let k = w / l;
    let dphi_dtheta = k * e * sp / (st * st);
    let dphi_dpsi = -k * e * ct / st * cp;
    let mut jacobian = Matrix4::zeros();
    jacobian[(0, 0)] = k * (-e * st * cp - ct);
    jacobian[(0, 2)] = -k * e * ct * sp;
    jacobian[(0, 3)] = rates.theta_dot / c;
    jacobian[(1, 0)] = dphi_dtheta;
    jacobian[(1, 2)] = dphi_dpsi;
    jacobian[(1, 3)] = rates.phi_dot / c;
    jacobian[(2, 0)] = -w * e * st * g_u + dphi_dtheta * ct - rates.phi_dot * st;
    jacobian[(2, 2)] = dphi_dpsi * ct;
    jacobian[(2, 3)] = rates.psi_dot / c;
    jacobian
}

/// The velocity angle γ, Eq. 3, as a two-argument arctangent on (-π, π].
///
/// Sign convention (decided here, see the issue): Eq. 3 as printed,
/// `atan(φ̇ sin θ / θ̇)`, drops the minus sign of Eq. 1b; its second form,
/// `atan2(sin ψ, cos ψ - tan θ / E)`, is the one used. It measures the velocity from the
/// direction of increasing θ towards decreasing φ, so that γ = ψ when `tan θ / E` is
/// negligible and a positive input, which increases ψ (Eq. 1c), increases γ.
pub fn velocity_angle(p: &KiteParams, s: &KiteState) -> f64 {
    let (sin_psi, cos_psi) = trig::sin_cos(s.psi);
    trig::atan2(sin_psi, cos_psi - trig::tan(s.theta) / p.e)
}

/// [`velocity_angle`] from the state's [`Angles`], for a caller that has them (no
/// further `sin_cos` or `tan`; the same to a rounding).
pub fn velocity_angle_at(p: &KiteParams, a: &Angles) -> f64 {
    trig::atan2(a.sin_psi, a.cos_psi - a.sin_theta / (a.cos_theta * p.e))
}

/// The kite's speed over the sphere, `|v| = L sqrt(θ̇² + (φ̇ sin θ)²)` [m/s].
pub fn speed(p: &KiteParams, s: &KiteState) -> f64 {
    let r = rates(p, s, 0.0);
    p.l * trig::hypot(r.theta_dot, r.phi_dot * trig::sin(s.theta))
}

/// The position on the sphere of radius `l`, Eq. 18: `[x, y, z]` \[m\].
pub fn position(s: &KiteState, l: f64) -> [f64; 3] {
    let (st, ct) = trig::sin_cos(s.theta);
    let (sp, cp) = trig::sin_cos(s.phi);
    [l * ct, l * st * sp, l * st * cp]
}

/// Why a state lies outside the model's domain.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DomainExit {
    /// The kite touched the ground: `z = L sin θ cos φ <= 0`.
    Ground,
    /// θ reached π/2: the kite is above the ground station and Eq. 2 gives no airflow.
    Zenith,
    /// A state variable is not finite.
    NotFinite,
}

impl DomainExit {
    /// A short description for log lines.
    pub fn describe(self) -> &'static str {
        match self {
            DomainExit::Ground => "touched the ground (z <= 0)",
            DomainExit::Zenith => "left the model's domain (theta >= pi/2)",
            DomainExit::NotFinite => "left the model's domain (non-finite state)",
        }
    }
}

/// `None` inside the domain (z > 0, 0 < θ < π/2), else why not.
pub fn domain_exit(s: &KiteState) -> Option<DomainExit> {
    if !(s.theta.is_finite() && s.phi.is_finite() && s.psi.is_finite()) {
        Some(DomainExit::NotFinite)
    } else if touches_ground(s) {
        Some(DomainExit::Ground)
    } else if s.theta >= FRAC_PI_2 {
        Some(DomainExit::Zenith)
    } else {
        None
    }
}

/// `z = L sin θ cos φ <= 0` or `θ <= 0`, decided without trigonometry where it can be
/// (the plant asks at every sub-step): for `1e-150 < θ <= π` (f64's π lies below the true
/// π, so sin θ > 0, and the product cannot underflow) and `|φ| <= 4.7` (below 3π/2) the
/// sign of z is that of cos φ, positive exactly for `|φ| <= π/2` in f64 (whose π/2 lies
/// below the true one). Elsewhere the product itself.
fn touches_ground(s: &KiteState) -> bool {
    if s.theta > 1e-150 && s.theta <= std::f64::consts::PI && s.phi.abs() <= 4.7 {
        s.phi.abs() > FRAC_PI_2
    } else {
        trig::sin(s.theta) * trig::cos(s.phi) <= 0.0 || s.theta <= 0.0
    }
}

/// One classical fourth-order Runge-Kutta step of Eq. 1 with the input held at `u_delayed`.
pub fn rk4_step(p: &KiteParams, s: &KiteState, u_delayed: f64, dt: f64) -> KiteState {
    rk4_step_with_turn(p, s, p.g * u_delayed, dt)
}

/// [`rk4_step`] with the steering term `g u` given (see [`rates_with_turn`]).
pub fn rk4_step_with_turn(p: &KiteParams, s: &KiteState, g_u: f64, dt: f64) -> KiteState {
    let k1 = rates_with_turn(p, s, g_u);
    let k2 = rates_with_turn(p, &rk4_stage(s, &k1, dt / 2.0), g_u);
    let k3 = rates_with_turn(p, &rk4_stage(s, &k2, dt / 2.0), g_u);
    let k4 = rates_with_turn(p, &rk4_stage(s, &k3, dt), g_u);
    rk4_update(s, [&k1, &k2, &k3, &k4], dt)
}

/// [`rk4_step_with_turn`] (the same state, to the bit) for the state `(θ, φ, ψ, c)` with
/// the wind `c ŵ` (`p.w` is already `c ŵ`), carrying the tangent `jacobian` (the
/// derivative of the state in whatever it started from) through every stage: the exact
/// derivative of the RK4 map, at the cost of one run.
pub fn rk4_step_with_jacobian(
    p: &KiteParams,
    s: &KiteState,
    c: f64,
    jacobian: &Matrix4<f64>,
    g_u: f64,
    dt: f64,
) -> (KiteState, Matrix4<f64>) {
    let stage = |s: &KiteState, tangent: &Matrix4<f64>| {
        let angles = Angles::of(s);
        let rates = rates_at(p, &angles, g_u);
        (rates, rates_jacobian(p, &angles, &rates, g_u, c) * tangent)
    };
    let (k1, d1) = stage(s, jacobian);
    let (k2, d2) = stage(&rk4_stage(s, &k1, dt / 2.0), &(jacobian + d1 * (dt / 2.0)));
    let (k3, d3) = stage(&rk4_stage(s, &k2, dt / 2.0), &(jacobian + d2 * (dt / 2.0)));
    let (k4, d4) = stage(&rk4_stage(s, &k3, dt), &(jacobian + d3 * dt));
    (
        rk4_update(s, [&k1, &k2, &k3, &k4], dt),
        jacobian + (d1 + d2 * 2.0 + d3 * 2.0 + d4) * (dt / 6.0),
    )
}

/// An RK4 stage's state: `s + f k`.
pub(crate) fn rk4_stage(s: &KiteState, k: &KiteRates, f: f64) -> KiteState {
    KiteState {
        theta: s.theta + f * k.theta_dot,
        phi: s.phi + f * k.phi_dot,
        psi: s.psi + f * k.psi_dot,
    }
}

/// RK4's weighted mean of the four stages' rates.
pub(crate) fn rk4_mean(a: f64, b: f64, c: f64, d: f64) -> f64 {
    // A product by the constant 1/6, not a division: the same to a rounding, a fifth of
    // the time.
    (a + 2.0 * b + 2.0 * c + d) * (1.0 / 6.0)
}

/// The state after an RK4 step of `dt` from `s` with the stages' rates `k`.
pub(crate) fn rk4_update(s: &KiteState, k: [&KiteRates; 4], dt: f64) -> KiteState {
    let [k1, k2, k3, k4] = k;
    KiteState {
        theta: s.theta + dt * rk4_mean(k1.theta_dot, k2.theta_dot, k3.theta_dot, k4.theta_dot),
        phi: s.phi + dt * rk4_mean(k1.phi_dot, k2.phi_dot, k3.phi_dot, k4.phi_dot),
        psi: s.psi + dt * rk4_mean(k1.psi_dot, k2.psi_dot, k3.psi_dot, k4.psi_dot),
    }
}

/// The heading ψ that gives velocity angle γ at θ (Eq. 3 inverted): the root of
/// `sin(ψ - γ) = -(tan θ / E) sin γ` next to γ.
pub fn heading_for(p: &KiteParams, theta: f64, gamma: f64) -> f64 {
    let offset = trig::asin((-trig::tan(theta) / p.e * trig::sin(gamma)).clamp(-1.0, 1.0));
    wrap_angle(gamma + offset)
}

/// An angle wrapped to (-π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let wrapped = a - two_pi * ((a + std::f64::consts::PI) / two_pi).floor();
    // floor maps a = π to -π; the convention here is (-π, π].
    if wrapped <= -std::f64::consts::PI {
        wrapped + two_pi
    } else {
        wrapped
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

    #[test]
    fn eq1_at_a_hand_computed_point() {
        // θ = π/4, φ = 0.1, ψ = π/2, u = 0.1: w̄ = 35 cos(π/4) = 24.7487...
        let s = KiteState {
            theta: std::f64::consts::FRAC_PI_4,
            phi: 0.1,
            psi: FRAC_PI_2,
        };
        let r = rates(&P, &s, 0.1);
        let w_bar = 35.0 * std::f64::consts::FRAC_1_SQRT_2;
        assert!((r.theta_dot - w_bar / 25.0 * (0.0 - 1.0 / 5.0)).abs() < 1e-15);
        let phi_dot = -w_bar / (25.0 * std::f64::consts::FRAC_1_SQRT_2);
        assert!((r.phi_dot - phi_dot).abs() < 1e-14);
        assert!(
            (r.psi_dot - (w_bar * 1.2 * 0.1 + phi_dot * std::f64::consts::FRAC_1_SQRT_2)).abs()
                < 1e-14
        );
    }

    #[test]
    fn eq3_velocity_angle_matches_the_velocity_direction() {
        // γ measured from +θ towards -φ: compare with atan2(-φ̇ sin θ, θ̇) from Eq. 1.
        for psi in [-3.0, -1.0, 0.0, 0.5, 2.0, 3.1] {
            let s = KiteState {
                theta: 0.6,
                phi: 0.2,
                psi,
            };
            let r = rates(&P, &s, 0.0);
            let expected = (-r.phi_dot * s.theta.sin()).atan2(r.theta_dot);
            assert!(
                (velocity_angle(&P, &s) - expected).abs() < 1e-12,
                "psi {psi}"
            );
        }
    }

    #[test]
    fn positive_input_increases_gamma() {
        let s = KiteState {
            theta: 0.5,
            phi: 0.0,
            psi: 1.0,
        };
        let later = rk4_step(&P, &s, 0.1, 0.01);
        let free = rk4_step(&P, &s, 0.0, 0.01);
        assert!(velocity_angle(&P, &later) > velocity_angle(&P, &free));
    }

    #[test]
    fn eq18_position_and_ground() {
        let s = KiteState {
            theta: FRAC_PI_2,
            phi: 0.0,
            psi: 0.0,
        };
        let [x, y, z] = position(&s, 25.0);
        assert!(x.abs() < 1e-12 && y.abs() < 1e-12 && (z - 25.0).abs() < 1e-12);
        assert_eq!(
            domain_exit(&KiteState {
                theta: 0.5,
                phi: 1.6,
                psi: 0.0
            }),
            Some(DomainExit::Ground)
        );
        assert_eq!(
            domain_exit(&KiteState {
                theta: 1.6,
                phi: 0.0,
                psi: 0.0
            }),
            Some(DomainExit::Zenith)
        );
        assert_eq!(
            domain_exit(&KiteState {
                theta: 0.5,
                phi: 0.3,
                psi: 9.0
            }),
            None
        );
    }

    /// The ground test without trigonometry decides as `sin θ cos φ <= 0 || θ <= 0` does:
    /// around φ = ±π/2 to the last bits, across the range, and where it falls back.
    #[test]
    fn the_ground_test_agrees_with_the_height() {
        let by_height =
            |s: &KiteState| trig::sin(s.theta) * trig::cos(s.phi) <= 0.0 || s.theta <= 0.0;
        let mut phis: Vec<f64> = Vec::new();
        for edge in [FRAC_PI_2, -FRAC_PI_2, 4.7, -4.7] {
            let mut x = edge;
            for _ in 0..64 {
                x = f64::from_bits(x.to_bits() - 1);
            }
            for _ in 0..128 {
                phis.push(x);
                x = f64::from_bits(x.to_bits() + 1);
            }
        }
        let mut rng = crate::random::Stream::new(7, 3);
        phis.extend((0..2000).map(|_| -6.0 + 12.0 * rng.uniform()));
        let thetas = [
            -0.1,
            0.0,
            1e-300,
            1e-150,
            1e-100,
            0.3,
            FRAC_PI_2,
            3.0,
            std::f64::consts::PI,
            3.2,
        ];
        for &theta in &thetas {
            for &phi in &phis {
                let s = KiteState {
                    theta,
                    phi,
                    psi: 0.0,
                };
                assert_eq!(
                    touches_ground(&s),
                    by_height(&s),
                    "theta {theta}, phi {phi:e}"
                );
            }
        }
    }

    #[test]
    fn rk4_is_fourth_order() {
        // Halving dt divides the error at t = 1 s by about 16.
        let s0 = KiteState {
            theta: 0.4,
            phi: 0.3,
            psi: 0.7,
        };
        let run = |n: usize| {
            let mut s = s0;
            for _ in 0..n {
                s = rk4_step(&P, &s, 0.05, 1.0 / n as f64);
            }
            s
        };
        let reference = run(4096);
        let e1 = (run(32).psi - reference.psi).abs();
        let e2 = (run(64).psi - reference.psi).abs();
        let ratio = e1 / e2;
        assert!((12.0..20.0).contains(&ratio), "error ratio {ratio}");
    }

    #[test]
    fn heading_for_inverts_eq3() {
        for gamma in [-2.5, -1.0, 0.0, 0.4, 1.5, 3.0] {
            let psi = heading_for(&P, 0.6, gamma);
            let s = KiteState {
                theta: 0.6,
                phi: 0.0,
                psi,
            };
            assert!(
                (velocity_angle(&P, &s) - gamma).abs() < 1e-12,
                "gamma {gamma}"
            );
        }
    }

    #[test]
    fn wrap_angle_is_on_the_half_open_circle() {
        use std::f64::consts::PI;
        assert_eq!(wrap_angle(PI), PI);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-15);
        assert!((wrap_angle(3.0 * PI + 0.5) - (-PI + 0.5)).abs() < 1e-12);
        assert!((wrap_angle(-0.25) + 0.25).abs() < 1e-15);
    }
}
