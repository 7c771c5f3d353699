//! SSP 1.0 system structure files (`SystemStructure.ssd`): components that reference
//! `.fmu` files, connections between their variables, and inline parameter bindings.
//!
//! Elements are matched by local name, so any namespace prefix works. Parameter bindings
//! may be inline (`ssd:ParameterValues`) or in a `.ssv` file named by `source`.

use crate::error::{Error, Result};
use quick_xml::events::{BytesStart, Event};
use quick_xml::Reader;
use std::path::{Path, PathBuf};

/// One component of a system.
#[derive(Debug, Clone, PartialEq)]
pub struct ComponentDef {
    pub name: String,
    /// The `.fmu` file, resolved against the system file's folder.
    pub source: PathBuf,
    /// `(variable, value as written)`, in file order.
    pub parameters: Vec<(String, String)>,
}

/// One connection from an output to an input.
#[derive(Debug, Clone, PartialEq)]
pub struct ConnectionDef {
    pub start_element: String,
    pub start_connector: String,
    pub end_element: String,
    pub end_connector: String,
}

/// A system to simulate.
#[derive(Debug, Clone, PartialEq)]
pub struct SystemDef {
    pub name: String,
    /// The system file.
    pub path: PathBuf,
    /// In the order the file lists them: the Gauss-Seidel order.
    pub components: Vec<ComponentDef>,
    pub connections: Vec<ConnectionDef>,
    pub start_time: Option<f64>,
    pub stop_time: Option<f64>,
}

fn attribute(e: &BytesStart, name: &str) -> Result<Option<String>, String> {
    for attr in e.attributes() {
        let attr = attr.map_err(|err| err.to_string())?;
        if attr.key.local_name().as_ref() == name.as_bytes() {
            let value = attr.unescape_value().map_err(|err| err.to_string())?;
            return Ok(Some(value.into_owned()));
        }
    }
    Ok(None)
}

fn required(e: &BytesStart, name: &str) -> Result<String, String> {
    let element = String::from_utf8_lossy(e.local_name().as_ref()).into_owned();
    attribute(e, name)?.ok_or_else(|| format!("<{element}> lacks the attribute \"{name}\""))
}

fn number(text: Option<String>, what: &str) -> Result<Option<f64>, String> {
    text.map(|t| {
        t.trim()
            .parse::<f64>()
            .map_err(|_| format!("{what} = \"{t}\" is not a number"))
    })
    .transpose()
}

const VALUE_ELEMENTS: [&[u8]; 5] = [b"Real", b"Integer", b"Boolean", b"String", b"Enumeration"];

/// Reads the `<Parameter>` elements of SSV text (a file or an inline `ParameterValues`).
fn parse_parameters(
    reader: &mut Reader<&[u8]>,
    until: &[u8],
) -> Result<Vec<(String, String)>, String> {
    let mut out = Vec::new();
    let mut current: Option<String> = None;
    loop {
        match reader.read_event().map_err(|e| e.to_string())? {
            Event::Start(e) | Event::Empty(e) => {
                let name = e.local_name();
                if name.as_ref() == b"Parameter" {
                    current = Some(required(&e, "name")?);
                } else if VALUE_ELEMENTS.contains(&name.as_ref()) {
                    if let Some(param) = &current {
                        out.push((param.clone(), required(&e, "value")?));
                    }
                }
            }
            Event::End(e) if e.local_name().as_ref() == until => return Ok(out),
            Event::End(e) if e.local_name().as_ref() == b"Parameter" => current = None,
            Event::Eof => return Ok(out),
            _ => {}
        }
    }
}

fn read_ssv(path: &Path) -> Result<Vec<(String, String)>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut reader = Reader::from_str(&text);
    parse_parameters(&mut reader, b"ParameterSet").map_err(|e| format!("{}: {e}", path.display()))
}

/// Resolves an SSP `source` URI (a relative path or `file:` URI) against `base`.
fn resolve(base: &Path, source: &str) -> PathBuf {
    let source = source
        .strip_prefix("file://")
        .or_else(|| source.strip_prefix("file:"))
        .unwrap_or(source);
    let path = Path::new(source);
    if path.is_absolute() {
        path.to_path_buf()
    } else {
        base.join(path)
    }
}

impl SystemDef {
    /// Reads and checks a system structure file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(&text, path).map_err(|message| Error::System {
            path: path.to_path_buf(),
            message,
        })
    }

    fn parse(text: &str, path: &Path) -> Result<Self, String> {
        let base = path.parent().unwrap_or(Path::new("."));
        let mut reader = Reader::from_str(text);
        let mut system = SystemDef {
            name: String::new(),
            path: path.to_path_buf(),
            components: Vec::new(),
            connections: Vec::new(),
            start_time: None,
            stop_time: None,
        };
        let mut systems_seen = 0;
        let mut in_component = false;
        loop {
            let event = reader.read_event().map_err(|e| format!("XML error: {e}"))?;
            let (e, empty) = match &event {
                Event::Start(e) => (e, false),
                Event::Empty(e) => (e, true),
                Event::End(e) => {
                    if e.local_name().as_ref() == b"Component" {
                        in_component = false;
                    }
                    continue;
                }
                Event::Eof => break,
                _ => continue,
            };
            match e.local_name().as_ref() {
                b"SystemStructureDescription" => {
                    let version = attribute(e, "version")?.unwrap_or_default();
                    if !version.starts_with("1.") {
                        return Err(format!(
                            "SSP version \"{version}\": this harness reads SSP 1.0"
                        ));
                    }
                    system.name = attribute(e, "name")?.unwrap_or_default();
                }
                b"System" => {
                    systems_seen += 1;
                    if systems_seen > 1 {
                        return Err("nested systems are not supported".into());
                    }
                }
                b"Component" => {
                    let name = required(e, "name")?;
                    if let Some(kind) = attribute(e, "type")? {
                        if kind != "application/x-fmu-sharedlibrary" {
                            return Err(format!(
                                "component \"{name}\" has type \"{kind}\": only FMUs are supported"
                            ));
                        }
                    }
                    if system.components.iter().any(|c| c.name == name) {
                        return Err(format!("two components are called \"{name}\""));
                    }
                    let source = resolve(base, &required(e, "source")?);
                    system.components.push(ComponentDef {
                        name,
                        source,
                        parameters: Vec::new(),
                    });
                    in_component = !empty;
                }
                b"ParameterBinding" if in_component => {
                    let component = system
                        .components
                        .last_mut()
                        .ok_or("binding outside a component")?;
                    if let Some(source) = attribute(e, "source")? {
                        component
                            .parameters
                            .extend(read_ssv(&resolve(base, &source))?);
                    }
                }
                b"ParameterValues" if in_component && !empty => {
                    let parameters = parse_parameters(&mut reader, b"ParameterValues")?;
                    let component = system
                        .components
                        .last_mut()
                        .ok_or("values outside a component")?;
                    component.parameters.extend(parameters);
                }
                b"Connection" => {
                    let connection = ConnectionDef {
                        start_element: attribute(e, "startElement")?.ok_or(
                            "a connection without startElement (system connectors are not supported)",
                        )?,
                        start_connector: required(e, "startConnector")?,
                        end_element: attribute(e, "endElement")?.ok_or(
                            "a connection without endElement (system connectors are not supported)",
                        )?,
                        end_connector: required(e, "endConnector")?,
                    };
                    system.connections.push(connection);
                }
                b"DefaultExperiment" if !in_component => {
                    system.start_time = number(attribute(e, "startTime")?, "startTime")?;
                    system.stop_time = number(attribute(e, "stopTime")?, "stopTime")?;
                }
                _ => {}
            }
        }
        if system.components.is_empty() {
            return Err("no components".into());
        }
        for c in &system.connections {
            for element in [&c.start_element, &c.end_element] {
                if !system.components.iter().any(|k| &k.name == element) {
                    return Err(format!(
                        "a connection names the unknown component \"{element}\""
                    ));
                }
            }
        }
        Ok(system)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CLOSED_LOOP: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="loop"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon">
  <ssd:System name="loop">
    <ssd:Elements>
      <ssd:Component name="controller" type="application/x-fmu-sharedlibrary" source="fmus/c.fmu"/>
      <ssd:Component name="plant" source="fmus/p.fmu">
        <ssd:Connectors><ssd:Connector name="u" kind="input"><ssc:Real/></ssd:Connector></ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="p">
                <ssv:Parameters>
                  <ssv:Parameter name="tau"><ssv:Real value="0.27"/></ssv:Parameter>
                  <ssv:Parameter name="substeps"><ssv:Integer value="4"/></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="controller" startConnector="u" endElement="plant" endConnector="u"/>
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="60"/>
</ssd:SystemStructureDescription>"#;

    #[test]
    fn reads_components_in_order_with_bindings_and_connections() {
        let s = SystemDef::parse(CLOSED_LOOP, Path::new("/sys/loop.ssd")).unwrap();
        assert_eq!(s.name, "loop");
        assert_eq!(s.components[0].name, "controller");
        assert_eq!(s.components[0].source, PathBuf::from("/sys/fmus/c.fmu"));
        assert_eq!(
            s.components[1].parameters,
            vec![
                ("tau".to_string(), "0.27".to_string()),
                ("substeps".to_string(), "4".to_string())
            ]
        );
        assert_eq!(s.connections[0].end_connector, "u");
        assert_eq!(s.stop_time, Some(60.0));
    }

    #[test]
    fn unknown_components_in_connections_are_errors() {
        let bad = CLOSED_LOOP.replace("endElement=\"plant\"", "endElement=\"kite\"");
        let err = SystemDef::parse(&bad, Path::new("x.ssd")).unwrap_err();
        assert!(err.contains("\"kite\""), "{err}");
    }
}
