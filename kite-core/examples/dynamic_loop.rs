//! Tuning aid: the controller flying the inertial point-mass kite, in one process.
//! `cargo run --release -p kite-core --example dynamic_loop -- K_P M GRAVITY MASS`

use kite_core::controller::{Controller, ControllerConfig};
use kite_core::dynamic::{DynamicParams, DynamicPlant};
use kite_core::guidance::GuidanceParams;
use kite_core::path::{FigureEight, Path};
use kite_core::plant::Advance;
use kite_core::sphere;

fn main() {
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let get = |i: usize, d: f64| args.get(i).copied().unwrap_or(d);
    let (k_p, m, gravity, mass) = (get(0, 16.0), get(1, 0.11), get(2, 9.81), get(3, 1.0));
    let ts = 0.03;
    let path = Path::figure_eight(&FigureEight::default()).unwrap();
    let params = DynamicParams {
        l: 25.0,
        mass,
        area: 3.0,
        c_l: 0.8,
        e: 5.0,
        g: 1.2,
        rho: 1.225,
        gravity,
        w: 7.0,
        shear_exponent: 0.0,
        reference_height: 10.0,
    };
    let defaults = ControllerConfig::default();
    let config = ControllerConfig {
        k_p,
        guidance: GuidanceParams {
            m,
            ..defaults.guidance
        },
        use_measured_heading: get(4, 0.0) > 0.5,
        ..defaults
    };
    let mut controller = Controller::new(config, path.clone()).unwrap();
    let start = path.engaged_state(0.0, 5.0);
    let mut plant = DynamicPlant::new(params, 0.18, 20, &start, 0.0, 0.0);
    let (mut sum, mut n, mut max) = (0.0, 0, 0.0f64);
    for k in 0..2000 {
        let o = plant.outputs();
        let c = controller.step(&o.measurement());
        if let Advance::Crashed { time, .. } = plant.advance(k as f64 * ts, ts, c.u) {
            println!("k_p {k_p} m {m} gravity {gravity} mass {mass}: crash at {time:.2} s");
            return;
        }
        if (k + 1) as f64 * ts > 10.0 {
            let (d, _) = path.distance_to(&sphere::position(plant.state.theta, plant.state.phi));
            let d = d.to_degrees();
            sum += d * d;
            n += 1;
            max = max.max(d);
        }
    }
    println!(
        "k_p {k_p} m {m} gravity {gravity} mass {mass}: rms {:.3} max {:.3} deg",
        (sum / n as f64).sqrt(),
        max
    );
}
