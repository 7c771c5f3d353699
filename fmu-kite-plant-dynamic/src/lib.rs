//! The inertial kite FMU (`kite_plant_dynamic`): the variable table and its binding to
//! [`kite_core::dynamic::DynamicPlant`]. Its inputs and outputs are the kinematic plant's,
//! so the same system files fly it.

use fmi2_cosim::{DefaultExperiment, Model, ModelError, ModelInfo, StepOutcome, Values, VarDecl};
use kite_core::dynamic::{DynamicParams, DynamicPlant};
use kite_core::model::{domain_exit, KiteState};
use kite_core::plant::{Advance, PlantOutputs};
use std::f64::consts::PI;

fmi2_cosim::variables! {
    pub static VARIABLES;
    bind parameters: Setup = Setup::DEFAULT;
    bind outputs: PlantOutputs;
    pub U: RealVar = VarDecl::real("u").input().start(0.0).min(-1.0).max(1.0)
        .unit("1").describe("Steering input; rolls the lift vector tau later");
    pub L: RealVar = VarDecl::real("L").parameter().min(1.0).max(2000.0).unit("m")
        .describe("Tether length") => parameter params.l;
    pub MASS: RealVar = VarDecl::real("mass").parameter().min(0.01).max(10000.0)
        .unit("kg").describe("Kite mass") => parameter params.mass;
    pub AREA: RealVar = VarDecl::real("area").parameter().min(0.01).max(10000.0)
        .unit("m2").describe("Projected kite area") => parameter params.area;
    pub C_L: RealVar = VarDecl::real("c_l").parameter().min(0.01).max(3.0)
        .unit("1").describe("Lift coefficient") => parameter params.c_l;
    pub E: RealVar = VarDecl::real("E").parameter().min(0.5).max(50.0)
        .unit("1").describe("Lift-to-drag ratio") => parameter params.e;
    pub G: RealVar = VarDecl::real("g").parameter().min(0.001).max(100.0).unit("1/m")
        .describe("Steering gain: the roll gives the path a curvature g u") => parameter params.g;
    pub RHO: RealVar = VarDecl::real("rho").parameter().min(0.1).max(2.0)
        .unit("kg/m3").describe("Air density") => parameter params.rho;
    pub GRAVITY: RealVar = VarDecl::real("gravity").parameter().min(0.0).max(30.0)
        .unit("m/s2").describe("Gravitational acceleration (0: none)") => parameter params.gravity;
    pub W: RealVar = VarDecl::real("w").parameter().min(0.0).max(50.0).unit("m/s")
        .describe("Wind speed at the reference height, along e_x") => parameter params.w;
    pub SHEAR_EXPONENT: RealVar = VarDecl::real("shear_exponent").parameter().min(0.0).max(1.0)
        .unit("1").describe("Exponent of the power-law wind profile w (z / z_ref)^alpha (0: uniform)") => parameter params.shear_exponent;
    pub REFERENCE_HEIGHT: RealVar = VarDecl::real("reference_height").parameter().min(0.1).max(1000.0).unit("m")
        .describe("Reference height z_ref of the wind profile") => parameter params.reference_height;
    pub TAU: RealVar = VarDecl::real("tau").parameter().min(0.0).max(5.0).unit("s")
        .describe("Input delay tau") => parameter tau;
    pub THETA0: RealVar = VarDecl::real("theta0").parameter().min(0.01).max(1.56).unit("rad")
        .describe("Initial theta") => parameter start.theta;
    pub PHI0: RealVar = VarDecl::real("phi0").parameter().min(-1.5).max(1.5).unit("rad")
        .describe("Initial phi") => parameter start.phi;
    pub PSI0: RealVar = VarDecl::real("psi0").parameter().min(-PI).max(PI).unit("rad")
        .describe("Initial velocity angle (the kite starts at the kinematic speed w E cos theta0)") => parameter start.psi;
    pub SUBSTEPS: IntegerVar = VarDecl::integer("substeps").parameter().min(1.0).max(10000.0)
        .describe("RK4 sub-steps per communication step") => parameter substeps;
    pub THETA: RealVar = VarDecl::real("theta").output().unit("rad").initial_depends_on(&["theta0"]).describe("Angle from the wind axis e_x (Eq. 18)") => output theta;
    pub PHI: RealVar = VarDecl::real("phi").output().unit("rad").initial_depends_on(&["phi0"]).describe("Angle of the tether's yz-projection from the vertical (Eq. 18)") => output phi;
    pub PSI: RealVar = VarDecl::real("psi").output().unit("rad").initial_depends_on(&["L", "E", "w", "shear_exponent", "reference_height", "theta0", "phi0", "psi0"]).describe("Heading of the nose: into the tangential apparent wind") => output psi;
    pub PSI_DOT: RealVar = VarDecl::real("psi_dot").output().unit("rad/s").initial_depends_on(&["u", "L", "mass", "area", "c_l", "E", "g", "rho", "gravity", "w", "shear_exponent", "reference_height", "theta0", "phi0", "psi0"]).describe("Rate of the heading") => output psi_dot;
    pub GAMMA: RealVar = VarDecl::real("gamma").output().unit("rad").initial_depends_on(&["E", "w", "theta0", "phi0", "psi0"]).describe("Velocity angle, from +theta towards -phi (Eq. 3's convention)") => output gamma;
    pub X: RealVar = VarDecl::real("x").output().unit("m").initial_depends_on(&["L", "theta0"]).describe("Position along e_x (downwind)");
    pub Y: RealVar = VarDecl::real("y").output().unit("m").initial_depends_on(&["L", "theta0", "phi0"]).describe("Position along e_y");
    pub Z: RealVar = VarDecl::real("z").output().unit("m").initial_depends_on(&["L", "theta0", "phi0"]).describe("Height");
    pub SPEED: RealVar = VarDecl::real("speed").output().unit("m/s").initial_depends_on(&["L", "E", "w", "theta0", "phi0", "psi0"]).describe("Kite speed") => output speed;
    pub CRASHED: BooleanVar = VarDecl::boolean("crashed").output().initial_depends_on(&[]).describe("True once the kite touched the ground or left the domain");
    pub U_DELAYED: RealVar = VarDecl::real("u_delayed").output().unit("1").initial_depends_on(&["u"]).describe("The delayed input that acts from this communication point on") => output u_delayed;
    pub THETA_M: RealVar = VarDecl::real("theta_m").output().unit("rad").initial_depends_on(&["theta0"]).describe("Measured theta (exact)") => output theta_m;
    pub PHI_M: RealVar = VarDecl::real("phi_m").output().unit("rad").initial_depends_on(&["phi0"]).describe("Measured phi (exact)") => output phi_m;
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

/// What the inertial plant is built from: the fields its parameters bind to.
#[derive(Clone, Debug, PartialEq)]
pub struct Setup {
    pub params: DynamicParams,
    /// The input delay τ \[s\].
    pub tau: f64,
    /// The start position and heading.
    pub start: KiteState,
    /// RK4 sub-steps per communication step.
    pub substeps: u32,
}

impl Setup {
    /// The parameters' start values: a 3 m² kite of 1 kg on 25 m, at θ = 0.4 rad.
    pub const DEFAULT: Setup = Setup {
        params: DynamicParams {
            l: 25.0,
            mass: 1.0,
            area: 3.0,
            c_l: 0.8,
            e: 5.0,
            g: 1.2,
            rho: 1.225,
            gravity: 9.81,
            w: 7.0,
            shear_exponent: 0.0,
            reference_height: 10.0,
        },
        tau: 0.18,
        start: KiteState {
            theta: 0.4,
            phi: 0.0,
            psi: 0.0,
        },
        substeps: 20,
    };

    /// The setup the parameter values in `values` give.
    fn of(values: &Values) -> Setup {
        let mut setup = Setup::DEFAULT;
        read_parameters(values, &mut setup);
        setup
    }
}

/// The inertial plant FMU's model.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct KitePlantDynamic {
    plant: DynamicPlant,
    crashed: bool,
}

impl KitePlantDynamic {
    fn write_outputs(&self, values: &mut Values) {
        let o = self.plant.outputs();
        write_outputs(values, &o);
        values.set_real(X, o.xyz[0]);
        values.set_real(Y, o.xyz[1]);
        values.set_real(Z, o.xyz[2]);
        values.set_boolean(CRASHED, self.crashed);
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
        let setup = Setup::of(values);
        if let Some(exit) = domain_exit(&setup.start) {
            return Err(ModelError(format!(
                "the initial position {}",
                exit.describe()
            )));
        }
        if setup.substeps == 0 {
            return Err(ModelError::new("substeps must be positive"));
        }
        let plant = DynamicPlant::new(
            setup.params,
            setup.tau,
            setup.substeps,
            &setup.start,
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
    const STATE_VERSION: u32 = 2;

    fn check_restored(&self, clock: &fmi2_cosim::Clock) -> Result<(), String> {
        // The plant is where the instance's clock is (a crashed one stopped before it and
        // steps no more): its wind and delay buffer are then the ones of that time.
        if !self.crashed && !clock.is_at(self.plant.time) {
            let (t, now) = (self.plant.time, clock.time);
            return Err(format!(
                "the plant's time {t} s is not the instance's {now} s"
            ));
        }
        // The parameters the plant holds, each within its declared range (the start
        // state is spent: any value is its).
        let p = &self.plant;
        let setup = Setup {
            params: p.params,
            tau: p.delay.tau(),
            substeps: p.substeps,
            ..Setup::DEFAULT
        };
        check_parameters(&setup, Setup::of)?;
        p.check().map_err(|e| format!("inertial plant state: {e}"))
    }
}

fmi2_cosim::export_fmu!(KitePlantDynamic);

#[cfg(test)]
mod tests {
    use super::*;

    const STATE: fmi2_cosim::StateOps<KitePlantDynamic> = fmi2_cosim::StateOps::OF;

    /// The clock of an instance that stepped `model` from 0 s.
    fn clock_of(model: &KitePlantDynamic) -> fmi2_cosim::Clock {
        fmi2_cosim::Clock {
            time: model.plant.time,
            start_time: 0.0,
        }
    }
    use fmi2_cosim::{StateReader, StateWriter};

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
        (STATE.save)(&model, &mut w).unwrap();
        let bytes = w.into_bytes();
        let mut r = StateReader::new(&bytes);
        assert_eq!((STATE.load)(&mut r, &clock_of(&model)).unwrap(), model);
        r.finish().unwrap();
    }

    /// Fails when the saved layout changes (a field added, removed, renamed, reordered or
    /// retyped in the model or in kite-core): bump `STATE_VERSION` so that states of the
    /// older layout are refused, then pin the new fingerprint here.
    #[test]
    fn the_saved_layout_is_the_one_of_its_state_version() {
        use fmi2_cosim::SaveState;
        let mut values = Values::from_start(VARIABLES);
        let model =
            KitePlantDynamic::initialize(&mut values, &fmi2_cosim::Context::at(0.0)).unwrap();
        let fingerprint = fmi2_cosim::state::layout_fingerprint(&model);
        assert_eq!(
            (
                KitePlantDynamic::STATE_VERSION,
                format!("{fingerprint:#018x}")
            ),
            (2, "0x4d9040e9edc145f1".to_string())
        );
    }

    #[test]
    fn every_parameter_and_output_is_bound_but_the_position_and_the_crash_flag() {
        assert_eq!(unbound(), ["x", "y", "z", "crashed"]);
    }
}
