//! Structure-aware hunting of path files: a genuine figure-of-eight file with one
//! mutation (a hostile point, a lap given twice, a reversed stretch, a spike, too few
//! points, shrunk to nothing or grown, moved to the ground or the zenith, a spoilt line).
//! Each is refused with a message, or accepted and then flown: a controller on it
//! commands a finite steering in [-1, 1] at every sample.

use kite_core::controller::{Controller, ControllerConfig};
use kite_core::path::{FigureEight, Path};
use kite_core::plant::{Advance, Plant};
use kite_core::sphere;
use proptest::prelude::*;

/// The built-in eight as `n` (θ, φ) points.
fn eight(n: usize) -> Vec<(f64, f64)> {
    let path = Path::figure_eight(&FigureEight::default()).expect("the built-in eight");
    (0..n)
        .map(|k| sphere::angles(&path.point(path.length() * k as f64 / n as f64)))
        .collect()
}

#[derive(Clone, Debug)]
enum Mutation {
    None,
    Point { index: usize, theta: f64, phi: f64 },
    Laps { laps: usize, offset: f64 },
    Reverse { from: usize, len: usize },
    Spike { index: usize, theta: f64, phi: f64 },
    Keep(usize),
    Scale(f64),
    Shift { theta: f64, phi: f64 },
    Line { index: usize, text: String },
}

fn hostile() -> impl Strategy<Value = f64> {
    prop_oneof![
        any::<u64>().prop_map(f64::from_bits),
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(1e300),
        Just(0.0),
        Just(std::f64::consts::FRAC_PI_2),
        -4.0..4.0,
    ]
}

fn mutation(n: usize) -> impl Strategy<Value = Mutation> {
    prop_oneof![
        Just(Mutation::None),
        (0..n, hostile(), hostile()).prop_map(|(index, theta, phi)| Mutation::Point {
            index,
            theta,
            phi
        }),
        (2usize..4, prop_oneof![Just(0.0), -1e-3..1e-3])
            .prop_map(|(laps, offset)| Mutation::Laps { laps, offset }),
        (0..n, 2..n).prop_map(|(from, len)| Mutation::Reverse { from, len }),
        (0..n, -0.3..0.3, -0.3..0.3).prop_map(|(index, theta, phi)| Mutation::Spike {
            index,
            theta,
            phi
        }),
        (0..n).prop_map(Mutation::Keep),
        prop_oneof![1e-12..1e-3, 0.01..3.0].prop_map(Mutation::Scale),
        (-0.6..1.2, -2.0..2.0).prop_map(|(theta, phi)| Mutation::Shift { theta, phi }),
        (0..n, "[ -~]{0,12}").prop_map(|(index, text)| Mutation::Line { index, text }),
    ]
}

/// The mutated file's text.
fn file(points: &[(f64, f64)], mutation: &Mutation) -> String {
    let centre = (0.5, 0.0);
    let mut points = points.to_vec();
    let mut spoilt = None;
    match *mutation {
        Mutation::None => {}
        Mutation::Point { index, theta, phi } => points[index] = (theta, phi),
        Mutation::Laps { laps, offset } => {
            let once = points.clone();
            for lap in 1..laps {
                let d = offset * lap as f64;
                points.extend(once.iter().map(|&(t, p)| (t + d, p + d)));
            }
        }
        Mutation::Reverse { from, len } => {
            let to = (from + len).min(points.len());
            points[from..to].reverse();
        }
        Mutation::Spike { index, theta, phi } => {
            let (t, p) = points[index];
            points.insert(index + 1, (t + theta, p + phi));
        }
        Mutation::Keep(k) => points.truncate(k),
        Mutation::Scale(f) => {
            for (t, p) in &mut points {
                *t = centre.0 + f * (*t - centre.0);
                *p = centre.1 + f * (*p - centre.1);
            }
        }
        Mutation::Shift { theta, phi } => {
            for (t, p) in &mut points {
                *t += theta;
                *p += phi;
            }
        }
        Mutation::Line { index, ref text } => spoilt = Some((index, text.clone())),
    }
    let mut text = String::from("theta,phi\n");
    for (i, (t, p)) in points.iter().enumerate() {
        match &spoilt {
            Some((index, line)) if *index == i => text.push_str(line),
            _ => text.push_str(&format!("{t:?},{p:?}")),
        }
        text.push('\n');
    }
    text
}

/// Flies the ideal plant on `path` for `seconds` with the default controller: every
/// command finite and in [-1, 1]. A crash ends the flight (a mutated path may be hard to
/// fly); it is not what is hunted here.
fn fly(path: Path, seconds: f64) -> Result<(), TestCaseError> {
    let config = ControllerConfig::default();
    let start = path.engaged_state(0.0, config.model.e);
    let mut controller = match Controller::new(config.clone(), path) {
        Ok(controller) => controller,
        Err(refused) => {
            prop_assert!(!refused.to_string().is_empty());
            return Ok(());
        }
    };
    let mut plant = Plant::new(config.model, 0.18, 10, start, 0.0, 0.0);
    let h = config.ts;
    for k in 0..(seconds / h) as usize {
        let o = plant.outputs();
        let sample = controller.step(&o.measurement());
        prop_assert!(
            sample.u.is_finite() && sample.u.abs() <= 1.0,
            "u = {} at t = {}",
            sample.u,
            k as f64 * h
        );
        if plant.advance(k as f64 * h, h, sample.u) != Advance::Flying {
            break;
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]
    #[test]
    fn mutated_path_files_are_refused_with_a_message_or_flown(mutation in mutation(60)) {
        let text = file(&eight(60), &mutation);
        match Path::from_csv(&text) {
            Err(e) => prop_assert!(!e.to_string().is_empty()),
            Ok(path) => {
                let length = path.length();
                prop_assert!(length.is_finite() && length > 0.0, "length {}", length);
                for p in path.samples() {
                    prop_assert!(p.iter().all(|x| x.is_finite()) && (p.norm() - 1.0).abs() < 1e-9);
                }
                if matches!(mutation, Mutation::None) {
                    let kappa_max = {
                        let m = ControllerConfig::default().model;
                        m.l * m.g * 0.3
                    };
                    prop_assert!(path.check(kappa_max).is_ok(), "the genuine eight is refused");
                }
                fly(path, 8.0)?;
            }
        }
    }
}

/// The classes the hunt draws from, each refused for its own reason.
#[test]
fn each_class_of_bad_file_is_refused_for_its_reason() {
    let kappa_max = 9.0;
    let points = eight(60);
    let refused = |mutation: Mutation, why: &str| {
        let text = file(&points, &mutation);
        let err = match Path::from_csv(&text) {
            Err(e) => e.to_string(),
            Ok(path) => path.check(kappa_max).expect_err(why).to_string(),
        };
        // `why` lists the acceptable reasons, separated by '|'.
        assert!(
            why.split('|').any(|w| err.contains(w)),
            "{mutation:?}: {err} (expected \"{why}\")"
        );
    };
    refused(
        Mutation::Point {
            index: 5,
            theta: f64::NAN,
            phi: 0.0,
        },
        "not finite",
    );
    refused(
        Mutation::Laps {
            laps: 2,
            offset: 0.0,
        },
        "runs along itself",
    );
    // A reversed stretch: a cusp where it starts, or (the spline rounds it) a turn too tight.
    refused(
        Mutation::Reverse { from: 10, len: 20 },
        "turns back|curvature",
    );
    refused(Mutation::Keep(10), "at least 20 points");
    refused(Mutation::Scale(1e-9), "curvature");
    refused(
        Mutation::Shift {
            theta: -0.45,
            phi: 0.0,
        },
        "ground",
    );
    refused(
        Mutation::Shift {
            theta: 1.0,
            phi: 0.0,
        },
        "theta >= pi/2",
    );
    refused(
        Mutation::Line {
            index: 3,
            text: "0.5;0.1".into(),
        },
        "not two numbers",
    );
}
