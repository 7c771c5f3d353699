//! The contract between the generic FMI 2.0 layer and one model.
//!
//! A model knows nothing of FMI: it is built from its parameter values, steps over a
//! communication interval, and saves and restores its state. The layer does the rest.

use crate::codec::{CodecError, StateReader, StateWriter};
use crate::context::Context;
use crate::values::Values;
use crate::variables::VarDecl;

/// The `DefaultExperiment` of `modelDescription.xml`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DefaultExperiment {
    pub start_time: f64,
    pub stop_time: f64,
    pub step_size: f64,
}

/// What `modelDescription.xml` and the documentation say about a model.
#[derive(Clone, Copy, Debug)]
pub struct ModelInfo {
    pub model_identifier: &'static str,
    pub model_name: &'static str,
    /// One sentence, for the `description` attribute.
    pub description: &'static str,
    /// The FMU's version (the crate version).
    pub version: &'static str,
    pub variables: &'static [VarDecl],
    pub default_experiment: DefaultExperiment,
    /// Whether the FMU state can be saved, restored and serialized (false for hardware).
    pub can_get_and_set_fmu_state: bool,
    /// HTML fragment for `documentation/index.html`: what the model does, its equations.
    pub documentation_html: &'static str,
}

/// How a step ended.
#[derive(Clone, Debug, PartialEq)]
pub enum StepOutcome {
    /// The whole interval was computed.
    Complete,
    /// The interval was computed with a warning (logged, `fmi2Warning`).
    Warning(String),
    /// The model stopped at `time` inside the interval and cannot go on (`fmi2Discard`,
    /// `fmi2Terminated` status true).
    Discard { time: f64, reason: String },
}

/// A model failure: logged and returned as `fmi2Error`.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct ModelError(pub String);

impl ModelError {
    pub fn new(message: impl Into<String>) -> Self {
        ModelError(message.into())
    }
}

/// One model, bound to the FMI layer by `export_fmu!`.
pub trait Model: Sized + 'static {
    const INFO: ModelInfo;

    /// How the layer copies, saves and restores the model's state (FMU state): `None`, the
    /// default, for a model that cannot (hardware); `Some(StateOps::OF)` for one that
    /// implements [`SaveState`]. `canGetAndSetFMUstate` in [`ModelInfo`] must agree (the
    /// export macro checks it at compile time).
    const STATE: Option<StateOps<Self>> = None;

    /// Builds the model from the parameters and inputs in `values` at the context's start
    /// time and writes the initial outputs. Called whenever outputs are read during
    /// initialization mode after a value changed, and once more when initialization ends.
    fn initialize(values: &mut Values, context: &Context) -> Result<Self, ModelError>;

    /// [`Model::initialize`] again during initialization mode, when a value changed since
    /// `previous` was built from them; the default builds afresh. A model whose build is
    /// costly may keep from `previous` what the changed values do not touch (a master
    /// that sets the inputs between reads of the initial outputs rebuilds it each time).
    fn rebuild(previous: Self, values: &mut Values, context: &Context) -> Result<Self, ModelError> {
        drop(previous);
        Self::initialize(values, context)
    }

    /// Advances from `time` to `time + step` with the inputs in `values`, then writes the
    /// outputs at the new time.
    fn do_step(
        &mut self,
        values: &mut Values,
        context: &Context,
        time: f64,
        step: f64,
    ) -> Result<StepOutcome, ModelError>;

    /// Called when the master sets a tunable parameter after initialization; the new value
    /// is already in `values`. A model that declares tunable parameters must take it here.
    fn update_parameters(
        &mut self,
        _values: &Values,
        _context: &Context,
    ) -> Result<(), ModelError> {
        Err(ModelError::new(
            "this model does not take new parameter values after initialization",
        ))
    }

    /// Called once by `fmi2ExitInitializationMode`, after the model was built from the final
    /// values. A model that acquires a device does it here and never in
    /// [`Model::initialize`], which may run several times during initialization mode: a tool
    /// that only instantiates or reads the initial outputs must not grab the device.
    fn exit_initialization(
        &mut self,
        _values: &mut Values,
        _context: &Context,
    ) -> Result<(), ModelError> {
        Ok(())
    }

    /// Called by `fmi2Terminate` (hardware releases its device here).
    fn terminate(&mut self, _values: &mut Values, _context: &Context) -> Result<(), ModelError> {
        Ok(())
    }
}

/// A model whose state can be copied, saved and restored: a capability of its own, which
/// a model without state (hardware) does not implement. The saved bytes are the model's
/// serde derive (postcard) inside the layer's envelope; on every restore the layer checks
/// that each number is finite, then calls [`SaveState::check_restored`].
pub trait SaveState: Clone + serde::Serialize + serde::de::DeserializeOwned {
    /// The layout version of the saved state: bump it when a saved field changes, so
    /// that states serialized by an older build are refused rather than misread.
    const STATE_VERSION: u32 = 1;

    /// The fields (paths such as `plant.wind.gust_start`) that may hold +∞ (a time that
    /// never comes); NaN and -∞ never pass, and every other number must be finite.
    const MAY_BE_INFINITE: &'static [&'static str] = &[];

    /// Checks a decoded state (its numbers already known finite) for what a state the
    /// model reached itself always satisfies, at the instance's restored `clock`; the
    /// error says what is wrong.
    fn check_restored(&self, _clock: &Clock) -> Result<(), String> {
        Ok(())
    }
}

/// The instance's clock in a restored state, as the layer checked it (finite, the stop
/// time not before the start).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Clock {
    /// The current communication point \[s\].
    pub time: f64,
    /// The start time of `fmi2SetupExperiment` \[s\].
    pub start_time: f64,
}

impl Clock {
    /// Whether a model's own time `t` is this clock's time (to rounding: 1e-9 relative).
    pub fn is_at(&self, t: f64) -> bool {
        (t - self.time).abs() <= 1e-9 * self.time.abs().max(1.0)
    }
}

/// The FMU-state operations of one model, as the layer calls them.
pub struct StateOps<M> {
    /// [`SaveState::STATE_VERSION`].
    pub version: u32,
    /// A copy (`fmi2GetFMUstate`, `fmi2SetFMUstate`).
    pub duplicate: fn(&M) -> M,
    /// Writes the state.
    pub save: fn(&M, &mut StateWriter) -> Result<(), String>,
    /// Reads and checks a state restored at the clock given.
    pub load: fn(&mut StateReader, &Clock) -> Result<M, CodecError>,
}

impl<M: SaveState> StateOps<M> {
    /// The operations of a model that implements [`SaveState`].
    pub const OF: StateOps<M> = StateOps {
        version: M::STATE_VERSION,
        duplicate: M::clone,
        save: crate::state::save::<M>,
        load: crate::state::load::<M>,
    };
}
