//! The closed loop as an SSP 1.0 package (System Structure and Parameterization):
//! `WaferStageLoop.ssp`, a zip with `SystemStructure.ssd` and the three FMUs under
//! `resources/`.
//!
//! The system has no connectors of its own: every connection joins two FMU connectors and
//! names both elements (`startElement`, `endElement`), which the Open Simulation
//! Platform's loader (libcosim) requires. Connectors are declared only for the variables
//! the loop uses (every declared input is connected, as fmpy's `simulate_ssp` needs), plus
//! a few outputs worth recording. Each connector carries its type and unit; the SSD's
//! `Units` define those units from the same table as the FMUs' `UnitDefinitions`.
//!
//! No start values are bound in the SSD: the FMUs inside carry them (export with
//! `--config` to change them), so the package runs the same loop as the single archives.
//! The SSD is deterministic (no generation date), and so is the zip.

use super::archive::{zip_entries, ZipEntry};
use crate::description::xml::DefaultExperiment;
use crate::description::{Causality, ModelMeta, VarType, UNITS};
use quick_xml::escape::escape;
use std::fmt::Write as _;

/// File name of the package.
pub const SSP_FILE: &str = "WaferStageLoop.ssp";

/// Name of the system.
pub const SYSTEM_NAME: &str = "WaferStageLoop";

/// The components: (element name, model identifier).
pub const COMPONENTS: [(&str, &str); 3] =
    [("trajectory", "ScanTrajectory"), ("controller", "WaferStageController"), ("plant", "WaferStagePlant")];

/// The connections: (start element, start connector, end element, end connector).
pub const CONNECTIONS: [(&str, &str, &str, &str); 5] = [
    ("trajectory", "position", "controller", "reference_position"),
    ("trajectory", "velocity", "controller", "reference_velocity"),
    ("trajectory", "acceleration", "controller", "reference_acceleration"),
    ("plant", "position_measured", "controller", "position_measured"),
    ("controller", "current", "plant", "current"),
];

/// Outputs declared as connectors although nothing is connected to them, so that
/// masters record them: (element, connector).
pub const RECORDED: [(&str, &str); 3] =
    [("plant", "position"), ("controller", "tracking_error"), ("plant", "applied_current")];

fn connections() -> impl Iterator<Item = (&'static str, &'static str, &'static str, &'static str)> {
    CONNECTIONS.into_iter()
}

fn model_of(element: &str) -> Result<&'static ModelMeta, String> {
    let id = COMPONENTS
        .iter()
        .find(|(e, _)| *e == element)
        .map(|(_, id)| *id)
        .ok_or_else(|| format!("SSP: no component {element}"))?;
    ModelMeta::by_identifier(id).ok_or_else(|| format!("SSP: no model {id}"))
}

/// A connector: its element, variable and kind.
struct Connector {
    name: &'static str,
    kind: &'static str,
    unit: Option<&'static str>,
}

/// The connectors of one element, in the model's declaration order, checked against the
/// model: every connection joins an output to an input of type Real with the same unit.
fn connectors(element: &str) -> Result<Vec<Connector>, String> {
    let model = model_of(element)?;
    let mut names: Vec<&str> = Vec::new();
    for (a, out, b, inp) in connections() {
        let (m_out, m_in) = (model_of(a)?, model_of(b)?);
        let vo = m_out
            .by_name(out)
            .ok_or_else(|| format!("SSP: {} has no variable {out}", m_out.model_identifier))?;
        let vi = m_in
            .by_name(inp)
            .ok_or_else(|| format!("SSP: {} has no variable {inp}", m_in.model_identifier))?;
        if vo.causality != Causality::Output || vi.causality != Causality::Input {
            return Err(format!("SSP: {a}.{out} -> {b}.{inp} must join an output to an input"));
        }
        if vo.ty != VarType::Real || vi.ty != VarType::Real || vo.unit != vi.unit {
            return Err(format!("SSP: {a}.{out} -> {b}.{inp}: types or units differ"));
        }
        if a == element {
            names.push(out);
        }
        if b == element {
            names.push(inp);
        }
    }
    for (e, name) in RECORDED {
        if e == element {
            names.push(name);
        }
    }
    let mut out = Vec::new();
    for v in model.variables {
        if names.contains(&v.name) {
            let kind = match v.causality {
                Causality::Input => "input",
                Causality::Output => "output",
                other => return Err(format!("SSP: {element}.{} is a {} variable", v.name, other.name())),
            };
            out.push(Connector { name: v.name, kind, unit: v.unit });
        }
    }
    Ok(out)
}

/// Path of a component's FMU inside the package.
pub fn fmu_path(model_identifier: &str) -> String {
    format!("resources/{model_identifier}.fmu")
}

/// `SystemStructure.ssd`.
pub fn system_structure(experiment: DefaultExperiment) -> Result<String, String> {
    let e = |t: &str| escape(t).into_owned();
    let mut s = String::with_capacity(8 * 1024);
    s.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(
        s,
        "<ssd:SystemStructureDescription xmlns:ssc=\"http://ssp-standard.org/SSP1/SystemStructureCommon\" \
         xmlns:ssd=\"http://ssp-standard.org/SSP1/SystemStructureDescription\" version=\"1.0\" \
         name=\"{SYSTEM_NAME}\" generationTool=\"wafer-fmu {}\">",
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(
        s,
        "  <ssd:System name=\"{SYSTEM_NAME}\" description=\"{}\">",
        e("Wafer-stage scan: ScanTrajectory -> WaferStageController <-> WaferStagePlant (closed loop, \
           the controller has a one-sample delay and no direct feedthrough)")
    );
    s.push_str("    <ssd:Elements>\n");
    let mut units: Vec<&str> = Vec::new();
    for (element, id) in COMPONENTS {
        let model = model_of(element)?;
        let _ = writeln!(
            s,
            "      <ssd:Component name=\"{element}\" type=\"application/x-fmu-sharedlibrary\" source=\"{}\" \
             implementation=\"CoSimulation\" description=\"{}\">",
            e(&fmu_path(id)),
            e(model.description)
        );
        s.push_str("        <ssd:Connectors>\n");
        for c in connectors(element)? {
            let _ = write!(s, "          <ssd:Connector name=\"{}\" kind=\"{}\">", e(c.name), c.kind);
            match c.unit {
                Some(u) => {
                    let _ = write!(s, "<ssc:Real unit=\"{}\"/>", e(u));
                    if !units.contains(&u) {
                        units.push(u);
                    }
                }
                None => s.push_str("<ssc:Real/>"),
            }
            s.push_str("</ssd:Connector>\n");
        }
        s.push_str("        </ssd:Connectors>\n      </ssd:Component>\n");
    }
    s.push_str("    </ssd:Elements>\n    <ssd:Connections>\n");
    for (a, out, b, inp) in connections() {
        let _ = writeln!(
            s,
            "      <ssd:Connection startElement=\"{a}\" startConnector=\"{out}\" endElement=\"{b}\" endConnector=\"{inp}\"/>"
        );
    }
    s.push_str("    </ssd:Connections>\n  </ssd:System>\n");
    units.sort_unstable();
    s.push_str("  <ssd:Units>\n");
    for unit in UNITS.iter().filter(|u| units.contains(&u.name)) {
        let _ = write!(s, "    <ssc:Unit name=\"{}\"><ssc:BaseUnit", e(unit.name));
        for (b, x) in unit.base {
            let _ = write!(s, " {b}=\"{x}\"");
        }
        s.push_str("/></ssc:Unit>\n");
    }
    s.push_str("  </ssd:Units>\n");
    let _ = writeln!(
        s,
        "  <ssd:DefaultExperiment startTime=\"{:?}\" stopTime=\"{:?}\"/>",
        experiment.start_time, experiment.stop_time
    );
    s.push_str("</ssd:SystemStructureDescription>\n");
    Ok(s)
}

/// The package's bytes: `SystemStructure.ssd`, then each component's archive (given as
/// (model identifier, bytes)) under `resources/`.
pub fn build(fmus: &[(&str, Vec<u8>)], experiment: DefaultExperiment) -> Result<Vec<u8>, String> {
    let mut entries =
        vec![ZipEntry::deflated("SystemStructure.ssd", system_structure(experiment)?.into_bytes())];
    for (_, id) in COMPONENTS {
        let (_, bytes) = fmus
            .iter()
            .find(|(m, _)| *m == id)
            .ok_or_else(|| format!("SSP: the archive of {id} was not built"))?;
        // An .fmu is compressed already: stored as it is.
        entries.push(ZipEntry::stored(&fmu_path(id), bytes.clone()));
    }
    zip_entries(entries)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn experiment() -> DefaultExperiment {
        DefaultExperiment { start_time: 0.0, stop_time: 6.796, step_size: 1e-3 }
    }

    #[test]
    fn every_connection_joins_two_fmu_connectors() {
        let ssd = system_structure(experiment()).unwrap();
        assert_eq!(ssd.matches("<ssd:Connection ").count(), 5);
        assert_eq!(ssd.matches("startElement=\"").count(), 5);
        assert_eq!(ssd.matches("endElement=\"").count(), 5);
        // No connectors at system level: every Connectors block belongs to a Component.
        assert_eq!(ssd.matches("<ssd:Connectors>").count(), 3);
        assert!(ssd.contains(
            "<ssd:Connection startElement=\"controller\" startConnector=\"current\" endElement=\"plant\" endConnector=\"current\"/>"
        ));
        assert!(!ssd.contains("<ssd:Connector name=\"external_force\""));
        assert!(ssd.contains(
            "<ssd:Connector name=\"reference_acceleration\" kind=\"input\"><ssc:Real unit=\"m/s2\"/>"
        ));
        assert!(ssd.contains("<ssc:Unit name=\"m/s2\"><ssc:BaseUnit m=\"1\" s=\"-2\"/></ssc:Unit>"));
        assert!(ssd.contains("stopTime=\"6.796\""));
        assert_eq!(ssd, system_structure(experiment()).unwrap());
    }

    #[test]
    fn every_declared_input_is_connected() {
        for (element, _) in COMPONENTS {
            for c in connectors(element).unwrap() {
                if c.kind == "input" {
                    assert!(
                        connections().any(|(_, _, b, i)| b == element && i == c.name),
                        "{element}.{} is declared but not connected",
                        c.name
                    );
                }
            }
        }
    }

    #[test]
    fn package_layout_is_deterministic() {
        let fmus: Vec<(&str, Vec<u8>)> =
            COMPONENTS.iter().map(|(_, id)| (*id, id.as_bytes().to_vec())).collect();
        let a = build(&fmus, experiment()).unwrap();
        assert_eq!(a, build(&fmus, experiment()).unwrap());
        let mut zip = zip::ZipArchive::new(std::io::Cursor::new(a)).unwrap();
        let names: Vec<String> =
            (0..zip.len()).map(|i| zip.by_index(i).unwrap().name().unwrap().to_string()).collect();
        assert_eq!(
            names,
            [
                "SystemStructure.ssd",
                "resources/ScanTrajectory.fmu",
                "resources/WaferStageController.fmu",
                "resources/WaferStagePlant.fmu"
            ]
        );
        let e = build(&fmus[..2], experiment()).unwrap_err();
        assert!(e.contains("WaferStagePlant"), "{e}");
    }
}
