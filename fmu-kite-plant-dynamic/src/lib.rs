//! The inertial kite FMU (`kite_plant_dynamic`): the variable table and its binding to
//! [`kite_core::dynamic::DynamicPlant`]. Its inputs and outputs are the kinematic plant's,
//! so the same system files fly it.

use fmi2_cosim::{
    CodecError, DefaultExperiment, Model, ModelError, ModelInfo, StateReader, StateWriter,
    StepOutcome, Values, VarDecl,
};
use kite_core::delay::InputDelay;
use kite_core::dynamic::{DynamicParams, DynamicPlant, DynamicState};
use kite_core::model::{domain_exit, KiteState};
use kite_core::plant::Advance;
use std::f64::consts::PI;

fmi2_cosim::variables! {
    pub static VARIABLES;
    pub U: RealVar = VarDecl::real("u").input().start(0.0).min(-1.0).max(1.0)
        .unit("1").describe("Steering input; rolls the lift vector tau later");
    pub L: RealVar = VarDecl::real("L").parameter().start(25.0).min(1.0).max(2000.0).unit("m")
        .describe("Tether length");
    pub MASS: RealVar = VarDecl::real("mass").parameter().start(1.0).min(0.01).max(10000.0)
        .unit("kg").describe("Kite mass");
    pub AREA: RealVar = VarDecl::real("area").parameter().start(3.0).min(0.01).max(10000.0)
        .unit("m2").describe("Projected kite area");
    pub C_L: RealVar = VarDecl::real("c_l").parameter().start(0.8).min(0.01).max(3.0)
        .unit("1").describe("Lift coefficient");
    pub E: RealVar = VarDecl::real("E").parameter().start(5.0).min(0.5).max(50.0)
        .unit("1").describe("Lift-to-drag ratio");
    pub G: RealVar = VarDecl::real("g").parameter().start(1.2).min(0.001).max(100.0).unit("1/m")
        .describe("Steering gain: the roll gives the path a curvature g u");
    pub RHO: RealVar = VarDecl::real("rho").parameter().start(1.225).min(0.1).max(2.0)
        .unit("kg/m3").describe("Air density");
    pub GRAVITY: RealVar = VarDecl::real("gravity").parameter().start(9.81).min(0.0).max(30.0)
        .unit("m/s2").describe("Gravitational acceleration (0: none)");
    pub W: RealVar = VarDecl::real("w").parameter().start(7.0).min(0.0).max(50.0).unit("m/s")
        .describe("Wind speed at the reference height, along e_x");
    pub SHEAR_EXPONENT: RealVar = VarDecl::real("shear_exponent").parameter().start(0.0).min(0.0).max(1.0)
        .unit("1").describe("Exponent of the power-law wind profile w (z / z_ref)^alpha (0: uniform)");
    pub REFERENCE_HEIGHT: RealVar = VarDecl::real("reference_height").parameter().start(10.0).min(0.1).max(1000.0).unit("m")
        .describe("Reference height z_ref of the wind profile");
    pub TAU: RealVar = VarDecl::real("tau").parameter().start(0.18).min(0.0).max(5.0).unit("s")
        .describe("Input delay tau");
    pub THETA0: RealVar = VarDecl::real("theta0").parameter().start(0.4).min(0.01).max(1.56).unit("rad")
        .describe("Initial theta");
    pub PHI0: RealVar = VarDecl::real("phi0").parameter().start(0.0).min(-1.5).max(1.5).unit("rad")
        .describe("Initial phi");
    pub PSI0: RealVar = VarDecl::real("psi0").parameter().start(0.0).min(-PI).max(PI).unit("rad")
        .describe("Initial velocity angle (the kite starts at the kinematic speed w E cos theta0)");
    pub SUBSTEPS: IntegerVar = VarDecl::integer("substeps").parameter().start_integer(20).min(1.0).max(10000.0)
        .describe("RK4 sub-steps per communication step");
    pub THETA: RealVar = VarDecl::real("theta").output().unit("rad").initial_depends_on(&["theta0"]).describe("Angle from the wind axis e_x (Eq. 18)");
    pub PHI: RealVar = VarDecl::real("phi").output().unit("rad").initial_depends_on(&["phi0"]).describe("Angle of the tether's yz-projection from the vertical (Eq. 18)");
    pub PSI: RealVar = VarDecl::real("psi").output().unit("rad").initial_depends_on(&["L", "E", "w", "shear_exponent", "reference_height", "theta0", "phi0", "psi0"]).describe("Heading of the nose: into the tangential apparent wind");
    pub PSI_DOT: RealVar = VarDecl::real("psi_dot").output().unit("rad/s").initial_depends_on(&["u", "L", "mass", "area", "c_l", "E", "g", "rho", "gravity", "w", "shear_exponent", "reference_height", "theta0", "phi0", "psi0"]).describe("Rate of the heading");
    pub GAMMA: RealVar = VarDecl::real("gamma").output().unit("rad").initial_depends_on(&["E", "w", "theta0", "phi0", "psi0"]).describe("Velocity angle, from +theta towards -phi (Eq. 3's convention)");
    pub X: RealVar = VarDecl::real("x").output().unit("m").initial_depends_on(&["L", "theta0"]).describe("Position along e_x (downwind)");
    pub Y: RealVar = VarDecl::real("y").output().unit("m").initial_depends_on(&["L", "theta0", "phi0"]).describe("Position along e_y");
    pub Z: RealVar = VarDecl::real("z").output().unit("m").initial_depends_on(&["L", "theta0", "phi0"]).describe("Height");
    pub SPEED: RealVar = VarDecl::real("speed").output().unit("m/s").initial_depends_on(&["L", "E", "w", "theta0", "phi0", "psi0"]).describe("Kite speed");
    pub CRASHED: BooleanVar = VarDecl::boolean("crashed").output().initial_depends_on(&[]).describe("True once the kite touched the ground or left the domain");
    pub U_DELAYED: RealVar = VarDecl::real("u_delayed").output().unit("1").initial_depends_on(&["u"]).describe("The delayed input that acts from this communication point on");
    pub THETA_M: RealVar = VarDecl::real("theta_m").output().unit("rad").initial_depends_on(&["theta0"]).describe("Measured theta (exact)");
    pub PHI_M: RealVar = VarDecl::real("phi_m").output().unit("rad").initial_depends_on(&["phi0"]).describe("Measured phi (exact)");
}

const DOCUMENTATION: &str = r#"
<h2>Model</h2>
<p>A point mass m on a tether of fixed length L, in the paper's coordinates (Eq. 18): the
tether holds the radius, and the tangential forces move the kite,</p>
<pre>
L theta_ddot         = F_theta / m + L sin(theta) cos(theta) phi_dot^2
L sin(theta) phi_ddot = F_phi / m - 2 L cos(theta) theta_dot phi_dot
</pre>
<p>F: gravity m g_0 (-e_z), drag 1/2 rho A C_L/E |v_a| v_a along the apparent wind
v_a = w(z) e_x - v, and lift 1/2 rho A C_L |v_a|^2 perpendicular to it in the plane of v_a
and the tether, rolled about v_a by the roll angle with sin(roll) = 2 m g u(t - tau) /
(rho A C_L): the lateral lift bends the path with geodesic curvature g u |v_a|^2/|v|^2,
the kinematic model's law (Eq. 16) when the kite flies much faster than the wind. Wind
profile w (z / z_ref)^alpha. Without gravity, steady crosswind flight has the kinematic
model's speed w E cos(theta) to within a few percent. A crash (z &lt;= 0 or
theta &gt;= pi/2) ends the step with fmi2Discard. RK4 sub-steps are at most
<code>h / substeps</code> and 0.005 s (half the default kite's aerodynamic time constant); a
step needing more than 1 000 000 of them (longer than 5 000 s) is refused.</p>
"#;

/// The inertial plant FMU's model.
#[derive(Clone, Debug, PartialEq)]
pub struct KitePlantDynamic {
    plant: DynamicPlant,
    crashed: bool,
}

impl KitePlantDynamic {
    fn write_outputs(&self, values: &mut Values) {
        let o = self.plant.outputs();
        for (var, x) in [
            (THETA, o.theta),
            (PHI, o.phi),
            (PSI, o.psi),
            (PSI_DOT, o.psi_dot),
            (GAMMA, o.gamma),
            (X, o.xyz[0]),
            (Y, o.xyz[1]),
            (Z, o.xyz[2]),
            (SPEED, o.speed),
            (U_DELAYED, o.u_delayed),
            (THETA_M, o.theta_m),
            (PHI_M, o.phi_m),
        ] {
            values.set_real(var, x);
        }
        values.set_boolean(CRASHED, self.crashed);
    }
}

fn params(values: &Values) -> DynamicParams {
    DynamicParams {
        l: values.real(L),
        mass: values.real(MASS),
        area: values.real(AREA),
        c_l: values.real(C_L),
        e: values.real(E),
        g: values.real(G),
        rho: values.real(RHO),
        gravity: values.real(GRAVITY),
        w: values.real(W),
        shear_exponent: values.real(SHEAR_EXPONENT),
        reference_height: values.real(REFERENCE_HEIGHT),
    }
}

impl Model for KitePlantDynamic {
    const STATE: Option<fmi2_cosim::StateOps<Self>> = Some(fmi2_cosim::StateOps::OF);
    const INFO: ModelInfo = ModelInfo {
        model_identifier: "kite_plant_dynamic",
        model_name: "kite_plant_dynamic",
        description: "Inertial point-mass kite on a tether of fixed length: lift, drag, gravity, wind profile, roll steering with input delay",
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

    fn initialize(values: &mut Values, context: &fmi2_cosim::Context) -> Result<Self, ModelError> {
        let start = KiteState {
            theta: values.real(THETA0),
            phi: values.real(PHI0),
            psi: values.real(PSI0),
        };
        if let Some(exit) = domain_exit(&start) {
            return Err(ModelError(format!(
                "the initial position {}",
                exit.describe()
            )));
        }
        let substeps = u32::try_from(values.integer(SUBSTEPS))
            .map_err(|_| ModelError::new("substeps must be positive"))?;
        let plant = DynamicPlant::new(
            params(values),
            values.real(TAU),
            substeps,
            &start,
            context.start_time,
            values.real(U),
        );
        let model = KitePlantDynamic {
            plant,
            crashed: false,
        };
        model.write_outputs(values);
        Ok(model)
    }

    fn do_step(
        &mut self,
        values: &mut Values,
        _context: &fmi2_cosim::Context,
        time: f64,
        step: f64,
    ) -> Result<StepOutcome, ModelError> {
        if self.crashed {
            return Err(ModelError::new(
                "the kite has crashed; reset the FMU to fly again",
            ));
        }
        if step > DynamicPlant::max_step() {
            return Err(ModelError(format!(
                "a step of {step:e} s is longer than the longest step, {} s ({} RK4 sub-steps \
                 of at most {} s): split it",
                DynamicPlant::max_step(),
                kite_core::plant::MAX_SUBSTEPS_PER_STEP,
                kite_core::dynamic::MAX_SUBSTEP
            )));
        }
        let outcome = self.plant.advance(time, step, values.real(U));
        if let Advance::Crashed { time, exit } = outcome {
            self.crashed = true;
            self.write_outputs(values);
            let reason = self.plant.outputs().crash_report(exit, time);
            return Ok(StepOutcome::Discard { time, reason });
        }
        self.write_outputs(values);
        Ok(StepOutcome::Complete)
    }
}

impl fmi2_cosim::SaveState for KitePlantDynamic {
    fn save_state(&self, w: &mut StateWriter) {
        let p = &self.plant;
        let q = &p.params;
        w.put_f64_slice(&[
            q.l,
            q.mass,
            q.area,
            q.c_l,
            q.e,
            q.g,
            q.rho,
            q.gravity,
            q.w,
            q.shear_exponent,
            q.reference_height,
            p.state.theta,
            p.state.phi,
            p.state.theta_dot,
            p.state.phi_dot,
            p.time,
            p.delay.tau(),
            p.delay.initial(),
        ]);
        w.put_u32(p.substeps);
        let held = p.delay.held_flat();
        w.put_f64_slice(&held);
        w.put_bool(self.crashed);
    }

    fn load_state(r: &mut StateReader) -> Result<Self, CodecError> {
        let invalid = |what: &str| CodecError::Invalid(what.to_string());
        let numbers = r.get_f64_vec()?;
        let [l, mass, area, c_l, e, g, rho, gravity, w, shear_exponent, reference_height, theta, phi, theta_dot, phi_dot, time, tau, initial] =
            numbers[..]
        else {
            return Err(invalid("inertial plant state"));
        };
        if numbers.iter().any(|x| !x.is_finite()) {
            return Err(invalid("inertial plant state"));
        }
        // The model's copies of its parameters, as the table declares them.
        for (var, x) in [
            (L, l),
            (MASS, mass),
            (AREA, area),
            (C_L, c_l),
            (E, e),
            (G, g),
            (RHO, rho),
            (GRAVITY, gravity),
            (W, w),
            (SHEAR_EXPONENT, shear_exponent),
            (REFERENCE_HEIGHT, reference_height),
            (TAU, tau),
        ] {
            VARIABLES[var.0 as usize].declared(x)?;
        }
        let substeps = r.get_u32()?;
        if !(1..=10_000).contains(&substeps) {
            return Err(invalid("sub-steps outside [1, 10000]"));
        }
        let delay = InputDelay::from_saved(tau, initial, &r.get_f64_vec()?).map_err(invalid)?;
        let plant = DynamicPlant {
            params: DynamicParams {
                l,
                mass,
                area,
                c_l,
                e,
                g,
                rho,
                gravity,
                w,
                shear_exponent,
                reference_height,
            },
            substeps,
            state: DynamicState {
                theta,
                phi,
                theta_dot,
                phi_dot,
            },
            delay,
            time,
        };
        plant
            .check()
            .map_err(|e| CodecError::Invalid(format!("inertial plant state: {e}")))?;
        Ok(KitePlantDynamic {
            plant,
            crashed: r.get_bool()?,
        })
    }
}

fmi2_cosim::export_fmu!(KitePlantDynamic);

#[cfg(test)]
mod tests {
    use super::*;
    use fmi2_cosim::SaveState;

    #[test]
    fn the_one_declaration_is_valid_and_equals_the_committed_model_description() {
        let committed = include_str!("../../modelDescription/kite_plant_dynamic.xml");
        fmi2_cosim::xml::check_declaration(&KitePlantDynamic::INFO, committed).unwrap();
        let page = include_str!("../../docs/fmu/kite_plant_dynamic.html");
        fmi2_cosim::xml::check_documentation(&KitePlantDynamic::INFO, page).unwrap();
    }

    #[test]
    fn saved_state_reloads_equal() {
        let mut values = Values::from_start(VARIABLES);
        let mut model =
            KitePlantDynamic::initialize(&mut values, &fmi2_cosim::Context::at(0.0)).unwrap();
        for k in 0..20 {
            values.set_real(U, 0.01 * k as f64);
            model
                .do_step(
                    &mut values,
                    &fmi2_cosim::Context::default(),
                    k as f64 * 0.03,
                    0.03,
                )
                .unwrap();
        }
        let mut w = StateWriter::new();
        model.save_state(&mut w);
        let bytes = w.into_bytes();
        let mut r = StateReader::new(&bytes);
        assert_eq!(KitePlantDynamic::load_state(&mut r).unwrap(), model);
        r.finish().unwrap();
    }
}
