//! The kite plant FMU (`kite_plant`): the variable table and its binding to
//! [`kite_core::plant::Plant`]. Everything FMI is in `fmi2-cosim`.

use fmi2_cosim::{
    CodecError, DefaultExperiment, Model, ModelError, ModelInfo, StateReader, StateWriter,
    StepOutcome, Values, VarDecl,
};
use kite_core::delay::InputDelay;
use kite_core::model::{domain_exit, KiteParams, KiteState};
use kite_core::plant::{Advance, Disturbances, Plant, SteeringParams};
use kite_core::random::Stream;
use kite_core::sensor::{SensorParams, Sensors};
use kite_core::wind::{Wind, WindParams};
use std::f64::consts::PI;

fmi2_cosim::variables! {
    pub static VARIABLES;
    pub U: RealVar = VarDecl::real("u").input().start(0.0).min(-1.0).max(1.0)
        .unit("1").describe("Steering input (difference of the steering lines' lengths, normalised); acts tau later");
    pub L: RealVar = VarDecl::real("L").parameter().start(KiteParams::PAPER.l).min(1.0).max(2000.0).unit("m")
        .describe("Tether length L (Eq. 1)");
    pub E: RealVar = VarDecl::real("E").parameter().start(KiteParams::PAPER.e).min(0.5).max(50.0)
        .unit("1").describe("Glide ratio E (Eq. 1a, 2)");
    pub G: RealVar = VarDecl::real("g").parameter().start(KiteParams::PAPER.g).min(0.001).max(100.0).unit("1/m")
        .describe("Steering gain g (Eq. 1c): turn rate = airspeed * g * u");
    pub W: RealVar = VarDecl::real("w").parameter().start(KiteParams::PAPER.w).min(0.0).max(50.0).unit("m/s")
        .describe("Wind speed w along e_x (Eq. 2)");
    pub TAU: RealVar = VarDecl::real("tau").parameter().start(0.18).min(0.0).max(5.0).unit("s")
        .describe("Input delay tau (Eq. 1c)");
    pub THETA0: RealVar = VarDecl::real("theta0").parameter().start(0.4).min(0.01).max(1.56).unit("rad")
        .describe("Initial theta: angle from the wind axis e_x");
    pub PHI0: RealVar = VarDecl::real("phi0").parameter().start(0.0).min(-1.5).max(1.5).unit("rad")
        .describe("Initial phi: angle of the tether's yz-projection from the vertical e_z");
    pub PSI0: RealVar = VarDecl::real("psi0").parameter().start(0.0).min(-PI).max(PI).unit("rad")
        .describe("Initial heading psi (0: flying towards increasing theta)");
    pub SUBSTEPS: IntegerVar = VarDecl::integer("substeps").parameter().start_integer(10).min(1.0).max(10000.0)
        .describe("RK4 sub-steps per communication step (more where the delay switches inside a step)");
    pub THETA: RealVar = VarDecl::real("theta").output().unit("rad")
        .initial_depends_on(&["theta0"]).describe("Angle from the wind axis e_x (Eq. 18)");
    pub PHI: RealVar = VarDecl::real("phi").output().unit("rad")
        .initial_depends_on(&["phi0"]).describe("Angle of the tether's yz-projection from the vertical (Eq. 18)");
    pub PSI: RealVar = VarDecl::real("psi").output().unit("rad")
        .initial_depends_on(&["psi0"]).describe("Heading psi, wrapped to (-pi, pi]");
    pub PSI_DOT: RealVar = VarDecl::real("psi_dot").output().unit("rad/s")
        .initial_depends_on(&["u", "L", "E", "g", "theta0", "psi0", "w", "seed", "turbulence_intensity", "steering_offset", "steering_asymmetry", "steering_saturation", "gain_airspeed_exponent"]).describe("Turn rate, Eq. 1c with the delayed input that acts from this communication point on (for tau = 0: the input of the step just finished; outputs change only in fmi2DoStep)");
    pub GAMMA: RealVar = VarDecl::real("gamma").output().unit("rad")
        .initial_depends_on(&["E", "theta0", "psi0"]).describe("Velocity angle, Eq. 3 as atan2(sin psi, cos psi - tan theta / E): from +theta towards -phi");
    pub X: RealVar = VarDecl::real("x").output().unit("m")
        .initial_depends_on(&["L", "theta0"]).describe("Position along e_x (downwind), Eq. 18 times L");
    pub Y: RealVar = VarDecl::real("y").output().unit("m")
        .initial_depends_on(&["L", "theta0", "phi0"]).describe("Position along e_y, Eq. 18 times L");
    pub Z: RealVar = VarDecl::real("z").output().unit("m")
        .initial_depends_on(&["L", "theta0", "phi0"]).describe("Height along e_z (up), Eq. 18 times L");
    pub SPEED: RealVar = VarDecl::real("speed").output().unit("m/s")
        .initial_depends_on(&["L", "E", "theta0", "psi0", "w", "seed", "turbulence_intensity"]).describe("Kite speed over the sphere");
    pub CRASHED: BooleanVar = VarDecl::boolean("crashed").output()
        .initial_depends_on(&[]).describe("True once the kite touched the ground (z <= 0) or left the model's domain");
    pub U_DELAYED: RealVar = VarDecl::real("u_delayed").output()
        .unit("1").initial_depends_on(&["u"]).describe("The delayed input u(t - tau) that acts from this communication point on (for tau = 0: the input of the step just finished)");
    pub SEED: IntegerVar = VarDecl::integer("seed").parameter().start_integer(1).min(0.0).max(2147483647.0)
        .describe("Seed of every random process (turbulence, gusts, sensor noise): the same seed gives the same run");
    pub TURBULENCE_INTENSITY: RealVar = VarDecl::real("turbulence_intensity").parameter().start(0.0).min(0.0).max(1.0)
        .unit("1").describe("Standard deviation of the wind speed relative to w (Ornstein-Uhlenbeck turbulence; 0.1 = 10 %)");
    pub TURBULENCE_TIME_CONSTANT: RealVar = VarDecl::real("turbulence_time_constant").parameter().start(2.0).min(0.01).max(1000.0).unit("s")
        .describe("Correlation time of the turbulence");
    pub GUST_AMPLITUDE: RealVar = VarDecl::real("gust_amplitude").parameter().start(0.0).min(0.0).max(2.0)
        .unit("1").describe("Amplitude of 1-cos gusts relative to w (0: no gusts)");
    pub GUST_INTERVAL: RealVar = VarDecl::real("gust_interval").parameter().start(10.0).min(0.1).max(10000.0).unit("s")
        .describe("Mean time between gusts (Poisson)");
    pub GUST_DURATION: RealVar = VarDecl::real("gust_duration").parameter().start(2.0).min(0.01).max(100.0).unit("s")
        .describe("Length of a gust");
    pub WIND_DIRECTION_RATE: RealVar = VarDecl::real("wind_direction_rate").parameter().start(0.0).min(-1.0).max(1.0).unit("rad/s")
        .describe("Rate at which the wind direction turns about e_z (the wind window rotates)");
    pub NOISE_STD: RealVar = VarDecl::real("noise_std").parameter().start(0.0).min(0.0).max(0.5).unit("rad")
        .describe("Standard deviation of the Gaussian noise on theta_m and phi_m");
    pub NOISE_BIAS_THETA: RealVar = VarDecl::real("noise_bias_theta").parameter().start(0.0).min(-0.5).max(0.5).unit("rad")
        .describe("Constant bias of theta_m");
    pub NOISE_BIAS_PHI: RealVar = VarDecl::real("noise_bias_phi").parameter().start(0.0).min(-0.5).max(0.5).unit("rad")
        .describe("Constant bias of phi_m");
    pub ENCODER_RESOLUTION: RealVar = VarDecl::real("encoder_resolution").parameter().start(0.0).min(0.0).max(0.1).unit("rad")
        .describe("Quantisation step of theta_m and phi_m (0: none)");
    pub MEASUREMENT_LATENCY: RealVar = VarDecl::real("measurement_latency").parameter().start(0.0).min(0.0).max(1.0).unit("s")
        .describe("Age of theta_m and phi_m: the true angles this long ago");
    pub STEERING_LAG: RealVar = VarDecl::real("steering_lag").parameter().start(0.0).min(0.0).max(5.0).unit("s")
        .describe("Time constant of the first-order lag from u(t - tau) to the effective steering (membrane inertia)");
    pub STEERING_OFFSET: RealVar = VarDecl::real("steering_offset").parameter().start(0.0).min(-1.0).max(1.0)
        .unit("1").describe("Offset added to the effective steering (trim error)");
    pub STEERING_ASYMMETRY: RealVar = VarDecl::real("steering_asymmetry").parameter().start(0.0).min(-0.9).max(0.9)
        .unit("1").describe("Positive steering acts (1 + a) times, negative (1 - a) times");
    pub STEERING_SATURATION: RealVar = VarDecl::real("steering_saturation").parameter().start(0.0).min(0.0).max(10.0)
        .unit("1").describe("Saturation s of the turn-rate law, s tanh(x / s) (0: linear)");
    pub GAIN_AIRSPEED_EXPONENT: RealVar = VarDecl::real("gain_airspeed_exponent").parameter().start(0.0).min(-3.0).max(3.0)
        .unit("1").describe("The turn-rate gain is g (w_bar / (w E))^n: 0 keeps g constant");
    pub THETA_M: RealVar = VarDecl::real("theta_m").output().unit("rad")
        .initial_depends_on(&["theta0", "seed", "noise_std", "noise_bias_theta", "encoder_resolution"]).describe("Measured theta: delayed by the latency, biased, noisy, quantised");
    pub PHI_M: RealVar = VarDecl::real("phi_m").output().unit("rad")
        .initial_depends_on(&["phi0", "seed", "noise_std", "noise_bias_phi", "encoder_resolution"]).describe("Measured phi: delayed by the latency, biased, noisy, quantised");
    pub U_EFFECTIVE: RealVar = VarDecl::real("u_effective").output()
        .unit("1").initial_depends_on(&["u", "steering_offset", "steering_asymmetry", "steering_saturation"]).describe("The effective steering after lag, asymmetry, offset and saturation");
    pub WIND_SPEED: RealVar = VarDecl::real("wind_speed").output().unit("m/s")
        .initial_depends_on(&["w", "seed", "turbulence_intensity"]).describe("The wind speed now (with turbulence and gusts)");
    pub WIND_DIRECTION: RealVar = VarDecl::real("wind_direction").output().unit("rad")
        .initial_depends_on(&[]).describe("The wind direction now, from e_x about e_z");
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
at most <code>h / substeps</code> and 0.01 s per sub-step; a step needing more than
1 000 000 sub-steps (longer than 10 000 s) is refused. When the kite touches the ground or reaches
<code>theta = pi/2</code>, the crash time is located by bisection, the step returns
<code>fmi2Discard</code>, <code>crashed</code> becomes true and
<code>fmi2GetBooleanStatus(fmi2Terminated)</code> reports true.</p>
<h2>The realistic plant</h2>
<p>All off by default, reproducible from <code>seed</code> (a counter-based SplitMix64
generator, one stream per process, saved with the FMU state):</p>
<ul>
<li><b>Wind</b>: the speed is <code>w (1 + x + gust)</code>, with <code>x</code> an
Ornstein-Uhlenbeck process of standard deviation <code>turbulence_intensity</code> and
correlation time <code>turbulence_time_constant</code>, and "1 - cos" gusts of
<code>gust_amplitude</code> and <code>gust_duration</code> at Poisson times of mean
interval <code>gust_interval</code>; the direction turns at
<code>wind_direction_rate</code> about e_z (the state is integrated in the wind frame and
reported in the ground frame).</li>
<li><b>Steering</b>: <code>psi_dot = w_bar g (w_bar / (w E))^n S(A(delta) + offset) + phi_dot
cos theta</code>, where delta follows u(t - tau) through a first-order lag
<code>steering_lag</code>, A scales positive steering by (1 + a) and negative by (1 - a)
(<code>steering_asymmetry</code>), S(x) = s tanh(x / s) (<code>steering_saturation</code>)
and n = <code>gain_airspeed_exponent</code>.</li>
<li><b>Sensors</b>: <code>theta_m</code>, <code>phi_m</code> are the true angles
<code>measurement_latency</code> ago, plus a bias and Gaussian noise of
<code>noise_std</code>, quantised to <code>encoder_resolution</code>.</li>
</ul>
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
        values.set_real(THETA_M, o.theta_m);
        values.set_real(PHI_M, o.phi_m);
        values.set_real(U_EFFECTIVE, o.u_effective);
        values.set_real(WIND_SPEED, o.wind_speed);
        values.set_real(WIND_DIRECTION, o.wind_direction);
        values.set_boolean(CRASHED, self.crashed);
    }
}

impl Model for KitePlant {
    const STATE: Option<fmi2_cosim::StateOps<Self>> = Some(fmi2_cosim::StateOps::OF);
    const INFO: ModelInfo = ModelInfo {
        model_identifier: "kite_plant",
        model_name: "kite_plant",
        description: "Kinematic three-state kite (Eq. 1-3) on a tether of fixed length, with steering input delay, and optional turbulence, gusts, turning wind, sensor errors and steering dynamics",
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
        let disturbances = Disturbances {
            seed: u64::from(values.integer(SEED).unsigned_abs()),
            wind: WindParams {
                w: params.w,
                turbulence_intensity: values.real(TURBULENCE_INTENSITY),
                turbulence_time_constant: values.real(TURBULENCE_TIME_CONSTANT),
                gust_amplitude: values.real(GUST_AMPLITUDE),
                gust_interval: values.real(GUST_INTERVAL),
                gust_duration: values.real(GUST_DURATION),
                direction_rate: values.real(WIND_DIRECTION_RATE),
            },
            steering: SteeringParams {
                lag: values.real(STEERING_LAG),
                offset: values.real(STEERING_OFFSET),
                asymmetry: values.real(STEERING_ASYMMETRY),
                saturation: values.real(STEERING_SATURATION),
                airspeed_exponent: values.real(GAIN_AIRSPEED_EXPONENT),
            },
            sensors: SensorParams {
                noise_std: values.real(NOISE_STD),
                bias_theta: values.real(NOISE_BIAS_THETA),
                bias_phi: values.real(NOISE_BIAS_PHI),
                resolution: values.real(ENCODER_RESOLUTION),
                latency: values.real(MEASUREMENT_LATENCY),
            },
        };
        let u0 = values.real(U);
        let plant = Plant::with_disturbances(
            params,
            values.real(TAU),
            substeps,
            state,
            context.start_time,
            u0,
            &disturbances,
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
        _context: &fmi2_cosim::Context,
        time: f64,
        step: f64,
    ) -> Result<StepOutcome, ModelError> {
        if self.crashed {
            return Err(ModelError::new(
                "the kite has crashed; reset the FMU to fly again",
            ));
        }
        if step > Plant::max_step() {
            return Err(ModelError(format!(
                "a step of {step:e} s is longer than the longest step, {} s ({} RK4 sub-steps \
                 of at most {} s): split it",
                Plant::max_step(),
                kite_core::plant::MAX_SUBSTEPS_PER_STEP,
                kite_core::plant::MAX_SUBSTEP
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

impl fmi2_cosim::SaveState for KitePlant {
    const STATE_VERSION: u32 = 2;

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
        let held = p.delay.held_flat();
        w.put_f64_slice(&held);
        w.put_bool(self.crashed);
        let st = &p.steering;
        let wp = &p.wind.params;
        let sp = &p.sensors.params;
        w.put_f64_slice(&[
            st.lag,
            st.offset,
            st.asymmetry,
            st.saturation,
            st.airspeed_exponent,
            wp.turbulence_intensity,
            wp.turbulence_time_constant,
            wp.gust_amplitude,
            wp.gust_interval,
            wp.gust_duration,
            wp.direction_rate,
            sp.noise_std,
            sp.bias_theta,
            sp.bias_phi,
            sp.resolution,
            sp.latency,
            p.delta,
            p.wind.turbulence,
            p.wind.gust_start,
            p.direction,
            p.measured.0,
            p.measured.1,
        ]);
        for stream in [
            p.wind.turbulence_stream,
            p.wind.gust_stream,
            p.sensors.streams[0],
            p.sensors.streams[1],
        ] {
            let (key, counter) = stream.parts();
            w.put_u64(key);
            w.put_u64(counter);
        }
        let history: Vec<f64> = p
            .sensors
            .history
            .iter()
            .flat_map(|(t, a, b)| [*t, *a, *b])
            .collect();
        w.put_f64_slice(&history);
    }

    fn load_state(r: &mut StateReader) -> Result<Self, CodecError> {
        let invalid = |what: &str| CodecError::Invalid(what.to_string());
        // The model's copies of its parameters, as the table declares them.
        let declared = |var: fmi2_cosim::RealVar, x: f64| VARIABLES[var.0 as usize].declared(x);
        let params = KiteParams {
            l: declared(L, r.get_f64()?)?,
            e: declared(E, r.get_f64()?)?,
            g: declared(G, r.get_f64()?)?,
            w: declared(W, r.get_f64()?)?,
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
        let tau = declared(TAU, r.get_f64()?)?;
        let initial = r.get_finite()?;
        let delay = InputDelay::from_saved(tau, initial, &r.get_f64_vec()?).map_err(invalid)?;
        let crashed = r.get_bool()?;
        let numbers = r.get_f64_vec()?;
        let [lag, offset, asymmetry, saturation, airspeed_exponent, turbulence_intensity, turbulence_time_constant, gust_amplitude, gust_interval, gust_duration, direction_rate, noise_std, bias_theta, bias_phi, resolution, latency, delta, turbulence, gust_start, direction, theta_m, phi_m] =
            numbers[..]
        else {
            return Err(invalid("disturbance state"));
        };
        for (var, x) in [
            (STEERING_LAG, lag),
            (STEERING_OFFSET, offset),
            (STEERING_ASYMMETRY, asymmetry),
            (STEERING_SATURATION, saturation),
            (GAIN_AIRSPEED_EXPONENT, airspeed_exponent),
            (TURBULENCE_INTENSITY, turbulence_intensity),
            (TURBULENCE_TIME_CONSTANT, turbulence_time_constant),
            (GUST_AMPLITUDE, gust_amplitude),
            (GUST_INTERVAL, gust_interval),
            (GUST_DURATION, gust_duration),
            (WIND_DIRECTION_RATE, direction_rate),
            (NOISE_STD, noise_std),
            (NOISE_BIAS_THETA, bias_theta),
            (NOISE_BIAS_PHI, bias_phi),
            (ENCODER_RESOLUTION, resolution),
            (MEASUREMENT_LATENCY, latency),
        ] {
            declared(var, x)?;
        }
        let mut stream =
            || -> Result<Stream, CodecError> { Ok(Stream::from_parts(r.get_u64()?, r.get_u64()?)) };
        let streams = [stream()?, stream()?, stream()?, stream()?];
        let history = r.get_f64_vec()?;
        if history.len() % 3 != 0 || history.iter().any(|x| !x.is_finite()) {
            return Err(invalid("sensor history"));
        }
        let wind = Wind {
            params: WindParams {
                w: params.w,
                turbulence_intensity,
                turbulence_time_constant,
                gust_amplitude,
                gust_interval,
                gust_duration,
                direction_rate,
            },
            turbulence,
            gust_start,
            turbulence_stream: streams[0],
            gust_stream: streams[1],
        };
        let sensors = Sensors {
            params: SensorParams {
                noise_std,
                bias_theta,
                bias_phi,
                resolution,
                latency,
            },
            streams: [streams[2], streams[3]],
            history: history
                .chunks_exact(3)
                .map(|c| (c[0], c[1], c[2]))
                .collect(),
        };
        let plant = Plant {
            params,
            substeps,
            state,
            delay,
            time,
            steering: SteeringParams {
                lag,
                offset,
                asymmetry,
                saturation,
                airspeed_exponent,
            },
            delta,
            wind,
            direction,
            sensors,
            measured: (theta_m, phi_m),
        };
        plant
            .check()
            .map_err(|e| CodecError::Invalid(format!("plant state: {e}")))?;
        Ok(KitePlant { plant, crashed })
    }
}

fmi2_cosim::export_fmu!(KitePlant);

#[cfg(test)]
mod tests {
    use super::*;
    use fmi2_cosim::SaveState;

    #[test]
    fn the_one_declaration_is_valid_and_equals_the_committed_model_description() {
        let committed = include_str!("../../modelDescription/kite_plant.xml");
        fmi2_cosim::xml::check_declaration(&KitePlant::INFO, committed).unwrap();
        let page = include_str!("../../docs/fmu/kite_plant.html");
        fmi2_cosim::xml::check_documentation(&KitePlant::INFO, page).unwrap();
    }

    #[test]
    fn a_disturbed_state_reloads_equal_and_continues_alike() {
        let mut values = Values::from_start(VARIABLES);
        for (var, x) in [
            (TURBULENCE_INTENSITY, 0.1),
            (GUST_AMPLITUDE, 0.2),
            (WIND_DIRECTION_RATE, 0.01),
            (NOISE_STD, 0.003),
            (ENCODER_RESOLUTION, 0.001),
            (MEASUREMENT_LATENCY, 0.05),
            (STEERING_LAG, 0.1),
            (STEERING_ASYMMETRY, 0.1),
            (STEERING_SATURATION, 0.5),
            (GAIN_AIRSPEED_EXPONENT, 1.0),
        ] {
            values.set_real(var, x);
        }
        values.set_integer(SEED, 77);
        let mut model = KitePlant::initialize(&mut values, &fmi2_cosim::Context::at(0.0)).unwrap();
        for k in 0..40 {
            values.set_real(U, 0.01 * (k as f64 * 0.3).sin());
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
        let mut restored = KitePlant::load_state(&mut StateReader::new(&bytes)).unwrap();
        assert_eq!(restored, model);
        let mut other = values.clone();
        for k in 40..80 {
            values.set_real(U, 0.01 * (k as f64 * 0.3).sin());
            other.set_real(U, 0.01 * (k as f64 * 0.3).sin());
            model
                .do_step(
                    &mut values,
                    &fmi2_cosim::Context::default(),
                    k as f64 * 0.03,
                    0.03,
                )
                .unwrap();
            restored
                .do_step(
                    &mut other,
                    &fmi2_cosim::Context::default(),
                    k as f64 * 0.03,
                    0.03,
                )
                .unwrap();
        }
        assert_eq!(values, other);
        assert_ne!(
            values.real(THETA_M),
            values.real(THETA),
            "the sensors are noisy"
        );
    }

    #[test]
    fn saved_state_reloads_equal() {
        let mut values = Values::from_start(VARIABLES);
        let mut model = KitePlant::initialize(&mut values, &fmi2_cosim::Context::at(0.0)).unwrap();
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
        assert_eq!(KitePlant::load_state(&mut r).unwrap(), model);
        r.finish().unwrap();
    }
}
