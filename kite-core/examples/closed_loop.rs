//! Tuning aid: the controller and the plant in one process, no FMI.
//! `cargo run --release -p kite-core --example closed_loop -- k_p m tau comp measured`

use kite_core::controller::{Controller, ControllerConfig};
use kite_core::guidance::GuidanceParams;
use kite_core::model::KiteParams;
use kite_core::path::{FigureEight, Path};
use kite_core::plant::{Advance, Plant};
use kite_core::sphere;

fn main() {
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().unwrap())
        .collect();
    let get = |i: usize, d: f64| args.get(i).copied().unwrap_or(d);
    let (k_p, m, tau, comp, measured, mu, f_c, delta) = (
        get(0, 16.0),
        get(1, 0.11),
        get(2, 0.18),
        get(3, 1.0) > 0.5,
        get(4, 0.0) > 0.5,
        get(5, 0.05),
        get(6, 3.0),
        get(7, 0.31),
    );
    let p = KiteParams {
        l: 25.0,
        e: 5.0,
        g: 1.2,
        w: 7.0,
    };
    let path = Path::figure_eight(&FigureEight::default()).unwrap();
    let ts = 0.03;
    let defaults = ControllerConfig::default();
    let config = ControllerConfig {
        tau_hat: tau,
        model: p,
        k_p,
        guidance: GuidanceParams {
            m,
            delta,
            ..defaults.guidance
        },
        f_c,
        mu,
        delay_compensation: comp,
        curvature_feedforward: get(10, 0.0) > 0.5,
        delay_search: get(11, 1.0) > 0.5,
        prediction_extra: get(12, 0.0) as usize,
        use_measured_heading: measured,
        ..defaults
    };
    let mut controller = Controller::new(config, path.clone()).unwrap();
    let s0 = get(8, 0.0);
    let u0 = if get(9, 0.0) > 0.5 {
        path.curvature(s0) / (p.l * p.g)
    } else {
        0.0
    };
    let start = path.engaged_state(s0, p.e);
    if args.is_empty() {
        println!(
            "engaged start: theta0 = {:?}, phi0 = {:?}, psi0 = {:?}",
            start.theta, start.phi, start.psi
        );
    }
    let mut plant = Plant::new(p, tau, 10, start, 0.0, u0);
    let (mut sum, mut n, mut max, mut sat) = (0.0, 0, 0.0f64, 0);
    for k in 0..2000 {
        let o = plant.outputs();
        let c = controller.step(&o.measurement());
        if c.saturated {
            sat += 1;
        }
        if let Advance::Crashed { time, .. } = plant.advance(k as f64 * ts, ts, c.u) {
            println!("crash at {time}");
            return;
        }
        let t = (k + 1) as f64 * ts;
        let (d, _) = path.distance_to(&sphere::position(plant.state.theta, plant.state.phi));
        if t > 10.0 {
            let d = d.to_degrees();
            sum += d * d;
            n += 1;
            max = max.max(d);
        }
    }
    println!("k_p {k_p} m {m} tau {tau} comp {comp} measured {measured}: rms {:.3} max {:.3} deg, saturated {:.1}%", (sum / n as f64).sqrt(), max, 100.0 * sat as f64 / 2000.0);
}
