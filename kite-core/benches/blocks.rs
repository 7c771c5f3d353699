//! The cost of the controller's blocks and of the plant, without FMI:
//! `cargo bench -p kite-core --bench blocks`.
//!
//! The controller runs on the measurements of a recorded closed-loop flight (the default
//! configuration on the built-in eight, plant delay 0.18 s), so every block sees what it
//! sees in flight: the observer, the delay search, the LMS, the prediction, the guidance
//! and the steering.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use kite_core::controller::{Controller, ControllerConfig, Measurement};
use kite_core::path::{FigureEight, Path};
use kite_core::plant::{Advance, Plant};
use kite_core::sphere;
use std::hint::black_box;

const TS: f64 = 0.03;

/// The default loop flown for `samples` samples: the controller as it was after them and
/// the measurements of the next `samples`.
fn recorded_flight(samples: usize) -> (Controller, Vec<Measurement>) {
    let config = ControllerConfig::default();
    let path = Path::figure_eight(&FigureEight::default()).unwrap();
    let start = path.engaged_state(0.0, config.model.e);
    let mut plant = Plant::new(config.model, 0.18, 10, start, 0.0, 0.0);
    let mut controller = Controller::new(config, path).unwrap();
    let mut measurements = Vec::with_capacity(2 * samples);
    let mut warm = None;
    for k in 0..2 * samples {
        if k == samples {
            warm = Some(controller.clone());
        }
        let o = plant.outputs();
        let m = Measurement {
            theta: o.theta,
            phi: o.phi,
            psi: o.psi,
            psi_dot: o.psi_dot,
        };
        if k >= samples {
            measurements.push(m);
        }
        let u = controller.step(&m).u;
        assert_eq!(plant.advance(k as f64 * TS, TS, u), Advance::Flying);
    }
    (warm.unwrap(), measurements)
}

fn controller(c: &mut Criterion) {
    let (warm, measurements) = recorded_flight(1000);
    let mut group = c.benchmark_group("controller");
    group.bench_function("sample (default, in flight)", |b| {
        b.iter_batched_ref(
            || (warm.clone(), 0usize),
            |(controller, k)| {
                let m = &measurements[*k % measurements.len()];
                *k += 1;
                black_box(controller.step(black_box(m)))
            },
            BatchSize::LargeInput,
        )
    });
    let mut without_search = warm.clone();
    without_search.search = None;
    group.bench_function("sample (without the delay search)", |b| {
        b.iter_batched_ref(
            || (without_search.clone(), 0usize),
            |(controller, k)| {
                let m = &measurements[*k % measurements.len()];
                *k += 1;
                black_box(controller.step(black_box(m)))
            },
            BatchSize::LargeInput,
        )
    });
    group.finish();
}

fn path(c: &mut Criterion) {
    let path = Path::figure_eight(&FigureEight::default()).unwrap();
    let l = path.length();
    let mut group = c.benchmark_group("path");
    let mut s = 0.0;
    group.bench_function("point", |b| {
        b.iter(|| {
            s = (s + 0.0123) % l;
            black_box(path.point(black_box(s)))
        })
    });
    let p = sphere::position(0.45, 0.1);
    group.bench_function("closest_in (whole path)", |b| {
        b.iter(|| black_box(path.closest_in(black_box(&p), 0.0, l)))
    });
    group.bench_function("closest_in (delta window)", |b| {
        b.iter(|| black_box(path.closest_in(black_box(&p), 0.2, 0.2 + 0.31)))
    });
    group.finish();
}

fn plant(c: &mut Criterion) {
    let config = ControllerConfig::default();
    let path = Path::figure_eight(&FigureEight::default()).unwrap();
    let start = path.engaged_state(0.0, config.model.e);
    let plant = Plant::new(config.model, 0.18, 10, start, 0.0, 0.0);
    c.bench_function("plant/step of 30 ms (10 sub-steps)", |b| {
        b.iter_batched_ref(
            || (plant.clone(), 0usize),
            |(plant, k)| {
                let t = *k as f64 * TS;
                *k += 1;
                black_box(plant.advance(t, TS, 0.01 * (t * 3.0).sin()))
            },
            BatchSize::LargeInput,
        )
    });
}

criterion_group!(benches, controller, path, plant);
criterion_main!(benches);
