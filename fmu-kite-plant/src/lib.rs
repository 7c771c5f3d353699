//! The kite plant FMU (`kite_plant`): the variable table and its binding to
//! [`kite_core::plant::Plant`]. Everything FMI is in `fmi2-cosim`.

use fmi2_cosim::{
    CodecError, DefaultExperiment, Model, ModelError, ModelInfo, StateReader, StateWriter,
    StepOutcome, Values, VarDecl,
};
use kite_core::delay::InputDelay;
use kite_core::model::{domain_exit, KiteParams, KiteState};
use kite_core::plant::{Advance, Plant};
use std::f64::consts::PI;

fmi2_cosim::variables! {
    pub static VARIABLES;
    pub U: RealVar = VarDecl::real(0, "u").input().start(0.0).min(-1.0).max(1.0)
        .describe("Steering input (difference of the steering lines' lengths, normalised); acts tau later");
    pub L: RealVar = VarDecl::real(1, "L").parameter().start(25.0).min(1.0).max(2000.0).unit("m")
        .describe("Tether length L (Eq. 1)");
    pub E: RealVar = VarDecl::real(2, "E").parameter().start(5.0).min(0.5).max(50.0)
        .describe("Glide ratio E (Eq. 1a, 2)");
    pub G: RealVar = VarDecl::real(3, "g").parameter().start(1.2).min(0.001).max(100.0).unit("1/m")
        .describe("Steering gain g (Eq. 1c): turn rate = airspeed * g * u");
    pub W: RealVar = VarDecl::real(4, "w").parameter().start(7.0).min(0.0).max(50.0).unit("m/s")
        .describe("Wind speed w along e_x (Eq. 2)");
    pub TAU: RealVar = VarDecl::real(5, "tau").parameter().start(0.18).min(0.0).max(5.0).unit("s")
        .describe("Input delay tau (Eq. 1c)");
    pub THETA0: RealVar = VarDecl::real(6, "theta0").parameter().start(0.4).min(0.01).max(1.56).unit("rad")
        .describe("Initial theta: angle from the wind axis e_x");
    pub PHI0: RealVar = VarDecl::real(7, "phi0").parameter().start(0.0).min(-1.5).max(1.5).unit("rad")
        .describe("Initial phi: angle of the tether's yz-projection from the vertical e_z");
    pub PSI0: RealVar = VarDecl::real(8, "psi0").parameter().start(0.0).min(-PI).max(PI).unit("rad")
        .describe("Initial heading psi (0: flying towards increasing theta)");
    pub SUBSTEPS: IntegerVar = VarDecl::integer(9, "substeps").parameter().start_integer(10).min(1.0).max(10000.0)
        .describe("RK4 sub-steps per communication step (more where the delay switches inside a step)");
    pub THETA: RealVar = VarDecl::real(10, "theta").output().unit("rad")
        .describe("Angle from the wind axis e_x (Eq. 18)");
    pub PHI: RealVar = VarDecl::real(11, "phi").output().unit("rad")
        .describe("Angle of the tether's yz-projection from the vertical (Eq. 18)");
    pub PSI: RealVar = VarDecl::real(12, "psi").output().unit("rad")
        .describe("Heading psi, wrapped to (-pi, pi]");
    pub PSI_DOT: RealVar = VarDecl::real(13, "psi_dot").output().unit("rad/s")
        .describe("Turn rate, Eq. 1c with the delayed input that acts from this communication point on (for tau = 0: the input of the step just finished; outputs change only in fmi2DoStep)");
    pub GAMMA: RealVar = VarDecl::real(14, "gamma").output().unit("rad")
        .describe("Velocity angle, Eq. 3 as atan2(sin psi, cos psi - tan theta / E): from +theta towards -phi");
    pub X: RealVar = VarDecl::real(15, "x").output().unit("m")
        .describe("Position along e_x (downwind), Eq. 18 times L");
    pub Y: RealVar = VarDecl::real(16, "y").output().unit("m")
        .describe("Position along e_y, Eq. 18 times L");
    pub Z: RealVar = VarDecl::real(17, "z").output().unit("m")
        .describe("Height along e_z (up), Eq. 18 times L");
    pub SPEED: RealVar = VarDecl::real(18, "speed").output().unit("m/s")
        .describe("Kite speed over the sphere");
    pub CRASHED: BooleanVar = VarDecl::boolean(19, "crashed").output()
        .describe("True once the kite touched the ground (z <= 0) or left the model's domain");
    pub U_DELAYED: RealVar = VarDecl::real(20, "u_delayed").output()
        .describe("The delayed input u(t - tau) that acts from this communication point on (for tau = 0: the input of the step just finished)");
}

const DOCUMENTATION: &str = r#"
<h2>Model</h2>
<p>The three-state kite model of Fagiano et al., <em>Improved Path Following for Kites with
Input Delay Compensation</em>, Section II (after Erhard and Strauch), with input delay:</p>
<pre>
theta_dot = (w_bar / L) (cos psi - tan theta / E)            (1a)
phi_dot   = -(w_bar / (L sin theta)) sin psi                 (1b)
psi_dot   = w_bar g u(t - tau) + phi_dot cos theta           (1c)
w_bar     = w E cos theta                                    (2)
gamma     = atan2(sin psi, cos psi - tan theta / E)          (3)
p         = L [cos theta, sin theta sin phi, sin theta cos phi]   (18)
</pre>
<p><code>e_x</code> points downwind, <code>e_z</code> up; the ground is <code>z &lt;= 0</code>.
Eq. 3 as printed drops the minus sign of Eq. 1b; the second form above is used, so that
gamma is measured from the direction of increasing theta towards decreasing phi and a
positive <code>u</code> increases gamma.</p>
<h2>Numerics</h2>
<p>The input is held over each communication step, as a co-simulation master delivers it;
<code>u(t - tau)</code> comes from a buffer of these held inputs and, before
<code>t0 + tau</code>, is the value <code>u</code> had when initialization ended. Each step is
split at the times where the delayed input switches and integrated by classical RK4 with
at most <code>h / substeps</code> per sub-step. When the kite touches the ground or reaches
<code>theta = pi/2</code>, the crash time is located by bisection, the step returns
<code>fmi2Discard</code>, <code>crashed</code> becomes true and
<code>fmi2GetBooleanStatus(fmi2Terminated)</code> reports true.</p>
"#;

/// The plant FMU's model: a [`Plant`] built from the parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct KitePlant {
    plant: Plant,
    crashed: bool,
}

impl KitePlant {
    fn write_outputs(&self, values: &mut Values) {
        let o = self.plant.outputs();
        values.set_real(THETA, o.theta);
        values.set_real(PHI, o.phi);
        values.set_real(PSI, o.psi);
        values.set_real(PSI_DOT, o.psi_dot);
        values.set_real(GAMMA, o.gamma);
        values.set_real(X, o.xyz[0]);
        values.set_real(Y, o.xyz[1]);
        values.set_real(Z, o.xyz[2]);
        values.set_real(SPEED, o.speed);
        values.set_real(U_DELAYED, o.u_delayed);
        values.set_boolean(CRASHED, self.crashed);
    }
}

impl Model for KitePlant {
    const INFO: ModelInfo = ModelInfo {
        model_identifier: "kite_plant",
        model_name: "kite_plant",
        description: "Kinematic three-state kite (Eq. 1-3) on a tether of fixed length, with steering input delay",
        version: env!("CARGO_PKG_VERSION"),
        variables: VARIABLES,
        default_experiment: DefaultExperiment {
            start_time: 0.0,
            stop_time: 60.0,
            step_size: 0.03,
        },
        can_get_and_set_fmu_state: true,
        documentation_html: DOCUMENTATION,
    };

    fn initialize(values: &mut Values, start_time: f64) -> Result<Self, ModelError> {
        let params = KiteParams {
            l: values.real(L),
            e: values.real(E),
            g: values.real(G),
            w: values.real(W),
        };
        let state = KiteState {
            theta: values.real(THETA0),
            phi: values.real(PHI0),
            psi: values.real(PSI0),
        };
        if let Some(exit) = domain_exit(&state) {
            return Err(ModelError(format!(
                "the initial position theta0 = {}, phi0 = {} {}",
                state.theta,
                state.phi,
                exit.describe()
            )));
        }
        let substeps = u32::try_from(values.integer(SUBSTEPS))
            .map_err(|_| ModelError::new("substeps must be positive"))?;
        let plant = Plant::new(
            params,
            values.real(TAU),
            substeps,
            state,
            start_time,
            values.real(U),
        );
        let model = KitePlant {
            plant,
            crashed: false,
        };
        model.write_outputs(values);
        Ok(model)
    }

    fn do_step(
        &mut self,
        values: &mut Values,
        time: f64,
        step: f64,
    ) -> Result<StepOutcome, ModelError> {
        if self.crashed {
            return Err(ModelError::new(
                "the kite has crashed; reset the FMU to fly again",
            ));
        }
        let outcome = self.plant.advance(time, step, values.real(U));
        if let Advance::Crashed { time, exit } = outcome {
            self.crashed = true;
            self.write_outputs(values);
            let [x, y, z] = self.plant.outputs().xyz;
            let s = self.plant.state;
            return Ok(StepOutcome::Discard {
                time,
                reason: format!(
                    "the kite {} at t = {time:.6} s: theta = {:.6}, phi = {:.6} rad, x = {x:.3}, y = {y:.3}, z = {z:.3} m",
                    exit.describe(),
                    s.theta,
                    s.phi
                ),
            });
        }
        self.write_outputs(values);
        Ok(StepOutcome::Complete)
    }

    fn save_state(&self, w: &mut StateWriter) {
        let p = &self.plant;
        for x in [p.params.l, p.params.e, p.params.g, p.params.w] {
            w.put_f64(x);
        }
        w.put_u32(p.substeps);
        for x in [p.state.theta, p.state.phi, p.state.psi, p.time] {
            w.put_f64(x);
        }
        w.put_f64(p.delay.tau());
        w.put_f64(p.delay.initial());
        let held: Vec<f64> = p.delay.held().flat_map(|(t, u)| [t, u]).collect();
        w.put_f64_slice(&held);
        w.put_bool(self.crashed);
    }

    fn load_state(r: &mut StateReader) -> Result<Self, CodecError> {
        let invalid = |what: &str| CodecError::Invalid(what.to_string());
        let params = KiteParams {
            l: r.get_finite()?,
            e: r.get_finite()?,
            g: r.get_finite()?,
            w: r.get_finite()?,
        };
        let substeps = r.get_u32()?;
        if !(1..=10_000).contains(&substeps) {
            return Err(invalid("sub-steps outside [1, 10000]"));
        }
        let state = KiteState {
            theta: r.get_finite()?,
            phi: r.get_finite()?,
            psi: r.get_finite()?,
        };
        let time = r.get_finite()?;
        let tau = r.get_finite()?;
        if !(0.0..=5.0).contains(&tau) {
            return Err(invalid("delay outside [0, 5] s"));
        }
        let initial = r.get_finite()?;
        let held = r.get_f64_vec()?;
        if held.len() % 2 != 0 || held.iter().any(|x| !x.is_finite()) {
            return Err(invalid("input history not pairs of finite numbers"));
        }
        let held: Vec<(f64, f64)> = held.chunks_exact(2).map(|c| (c[0], c[1])).collect();
        if held.windows(2).any(|w| w[1].0 <= w[0].0) {
            return Err(invalid("input history out of time order"));
        }
        let crashed = r.get_bool()?;
        Ok(KitePlant {
            plant: Plant {
                params,
                substeps,
                state,
                delay: InputDelay::from_parts(tau, initial, held),
                time,
            },
            crashed,
        })
    }
}

fmi2_cosim::export_fmu!(KitePlant);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_one_declaration_is_valid_and_equals_the_committed_model_description() {
        let committed = include_str!("../../modelDescription/kite_plant.xml");
        fmi2_cosim::xml::check_declaration(&KitePlant::INFO, committed).unwrap();
    }

    #[test]
    fn saved_state_reloads_equal() {
        let mut values = Values::from_start(VARIABLES);
        let mut model = KitePlant::initialize(&mut values, 0.0).unwrap();
        for k in 0..20 {
            values.set_real(U, 0.01 * k as f64);
            model.do_step(&mut values, k as f64 * 0.03, 0.03).unwrap();
        }
        let mut w = StateWriter::new();
        model.save_state(&mut w);
        let bytes = w.into_bytes();
        let mut r = StateReader::new(&bytes);
        assert_eq!(KitePlant::load_state(&mut r).unwrap(), model);
        r.finish().unwrap();
    }
}
