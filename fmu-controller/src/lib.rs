//! The controller FMU (`kite_controller`): the variable table and its binding to
//! [`kite_core::controller::Controller`]. Everything FMI is in `fmi2-cosim`.
//!
//! A discrete controller with sample period `Ts`: sample `k` falls at `start + k Ts`, and
//! one `fmi2DoStep` over `(t, t + h]` runs the samples inside it (`h = n Ts` runs `n`; a step
//! holding none holds the outputs) on the inputs set before the step (the measurements at
//! its start); the outputs afterwards hold the last sample's `u_k` and internals. A Gauss-Seidel master
//! that steps the controller before the plant therefore adds no sample of loop delay.

use fmi2_cosim::{DefaultExperiment, Model, ModelError, ModelInfo, StepOutcome, Values, VarDecl};
use kite_core::controller::{ControlSample, Controller, ControllerConfig, Measurement};
use kite_core::path::{FigureEight, Path, PathError, PathSpec};
use std::sync::Mutex;

fmi2_cosim::variables! {
    pub static VARIABLES;
    bind parameters: Setup = Setup::DEFAULT;
    bind outputs: ControlSample;
    pub THETA: RealVar = VarDecl::real("theta").input().start(0.5).unit("rad")
        .describe("Measured theta (angle from the wind axis), at the start of the step");
    pub PHI: RealVar = VarDecl::real("phi").input().start(0.0).unit("rad")
        .describe("Measured phi, at the start of the step");
    pub PSI: RealVar = VarDecl::real("psi").input().start(0.0).unit("rad")
        .describe("Measured heading psi (used only with use_measured_heading)");
    pub PSI_DOT: RealVar = VarDecl::real("psi_dot").input().start(0.0).unit("rad/s")
        .describe("Measured turn rate (used only with use_measured_heading)");
    pub TS: RealVar = VarDecl::real("Ts").parameter().min(0.001).max(1.0).unit("s")
        .describe("Sample period: sample k runs at start time + k·Ts, in the communication step that holds it") => parameter config.ts;
    pub TAU_HAT: RealVar = VarDecl::real("tau_hat").parameter().min(0.0).max(5.0).unit("s")
        .describe("Nominal input delay: the delay search's starting guess (without the search, N_d = tau_hat / Ts samples are predicted)") => parameter config.tau_hat;
    pub L: RealVar = VarDecl::real("L").parameter().min(1.0).max(2000.0).unit("m")
        .describe("Tether length L (Eq. 1, 15)") => parameter config.model.l;
    pub E: RealVar = VarDecl::real("E").parameter().min(0.5).max(50.0)
        .unit("1").describe("Glide ratio E of the prediction model (Eq. 1a, 3)") => parameter config.model.e;
    pub G: RealVar = VarDecl::real("g").parameter().min(0.001).max(100.0).unit("1/m")
        .describe("Steering gain g (Eq. 15, and the LMS start weight)") => parameter config.model.g;
    pub W_HAT: RealVar = VarDecl::real("w_hat").parameter().min(0.1).max(50.0).unit("m/s")
        .describe("Fixed wind-speed estimate of the prediction (Eq. 2)") => parameter config.model.w;
    pub K_P: RealVar = VarDecl::real("k_p").parameter().min(0.0).max(1000.0)
        .unit("1/rad").describe("Proportional gain K_P (Eq. 15): geodesic curvature per rad of velocity-angle error") => parameter config.k_p;
    pub M: RealVar = VarDecl::real("m").parameter().min(0.001).max(1.0).unit("rad")
        .describe("Geodesic radius of the NLGL auxiliary circle") => parameter config.guidance.m;
    pub DELTA: RealVar = VarDecl::real("delta").parameter().min(0.001).max(6.0).unit("rad")
        .describe("NLGL search window [s_k, s_k + delta] along the path (l_d / 7 for the default path)") => parameter config.guidance.delta;
    pub V_MIN: RealVar = VarDecl::real("v_min").parameter().min(0.0).max(100.0).unit("rad/s")
        .describe("Least VTP speed along the unit-sphere path (Eq. 12)") => parameter config.guidance.v_min;
    pub V_MAX: RealVar = VarDecl::real("v_max").parameter().min(0.0).max(100.0).unit("rad/s")
        .describe("Greatest VTP speed along the unit-sphere path (Eq. 12): l_d / (35 Ts) for the default path") => parameter config.guidance.v_max;
    pub U_MAX: RealVar = VarDecl::real("u_max").parameter().min(0.0).max(1.0)
        .unit("1").describe("Input saturation") => parameter config.u_max;
    pub F_C: RealVar = VarDecl::real("f_c").parameter().min(0.01).max(1000.0).unit("Hz")
        .describe("Cut-off of the first-order Butterworth output filter (below 1/(2 Ts))") => parameter config.f_c;
    pub MU: RealVar = VarDecl::real("mu").parameter().min(0.0).max(1.9)
        .unit("1").describe("Step size of the normalised LMS (Eq. 8): fraction of the error corrected per sample") => parameter config.mu;
    pub L_LMS: IntegerVar = VarDecl::integer("l_lms").parameter().min(1.0).max(200.0)
        .describe("LMS filter length (look-back l_lms * Ts)") => parameter config.l_lms;
    pub DELAY_COMPENSATION: BooleanVar = VarDecl::boolean("delay_compensation").parameter()
        .describe("Steer on the state predicted N_d samples ahead (false: on the current estimate)") => parameter config.delay_compensation;
    pub USE_MEASURED_HEADING: BooleanVar = VarDecl::boolean("use_measured_heading").parameter()
        .describe("Use the psi and psi_dot inputs instead of estimating the heading from theta and phi") => parameter config.use_measured_heading;
    pub PATH_FILE: StringVar = VarDecl::string(PathSpec::FILE).parameter().start_string("")
        .describe("CSV path file (header theta,phi; radians; flight order; closed; >= 20 points): absolute, or relative to the FMU's resources folder (a file shipped inside the .fmu) and else to the working directory; empty: the built-in figure-of-eight") => parameter path.file;
    pub PATH_THETA_C: RealVar = VarDecl::real(PathSpec::SHAPE[0]).parameter().min(0.01).max(1.56).unit("rad")
        .describe("Built-in figure-of-eight: centre theta") => parameter path.shape.theta_c;
    pub PATH_PHI_C: RealVar = VarDecl::real(PathSpec::SHAPE[1]).parameter().min(-1.5).max(1.5).unit("rad")
        .describe("Built-in figure-of-eight: centre phi") => parameter path.shape.phi_c;
    pub PATH_WIDTH: RealVar = VarDecl::real(PathSpec::SHAPE[2]).parameter().min(0.01).max(1.4).unit("rad")
        .describe("Built-in figure-of-eight: geodesic width") => parameter path.shape.width;
    pub PATH_HEIGHT: RealVar = VarDecl::real(PathSpec::SHAPE[3]).parameter().min(0.01).max(1.4).unit("rad")
        .describe("Built-in figure-of-eight: geodesic height") => parameter path.shape.height;
    pub LMS_WARM_START: BooleanVar = VarDecl::boolean("lms_warm_start").parameter()
        .describe("Start the LMS weights at [g, 0, ...] (Eq. 5) instead of zeros") => parameter config.lms_warm_start;
    pub OBSERVER_SIGMA: RealVar = VarDecl::real("observer_sigma").parameter().min(1e-6).max(1.0).unit("rad")
        .describe("Heading observer: standard deviation of the theta and phi measurements") => parameter config.observer.sigma_measurement;
    pub OBSERVER_Q_HEADING: RealVar = VarDecl::real("observer_q_heading").parameter().min(1e-9).max(100.0)
        .unit("rad2/s").describe("Heading observer: process noise density of psi, trust in the turn-rate law") => parameter config.observer.q_heading;
    pub U: RealVar = VarDecl::real("u").output()
        .discrete().unit("1").initial_depends_on(&[]).describe("Steering command u_k after saturation and the low-pass filter") => output u;
    pub GAMMA: RealVar = VarDecl::real("gamma").output().unit("rad")
        .discrete().initial_depends_on(&[]).describe("Current velocity angle estimate (Eq. 3)") => output gamma;
    pub GAMMA_DES: RealVar = VarDecl::real("gamma_des").output().unit("rad")
        .discrete().initial_depends_on(&[]).describe("Desired velocity angle towards the VTP (Eq. 13)") => output gamma_des;
    pub GAMMA_HAT: RealVar = VarDecl::real("gamma_hat").output().unit("rad")
        .discrete().initial_depends_on(&[]).describe("Velocity angle of the predicted state (Eq. 14)") => output gamma_hat;
    pub THETA_HAT: RealVar = VarDecl::real("theta_hat").output().unit("rad")
        .discrete().initial_depends_on(&["theta"]).describe("Predicted theta N_d samples ahead (the current estimate without compensation)") => output theta_hat;
    pub PHI_HAT: RealVar = VarDecl::real("phi_hat").output().unit("rad")
        .discrete().initial_depends_on(&["phi"]).describe("Predicted phi N_d samples ahead") => output phi_hat;
    pub PSI_HAT: RealVar = VarDecl::real("psi_hat").output().unit("rad")
        .discrete().initial_depends_on(&[]).describe("Predicted psi N_d samples ahead") => output psi_hat;
    pub S_VTP: RealVar = VarDecl::real("s_vtp").output().unit("rad")
        .discrete().initial_depends_on(&[]).describe("Arc length of the virtual target point, in [0, l_d)") => output s_vtp;
    pub CROSS_TRACK: RealVar = VarDecl::real("cross_track").output().unit("rad")
        .discrete().initial_depends_on(&[]).describe("Signed geodesic distance of the current estimate from the path") => output cross_track;
    pub LMS_ERROR: RealVar = VarDecl::real("lms_error").output().unit("rad/s")
        .discrete().initial_depends_on(&[]).describe("LMS error e_k of the corrected turn rate (Eq. 7)") => output lms_error;
    pub N_D: IntegerVar = VarDecl::integer("n_d").output()
        .initial_depends_on(&["Ts", "tau_hat", "delay_search", "online_delay_identification", "delay_min", "delay_max"]).describe("Delay in samples N_d") => output n_d;
    pub U_RAW: RealVar = VarDecl::real("u_raw").output()
        .discrete().unit("1").initial_depends_on(&[]).describe("Command of Eq. 15 after saturation, before the filter") => output u_raw;
    pub SATURATED: BooleanVar = VarDecl::boolean("saturated").output()
        .initial_depends_on(&[]).describe("Eq. 15 reached u_max at this sample") => output saturated;
    pub THETA_EST: RealVar = VarDecl::real("theta_est").output().unit("rad")
        .discrete().initial_depends_on(&["theta"]).describe("Current estimate of theta") => output theta_est;
    pub PHI_EST: RealVar = VarDecl::real("phi_est").output().unit("rad")
        .discrete().initial_depends_on(&["phi"]).describe("Current estimate of phi") => output phi_est;
    pub PSI_EST: RealVar = VarDecl::real("psi_est").output().unit("rad")
        .discrete().initial_depends_on(&[]).describe("Current estimate of psi (observer, or the input with use_measured_heading)") => output psi_est;
    pub PSI_DOT_EST: RealVar = VarDecl::real("psi_dot_est").output().unit("rad/s")
        .discrete().initial_depends_on(&[]).describe("Turn rate of the adaptive model at the current estimate") => output psi_dot_est;
    pub PATH_LENGTH: RealVar = VarDecl::real("path_length").output().unit("rad")
        .discrete().initial_depends_on(&["path_file", "path_theta_c", "path_phi_c", "path_width", "path_height"]).describe("Length l_d of the desired path");
    pub CURVATURE_FEEDFORWARD: BooleanVar = VarDecl::boolean("curvature_feedforward").parameter()
        .describe("Add u_ff = kappa_g / (L g), the path's curvature at the point nearest the predicted position (Sec. V)") => parameter config.curvature_feedforward;
    pub ONLINE_DELAY: BooleanVar = VarDecl::boolean("online_delay_identification").parameter().start_boolean(false)
        .describe("Kept for compatibility: true turns delay_search on (the search replaced the on-line Eq. 17 fit); false leaves delay_search as it is");
    pub PREDICTION_EXTRA: IntegerVar = VarDecl::integer("prediction_extra").parameter().min(0.0).max(50.0)
        .describe("Samples the prediction looks beyond N_d, the commands not yet given held at the last one (0: the paper's prediction)") => parameter config.prediction_extra;
    pub OBSERVER_Q_WIND: RealVar = VarDecl::real("observer_q_wind").parameter().min(0.0).max(10.0)
        .unit("1/s").describe("Heading observer: process noise density of the wind scale c (wind = c w_hat, estimated from the speed along the path); 0 keeps w_hat fixed as the paper does") => parameter config.observer.q_wind;
    pub W_EST: RealVar = VarDecl::real("w_est").output().unit("m/s")
        .discrete().initial_depends_on(&["w_hat"]).describe("The wind the prediction flies: c w_hat") => output w_est;
    pub DELAY_SEARCH: BooleanVar = VarDecl::boolean("delay_search").parameter()
        .describe("Find the effective loop delay on-line (candidates delay_min..delay_max scored by how well each explains the measured positions over the last 0.45 s, at least 8 samples) and predict that far; false: N_d = tau_hat / Ts") => parameter config.delay_search;
    pub DELAY_MIN: RealVar = VarDecl::real("delay_min").parameter().min(0.0).max(5.0).unit("s")
        .describe("Least delay the search considers") => parameter config.delay_min;
    pub DELAY_MAX: RealVar = VarDecl::real("delay_max").parameter().min(0.0).max(5.0).unit("s")
        .describe("Greatest delay the search considers (a warning is logged when the best delay sits at either end of the range)") => parameter config.delay_max;
    pub DELAY: RealVar = VarDecl::real("delay").output().unit("s")
        .discrete().initial_depends_on(&["Ts", "tau_hat", "delay_search", "online_delay_identification", "delay_min", "delay_max"]).describe("The delay in use: N_d Ts") => output delay;
    pub DELAY_CONFIDENCE: RealVar = VarDecl::real("delay_confidence").output()
        .discrete().unit("1").initial_depends_on(&["delay_search", "online_delay_identification"]).describe("The search's posterior probability of the delay in use, 0 to 1 (1 without the search)") => output delay_confidence;
    pub DELAY_BEST: RealVar = VarDecl::real("delay_best").output().unit("s")
        .discrete().initial_depends_on(&["Ts", "tau_hat", "delay_search", "online_delay_identification", "delay_min", "delay_max"]).describe("The delay the search scores best now; it becomes the delay in use when it wins by a clear margin") => output delay_best;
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
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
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
    /// The setup it was built from, during initialization mode (not saved: a restored
    /// model is built afresh if it must be rebuilt).
    #[serde(skip)]
    built_from: Option<Setup>,
}

impl KiteController {
    /// The outputs before the first sample: neutral steering, the estimates at the
    /// measurement, the delay in use.
    fn write_initial_outputs(&self, values: &mut Values) {
        let controller = &self.controller;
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
    }
}

/// What the controller is built from: the fields its parameters bind to.
#[derive(Clone, Debug, PartialEq)]
pub struct Setup {
    pub config: ControllerConfig,
    pub path: PathSpec,
}

impl Setup {
    /// The library's defaults: the parameters' start values.
    pub const DEFAULT: Setup = Setup {
        config: ControllerConfig::DEFAULT,
        path: PathSpec {
            file: String::new(),
            shape: FigureEight::DEFAULT,
        },
    };

    /// The setup the parameter values in `values` give.
    fn of(values: &Values) -> Setup {
        let mut setup = Setup::DEFAULT;
        read_parameters(values, &mut setup);
        // The compatibility alias turns the search on; the guidance samples with Ts.
        setup.config.delay_search |= values.boolean(ONLINE_DELAY);
        setup.config.guidance.ts = setup.config.ts;
        setup
    }

    fn path(&self, context: &fmi2_cosim::Context) -> Result<Path, ModelError> {
        let spec = &self.path;
        let what = if spec.file.is_empty() {
            "built-in path".to_string()
        } else {
            format!("path_file \"{}\"", spec.file)
        };
        if spec.file.is_empty() {
            return built_in_path(&spec.shape).map_err(|e| ModelError(format!("{what}: {e}")));
        }
        // A relative path file is looked up in the FMU's resources folder first (one shipped
        // inside the .fmu), then in the working directory. (A file is read afresh: it may
        // change between two instantiations.)
        spec.build(|file| context.read_text(file, kite_core::path::MAX_FILE_BYTES))
            .map_err(|e| match e {
                PathError::File(why) => ModelError(format!("{what}: {why}")),
                e => ModelError(format!("{what}: {e}")),
            })
    }
}

/// The last built-in path this process built, by its shape's bits (so that a zero's
/// sign counts). Every run of a sweep instantiates the FMU afresh on mostly one shape,
/// and building one (32 768 curve points resampled by arc length) takes over a
/// millisecond: a tenth of a 30 s run.
static LAST_BUILT_IN_PATH: Mutex<Option<([u64; 4], Path)>> = Mutex::new(None);

/// [`Path::figure_eight`] of `shape`, built once for consecutive instantiations.
fn built_in_path(shape: &FigureEight) -> Result<Path, PathError> {
    // Destructured, so that a field added to the shape cannot be left out of the key.
    let FigureEight {
        theta_c,
        phi_c,
        width,
        height,
    } = *shape;
    let key = [theta_c, phi_c, width, height].map(f64::to_bits);
    let last = || LAST_BUILT_IN_PATH.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, path)) = last().as_ref().filter(|(built, _)| *built == key) {
        return Ok(path.clone());
    }
    // Built outside the lock: instances on other threads do not wait for it.
    let path = Path::figure_eight(shape)?;
    *last() = Some((key, path.clone()));
    Ok(path)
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
        let setup = Setup::of(values);
        let path = setup.path(context)?;
        let controller =
            Controller::new(setup.config.clone(), path).map_err(|e| ModelError(e.to_string()))?;
        let model = KiteController {
            controller,
            start_time: context.start_time,
            edge_warned: false,
            long_step_warned: false,
            ignored_warned: false,
            built_from: Some(setup),
        };
        model.write_initial_outputs(values);
        Ok(model)
    }

    /// The controller is kept when only the inputs changed (a master that sets them
    /// between reads of the initial outputs): its build (the path, its checks) takes
    /// milliseconds, and depends on the parameters alone (and a path file's text, so a
    /// controller flying one is always built afresh).
    fn rebuild(
        previous: Self,
        values: &mut Values,
        context: &fmi2_cosim::Context,
    ) -> Result<Self, ModelError> {
        let setup = Setup::of(values);
        // The same parameters to the bit (`==` takes -0.0 for 0.0; the printed values do
        // not), and no path file, whose text may have changed since it was read.
        let same = |built: &Setup| built == &setup && format!("{built:?}") == format!("{setup:?}");
        let unchanged = previous.controller.k == 0
            && previous.start_time == context.start_time
            && setup.path.file.is_empty()
            && previous.built_from.as_ref().is_some_and(same);
        if !unchanged {
            return Self::initialize(values, context);
        }
        previous.write_initial_outputs(values);
        Ok(previous)
    }

    fn exit_initialization(
        &mut self,
        _values: &mut Values,
        _context: &fmi2_cosim::Context,
    ) -> Result<(), ModelError> {
        // No rebuild after initialization: what it was built from need not be kept.
        self.built_from = None;
        Ok(())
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
    // 9: the delay search keeps its confidence, and linearises its transitions with the
    // model's exact Jacobian. 10: the same layout, but the confidence's `exp` is libm's:
    // a restore recomputes the derived values bit for bit, which a state of 9 would fail
    // with a less telling error.
    const STATE_VERSION: u32 = 10;

    fn check_restored(&self, clock: &fmi2_cosim::Clock) -> Result<(), String> {
        // Its samples are the ones due at the instance's clock: a counter ahead of it would
        // hold the outputs for ever, one behind it would run years of samples in a step.
        let ts = self.controller.config.ts;
        let due = kite_core::sampling::samples_due(self.start_time, ts, clock.time);
        if self.start_time != clock.start_time || self.controller.k != due {
            return Err(format!(
                "the controller ran {} samples from {} s; the clock at {} s from {} s has {due}",
                self.controller.k, self.start_time, clock.time, clock.start_time
            ));
        }
        // The configuration is one the parameters give, each within its declared range:
        // written into the table and read back, it comes out the same (the fields no
        // parameter sets keep the library's defaults).
        let setup = Setup {
            config: self.controller.config.clone(),
            ..Setup::DEFAULT
        };
        check_parameters(&setup, Setup::of)?;
        self.controller.check_restored()
    }
}

#[cfg(feature = "fmi2")]
fmi2_cosim::export_fmu!(KiteController);

#[cfg(test)]
mod tests {
    use super::*;
    use fmi2_cosim::{StateReader, StateWriter};

    const STATE: fmi2_cosim::StateOps<KiteController> = fmi2_cosim::StateOps::OF;

    #[test]
    fn the_one_declaration_is_valid_and_equals_the_committed_model_description() {
        let committed = include_str!("../../modelDescription/kite_controller.xml");
        fmi2_cosim::xml::check_declaration(&KiteController::INFO, committed).unwrap();
        let page = include_str!("../../docs/fmu/kite_controller.html");
        fmi2_cosim::xml::check_documentation(&KiteController::INFO, page).unwrap();
    }

    /// The built-in path kept from the last instantiation is that shape's, whatever the
    /// shapes before it (and a shape that differs in a zero's sign is another shape).
    #[test]
    fn the_kept_built_in_path_is_the_shape_asked_for() {
        let wide = FigureEight {
            width: 1.0,
            ..FigureEight::DEFAULT
        };
        let negative_zero = FigureEight {
            phi_c: -0.0,
            ..FigureEight::DEFAULT
        };
        let higher = FigureEight {
            theta_c: 0.6,
            ..FigureEight::DEFAULT
        };
        let taller = FigureEight {
            height: 0.35,
            ..FigureEight::DEFAULT
        };
        let shapes = [
            FigureEight::DEFAULT,
            wide,
            wide,
            FigureEight::DEFAULT,
            negative_zero,
            higher,
            FigureEight::DEFAULT,
            taller,
        ];
        for shape in shapes {
            let kept = built_in_path(&shape).unwrap();
            let fresh = Path::figure_eight(&shape).unwrap();
            let bits = |p: &Path| {
                p.samples()
                    .iter()
                    .flat_map(|v| v.iter().map(|x| x.to_bits()))
                    .collect::<Vec<_>>()
            };
            assert_eq!(bits(&kept), bits(&fresh), "{shape:?}");
            assert_eq!(kept.length().to_bits(), fresh.length().to_bits());
        }
        assert!(built_in_path(&FigureEight {
            width: 2.0,
            ..FigureEight::DEFAULT
        })
        .is_err());
    }

    #[test]
    fn the_fmus_start_values_are_the_libraries_defaults() {
        assert_eq!(
            Setup::of(&Values::from_start(VARIABLES)).config,
            ControllerConfig::default()
        );
    }

    /// During initialization mode a changed input keeps the built controller (its outputs
    /// follow the input); a changed parameter builds it afresh, as initialization would.
    #[test]
    fn a_rebuild_keeps_the_controller_for_new_inputs_only() {
        let context = fmi2_cosim::Context::at(0.0);
        let mut values = Values::from_start(VARIABLES);
        let built = KiteController::initialize(&mut values, &context).unwrap();
        values.set_real(THETA, 0.61);
        let kept = KiteController::rebuild(built.clone(), &mut values, &context).unwrap();
        assert_eq!(kept, built);
        assert_eq!(values.real(THETA_EST), 0.61);
        // The sign of a zero is a change.
        values.set_real(PATH_PHI_C, -0.0);
        let signed = KiteController::rebuild(kept.clone(), &mut values, &context).unwrap();
        assert!(signed
            .built_from
            .as_ref()
            .unwrap()
            .path
            .shape
            .phi_c
            .is_sign_negative());
        values.set_real(TAU_HAT, 0.27);
        let rebuilt = KiteController::rebuild(kept, &mut values, &context).unwrap();
        let fresh = KiteController::initialize(&mut values.clone(), &context).unwrap();
        assert_eq!(rebuilt, fresh);
        assert_ne!(rebuilt.controller.n_d, built.controller.n_d);
    }

    #[test]
    fn every_parameter_and_output_is_bound_but_the_alias_and_the_path_length() {
        assert_eq!(unbound(), ["path_length", "online_delay_identification"]);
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
            let context = fmi2_cosim::Context::at(0.0);
            let mut model = KiteController::initialize(&mut values, &context).unwrap();
            model.exit_initialization(&mut values, &context).unwrap();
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

        /// The instance's clock now.
        fn clock(&self) -> fmi2_cosim::Clock {
            fmi2_cosim::Clock {
                time: self.time,
                start_time: 0.0,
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
        // wavers about 0.9, and the warning comes once each time the delay in use gets to
        // the end (re-armed only when it leaves), not at each crossing of 0.9.
        let mut flight = Flight::lagged(0.18, 0.12, |v| v.set_real(DELAY_MAX, 0.27));
        flight.noise.1 = 0.2f64.to_radians();
        let (mut warned, mut crossings, mut confident) = (0, 0, false);
        let (mut arrivals, mut at_end) = (0, false);
        for _ in 0..2000 {
            warned += warnings(&flight.fly(1, 0.03)).len();
            let now = flight.values.real(DELAY_CONFIDENCE) > 0.9;
            crossings += usize::from(now && !confident);
            confident = now;
            let end = (flight.values.real(DELAY) - 0.27).abs() < 1e-12;
            arrivals += usize::from(end && !at_end);
            at_end = end;
        }
        assert!(
            crossings > arrivals + 1,
            "the confidence crossed 0.9 {crossings} times, the delay arrived {arrivals} times"
        );
        assert!(
            (1..=arrivals).contains(&warned),
            "{warned} warnings, {arrivals} arrivals"
        );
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
        (STATE.save)(&flight.model, &mut w).unwrap();
        let bytes = w.into_bytes();
        let mut r = StateReader::new(&bytes);
        let mut restored = flight.clone();
        restored.model = (STATE.load)(&mut r, &flight.clock()).unwrap();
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
            (STATE.save)(&model, &mut w).unwrap();
            let bytes = w.into_bytes();
            let err = (STATE.load)(&mut StateReader::new(&bytes), &flight.clock()).unwrap_err();
            assert!(err.to_string().contains(what), "{what}: {err}");
        }
    }

    /// A NaN or an infinity anywhere in a saved state is refused, and the error names the
    /// field; so are a configuration that no parameter values give, a sample counter that
    /// is not the clock's, and states a running controller never reaches (a filter beyond
    /// its saturation, a VTP drowned in rounding, a covariance that is no covariance).
    #[test]
    fn a_state_with_a_non_finite_number_or_a_foreign_configuration_is_refused() {
        let mut flight = Flight::new(0.18, |_| {});
        flight.fly(1, 1.5);
        type Edit = fn(&mut Controller);
        let edits: [(&str, Edit); 9] = [
            ("controller.lms.weights[1] = NaN", |c| {
                c.lms.weights[1] = f64::NAN
            }),
            // Finite, but a counter ahead of the clock would hold the outputs for ever.
            ("the controller ran 18446744073709551615 samples", |c| {
                c.k = u64::MAX
            }),
            ("output filter: state", |c| {
                c.filter =
                    kite_core::steering::LowPass::new(c.config.f_c, c.config.ts, 1e300).unwrap()
            }),
            ("guidance: the VTP's arc length", |c| {
                c.guidance.s = Some(1e17)
            }),
            (
                "observer covariance: not symmetric positive definite",
                |c| {
                    let o = c.observer.as_mut().unwrap();
                    o.covariance = -o.covariance;
                },
            ),
            ("controller.observer.covariance[5] = inf", |c| {
                c.observer.as_mut().unwrap().covariance[5] = f64::INFINITY
            }),
            ("controller.previous.psi_dot = NaN", |c| {
                c.previous.as_mut().unwrap().psi_dot = f64::NAN
            }),
            ("\"L\" = 5000 is above its max 2000", |c| {
                c.config.model.l = 5000.0
            }),
            ("are not ones its variables give", |c| {
                c.config.observer.q_position *= 2.0
            }),
        ];
        for (what, edit) in edits {
            let mut model = flight.model.clone();
            edit(&mut model.controller);
            let mut w = StateWriter::new();
            (STATE.save)(&model, &mut w).unwrap();
            let bytes = w.into_bytes();
            let err = (STATE.load)(&mut StateReader::new(&bytes), &flight.clock()).unwrap_err();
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

    /// Fails when the saved layout changes (a field added, removed, renamed, reordered or
    /// retyped in the model or in kite-core): bump `STATE_VERSION` so that states of the
    /// older layout are refused, then pin the new fingerprint here.
    #[test]
    fn the_saved_layout_is_the_one_of_its_state_version() {
        use fmi2_cosim::SaveState;
        let mut values = Values::from_start(VARIABLES);
        let model = KiteController::initialize(&mut values, &fmi2_cosim::Context::at(0.0)).unwrap();
        let fingerprint = fmi2_cosim::state::layout_fingerprint(&model);
        assert_eq!(
            (
                KiteController::STATE_VERSION,
                format!("{fingerprint:#018x}")
            ),
            (10, "0xa0dcd3dbc8cb79f5".to_string())
        );
    }
}
