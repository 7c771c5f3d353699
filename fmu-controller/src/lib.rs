//! The controller FMU (`kite_controller`): the variable table and its binding to
//! [`kite_core::controller::Controller`]. Everything FMI is in `fmi2-cosim`.
//!
//! A discrete controller with sample period `Ts`: sample `k` falls at `start + k Ts`, and
//! one `fmi2DoStep` over `(t, t + h]` runs the samples inside it (`h = n Ts` runs `n`; a step
//! holding none holds the outputs) on the inputs set before the step (the measurements at
//! its start); the outputs afterwards hold the last sample's `u_k` and internals. A Gauss-Seidel master
//! that steps the controller before the plant therefore adds no sample of loop delay.

use fmi2_cosim::{
    CodecError, DefaultExperiment, Model, ModelError, ModelInfo, StateReader, StateWriter,
    StepOutcome, Values, VarDecl,
};
use kite_core::controller::{ControlSample, Controller, ControllerConfig, Measurement};
use kite_core::delay_search::WindowSample;
use kite_core::estimate::{HeadingObserver, ObserverTuning};
use kite_core::guidance::{Guidance, GuidanceParams};
use kite_core::lms::{InputHistory, TurnRateLms};
use kite_core::model::{KiteParams, KiteState};
use kite_core::path::{FigureEight, Path, PathError, PathSpec};
use kite_core::sphere::Vec3;
use kite_core::steering::LowPass;

fmi2_cosim::variables! {
    pub static VARIABLES;
    pub THETA: RealVar = VarDecl::real("theta").input().start(0.5).unit("rad")
        .describe("Measured theta (angle from the wind axis), at the start of the step");
    pub PHI: RealVar = VarDecl::real("phi").input().start(0.0).unit("rad")
        .describe("Measured phi, at the start of the step");
    pub PSI: RealVar = VarDecl::real("psi").input().start(0.0).unit("rad")
        .describe("Measured heading psi (used only with use_measured_heading)");
    pub PSI_DOT: RealVar = VarDecl::real("psi_dot").input().start(0.0).unit("rad/s")
        .describe("Measured turn rate (used only with use_measured_heading)");
    pub TS: RealVar = VarDecl::real("Ts").parameter().start(ControllerConfig::DEFAULT.ts).min(0.001).max(1.0).unit("s")
        .describe("Sample period: sample k runs at start time + k·Ts, in the communication step that holds it");
    pub TAU_HAT: RealVar = VarDecl::real("tau_hat").parameter().start(ControllerConfig::DEFAULT.tau_hat).min(0.0).max(5.0).unit("s")
        .describe("Nominal input delay: the delay search's starting guess (without the search, N_d = tau_hat / Ts samples are predicted)");
    pub L: RealVar = VarDecl::real("L").parameter().start(ControllerConfig::DEFAULT.model.l).min(1.0).max(2000.0).unit("m")
        .describe("Tether length L (Eq. 1, 15)");
    pub E: RealVar = VarDecl::real("E").parameter().start(ControllerConfig::DEFAULT.model.e).min(0.5).max(50.0)
        .unit("1").describe("Glide ratio E of the prediction model (Eq. 1a, 3)");
    pub G: RealVar = VarDecl::real("g").parameter().start(ControllerConfig::DEFAULT.model.g).min(0.001).max(100.0).unit("1/m")
        .describe("Steering gain g (Eq. 15, and the LMS start weight)");
    pub W_HAT: RealVar = VarDecl::real("w_hat").parameter().start(ControllerConfig::DEFAULT.model.w).min(0.1).max(50.0).unit("m/s")
        .describe("Fixed wind-speed estimate of the prediction (Eq. 2)");
    pub K_P: RealVar = VarDecl::real("k_p").parameter().start(ControllerConfig::DEFAULT.k_p).min(0.0).max(1000.0)
        .unit("1/rad").describe("Proportional gain K_P (Eq. 15): geodesic curvature per rad of velocity-angle error");
    pub M: RealVar = VarDecl::real("m").parameter().start(ControllerConfig::DEFAULT.guidance.m).min(0.001).max(1.0).unit("rad")
        .describe("Geodesic radius of the NLGL auxiliary circle");
    pub DELTA: RealVar = VarDecl::real("delta").parameter().start(ControllerConfig::DEFAULT.guidance.delta).min(0.001).max(6.0).unit("rad")
        .describe("NLGL search window [s_k, s_k + delta] along the path (l_d / 7 for the default path)");
    pub V_MIN: RealVar = VarDecl::real("v_min").parameter().start(ControllerConfig::DEFAULT.guidance.v_min).min(0.0).max(100.0).unit("rad/s")
        .describe("Least VTP speed along the unit-sphere path (Eq. 12)");
    pub V_MAX: RealVar = VarDecl::real("v_max").parameter().start(ControllerConfig::DEFAULT.guidance.v_max).min(0.0).max(100.0).unit("rad/s")
        .describe("Greatest VTP speed along the unit-sphere path (Eq. 12): l_d / (35 Ts) for the default path");
    pub U_MAX: RealVar = VarDecl::real("u_max").parameter().start(ControllerConfig::DEFAULT.u_max).min(0.0).max(1.0)
        .unit("1").describe("Input saturation");
    pub F_C: RealVar = VarDecl::real("f_c").parameter().start(ControllerConfig::DEFAULT.f_c).min(0.01).max(1000.0).unit("Hz")
        .describe("Cut-off of the first-order Butterworth output filter (below 1/(2 Ts))");
    pub MU: RealVar = VarDecl::real("mu").parameter().start(ControllerConfig::DEFAULT.mu).min(0.0).max(1.9)
        .unit("1").describe("Step size of the normalised LMS (Eq. 8): fraction of the error corrected per sample");
    pub L_LMS: IntegerVar = VarDecl::integer("l_lms").parameter().start_integer(ControllerConfig::DEFAULT.l_lms as i32).min(1.0).max(200.0)
        .describe("LMS filter length (look-back l_lms * Ts)");
    pub DELAY_COMPENSATION: BooleanVar = VarDecl::boolean("delay_compensation").parameter().start_boolean(ControllerConfig::DEFAULT.delay_compensation)
        .describe("Steer on the state predicted N_d samples ahead (false: on the current estimate)");
    pub USE_MEASURED_HEADING: BooleanVar = VarDecl::boolean("use_measured_heading").parameter().start_boolean(ControllerConfig::DEFAULT.use_measured_heading)
        .describe("Use the psi and psi_dot inputs instead of estimating the heading from theta and phi");
    pub PATH_FILE: StringVar = VarDecl::string(PathSpec::FILE).parameter().start_string("")
        .describe("CSV path file (header theta,phi; radians; flight order; closed; >= 20 points): absolute, or relative to the FMU's resources folder (a file shipped inside the .fmu) and else to the working directory; empty: the built-in figure-of-eight");
    pub PATH_THETA_C: RealVar = VarDecl::real(PathSpec::SHAPE[0]).parameter().start(FigureEight::DEFAULT.theta_c).min(0.01).max(1.56).unit("rad")
        .describe("Built-in figure-of-eight: centre theta");
    pub PATH_PHI_C: RealVar = VarDecl::real(PathSpec::SHAPE[1]).parameter().start(FigureEight::DEFAULT.phi_c).min(-1.5).max(1.5).unit("rad")
        .describe("Built-in figure-of-eight: centre phi");
    pub PATH_WIDTH: RealVar = VarDecl::real(PathSpec::SHAPE[2]).parameter().start(FigureEight::DEFAULT.width).min(0.01).max(1.4).unit("rad")
        .describe("Built-in figure-of-eight: geodesic width");
    pub PATH_HEIGHT: RealVar = VarDecl::real(PathSpec::SHAPE[3]).parameter().start(FigureEight::DEFAULT.height).min(0.01).max(1.4).unit("rad")
        .describe("Built-in figure-of-eight: geodesic height");
    pub LMS_WARM_START: BooleanVar = VarDecl::boolean("lms_warm_start").parameter().start_boolean(ControllerConfig::DEFAULT.lms_warm_start)
        .describe("Start the LMS weights at [g, 0, ...] (Eq. 5) instead of zeros");
    pub OBSERVER_SIGMA: RealVar = VarDecl::real("observer_sigma").parameter().start(ControllerConfig::DEFAULT.observer.sigma_measurement).min(1e-6).max(1.0).unit("rad")
        .describe("Heading observer: standard deviation of the theta and phi measurements");
    pub OBSERVER_Q_HEADING: RealVar = VarDecl::real("observer_q_heading").parameter().start(ControllerConfig::DEFAULT.observer.q_heading).min(1e-9).max(100.0)
        .unit("rad2/s").describe("Heading observer: process noise density of psi, trust in the turn-rate law");
    pub U: RealVar = VarDecl::real("u").output()
        .discrete().unit("1").initial_depends_on(&[]).describe("Steering command u_k after saturation and the low-pass filter");
    pub GAMMA: RealVar = VarDecl::real("gamma").output().unit("rad")
        .discrete().initial_depends_on(&[]).describe("Current velocity angle estimate (Eq. 3)");
    pub GAMMA_DES: RealVar = VarDecl::real("gamma_des").output().unit("rad")
        .discrete().initial_depends_on(&[]).describe("Desired velocity angle towards the VTP (Eq. 13)");
    pub GAMMA_HAT: RealVar = VarDecl::real("gamma_hat").output().unit("rad")
        .discrete().initial_depends_on(&[]).describe("Velocity angle of the predicted state (Eq. 14)");
    pub THETA_HAT: RealVar = VarDecl::real("theta_hat").output().unit("rad")
        .discrete().initial_depends_on(&["theta"]).describe("Predicted theta N_d samples ahead (the current estimate without compensation)");
    pub PHI_HAT: RealVar = VarDecl::real("phi_hat").output().unit("rad")
        .discrete().initial_depends_on(&["phi"]).describe("Predicted phi N_d samples ahead");
    pub PSI_HAT: RealVar = VarDecl::real("psi_hat").output().unit("rad")
        .discrete().initial_depends_on(&[]).describe("Predicted psi N_d samples ahead");
    pub S_VTP: RealVar = VarDecl::real("s_vtp").output().unit("rad")
        .discrete().initial_depends_on(&[]).describe("Arc length of the virtual target point, in [0, l_d)");
    pub CROSS_TRACK: RealVar = VarDecl::real("cross_track").output().unit("rad")
        .discrete().initial_depends_on(&[]).describe("Signed geodesic distance of the current estimate from the path");
    pub LMS_ERROR: RealVar = VarDecl::real("lms_error").output().unit("rad/s")
        .discrete().initial_depends_on(&[]).describe("LMS error e_k of the corrected turn rate (Eq. 7)");
    pub N_D: IntegerVar = VarDecl::integer("n_d").output()
        .initial_depends_on(&["Ts", "tau_hat", "delay_search", "online_delay_identification", "delay_min", "delay_max"]).describe("Delay in samples N_d");
    pub U_RAW: RealVar = VarDecl::real("u_raw").output()
        .discrete().unit("1").initial_depends_on(&[]).describe("Command of Eq. 15 after saturation, before the filter");
    pub SATURATED: BooleanVar = VarDecl::boolean("saturated").output()
        .initial_depends_on(&[]).describe("Eq. 15 reached u_max at this sample");
    pub THETA_EST: RealVar = VarDecl::real("theta_est").output().unit("rad")
        .discrete().initial_depends_on(&["theta"]).describe("Current estimate of theta");
    pub PHI_EST: RealVar = VarDecl::real("phi_est").output().unit("rad")
        .discrete().initial_depends_on(&["phi"]).describe("Current estimate of phi");
    pub PSI_EST: RealVar = VarDecl::real("psi_est").output().unit("rad")
        .discrete().initial_depends_on(&[]).describe("Current estimate of psi (observer, or the input with use_measured_heading)");
    pub PSI_DOT_EST: RealVar = VarDecl::real("psi_dot_est").output().unit("rad/s")
        .discrete().initial_depends_on(&[]).describe("Turn rate of the adaptive model at the current estimate");
    pub PATH_LENGTH: RealVar = VarDecl::real("path_length").output().unit("rad")
        .discrete().initial_depends_on(&["path_file", "path_theta_c", "path_phi_c", "path_width", "path_height"]).describe("Length l_d of the desired path");
    pub CURVATURE_FEEDFORWARD: BooleanVar = VarDecl::boolean("curvature_feedforward").parameter().start_boolean(ControllerConfig::DEFAULT.curvature_feedforward)
        .describe("Add u_ff = kappa_g / (L g), the path's curvature at the point nearest the predicted position (Sec. V)");
    pub ONLINE_DELAY: BooleanVar = VarDecl::boolean("online_delay_identification").parameter().start_boolean(false)
        .describe("Kept for compatibility: true turns delay_search on (the search replaced the on-line Eq. 17 fit); false leaves delay_search as it is");
    pub PREDICTION_EXTRA: IntegerVar = VarDecl::integer("prediction_extra").parameter().start_integer(ControllerConfig::DEFAULT.prediction_extra as i32).min(0.0).max(50.0)
        .describe("Samples the prediction looks beyond N_d, the commands not yet given held at the last one (0: the paper's prediction)");
    pub OBSERVER_Q_WIND: RealVar = VarDecl::real("observer_q_wind").parameter().start(ControllerConfig::DEFAULT.observer.q_wind).min(0.0).max(10.0)
        .unit("1/s").describe("Heading observer: process noise density of the wind scale c (wind = c w_hat, estimated from the speed along the path); 0 keeps w_hat fixed as the paper does");
    pub W_EST: RealVar = VarDecl::real("w_est").output().unit("m/s")
        .discrete().initial_depends_on(&["w_hat"]).describe("The wind the prediction flies: c w_hat");
    pub DELAY_SEARCH: BooleanVar = VarDecl::boolean("delay_search").parameter().start_boolean(ControllerConfig::DEFAULT.delay_search)
        .describe("Find the effective loop delay on-line (candidates delay_min..delay_max scored by how well each explains the measured positions over the last 0.45 s, at least 8 samples) and predict that far; false: N_d = tau_hat / Ts");
    pub DELAY_MIN: RealVar = VarDecl::real("delay_min").parameter().start(ControllerConfig::DEFAULT.delay_min).min(0.0).max(5.0).unit("s")
        .describe("Least delay the search considers");
    pub DELAY_MAX: RealVar = VarDecl::real("delay_max").parameter().start(ControllerConfig::DEFAULT.delay_max).min(0.0).max(5.0).unit("s")
        .describe("Greatest delay the search considers (a warning is logged when the best delay sits at either end of the range)");
    pub DELAY: RealVar = VarDecl::real("delay").output().unit("s")
        .discrete().initial_depends_on(&["Ts", "tau_hat", "delay_search", "online_delay_identification", "delay_min", "delay_max"]).describe("The delay in use: N_d Ts");
    pub DELAY_CONFIDENCE: RealVar = VarDecl::real("delay_confidence").output()
        .discrete().unit("1").initial_depends_on(&["delay_search", "online_delay_identification"]).describe("The search's posterior probability of the delay in use, 0 to 1 (1 without the search)");
    pub DELAY_BEST: RealVar = VarDecl::real("delay_best").output().unit("s")
        .discrete().initial_depends_on(&["Ts", "tau_hat", "delay_search", "online_delay_identification", "delay_min", "delay_max"]).describe("The delay the search scores best now; it becomes the delay in use when it wins by a clear margin");
}

const DOCUMENTATION: &str = r#"
<h2>Controller</h2>
<p>The delay-compensating path follower of Fagiano et al., <em>Improved Path Following for
Kites with Input Delay Compensation</em>, Section III, sampled at <code>Ts</code>:</p>
<ol>
<li><b>Heading</b>: an extended Kalman filter on (theta, phi, psi) with Eq. 1 driven by the
controller's own delayed commands estimates psi from the measured theta and phi without
differentiation lag (or, with <code>use_measured_heading</code>, the psi and psi_dot inputs).</li>
<li><b>Delay search</b> (<code>delay_search</code>, on by default): every 0.09 s each
candidate delay from <code>delay_min</code> to <code>delay_max</code> is scored by how well
it explains the measured positions of the last 0.45 s (start state and turn gain fitted);
<code>N_d</code> moves to a candidate that wins by a clear likelihood ratio. It starts at
1.5 <code>tau_hat</code> (predicting too far is the safer error), counts steering lags and
a master's extra sample as delay, and reports <code>delay</code>,
<code>delay_confidence</code> and <code>delay_best</code>; a warning is logged when the
delay settles on an end of the range. Without it, <code>N_d = tau_hat / Ts</code>.</li>
<li><b>Adaptive turn-rate law</b> (Eq. 5-8): a normalised-LMS FIR filter of length
<code>l_lms</code> over the inputs delayed by <code>N_d</code> models
<code>(psi_dot - phi_dot cos theta) / w_bar</code>, w_bar = w_hat E cos theta (Eq. 2); it
restarts at the search's gain when <code>N_d</code> changes.</li>
<li><b>Prediction</b>: Eq. 1a-1b with the adaptive turn law, integrated over the
<code>N_d</code> commands that have not acted yet, gives the state <code>N_d</code> samples ahead.</li>
<li><b>Guidance</b> (Eq. 9-13): the virtual target point where a circle of geodesic radius
<code>m</code> around the predicted position cuts the path in <code>[s_k, s_k + delta]</code>,
moving at a speed in <code>[v_min, v_max]</code>; gamma_des points along the geodesic to it.</li>
<li><b>Steering</b> (Eq. 14-16): <code>u = K_P wrap(gamma_des - gamma_hat) / (L g)</code>,
saturated at <code>u_max</code>, then a first-order Butterworth low-pass at <code>f_c</code>.</li>
</ol>
<p><b>Path file</b>: <code>path_file</code> names a CSV with the header
<code>theta,phi</code> (radians, flight order, a closed loop of at least 20 points). A
relative name is looked up first in this FMU's <code>resources/</code> folder (the
<code>fmuResourceLocation</code> the master passes), so a path file shipped inside the
<code>.fmu</code> (<code>harness package --resource kite_controller=FILE</code>, or any zip
tool) is found in every tool, whatever its working directory; else in the working
directory. Empty: the built-in figure-of-eight.</p>
<p>Velocity angles are measured from the direction of increasing theta towards decreasing
phi (Eq. 3 with the sign of Eq. 1b), so a positive <code>u</code> increases gamma. The
local basis is derived from Eq. 18 (the paper's Eq. 19 has a typo in e_theta).</p>
"#;

/// The controller FMU's model.
#[derive(Clone, Debug, PartialEq)]
pub struct KiteController {
    controller: Controller,
    /// The start time: sample `k` falls at `start_time + k·Ts` (`controller.k` of them ran).
    start_time: f64,
    /// The delay in use, at an end of the searched range, was warned about (once each
    /// time it gets there).
    edge_warned: bool,
    /// A step too long for the delay search to score was warned about.
    long_step_warned: bool,
    /// Measurements outside the model's domain were warned about (once until a usable
    /// one comes again).
    ignored_warned: bool,
}

fn config(values: &Values) -> ControllerConfig {
    ControllerConfig {
        ts: values.real(TS),
        tau_hat: values.real(TAU_HAT),
        model: KiteParams {
            l: values.real(L),
            e: values.real(E),
            g: values.real(G),
            w: values.real(W_HAT),
        },
        k_p: values.real(K_P),
        guidance: GuidanceParams {
            m: values.real(M),
            delta: values.real(DELTA),
            v_min: values.real(V_MIN),
            v_max: values.real(V_MAX),
            ts: values.real(TS),
        },
        u_max: values.real(U_MAX),
        f_c: values.real(F_C),
        mu: values.real(MU),
        l_lms: values.integer(L_LMS).max(1) as usize,
        lms_warm_start: values.boolean(LMS_WARM_START),
        delay_compensation: values.boolean(DELAY_COMPENSATION),
        curvature_feedforward: values.boolean(CURVATURE_FEEDFORWARD),
        delay_search: values.boolean(DELAY_SEARCH) || values.boolean(ONLINE_DELAY),
        delay_min: values.real(DELAY_MIN),
        delay_max: values.real(DELAY_MAX),
        delay_tuning: Default::default(),
        prediction_extra: values.integer(PREDICTION_EXTRA).max(0) as usize,
        use_measured_heading: values.boolean(USE_MEASURED_HEADING),
        observer: ObserverTuning {
            sigma_measurement: values.real(OBSERVER_SIGMA),
            q_heading: values.real(OBSERVER_Q_HEADING),
            q_wind: values.real(OBSERVER_Q_WIND),
            ..ObserverTuning::default()
        },
    }
}

fn path(values: &Values, context: &fmi2_cosim::Context) -> Result<Path, ModelError> {
    let spec = PathSpec {
        file: values.string(PATH_FILE),
        shape: FigureEight {
            theta_c: values.real(PATH_THETA_C),
            phi_c: values.real(PATH_PHI_C),
            width: values.real(PATH_WIDTH),
            height: values.real(PATH_HEIGHT),
        },
    };
    let what = if spec.file.is_empty() {
        "built-in path".to_string()
    } else {
        format!("path_file \"{}\"", spec.file)
    };
    // A relative path file is looked up in the FMU's resources folder first (one shipped
    // inside the .fmu), then in the working directory.
    spec.build(|file| context.read_text(file, kite_core::path::MAX_FILE_BYTES))
        .map_err(|e| match e {
            PathError::File(why) => ModelError(format!("{what}: {why}")),
            e => ModelError(format!("{what}: {e}")),
        })
}

fn write_outputs(values: &mut Values, c: &ControlSample) {
    values.set_real(U, c.u);
    values.set_real(GAMMA, c.gamma);
    values.set_real(GAMMA_DES, c.gamma_des);
    values.set_real(GAMMA_HAT, c.gamma_hat);
    values.set_real(THETA_HAT, c.theta_hat);
    values.set_real(PHI_HAT, c.phi_hat);
    values.set_real(PSI_HAT, c.psi_hat);
    values.set_real(S_VTP, c.s_vtp);
    values.set_real(CROSS_TRACK, c.cross_track);
    values.set_real(LMS_ERROR, c.lms_error);
    values.set_integer(N_D, c.n_d as i32);
    values.set_real(U_RAW, c.u_raw);
    values.set_boolean(SATURATED, c.saturated);
    values.set_real(THETA_EST, c.theta_est);
    values.set_real(PHI_EST, c.phi_est);
    values.set_real(PSI_EST, c.psi_est);
    values.set_real(PSI_DOT_EST, c.psi_dot_est);
    values.set_real(W_EST, c.w_est);
    values.set_real(DELAY, c.delay);
    values.set_real(DELAY_CONFIDENCE, c.delay_confidence);
    values.set_real(DELAY_BEST, c.delay_best);
}

impl Model for KiteController {
    const STATE: Option<fmi2_cosim::StateOps<Self>> = Some(fmi2_cosim::StateOps::OF);
    const INFO: ModelInfo = ModelInfo {
        model_identifier: "kite_controller",
        model_name: "kite_controller",
        description: "Kite path-following controller with input-delay compensation: LMS turn-rate law, prediction, NLGL guidance on the sphere, proportional steering",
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
        let controller = Controller::new(config(values), path(values, context)?)
            .map_err(|e| ModelError(e.to_string()))?;
        let delay = controller.n_d as f64 * controller.config.ts;
        let idle = ControlSample {
            theta_est: values.real(THETA),
            phi_est: values.real(PHI),
            theta_hat: values.real(THETA),
            phi_hat: values.real(PHI),
            n_d: controller.n_d,
            w_est: values.real(W_HAT),
            delay,
            delay_best: delay,
            delay_confidence: controller.search.as_ref().map_or(1.0, |s| s.confidence()),
            ..ControlSample::default()
        };
        write_outputs(values, &idle);
        values.set_real(PATH_LENGTH, controller.path.length());
        Ok(KiteController {
            controller,
            start_time: context.start_time,
            edge_warned: false,
            long_step_warned: false,
            ignored_warned: false,
        })
    }

    fn do_step(
        &mut self,
        values: &mut Values,
        context: &fmi2_cosim::Context,
        time: f64,
        step: f64,
    ) -> Result<StepOutcome, ModelError> {
        // The samples k·Ts that fall in (time, time + step]; none: the outputs hold.
        let ts = self.controller.config.ts;
        let due = kite_core::sampling::samples_due(self.start_time, ts, time + step);
        let samples = due.saturating_sub(self.controller.k);
        if samples == 0 {
            return Ok(StepOutcome::Complete);
        }
        // The observer runs its model through every sample of a step: bound the work.
        let most = kite_core::controller::MAX_STEP_SAMPLES;
        if samples > most as u64 {
            return Err(ModelError(format!(
                "communicationStepSize = {step} s holds {samples} samples of Ts = {ts} s: more \
                 than {most} samples, the most one step runs (at most {} s per step)",
                most as f64 * ts
            )));
        }
        let samples = samples as usize;
        let measurement = Measurement {
            theta: values.real(THETA),
            phi: values.real(PHI),
            psi: values.real(PSI),
            psi_dot: values.real(PSI_DOT),
        };
        let n_d_before = self.controller.n_d;
        let sample = self.controller.step_held(&measurement, samples);
        if sample.n_d != n_d_before && sample.is_finite() {
            // An event (logEvents): what the search decided, when.
            context.log(
                fmi2_cosim::ffi::Status::Ok,
                &format!(
                    "t = {:.3} s: the delay in use is now {:.3} s (N_d {n_d_before} -> {}), \
                     confidence {:.2}",
                    time + step,
                    sample.delay,
                    sample.n_d,
                    sample.delay_confidence
                ),
            );
        }
        if !sample.is_finite() {
            return Err(ModelError(format!(
                "the controller's state became non-finite at the measurement theta = {}, \
                 phi = {}, psi = {}, psi_dot = {}",
                measurement.theta, measurement.phi, measurement.psi, measurement.psi_dot
            )));
        }
        write_outputs(values, &sample);
        let mut warnings = Vec::new();
        if !sample.measurement_ignored {
            self.ignored_warned = false;
        } else if !self.ignored_warned {
            self.ignored_warned = true;
            let edge = std::f64::consts::FRAC_PI_2 - kite_core::controller::DOMAIN_MARGIN;
            warnings.push(format!(
                "the measurement theta = {}, phi = {} rad lies outside the model's domain \
                 ({} <= theta <= {edge:.4}, |phi| <= {edge:.4}) or is not finite: it is \
                 ignored ({}) until a usable one comes",
                measurement.theta,
                measurement.phi,
                kite_core::controller::DOMAIN_MARGIN,
                if self.controller.fixes >= kite_core::controller::WARM_UP_SAMPLES {
                    "the estimate is predicted through it"
                } else {
                    "steering neutral, no estimate yet"
                }
            ));
        }
        if let Some(search) = &self.controller.search {
            if !search.can_score_steps_of(samples) && !self.long_step_warned {
                self.long_step_warned = true;
                warnings.push(format!(
                    "communication steps of {step} s leave the delay search too few \
                     measurements in its {:.3} s window to score the delays: it keeps {:.3} s \
                     (steps of at most {:.3} s let it work)",
                    search.window as f64 * ts,
                    sample.delay,
                    (search.window / kite_core::delay_search::PARAMETERS) as f64 * ts
                ));
            }
            // Once each time the delay in use gets to an end of the range and is found there.
            if !search.in_use_is_edge() {
                self.edge_warned = false;
            } else if sample.delay_at_edge && !self.edge_warned {
                self.edge_warned = true;
                let c = &self.controller.config;
                warnings.push(format!(
                    "the delay search settled on {:.3} s, an end of the range it searches \
                     (delay_min = {} s to delay_max = {} s): the loop's delay may lie outside it",
                    sample.delay, c.delay_min, c.delay_max
                ));
            }
        }
        Ok(if warnings.is_empty() {
            StepOutcome::Complete
        } else {
            StepOutcome::Warning(warnings.join("; "))
        })
    }
}

impl fmi2_cosim::SaveState for KiteController {
    const STATE_VERSION: u32 = 5;

    fn save_state(&self, w: &mut StateWriter) {
        let c = &self.controller;
        let cfg = &c.config;
        for x in [
            cfg.ts,
            cfg.tau_hat,
            cfg.model.l,
            cfg.model.e,
            cfg.model.g,
            cfg.model.w,
            cfg.k_p,
            cfg.guidance.m,
            cfg.guidance.delta,
            cfg.guidance.v_min,
            cfg.guidance.v_max,
            cfg.u_max,
            cfg.f_c,
            cfg.mu,
            cfg.observer.sigma_measurement,
            cfg.observer.q_position,
            cfg.observer.q_heading,
            cfg.observer.q_wind,
            cfg.delay_min,
            cfg.delay_max,
        ] {
            w.put_f64(x);
        }
        w.put_u64(cfg.l_lms as u64);
        w.put_u64(cfg.prediction_extra as u64);
        for b in [
            cfg.lms_warm_start,
            cfg.delay_compensation,
            cfg.use_measured_heading,
            cfg.curvature_feedforward,
            cfg.delay_search,
        ] {
            w.put_bool(b);
        }
        let points: Vec<f64> = c
            .path
            .samples()
            .iter()
            .flat_map(|p| [p.x, p.y, p.z])
            .collect();
        w.put_f64_slice(&points);
        w.put_f64(c.path.length());
        w.put_bool(c.guidance.s.is_some());
        w.put_f64(c.guidance.s.unwrap_or(0.0));
        w.put_f64_slice(&c.lms.weights);
        w.put_f64_slice(&c.history.as_vec());
        let (x, y) = c.filter.state();
        w.put_f64(x);
        w.put_f64(y);
        w.put_bool(c.observer.is_some());
        if let Some(o) = &c.observer {
            for x in [o.state.theta, o.state.phi, o.state.psi, o.wind_scale] {
                w.put_f64(x);
            }
            w.put_f64_slice(o.covariance.as_slice());
        }
        w.put_bool(c.previous.is_some());
        let p = c.previous.unwrap_or(Measurement {
            theta: 0.0,
            phi: 0.0,
            psi: 0.0,
            psi_dot: 0.0,
        });
        for x in [p.theta, p.phi, p.psi, p.psi_dot] {
            w.put_f64(x);
        }
        w.put_u64(c.k);
        w.put_u64(c.fixes);
        w.put_u64(c.samples_since_previous as u64);
        w.put_u64(c.n_d as u64);
        w.put_u64(c.lms_paused_until);
        w.put_f64(self.start_time);
        w.put_bool(self.edge_warned);
        w.put_bool(self.long_step_warned);
        w.put_bool(self.ignored_warned);
        w.put_bool(c.search.is_some());
        if let Some(s) = &c.search {
            w.put_f64_slice(&s.scores);
            w.put_f64_slice(&s.gains);
            w.put_f64(s.noise_variance);
            w.put_u64(s.in_use as u64);
            w.put_u64(s.since as u64);
            w.put_u64(s.evaluations);
            w.put_u64(s.switches);
            w.put_u64(s.samples.len() as u64);
            for sample in &s.samples {
                w.put_f64_slice(sample.state.as_slice());
                w.put_f64_slice(sample.covariance.as_slice());
                w.put_bool(sample.measured.is_some());
                let (theta, phi) = sample.measured.unwrap_or_default();
                w.put_f64(theta);
                w.put_f64(phi);
                w.put_f64(sample.turn);
            }
        }
    }

    fn load_state(r: &mut StateReader) -> Result<Self, CodecError> {
        let invalid = |what: &str| CodecError::Invalid(what.to_string());
        let mut f = || r.get_finite();
        let numbers: Vec<f64> = (0..20).map(|_| f()).collect::<Result<_, _>>()?;
        let [ts, tau_hat, l, e, g, w_hat, k_p, m, delta, v_min, v_max, u_max, f_c, mu, sigma, q_position, q_heading, q_wind, delay_min, delay_max] =
            numbers[..]
        else {
            return Err(invalid("controller parameters"));
        };
        // The model's copies of its parameters, as the table declares them (q_position
        // is no parameter: the observer's fixed tuning).
        let declared = |var: fmi2_cosim::RealVar, x: f64| VARIABLES[var.0 as usize].declared(x);
        for (var, x) in [
            (TS, ts),
            (TAU_HAT, tau_hat),
            (L, l),
            (E, e),
            (G, g),
            (W_HAT, w_hat),
            (K_P, k_p),
            (M, m),
            (DELTA, delta),
            (V_MIN, v_min),
            (V_MAX, v_max),
            (U_MAX, u_max),
            (F_C, f_c),
            (MU, mu),
            (OBSERVER_SIGMA, sigma),
            (OBSERVER_Q_HEADING, q_heading),
            (OBSERVER_Q_WIND, q_wind),
            (DELAY_MIN, delay_min),
            (DELAY_MAX, delay_max),
        ] {
            declared(var, x)?;
        }
        if q_position != ObserverTuning::default().q_position {
            return Err(invalid("the observer's position noise"));
        }
        let count = |var: fmi2_cosim::IntegerVar, n: u64| {
            let decl = &VARIABLES[var.0 as usize];
            decl.declared(n as f64)?;
            usize::try_from(n).map_err(|_| invalid(decl.name))
        };
        let l_lms = count(L_LMS, r.get_u64()?)?;
        let prediction_extra = count(PREDICTION_EXTRA, r.get_u64()?)?;
        let (
            lms_warm_start,
            delay_compensation,
            use_measured_heading,
            curvature_feedforward,
            delay_search,
        ) = (
            r.get_bool()?,
            r.get_bool()?,
            r.get_bool()?,
            r.get_bool()?,
            r.get_bool()?,
        );
        let config = ControllerConfig {
            ts,
            tau_hat,
            model: KiteParams { l, e, g, w: w_hat },
            k_p,
            guidance: GuidanceParams {
                m,
                delta,
                v_min,
                v_max,
                ts,
            },
            u_max,
            f_c,
            mu,
            l_lms,
            lms_warm_start,
            delay_compensation,
            curvature_feedforward,
            delay_search,
            delay_min,
            delay_max,
            delay_tuning: Default::default(),
            prediction_extra,
            use_measured_heading,
            observer: ObserverTuning {
                sigma_measurement: sigma,
                q_position,
                q_heading,
                q_wind,
            },
        };
        let coordinates = r.get_f64_vec()?;
        let points: Vec<Vec3> = coordinates
            .chunks_exact(3)
            .map(|c| Vec3::new(c[0], c[1], c[2]))
            .collect();
        let length = r.get_finite()?;
        let path = Path::from_samples(points, length).ok_or_else(|| invalid("path"))?;
        let mut controller = Controller::new(config, path).map_err(|e| CodecError::Invalid(e.0))?;
        let has_vtp = r.get_bool()?;
        let s = r.get_finite()?;
        controller.guidance = Guidance {
            s: has_vtp.then_some(s),
        };
        let weights = r.get_f64_vec()?;
        if weights.len() != l_lms || weights.iter().any(|w| !w.is_finite()) {
            return Err(invalid("LMS weights"));
        }
        controller.lms = TurnRateLms::new(weights, mu);
        let history = r.get_f64_vec()?;
        if history.len() != controller.history.capacity() || history.iter().any(|u| !u.is_finite())
        {
            return Err(invalid("input history"));
        }
        controller.history = InputHistory::from_vec(history);
        let filter_state = (r.get_finite()?, r.get_finite()?);
        controller.filter = LowPass::new(f_c, ts, 0.0).ok_or_else(|| invalid("filter"))?;
        controller.filter.set_state(filter_state);
        controller.observer = if r.get_bool()? {
            let state = KiteState {
                theta: r.get_finite()?,
                phi: r.get_finite()?,
                psi: r.get_finite()?,
            };
            let wind_scale = r.get_finite()?;
            let covariance = r.get_f64_vec()?;
            if covariance.len() != 16
                || covariance.iter().any(|x| !x.is_finite())
                || !(0.2..=5.0).contains(&wind_scale)
            {
                return Err(invalid("observer covariance"));
            }
            let mut observer = HeadingObserver::new(controller.config.observer, 0.0, 0.0, 0.0, 1.0);
            observer.state = state;
            observer.wind_scale = wind_scale;
            observer.covariance.copy_from_slice(&covariance);
            Some(observer)
        } else {
            None
        };
        let has_previous = r.get_bool()?;
        let previous = Measurement {
            theta: r.get_finite()?,
            phi: r.get_finite()?,
            psi: r.get_finite()?,
            psi_dot: r.get_finite()?,
        };
        controller.previous = has_previous.then_some(previous);
        controller.k = r.get_u64()?;
        controller.fixes = r.get_u64()?;
        controller.samples_since_previous = usize::try_from(r.get_u64()?)
            .map_err(|_| invalid("samples since the previous measurement"))?;
        let n_d = usize::try_from(r.get_u64()?).map_err(|_| invalid("N_d"))?;
        controller.lms_paused_until = r.get_u64()?;
        let start_time = r.get_finite()?;
        let edge_warned = r.get_bool()?;
        let long_step_warned = r.get_bool()?;
        let ignored_warned = r.get_bool()?;
        let has_search = r.get_bool()?;
        if has_search != controller.search.is_some() {
            return Err(invalid("delay search"));
        }
        if let Some(search) = controller.search.as_mut() {
            search.scores = r.get_f64_vec()?;
            search.gains = r.get_f64_vec()?;
            search.noise_variance = r.get_finite()?;
            search.in_use = usize::try_from(r.get_u64()?).map_err(|_| invalid("N_d"))?;
            // Any count: it is only compared with the samples between evaluations.
            search.since = usize::try_from(r.get_u64()?).unwrap_or(usize::MAX);
            search.evaluations = r.get_u64()?;
            search.switches = r.get_u64()?;
            let count = r.get_u64()?;
            if count > (search.window + 1) as u64 {
                return Err(invalid("delay search window"));
            }
            search.samples.clear();
            for _ in 0..count {
                let state = r.get_f64_vec()?;
                let covariance = r.get_f64_vec()?;
                let measured = r.get_bool()?;
                let (theta, phi) = (r.get_finite()?, r.get_finite()?);
                let turn = r.get_finite()?;
                let sample = WindowSample::from_slices(
                    &state,
                    &covariance,
                    measured.then_some((theta, phi)),
                    turn,
                )
                .ok_or_else(|| invalid("delay search sample"))?;
                search.samples.push_back(sample);
            }
            search.check().map_err(invalid)?;
            if search.in_use != n_d {
                return Err(invalid("N_d is not the delay search's delay in use"));
            }
        } else if n_d != kite_core::predict::delay_samples(tau_hat, ts) {
            return Err(invalid("N_d is not tau_hat / Ts"));
        }
        controller.n_d = n_d;
        Ok(KiteController {
            controller,
            start_time,
            edge_warned,
            long_step_warned,
            ignored_warned,
        })
    }
}

fmi2_cosim::export_fmu!(KiteController);

#[cfg(test)]
mod tests {
    use super::*;
    use fmi2_cosim::SaveState;

    #[test]
    fn the_one_declaration_is_valid_and_equals_the_committed_model_description() {
        let committed = include_str!("../../modelDescription/kite_controller.xml");
        fmi2_cosim::xml::check_declaration(&KiteController::INFO, committed).unwrap();
        let page = include_str!("../../docs/fmu/kite_controller.html");
        fmi2_cosim::xml::check_documentation(&KiteController::INFO, page).unwrap();
    }

    #[test]
    fn the_fmus_start_values_are_the_libraries_defaults() {
        assert_eq!(
            config(&Values::from_start(VARIABLES)),
            ControllerConfig::default()
        );
    }

    /// The controller flying kite_core's plant through the model's FMI binding.
    #[derive(Clone)]
    struct Flight {
        model: KiteController,
        values: Values,
        plant: kite_core::plant::Plant,
        time: f64,
        /// Gaussian noise on the measured angles: its generator and deviation \[rad\].
        noise: (kite_core::random::Stream, f64),
    }

    impl Flight {
        /// A flight from the built-in eight's engaged start with a plant of delay `tau`
        /// and the controller's start values changed by `set`.
        fn new(tau: f64, set: impl FnOnce(&mut Values)) -> Self {
            Self::lagged(tau, 0.0, set)
        }

        /// [`Flight::new`] with a first-order steering lag of `lag` \[s\] after the delay.
        fn lagged(tau: f64, lag: f64, set: impl FnOnce(&mut Values)) -> Self {
            let path = Path::figure_eight(&FigureEight::default()).unwrap();
            let p = ControllerConfig::default().model;
            let start = path.engaged_state(0.0, p.e);
            let mut values = Values::from_start(VARIABLES);
            set(&mut values);
            let model =
                KiteController::initialize(&mut values, &fmi2_cosim::Context::at(0.0)).unwrap();
            let disturbances = kite_core::plant::Disturbances {
                steering: kite_core::plant::SteeringParams {
                    lag,
                    ..Default::default()
                },
                ..kite_core::plant::Disturbances::none(p.w)
            };
            let plant = kite_core::plant::Plant::with_disturbances(
                p,
                tau,
                10,
                start,
                0.0,
                0.0,
                &disturbances,
            );
            Flight {
                model,
                values,
                plant,
                time: 0.0,
                noise: (kite_core::random::Stream::new(3, 0), 0.0),
            }
        }

        /// Flies `seconds` in steps of `samples` samples; returns the step outcomes.
        fn fly(&mut self, samples: usize, seconds: f64) -> Vec<StepOutcome> {
            let h = samples as f64 * 0.03;
            let mut outcomes = Vec::new();
            for _ in 0..(seconds / h).round() as usize {
                let s = self.plant.state;
                let (noise, sigma) = &mut self.noise;
                self.values
                    .set_real(THETA, s.theta + *sigma * noise.normal());
                self.values.set_real(PHI, s.phi + *sigma * noise.normal());
                let o = self.plant.outputs();
                self.values.set_real(PSI, o.psi);
                self.values.set_real(PSI_DOT, o.psi_dot);
                let outcome = self
                    .model
                    .do_step(
                        &mut self.values,
                        &fmi2_cosim::Context::default(),
                        self.time,
                        h,
                    )
                    .unwrap();
                outcomes.push(outcome);
                let advance = self.plant.advance(self.time, h, self.values.real(U));
                assert_eq!(
                    advance,
                    kite_core::plant::Advance::Flying,
                    "t = {}",
                    self.time
                );
                self.time += h;
            }
            outcomes
        }
    }

    fn warnings(outcomes: &[StepOutcome]) -> Vec<&String> {
        outcomes
            .iter()
            .filter_map(|o| match o {
                StepOutcome::Warning(m) => Some(m),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn a_delay_at_the_end_of_the_searched_range_is_warned_about_once() {
        // The plant's 0.09 s lies below delay_min = 0.15 s: the search settles on 0.15 s
        // (a kite predicted too far flies on for a while).
        let mut flight = Flight::new(0.09, |v| v.set_real(DELAY_MIN, 0.15));
        let outcomes = flight.fly(1, 3.0);
        let warned = warnings(&outcomes);
        assert_eq!(warned.len(), 1, "{warned:?}");
        assert!(warned[0].contains("delay_min = 0.15 s"), "{}", warned[0]);
        assert_eq!(flight.values.real(DELAY), 0.15);
        // A 0.12 s steering lag after 0.18 s puts the effective delay at the range's end
        // (0.27 s) and near its neighbour: with 0.2 deg of sensor noise the confidence
        // wavers about 0.9, and the warning still comes once (re-armed only when the
        // delay in use leaves the end).
        let mut flight = Flight::lagged(0.18, 0.12, |v| v.set_real(DELAY_MAX, 0.27));
        flight.noise.1 = 0.2f64.to_radians();
        let (mut warned, mut crossings, mut confident) = (0, 0, false);
        for _ in 0..2000 {
            warned += warnings(&flight.fly(1, 0.03)).len();
            let now = flight.values.real(DELAY_CONFIDENCE) > 0.9;
            crossings += usize::from(now && !confident);
            confident = now;
        }
        assert!(
            crossings > 2,
            "the confidence crossed 0.9 {crossings} times"
        );
        assert_eq!(warned, 1);
        assert!((flight.values.real(DELAY) - 0.27).abs() < 1e-12);
        // It starts at the end and stays there: tau_hat = 0.2 s starts the search at
        // 0.3 s = delay_max, the plant's 0.36 s lies beyond.
        let mut flight = Flight::new(0.36, |v| {
            v.set_real(TAU_HAT, 0.2);
            v.set_real(DELAY_MAX, 0.3);
        });
        let warned = warnings(&flight.fly(1, 3.0)).len();
        assert_eq!(warned, 1);
        assert!((flight.values.real(DELAY) - 0.3).abs() < 1e-12);
        // Within the range: no warning.
        let mut flight = Flight::new(0.27, |_| {});
        let outcomes = flight.fly(1, 20.0);
        assert!(outcomes.iter().all(|o| *o == StepOutcome::Complete));
        assert!((flight.values.real(DELAY) - 0.27).abs() < 1e-12);
    }

    #[test]
    fn steps_too_long_for_the_search_to_score_are_warned_about_once() {
        // 0.15 s steps leave 3 measurements in a 0.45 s window, fewer than the 5 it fits.
        let mut flight = Flight::new(0.18, |_| {});
        let outcomes = flight.fly(5, 0.3);
        let warned = warnings(&outcomes);
        assert_eq!(warned.len(), 1, "{warned:?}");
        assert!(
            warned[0].contains("0.450 s window") && warned[0].contains("steps of at most 0.090 s"),
            "{}",
            warned[0]
        );
        // 0.09 s steps are scored.
        let mut flight = Flight::new(0.18, |_| {});
        assert!(warnings(&flight.fly(3, 3.0)).is_empty());
        assert!(flight.model.controller.search.as_ref().unwrap().evaluations > 10);
    }

    #[test]
    fn a_restored_state_continues_bit_for_bit() {
        // Steps of 1, 2 and 3 samples, long enough for the search to switch (0.27 s to the
        // plant's 0.36 s), then one of 17, which records more samples than the window
        // holds between two evaluations.
        let mut flight = Flight::new(0.36, |_| {});
        for samples in [1, 2, 3] {
            flight.fly(samples, 1.5);
        }
        flight.fly(17, 0.51);
        let search = flight.model.controller.search.as_ref().unwrap();
        assert!(search.switches > 0 && search.since > search.window);
        let mut w = StateWriter::new();
        flight.model.save_state(&mut w);
        let bytes = w.into_bytes();
        let mut r = StateReader::new(&bytes);
        let mut restored = flight.clone();
        restored.model = KiteController::load_state(&mut r).unwrap();
        r.finish().unwrap();
        assert_eq!(restored.model, flight.model);
        flight.fly(1, 3.0);
        restored.fly(1, 3.0);
        assert_eq!(restored.model, flight.model);
        assert_eq!(restored.values, flight.values);
        assert_eq!(flight.model.controller.n_d, 12);
    }

    /// A measurement the model cannot use (θ = 0, on the wind axis: Eq. 1b divides by
    /// sin θ; the kite parked downwind with its encoders zeroed) is ignored with one
    /// warning: before the first usable fixes the command is neutral, afterwards the
    /// estimate is predicted through it. Never NaN outputs.
    #[test]
    fn measurements_outside_the_domain_are_ignored_with_a_warning() {
        for measured_heading in [false, true] {
            // Parked on the wind axis from the start.
            let mut flight = Flight::new(0.18, |v| {
                v.set_boolean(USE_MEASURED_HEADING, measured_heading)
            });
            let mut outcomes = Vec::new();
            for k in 0..10 {
                flight.values.set_real(THETA, 0.0);
                let t = k as f64 * 0.03;
                outcomes.push(
                    flight
                        .model
                        .do_step(&mut flight.values, &fmi2_cosim::Context::default(), t, 0.03)
                        .unwrap(),
                );
                assert_eq!(flight.values.real(U), 0.0);
                assert!(flight.values.real(THETA_EST).is_finite());
            }
            assert_eq!(warnings(&outcomes).len(), 1, "{outcomes:?}");
            assert!(
                warnings(&outcomes)[0].contains("steering neutral"),
                "{outcomes:?}"
            );
            // In flight, one bad sample among good ones.
            let mut flight = Flight::new(0.18, |v| {
                v.set_boolean(USE_MEASURED_HEADING, measured_heading)
            });
            flight.fly(1, 1.0);
            flight.values.set_real(THETA, 0.0);
            let t = flight.time;
            let outcome = flight
                .model
                .do_step(&mut flight.values, &fmi2_cosim::Context::default(), t, 0.03)
                .unwrap();
            assert!(
                matches!(&outcome, StepOutcome::Warning(m) if m.contains("predicted through it")),
                "{outcome:?}"
            );
            assert!(flight.values.real(U).is_finite() && flight.values.real(U) != 0.0);
            flight.time += 0.03;
            flight.plant.advance(t, 0.03, flight.values.real(U));
            flight.fly(1, 2.0);
        }
    }

    /// The last guard: a step whose numbers come out non-finite (here from a restored
    /// state with an LMS weight of 1e308, finite but absurd) is an error, never NaN
    /// outputs with an OK status.
    #[test]
    fn a_step_that_would_give_non_finite_outputs_is_an_error() {
        let mut flight = Flight::new(0.18, |_| {});
        flight.fly(1, 1.0);
        flight.model.controller.lms.weights[0] = 1e308;
        let t = flight.time;
        let error = (0..5)
            .map(|k| {
                flight.model.do_step(
                    &mut flight.values,
                    &fmi2_cosim::Context::default(),
                    t + 0.03 * k as f64,
                    0.03,
                )
            })
            .find_map(Result::err)
            .expect("an error");
        assert!(error.0.contains("non-finite"), "{error}");
    }

    /// A well-formed state whose delay search breaks an invariant (as a crafted or
    /// corrupted one with its checksum recomputed may) is refused on load.
    #[test]
    fn a_state_with_an_absurd_delay_search_is_refused() {
        let mut flight = Flight::new(0.36, |_| {});
        flight.fly(1, 1.5);
        type Edit = fn(&mut kite_core::delay_search::DelaySearch);
        let edits: [(&str, Edit); 5] = [
            ("gains", |s| s.gains[0] = 1e300),
            ("gains", |s| s.gains[3] = -1.0),
            ("residual variance", |s| s.noise_variance = 1e300),
            ("scores", |s| s.scores[2] = -5.0),
            ("candidate", |s| s.in_use = 25),
        ];
        for (what, edit) in edits {
            let mut model = flight.model.clone();
            edit(model.controller.search.as_mut().unwrap());
            model.controller.n_d = model.controller.search.as_ref().unwrap().in_use;
            let mut w = StateWriter::new();
            model.save_state(&mut w);
            let bytes = w.into_bytes();
            let err = KiteController::load_state(&mut StateReader::new(&bytes)).unwrap_err();
            assert!(err.to_string().contains(what), "{what}: {err}");
        }
    }

    /// Steps of Ts/3 with the inputs held: every third step holds a sample and gives the
    /// outputs a step of Ts gives at that sample, bit for bit; the steps between hold them.
    #[test]
    fn steps_shorter_than_ts_run_the_samples_that_fall_in_them() {
        let mut flight = Flight::new(0.18, |_| {});
        flight.fly(1, 3.0);
        let (mut by_ts, mut by_thirds) = (flight.model.clone(), flight.model.clone());
        let (mut values_ts, mut values_thirds) = (flight.values.clone(), flight.values.clone());
        let t0 = flight.time;
        for k in 0..50 {
            let t = t0 + 0.03 * k as f64;
            by_ts
                .do_step(&mut values_ts, &fmi2_cosim::Context::default(), t, 0.03)
                .unwrap();
            for third in 0..3 {
                let before = values_thirds.clone();
                let t = t + 0.01 * third as f64;
                by_thirds
                    .do_step(&mut values_thirds, &fmi2_cosim::Context::default(), t, 0.01)
                    .unwrap();
                if third < 2 {
                    assert_eq!(values_thirds, before, "no sample in ({t}, {}]", t + 0.01);
                }
            }
            assert_eq!(values_thirds, values_ts, "sample {k}");
        }
    }

    /// A step of 1.5 Ts runs the one or two samples inside it; a last short step without a
    /// sample is fine; u changes only in steps that hold a sample.
    #[test]
    fn steps_that_are_not_multiples_of_ts_run_the_samples_inside() {
        let mut flight = Flight::new(0.18, |_| {});
        flight.fly(1, 3.0);
        let t0 = flight.time;
        let (k0, mut expected) = (flight.model.controller.k, 0);
        let mut t = t0;
        // From 3 s: samples at 3.03 | 3.06 3.09 | 3.12 | 3.15 3.18 | none in (3.18, 3.19].
        for (step, samples) in [(0.045, 1), (0.045, 2), (0.045, 1), (0.045, 2), (0.01, 0)] {
            let u = flight.values.real(U);
            flight
                .model
                .do_step(&mut flight.values, &fmi2_cosim::Context::default(), t, step)
                .unwrap();
            t += step;
            expected += samples;
            assert_eq!(
                flight.model.controller.k - k0,
                expected,
                "after the step to {t}"
            );
            if samples == 0 {
                assert_eq!(flight.values.real(U), u, "u held");
            }
        }
    }
}
