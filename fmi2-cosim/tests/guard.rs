//! The guard around every entry point, exercised in process with a model that panics on
//! demand: a panic becomes `fmi2Error` and a log line, never an unwind into the caller.

use fmi2_cosim::entry as e;
use fmi2_cosim::ffi::*;
use fmi2_cosim::*;
use std::ffi::{c_void, CStr, CString};
use std::ptr::null;
use std::sync::Mutex;

fmi2_cosim::variables! {
    static VARIABLES;
    X: RealVar = VarDecl::real("x").input().start(0.0);
    FLAG: BooleanVar = VarDecl::boolean("flag").parameter().start_boolean(false);
    LABEL: StringVar = VarDecl::string("label").parameter().start_string("kite");
    Y: RealVar = VarDecl::real("y").output();
}

#[derive(Clone, serde::Serialize, serde::Deserialize)]
struct Bomb;

impl Model for Bomb {
    const STATE: Option<fmi2_cosim::StateOps<Self>> = Some(fmi2_cosim::StateOps::OF);
    const INFO: ModelInfo = ModelInfo {
        model_identifier: "bomb",
        model_name: "bomb",
        description: "panics when x > 0.5",
        version: "1",
        variables: VARIABLES,
        default_experiment: DefaultExperiment {
            start_time: 0.0,
            stop_time: 1.0,
            step_size: 0.1,
        },
        can_get_and_set_fmu_state: true,
        documentation_html: "",
    };
    fn initialize(values: &mut Values, _: &Context) -> Result<Self, ModelError> {
        // label = "nan": a model whose first outputs are not finite.
        let y = if values.string(LABEL) == "nan" {
            f64::NAN
        } else {
            0.0
        };
        values.set_real(Y, y);
        Ok(Bomb)
    }
    fn do_step(
        &mut self,
        values: &mut Values,
        _: &Context,
        _: f64,
        _: f64,
    ) -> Result<StepOutcome, ModelError> {
        let x = values.real(X);
        if x > 0.5 {
            panic!("x = {x} is too much");
        }
        // x = 0.3 and 0.4: a model that leaves a NaN output, completing or discarding.
        if x == 0.3 || x == 0.4 {
            values.set_real(Y, f64::NAN);
            if x == 0.4 {
                return Ok(StepOutcome::Discard {
                    time: 0.05,
                    reason: "crashed".into(),
                });
            }
            return Ok(StepOutcome::Complete);
        }
        values.set_real(Y, x);
        Ok(StepOutcome::Complete)
    }
}

impl fmi2_cosim::SaveState for Bomb {}

/// Appends each message to the `Mutex<Vec<String>>` that `env` points at.
unsafe extern "C" fn logger(
    env: fmi2ComponentEnvironment,
    _: fmi2String,
    _: fmi2Status,
    _: fmi2String,
    message: fmi2String,
) {
    let text = unsafe { CStr::from_ptr(message) }
        .to_string_lossy()
        .into_owned();
    let log = unsafe { &*(env as *const Mutex<Vec<String>>) };
    log.lock().unwrap().push(text);
}

/// [`logger`] as the variadic `fmi2CallbackLogger` the FMU calls. Stable Rust cannot
/// define a variadic function (a master uses a C one, as `cosim-master` does); for this
/// test it is sound on the System V x86-64 ABI, where a variadic call passes the fixed
/// arguments as a plain call does, and the FMU passes no variadic arguments (it escapes
/// `%`).
#[cfg(all(target_os = "linux", target_arch = "x86_64"))]
fn as_variadic() -> fmi2CallbackLogger {
    type Fixed = unsafe extern "C" fn(
        fmi2ComponentEnvironment,
        fmi2String,
        fmi2Status,
        fmi2String,
        fmi2String,
    );
    // SAFETY: both are function pointers of the same size; see above for the ABI.
    Some(unsafe {
        std::mem::transmute::<
            Fixed,
            unsafe extern "C" fn(
                fmi2ComponentEnvironment,
                fmi2String,
                fmi2Status,
                fmi2String,
                fmi2String,
                ...
            ),
        >(logger)
    })
}

fn callbacks(log: &Mutex<Vec<String>>) -> fmi2CallbackFunctions {
    fmi2CallbackFunctions {
        logger: as_variadic(),
        allocateMemory: None,
        freeMemory: None,
        stepFinished: None,
        componentEnvironment: log as *const Mutex<Vec<String>> as *mut c_void,
    }
}

/// An instance of the bomb model named `name` (the GUID is the model's).
unsafe fn instantiate(
    name: *const std::ffi::c_char,
    functions: &fmi2CallbackFunctions,
) -> fmi2Component {
    let guid = CString::new(xml::guid(&Bomb::INFO)).unwrap();
    unsafe {
        e::instantiate::<Bomb>(
            name,
            fmi2CoSimulation,
            guid.as_ptr(),
            null(),
            functions,
            fmi2False,
            fmi2False,
        )
    }
}

/// Sets up from t = 0 and initializes `c`: ready to step.
unsafe fn initialize(c: fmi2Component) {
    unsafe {
        assert_eq!(
            e::setup_experiment::<Bomb>(c, fmi2False, 0.0, 0.0, fmi2False, 0.0),
            fmi2OK
        );
        assert_eq!(e::enter_initialization_mode::<Bomb>(c), fmi2OK);
        assert_eq!(e::exit_initialization_mode::<Bomb>(c), fmi2OK);
    }
}

fn last(log: &Mutex<Vec<String>>) -> String {
    log.lock().unwrap().last().cloned().unwrap_or_default()
}

/// A panic is an error; in the error state the getters still answer (FMI 2.0: for
/// diagnosis), with the values before the failed step, and stepping stays refused.
#[test]
fn a_panic_in_the_model_is_an_error_the_last_values_remain_and_reset_follows() {
    let log = Mutex::new(Vec::new());
    let functions = callbacks(&log);
    unsafe {
        let c = instantiate(c"bomb".as_ptr(), &functions);
        assert!(!c.is_null());
        initialize(c);
        let (x, y) = (X.0, Y.0);
        assert_eq!(e::set_real::<Bomb>(c, &x, 1, &0.9), fmi2OK);
        assert_eq!(e::do_step::<Bomb>(c, 0.0, 0.1, fmi2True), fmi2Error);
        let line = last(&log);
        assert!(
            line.contains("fmi2DoStep")
                && line.contains("panic")
                && line.contains("x = 0.9 is too much"),
            "{line}"
        );
        let mut out = f64::NAN;
        assert_eq!(e::get_real::<Bomb>(c, &y, 1, &mut out), fmi2OK);
        assert_eq!(out, 0.0, "y before the failed step");
        assert_eq!(e::do_step::<Bomb>(c, 0.0, 0.1, fmi2True), fmi2Error);
        assert!(last(&log).contains("illegal call sequence"));
        assert_eq!(e::reset::<Bomb>(c), fmi2OK);
        initialize(c);
        assert_eq!(e::set_real::<Bomb>(c, &x, 1, &0.25), fmi2OK);
        assert_eq!(e::do_step::<Bomb>(c, 0.0, 0.1, fmi2True), fmi2OK);
        assert_eq!(e::get_real::<Bomb>(c, &y, 1, &mut out), fmi2OK);
        assert_eq!(out, 0.25);
        e::free_instance::<Bomb>(c);
    }
}

/// FMI 2.0: fmi2SetFMUstate is allowed in the error state; with a state saved before the
/// error the instance steps again from there, as if the failed step had never been tried.
#[test]
fn a_state_saved_before_an_error_restores_the_instance() {
    let log = Mutex::new(Vec::new());
    let functions = callbacks(&log);
    unsafe {
        let c = instantiate(c"bomb".as_ptr(), &functions);
        initialize(c);
        let (x, y) = (X.0, Y.0);
        assert_eq!(e::set_real::<Bomb>(c, &x, 1, &0.25), fmi2OK);
        assert_eq!(e::do_step::<Bomb>(c, 0.0, 0.1, fmi2True), fmi2OK);
        let mut saved: fmi2FMUstate = std::ptr::null_mut();
        assert_eq!(e::get_fmu_state::<Bomb>(c, &mut saved), fmi2OK);
        assert_eq!(e::set_real::<Bomb>(c, &x, 1, &0.9), fmi2OK);
        assert_eq!(e::do_step::<Bomb>(c, 0.1, 0.1, fmi2True), fmi2Error);
        assert_eq!(
            e::set_real::<Bomb>(c, &x, 1, &0.2),
            fmi2Error,
            "error state"
        );
        assert_eq!(e::set_fmu_state::<Bomb>(c, saved), fmi2OK);
        // Back at t = 0.1 with x = 0.25 and y = 0.25: set, step, read as a fresh run would.
        let mut out = f64::NAN;
        assert_eq!(e::get_real::<Bomb>(c, &x, 1, &mut out), fmi2OK);
        assert_eq!(out, 0.25);
        assert_eq!(e::set_real::<Bomb>(c, &x, 1, &0.2), fmi2OK);
        assert_eq!(e::do_step::<Bomb>(c, 0.1, 0.1, fmi2True), fmi2OK);
        assert_eq!(e::get_real::<Bomb>(c, &y, 1, &mut out), fmi2OK);
        assert_eq!(out, 0.2);
        assert_eq!(e::free_fmu_state::<Bomb>(c, &mut saved), fmi2OK);
        e::free_instance::<Bomb>(c);
    }
}

/// A step that leaves a non-finite output is an error, whether the model completed it or
/// discarded it (after a discard the master may read the outputs, with fmi2OK); the
/// getters of the error state return the outputs before the step, never the NaN.
#[test]
fn a_step_that_leaves_a_non_finite_output_is_an_error() {
    let log = Mutex::new(Vec::new());
    let functions = callbacks(&log);
    for x in [0.3, 0.4] {
        unsafe {
            let c = instantiate(c"bomb".as_ptr(), &functions);
            initialize(c);
            assert_eq!(e::set_real::<Bomb>(c, &X.0, 1, &x), fmi2OK);
            assert_eq!(
                e::do_step::<Bomb>(c, 0.0, 0.1, fmi2True),
                fmi2Error,
                "x = {x}"
            );
            let line = last(&log);
            assert!(
                line.contains("y = NaN") && line.contains("not sound"),
                "{line}"
            );
            let mut out = f64::NAN;
            assert_eq!(e::get_real::<Bomb>(c, &Y.0, 1, &mut out), fmi2OK);
            assert_eq!(out, 0.0, "x = {x}: y before the step");
            e::free_instance::<Bomb>(c);
        }
    }
}

/// Initialization that leaves a non-finite output is an error, at the first read of the
/// outputs in initialization mode as at fmi2ExitInitializationMode.
#[test]
fn an_initialization_that_leaves_a_non_finite_output_is_an_error() {
    let log = Mutex::new(Vec::new());
    let functions = callbacks(&log);
    for read_first in [true, false] {
        unsafe {
            let c = instantiate(c"b".as_ptr(), &functions);
            let nan = c"nan".as_ptr();
            assert_eq!(e::set_string::<Bomb>(c, &LABEL.0, 1, &nan), fmi2OK);
            assert_eq!(
                e::setup_experiment::<Bomb>(c, fmi2False, 0.0, 0.0, fmi2False, 0.0),
                fmi2OK
            );
            assert_eq!(e::enter_initialization_mode::<Bomb>(c), fmi2OK);
            if read_first {
                let mut y = 0.0;
                assert_eq!(e::get_real::<Bomb>(c, &Y.0, 1, &mut y), fmi2Error);
            } else {
                assert_eq!(e::exit_initialization_mode::<Bomb>(c), fmi2Error);
            }
            let line = last(&log);
            assert!(
                line.contains("initialization left the output y = NaN"),
                "{line}"
            );
            // In the error state the getters answer with y as it was before (0: no start).
            let mut y = f64::NAN;
            assert_eq!(e::get_real::<Bomb>(c, &Y.0, 1, &mut y), fmi2OK);
            assert_eq!(y, 0.0);
            e::free_instance::<Bomb>(c);
        }
    }
}

/// A serialized state whose clock or output is not finite (checksum recomputed, so only
/// the content checks can refuse it) is refused: a NaN time would pass every
/// communication point, a NaN output would be read with fmi2OK.
#[test]
fn a_restored_state_with_a_non_finite_clock_or_output_is_refused() {
    let log = Mutex::new(Vec::new());
    let functions = callbacks(&log);
    unsafe {
        let c = instantiate(c"b".as_ptr(), &functions);
        initialize(c);
        // Time 0.125 and output y = 0.375: exact in binary, found by their bytes.
        assert_eq!(e::set_real::<Bomb>(c, &X.0, 1, &0.375), fmi2OK);
        assert_eq!(e::do_step::<Bomb>(c, 0.0, 0.125, fmi2True), fmi2OK);
        let mut state: fmi2FMUstate = std::ptr::null_mut();
        assert_eq!(e::get_fmu_state::<Bomb>(c, &mut state), fmi2OK);
        let mut size = 0;
        assert_eq!(
            e::serialized_fmu_state_size::<Bomb>(c, state, &mut size),
            fmi2OK
        );
        let mut genuine = vec![0u8; size];
        let buffer = genuine.as_mut_ptr() as *mut fmi2Byte;
        assert_eq!(
            e::serialize_fmu_state::<Bomb>(c, state, buffer, size),
            fmi2OK
        );
        // Into a fresh instance each time (a refusal is an fmi2Error: that instance is done).
        let restores = |bytes: &[u8]| {
            let fresh = instantiate(c"fresh".as_ptr(), &functions);
            let mut restored: fmi2FMUstate = std::ptr::null_mut();
            let ptr = bytes.as_ptr() as *const fmi2Byte;
            let status = e::deserialize_fmu_state::<Bomb>(fresh, ptr, bytes.len(), &mut restored);
            if status == fmi2OK {
                assert_eq!(e::free_fmu_state::<Bomb>(fresh, &mut restored), fmi2OK);
            }
            e::free_instance::<Bomb>(fresh);
            status
        };
        assert_eq!(restores(&genuine), fmi2OK, "the genuine state");
        // The clock comes first; the output y after the input x of the same value.
        let bytes_of = |x: f64| move |w: &[u8]| w == x.to_le_bytes();
        let time = genuine.windows(8).position(bytes_of(0.125));
        let output = genuine.windows(8).rposition(bytes_of(0.375));
        for (what, at) in [("time", time), ("output", output)] {
            let at = at.unwrap_or_else(|| panic!("the {what}'s bytes"));
            for hostile in [f64::NAN, f64::INFINITY] {
                let mut bytes = genuine.clone();
                bytes[at..at + 8].copy_from_slice(&hostile.to_le_bytes());
                let payload = bytes.len() - 8;
                let checksum = codec::fnv1a64(codec::FNV_OFFSET, &bytes[..payload]);
                bytes[payload..].copy_from_slice(&checksum.to_le_bytes());
                assert_eq!(restores(&bytes), fmi2Error, "the {what} = {hostile}");
                let line = last(&log);
                assert!(
                    line.contains("not sound")
                        || line.contains("is NaN")
                        || line.contains("is inf"),
                    "{line}"
                );
            }
        }
        assert_eq!(e::free_fmu_state::<Bomb>(c, &mut state), fmi2OK);
        e::free_instance::<Bomb>(c);
    }
}

#[test]
fn booleans_must_be_zero_or_one_and_strings_round_trip() {
    let log = Mutex::new(Vec::new());
    let functions = callbacks(&log);
    unsafe {
        let c = instantiate(c"b".as_ptr(), &functions);
        let flag = FLAG.0;
        assert_eq!(e::set_boolean::<Bomb>(c, &flag, 1, &5), fmi2Error);
        assert!(last(&log).contains("Boolean value 5"), "{}", last(&log));
        assert_eq!(e::reset::<Bomb>(c), fmi2OK);
        let label = LABEL.0;
        let text = c"50% kite";
        assert_eq!(e::set_string::<Bomb>(c, &label, 1, &text.as_ptr()), fmi2OK);
        assert_eq!(e::set_string::<Bomb>(c, &label, 1, &null()), fmi2Error);
        assert!(last(&log).contains("string value is NULL"));
        assert_eq!(e::reset::<Bomb>(c), fmi2OK);
        assert_eq!(e::set_string::<Bomb>(c, &label, 1, &text.as_ptr()), fmi2OK);
        assert_eq!(e::enter_initialization_mode::<Bomb>(c), fmi2OK);
        let mut out: fmi2String = null();
        assert_eq!(e::get_string::<Bomb>(c, &label, 1, &mut out), fmi2OK);
        assert_eq!(CStr::from_ptr(out), text);
        e::free_instance::<Bomb>(c);
    }
}

#[test]
fn the_model_description_lists_outputs_and_initial_unknowns_from_the_table() {
    let xml = xml::model_description(&Bomb::INFO);
    assert!(xml.contains(r#"<ScalarVariable name="y" valueReference="3" causality="output" variability="continuous" initial="calculated">"#), "{xml}");
    assert!(xml.contains(
        r#"<Outputs>
      <Unknown index="4" dependencies=""/>
    </Outputs>"#
    ));
    assert!(xml.contains(
        r#"<InitialUnknowns>
      <Unknown index="4"/>"#
    ));
    assert!(xml.contains(&format!(r#"guid="{}""#, xml::guid(&Bomb::INFO))));
    let mut changed = Bomb::INFO;
    changed.version = "2";
    assert_ne!(
        xml::guid(&changed),
        xml::guid(&Bomb::INFO),
        "the GUID follows the description"
    );
}

#[test]
fn a_blank_instance_name_is_refused_with_a_log_line() {
    let log = Mutex::new(Vec::new());
    let functions = callbacks(&log);
    for blank in [c"", c" ", c" \t\n"] {
        let c = unsafe { instantiate(blank.as_ptr(), &functions) };
        assert!(c.is_null(), "{blank:?} was accepted");
        let line = last(&log);
        assert!(
            line.contains("fmi2Instantiate")
                && line.contains("instanceName")
                && line.contains("blank"),
            "{line}"
        );
    }
    // One character that is not white space is enough.
    let c = unsafe { instantiate(c" b ".as_ptr(), &functions) };
    assert!(!c.is_null(), "{}", last(&log));
    unsafe { e::free_instance::<Bomb>(c) };
}

#[test]
fn an_unknown_log_category_is_a_warning_and_the_instance_goes_on() {
    let log = Mutex::new(Vec::new());
    let functions = callbacks(&log);
    unsafe {
        let c = instantiate(c"b".as_ptr(), &functions);
        let categories = [
            c"logBogus".as_ptr(),
            c"logEvents".as_ptr(),
            c"logX".as_ptr(),
        ];
        assert_eq!(
            e::set_debug_logging::<Bomb>(c, fmi2True, 3, categories.as_ptr()),
            fmi2Warning
        );
        let line = last(&log);
        assert!(
            line.contains("unknown log categories \"logBogus\", \"logX\" ignored")
                && line.contains("known: logEvents, "),
            "{line}"
        );
        initialize(c);
        assert!(
            last(&log).contains("initialized"),
            "logEvents, named with the unknown ones, is on"
        );
        assert_eq!(e::do_step::<Bomb>(c, 0.0, 0.1, fmi2True), fmi2OK);
        e::free_instance::<Bomb>(c);
    }
}

/// The pointer `fmi2GetString` returned, and the text it points at.
unsafe fn label(c: fmi2Component) -> (fmi2String, String) {
    let vr = LABEL.0;
    let mut out: fmi2String = null();
    assert_eq!(e::get_string::<Bomb>(c, &vr, 1, &mut out), fmi2OK);
    (out, CStr::from_ptr(out).to_string_lossy().into_owned())
}

#[test]
fn a_string_pointer_outlives_a_restore_or_reset_that_keeps_its_text() {
    let log = Mutex::new(Vec::new());
    let functions = callbacks(&log);
    unsafe {
        let c = instantiate(c"b".as_ptr(), &functions);
        assert_eq!(e::enter_initialization_mode::<Bomb>(c), fmi2OK);
        let mut state: fmi2FMUstate = std::ptr::null_mut();
        assert_eq!(e::get_fmu_state::<Bomb>(c, &mut state), fmi2OK);
        let (kite, text) = label(c);
        assert_eq!(text, "kite");
        // Restoring a state with the same text keeps the buffer: the pointer still reads it.
        assert_eq!(e::set_fmu_state::<Bomb>(c, state), fmi2OK);
        assert_eq!(label(c), (kite, "kite".to_string()));
        assert_eq!(CStr::from_ptr(kite), c"kite");
        // So does setting the same text, and a reset to the start value "kite".
        let same = c"kite";
        let vr = LABEL.0;
        assert_eq!(e::set_string::<Bomb>(c, &vr, 1, &same.as_ptr()), fmi2OK);
        assert_eq!(label(c).0, kite);
        assert_eq!(e::reset::<Bomb>(c), fmi2OK);
        assert_eq!(e::enter_initialization_mode::<Bomb>(c), fmi2OK);
        assert_eq!(label(c).0, kite);
        // Another text is another value; restoring the state brings "kite" back.
        let other = c"glider";
        assert_eq!(e::set_string::<Bomb>(c, &vr, 1, &other.as_ptr()), fmi2OK);
        assert_eq!(label(c).1, "glider");
        assert_eq!(e::set_fmu_state::<Bomb>(c, state), fmi2OK);
        assert_eq!(label(c).1, "kite");
        assert_eq!(e::free_fmu_state::<Bomb>(c, &mut state), fmi2OK);
        e::free_instance::<Bomb>(c);
    }
}
