//! The cost of the controller's blocks and of the plant, without FMI:
//! `cargo bench -p kite-core --bench blocks`.
//!
//! The controller flies the default configuration on the built-in eight against the plant
//! (delay 0.18 s) from 10 s on, only its samples timed, so every block sees what it sees
//! in flight: the observer, the delay search, the LMS, the prediction, the guidance and the
//! steering.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use kite_core::controller::{Controller, ControllerConfig};
use kite_core::path::{FigureEight, Path};
use kite_core::plant::{Advance, Plant};
use kite_core::sphere;
use std::hint::black_box;

const TS: f64 = 0.03;

/// The default loop after `samples` samples: the controller, the plant and the sample
/// count.
fn flight_at(samples: usize) -> (Controller, Plant, usize) {
    let config = ControllerConfig::default();
    let path = Path::figure_eight(&FigureEight::default()).unwrap();
    let start = path.engaged_state(0.0, config.model.e);
    let mut plant = Plant::new(config.model, 0.18, 10, start, 0.0, 0.0);
    let mut controller = Controller::new(config, path).unwrap();
    for k in 0..samples {
        let o = plant.outputs();
        let u = controller.step(&o.measurement()).u;
        assert_eq!(plant.advance(k as f64 * TS, TS, u), Advance::Flying);
    }
    (controller, plant, samples)
}

/// Controller samples in a closed loop with the plant from 10 s on, only the controller's
/// samples timed (a replayed batch would miss the delay search's evaluations, every
/// third sample).
fn closed_loop(without_search: bool) -> impl FnMut(u64) -> std::time::Duration {
    move |iterations| {
        let start = || {
            let (mut controller, plant, k) = flight_at(333);
            if without_search {
                controller.search = None;
            }
            (controller, plant, k)
        };
        let (mut controller, mut plant, mut k) = start();
        let mut timed = std::time::Duration::ZERO;
        for _ in 0..iterations {
            let o = plant.outputs();
            let m = o.measurement();
            let began = std::time::Instant::now();
            let u = black_box(controller.step(black_box(&m))).u;
            timed += began.elapsed();
            if plant.advance(k as f64 * TS, TS, u) != Advance::Flying {
                (controller, plant, k) = start();
            }
            k += 1;
        }
        timed
    }
}

fn controller(c: &mut Criterion) {
    let mut group = c.benchmark_group("controller");
    group.bench_function("sample (default, closed loop)", |b| {
        b.iter_custom(closed_loop(false))
    });
    group.bench_function("sample (without the delay search, closed loop)", |b| {
        b.iter_custom(closed_loop(true))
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
