//! SSP 1.0 system structure files (`SystemStructure.ssd`, alone or in an `.ssp` archive):
//! components that reference `.fmu` files, their connectors, connections between them,
//! inline parameter bindings, and the default experiment with the fixed step of the OSP
//! annotation (`osp:FixedStepAlgorithm baseStepSize`, which libcosim reads).
//!
//! Elements are matched by local name, so any namespace prefix works. Parameter bindings
//! may be inline (`ssd:ParameterValues`) or in a `.ssv` file named by `source`. A
//! connection must join declared connectors, from one that is not an input to one that is
//! not an output, as SSP 1.0 requires.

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
    /// `(name, kind)` of its connectors, in file order (`kind`: input, output, parameter...).
    pub connectors: Vec<(String, String)>,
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
    /// The fixed communication step of the OSP annotation of the default experiment.
    pub step: Option<f64>,
    /// The unpacked `.ssp` archive the system was read from, deleted with the last clone.
    unpacked: Option<Unpacked>,
}

/// A temporary folder shared by the clones of a system read from an `.ssp`.
#[derive(Debug, Clone)]
struct Unpacked {
    _dir: std::sync::Arc<tempfile::TempDir>,
}

impl PartialEq for Unpacked {
    /// Where an archive was unpacked does not make two systems differ.
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

/// The most an `.ssp` archive may unpack to \[bytes\]: the FMUs it carries, with room.
const MAX_UNPACKED_BYTES: u64 = 1 << 30;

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

/// Unpacks an `.ssp` archive into a temporary folder, refusing one that would unpack to
/// more than [`MAX_UNPACKED_BYTES`].
fn unpack(path: &Path) -> Result<(tempfile::TempDir, PathBuf), String> {
    let file = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let mut archive =
        zip::ZipArchive::new(file).map_err(|e| format!("not an SSP (zip) archive: {e}"))?;
    let mut total = 0u64;
    for i in 0..archive.len() {
        let entry = archive.by_index(i).map_err(|e| e.to_string())?;
        total = total.saturating_add(entry.size());
    }
    if total > MAX_UNPACKED_BYTES {
        return Err(format!(
            "the archive unpacks to {total} bytes, more than {MAX_UNPACKED_BYTES}"
        ));
    }
    let dir = tempfile::Builder::new()
        .prefix("ssp-")
        .tempdir()
        .map_err(|e| e.to_string())?;
    archive
        .extract(dir.path())
        .map_err(|e| format!("cannot unpack: {e}"))?;
    let ssd = dir.path().join("SystemStructure.ssd");
    if !ssd.is_file() {
        return Err("no SystemStructure.ssd at the archive's root".into());
    }
    Ok((dir, ssd))
}

impl SystemDef {
    /// Reads and checks a system structure file (`.ssd`) or an SSP archive (`.ssp`, whose
    /// `SystemStructure.ssd` names its FMUs under `resources/`).
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let fail = |message: String| Error::System {
            path: path.to_path_buf(),
            message,
        };
        if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("ssp"))
        {
            let (dir, ssd) = unpack(path).map_err(fail)?;
            let text = std::fs::read_to_string(&ssd).map_err(|e| Error::io(&ssd, e))?;
            let mut system = Self::parse(&text, &ssd).map_err(fail)?;
            system.path = path.to_path_buf();
            system.unpacked = Some(Unpacked {
                _dir: std::sync::Arc::new(dir),
            });
            return Ok(system);
        }
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(&text, path).map_err(fail)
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
            step: None,
            unpacked: None,
        };
        let mut systems_seen = 0;
        let mut in_component = false;
        let mut in_experiment = false;
        loop {
            let event = reader.read_event().map_err(|e| format!("XML error: {e}"))?;
            let (e, empty) = match &event {
                Event::Start(e) => (e, false),
                Event::Empty(e) => (e, true),
                Event::End(e) => {
                    match e.local_name().as_ref() {
                        b"Component" => in_component = false,
                        b"DefaultExperiment" => in_experiment = false,
                        _ => {}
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
                        connectors: Vec::new(),
                    });
                    in_component = !empty;
                }
                b"Connector" if in_component => {
                    let connector = (required(e, "name")?, required(e, "kind")?);
                    let component = system
                        .components
                        .last_mut()
                        .ok_or("a connector outside a component")?;
                    component.connectors.push(connector);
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
                    in_experiment = !empty;
                }
                b"FixedStepAlgorithm" if in_experiment => {
                    let step = number(attribute(e, "baseStepSize")?, "baseStepSize")?;
                    if !step.is_some_and(|h| h.is_finite() && h > 0.0) {
                        return Err(format!(
                            "osp:FixedStepAlgorithm needs a baseStepSize > 0, found {step:?}"
                        ));
                    }
                    system.step = step;
                }
                _ => {}
            }
        }
        if system.components.is_empty() {
            return Err("no components".into());
        }
        for c in &system.connections {
            for (element, connector, wrong_kind) in [
                (&c.start_element, &c.start_connector, "input"),
                (&c.end_element, &c.end_connector, "output"),
            ] {
                let component = system
                    .components
                    .iter()
                    .find(|k| &k.name == element)
                    .ok_or_else(|| {
                        format!("a connection names the unknown component \"{element}\"")
                    })?;
                let kind = component
                    .connectors
                    .iter()
                    .find(|(name, _)| name == connector)
                    .map(|(_, kind)| kind)
                    .ok_or_else(|| {
                        format!(
                            "a connection names \"{element}.{connector}\", which the component \
                             does not declare as a connector"
                        )
                    })?;
                if kind == wrong_kind {
                    return Err(format!(
                        "a connection {} the {kind} \"{element}.{connector}\"",
                        if wrong_kind == "input" {
                            "starts at"
                        } else {
                            "ends at"
                        }
                    ));
                }
            }
        }
        Ok(system)
    }
}

/// The system file's text with each component's `source` replaced by `resources/<file>`.
fn with_sources_in_resources(text: &str) -> Result<String, String> {
    use quick_xml::Writer;
    let mut reader = Reader::from_str(text);
    let mut writer = Writer::new(Vec::new());
    let rewrite = |e: &BytesStart| -> Result<BytesStart<'static>, String> {
        let name = String::from_utf8_lossy(e.name().as_ref()).into_owned();
        let mut out = BytesStart::new(name);
        for attr in e.attributes() {
            let attr = attr.map_err(|err| err.to_string())?;
            let value = attr.unescape_value().map_err(|err| err.to_string())?;
            let key = String::from_utf8_lossy(attr.key.as_ref()).into_owned();
            if attr.key.local_name().as_ref() == b"source" {
                let file = Path::new(value.as_ref())
                    .file_name()
                    .ok_or_else(|| format!("the source \"{value}\" names no file"))?;
                let source = format!("resources/{}", file.to_string_lossy());
                out.push_attribute((key.as_str(), source.as_str()));
            } else {
                out.push_attribute((key.as_str(), value.as_ref()));
            }
        }
        Ok(out)
    };
    loop {
        let event = reader.read_event().map_err(|e| format!("XML error: {e}"))?;
        let event = match event {
            Event::Eof => break,
            Event::Start(e) if e.local_name().as_ref() == b"Component" => {
                Event::Start(rewrite(&e)?)
            }
            Event::Empty(e) if e.local_name().as_ref() == b"Component" => {
                Event::Empty(rewrite(&e)?)
            }
            Event::Start(e) | Event::Empty(e)
                if e.local_name().as_ref() == b"ParameterBinding"
                    && attribute(&e, "source")?.is_some() =>
            {
                return Err(
                    "packing parameter bindings from .ssv files is not supported: \
                            give the values inline"
                        .into(),
                );
            }
            other => other,
        };
        writer
            .write_event(event)
            .map_err(|e| format!("cannot write the system: {e}"))?;
    }
    String::from_utf8(writer.into_inner()).map_err(|e| e.to_string())
}

/// Packs the system file `ssd` into the SSP archive `out`: `SystemStructure.ssd` at its
/// root with every component's FMU under `resources/` (`source="resources/<id>.fmu"`).
/// Written to a temporary name and renamed, so a reader never sees half an archive.
pub fn pack(ssd: &Path, out: &Path) -> Result<()> {
    use std::io::Write;
    let fail = |message: String| Error::System {
        path: ssd.to_path_buf(),
        message,
    };
    let system = SystemDef::load(ssd)?;
    let text = std::fs::read_to_string(ssd).map_err(|e| Error::io(ssd, e))?;
    let rewritten = with_sources_in_resources(&text).map_err(fail)?;
    let mut resources: Vec<(String, &Path)> = Vec::new();
    for c in &system.components {
        let name = c
            .source
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .ok_or_else(|| fail(format!("component \"{}\" names no file", c.name)))?;
        match resources.iter().find(|(n, _)| *n == name) {
            Some((_, path)) if *path != c.source.as_path() => {
                return Err(fail(format!(
                    "two different FMUs are called {name}: {} and {}",
                    path.display(),
                    c.source.display()
                )))
            }
            Some(_) => {}
            None => resources.push((name, &c.source)),
        }
    }
    crate::archive::write_whole(out, |zip, partial| {
        let zip_error = crate::archive::zip_error(partial);
        zip.start_file("SystemStructure.ssd", crate::archive::options())
            .map_err(&zip_error)?;
        zip.write_all(rewritten.as_bytes())
            .map_err(|e| Error::io(partial, e))?;
        for (name, path) in resources {
            let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
            // The FMU is a zip archive already: store it as it is.
            let stored =
                crate::archive::options().compression_method(zip::CompressionMethod::Stored);
            zip.start_file(format!("resources/{name}"), stored)
                .map_err(&zip_error)?;
            zip.write_all(&bytes).map_err(|e| Error::io(partial, e))?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const CLOSED_LOOP: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="loop"
    xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon">
  <ssd:System name="loop">
    <ssd:Elements>
      <ssd:Component name="valve" type="application/x-fmu-sharedlibrary" source="fmus/c.fmu">
        <ssd:Connectors><ssd:Connector name="u" kind="output"><ssc:Real/></ssd:Connector></ssd:Connectors>
      </ssd:Component>
      <ssd:Component name="tank" source="fmus/p.fmu">
        <ssd:Connectors><ssd:Connector name="u" kind="input"><ssc:Real/></ssd:Connector></ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="p">
                <ssv:Parameters>
                  <ssv:Parameter name="gain"><ssv:Real value="0.27"/></ssv:Parameter>
                  <ssv:Parameter name="substeps"><ssv:Integer value="4"/></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="valve" startConnector="u" endElement="tank" endConnector="u"/>
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="60">
    <ssd:Annotations>
      <ssc:Annotation type="com.opensimulationplatform">
        <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="0.03"/></osp:Algorithm>
      </ssc:Annotation>
    </ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>"#;

    #[test]
    fn reads_components_in_order_with_bindings_and_connections() {
        let s = SystemDef::parse(CLOSED_LOOP, Path::new("/sys/loop.ssd")).unwrap();
        assert_eq!(s.name, "loop");
        assert_eq!(s.components[0].name, "valve");
        assert_eq!(s.components[0].source, PathBuf::from("/sys/fmus/c.fmu"));
        assert_eq!(
            s.components[1].parameters,
            vec![
                ("gain".to_string(), "0.27".to_string()),
                ("substeps".to_string(), "4".to_string())
            ]
        );
        assert_eq!(s.connections[0].end_connector, "u");
        assert_eq!(s.stop_time, Some(60.0));
        assert_eq!(s.step, Some(0.03));
        assert_eq!(
            s.components[1].connectors,
            vec![("u".to_string(), "input".to_string())]
        );
    }

    #[test]
    fn connections_join_declared_connectors_from_output_to_input() {
        let undeclared = CLOSED_LOOP.replace(
            "startConnector=\"u\" endElement",
            "startConnector=\"v\" endElement",
        );
        let err = SystemDef::parse(&undeclared, Path::new("x.ssd")).unwrap_err();
        assert!(
            err.contains("\"valve.v\"") && err.contains("does not declare"),
            "{err}"
        );
        let backwards =
            CLOSED_LOOP.replace("name=\"u\" kind=\"output\"", "name=\"u\" kind=\"input\"");
        let err = SystemDef::parse(&backwards, Path::new("x.ssd")).unwrap_err();
        assert!(err.contains("starts at the input \"valve.u\""), "{err}");
        let no_step = CLOSED_LOOP.replace("baseStepSize=\"0.03\"", "baseStepSize=\"-1\"");
        let err = SystemDef::parse(&no_step, Path::new("x.ssd")).unwrap_err();
        assert!(err.contains("baseStepSize > 0"), "{err}");
    }

    #[test]
    fn unknown_components_in_connections_are_errors() {
        let bad = CLOSED_LOOP.replace("endElement=\"tank\"", "endElement=\"pump\"");
        let err = SystemDef::parse(&bad, Path::new("x.ssd")).unwrap_err();
        assert!(err.contains("\"pump\""), "{err}");
    }
}
