//! The Nonlinear Guidance Law on the sphere, Eq. 9-13: the virtual target point (VTP) is
//! where an auxiliary circle of geodesic radius `m` around the kite cuts the path, searched
//! only in the window `[s_k, s_k + δ]` ahead of the last VTP, and its speed along the path
//! is limited to `[v_min, v_max]` (Eq. 12). The desired velocity angle points along the
//! geodesic from the kite to the VTP (Eq. 13).
//!
//! Table II of the paper is garbled around `δ`, `v_max` and `v_min` (values and units are
//! shifted by a row). Interpretation used here: `δ = l_d / 7` is an arc length \[rad\], and
//! `v_min = 0`, `v_max = l_d / (35 T_s)` are VTP speeds along the unit-sphere path
//! [rad/s], so the VTP advances at most a 35th of the path per sample. With the default
//! path that is 2.1 rad/s, faster than the kite's 1.2 rad/s (30 m/s on a 25 m tether),
//! so the VTP can always keep ahead of the kite, and never moves backwards.

use crate::path::{Path, CHORD_POINTS_REACH};
use crate::sphere::{self, Vec3};
use crate::trig;

/// Samples of the path per root-search interval inside the window.
const STRIDE: usize = 8;

/// The guidance parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct GuidanceParams {
    /// Geodesic radius of the auxiliary circle `m` \[rad\].
    pub m: f64,
    /// Search window `δ` [rad of path].
    pub delta: f64,
    /// Least VTP speed `v_min` [rad/s].
    pub v_min: f64,
    /// Greatest VTP speed `v_max` [rad/s].
    pub v_max: f64,
    /// Sample period `T_s` \[s\].
    pub ts: f64,
}

/// What the guidance decided at one sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Target {
    /// The VTP's arc length, unwrapped (it only grows).
    pub s: f64,
    /// The VTP.
    pub point: Vec3,
    /// The desired velocity angle, Eq. 13 \[rad\].
    pub gamma_des: f64,
    /// Whether the circle cuts the path in the window (false: Eq. 10 used).
    pub intersected: bool,
}

/// The NLGL state: the last VTP's arc length.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Guidance {
    /// `s_k`, or `None` before the first sample.
    pub s: Option<f64>,
}

impl Guidance {
    /// Chooses the next VTP for the kite at `a` (a unit vector) and the velocity angle to it.
    pub fn step(&mut self, path: &Path, params: &GuidanceParams, a: &Vec3) -> Target {
        // Eq. 9: the first VTP is the point of the path closest to the kite.
        let s_k = self
            .s
            .unwrap_or_else(|| path.closest_in(a, 0.0, path.length()).0);
        // Eq. 11: the intersection closest to s_k, the first one ahead of it (the roots
        // come in increasing order, all at or after s_k).
        let first = roots(path, a, params.m, s_k, s_k + params.delta).next();
        let candidate = match first {
            Some(s) => s,
            // Eq. 10: no intersection, the closest point of the window.
            None => path.closest_in(a, s_k, s_k + params.delta).0,
        };
        // Eq. 12: the VTP moves at a speed within [v_min, v_max].
        let s = candidate.clamp(
            s_k + params.v_min * params.ts,
            s_k + params.v_max * params.ts,
        );
        self.s = Some(s);
        let point = path.point(s);
        Target {
            s,
            point,
            gamma_des: sphere::heading_towards(a, &point),
            intersected: first.is_some(),
        }
    }
}

/// The arc lengths in `[from, to]` where the path is at geodesic distance `m` from `a`.
pub fn intersections(path: &Path, a: &Vec3, m: f64, from: f64, to: f64) -> Vec<f64> {
    roots(path, a, m, from, to).collect()
}

/// The roots of [`intersections`] in increasing order, found as they are needed: a scan
/// every [`STRIDE`] samples for a change of side of the circle, then a secant refinement
/// on the geodesic distance in the interval where it changed.
fn roots<'a>(
    path: &'a Path,
    a: &'a Vec3,
    m: f64,
    from: f64,
    to: f64,
) -> impl Iterator<Item = f64> + 'a {
    let step = path.spacing() * STRIDE as f64;
    let n = (((to - from) / step).ceil() as usize).max(1);
    let step = (to - from) / n as f64;
    let f = move |s: f64| sphere::distance(&path.point(s), a) - m;
    // Inside the circle (geodesic distance below m) is p · a > cos m for unit vectors: the
    // scan needs no arctangent, only the refinement does, and so does a point on the
    // circle to rounding, where the two could disagree.
    let cos_m = trig::cos(m);
    let inside = move |s: f64| {
        let margin = path.point(s).dot(a) - cos_m;
        if margin.abs() > 1e-12 {
            margin > 0.0
        } else {
            f(s) < 0.0
        }
    };
    // The scan's points as chord points q: inside is q · a > cos m |q|, decided on squares
    // (cos m > 0: m < π/2) without a square root, and by `inside` itself within a band
    // far wider than the chord points' rounding, so that every decision is `inside`'s.
    let cos_m_squared = cos_m * cos_m;
    let chords_apply = cos_m > 0.0
        && step > 0.0
        && step <= path.length()
        && from.abs() <= CHORD_POINTS_REACH
        && (from + n as f64 * step).abs() <= CHORD_POINTS_REACH;
    let mut chords = chords_apply.then(|| path.chord_points(from, step, n));
    let mut side = move |k: usize| {
        let Some(q) = chords.as_mut().and_then(Iterator::next) else {
            return inside(from + k as f64 * step);
        };
        let (along, norm_squared) = (q.dot(a), q.norm_squared());
        let excess = along * along - cos_m_squared * norm_squared;
        if excess.abs() > 1e-9 * norm_squared {
            along > 0.0 && excess > 0.0
        } else {
            inside(from + k as f64 * step)
        }
    };
    let mut was_inside = side(0);
    (1..=n).filter_map(move |k| {
        let s = from + k as f64 * step;
        let now_inside = side(k);
        if now_inside == was_inside {
            return None;
        }
        was_inside = now_inside;
        Some(refine(&f, from + (k - 1) as f64 * step, s, step))
    })
}

/// The root of `f` within `step` before `s`, where the scan saw it change side between
/// its points `before` and `s`: linear interpolation between them (as a scan of `f` itself
/// would have them), then secant steps (the distance is smooth in the arc length).
fn refine(f: &impl Fn(f64) -> f64, before: f64, s: f64, step: f64) -> f64 {
    let (previous, value) = (f(before), f(s));
    let mut s0 = s - step;
    let mut s1 = (s0 + step * previous / (previous - value)).clamp(s - step, s);
    // f at s0 is known: at the scan's point, then the previous secant step's.
    let mut f0 = f(s0);
    for _ in 0..2 {
        let f1 = f(s1);
        if f1 == f0 {
            break;
        }
        let next = s1 - f1 * (s1 - s0) / (f1 - f0);
        (s0, f0) = (s1, f1);
        s1 = next.clamp(s - step, s);
    }
    s1
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::TAU;

    /// A circle path of geodesic radius `r` around (θ, φ) = (0.6, 0), flown with φ
    /// decreasing at the top.
    fn circle(r: f64) -> (Path, Vec3) {
        let (theta, phi) = (0.6, 0.0);
        let c = sphere::position(theta, phi);
        let (e1, e2) = (sphere::e_theta(theta, phi), sphere::e_phi(phi));
        let points: Vec<(f64, f64)> = (0..200)
            .map(|k| {
                let t = TAU * k as f64 / 200.0;
                sphere::angles(&sphere::exp_map(
                    &c,
                    &(e1 * (r * t.cos()) + e2 * (r * t.sin())),
                ))
            })
            .collect();
        (Path::through(&points).unwrap(), c)
    }

    #[test]
    fn the_auxiliary_circle_meets_a_circle_path_where_spherical_trigonometry_says() {
        // Kite on the path circle (radius r around c); the auxiliary circle of radius m
        // around it cuts the path at the points whose central angle α (seen from c)
        // satisfies cos m = cos² r + sin² r cos α.
        let (r, m) = (0.3, 0.1);
        let (path, c) = circle(r);
        let a = path.point(0.0);
        let roots = intersections(&path, &a, m, -0.5, 0.5);
        assert_eq!(roots.len(), 2, "{roots:?}");
        let alpha = ((m.cos() - r.cos().powi(2)) / r.sin().powi(2)).acos();
        for s in &roots {
            let q = path.point(*s);
            assert!((sphere::distance(&q, &a) - m).abs() < 1e-9);
            let seen = ((q - c * q.dot(&c)).normalize())
                .dot(&(a - c * a.dot(&c)).normalize())
                .acos();
            assert!((seen - alpha).abs() < 1e-6, "{seen} vs {alpha}");
            assert!((s.abs() - alpha * r.sin()).abs() < 1e-4, "arc length {s}");
        }
    }

    /// The scan's sides decided on chord points are those of the unit points: the roots
    /// equal, to the bit, those of a scan that normalises every point (the decision as
    /// it is written in Eq. 11's terms: geodesic distance below m), for kites near and
    /// on the eight, windows far out in arc length and circles through the scan's own
    /// points, where only the band's fallback decides alike.
    #[test]
    fn the_roots_are_those_of_a_scan_of_unit_points() {
        let path = Path::figure_eight(&crate::path::FigureEight::default()).unwrap();
        let l = path.length();
        let scan_of_unit_points = |a: &Vec3, m: f64, from: f64, to: f64| -> Vec<f64> {
            let step = path.spacing() * STRIDE as f64;
            let n = (((to - from) / step).ceil() as usize).max(1);
            let step = (to - from) / n as f64;
            let f = |s: f64| sphere::distance(&path.point(s), a) - m;
            let inside = |s: f64| {
                let margin = path.point(s).dot(a) - trig::cos(m);
                if margin.abs() > 1e-12 {
                    margin > 0.0
                } else {
                    f(s) < 0.0
                }
            };
            let mut was_inside = inside(from);
            let mut found = Vec::new();
            for k in 1..=n {
                let s = from + k as f64 * step;
                if inside(s) == was_inside {
                    continue;
                }
                was_inside = !was_inside;
                let s1 = refine(&f, from + (k - 1) as f64 * step, s, step);
                found.push(s1);
            }
            found
        };
        let mut random = crate::random::Stream::new(5, 0);
        let mut roots = 0;
        for case in 0..3000 {
            let s = l * random.uniform();
            let offset = Vec3::new(random.normal(), random.normal(), random.normal());
            let a = (path.point(s) + offset * 0.05 * random.uniform()).normalize();
            // Laps far out too, the last just within the chord points' reach.
            let far = (CHORD_POINTS_REACH / l).floor() * l - l;
            let from = s - 0.05 + [0.0, 7.0 * l, -3.0 * l, 300.0 * l, far][case % 5];
            let to = from + 0.5 * random.uniform();
            // One circle in three exactly through one of the scan's points (within a
            // rounding or a little more): the sides' ties, which the band decides.
            let m = if case % 3 == 0 {
                let n = (((to - from) / (path.spacing() * STRIDE as f64)).ceil() as usize).max(1);
                let j = (random.uniform() * n as f64) as usize;
                let through =
                    sphere::distance(&a, &path.point(from + j as f64 * ((to - from) / n as f64)));
                through + [0.0, 1e-12, -3e-10, 1e-9][case / 3 % 4]
            } else {
                0.02 + 0.2 * random.uniform()
            };
            let expected = scan_of_unit_points(&a, m, from, to);
            roots += expected.len();
            let found = intersections(&path, &a, m, from, to);
            assert_eq!(
                found.iter().map(|s| s.to_bits()).collect::<Vec<_>>(),
                expected.iter().map(|s| s.to_bits()).collect::<Vec<_>>(),
                "case {case}: {found:?} vs {expected:?}"
            );
        }
        assert!(roots > 1000, "the cases cut the path {roots} times");
    }

    #[test]
    fn the_vtp_is_the_intersection_ahead_and_gamma_des_points_at_it() {
        let (r, m) = (0.3, 0.1);
        let (path, _) = circle(r);
        let params = GuidanceParams {
            m,
            delta: 0.5,
            v_min: 0.0,
            v_max: 100.0,
            ts: 0.03,
        };
        let mut guidance = Guidance::default();
        let a = path.point(0.2);
        let target = guidance.step(&path, &params, &a);
        // Eq. 9 starts at s = 0.2 (the kite is on the path); the window then holds only
        // the forward intersection.
        assert!(target.intersected);
        assert!((sphere::distance(&target.point, &a) - m).abs() < 1e-9);
        assert!(target.s > 0.2);
        let (theta, phi) = sphere::angles(&a);
        let d = sphere::direction(theta, phi, target.gamma_des);
        let towards = (target.point - a * a.dot(&target.point)).normalize();
        assert!((d - towards).norm() < 1e-12);
    }

    #[test]
    fn far_from_the_path_the_vtp_is_the_closest_point_and_its_speed_is_limited() {
        let (path, c) = circle(0.3);
        let params = GuidanceParams {
            m: 0.05,
            delta: 0.4,
            v_min: 0.0,
            v_max: 1.0,
            ts: 0.03,
        };
        // At the centre, 0.3 rad from every point: no intersection.
        let mut guidance = Guidance { s: Some(1.0) };
        let target = guidance.step(&path, &params, &c);
        assert!(!target.intersected);
        assert!(
            (target.s - (1.0 + 0.03)).abs() < 1e-12,
            "limited to v_max T_s: {}",
            target.s
        );
        // Never backwards (v_min = 0).
        let behind = path.point(0.5);
        let mut guidance = Guidance { s: Some(1.0) };
        let target = guidance.step(&path, &params, &behind);
        assert!(target.s >= 1.0);
    }
}
