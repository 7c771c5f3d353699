//! The desired path (Section III): a closed curve on the unit sphere with the periodic
//! arc-length parametrisation of Eq. 4, `c_d(s) = c̄_d(s - floor(s / l_d) l_d)`.
//!
//! Two sources: a built-in figure-of-eight ([`FigureEight`], a lemniscate of Gerono laid on
//! the sphere around its centre) and a list of (θ, φ) points in flight order, joined by a
//! periodic cubic spline. Either is resampled at [`SAMPLES`] points equally spaced in arc
//! length. A path is accepted only if it stays above the ground (and below θ = π/2) and
//! its geodesic curvature stays within what the steering can fly (Eq. 16:
//! `|κ_g| <= κ_max = L g u_max`).

use crate::sphere::{self, Vec3};
use crate::trig;
use std::sync::{Arc, OnceLock};

/// Points of the arc-length resampling.
pub const SAMPLES: usize = 4096;

/// The most points a path may be given (a path file's rows): bounds what resampling it
/// allocates.
pub const MAX_POINTS: usize = 100_000;

/// The largest path file read \[bytes\] (100 000 rows of two numbers with room to spare).
pub const MAX_FILE_BYTES: u64 = 8 << 20;

/// Dense points the spline through a path's points is sampled at, in all (at most 256
/// per segment, at least 4).
const DENSE_POINTS: usize = 32 * SAMPLES;

/// The largest turn between two successive samples a path may make \[rad\]: a path within
/// any κ_max of this model turns by `κ ds`, a few mrad; a cusp or a reversal by ~π.
const MAX_TURN_PER_SAMPLE: f64 = 0.5;

/// Two stretches of a path closer than this run along each other \[rad\]...
const OVERLAP_TOLERANCE: f64 = 1e-3;
/// ...when they do so for longer than this \[rad\] (a crossing at 5° is within the
/// tolerance for 0.023 rad).
const OVERLAP_LENGTH: f64 = 0.05;
/// Stretches less than this apart along the path are neighbours, not an overlap \[rad\].
const OVERLAP_SEPARATION: f64 = 0.2;

/// The arc lengths \[rad\] up to which [`Path::chord_points`] may stand in for `point`'s
/// in a side test with a band of 1e-9: `point` takes the rounding of each arc length
/// `from + k step` (about 1.5 ulp of it, 2e-11 rad here) and the chord points' additions
/// do not. 1e5 rad is about a day of flight along the path.
pub const CHORD_POINTS_REACH: f64 = 1e5;

/// Samples per block of the coarse pass of [`Path::closest_in`] (a block is skipped
/// when it cannot hold a nearer sample).
const COARSE_BLOCK: usize = 64;

/// Samples between the points of the coarse pass of [`Path::closest_in`].
const COARSE_STRIDE: usize = 8;

/// Half-width, in samples, of the finite-difference stencil of the curvature.
const CURVATURE_STENCIL: i64 = 16;

/// Why a path cannot be flown (the messages say what each field is).
#[allow(missing_docs)]
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PathError {
    #[error("a path needs at least {min} points, this one has {got}")]
    TooFewPoints { min: usize, got: usize },
    #[error(
        "point {index} (theta = {theta}, phi = {phi}) is not finite or repeats its predecessor"
    )]
    BadPoint { index: usize, theta: f64, phi: f64 },
    #[error("the path touches the ground (z <= 0) near s = {s:.4} rad: theta = {theta:.4}, phi = {phi:.4} rad")]
    Ground { s: f64, theta: f64, phi: f64 },
    #[error("the path reaches theta >= pi/2 (above the ground station) near s = {s:.4} rad: theta = {theta:.4}, phi = {phi:.4} rad")]
    Zenith { s: f64, theta: f64, phi: f64 },
    #[error("the path's geodesic curvature {kappa:.3} rad^-1 near s = {s:.4} rad (theta = {theta:.4}, phi = {phi:.4}) exceeds kappa_max = L g u_max = {kappa_max:.3} rad^-1")]
    TooCurved {
        kappa: f64,
        kappa_max: f64,
        s: f64,
        theta: f64,
        phi: f64,
    },
    #[error("path file: {0}")]
    File(String),
    #[error("a path has at most {max} points, this one has {got}")]
    TooManyPoints { max: usize, got: usize },
    #[error("the path turns back on itself (a cusp or a reversal: {angle_deg:.0} deg within {ds:.5} rad) near s = {s:.4} rad: theta = {theta:.4}, phi = {phi:.4} rad")]
    TurnsBack {
        angle_deg: f64,
        ds: f64,
        s: f64,
        theta: f64,
        phi: f64,
    },
    #[error("the path runs along itself for {length:.3} rad from s = {s:.4} rad (theta = {theta:.4}, phi = {phi:.4} rad), within {tolerance} rad of its stretch near s = {other:.4} rad: a lap flown twice, or out and back along one line (a figure-of-eight crosses itself only at a point)")]
    Overlaps {
        length: f64,
        s: f64,
        other: f64,
        tolerance: f64,
        theta: f64,
        phi: f64,
    },
    #[error("figure-of-eight: {0}")]
    Shape(String),
}

/// The built-in path: a lemniscate of Bernoulli in the tangent plane at its centre,
/// stretched to the given width and height and mapped onto the sphere by the exponential
/// map. Arc length 0 is the crossing, flown downwards; the kite climbs at the sides, as
/// kites fly crosswind eights. (The Bernoulli lemniscate's peak curvature, `3/a` at the
/// tips for half-width `a`, is lower than a Gerono lemniscate's of the same length.)
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FigureEight {
    /// Centre θ \[rad\].
    pub theta_c: f64,
    /// Centre φ \[rad\].
    pub phi_c: f64,
    /// Geodesic width (along `e_φ`) \[rad\].
    pub width: f64,
    /// Geodesic height (along `e_θ`) \[rad\].
    pub height: f64,
}

impl Default for FigureEight {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl FigureEight {
    /// Centred at θ = 0.5 rad (29° elevation) in the middle of the wind window, 0.84 rad
    /// wide and 0.3 rad high (the lemniscate's own proportions): 2.2 rad long like the
    /// paper's `l_d ≈ 2.18`, with a peak geodesic curvature of about 7.2 rad⁻¹ against
    /// the 9 rad⁻¹ of the default steering limit `L g u_max`.
    pub const DEFAULT: FigureEight = FigureEight {
        theta_c: 0.5,
        phi_c: 0.0,
        width: 0.84,
        height: 0.3,
    };

    /// `n` points at equal steps of the parameter `t` over one lap `[0, 2π)`, the
    /// crossing at t = 0. The tangent frame at the centre is computed once: it is the
    /// same for every point.
    fn points(&self, n: usize) -> Vec<Vec3> {
        let centre = sphere::position(self.theta_c, self.phi_c);
        let along_phi = sphere::e_phi(self.phi_c);
        let along_theta = sphere::e_theta(self.theta_c, self.phi_c);
        (0..n)
            .map(|i| {
                let t = std::f64::consts::TAU * i as f64 / n as f64 + std::f64::consts::FRAC_PI_2;
                let (st, ct) = trig::sin_cos(t);
                let scale = 1.0 / (1.0 + st * st);
                // max |sin t cos t / (1 + sin² t)| is 1/(2√2), at sin² t = 1/3.
                let across = 0.5 * self.width * ct * scale;
                let up = std::f64::consts::SQRT_2 * self.height * st * ct * scale;
                sphere::exp_map(&centre, &(along_phi * across + along_theta * up))
            })
            .collect()
    }
}

/// The controller's desired path as its parameters give it: a path file's name, or the
/// built-in figure-of-eight's shape. The one place that knows the parameters' names and
/// how they make the path, for the controller FMU and for whatever evaluates a flight
/// against it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PathSpec {
    /// The path file (empty: the built-in figure-of-eight).
    pub file: String,
    /// The built-in figure-of-eight.
    pub shape: FigureEight,
}

impl PathSpec {
    /// The parameter naming the path file.
    pub const FILE: &'static str = "path_file";
    /// The parameters of the built-in figure-of-eight: centre θ, centre φ, width, height.
    pub const SHAPE: [&'static str; 4] =
        ["path_theta_c", "path_phi_c", "path_width", "path_height"];

    /// The spec from parameter values by name, as text (`None`: the default); an error
    /// names a shape parameter that is not a number.
    pub fn from_parameters(value: impl Fn(&str) -> Option<String>) -> Result<Self, String> {
        let mut spec = PathSpec::default();
        if let Some(file) = value(Self::FILE) {
            spec.file = file;
        }
        let shape = &mut spec.shape;
        let fields = [
            &mut shape.theta_c,
            &mut shape.phi_c,
            &mut shape.width,
            &mut shape.height,
        ];
        for (name, field) in Self::SHAPE.iter().zip(fields) {
            if let Some(text) = value(name) {
                *field = text
                    .trim()
                    .parse()
                    .map_err(|_| format!("{name} = \"{text}\" is not a number"))?;
            }
        }
        Ok(spec)
    }

    /// The path: the file's text from `read` (the caller knows where files are and how
    /// much of one to read), or the built-in figure-of-eight.
    pub fn build(
        &self,
        read: impl FnOnce(&str) -> Result<String, String>,
    ) -> Result<Path, PathError> {
        if self.file.is_empty() {
            Path::figure_eight(&self.shape)
        } else {
            Path::from_csv(&read(&self.file).map_err(PathError::File)?)
        }
    }
}

/// A closed path resampled by arc length. Saved as its samples and length only; a
/// restored path is rebuilt (and checked) by [`Path::from_samples`].
#[derive(Clone, Debug)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(try_from = "SavedPath", into = "SavedPath"))]
pub struct Path {
    /// `points[i] = c̄_d(i ds)`, unit vectors, `i < SAMPLES`; the last joins the first.
    points: Vec<Vec3>,
    ds: f64,
    length: f64,
    /// The longest chord between consecutive samples (about `ds`, a little less where the
    /// path curves): the coarse search's bound.
    max_step: f64,
    /// What [`Path::check`] finds whatever the curvature allowed: the shape's verdict and
    /// the largest curvature, with where. Found at the first check of the path or of any
    /// of its clones, which share it: a sweep's runs fly clones of one path, whose check
    /// costs a tenth of a millisecond, a fiftieth of a 30 s run.
    verdict: Arc<OnceLock<Result<(f64, f64), PathError>>>,
}

/// Paths are equal when their samples and length are (the verdict follows from them).
impl PartialEq for Path {
    fn eq(&self, other: &Self) -> bool {
        self.points == other.points
            && self.ds == other.ds
            && self.length == other.length
            && self.max_step == other.max_step
    }
}

/// The longest chord between consecutive (cyclic) points.
fn largest_step(points: &[Vec3]) -> f64 {
    let n = points.len();
    (0..n)
        .map(|i| (points[(i + 1) % n] - points[i]).norm())
        .fold(0.0, f64::max)
}

/// What a saved [`Path`] holds.
#[cfg(feature = "serde")]
#[derive(serde::Serialize, serde::Deserialize)]
struct SavedPath {
    points: Vec<Vec3>,
    length: f64,
}

#[cfg(feature = "serde")]
impl From<Path> for SavedPath {
    fn from(path: Path) -> Self {
        SavedPath {
            points: path.points,
            length: path.length,
        }
    }
}

#[cfg(feature = "serde")]
impl TryFrom<SavedPath> for Path {
    type Error = &'static str;

    fn try_from(saved: SavedPath) -> Result<Self, Self::Error> {
        Path::from_samples(saved.points, saved.length)
            .ok_or("a path of unit vectors as long as its length")
    }
}

impl Path {
    /// The built-in figure-of-eight.
    pub fn figure_eight(shape: &FigureEight) -> Result<Self, PathError> {
        let ok = |x: f64| x.is_finite() && x > 0.0 && x < 1.5;
        if !(ok(shape.width) && ok(shape.height)) {
            return Err(PathError::Shape(format!(
                "width {} and height {} must be in (0, 1.5) rad",
                shape.width, shape.height
            )));
        }
        Self::from_dense(&shape.points(8 * SAMPLES))
    }

    /// A path through `(θ, φ)` points in flight order (closed: the last joins the first; a
    /// last point equal to the first is dropped), joined by a periodic cubic spline.
    pub fn through(points: &[(f64, f64)]) -> Result<Self, PathError> {
        const MIN: usize = 20;
        if points.len() > MAX_POINTS {
            return Err(PathError::TooManyPoints {
                max: MAX_POINTS,
                got: points.len(),
            });
        }
        let mut vectors: Vec<Vec3> = Vec::with_capacity(points.len());
        for (index, &(theta, phi)) in points.iter().enumerate() {
            let p = sphere::position(theta, phi);
            let repeats = vectors
                .last()
                .is_some_and(|q: &Vec3| (p - q).norm() < 1e-12);
            if !(theta.is_finite() && phi.is_finite()) || repeats {
                return Err(PathError::BadPoint { index, theta, phi });
            }
            vectors.push(p);
        }
        if vectors.len() > 1 && (vectors[0] - vectors[vectors.len() - 1]).norm() < 1e-9 {
            vectors.pop();
        }
        if vectors.len() < MIN {
            return Err(PathError::TooFewPoints {
                min: MIN,
                got: vectors.len(),
            });
        }
        let per_segment = (DENSE_POINTS / vectors.len()).clamp(4, 256);
        let dense = periodic_spline(&vectors, per_segment);
        Self::from_dense(&dense)
    }

    /// A path file: a header `theta,phi`, then one point per line in radians.
    pub fn from_csv(text: &str) -> Result<Self, PathError> {
        let mut lines = text
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty() && !l.starts_with('#'));
        let header: Vec<&str> = lines
            .next()
            .unwrap_or_default()
            .split(',')
            .map(str::trim)
            .collect();
        if header != ["theta", "phi"] {
            return Err(PathError::File(format!(
                "the header must be \"theta,phi\", found \"{}\"",
                header.join(",")
            )));
        }
        let mut points = Vec::new();
        for (i, line) in lines.enumerate() {
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            let parsed = match fields.as_slice() {
                [t, p] => t.parse::<f64>().ok().zip(p.parse::<f64>().ok()),
                _ => None,
            };
            let point = parsed.ok_or_else(|| {
                PathError::File(format!(
                    "data line {}: \"{line}\" is not two numbers theta,phi",
                    i + 1
                ))
            })?;
            points.push(point);
            if points.len() > MAX_POINTS {
                return Err(PathError::TooManyPoints {
                    max: MAX_POINTS,
                    got: points.len(),
                });
            }
        }
        Self::through(&points)
    }

    /// Resamples a dense closed polyline by geodesic arc length.
    fn from_dense(dense: &[Vec3]) -> Result<Self, PathError> {
        let n = dense.len();
        let mut cumulative = Vec::with_capacity(n + 1);
        cumulative.push(0.0);
        for i in 0..n {
            let step = sphere::distance(&dense[i], &dense[(i + 1) % n]);
            cumulative.push(cumulative[i] + step);
        }
        let length = cumulative[n];
        if !(length.is_finite() && length > 0.0) {
            return Err(PathError::Shape("the path has no length".into()));
        }
        let ds = length / SAMPLES as f64;
        let mut points = Vec::with_capacity(SAMPLES);
        let mut segment = 0;
        for j in 0..SAMPLES {
            let s = j as f64 * ds;
            while cumulative[segment + 1] < s {
                segment += 1;
            }
            let span = cumulative[segment + 1] - cumulative[segment];
            let f = if span > 0.0 {
                (s - cumulative[segment]) / span
            } else {
                0.0
            };
            let p = dense[segment] * (1.0 - f) + dense[(segment + 1) % n] * f;
            points.push(p.normalize());
        }
        let max_step = largest_step(&points);
        Ok(Path {
            points,
            ds,
            length,
            max_step,
            verdict: Arc::default(),
        })
    }

    /// The resampled points (for saving a controller's state).
    pub fn samples(&self) -> &[Vec3] {
        &self.points
    }

    /// A path from the points and length of a saved one ([`Path::samples`],
    /// [`Path::length`]); `None` unless there are [`SAMPLES`] unit vectors whose polyline
    /// is as long as `length` (to 1e-6).
    pub fn from_samples(points: Vec<Vec3>, length: f64) -> Option<Self> {
        let unit = |p: &Vec3| p.iter().all(|x| x.is_finite()) && (p.norm() - 1.0).abs() < 1e-9;
        if points.len() != SAMPLES || !points.iter().all(unit) {
            return None;
        }
        let n = points.len();
        let steps: Vec<f64> = (0..n)
            .map(|i| sphere::distance(&points[i], &points[(i + 1) % n]))
            .collect();
        let polyline: f64 = steps.iter().sum();
        // The length is the dense curve's, which the resampled polyline cuts short where
        // the path curves (by 4e-5 at most for the shapes the FMU allows): within 1e-3.
        if !(length.is_finite() && length > 0.0 && (polyline - length).abs() <= 1e-3 * length) {
            return None;
        }
        let max_step = largest_step(&points);
        Some(Path {
            points,
            ds: length / SAMPLES as f64,
            length,
            max_step,
            verdict: Arc::default(),
        })
    }

    /// The path's length `l_d` \[rad\].
    pub fn length(&self) -> f64 {
        self.length
    }

    /// The arc-length spacing of the samples \[rad\].
    pub fn spacing(&self) -> f64 {
        self.ds
    }

    /// `s` folded into `[0, l_d)` (Eq. 4).
    pub fn wrap(&self, s: f64) -> f64 {
        s - (s / self.length).floor() * self.length
    }

    fn sample(&self, i: i64) -> &Vec3 {
        &self.points[i.rem_euclid(SAMPLES as i64) as usize]
    }

    /// `c_d(s)` for any real `s` (Eq. 4).
    pub fn point(&self, s: f64) -> Vec3 {
        let x = self.wrap(s) / self.ds;
        let i = x.floor();
        let f = x - i;
        let i = i as i64;
        (self.sample(i) * (1.0 - f) + self.sample(i + 1) * f).normalize()
    }

    /// The points at `from + k step`, `k = 0..=n`, on the chords between samples and not
    /// normalised: for `0 < step <= l_d` each `point(from + k step)` times its norm, but
    /// for the rounding of the arc length `from + k step` that `point` takes (the chord
    /// points advance by additions): within 1e-12 near the first laps, about 1.5 ulp of
    /// `|from|` in arc length beyond (see [`CHORD_POINTS_REACH`]); meaningless otherwise,
    /// but never a panic. For a scan that needs only which side of a plane each point lies
    /// on: no division, `floor` or square root per point.
    pub fn chord_points(&self, from: f64, step: f64, n: usize) -> impl Iterator<Item = Vec3> + '_ {
        let x = self.wrap(from) / self.ds;
        let whole = x.floor();
        // `wrap` can give a few ulps below 0 (just below a lap's end): the last sample.
        let first = (whole as i64).rem_euclid(SAMPLES as i64) as usize;
        let (mut index, mut fraction) = (first, x - whole);
        let advance = step / self.ds;
        (0..=n).map(move |k| {
            if k > 0 {
                fraction += advance;
                // Truncation is the floor: the fraction is >= 0.
                let samples = fraction as usize;
                fraction -= samples as f64;
                index = (index + samples % SAMPLES) % SAMPLES;
            }
            self.points[index] * (1.0 - fraction) + self.points[(index + 1) % SAMPLES] * fraction
        })
    }

    /// The unit tangent at `s`, in the direction of flight.
    pub fn tangent(&self, s: f64) -> Vec3 {
        let h = 0.5 * self.ds;
        let d = self.point(s + h) - self.point(s - h);
        let p = self.point(s);
        (d - p * p.dot(&d)).normalize()
    }

    /// The signed geodesic curvature at sample `i`, `det(p, p', p'')` for the unit-speed
    /// curve: positive where the path turns towards `p × T`, the turn that a positive input
    /// (increasing γ) flies. The stencil spans ±[`CURVATURE_STENCIL`] samples so that the
    /// resampling's interpolation error (of order 1e-9 rad) is not amplified by `1/ds²`.
    fn curvature_at(&self, i: i64) -> f64 {
        let k = CURVATURE_STENCIL;
        let h = k as f64 * self.ds;
        let (a, p, b) = (self.sample(i - k), self.sample(i), self.sample(i + k));
        let d1 = (b - a) / (2.0 * h);
        let d2 = (b - p * 2.0 + a) / (h * h);
        p.dot(&d1.cross(&d2))
    }

    /// The largest |geodesic curvature| and the arc length where it occurs.
    pub fn max_curvature(&self) -> (f64, f64) {
        (0..SAMPLES as i64)
            .map(|i| (self.curvature_at(i).abs(), i as f64 * self.ds))
            .fold((0.0, 0.0), |best, x| if x.0 > best.0 { x } else { best })
    }

    /// The signed geodesic curvature at `s`.
    pub fn curvature(&self, s: f64) -> f64 {
        self.curvature_at((self.wrap(s) / self.ds).round() as i64)
    }

    /// Accepts the path if it stays above the ground and below θ = π/2, and within
    /// `kappa_max` of geodesic curvature; otherwise says where it fails.
    pub fn check(&self, kappa_max: f64) -> Result<(), PathError> {
        let verdict = self.verdict.get_or_init(|| {
            self.check_shape()?;
            self.check_heights()?;
            Ok(self.max_curvature())
        });
        let (kappa, s) = verdict.clone()?;
        if kappa > kappa_max {
            let (theta, phi) = sphere::angles(&self.point(s));
            return Err(PathError::TooCurved {
                kappa,
                kappa_max,
                s,
                theta,
                phi,
            });
        }
        Ok(())
    }

    /// Refuses a path that touches the ground or reaches the zenith.
    fn check_heights(&self) -> Result<(), PathError> {
        for (i, p) in self.points.iter().enumerate() {
            let (theta, phi) = sphere::angles(p);
            let s = i as f64 * self.ds;
            if p.z <= 0.0 {
                return Err(PathError::Ground { s, theta, phi });
            }
            if theta >= std::f64::consts::FRAC_PI_2 {
                return Err(PathError::Zenith { s, theta, phi });
            }
        }
        Ok(())
    }

    /// Refuses a path that turns back on itself (a cusp, or a reversal, where the curvature
    /// stencil reads 0) or runs along itself (a lap given twice, out and back along one
    /// line): a figure-of-eight crosses itself only at a point.
    fn check_shape(&self) -> Result<(), PathError> {
        let n = self.points.len();
        let at = |i: usize| {
            let (theta, phi) = sphere::angles(&self.points[i % n]);
            (i as f64 * self.ds, theta, phi)
        };
        for i in 0..n {
            let (a, b, c) = (
                self.points[i],
                self.points[(i + 1) % n],
                self.points[(i + 2) % n],
            );
            let (u, v) = (b - a, c - b);
            let angle = trig::acos((u.dot(&v) / (u.norm() * v.norm())).clamp(-1.0, 1.0));
            if angle.is_nan() || angle > MAX_TURN_PER_SAMPLE {
                let (s, theta, phi) = at(i + 1);
                return Err(PathError::TurnsBack {
                    angle_deg: angle.to_degrees(),
                    ds: self.ds,
                    s,
                    theta,
                    phi,
                });
            }
        }
        // A long run of samples near another stretch of the path.
        let needed = (OVERLAP_LENGTH / self.ds).ceil() as usize;
        let mut run = 0;
        for (i, near) in self.near_candidates().into_iter().enumerate() {
            run = if near.is_some() { run + 1 } else { 0 };
            if let (Some(j), true) = (near, run >= needed) {
                let (s, theta, phi) = at(i + 1 - run);
                return Err(PathError::Overlaps {
                    length: run as f64 * self.ds,
                    s,
                    other: j as f64 * self.ds,
                    tolerance: OVERLAP_TOLERANCE,
                    theta,
                    phi,
                });
            }
        }
        Ok(())
    }

    /// For every sample, the first candidate (every `COARSE_STRIDE`-th sample, in order)
    /// at least `OVERLAP_SEPARATION` along the path from it and within the overlap
    /// tolerance, widened by the stride's chord: chords, not arcs (the same at these
    /// distances, and no arccosine in what would be an O(n²) scan).
    ///
    /// The samples are taken in blocks of `COARSE_BLOCK`, each with the farthest of its
    /// samples and of its candidates from its first. By the triangle inequality a block of
    /// candidates whose first is farther than the two radii and the reach from another
    /// block's first holds no candidate near any of that block's samples, and one whose
    /// first is farther than its radius and the reach from a sample none near it: such
    /// blocks are skipped, so the first near candidate is the one a scan of every
    /// candidate finds (a test compares). A margin of 1e-12 covers the norms' rounding.
    fn near_candidates(&self) -> Vec<Option<usize>> {
        let n = self.points.len();
        let stride = COARSE_STRIDE;
        let reach = OVERLAP_TOLERANCE + 0.5 * stride as f64 * self.ds;
        let separation = (OVERLAP_SEPARATION / self.ds).ceil() as usize;
        let reach_squared = reach * reach;
        let radius = |first: usize, step: usize| {
            (first..(first + COARSE_BLOCK).min(n))
                .step_by(step)
                .map(|j| (self.points[j] - self.points[first]).norm())
                .fold(0.0, f64::max)
        };
        let blocks: Vec<(usize, f64, f64)> = (0..n)
            .step_by(COARSE_BLOCK)
            .map(|first| (first, radius(first, 1), radius(first, stride)))
            .collect();
        let near_blocks: Vec<Vec<(usize, f64)>> = blocks
            .iter()
            .map(|&(first, samples, _)| {
                blocks
                    .iter()
                    .filter(|&&(other, _, candidates)| {
                        (self.points[first] - self.points[other]).norm()
                            < reach + samples + candidates + 1e-12
                    })
                    .map(|&(other, _, candidates)| (other, candidates))
                    .collect()
            })
            .collect();
        (0..n)
            .map(|i| {
                let p = self.points[i];
                near_blocks[i / COARSE_BLOCK]
                    .iter()
                    .filter(|(first, radius)| {
                        (p - self.points[*first]).norm() < reach + radius + 1e-12
                    })
                    .flat_map(|(first, _)| (*first..(first + COARSE_BLOCK).min(n)).step_by(stride))
                    .find(|&j| {
                        let apart = i.abs_diff(j).min(n - i.abs_diff(j));
                        apart >= separation && (p - self.points[j]).norm_squared() < reach_squared
                    })
            })
            .collect()
    }

    /// The arc length in `[from, to]` closest to `p`, and the geodesic distance there.
    ///
    /// A coarse pass over every `COARSE_STRIDE`-th sample of the path, a fine pass over
    /// the samples around its best, then a parabola through the neighbours. The passes
    /// read the stored samples (no interpolation) on the path's own grid, so the answer
    /// does not depend on where the window starts, and a window that holds the minimum
    /// finds it at the same place whatever its size. Distances are compared by chord
    /// length, which orders points as the geodesic distance does and costs no trigonometry.
    /// A window that is not finite has no answer: the distance is NaN.
    pub fn closest_in(&self, p: &Vec3, from: f64, to: f64) -> (f64, f64) {
        // Searched in the lap that holds `from` (the indices stay small whatever the
        // arc lengths), the answer moved back by the laps taken off.
        let laps = (from / self.length).floor() * self.length;
        if !(laps.is_finite() && to.is_finite()) {
            return (from, f64::NAN);
        }
        let (s, d) = self.closest_in_lap(p, from - laps, to.min(from + self.length) - laps);
        ((s + laps).clamp(from, to.max(from)), d)
    }

    fn closest_in_lap(&self, p: &Vec3, from: f64, to: f64) -> (f64, f64) {
        let chord = |s: f64| (self.point(s) - p).norm_squared();
        let at = |i: i64| (self.sample(i) - p).norm_squared();
        // The samples inside the window; its ends count as candidates too.
        let first = (from / self.ds).ceil() as i64;
        let last = (to / self.ds).floor() as i64;
        let (mut best_s, mut best) = (from, chord(from));
        let end = chord(to);
        if end < best {
            (best_s, best) = (to, end);
        }
        if first > last {
            return (best_s, sphere::distance(&self.point(best_s), p));
        }
        let stride = COARSE_STRIDE as i64;
        let coarse = self.coarse_best(p, first, last);
        let mut fine = coarse;
        for i in (coarse.0 - stride).max(first)..=(coarse.0 + stride).min(last) {
            let d = at(i);
            if d < fine.1 {
                fine = (i, d);
            }
        }
        if fine.1 <= best {
            (best_s, best) = (fine.0 as f64 * self.ds, fine.1);
            if fine.0 > first && fine.0 < last {
                let (l, r) = (at(fine.0 - 1), at(fine.0 + 1));
                let curvature = l - 2.0 * fine.1 + r;
                if curvature > 0.0 {
                    let offset = (0.5 * (l - r) / curvature).clamp(-1.0, 1.0) * self.ds;
                    if chord(best_s + offset) < best {
                        best_s += offset;
                    }
                }
            }
        }
        (best_s, sphere::distance(&self.point(best_s), p))
    }

    /// The best by squared chord to `p` of the coarse candidates: samples `first` and
    /// `last` and every `COARSE_STRIDE`-th sample between. The samples are taken in blocks
    /// of `COARSE_BLOCK` around reference samples, the nearest reference's first, and a block is
    /// skipped when none of its samples can beat the best so far: a sample `j` samples
    /// from the reference lies within `j ds` of it along the path, so at least the
    /// reference's distance less `COARSE_BLOCK / 2 · ds` from `p`. The answer is the one a
    /// scan of every candidate gives (but for exact ties). The test is on squares, with
    /// one square root each time the best improves rather than one per block and per
    /// reference: the square roots were most of a whole-path search's time.
    fn coarse_best(&self, p: &Vec3, first: i64, last: i64) -> (i64, f64) {
        let at = |i: i64| (self.sample(i) - p).norm_squared();
        let (stride, block) = (COARSE_STRIDE as i64, COARSE_BLOCK as i64);
        let half = block / 2;
        let mut best = (first, at(first));
        let d = at(last);
        if d < best.1 {
            best = (last, d);
        }
        // The references k·block whose blocks [k·block - half, k·block + half) meet the
        // window, by squared distance; a window is at most the path long.
        let (k_first, k_last) = (
            (first + half).div_euclid(block),
            (last + half).div_euclid(block),
        );
        let mut references = [(0.0f64, 0i64); SAMPLES / COARSE_BLOCK + 2];
        let mut count = 0;
        debug_assert!(
            k_last - k_first < references.len() as i64,
            "a window longer than a lap"
        );
        // The nearest reference (the first of equals), whose block is scanned first: its
        // best prunes most of the others.
        let mut nearest = 0;
        for k in k_first..=k_last.min(k_first + references.len() as i64 - 1) {
            references[count] = (at(k * block), k);
            if references[count].0 < references[nearest].0 {
                nearest = count;
            }
            count += 1;
        }
        let references = &references[..count];
        // A sample `j` steps from the reference is within `j` of the longest chords of it:
        // a block can beat the best only if its reference is within the best's distance
        // and this reach.
        let reach = half as f64 * self.max_step;
        let within = |best: f64| {
            let r = best.sqrt() + reach;
            r * r
        };
        let mut bound = within(best.1);
        let scan = |k: i64, best: &mut (i64, f64), bound: &mut f64| {
            let from = (k * block - half).max(first);
            let to = (k * block + half - 1).min(last);
            let mut i = from.div_euclid(stride) * stride;
            if i < from {
                i += stride;
            }
            let before = best.1;
            while i <= to {
                let d = at(i);
                if d < best.1 {
                    *best = (i, d);
                }
                i += stride;
            }
            if best.1 < before {
                *bound = within(best.1);
            }
        };
        if let Some(&(distance, k)) = references.get(nearest) {
            if distance <= bound {
                scan(k, &mut best, &mut bound);
            }
        }
        for (index, &(distance, k)) in references.iter().enumerate() {
            if index != nearest && distance <= bound {
                scan(k, &mut best, &mut bound);
            }
        }
        best
    }

    /// The kite state on the path at `s` flying along it (θ, φ of the point, ψ whose
    /// velocity angle, Eq. 3 with glide ratio `e`, is the tangent's): an engaged start.
    pub fn engaged_state(&self, s: f64, e: f64) -> crate::model::KiteState {
        let a = self.point(s);
        let (theta, phi) = sphere::angles(&a);
        let gamma = sphere::heading_towards(&a, &(a + self.tangent(s) * 1e-6));
        let p = crate::model::KiteParams {
            l: 1.0,
            e,
            g: 0.0,
            w: 0.0,
        };
        crate::model::KiteState {
            theta,
            phi,
            psi: crate::model::heading_for(&p, theta, gamma),
        }
    }

    /// The geodesic distance from `p` to the path (the cross-track error) and the arc
    /// length of the closest point in `[0, l_d)`.
    pub fn distance_to(&self, p: &Vec3) -> (f64, f64) {
        let (s, d) = self.closest_in(p, 0.0, self.length);
        (d, self.wrap(s))
    }
}

/// A periodic (C2) cubic spline through `points` with chord-length knots, sampled
/// `per_segment` times per segment and put back on the unit sphere.
fn periodic_spline(points: &[Vec3], per_segment: usize) -> Vec<Vec3> {
    let n = points.len();
    let h: Vec<f64> = (0..n)
        .map(|i| (points[(i + 1) % n] - points[i]).norm())
        .collect();
    // h_{i-1} M_{i-1} + 2 (h_{i-1} + h_i) M_i + h_i M_{i+1} = 6 (Δ_i - Δ_{i-1}), cyclic.
    let slope = |i: usize| (points[(i + 1) % n] - points[i]) / h[i];
    let lower: Vec<f64> = (0..n).map(|i| h[(i + n - 1) % n]).collect();
    let diagonal: Vec<f64> = (0..n).map(|i| 2.0 * (h[(i + n - 1) % n] + h[i])).collect();
    let upper: Vec<f64> = h.clone();
    let rhs: Vec<Vec3> = (0..n)
        .map(|i| (slope(i) - slope((i + n - 1) % n)) * 6.0)
        .collect();
    let m = solve_cyclic(&lower, &diagonal, &upper, &rhs);
    let mut dense = Vec::with_capacity(n * per_segment);
    for i in 0..n {
        let (p0, p1, m0, m1, hi) = (points[i], points[(i + 1) % n], m[i], m[(i + 1) % n], h[i]);
        for k in 0..per_segment {
            let t = hi * k as f64 / per_segment as f64;
            let u = hi - t;
            let s = m0 * (u * u * u / (6.0 * hi))
                + m1 * (t * t * t / (6.0 * hi))
                + (p0 / hi - m0 * (hi / 6.0)) * u
                + (p1 / hi - m1 * (hi / 6.0)) * t;
            dense.push(s.normalize());
        }
    }
    dense
}

/// Solves the cyclic tridiagonal system `lower_i x_{i-1} + diagonal_i x_i + upper_i x_{i+1}
/// = rhs_i` (indices mod n) by the Sherman-Morrison correction of the Thomas algorithm.
fn solve_cyclic(lower: &[f64], diagonal: &[f64], upper: &[f64], rhs: &[Vec3]) -> Vec<Vec3> {
    let n = diagonal.len();
    let (alpha, beta) = (upper[n - 1], lower[0]); // bottom-left and top-right corners
    let gamma = -diagonal[0];
    let mut b = diagonal.to_vec();
    b[0] -= gamma;
    b[n - 1] -= alpha * beta / gamma;
    let thomas = |d: &[Vec3]| -> Vec<Vec3> {
        let mut c_prime = vec![0.0; n];
        let mut d_prime = vec![Vec3::zeros(); n];
        c_prime[0] = upper[0] / b[0];
        d_prime[0] = d[0] / b[0];
        for i in 1..n {
            let denominator = b[i] - lower[i] * c_prime[i - 1];
            c_prime[i] = upper[i] / denominator;
            d_prime[i] = (d[i] - d_prime[i - 1] * lower[i]) / denominator;
        }
        let mut x = vec![Vec3::zeros(); n];
        x[n - 1] = d_prime[n - 1];
        for i in (0..n - 1).rev() {
            x[i] = d_prime[i] - x[i + 1] * c_prime[i];
        }
        x
    };
    let x = thomas(rhs);
    let mut u = vec![Vec3::zeros(); n];
    u[0] = Vec3::repeat(gamma);
    u[n - 1] = Vec3::repeat(alpha);
    let z = thomas(&u);
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let mut v = Vec3::zeros();
        for k in 0..3 {
            let fact = (x[0][k] + beta * x[n - 1][k] / gamma)
                / (1.0 + z[0][k] + beta * z[n - 1][k] / gamma);
            v[k] = x[i][k] - fact * z[i][k];
        }
        out.push(v);
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_path_spec_reads_the_controllers_parameters_by_name() {
        let given = [
            ("path_width", "0.6"),
            ("path_theta_c", " 0.45 "),
            ("other", "x"),
        ];
        let value = |name: &str| {
            given
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, v)| v.to_string())
        };
        let spec = PathSpec::from_parameters(value).unwrap();
        assert_eq!(
            spec,
            PathSpec {
                file: String::new(),
                shape: FigureEight {
                    theta_c: 0.45,
                    width: 0.6,
                    ..FigureEight::DEFAULT
                },
            }
        );
        let built = spec.build(|_| panic!("no file to read")).unwrap();
        assert_eq!(built, Path::figure_eight(&spec.shape).unwrap());
        let bad = PathSpec::from_parameters(|n| (n == "path_height").then(|| "tall".to_string()));
        assert!(bad.unwrap_err().contains("path_height = \"tall\""));
        // A file: read through the caller's reader, its failure a File error.
        let file = PathSpec::from_parameters(|n| (n == "path_file").then(|| "lap.csv".to_string()))
            .unwrap();
        let err = file.build(|name| Err(format!("{name}: gone"))).unwrap_err();
        assert_eq!(err, PathError::File("lap.csv: gone".into()));
    }

    use super::*;

    /// θ, φ points of a path, `n` of them, along the built-in eight.
    fn eight_points(n: usize) -> Vec<(f64, f64)> {
        let eight = Path::figure_eight(&FigureEight::default()).unwrap();
        (0..n)
            .map(|k| sphere::angles(&eight.point(eight.length() * k as f64 / n as f64)))
            .collect()
    }

    /// The overlap test's block pruning finds, for every sample, the first near candidate
    /// a scan of every candidate finds: on paths that overlap from their start, in their
    /// middle, just within and just beyond the tolerance, and that do not.
    #[test]
    fn the_pruned_overlap_search_finds_what_the_full_scan_finds() {
        fn full_scan(path: &Path) -> Vec<Option<usize>> {
            let n = path.points.len();
            let reach = OVERLAP_TOLERANCE + 0.5 * COARSE_STRIDE as f64 * path.ds;
            let separation = (OVERLAP_SEPARATION / path.ds).ceil() as usize;
            (0..n)
                .map(|i| {
                    (0..n).step_by(COARSE_STRIDE).find(|&j| {
                        let apart = i.abs_diff(j).min(n - i.abs_diff(j));
                        apart >= separation
                            && (path.points[i] - path.points[j]).norm_squared() < reach * reach
                    })
                })
                .collect()
        }
        let lap = |phase: f64| -> Vec<(f64, f64)> {
            (0..80)
                .map(|k| {
                    let t = std::f64::consts::TAU * k as f64 / 80.0 + phase;
                    (0.5 + 0.15 * (2.0 * t).sin(), 0.4 * t.sin())
                })
                .collect()
        };
        let once = lap(0.0);
        // Half a lap again beside the first, `offset` apart, starting mid-lap.
        let beside = |offset: f64| -> Vec<(f64, f64)> {
            let second = lap(1.3);
            once.iter()
                .copied()
                .chain(
                    second[..40]
                        .iter()
                        .map(|&(theta, phi)| (theta + offset, phi)),
                )
                .collect()
        };
        let twice: Vec<(f64, f64)> = once.iter().chain(&once).copied().collect();
        let paths = [
            Path::through(&once).unwrap(),
            Path::through(&twice).unwrap(),
            Path::through(&beside(5e-4)).unwrap(),
            Path::through(&beside(3e-3)).unwrap(),
            Path::through(&beside(6e-3)).unwrap(),
            Path::figure_eight(&FigureEight::default()).unwrap(),
        ];
        let mut near = 0;
        for path in &paths {
            let expected = full_scan(path);
            assert_eq!(path.near_candidates(), expected);
            near += expected.iter().filter(|j| j.is_some()).count();
        }
        assert!(near > 1000, "{near} samples near another stretch");
    }

    #[test]
    fn a_path_flown_twice_or_out_and_back_is_refused_with_where() {
        // The eight's points twice over: a loop flown twice.
        let once = eight_points(60);
        let twice: Vec<(f64, f64)> = once.iter().chain(&once).copied().collect();
        let err = Path::through(&twice).unwrap().check(9.0).unwrap_err();
        assert!(matches!(err, PathError::Overlaps { .. }), "{err}");
        assert!(err.to_string().contains("runs along itself"), "{err}");
        // Out along a line of constant theta and back: a reversal at each end.
        let out: Vec<(f64, f64)> = (0..30).map(|k| (0.5, -0.3 + 0.02 * k as f64)).collect();
        let back: Vec<(f64, f64)> = out.iter().rev().skip(1).take(28).copied().collect();
        let there_and_back: Vec<(f64, f64)> = out.iter().chain(&back).copied().collect();
        let err = Path::through(&there_and_back)
            .unwrap()
            .check(1e9)
            .unwrap_err();
        assert!(
            matches!(
                err,
                PathError::TurnsBack { .. } | PathError::Overlaps { .. }
            ),
            "{err}"
        );
        // The eight itself, and a flat one that crosses itself at a shallow angle, pass.
        Path::through(&once).unwrap().check(9.0).unwrap();
        let flat = Path::figure_eight(&FigureEight {
            width: 1.2,
            height: 0.2,
            ..FigureEight::default()
        })
        .unwrap();
        flat.check(1e9).unwrap();
    }

    /// The check's verdict is found once and shared by the path's clones, but the
    /// curvature bound is applied at every check: each bound gets its own answer, and a
    /// path refused for its shape is refused whatever the bound.
    #[test]
    fn a_checked_path_and_its_clones_answer_each_curvature_bound() {
        let path = Path::figure_eight(&FigureEight::default()).unwrap();
        // The largest curvature by its definition: the stencil at every sample.
        let kappa = (0..SAMPLES as i64)
            .map(|i| path.curvature_at(i).abs())
            .fold(0.0, f64::max);
        let copy = path.clone();
        path.check(1.01 * kappa).unwrap();
        let err = copy.check(0.99 * kappa).unwrap_err();
        assert!(
            matches!(err, PathError::TooCurved { kappa: k, .. } if k == kappa),
            "{err}"
        );
        copy.clone().check(1.01 * kappa).unwrap();
        let once = eight_points(60);
        let twice: Vec<(f64, f64)> = once.iter().chain(&once).copied().collect();
        let flown_twice = Path::through(&twice).unwrap();
        for bound in [9.0, 1e9, f64::INFINITY] {
            let err = flown_twice.clone().check(bound).unwrap_err();
            assert!(matches!(err, PathError::Overlaps { .. }), "{bound}: {err}");
        }
    }

    /// Chord points are the unit points times their norm: random starts (far out in arc
    /// length too) and steps, over the lap's end.
    #[test]
    fn chord_points_are_the_points_before_their_normalisation() {
        let path = Path::figure_eight(&FigureEight::default()).unwrap();
        let l = path.length();
        let mut random = crate::random::Stream::new(3, 0);
        for case in 0..200 {
            let from = match case % 5 {
                // Just below a lap's end, where `wrap` gives a few ulps below 0.
                4 => ((case / 5 % 7) as f64 * l).next_down(),
                lap => l * (random.uniform() + [0.0, 1.0, -4.0, 250.0][lap]),
            };
            let step = path.ds * 20.0 * random.uniform();
            for (k, q) in path.chord_points(from, step, 60).enumerate() {
                let s = from + k as f64 * step;
                let error = (q.normalize() - path.point(s)).norm();
                assert!(error < 1e-12, "case {case}, k {k}: {error}");
                assert!(
                    (0.99..=1.0).contains(&q.norm()),
                    "case {case}: |q| {}",
                    q.norm()
                );
            }
        }
    }

    #[test]
    fn a_path_of_too_many_points_is_refused_before_it_is_resampled() {
        let many: Vec<(f64, f64)> = (0..MAX_POINTS + 1)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / (MAX_POINTS + 1) as f64;
                (0.5 + 0.1 * a.cos(), 0.2 * a.sin())
            })
            .collect();
        let err = Path::through(&many).unwrap_err();
        assert_eq!(
            err,
            PathError::TooManyPoints {
                max: MAX_POINTS,
                got: MAX_POINTS + 1
            }
        );
        // The most it takes is resampled with fewer spline points per segment.
        Path::through(&many[..MAX_POINTS]).unwrap();
    }
    use std::f64::consts::TAU;

    /// A small circle of geodesic radius r around `c`, as (θ, φ) points.
    fn circle(c: (f64, f64), r: f64, n: usize) -> Vec<(f64, f64)> {
        let centre = sphere::position(c.0, c.1);
        let (e1, e2) = (sphere::e_theta(c.0, c.1), sphere::e_phi(c.1));
        (0..n)
            .map(|k| {
                let a = TAU * k as f64 / n as f64;
                sphere::angles(&sphere::exp_map(
                    &centre,
                    &(e1 * (r * a.cos()) + e2 * (r * a.sin())),
                ))
            })
            .collect()
    }

    #[test]
    fn a_spline_circle_has_the_length_and_curvature_of_a_small_circle() {
        // A circle of geodesic radius r on the unit sphere: length 2π sin r, geodesic
        // curvature cot r.
        let r = 0.25;
        let path = Path::through(&circle((0.6, 0.1), r, 40)).unwrap();
        assert!(
            (path.length() - TAU * r.sin()).abs() < 1e-5,
            "{}",
            path.length()
        );
        let (kappa, _) = path.max_curvature();
        assert!(
            (kappa - 1.0 / r.tan()).abs() < 5e-3 * kappa,
            "{kappa} vs {}",
            1.0 / r.tan()
        );
        // Points equally spaced in arc length, and Eq. 4 periodic.
        let s = 0.37;
        assert!((path.point(s) - path.point(s + 3.0 * path.length())).norm() < 1e-12);
        let (a, b) = (path.point(0.2), path.point(0.2 + path.spacing() * 10.0));
        assert!((sphere::distance(&a, &b) - path.spacing() * 10.0).abs() < 1e-6);
    }

    #[test]
    fn the_default_figure_eight_is_about_as_long_as_the_papers_and_flyable() {
        let path = Path::figure_eight(&FigureEight::default()).unwrap();
        assert!(
            (path.length() - 2.2).abs() < 0.05,
            "l_d = {}",
            path.length()
        );
        let (kappa, _) = path.max_curvature();
        // 3/a for the half-width a = 0.42 of a planar lemniscate of Bernoulli.
        assert!((kappa - 3.0 / 0.42).abs() < 0.1, "peak curvature {kappa}");
        path.check(25.0 * 1.2 * 0.3).unwrap();
        // The eight turns both ways.
        let signs: Vec<f64> = (0..8)
            .map(|k| path.curvature(path.length() * (k as f64 + 0.5) / 8.0))
            .collect();
        assert!(
            signs.iter().any(|k| *k > 1.0) && signs.iter().any(|k| *k < -1.0),
            "{signs:?}"
        );
    }

    #[test]
    fn paths_that_cannot_be_flown_are_refused_with_where() {
        let tight = Path::through(&circle((0.6, 0.0), 0.08, 30)).unwrap();
        match tight.check(9.0) {
            Err(PathError::TooCurved { kappa, .. }) => assert!(kappa > 12.0),
            other => panic!("{other:?}"),
        }
        let low = Path::through(&circle((0.15, 0.0), 0.2, 30)).unwrap();
        assert!(
            matches!(low.check(100.0), Err(PathError::Ground { .. })),
            "{:?}",
            low.check(100.0)
        );
        assert!(matches!(
            Path::through(&circle((0.6, 0.0), 0.1, 10)),
            Err(PathError::TooFewPoints { got: 10, .. })
        ));
    }

    #[test]
    fn csv_files_need_the_header_and_numbers() {
        let mut text = String::from("theta,phi\n");
        for (t, p) in circle((0.6, 0.0), 0.3, 24) {
            text.push_str(&format!("{t},{p}\n"));
        }
        assert!(Path::from_csv(&text).is_ok());
        assert!(matches!(
            Path::from_csv(&text.replace("theta,phi", "phi,theta")),
            Err(PathError::File(_))
        ));
        let bad = text.replacen("\n0.", "\nx0.", 1);
        assert!(
            matches!(Path::from_csv(&bad), Err(PathError::File(e)) if e.contains("not two numbers"))
        );
    }

    /// Every path built from the FMU's shapes and from path files restores from its
    /// samples and length (a saved controller state), and a restored path with uneven
    /// spacing is still searched exactly: the coarse bound takes its longest step.
    #[test]
    fn built_paths_restore_and_uneven_ones_are_searched_exactly() {
        let shapes = [
            FigureEight::default(),
            FigureEight {
                width: 0.84,
                height: 0.15,
                ..FigureEight::default()
            },
            FigureEight {
                width: 1.4,
                height: 1.4,
                ..FigureEight::default()
            },
            FigureEight {
                width: 0.01,
                height: 0.01,
                ..FigureEight::default()
            },
            FigureEight {
                width: 1.0,
                height: 0.1,
                ..FigureEight::default()
            },
            FigureEight {
                width: 1.4,
                height: 0.01,
                ..FigureEight::default()
            },
        ];
        let square: Vec<(f64, f64)> = (0..20)
            .map(|k| {
                let t = k as f64 / 5.0;
                let (side, f) = ((t as usize) % 4, t.fract());
                let (x, y) = [(f, 0.0), (1.0, f), (1.0 - f, 1.0), (0.0, 1.0 - f)][side];
                (0.4 + 0.2 * y, -0.1 + 0.2 * x)
            })
            .collect();
        let mut paths: Vec<Path> = shapes
            .iter()
            .map(|shape| Path::figure_eight(shape).unwrap())
            .collect();
        paths.push(Path::through(&square).unwrap());
        for path in &paths {
            let restored = Path::from_samples(path.samples().to_vec(), path.length());
            assert_eq!(restored.as_ref(), Some(path));
        }
        let path = &paths[0];
        let mut moved = path.points.clone();
        moved[100] = path.point(100.45 * path.ds);
        let uneven = Path::from_samples(moved, path.length()).unwrap();
        let mut random = crate::random::Stream::new(11, 0);
        for _ in 0..500 {
            let near = uneven.points[90 + (random.uniform() * 20.0) as usize];
            let offset = Vec3::new(random.normal(), random.normal(), random.normal()) * 2e-4;
            let p = (near + offset).normalize();
            let (_, d) = uneven.closest_in(&p, 0.0, uneven.length());
            let brute = uneven
                .points
                .iter()
                .map(|q| sphere::distance(q, &p))
                .fold(f64::INFINITY, f64::min);
            assert!(d <= brute + 1e-12, "{d} vs the nearest sample's {brute}");
        }
    }

    /// Arc lengths far from the first lap (1e16 rad, where a float resolves 2 rad) give an
    /// answer inside the window, no overflow; a window that is not finite has no answer.
    #[test]
    fn windows_far_out_or_not_finite_stay_inside() {
        let path = Path::figure_eight(&FigureEight::default()).unwrap();
        let p = sphere::position(0.45, 0.1);
        for (from, to) in [(1e16, 1e16 + 4.0), (-1e16, -1e16 + 4.0)] {
            let (s, d) = path.closest_in(&p, from, to);
            assert!(
                s >= from && s <= to.max(from) && d.is_finite(),
                "[{from}, {to}]: {s}, {d}"
            );
        }
        for (from, to) in [
            (f64::NAN, 1.0),
            (f64::INFINITY, f64::INFINITY),
            (0.0, f64::NAN),
        ] {
            let (_, d) = path.closest_in(&p, from, to);
            assert!(d.is_nan(), "[{from}, {to}]: {d}");
        }
    }

    /// Against a scan of every sample in the window (the block pruning, the grid and the
    /// refinement must not lose the nearest point): random points within 0.3 rad of the
    /// eight and random windows, the whole path among them.
    #[test]
    fn the_closest_point_is_never_farther_than_the_nearest_sample_in_the_window() {
        let path = Path::figure_eight(&FigureEight::default()).unwrap();
        let l = path.length();
        let mut random = crate::random::Stream::new(7, 0);
        for case in 0..2000 {
            let on = path.point(l * random.uniform());
            let offset = Vec3::new(random.normal(), random.normal(), random.normal()) * 0.15;
            let p = (on + offset).normalize();
            let (from, to) = if case % 4 == 0 {
                (0.0, l)
            } else {
                let from = 3.0 * l * (random.uniform() - 0.5);
                (from, from + 1.5 * random.uniform())
            };
            let (s, d) = path.closest_in(&p, from, to);
            assert!(
                (from..=to).contains(&s),
                "case {case}: s = {s} outside [{from}, {to}]"
            );
            let first = (from / path.ds).ceil() as i64;
            let last = (to / path.ds).floor() as i64;
            let brute = (first..=last)
                .map(|i| sphere::distance(path.sample(i), &p))
                .chain([from, to].map(|s| sphere::distance(&path.point(s), &p)))
                .fold(f64::INFINITY, f64::min);
            assert!(
                d <= brute + 1e-12,
                "case {case}: {d} vs the nearest sample's {brute}"
            );
            // Between two samples the path comes no nearer than sqrt(brute² - (ds/2)²).
            let floor = (brute * brute - 0.25 * path.ds * path.ds).max(0.0).sqrt();
            assert!(
                d >= floor - 1e-12,
                "case {case}: {d} below the samples' {brute}"
            );
        }
    }

    #[test]
    fn the_closest_point_of_a_circle_is_found_to_within_a_fraction_of_a_sample() {
        let r = 0.25;
        let path = Path::through(&circle((0.6, 0.1), r, 48)).unwrap();
        let centre = sphere::position(0.6, 0.1);
        let outside = sphere::exp_map(&centre, &(sphere::e_theta(0.6, 0.1) * 0.4));
        let (d, _) = path.distance_to(&outside);
        assert!((d - 0.15).abs() < 1e-6, "{d}");
    }
}
