//! The FMI 3.0 `modelDescription.xml` of a model, from its one variable table, built with
//! the fmi crate's schema types (those fmi-export's derive macro fills).
//!
//! Value references: 0 is `time` (fmi-export's), a table's `vr` is `vr + 1`. The schema's
//! `Float64` carries no `unit` attribute, so each unit is a `Float64Type` of that name in
//! `TypeDefinitions` with the unit, and a variable names it as its `declaredType`: the
//! FMI 3.0 way of giving a variable a unit through its type.

use crate::adapter::Fmi3;
use fmi::schema::fmi3 as schema;
use fmi::schema::utils::AttrList;
use fmi2_cosim::variables::{Causality, Initial, Kind, Start, VarDecl, Variability};
use fmi2_cosim::xml::{initial_dependency_indices, unit_names};
use fmi2_cosim::{units, Model, ModelInfo};

/// The FMI 3.0 value reference of a table's value reference.
pub fn fmi3_vr(vr: u32) -> u32 {
    vr + 1
}

fn causality(c: Causality) -> schema::Causality {
    match c {
        Causality::Parameter => schema::Causality::Parameter,
        Causality::CalculatedParameter => schema::Causality::CalculatedParameter,
        Causality::Input => schema::Causality::Input,
        Causality::Output => schema::Causality::Output,
        Causality::Local => schema::Causality::Local,
        Causality::Independent => schema::Causality::Independent,
    }
}

fn variability(v: Variability) -> schema::Variability {
    match v {
        Variability::Constant => schema::Variability::Constant,
        Variability::Fixed => schema::Variability::Fixed,
        Variability::Tunable => schema::Variability::Tunable,
        Variability::Discrete => schema::Variability::Discrete,
        Variability::Continuous => schema::Variability::Continuous,
    }
}

fn initial(i: Initial) -> schema::Initial {
    match i {
        Initial::Exact => schema::Initial::Exact,
        Initial::Approx => schema::Initial::Approx,
        Initial::Calculated => schema::Initial::Calculated,
    }
}

fn description(v: &VarDecl) -> Option<String> {
    Some(v.description.to_string()).filter(|d| !d.is_empty())
}

/// One variable of the table as FMI 3.0 declares it.
fn variable(v: &VarDecl, vr: u32) -> schema::Variable {
    let (name, desc) = (v.name.to_string(), description(v));
    let (c, var) = (causality(v.causality), variability(v.variability));
    let init = v.initial.map(initial);
    match v.kind {
        Kind::Real => {
            let start = match v.start {
                Some(Start::Real(x)) => Some(vec![x]),
                _ => None,
            };
            let mut f = schema::FmiFloat64::new(name, vr, desc, c, var, start, init);
            f.min = v.min;
            f.max = v.max;
            f.declared_type = v.unit.map(str::to_string);
            schema::Variable::Float64(f)
        }
        Kind::Integer => {
            let start = match v.start {
                Some(Start::Integer(i)) => Some(vec![i]),
                _ => None,
            };
            let mut i = schema::FmiInt32::new(name, vr, desc, c, var, start, init);
            // Integer bounds are whole numbers within i32 by construction (the table's
            // checks).
            i.min = v.min.map(|x| x as i32);
            i.max = v.max.map(|x| x as i32);
            schema::Variable::Int32(i)
        }
        Kind::Boolean => {
            let start = match v.start {
                Some(Start::Boolean(b)) => Some(vec![b]),
                _ => None,
            };
            schema::Variable::Boolean(schema::FmiBoolean::new(name, vr, desc, c, var, start, init))
        }
        Kind::String => {
            let start = match v.start {
                Some(Start::String(s)) => vec![schema::StringStart {
                    value: s.to_string(),
                }],
                _ => Vec::new(),
            };
            schema::Variable::String(schema::FmiString {
                name,
                value_reference: vr,
                description: desc,
                causality: Some(c),
                variability: Some(var),
                start,
                initial: init,
                ..Default::default()
            })
        }
    }
}

/// Appends the table's variables and their structure (outputs, initial unknowns) at
/// value references from `vr_offset` on; returns how many variables it added.
pub fn append_variables(
    info: &ModelInfo,
    variables: &mut schema::ModelVariables,
    structure: &mut schema::ModelStructure,
    vr_offset: u32,
) -> u32 {
    let vr = |v: &VarDecl| v.vr + vr_offset;
    for v in info.variables {
        variables.variables.push(variable(v, vr(v)));
    }
    let unknown = |v: &VarDecl, dependencies: Option<Vec<u32>>| schema::Fmi3Unknown {
        annotations: None,
        value_reference: vr(v),
        dependencies: dependencies.map(AttrList),
        dependencies_kind: None,
    };
    for v in info
        .variables
        .iter()
        .filter(|v| v.causality == Causality::Output)
    {
        // No direct feedthrough: an output changes only in a step, never when an input is
        // set, so it depends on no input at the communication point.
        structure
            .unknowns
            .push(schema::VariableDependency::Output(unknown(
                v,
                Some(Vec::new()),
            )));
    }
    for v in info.variables.iter().filter(|v| v.is_initial_unknown()) {
        // The dependencies' 1-based table indices, as value references.
        let dependencies = initial_dependency_indices(info.variables, v).map(|indices| {
            indices
                .iter()
                .map(|&i| vr(&info.variables[i - 1]))
                .collect()
        });
        structure
            .unknowns
            .push(schema::VariableDependency::InitialUnknown(unknown(
                v,
                dependencies,
            )));
    }
    info.variables.len() as u32
}

/// The units and the one type per unit that the variables declare.
fn units_and_types(info: &ModelInfo) -> (schema::UnitDefinitions, schema::TypeDefinitions) {
    let mut units_out = schema::UnitDefinitions::default();
    let mut types = schema::TypeDefinitions::default();
    for name in unit_names(info) {
        // check_units (in every FMU crate's tests) refuses a unit that does not parse.
        let base = units::parse(name).unwrap_or(units::BaseUnit {
            exponents: [0; 8],
            factor: 1.0,
        });
        let exponent = |i: usize| Some(base.exponents[i]).filter(|e| *e != 0);
        units_out.units.push(schema::Fmi3Unit {
            name: name.to_string(),
            base_unit: Some(schema::BaseUnit {
                kg: exponent(0),
                m: exponent(1),
                s: exponent(2),
                a: exponent(3),
                k: exponent(4),
                mol: exponent(5),
                cd: exponent(6),
                rad: exponent(7),
                factor: Some(base.factor).filter(|f| *f != 1.0),
                offset: None,
            }),
            display_unit: units::display_units(name)
                .into_iter()
                .map(|(display, factor)| schema::DisplayUnit {
                    name: display,
                    factor: Some(factor),
                    ..Default::default()
                })
                .collect(),
            annotations: None,
        });
        types
            .type_definitions
            .push(schema::TypeDefinition::Float64(schema::Float64Type {
                name: name.to_string(),
                unit: Some(name.to_string()),
                ..Default::default()
            }));
    }
    (units_out, types)
}

/// The description of `M` with `token` as its instantiation token; its variables and
/// structure are what fmi-export's instance is told (`time` at 0, then the table).
fn with_token<M: Model>(token: &str) -> String {
    let info = &M::INFO;
    let metadata = <Fmi3<M> as fmi_export::fmi3::Model>::build_toplevel_metadata();
    let (unit_definitions, type_definitions) = units_and_types(info);
    let d = info.default_experiment;
    let description = schema::Fmi3ModelDescription {
        fmi_version: "3.0".to_string(),
        model_name: info.model_name.to_string(),
        instantiation_token: token.to_string(),
        description: Some(info.description.to_string()),
        version: Some(info.version.to_string()),
        generation_tool: Some("kitefmu fmi3-cosim (fmi-export 0.3)".to_string()),
        variable_naming_convention: Some("flat".to_string()),
        co_simulation: Some(schema::Fmi3CoSimulation {
            model_identifier: info.model_identifier.to_string(),
            needs_execution_tool: Some(false),
            can_be_instantiated_only_once_per_process: Some(false),
            // fmi-export has no FMU state yet (its functions are placeholders that panic): off.
            can_get_and_set_fmu_state: Some(false),
            can_serialize_fmu_state: Some(false),
            provides_directional_derivatives: Some(false),
            provides_adjoint_derivatives: Some(false),
            can_handle_variable_communication_step_size: Some(true),
            has_event_mode: Some(false),
            provides_intermediate_update: Some(false),
            might_return_early_from_do_step: Some(false),
            ..Default::default()
        }),
        unit_definitions: Some(unit_definitions).filter(|u| !u.units.is_empty()),
        type_definitions: Some(type_definitions).filter(|t| !t.type_definitions.is_empty()),
        log_categories: Some(schema::LogCategories {
            categories: crate::adapter::LOG_CATEGORIES
                .iter()
                .map(|(name, description)| schema::Category {
                    name: name.to_string(),
                    description: Some(description.to_string()),
                    annotations: None,
                })
                .collect(),
        }),
        default_experiment: Some(schema::DefaultExperiment {
            start_time: Some(d.start_time),
            stop_time: Some(d.stop_time),
            step_size: Some(d.step_size),
            ..Default::default()
        }),
        model_variables: metadata.model_variables,
        model_structure: metadata.model_structure,
        ..Default::default()
    };
    fmi::schema::serialize(&description, false).unwrap_or_default()
}

/// The instantiation token: a hash of the whole description (with an empty token), so
/// any change to a variable, a capability or the version makes a new one.
pub fn token<M: Model>() -> String {
    fmi2_cosim::xml::guid_of(&with_token::<M>(""))
}

/// The complete FMI 3.0 `modelDescription.xml`.
pub fn model_description<M: Model>() -> String {
    with_token::<M>(&token::<M>())
}

#[cfg(test)]
mod tests {
    use super::*;
    use fmi::schema::traits::FmiModelDescription;
    use kite_controller::KiteController;
    use kite_plant::KitePlant;

    /// The description reads back with the fmi crate's own (strict) schema, and says what
    /// the table says: names, value references `vr + 1` after `time`, starts, ranges,
    /// units through the declared types, outputs.
    #[test]
    fn the_description_is_the_table_in_fmi3_terms() {
        check_description::<KitePlant>();
        check_description::<KiteController>();
    }

    fn check_description<M: Model>() {
        let xml = model_description::<M>();
        let md = schema::Fmi3ModelDescription::deserialize(&xml).unwrap();
        assert_eq!(md.fmi_version, "3.0");
        assert_eq!(md.instantiation_token, token::<M>());
        let cs = md.co_simulation.as_ref().unwrap();
        assert_eq!(cs.model_identifier, M::INFO.model_identifier);
        assert_eq!(cs.can_get_and_set_fmu_state, Some(false));
        let types = md.type_definitions.as_ref().unwrap();
        let unit_of = |declared: &str| {
            types.type_definitions.iter().find_map(|t| match t {
                schema::TypeDefinition::Float64(f) if f.name == declared => f.unit.clone(),
                _ => None,
            })
        };
        let table = M::INFO.variables;
        let floats = md.model_variables.float64();
        assert_eq!(floats[0].name, "time");
        for decl in table.iter().filter(|d| d.kind == Kind::Real) {
            let v = floats.iter().find(|v| v.name == decl.name).unwrap();
            assert_eq!(v.value_reference, fmi3_vr(decl.vr), "{}", decl.name);
            assert_eq!(v.min, decl.min, "{}", decl.name);
            assert_eq!(v.max, decl.max, "{}", decl.name);
            let start = match decl.start {
                Some(Start::Real(x)) => Some(vec![x]),
                _ => None,
            };
            assert_eq!(
                v.start.as_ref().map(|s| s.0.clone()),
                start,
                "{}",
                decl.name
            );
            let unit = v.declared_type.as_deref().and_then(unit_of);
            assert_eq!(unit.as_deref(), decl.unit, "{}", decl.name);
        }
        let outputs = md
            .model_structure
            .unknowns
            .iter()
            .filter(|u| matches!(u, schema::VariableDependency::Output(_)))
            .count();
        let declared = table
            .iter()
            .filter(|d| d.causality == Causality::Output)
            .count();
        assert_eq!(outputs, declared);
        // Every variable is there once, by name, with its kind's FMI 3.0 type, its
        // causality and its value reference.
        let all = &md.model_variables;
        assert_eq!(all.len(), table.len() + 1, "time and the table");
        for decl in table {
            let xml_var = all
                .find_by_name(decl.name)
                .unwrap_or_else(|| panic!("{} is missing", decl.name));
            assert_eq!(xml_var.value_reference(), fmi3_vr(decl.vr), "{}", decl.name);
            assert_eq!(
                xml_var.causality(),
                causality(decl.causality),
                "{}",
                decl.name
            );
            let expected = match decl.kind {
                Kind::Real => fmi::schema::fmi3::VariableType::FmiFloat64,
                Kind::Integer => fmi::schema::fmi3::VariableType::FmiInt32,
                Kind::Boolean => fmi::schema::fmi3::VariableType::FmiBoolean,
                Kind::String => fmi::schema::fmi3::VariableType::FmiString,
            };
            assert_eq!(xml_var.data_type(), expected, "{}", decl.name);
        }
    }
}
