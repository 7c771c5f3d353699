//! The last check of every model call, whatever the FMI version: the call must leave
//! finite outputs. Where it fails or leaves one that is not finite, the outputs go back
//! to their values before it, so that a getter never returns a NaN with an OK status.

use crate::context::Context;
use crate::model::{Model, ModelError};
use crate::values::{Value, Values};
use crate::variables::{Causality, VarDecl};

/// Each output's value before the model call in progress (allocated once: a call only
/// copies into it).
#[derive(Clone, Debug)]
pub struct OutputGuard {
    table: &'static [VarDecl],
    before: Vec<(u32, Value)>,
}

impl OutputGuard {
    /// The guard of a model with the variables `table`.
    pub fn new(table: &'static [VarDecl]) -> Self {
        let start = Values::from_start(table);
        let before = table
            .iter()
            .filter(|decl| decl.causality == Causality::Output)
            .filter_map(|decl| Some((decl.vr, start.get(decl.vr)?.clone())))
            .collect();
        OutputGuard { table, before }
    }

    /// Builds the model from `values` ([`Model::rebuild`] from `previous`, or
    /// [`Model::initialize`]), guarded.
    pub fn build<M: Model>(
        &mut self,
        previous: Option<M>,
        values: &mut Values,
        context: &Context,
    ) -> Result<M, String> {
        self.guarded(
            values,
            |values| {
                match previous {
                    Some(previous) => M::rebuild(previous, values, context),
                    None => M::initialize(values, context),
                }
                .map_err(|e| format!("initialization failed: {e}"))
            },
            |name, x| {
                format!(
                    "initialization left the output {name} = {x}: the model cannot start from \
                     these parameters"
                )
            },
        )
    }

    /// Runs one call of the built model (none: an error), guarded.
    pub fn call<M: Model, T>(
        &mut self,
        model: Option<&mut M>,
        values: &mut Values,
        context: &Context,
        call: impl FnOnce(&mut M, &mut Values, &Context) -> Result<T, ModelError>,
    ) -> Result<T, String> {
        self.guarded(
            values,
            |values| {
                let model = model.ok_or("no model: initialization did not end")?;
                call(model, values, context).map_err(|e| e.to_string())
            },
            |name, x| {
                format!(
                    "the model left the output {name} = {x}: its state is not sound; the \
                     outputs keep their values from before the call"
                )
            },
        )
    }

    /// After a model call (also one that panicked): where it failed and left an output
    /// that is not finite, every output goes back to its value before the call. What a
    /// failed call wrote that is finite (a hardware adapter's `link_ok`, `state_age`) is
    /// kept.
    pub fn keep_outputs_sound(&self, values: &mut Values, failed: bool) {
        if !failed || self.non_finite_output(values).is_none() {
            return;
        }
        for (vr, value) in &self.before {
            values.put(*vr, value.clone());
        }
    }

    /// The call with the outputs noted before and checked after; `left` says what the
    /// call left.
    fn guarded<T>(
        &mut self,
        values: &mut Values,
        call: impl FnOnce(&mut Values) -> Result<T, String>,
        left: impl FnOnce(&str, f64) -> String,
    ) -> Result<T, String> {
        for (vr, saved) in &mut self.before {
            if let Some(value) = values.get(*vr) {
                note(saved, value);
            }
        }
        let result = call(values);
        let non_finite = self.non_finite_output(values);
        self.keep_outputs_sound(values, result.is_err() || non_finite.is_some());
        let value = result?;
        match non_finite {
            Some((name, x)) => Err(left(name, x)),
            None => Ok(value),
        }
    }

    /// The first Real output that is not finite, if any.
    fn non_finite_output(&self, values: &Values) -> Option<(&'static str, f64)> {
        // The outputs are the ones noted before every call, in the table's order.
        self.before
            .iter()
            .find_map(|(vr, _)| match values.get(*vr) {
                Some(Value::Real(x)) if !x.is_finite() => Some((self.table[*vr as usize].name, *x)),
                _ => None,
            })
    }
}

/// Copies `value` into `saved`: in place for the numbers (no drop, no clone: this runs
/// for every output on every call).
#[inline]
fn note(saved: &mut Value, value: &Value) {
    match (saved, value) {
        (Value::Real(s), Value::Real(v)) => *s = *v,
        (Value::Integer(s), Value::Integer(v)) => *s = *v,
        (Value::Boolean(s), Value::Boolean(v)) => *s = *v,
        (saved, value) => saved.clone_from(value),
    }
}
