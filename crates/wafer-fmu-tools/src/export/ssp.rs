//! The closed loop as an SSP 1.0 package (System Structure and Parameterization):
//! `WaferStageLoop.ssp`, a zip with `SystemStructure.ssd`, its variants, the parameter
//! sets under `parameters/` and the FMUs under `resources/`.
//!
//! * **Components and connectors** come from each FMU's own `modelDescription.xml` (this
//!   project's archives, or the user's plant): a connector's kind, type (`ssc:Real`,
//!   `ssc:Integer`, `ssc:Boolean`, `ssc:String`) and unit are the variable's; every unit
//!   is defined in `ssd:Units` from the FMU's `UnitDefinitions` (a unit the FMU does not
//!   define is a warning and gets an empty base unit).
//! * **Connections** join two FMU connectors and name both elements (libcosim requires
//!   it); there are no system connectors. A role mapped with a factor (the user's plant
//!   takes a force in N, gives millimetres) becomes the connection's
//!   `ssc:LinearTransformation factor=...` (end = factor x start). Connectors are declared
//!   only for the variables the loop uses, and every declared input is connected (fmpy's
//!   `simulate_ssp` needs that), plus a few outputs worth recording.
//! * **The communication step**: SSP 1.0 has no element for it. The `DefaultExperiment`
//!   carries the annotation OSP tools read (`com.opensimulationplatform`,
//!   `osp:FixedStepAlgorithm baseStepSize`); libcosim uses it. fmpy's `simulate_ssp` reads
//!   no step and must be given `step_size` (its default is stop_time / 100).
//! * **Parameter sets**: `.ssv` files bound with `ssd:ParameterBindings` on the component
//!   they set: the controller's gains (the paper's, and the tuned preset when there is
//!   one) and, with this project's plant, the paper's Case 1 and Case 2 disturbance. One
//!   SSD per combination: `SystemStructure.ssd` (the default: Case 1, the paper's gains),
//!   `Case2_paper.ssd`, `Case1_tuned.ssd`, `Case2_tuned.ssd` (with a foreign plant:
//!   `SystemStructure.ssd` and `Tuned.ssd`). libcosim applies the bindings; fmpy 0.3.32
//!   neither applies bindings nor linear transformations.
//!
//! The SSDs are deterministic (no generation date), and so is the zip.

use super::archive::{zip_entries, ZipEntry};
use crate::description::xml::DefaultExperiment;
use crate::description::Start;
use crate::import::description::Description;
use crate::master::PlantMap;
use quick_xml::escape::escape;
use std::fmt::Write as _;

/// File name of the package.
pub const SSP_FILE: &str = "WaferStageLoop.ssp";

/// Name of the system.
pub const SYSTEM_NAME: &str = "WaferStageLoop";

/// Namespace of the OSP annotations.
pub const OSP_NAMESPACE: &str = "http://opensimulationplatform.com/SSP/OSPAnnotations";

/// One component: its element name, its archive inside the package and its description.
#[derive(Debug, Clone)]
pub struct Component {
    pub element: &'static str,
    pub archive_name: String,
    pub description: Description,
    pub bytes: Vec<u8>,
}

/// A parameter set: an `.ssv` file of values for one component.
#[derive(Debug, Clone, PartialEq)]
pub struct ParameterSet {
    pub element: &'static str,
    /// Path inside the package, e.g. `parameters/controller_paper.ssv`.
    pub file: String,
    pub name: String,
    pub values: Vec<(String, Start)>,
}

/// One SSD of the package and the parameter sets (indices) it binds.
#[derive(Debug, Clone, PartialEq)]
pub struct Variant {
    pub file: String,
    pub description: String,
    pub sets: Vec<usize>,
}

/// Everything the package holds.
#[derive(Debug, Clone)]
pub struct Package {
    /// trajectory, controller, plant.
    pub components: Vec<Component>,
    pub map: PlantMap,
    pub experiment: DefaultExperiment,
    pub sets: Vec<ParameterSet>,
    pub variants: Vec<Variant>,
}

/// A connection: (start element, start connector, end element, end connector, factor).
type Connection = (&'static str, String, &'static str, String, Option<f64>);

impl Package {
    fn component(&self, element: &str) -> Result<&Component, String> {
        self.components
            .iter()
            .find(|c| c.element == element)
            .ok_or_else(|| format!("SSP: no component {element}"))
    }

    /// The loop's connections, with the plant's mapping.
    pub fn connections(&self) -> Vec<Connection> {
        let factor = |f: f64| (f != 1.0).then_some(f);
        let m = &self.map;
        vec![
            ("trajectory", "position".into(), "controller", "reference_position".into(), None),
            ("trajectory", "velocity".into(), "controller", "reference_velocity".into(), None),
            ("trajectory", "acceleration".into(), "controller", "reference_acceleration".into(), None),
            (
                "plant",
                m.position_measured.name.clone(),
                "controller",
                "position_measured".into(),
                factor(m.position_measured.factor),
            ),
            ("controller", "current".into(), "plant", m.current.name.clone(), factor(m.current.factor)),
        ]
    }

    /// Outputs declared as connectors although nothing is connected to them, so that
    /// masters record them.
    fn recorded(&self) -> Vec<(&'static str, String)> {
        let mut v = vec![("controller", "tracking_error".to_string())];
        if let Some(p) = &self.map.position {
            if p.name != self.map.position_measured.name {
                v.push(("plant", p.name.clone()));
            }
        }
        if let Ok(plant) = self.component("plant") {
            if plant.description.variable("applied_current").is_some_and(|v| v.causality == "output") {
                v.push(("plant", "applied_current".into()));
            }
        }
        v
    }

    /// Checks every connection against the FMUs: an output to an input, both Real, the
    /// same unit unless a factor converts between them.
    pub fn check(&self) -> Result<(), String> {
        for (a, out, b, inp, factor) in self.connections() {
            let (ca, cb) = (self.component(a)?, self.component(b)?);
            let vo = ca
                .description
                .variable(&out)
                .ok_or_else(|| format!("SSP: {} has no variable {out}", ca.description.model_name))?;
            let vi = cb
                .description
                .variable(&inp)
                .ok_or_else(|| format!("SSP: {} has no variable {inp}", cb.description.model_name))?;
            if vo.causality != "output" || vi.causality != "input" {
                return Err(format!(
                    "SSP: {a}.{out} ({}) -> {b}.{inp} ({}) must join an output to an input",
                    vo.causality, vi.causality
                ));
            }
            if vo.type_name != "Real" || vi.type_name != "Real" {
                return Err(format!(
                    "SSP: {a}.{out} ({}) -> {b}.{inp} ({}): expected Real on both ends",
                    vo.type_name, vi.type_name
                ));
            }
            if factor.is_none() && vo.unit.is_some() && vi.unit.is_some() && vo.unit != vi.unit {
                return Err(format!(
                    "SSP: {a}.{out} [{}] -> {b}.{inp} [{}]: the units differ; map the role with a factor",
                    vo.unit.as_deref().unwrap_or(""),
                    vi.unit.as_deref().unwrap_or("")
                ));
            }
        }
        for set in &self.sets {
            let c = self.component(set.element)?;
            for (name, value) in &set.values {
                let v = c.description.variable(name).ok_or_else(|| {
                    format!(
                        "SSP: parameter set {}: {} has no variable {name}",
                        set.name, c.description.model_name
                    )
                })?;
                let fits = matches!(
                    (v.type_name.as_str(), value),
                    ("Real", Start::Real(_))
                        | ("Integer", Start::Integer(_))
                        | ("Boolean", Start::Boolean(_))
                );
                if !fits || !matches!(v.causality.as_str(), "parameter" | "input") {
                    return Err(format!(
                        "SSP: parameter set {}: {name} is a {} {} of {}; {value:?} does not fit",
                        set.name, v.type_name, v.causality, c.description.model_name
                    ));
                }
            }
        }
        Ok(())
    }

    /// The connector names of one element, in the FMU's declaration order.
    fn connector_names(&self, element: &str) -> Vec<String> {
        let mut names: Vec<String> = Vec::new();
        for (a, out, b, inp, _) in self.connections() {
            if a == element {
                names.push(out);
            }
            if b == element {
                names.push(inp);
            }
        }
        for (e, n) in self.recorded() {
            if e == element {
                names.push(n);
            }
        }
        names
    }

    /// One SSD, and the warnings about units the FMUs do not define.
    pub fn system_structure(&self, variant: &Variant) -> Result<(String, Vec<String>), String> {
        self.check()?;
        let e = |t: &str| escape(t).into_owned();
        let mut warnings = Vec::new();
        let mut s = String::with_capacity(8 * 1024);
        s.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
        let _ = writeln!(
            s,
            "<ssd:SystemStructureDescription xmlns:ssc=\"http://ssp-standard.org/SSP1/SystemStructureCommon\" \
             xmlns:ssd=\"http://ssp-standard.org/SSP1/SystemStructureDescription\" xmlns:osp=\"{OSP_NAMESPACE}\" \
             version=\"1.0\" name=\"{SYSTEM_NAME}\" generationTool=\"{}\">",
            crate::description::GENERATION_TOOL
        );
        let plant = self.component("plant")?;
        let _ = writeln!(
            s,
            "  <ssd:System name=\"{SYSTEM_NAME}\" description=\"{}\">",
            e(&format!(
                "Wafer-stage scan: ScanTrajectory -> WaferStageController <-> {} (closed loop, the controller \
                 has a one-sample delay and no direct feedthrough). {}",
                plant.description.model_name, variant.description
            ))
        );
        s.push_str("    <ssd:Elements>\n");
        // (unit, base attributes) in first-use order.
        let mut units: Vec<(String, Vec<(String, String)>)> = Vec::new();
        for c in &self.components {
            let d = &c.description;
            let _ = writeln!(
                s,
                "      <ssd:Component name=\"{}\" type=\"application/x-fmu-sharedlibrary\" source=\"resources/{}\" \
                 implementation=\"CoSimulation\" description=\"{}\">",
                c.element,
                e(&c.archive_name),
                e(d.description.as_deref().unwrap_or(&d.model_name))
            );
            s.push_str("        <ssd:Connectors>\n");
            let names = self.connector_names(c.element);
            for v in d.variables.iter().filter(|v| names.contains(&v.name)) {
                let ty = match v.type_name.as_str() {
                    "Real" => "Real",
                    "Integer" | "Enumeration" => "Integer",
                    "Boolean" => "Boolean",
                    _ => "String",
                };
                let _ = write!(
                    s,
                    "          <ssd:Connector name=\"{}\" kind=\"{}\">",
                    e(&v.name),
                    e(&v.causality)
                );
                match (&v.unit, ty) {
                    (Some(u), "Real") => {
                        let _ = write!(s, "<ssc:Real unit=\"{}\"/>", e(u));
                        if !units.iter().any(|(n, _)| n == u) {
                            let base = match d.unit(u) {
                                Some(b) => b.to_vec(),
                                None => {
                                    warnings.push(format!(
                                        "{}.{}: the unit {u:?} has no definition in {}'s UnitDefinitions; \
                                         the SSD defines it without a base unit",
                                        c.element, v.name, d.model_name
                                    ));
                                    Vec::new()
                                }
                            };
                            units.push((u.clone(), base));
                        }
                    }
                    _ => {
                        let _ = write!(s, "<ssc:{ty}/>");
                    }
                }
                s.push_str("</ssd:Connector>\n");
            }
            s.push_str("        </ssd:Connectors>\n");
            let bound: Vec<&ParameterSet> = variant
                .sets
                .iter()
                .filter_map(|&i| self.sets.get(i))
                .filter(|p| p.element == c.element)
                .collect();
            if !bound.is_empty() {
                s.push_str("        <ssd:ParameterBindings>\n");
                for p in bound {
                    let _ = writeln!(s, "          <ssd:ParameterBinding source=\"{}\"/>", e(&p.file));
                }
                s.push_str("        </ssd:ParameterBindings>\n");
            }
            s.push_str("      </ssd:Component>\n");
        }
        s.push_str("    </ssd:Elements>\n    <ssd:Connections>\n");
        for (a, out, b, inp, factor) in self.connections() {
            let head = format!(
                "      <ssd:Connection startElement=\"{a}\" startConnector=\"{}\" endElement=\"{b}\" endConnector=\"{}\"",
                e(&out),
                e(&inp)
            );
            match factor {
                Some(f) => {
                    let _ = writeln!(s, "{head}>\n        <ssc:LinearTransformation factor=\"{f:?}\" offset=\"0.0\"/>\n      </ssd:Connection>");
                }
                None => {
                    let _ = writeln!(s, "{head}/>");
                }
            }
        }
        s.push_str("    </ssd:Connections>\n  </ssd:System>\n");
        if !units.is_empty() {
            units.sort();
            s.push_str("  <ssd:Units>\n");
            for (name, base) in &units {
                let _ = write!(s, "    <ssc:Unit name=\"{}\"><ssc:BaseUnit", e(name));
                for (k, v) in base {
                    let _ = write!(s, " {}=\"{}\"", e(k), e(v));
                }
                s.push_str("/></ssc:Unit>\n");
            }
            s.push_str("  </ssd:Units>\n");
        }
        let x = self.experiment;
        let _ = writeln!(
            s,
            "  <ssd:DefaultExperiment startTime=\"{:?}\" stopTime=\"{:?}\">\n    <ssd:Annotations>\n      \
             <ssc:Annotation type=\"com.opensimulationplatform\">\n        <osp:Algorithm><osp:FixedStepAlgorithm \
             baseStepSize=\"{:?}\"/></osp:Algorithm>\n      </ssc:Annotation>\n    </ssd:Annotations>\n  \
             </ssd:DefaultExperiment>",
            x.start_time, x.stop_time, x.step_size
        );
        s.push_str("</ssd:SystemStructureDescription>\n");
        Ok((s, warnings))
    }

    /// The package's bytes: the SSDs, the parameter sets, then each component's archive
    /// (stored: an .fmu is compressed already); and the warnings.
    pub fn build(&self) -> Result<(Vec<u8>, Vec<String>), String> {
        let mut entries = Vec::new();
        let mut warnings = Vec::new();
        for v in &self.variants {
            let (ssd, w) = self.system_structure(v)?;
            for x in w {
                if !warnings.contains(&x) {
                    warnings.push(x);
                }
            }
            entries.push(ZipEntry::deflated(&v.file, ssd.into_bytes()));
        }
        for p in &self.sets {
            entries.push(ZipEntry::deflated(&p.file, parameter_values(p).into_bytes()));
        }
        for c in &self.components {
            entries.push(ZipEntry::stored(&format!("resources/{}", c.archive_name), c.bytes.clone()));
        }
        Ok((zip_entries(entries)?, warnings))
    }
}

/// An `.ssv` file.
pub fn parameter_values(p: &ParameterSet) -> String {
    let e = |t: &str| escape(t).into_owned();
    let mut s = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(
        s,
        "<ssv:ParameterSet xmlns:ssv=\"http://ssp-standard.org/SSP1/SystemStructureParameterValues\" version=\"1.0\" name=\"{}\">\n  <ssv:Parameters>",
        e(&p.name)
    );
    for (name, value) in &p.values {
        let v = match value {
            Start::Real(x) => format!("<ssv:Real value=\"{x:?}\"/>"),
            Start::Integer(i) => format!("<ssv:Integer value=\"{i}\"/>"),
            Start::Boolean(b) => format!("<ssv:Boolean value=\"{b}\"/>"),
        };
        let _ = writeln!(s, "    <ssv:Parameter name=\"{}\">{v}</ssv:Parameter>", e(name));
    }
    s.push_str("  </ssv:Parameters>\n</ssv:ParameterSet>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    const PLANT: &str = r#"<fmiModelDescription fmiVersion="2.0" modelName="Stage" guid="g">
  <CoSimulation modelIdentifier="Stage"/>
  <UnitDefinitions><Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit></UnitDefinitions>
  <ModelVariables>
    <ScalarVariable name="F" valueReference="0" causality="input"><Real unit="N"/></ScalarVariable>
    <ScalarVariable name="x_mm" valueReference="1" causality="output"><Real unit="mm"/></ScalarVariable>
    <ScalarVariable name="m_kg" valueReference="2" causality="parameter" variability="fixed"><Real start="10"/></ScalarVariable>
  </ModelVariables>
</fmiModelDescription>"#;

    fn ours(id: &str) -> Description {
        let meta = crate::description::ModelMeta::by_identifier(id).unwrap();
        let xml = crate::description::xml::render(meta, &Default::default(), None);
        Description::parse(&xml).unwrap()
    }

    fn package(map: PlantMap, plant: Description) -> Package {
        let c = |element, d: Description| Component {
            element,
            archive_name: format!("{}.fmu", d.model_name),
            description: d,
            bytes: element.as_bytes().to_vec(),
        };
        Package {
            components: vec![
                c("trajectory", ours("ScanTrajectory")),
                c("controller", ours("WaferStageController")),
                c("plant", plant),
            ],
            map,
            experiment: DefaultExperiment { start_time: 0.0, stop_time: 6.796, step_size: 1e-3 },
            sets: vec![ParameterSet {
                element: "controller",
                file: "parameters/controller_paper.ssv".into(),
                name: "paper".into(),
                values: vec![("h2".into(), Start::Real(30.0))],
            }],
            variants: vec![Variant {
                file: "SystemStructure.ssd".into(),
                description: "Case 1".into(),
                sets: vec![0],
            }],
        }
    }

    #[test]
    fn our_loop_joins_fmu_connectors_with_their_types_units_and_the_step() {
        let p = package(PlantMap::ours(), ours("WaferStagePlant"));
        let (ssd, warnings) = p.system_structure(&p.variants[0]).unwrap();
        assert!(warnings.is_empty(), "{warnings:?}");
        assert_eq!(ssd.matches("<ssd:Connection ").count(), 5);
        assert_eq!(ssd.matches("<ssd:Connectors>").count(), 3);
        assert!(!ssd.contains("LinearTransformation"));
        assert!(ssd.contains(
            "<ssd:Connection startElement=\"controller\" startConnector=\"current\" endElement=\"plant\" endConnector=\"current\"/>"
        ));
        assert!(!ssd.contains("<ssd:Connector name=\"external_force\""));
        assert!(ssd.contains(
            "<ssd:Connector name=\"reference_acceleration\" kind=\"input\"><ssc:Real unit=\"m/s2\"/>"
        ));
        assert!(ssd.contains("<ssc:Unit name=\"m/s2\"><ssc:BaseUnit m=\"1\" s=\"-2\"/></ssc:Unit>"));
        assert!(ssd.contains("<osp:FixedStepAlgorithm baseStepSize=\"0.001\"/>"));
        assert!(ssd.contains("stopTime=\"6.796\""));
        assert!(ssd.contains("<ssd:ParameterBinding source=\"parameters/controller_paper.ssv\"/>"));
        assert_eq!(ssd, p.system_structure(&p.variants[0]).unwrap().0);
    }

    #[test]
    fn a_foreign_plant_gets_linear_transformations_and_its_own_units() {
        let map =
            PlantMap::parse(&["current=F*33.2554".into(), "position_measured=x_mm*0.001".into()]).unwrap();
        let p = package(map, Description::parse(PLANT).unwrap());
        let (ssd, warnings) = p.system_structure(&p.variants[0]).unwrap();
        assert!(ssd.contains(
            "endElement=\"plant\" endConnector=\"F\">\n        <ssc:LinearTransformation factor=\"33.2554\" offset=\"0.0\"/>"
        ));
        assert!(ssd.contains("startConnector=\"x_mm\" endElement=\"controller\" endConnector=\"position_measured\">\n        <ssc:LinearTransformation factor=\"0.001\""));
        assert!(ssd.contains("<ssc:Unit name=\"N\"><ssc:BaseUnit kg=\"1\" m=\"1\" s=\"-2\"/></ssc:Unit>"));
        assert!(ssd.contains("<ssc:Unit name=\"mm\"><ssc:BaseUnit/></ssc:Unit>"));
        assert_eq!(warnings.len(), 1);
        assert!(warnings[0].contains("\"mm\" has no definition"), "{warnings:?}");

        // Without factors the units differ: refused.
        let bad = PlantMap::parse(&["current=F".into(), "position_measured=x_mm".into()]).unwrap();
        let e = package(bad, Description::parse(PLANT).unwrap()).check().unwrap_err();
        assert!(e.contains("units differ"), "{e}");
    }

    #[test]
    fn parameter_sets_are_typed_and_checked() {
        let mut p = package(PlantMap::ours(), ours("WaferStagePlant"));
        let ssv = parameter_values(&p.sets[0]);
        assert!(ssv.contains("<ssv:Parameter name=\"h2\"><ssv:Real value=\"30.0\"/></ssv:Parameter>"));
        p.sets[0].values.push(("algorithm".into(), Start::Real(1.0)));
        assert!(p.check().unwrap_err().contains("algorithm"));
    }

    #[test]
    fn package_layout_is_deterministic() {
        let p = package(PlantMap::ours(), ours("WaferStagePlant"));
        let (a, _) = p.build().unwrap();
        assert_eq!(a, p.build().unwrap().0);
        let mut zip = zip::ZipArchive::new(std::io::Cursor::new(a)).unwrap();
        let names: Vec<String> =
            (0..zip.len()).map(|i| zip.by_index(i).unwrap().name().unwrap().to_string()).collect();
        assert_eq!(
            names,
            [
                "SystemStructure.ssd",
                "parameters/controller_paper.ssv",
                "resources/ScanTrajectory.fmu",
                "resources/WaferStageController.fmu",
                "resources/WaferStagePlant.fmu"
            ]
        );
    }
}
