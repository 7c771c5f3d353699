//! `harness plot`: the pictures a kite engineer looks at first, as PNG and SVG (plotters).
//!
//! - `trajectory`: the desired and the flown path on the wind window as seen from the
//!   ground station (azimuth from downwind, elevation), start marked, like the paper's
//!   Fig. 7-9;
//! - `gamma`: `gamma_des` and `gamma` over ten seconds, like Fig. 6;
//! - `prediction`: the predicted θ, φ, γ against their true values `N_d` samples later,
//!   like Fig. 12-14;
//! - `lms_error`: |LMS error| over the iterations, like Fig. 5.

use cosim_master::error::{Error, Result};
use cosim_master::record::Table;
use kite_core::path::Path as DesiredPath;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Azimuth from downwind and elevation \[deg\] of (θ, φ) (Eq. 18).
pub fn azimuth_elevation(theta: f64, phi: f64) -> (f64, f64) {
    let (x, y, z) = (
        theta.cos(),
        theta.sin() * phi.sin(),
        theta.sin() * phi.cos(),
    );
    (
        y.atan2(x).to_degrees(),
        z.clamp(-1.0, 1.0).asin().to_degrees(),
    )
}

type Drawn = std::result::Result<(), String>;

fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

fn range(values: impl Iterator<Item = f64>, margin: f64) -> std::ops::Range<f64> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return 0.0..1.0;
    }
    let pad = ((hi - lo) * margin).max(1e-6);
    (lo - pad)..(hi + pad)
}

/// One picture drawn on any backend.
trait Picture {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn;
}

fn render(
    picture: &impl Picture,
    dir: &Path,
    name: &str,
    size: (u32, u32),
) -> Result<Vec<PathBuf>> {
    let png = dir.join(format!("{name}.png"));
    let svg = dir.join(format!("{name}.svg"));
    let fail = |path: &Path, e: String| Error::Usage(format!("{}: {e}", path.display()));
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        picture.draw(&root).map_err(|e| fail(&png, e))?;
        root.present().map_err(|e| fail(&png, err(e)))?;
    }
    {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        picture.draw(&root).map_err(|e| fail(&svg, e))?;
        root.present().map_err(|e| fail(&svg, err(e)))?;
    }
    Ok(vec![png, svg])
}

struct Trajectory {
    desired: Vec<(f64, f64)>,
    flown: Vec<(f64, f64)>,
}

impl Picture for Trajectory {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        root.fill(&WHITE).map_err(err)?;
        let all = || self.desired.iter().chain(&self.flown);
        let (xs, ys) = (
            range(all().map(|p| p.0), 0.08),
            range(all().map(|p| p.1), 0.12),
        );
        let mut chart = ChartBuilder::on(root)
            .caption(
                "Trajectory on the wind window, seen from the ground station",
                ("sans-serif", 26),
            )
            .margin(15)
            .margin_right(40)
            .x_label_area_size(50)
            .y_label_area_size(60)
            .build_cartesian_2d(xs, ys)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("azimuth from downwind [deg]")
            .y_desc("elevation [deg]")
            .label_style(("sans-serif", 18))
            .draw()
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(
                self.flown.iter().copied(),
                BLUE.mix(0.5).stroke_width(1),
            ))
            .map_err(err)?
            .label("flown path")
            .legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 25, y)], BLUE.mix(0.5).stroke_width(2))
            });
        let mut closed = self.desired.clone();
        closed.extend(self.desired.first().copied());
        chart
            .draw_series(LineSeries::new(closed, BLACK.stroke_width(3)))
            .map_err(err)?
            .label("desired path")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 25, y)], BLACK.stroke_width(3)));
        if let Some(start) = self.flown.first() {
            chart
                .draw_series(std::iter::once(Circle::new(*start, 9, RED.stroke_width(3))))
                .map_err(err)?
                .label("start")
                .legend(|(x, y)| Circle::new((x + 12, y), 6, RED.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .label_font(("sans-serif", 18))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(err)
    }
}

/// One curve: its legend, colour and points.
type Series = (String, RGBColor, Vec<(f64, f64)>);

/// Several curves over a shared x axis.
struct Curves {
    title: String,
    x_label: String,
    y_label: String,
    series: Vec<Series>,
    /// A magnitude: the y axis starts at 0.
    from_zero: bool,
}

impl Picture for Curves {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        root.fill(&WHITE).map_err(err)?;
        let points = || self.series.iter().flat_map(|s| s.2.iter());
        let xs = range(points().map(|p| p.0), 0.0);
        let mut ys = range(points().map(|p| p.1), 0.08);
        if self.from_zero {
            ys.start = 0.0;
        }
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 24))
            .margin(15)
            .margin_right(40)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(xs, ys)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style(("sans-serif", 18))
            .draw()
            .map_err(err)?;
        for (name, color, data) in &self.series {
            let style = color.stroke_width(2);
            if self.from_zero {
                // A noisy magnitude reads better as dots than as a line.
                chart
                    .draw_series(data.iter().map(|p| Circle::new(*p, 1, color.filled())))
                    .map_err(err)?
                    .label(name.as_str())
                    .legend(move |(x, y)| Circle::new((x + 12, y), 3, style.filled()));
            } else {
                chart
                    .draw_series(LineSeries::new(data.iter().copied(), style))
                    .map_err(err)?
                    .label(name.as_str())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 25, y)], style));
            }
        }
        chart
            .configure_series_labels()
            .label_font(("sans-serif", 18))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(err)
    }
}

/// Vertically stacked pictures.
struct Stack(Vec<Curves>);

impl Picture for Stack {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Drawn {
        let areas = root.split_evenly((self.0.len(), 1));
        for (picture, area) in self.0.iter().zip(&areas) {
            picture.draw(area)?;
        }
        Ok(())
    }
}

/// An angle series \[rad\] made continuous (no jumps of 2π), in degrees.
fn unwrapped(values: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(values.len());
    let mut offset = 0.0;
    for (i, v) in values.iter().enumerate() {
        if i > 0 {
            let step = v - values[i - 1];
            offset -= std::f64::consts::TAU * (step / std::f64::consts::TAU).round();
        }
        out.push((v + offset).to_degrees());
    }
    out
}

/// `values` \[rad\] in degrees, each within ±180° of `reference` \[deg\] at the same index.
fn near(values: &[f64], reference: &[f64]) -> Vec<f64> {
    values
        .iter()
        .zip(reference)
        .map(|(v, r)| {
            let d = v.to_degrees();
            d + 360.0 * ((r - d) / 360.0).round()
        })
        .collect()
}

/// The sweep picture: median and 95th-percentile RMS cross-track against one swept
/// parameter with numeric values. Returns the files written, or none if the values are
/// not numbers.
pub fn plot_sweep(
    parameter: &str,
    stats: &[crate::sweep::PointStats],
    stem: &Path,
) -> Result<Vec<PathBuf>> {
    let mut points: Vec<(f64, f64, f64)> = Vec::new();
    for s in stats {
        let Some(x) = s.point.first().and_then(|v| v.parse::<f64>().ok()) else {
            return Ok(Vec::new());
        };
        points.push((x, s.median_rms, s.p95_rms));
    }
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    let finite = |v: &[(f64, f64)]| {
        v.iter()
            .copied()
            .filter(|p| p.1.is_finite())
            .collect::<Vec<_>>()
    };
    let curves = Curves {
        title: format!("RMS cross-track error against {parameter}"),
        x_label: parameter.to_string(),
        y_label: "RMS cross-track after settling [deg]".into(),
        series: vec![
            (
                "median".into(),
                BLACK,
                finite(&points.iter().map(|p| (p.0, p.1)).collect::<Vec<_>>()),
            ),
            (
                "95th percentile".into(),
                RGBColor(200, 60, 40),
                finite(&points.iter().map(|p| (p.0, p.2)).collect::<Vec<_>>()),
            ),
        ],
        from_zero: false,
    };
    let dir = stem
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = stem.file_stem().and_then(|n| n.to_str()).unwrap_or("sweep");
    render(&curves, dir, name, (1000, 600))
}

fn column(table: &Table, name: &str) -> Result<Vec<f64>> {
    table
        .column(name)
        .ok_or_else(|| Error::Usage(format!("the result has no column {name}")))
}

/// Draws every picture the result allows into `dir`; returns the files written.
pub fn plot(result: &Path, desired: Option<&DesiredPath>, dir: &Path) -> Result<Vec<PathBuf>> {
    plot_compared(result, &[], desired, dir)
}

/// [`plot`], with the LMS errors of other results (`(label, csv)`, e.g. the same flight
/// with `l_lms = 1`) drawn beside this one's, like the paper's Fig. 5.
pub fn plot_compared(
    result: &Path,
    others: &[(String, PathBuf)],
    desired: Option<&DesiredPath>,
    dir: &Path,
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let table = Table::read(result)?;
    let time = column(&table, "time")?;
    let (theta, phi) = (column(&table, "plant.theta")?, column(&table, "plant.phi")?);
    let mut written = Vec::new();
    let flown: Vec<(f64, f64)> = theta
        .iter()
        .zip(&phi)
        .map(|(t, p)| azimuth_elevation(*t, *p))
        .collect();
    let desired_points: Vec<(f64, f64)> = desired
        .map(|path| {
            (0..400)
                .map(|i| {
                    let (t, p) =
                        kite_core::sphere::angles(&path.point(path.length() * i as f64 / 400.0));
                    azimuth_elevation(t, p)
                })
                .collect()
        })
        .unwrap_or_default();
    written.extend(render(
        &Trajectory {
            desired: desired_points,
            flown,
        },
        dir,
        "trajectory",
        (1000, 750),
    )?);

    // Ten seconds from t = 10 s (or the whole run if shorter), like Fig. 6.
    let window: Vec<usize> = (0..time.len())
        .filter(|&i| time[i] >= 10.0 && time[i] <= 20.0)
        .collect();
    let window = if window.len() > 10 {
        window
    } else {
        (0..time.len()).collect()
    };
    if let (Some(gamma_des), Some(gamma)) = (
        table.column("controller.gamma_des"),
        table.column("plant.gamma"),
    ) {
        // Angles drawn continuous; controller row k + 1 describes its sample at t_k.
        let flown = unwrapped(&gamma);
        let wanted = near(&gamma_des[1..], &flown);
        let at = |v: &[f64]| {
            window
                .iter()
                .filter(|&&i| i < v.len())
                .map(|&i| (time[i], v[i]))
                .collect::<Vec<_>>()
        };
        let curves = Curves {
            title: "Desired and flown velocity angle".into(),
            x_label: "time [s]".into(),
            y_label: "velocity angle [deg]".into(),
            series: vec![
                ("gamma_des".into(), BLACK, at(&wanted)),
                ("gamma (plant)".into(), RGBColor(200, 60, 40), at(&flown)),
            ],
            from_zero: false,
        };
        written.extend(render(&curves, dir, "gamma", (1000, 500))?);
    }
    if let Some(n_d) = table
        .column("controller.n_d")
        .and_then(|n| n.get(1).copied())
    {
        let n_d = n_d as usize;
        let mut panels = Vec::new();
        for (predicted, truth, name) in [
            ("controller.theta_hat", "plant.theta", "theta"),
            ("controller.phi_hat", "plant.phi", "phi"),
            ("controller.gamma_hat", "plant.gamma", "gamma"),
        ] {
            let (p, t) = (column(&table, predicted)?, column(&table, truth)?);
            let t = unwrapped(&t);
            // The prediction made at t_k (row k + 1) for t_{k + N_d} (row k + N_d).
            let rows: Vec<usize> = window
                .iter()
                .copied()
                .filter(|&i| i + n_d < time.len() && i + 1 < p.len())
                .collect();
            let reference: Vec<f64> = rows.iter().map(|&i| t[i + n_d]).collect();
            let shifted: Vec<f64> = rows.iter().map(|&i| p[i + 1]).collect();
            let predicted_deg = near(&shifted, &reference);
            panels.push(Curves {
                title: format!("{name}: predicted {n_d} samples ahead against its true value"),
                x_label: "time [s]".into(),
                y_label: format!("{name} [deg]"),
                series: vec![
                    (
                        "true".into(),
                        BLACK,
                        rows.iter()
                            .zip(&reference)
                            .map(|(&i, r)| (time[i + n_d], *r))
                            .collect(),
                    ),
                    (
                        "predicted".into(),
                        RGBColor(60, 110, 200),
                        rows.iter()
                            .zip(&predicted_deg)
                            .map(|(&i, p)| (time[i + n_d], *p))
                            .collect(),
                    ),
                ],
                from_zero: false,
            });
        }
        written.extend(render(&Stack(panels), dir, "prediction", (1000, 1100))?);
    }
    if let Some(error) = table.column("controller.lms_error") {
        let magnitudes = |e: &[f64]| {
            e.iter()
                .enumerate()
                .skip(1)
                .map(|(i, e)| (i as f64, e.abs()))
                .collect::<Vec<_>>()
        };
        let label = |path: &Path| {
            path.file_stem()
                .map_or("result".into(), |n| n.to_string_lossy().into_owned())
        };
        let colours = [
            RGBColor(60, 110, 200),
            RGBColor(200, 60, 40),
            RGBColor(40, 150, 60),
            BLACK,
        ];
        let mut series = vec![(label(result), colours[0], magnitudes(&error))];
        for (k, (name, other)) in others.iter().enumerate() {
            let e = column(&Table::read(other)?, "controller.lms_error")?;
            series.push((
                name.clone(),
                colours[(k + 1) % colours.len()],
                magnitudes(&e),
            ));
        }
        let curves = Curves {
            title: "LMS error of the corrected turn rate".into(),
            x_label: "iteration".into(),
            y_label: "|LMS error| [rad/s]".into(),
            series,
            from_zero: true,
        };
        written.extend(render(&curves, dir, "lms_error", (1000, 500))?);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angles_are_drawn_without_jumps() {
        let wrapped = [3.0, 3.1, -3.1, -3.0, 3.1];
        let u = unwrapped(&wrapped);
        for w in u.windows(2) {
            assert!((w[1] - w[0]).abs() < 20.0, "{u:?}");
        }
        assert!((near(&[-3.1], &[u[2]])[0] - u[2]).abs() < 1e-9);
    }

    #[test]
    fn azimuth_and_elevation_of_eq18() {
        let (a, e) = azimuth_elevation(std::f64::consts::FRAC_PI_2, 0.0);
        assert!(a.abs() < 1e-12 && (e - 90.0).abs() < 1e-12, "zenith");
        let (a, e) = azimuth_elevation(0.5, 0.0);
        assert!(
            a.abs() < 1e-12 && (e - 0.5f64.to_degrees()).abs() < 1e-12,
            "downwind: elevation = theta"
        );
        let (a, e) = azimuth_elevation(std::f64::consts::FRAC_PI_2, std::f64::consts::FRAC_PI_2);
        assert!(
            (a - 90.0).abs() < 1e-12 && e.abs() < 1e-12,
            "crosswind on the horizon"
        );
    }
}
