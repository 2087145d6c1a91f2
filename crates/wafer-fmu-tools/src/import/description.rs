//! The importer's reading of an archive's `modelDescription.xml`: what a host needs to
//! check and drive an FMU made by any tool (its FMI version, interfaces, variables with
//! causality, type and unit, its binaries), read without loading the binary.

use crate::description::Kind;
use quick_xml::events::Event;
use std::io::Read;
use std::path::Path;

/// One variable of a foreign or own FMU.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    pub name: String,
    /// `None`: a String variable (this host neither reads nor writes those).
    pub kind: Option<Kind>,
    /// Real, Integer, Enumeration, Boolean or String, as declared.
    pub type_name: String,
    pub value_reference: u32,
    pub causality: String,
    pub variability: String,
    pub unit: Option<String>,
    pub description: Option<String>,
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
    pub variables: Vec<Variable>,
    /// `DefaultExperiment stepSize`.
    pub default_step: Option<f64>,
    /// `UnitDefinitions`: each unit's name and its `BaseUnit` attributes as written.
    pub units: Vec<(String, Vec<(String, String)>)>,
}

impl Description {
    /// Parses `modelDescription.xml` text.
    pub fn parse(xml: &str) -> Result<Self, String> {
        let mut reader = quick_xml::Reader::from_str(xml);
        let mut d = Description::default();
        let mut current: Option<Variable> = None;
        let mut root_seen = false;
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
                        }
                        b"CoSimulation" => d.co_simulation = attr(b"modelIdentifier"),
                        b"ModelExchange" => d.model_exchange = attr(b"modelIdentifier"),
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
                            }
                        }
                        _ => {}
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
        let mut xml = String::new();
        zip.by_name("modelDescription.xml")
            .map_err(|_| format!("{} is not an FMU: it has no modelDescription.xml", archive.display()))?
            .read_to_string(&mut xml)
            .map_err(|e| format!("{}: cannot read modelDescription.xml: {e}", archive.display()))?;
        let d = Self::parse(&xml).map_err(|e| format!("{}: {e}", archive.display()))?;
        Ok((d, names))
    }

    /// Checks that a host on this platform can run the archive as FMI 2.0 Co-Simulation;
    /// returns its model identifier. `entries` are the archive's file names.
    pub fn check_co_simulation(
        &self,
        entries: &[String],
        platform: &str,
        extension: &str,
    ) -> Result<String, String> {
        if self.fmi_version != "2.0" {
            return Err(format!(
                "{} is an FMI {} FMU; expected FMI 2.0 (fmiVersion=\"2.0\")",
                self.model_name, self.fmi_version
            ));
        }
        let Some(id) = self.co_simulation.clone() else {
            return Err(match &self.model_exchange {
                Some(_) => format!(
                    "{} is Model Exchange only; expected FMI 2.0 Co-Simulation (wrap it first with fmpy's \
                     cswrapper, in fmpy 0.3.27 and older: python -m fmpy.cli add-cswrapper FILE.fmu)",
                    self.model_name
                ),
                None => format!("{} declares neither CoSimulation nor ModelExchange", self.model_name),
            });
        };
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
            return Err(format!(
                "{} has no binary for this platform: expected {binary}; it has binaries for: {}",
                self.model_name,
                if platforms.is_empty() { "none".to_string() } else { platforms.join(", ") }
            ));
        }
        Ok(id)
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
}
