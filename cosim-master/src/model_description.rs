//! `modelDescription.xml` of an FMI 2.0 FMU, parsed with quick-xml and serde.

use crate::error::{Error, Result};
use serde::Deserialize;
use std::path::Path;

/// The parts of `fmiModelDescription` a co-simulation master needs.
#[derive(Debug, Clone, Deserialize)]
pub struct ModelDescription {
    #[serde(rename = "@fmiVersion")]
    pub fmi_version: String,
    #[serde(rename = "@modelName")]
    pub model_name: String,
    #[serde(rename = "@guid")]
    pub guid: String,
    #[serde(rename = "@description", default)]
    pub description: Option<String>,
    #[serde(rename = "CoSimulation", default)]
    pub co_simulation: Option<CoSimulation>,
    #[serde(rename = "DefaultExperiment", default)]
    pub default_experiment: Option<DefaultExperiment>,
    #[serde(rename = "ModelVariables")]
    pub model_variables: ModelVariables,
}

/// The `CoSimulation` element.
#[derive(Debug, Clone, Deserialize)]
pub struct CoSimulation {
    #[serde(rename = "@modelIdentifier")]
    pub model_identifier: String,
    #[serde(rename = "@canHandleVariableCommunicationStepSize", default)]
    pub can_handle_variable_communication_step_size: bool,
    #[serde(rename = "@canGetAndSetFMUstate", default)]
    pub can_get_and_set_fmu_state: bool,
    #[serde(rename = "@canSerializeFMUstate", default)]
    pub can_serialize_fmu_state: bool,
}

/// The `DefaultExperiment` element.
#[derive(Debug, Clone, Copy, Deserialize)]
pub struct DefaultExperiment {
    #[serde(rename = "@startTime", default)]
    pub start_time: Option<f64>,
    #[serde(rename = "@stopTime", default)]
    pub stop_time: Option<f64>,
    #[serde(rename = "@stepSize", default)]
    pub step_size: Option<f64>,
}

/// The `ModelVariables` element.
#[derive(Debug, Clone, Deserialize)]
pub struct ModelVariables {
    #[serde(rename = "ScalarVariable", default)]
    pub variables: Vec<ScalarVariable>,
}

/// The type element of a variable (its start, bounds and unit).
#[derive(Debug, Clone, Default, Deserialize)]
pub struct TypeAttributes {
    #[serde(rename = "@start", default)]
    pub start: Option<String>,
    #[serde(rename = "@min", default)]
    pub min: Option<String>,
    #[serde(rename = "@max", default)]
    pub max: Option<String>,
    #[serde(rename = "@unit", default)]
    pub unit: Option<String>,
}

/// One `ScalarVariable`.
#[derive(Debug, Clone, Deserialize)]
pub struct ScalarVariable {
    #[serde(rename = "@name")]
    pub name: String,
    #[serde(rename = "@valueReference")]
    pub value_reference: u32,
    #[serde(rename = "@description", default)]
    pub description: Option<String>,
    #[serde(rename = "@causality", default = "local")]
    pub causality: String,
    #[serde(rename = "@variability", default = "continuous")]
    pub variability: String,
    #[serde(rename = "@initial", default)]
    pub initial: Option<String>,
    #[serde(rename = "Real", default)]
    real: Option<TypeAttributes>,
    #[serde(rename = "Integer", default)]
    integer: Option<TypeAttributes>,
    #[serde(rename = "Boolean", default)]
    boolean: Option<TypeAttributes>,
    #[serde(rename = "String", default)]
    string: Option<TypeAttributes>,
    #[serde(rename = "Enumeration", default)]
    enumeration: Option<TypeAttributes>,
}

fn local() -> String {
    "local".into()
}
fn continuous() -> String {
    "continuous".into()
}

/// The type of a variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarType {
    Real,
    Integer,
    Boolean,
    String,
    /// Enumerations are set and read as Integers.
    Enumeration,
}

impl ScalarVariable {
    /// The variable's type; `None` for a variable with no type element.
    pub fn var_type(&self) -> Option<VarType> {
        if self.real.is_some() {
            Some(VarType::Real)
        } else if self.integer.is_some() {
            Some(VarType::Integer)
        } else if self.boolean.is_some() {
            Some(VarType::Boolean)
        } else if self.string.is_some() {
            Some(VarType::String)
        } else if self.enumeration.is_some() {
            Some(VarType::Enumeration)
        } else {
            None
        }
    }

    /// The type element's attributes.
    pub fn attributes(&self) -> TypeAttributes {
        [
            &self.real,
            &self.integer,
            &self.boolean,
            &self.string,
            &self.enumeration,
        ]
        .into_iter()
        .flatten()
        .next()
        .cloned()
        .unwrap_or_default()
    }

    /// Whether this is an output.
    pub fn is_output(&self) -> bool {
        self.causality == "output"
    }
}

impl ModelDescription {
    /// Parses the text of a `modelDescription.xml`.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let md: ModelDescription = quick_xml::de::from_str(text).map_err(|e| Error::Fmu {
            path: path.to_path_buf(),
            message: format!("modelDescription.xml: {e}"),
        })?;
        if md.fmi_version != "2.0" {
            return Err(Error::Fmu {
                path: path.to_path_buf(),
                message: format!(
                    "fmiVersion is \"{}\": this harness runs FMI 2.0 FMUs",
                    md.fmi_version
                ),
            });
        }
        for v in &md.model_variables.variables {
            if v.var_type().is_none() {
                return Err(Error::Fmu {
                    path: path.to_path_buf(),
                    message: format!("variable \"{}\" has no type element", v.name),
                });
            }
        }
        Ok(md)
    }

    /// The variable called `name`.
    pub fn variable(&self, name: &str) -> Option<&ScalarVariable> {
        self.model_variables
            .variables
            .iter()
            .find(|v| v.name == name)
    }

    /// The variable called `name`, or an error that lists the similar names.
    pub fn require(&self, name: &str, component: &str) -> Result<&ScalarVariable> {
        self.variable(name).ok_or_else(|| {
            let names: Vec<&str> = self
                .model_variables
                .variables
                .iter()
                .map(|v| v.name.as_str())
                .collect();
            Error::Usage(format!(
                "component \"{component}\" ({}) has no variable \"{name}\"; it has: {}",
                self.model_name,
                names.join(", ")
            ))
        })
    }

    /// The outputs, in the order of the model description.
    pub fn outputs(&self) -> impl Iterator<Item = &ScalarVariable> {
        self.model_variables
            .variables
            .iter()
            .filter(|v| v.is_output())
    }
}
