//! The importer's reading of an archive's `modelDescription.xml`: what a host needs to
//! check and drive an FMU made by any tool (its FMI version, interfaces, variables with
//! causality, type and unit, its binaries), read without loading the binary.
//!
//! Both FMI 2.0 descriptions (`<ScalarVariable>` with a `<Real>`, `<Integer>`,
//! `<Enumeration>`, `<Boolean>` or `<String>` child) and FMI 3.0 descriptions (one element
//! per variable under `<ModelVariables>`, named by its type: `<Float64>`, `<Int32>`,
//! `<Enumeration>`, `<Boolean>`, ...) are read into the same [`Variable`]s.

use crate::description::Kind;
use quick_xml::events::Event;
use std::io::Read;
use std::path::Path;

/// The two interfaces of FMI 2.0 and 3.0 a host drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interface {
    /// The FMU integrates itself (doStep).
    CoSimulation,
    /// The importer integrates the FMU's derivatives and handles its events.
    ModelExchange,
}

impl Interface {
    /// The interface's name as the standard writes it.
    pub fn name(self) -> &'static str {
        match self {
            Interface::CoSimulation => "Co-Simulation",
            Interface::ModelExchange => "Model Exchange",
        }
    }
}

/// One variable of a foreign or own FMU.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    pub name: String,
    /// `None`: a type the hosts neither read nor write (String; in FMI 3.0 also Float32,
    /// the 8-, 16- and unsigned integers, Binary and Clock). FMI 3.0's Float64 is
    /// [`Kind::Real`]; its Int32, Int64 and Enumeration are [`Kind::Integer`].
    pub kind: Option<Kind>,
    /// The type element as declared: Real, Integer, Enumeration, Boolean or String in FMI
    /// 2.0; Float64, Int32, Int64, Enumeration, Boolean, ... in FMI 3.0.
    pub type_name: String,
    pub value_reference: u32,
    pub causality: String,
    pub variability: String,
    pub unit: Option<String>,
    pub description: Option<String>,
    /// `derivative`: the variable is the derivative of a state, named in FMI 2.0 by its
    /// index (1-based, in the order of the ScalarVariables), in FMI 3.0 by its value
    /// reference.
    pub derivative: Option<u32>,
}

/// The parts of a model description a host uses.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Description {
    pub fmi_version: String,
    pub model_name: String,
    pub guid: String,
    pub description: Option<String>,
    pub generation_tool: Option<String>,
    /// `modelIdentifier` of the `CoSimulation` element.
    pub co_simulation: Option<String>,
    /// `modelIdentifier` of the `ModelExchange` element.
    pub model_exchange: Option<String>,
    /// FMI 3.0: `hasEventMode` of the `CoSimulation` element.
    pub has_event_mode: bool,
    /// FMI 3.0: whether a `ScheduledExecution` element is there.
    pub scheduled_execution: bool,
    /// Model Exchange: whether the FMU needs completedIntegratorStep after every accepted
    /// integrator step (FMI 2.0: `completedIntegratorStepNotNeeded="false"`, the default;
    /// FMI 3.0: `needsCompletedIntegratorStep="true"`, default false).
    pub needs_completed_integrator_step: bool,
    /// Number of event indicators (FMI 2.0: `numberOfEventIndicators`; FMI 3.0: the
    /// `<EventIndicator>` elements of `<ModelStructure>`).
    pub number_of_event_indicators: usize,
    /// Number of continuous states (the `<Derivatives>` unknowns of FMI 2.0, the
    /// `<ContinuousStateDerivative>` elements of FMI 3.0).
    pub number_of_continuous_states: usize,
    /// The value references of the state derivatives, in the order of the state vector.
    pub derivatives: Vec<u32>,
    /// `providesDirectionalDerivative` (FMI 2.0) / `providesDirectionalDerivatives` (FMI
    /// 3.0) of the `ModelExchange` and the `CoSimulation` element.
    pub directional_derivatives_me: bool,
    pub directional_derivatives_cs: bool,
    pub variables: Vec<Variable>,
    /// `DefaultExperiment stepSize`.
    pub default_step: Option<f64>,
    /// `UnitDefinitions`: each unit's name and its `BaseUnit` attributes as written.
    pub units: Vec<(String, Vec<(String, String)>)>,
    /// The `name`s of the `LogCategories`.
    pub log_categories: Vec<String>,
}

/// The log categories the standard names for the statuses a call returns (FMI 2.0,
/// section 2.2.4; FMI 3.0, section 2.4.5): what a host asks an FMU for when it wants its
/// warnings and errors, not its traces.
pub const STATUS_LOG_CATEGORIES: [&str; 5] =
    ["logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal", "logStatusPending"];

impl Description {
    /// The description's log categories among [`STATUS_LOG_CATEGORIES`], in its order.
    pub fn status_log_categories(&self) -> Vec<&str> {
        self.log_categories.iter().map(String::as_str).filter(|c| STATUS_LOG_CATEGORIES.contains(c)).collect()
    }

    /// The Real (Float64) variable with value reference `vr`.
    pub fn real_by_reference(&self, vr: u32) -> Option<&Variable> {
        self.variables.iter().find(|v| v.kind == Some(Kind::Real) && v.value_reference == vr)
    }

    /// The continuous states in the order of the state vector, each with its derivative.
    pub fn states(&self) -> Result<Vec<(&Variable, &Variable)>, String> {
        self.derivatives
            .iter()
            .map(|&vr| {
                let der = self.real_by_reference(vr).ok_or_else(|| {
                    format!("{}: the state derivative with value reference {vr} is no Real variable", self.model_name)
                })?;
                let state = der.derivative.and_then(|k| {
                    if self.is_fmi3() {
                        self.real_by_reference(k)
                    } else {
                        self.variables.get((k as usize).wrapping_sub(1))
                    }
                });
                let state = state.ok_or_else(|| {
                    format!("{}: {} is listed as a state derivative but names no state in its derivative attribute", self.model_name, der.name)
                })?;
                Ok((state, der))
            })
            .collect()
    }

    /// Whether the interface provides directional derivatives.
    pub fn provides_directional_derivatives(&self, interface: Interface) -> bool {
        match interface {
            Interface::ModelExchange => self.directional_derivatives_me,
            Interface::CoSimulation => self.directional_derivatives_cs,
        }
    }

    /// Parses `modelDescription.xml` text.
    pub fn parse(xml: &str) -> Result<Self, String> {
        let mut reader = quick_xml::Reader::from_str(xml);
        let mut d = Description::default();
        let mut current: Option<Variable> = None;
        let mut root_seen = false;
        let mut in_variables = false;
        let mut in_derivatives = false;
        let mut in_log_categories = false;
        let mut indicators_declared = false;
        let provides = |attr: &dyn Fn(&[u8]) -> Option<String>| {
            attr(b"providesDirectionalDerivative")
                .or_else(|| attr(b"providesDirectionalDerivatives"))
                .as_deref()
                == Some("true")
        };
        loop {
            let event =
                reader.read_event().map_err(|e| format!("modelDescription.xml is not valid XML: {e}"))?;
            match event {
                Event::Start(ref e) | Event::Empty(ref e) => {
                    let attr = |name: &[u8]| -> Option<String> {
                        e.attributes()
                            .flatten()
                            .find(|a| a.key.as_ref() == name)
                            .and_then(|a| a.unescape_value().ok().map(|v| v.into_owned()))
                    };
                    match e.name().as_ref() {
                        b"fmiModelDescription" => {
                            root_seen = true;
                            d.fmi_version = attr(b"fmiVersion").unwrap_or_default();
                            d.model_name = attr(b"modelName").unwrap_or_default();
                            d.guid =
                                attr(b"guid").or_else(|| attr(b"instantiationToken")).unwrap_or_default();
                            d.description = attr(b"description");
                            d.generation_tool = attr(b"generationTool");
                            if let Some(n) = attr(b"numberOfEventIndicators").and_then(|n| n.parse().ok()) {
                                d.number_of_event_indicators = n;
                                indicators_declared = true;
                            }
                        }
                        b"ModelVariables" => in_variables = matches!(event, Event::Start(_)),
                        t if in_variables && d.is_fmi3() && current.is_none() => {
                            let type_name = String::from_utf8_lossy(t).into_owned();
                            let kind = match t {
                                b"Float64" => Some(Kind::Real),
                                b"Int32" | b"Int64" | b"Enumeration" => Some(Kind::Integer),
                                b"Boolean" => Some(Kind::Boolean),
                                _ => None,
                            };
                            let name =
                                attr(b"name").ok_or_else(|| format!("a {type_name} variable has no name"))?;
                            let vr = attr(b"valueReference")
                                .and_then(|v| v.parse().ok())
                                .ok_or_else(|| format!("variable {name}: no valid valueReference"))?;
                            let discrete = !matches!(t, b"Float32" | b"Float64");
                            let v = Variable {
                                name,
                                kind,
                                type_name,
                                value_reference: vr,
                                causality: attr(b"causality").unwrap_or_else(|| "local".into()),
                                variability: attr(b"variability").unwrap_or_else(|| {
                                    if discrete { "discrete" } else { "continuous" }.into()
                                }),
                                unit: attr(b"unit"),
                                description: attr(b"description"),
                                derivative: attr(b"derivative").and_then(|v| v.parse().ok()),
                            };
                            if matches!(event, Event::Start(_)) {
                                // Its children (Dimension, Start, Alias) follow; it ends with
                                // the element.
                                current = Some(v);
                            } else {
                                d.variables.push(v);
                            }
                        }
                        b"CoSimulation" => {
                            d.co_simulation = attr(b"modelIdentifier");
                            d.directional_derivatives_cs = provides(&attr);
                            d.has_event_mode = attr(b"hasEventMode").as_deref() == Some("true");
                        }
                        b"ScheduledExecution" => d.scheduled_execution = true,
                        b"ModelExchange" => {
                            d.model_exchange = attr(b"modelIdentifier");
                            d.directional_derivatives_me = provides(&attr);
                            d.needs_completed_integrator_step = if d.is_fmi3() {
                                attr(b"needsCompletedIntegratorStep").as_deref() == Some("true")
                            } else {
                                attr(b"completedIntegratorStepNotNeeded").as_deref() != Some("true")
                            };
                        }
                        b"Derivatives" => in_derivatives = matches!(event, Event::Start(_)),
                        b"LogCategories" => in_log_categories = matches!(event, Event::Start(_)),
                        b"Category" if in_log_categories => {
                            if let Some(name) = attr(b"name") {
                                d.log_categories.push(name);
                            }
                        }
                        b"Unknown" if in_derivatives => {
                            d.number_of_continuous_states += 1;
                            let index: Option<usize> = attr(b"index").and_then(|i| i.parse().ok());
                            if let Some(v) = index.and_then(|i| d.variables.get(i.wrapping_sub(1))) {
                                d.derivatives.push(v.value_reference);
                            }
                        }
                        b"ContinuousStateDerivative" => {
                            d.number_of_continuous_states += 1;
                            if let Some(vr) = attr(b"valueReference").and_then(|v| v.parse().ok()) {
                                d.derivatives.push(vr);
                            }
                        }
                        b"EventIndicator" if !indicators_declared => d.number_of_event_indicators += 1,
                        b"DefaultExperiment" => {
                            d.default_step = attr(b"stepSize").and_then(|s| s.parse().ok())
                        }
                        b"Unit" => d.units.push((attr(b"name").unwrap_or_default(), Vec::new())),
                        b"BaseUnit" => {
                            if let Some((_, base)) = d.units.last_mut() {
                                for a in e.attributes().flatten() {
                                    let value =
                                        a.unescape_value().map(|v| v.into_owned()).unwrap_or_default();
                                    base.push((String::from_utf8_lossy(a.key.as_ref()).into_owned(), value));
                                }
                            }
                        }
                        b"ScalarVariable" => {
                            let name = attr(b"name").ok_or("a ScalarVariable has no name")?;
                            let vr = attr(b"valueReference")
                                .and_then(|v| v.parse().ok())
                                .ok_or_else(|| format!("variable {name}: no valid valueReference"))?;
                            current = Some(Variable {
                                name,
                                kind: None,
                                type_name: String::new(),
                                value_reference: vr,
                                causality: attr(b"causality").unwrap_or_else(|| "local".into()),
                                variability: attr(b"variability").unwrap_or_else(|| "continuous".into()),
                                unit: None,
                                description: attr(b"description"),
                                derivative: None,
                            });
                        }
                        t @ (b"Real" | b"Integer" | b"Enumeration" | b"Boolean" | b"String") => {
                            if let Some(v) = current.as_mut() {
                                v.type_name = String::from_utf8_lossy(t).into_owned();
                                v.kind = match t {
                                    b"Real" => Some(Kind::Real),
                                    b"Boolean" => Some(Kind::Boolean),
                                    b"String" => None,
                                    _ => Some(Kind::Integer),
                                };
                                v.unit = attr(b"unit");
                                v.derivative = attr(b"derivative").and_then(|v| v.parse().ok());
                            }
                        }
                        _ => {}
                    }
                }
                Event::End(ref e) if e.name().as_ref() == b"ModelVariables" => in_variables = false,
                Event::End(ref e) if e.name().as_ref() == b"Derivatives" => in_derivatives = false,
                Event::End(ref e) if e.name().as_ref() == b"LogCategories" => in_log_categories = false,
                Event::End(ref e) if d.is_fmi3() && in_variables => {
                    if let Some(v) = current.take_if(|v| v.type_name.as_bytes() == e.name().as_ref()) {
                        d.variables.push(v);
                    }
                }
                Event::End(ref e) if e.name().as_ref() == b"ScalarVariable" => {
                    if let Some(v) = current.take() {
                        if v.type_name.is_empty() {
                            return Err(format!("variable {} has no type element", v.name));
                        }
                        d.variables.push(v);
                    }
                }
                Event::Eof => break,
                _ => {}
            }
        }
        if !root_seen {
            return Err("modelDescription.xml has no fmiModelDescription element".into());
        }
        Ok(d)
    }

    /// Reads `modelDescription.xml` and the list of entries of an archive, without
    /// unpacking it.
    pub fn read_archive(archive: &Path) -> Result<(Self, Vec<String>), String> {
        let file =
            std::fs::File::open(archive).map_err(|e| format!("cannot open {}: {e}", archive.display()))?;
        Self::read_zip(file, archive)
    }

    /// [`Description::read_archive`] of an archive held in memory.
    pub fn read_archive_bytes(bytes: &[u8], name: &Path) -> Result<(Self, Vec<String>), String> {
        Self::read_zip(std::io::Cursor::new(bytes), name)
    }

    fn read_zip<R: Read + std::io::Seek>(file: R, archive: &Path) -> Result<(Self, Vec<String>), String> {
        let mut zip = zip::ZipArchive::new(file)
            .map_err(|e| format!("{} is not an FMU (not a zip archive: {e})", archive.display()))?;
        let names: Vec<String> = zip
            .file_names()
            .map(|n| n.map(|n| n.into_owned()))
            .collect::<Result<_, _>>()
            .map_err(|e| format!("{}: unreadable entry name: {e}", archive.display()))?;
        super::unpack::check(&mut zip, archive, super::unpack::limits()?)?;
        let mut xml = String::new();
        let entry = zip
            .by_name("modelDescription.xml")
            .map_err(|_| format!("{} is not an FMU: it has no modelDescription.xml", archive.display()))?;
        // No more than its header declares (checked against the limits above).
        let declared = entry.size();
        entry
            .take(declared)
            .read_to_string(&mut xml)
            .map_err(|e| format!("{}: cannot read modelDescription.xml: {e}", archive.display()))?;
        let d = Self::parse(&xml).map_err(|e| format!("{}: {e}", archive.display()))?;
        Ok((d, names))
    }

    /// Whether the description is FMI 3.0 (`fmiVersion="3.0"`, or a later 3.x).
    pub fn is_fmi3(&self) -> bool {
        self.fmi_version.starts_with("3.")
    }

    /// Checks that a host on this platform can run the archive as FMI 2.0 Co-Simulation;
    /// returns its model identifier. `entries` are the archive's file names.
    pub fn check_co_simulation(
        &self,
        entries: &[String],
        platform: &str,
        extension: &str,
    ) -> Result<String, String> {
        self.check_interface("2.0", Interface::CoSimulation, entries, platform, extension)
    }

    /// Checks that a host on this platform can run the archive as Model Exchange of its
    /// FMI version (2.0 or 3.0; `platform` is that version's platform folder); returns the
    /// `<ModelExchange>` model identifier.
    pub fn check_model_exchange(
        &self,
        entries: &[String],
        platform: &str,
        extension: &str,
    ) -> Result<String, String> {
        let version = if self.is_fmi3() { "3.0" } else { "2.0" };
        self.check_interface(version, Interface::ModelExchange, entries, platform, extension)
    }

    /// The interfaces the description declares, in words (for messages): "Co-Simulation
    /// and Model Exchange", "Co-Simulation", "Model Exchange" or "no interface".
    pub fn interfaces(&self) -> &'static str {
        match (self.co_simulation.is_some(), self.model_exchange.is_some()) {
            (true, true) => "Co-Simulation and Model Exchange",
            (true, false) => "Co-Simulation",
            (false, true) => "Model Exchange",
            (false, false) => "no interface",
        }
    }

    /// Checks that a host on this platform can run the archive as FMI 3.0 Co-Simulation
    /// (`platform` is an FMI 3.0 platform tuple such as `x86_64-linux`); returns its model
    /// identifier. `entries` are the archive's file names.
    pub fn check_co_simulation3(
        &self,
        entries: &[String],
        platform: &str,
        extension: &str,
    ) -> Result<String, String> {
        self.check_interface("3.0", Interface::CoSimulation, entries, platform, extension)
    }

    fn check_interface(
        &self,
        version: &str,
        interface: Interface,
        entries: &[String],
        platform: &str,
        extension: &str,
    ) -> Result<String, String> {
        let fits = if version == "2.0" { self.fmi_version == "2.0" } else { self.is_fmi3() };
        if !fits {
            return Err(format!(
                "{} is an FMI {} FMU; expected FMI {version} (fmiVersion=\"{version}\")",
                self.model_name, self.fmi_version
            ));
        }
        if interface == Interface::ModelExchange {
            let Some(id) = self.model_exchange.clone() else {
                return Err(format!(
                    "{} has no Model Exchange interface; expected FMI {version} Model Exchange (a \
                     <ModelExchange> element); it declares {}",
                    self.model_name,
                    self.interfaces()
                ));
            };
            return self.check_binary(&id, entries, platform, extension);
        }
        let Some(id) = self.co_simulation.clone() else {
            return Err(match &self.model_exchange {
                Some(_) => format!(
                    "{} is Model Exchange only; expected FMI {version} Co-Simulation (a <CoSimulation> \
                     element); as a --plant it runs as Model Exchange (--plant-interface me, the default \
                     for such an archive)",
                    self.model_name
                ),
                None => format!("{} declares neither CoSimulation nor ModelExchange", self.model_name),
            });
        };
        self.check_binary(&id, entries, platform, extension)
    }

    fn check_binary(
        &self,
        id: &str,
        entries: &[String],
        platform: &str,
        extension: &str,
    ) -> Result<String, String> {
        let binary = format!("binaries/{platform}/{id}.{extension}");
        if !entries.iter().any(|e| *e == binary) {
            let mut platforms: Vec<&str> = entries
                .iter()
                .filter_map(|e| e.strip_prefix("binaries/"))
                .filter_map(|e| e.split('/').next())
                .filter(|p| !p.is_empty())
                .collect();
            platforms.sort_unstable();
            platforms.dedup();
            // FMI 2.0 names no folder for this platform (aarch64-linux): say where the host
            // looked and why.
            let no_fmi2_folder = !self.is_fmi3()
                && crate::export::Platform::ALL.iter().any(|p| {
                    p.folder_for(crate::description::FmiVersion::V2).is_none()
                        && p.spec().fmi3_folder == platform
                });
            return Err(format!(
                "{} has no binary for this platform: expected {binary}; it has binaries for: {}{}",
                self.model_name,
                if platforms.is_empty() { "none".to_string() } else { platforms.join(", ") },
                if no_fmi2_folder {
                    format!(
                        " (FMI 2.0 names no folder for {platform}, so a host there looks under its FMI 3.0 \
                         tuple; run the FMU's FMI 3.0 version: wafer-fmu export --fmi-version 3 --platforms \
                         {platform})"
                    )
                } else {
                    String::new()
                }
            ));
        }
        Ok(id.to_string())
    }

    /// The `BaseUnit` attributes of unit `name`, when the description defines it.
    pub fn unit(&self, name: &str) -> Option<&[(String, String)]> {
        self.units.iter().find(|(n, _)| n == name).map(|(_, b)| b.as_slice())
    }

    /// The variable named `name`.
    pub fn variable(&self, name: &str) -> Option<&Variable> {
        self.variables.iter().find(|v| v.name == name)
    }

    /// `name [unit], ...` of the variables of one causality, for messages.
    pub fn list(&self, causality: &str) -> String {
        let names: Vec<String> = self
            .variables
            .iter()
            .filter(|v| v.causality == causality)
            .map(|v| match &v.unit {
                Some(u) => format!("{} ({} [{u}])", v.name, v.type_name),
                None => format!("{} ({})", v.name, v.type_name),
            })
            .collect();
        if names.is_empty() {
            "none".into()
        } else {
            names.join(", ")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const XML: &str = r#"<?xml version="1.0"?>
<fmiModelDescription fmiVersion="2.0" modelName="Stage" guid="{abc}" generationTool="pythonfmu">
  <CoSimulation modelIdentifier="Stage"/>
  <UnitDefinitions><Unit name="mm"><BaseUnit m="1" factor="0.001"/></Unit></UnitDefinitions>
  <DefaultExperiment stepSize="0.001"/>
  <ModelVariables>
    <ScalarVariable name="F" valueReference="3" causality="input"><Real unit="N" start="0"/></ScalarVariable>
    <ScalarVariable name="x_mm" valueReference="4" causality="output"><Real unit="mm"/></ScalarVariable>
    <ScalarVariable name="n" valueReference="1" causality="parameter" variability="fixed"><Integer start="2"/></ScalarVariable>
    <ScalarVariable name="tag" valueReference="0" causality="parameter" variability="fixed"><String start="a"/></ScalarVariable>
  </ModelVariables>
</fmiModelDescription>"#;

    #[test]
    fn reads_variables_interfaces_and_checks_the_binary() {
        let d = Description::parse(XML).unwrap();
        assert_eq!((d.fmi_version.as_str(), d.guid.as_str()), ("2.0", "{abc}"));
        assert_eq!(d.co_simulation.as_deref(), Some("Stage"));
        assert_eq!(d.default_step, Some(0.001));
        assert_eq!(
            d.unit("mm").unwrap(),
            [("m".to_string(), "1".to_string()), ("factor".into(), "0.001".into())]
        );
        assert!(d.unit("N").is_none());
        let f = d.variable("F").unwrap();
        assert_eq!(
            (f.kind, f.value_reference, f.causality.as_str(), f.unit.as_deref()),
            (Some(Kind::Real), 3, "input", Some("N"))
        );
        assert_eq!(d.variable("tag").unwrap().kind, None);
        assert_eq!(d.list("output"), "x_mm (Real [mm])");
        let entries = vec!["modelDescription.xml".to_string(), "binaries/win64/Stage.dll".to_string()];
        let e = d.check_co_simulation(&entries, "linux64", "so").unwrap_err();
        assert!(e.contains("expected binaries/linux64/Stage.so") && e.contains("for: win64"), "{e}");
        let entries = vec!["binaries/linux64/Stage.so".to_string()];
        assert_eq!(d.check_co_simulation(&entries, "linux64", "so").unwrap(), "Stage");
        let me = Description { co_simulation: None, model_exchange: Some("Stage".into()), ..d.clone() };
        assert!(me
            .check_co_simulation(&entries, "linux64", "so")
            .unwrap_err()
            .contains("Model Exchange only"));
        let v3 = Description { fmi_version: "3.0".into(), ..d };
        assert!(v3.check_co_simulation(&entries, "linux64", "so").unwrap_err().contains("expected FMI 2.0"));
    }

    const XML3: &str = r#"<?xml version="1.0"?>
<fmiModelDescription fmiVersion="3.0" modelName="Stage3" instantiationToken="{def}">
  <CoSimulation modelIdentifier="Stage3"/>
  <TypeDefinitions>
    <Float64Type name="Force" unit="N"/>
    <EnumerationType name="Mode"><Item name="A" value="1"/></EnumerationType>
  </TypeDefinitions>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="F" valueReference="1000" causality="input" unit="N" start="0"/>
    <Float64 name="v" valueReference="1001" causality="output">
      <Dimension start="3"/>
    </Float64>
    <Int32 name="n" valueReference="2000" causality="parameter" variability="fixed" start="2"/>
    <Enumeration name="mode" valueReference="2001" declaredType="Mode" causality="parameter" variability="fixed" start="1"/>
    <Boolean name="on" valueReference="3000" causality="input" start="false"/>
    <String name="tag" valueReference="4000" causality="parameter" variability="fixed"><Start value="a"/></String>
    <Float32 name="x32" valueReference="4001" causality="output"/>
  </ModelVariables>
  <ModelStructure><Output valueReference="1001"/></ModelStructure>
</fmiModelDescription>"#;

    #[test]
    fn reads_fmi3_variables_and_checks_the_fmi3_binary() {
        let d = Description::parse(XML3).unwrap();
        assert!(d.is_fmi3());
        assert_eq!((d.guid.as_str(), d.co_simulation.as_deref()), ("{def}", Some("Stage3")));
        let names: Vec<&str> = d.variables.iter().map(|v| v.name.as_str()).collect();
        assert_eq!(names, ["time", "F", "v", "n", "mode", "on", "tag", "x32"]);
        let get = |n: &str| d.variable(n).unwrap();
        let summary = |n: &str| {
            let v = get(n);
            (v.kind, v.type_name.as_str(), v.value_reference, v.causality.as_str(), v.variability.as_str())
        };
        assert_eq!(summary("time"), (Some(Kind::Real), "Float64", 0, "independent", "continuous"));
        assert_eq!(summary("F"), (Some(Kind::Real), "Float64", 1000, "input", "continuous"));
        assert_eq!(get("F").unit.as_deref(), Some("N"));
        assert_eq!(summary("v"), (Some(Kind::Real), "Float64", 1001, "output", "continuous"));
        assert_eq!(summary("n"), (Some(Kind::Integer), "Int32", 2000, "parameter", "fixed"));
        assert_eq!(summary("mode"), (Some(Kind::Integer), "Enumeration", 2001, "parameter", "fixed"));
        assert_eq!(summary("on"), (Some(Kind::Boolean), "Boolean", 3000, "input", "discrete"));
        assert_eq!(summary("tag"), (None, "String", 4000, "parameter", "fixed"));
        assert_eq!(summary("x32"), (None, "Float32", 4001, "output", "continuous"));
        let entries = vec!["binaries/x86_64-linux/Stage3.so".to_string()];
        assert_eq!(d.check_co_simulation3(&entries, "x86_64-linux", "so").unwrap(), "Stage3");
        let e = d.check_co_simulation(&entries, "linux64", "so").unwrap_err();
        assert!(e.contains("is an FMI 3.0 FMU; expected FMI 2.0"), "{e}");
        let e =
            d.check_co_simulation3(&["binaries/linux64/Stage3.so".into()], "x86_64-linux", "so").unwrap_err();
        assert!(e.contains("expected binaries/x86_64-linux/Stage3.so") && e.contains("for: linux64"), "{e}");
        let me = Description { co_simulation: None, model_exchange: Some("Stage3".into()), ..d };
        let e = me.check_co_simulation3(&entries, "x86_64-linux", "so").unwrap_err();
        assert!(
            e.contains("Model Exchange only; expected FMI 3.0 Co-Simulation")
                && e.contains("--plant-interface me"),
            "{e}"
        );
        let v2 = Description::parse(XML).unwrap();
        let e = v2.check_co_simulation3(&entries, "x86_64-linux", "so").unwrap_err();
        assert!(e.contains("is an FMI 2.0 FMU; expected FMI 3.0"), "{e}");
    }

    #[test]
    fn an_aarch64_host_looks_under_aarch64_linux_and_says_why_for_fmi2() {
        let two = ["binaries/linux64/Stage.so".to_string(), "binaries/win64/Stage.dll".to_string()];
        let d = Description::parse(XML).unwrap();
        let e = d.check_co_simulation(&two, "aarch64-linux", "so").unwrap_err();
        assert!(
            e.contains("expected binaries/aarch64-linux/Stage.so; it has binaries for: linux64, win64"),
            "{e}"
        );
        assert!(
            e.contains("FMI 2.0 names no folder for aarch64-linux") && e.contains("--fmi-version 3"),
            "{e}"
        );
        // An FMI 2.0 archive that has the folder is run from it; FMI 3.0 needs no hint.
        assert_eq!(
            d.check_co_simulation(&["binaries/aarch64-linux/Stage.so".into()], "aarch64-linux", "so")
                .unwrap(),
            "Stage"
        );
        let d3 = Description::parse(XML3).unwrap();
        let e = d3
            .check_co_simulation3(&["binaries/x86_64-linux/Stage3.so".into()], "aarch64-linux", "so")
            .unwrap_err();
        assert!(
            e.contains("expected binaries/aarch64-linux/Stage3.so; it has binaries for: x86_64-linux"),
            "{e}"
        );
        assert!(!e.contains("names no folder"), "{e}");
        // linux64 on an x86-64 host gets no hint either.
        let e = d.check_co_simulation(&["binaries/win64/Stage.dll".into()], "linux64", "so").unwrap_err();
        assert!(!e.contains("names no folder"), "{e}");
    }
}
