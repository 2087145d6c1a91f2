//! Writes an FMI 2.0 Co-Simulation `modelDescription.xml` from a model's metadata.
//!
//! The output is deterministic (no generation date), so archives rebuilt from the same
//! inputs are byte-identical. Element order follows the FMI 2.0 schema: CoSimulation,
//! UnitDefinitions, TypeDefinitions, LogCategories, DefaultExperiment, ModelVariables,
//! ModelStructure (Outputs, Derivatives, InitialUnknowns). Each output and state
//! derivative lists the knowns it depends on as its description declares them
//! (`VarMeta::dependencies`, [`dependency_attributes`]): none for the controller (a
//! one-sample delay) and the trajectory (a function of time, which FMI 2.0 cannot name
//! here: the models declare no independent variable); the plant's position and velocity
//! are its states, its reading the sample of the state position, its `applied_current`
//! the saturated input `current`. InitialUnknowns are the outputs and calculated
//! parameters with `initial="calculated"` (and, for Model Exchange, the states and
//! derivatives computed in Initialization Mode), without `dependencies`: each depends on
//! every known of Initialization Mode.

use super::{Causality, Known, ModelMeta, Start, VarMeta, VarType, LOG_CATEGORIES, UNITS};
use quick_xml::escape::escape;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// `DefaultExperiment` of the description.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DefaultExperiment {
    pub start_time: f64,
    pub stop_time: f64,
    pub step_size: f64,
}

/// Renders the description with `overrides` replacing start values by variable name.
/// The caller has validated the overrides (names, types and ranges).
pub fn render(
    model: &ModelMeta,
    overrides: &BTreeMap<String, Start>,
    experiment: Option<DefaultExperiment>,
) -> String {
    let mut s = String::with_capacity(32 * 1024);
    let e = |t: &str| escape(t).into_owned();
    s.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(
        s,
        "<fmiModelDescription fmiVersion=\"2.0\" modelName=\"{id}\" guid=\"{guid}\" description=\"{desc}\" \
         generationTool=\"{tool}\" variableNamingConvention=\"flat\" numberOfEventIndicators=\"0\">",
        id = model.model_identifier,
        guid = model.guid,
        desc = e(model.description),
        tool = super::GENERATION_TOOL,
    );
    if !model.states.is_empty() {
        let _ = writeln!(
            s,
            "  <ModelExchange modelIdentifier=\"{}\" needsExecutionTool=\"false\" completedIntegratorStepNotNeeded=\"true\" \
             canBeInstantiatedOnlyOncePerProcess=\"false\" canNotUseMemoryManagementFunctions=\"true\" \
             canGetAndSetFMUstate=\"true\" canSerializeFMUstate=\"true\" providesDirectionalDerivative=\"{}\"/>",
            model.model_identifier,
            model.directional_derivatives
        );
    }
    let _ = writeln!(
        s,
        "  <CoSimulation modelIdentifier=\"{}\" needsExecutionTool=\"false\" canHandleVariableCommunicationStepSize=\"true\" \
         canInterpolateInputs=\"false\" maxOutputDerivativeOrder=\"0\" canRunAsynchronuously=\"false\" \
         canBeInstantiatedOnlyOncePerProcess=\"false\" canNotUseMemoryManagementFunctions=\"true\" \
         canGetAndSetFMUstate=\"true\" canSerializeFMUstate=\"true\" providesDirectionalDerivative=\"{}\"/>",
        model.model_identifier,
        model.directional_derivatives
    );
    s.push_str(&unit_definitions(model, &[]));
    if !model.enumerations.is_empty() {
        s.push_str("  <TypeDefinitions>\n");
        for en in model.enumerations {
            let _ =
                writeln!(s, "    <SimpleType name=\"{}\" description=\"{}\">", e(en.name), e(en.description));
            s.push_str("      <Enumeration>\n");
            for (name, value, desc) in en.items {
                let _ = writeln!(
                    s,
                    "        <Item name=\"{}\" value=\"{value}\" description=\"{}\"/>",
                    e(name),
                    e(desc)
                );
            }
            s.push_str("      </Enumeration>\n    </SimpleType>\n");
        }
        s.push_str("  </TypeDefinitions>\n");
    }
    s.push_str(&log_categories_and_experiment(experiment));
    s.push_str("  <ModelVariables>\n");
    for (i, v) in model.variables.iter().enumerate() {
        let _ = write!(
            s,
            "    <!-- index {} -->\n    <ScalarVariable name=\"{}\" valueReference=\"{}\" description=\"{}\" causality=\"{}\" variability=\"{}\"",
            i + 1,
            e(v.name),
            v.vr,
            e(v.description),
            v.causality.name(),
            v.variability.name()
        );
        if let Some(init) = v.initial {
            let _ = write!(s, " initial=\"{}\"", init.name());
        }
        s.push_str(">\n      <");
        s.push_str(v.ty.name());
        if let Some(d) = v.declared_type {
            let _ = write!(s, " declaredType=\"{}\"", e(d));
        }
        if let Some(u) = v.unit {
            let _ = write!(s, " unit=\"{}\"", e(u));
        }
        if let Some(&(state, _)) = model.states.iter().find(|&&(_, d)| d == i) {
            let _ = write!(s, " derivative=\"{}\"", state + 1);
        }
        if let Some(n) = v.nominal {
            let _ = write!(s, " nominal=\"{n:?}\"");
        }
        if v.ty != VarType::Boolean {
            let num = |x: f64| -> String {
                if v.ty == VarType::Real {
                    format!("{x:?}")
                } else {
                    format!("{}", x as i64)
                }
            };
            if let Some(m) = v.min {
                let _ = write!(s, " min=\"{}\"", num(m));
            }
            if let Some(m) = v.max {
                let _ = write!(s, " max=\"{}\"", num(m));
            }
        }
        let start = overrides.get(v.name).copied().or(v.start);
        if let Some(st) = start {
            let _ = write!(s, " start=\"{st}\"");
        }
        s.push_str("/>\n    </ScalarVariable>\n");
    }
    s.push_str("  </ModelVariables>\n  <ModelStructure>\n");
    // FMI 2.0 names a known by its index (declaration position + 1); time has none, and
    // FMI 2.0 has no clocks.
    let index = |k: Known| match k {
        Known::Time | Known::Clock(_) => None,
        Known::Var(j) => Some(j as u32 + 1),
    };
    let outputs: Vec<usize> = indices(model, |v| v.causality == Causality::Output);
    if !outputs.is_empty() {
        s.push_str("    <Outputs>\n");
        for &i in &outputs {
            let deps = dependency_attributes(&model.variables[i - 1], index);
            let _ = writeln!(s, "      <Unknown index=\"{i}\"{deps}/>");
        }
        s.push_str("    </Outputs>\n");
    }
    if !model.states.is_empty() {
        s.push_str("    <Derivatives>\n");
        for &(_, d) in model.states {
            let deps = dependency_attributes(&model.variables[d], index);
            let _ = writeln!(s, "      <Unknown index=\"{}\"{deps}/>", d + 1);
        }
        s.push_str("    </Derivatives>\n");
    }
    let initial = model.initial_unknowns();
    if !initial.is_empty() {
        s.push_str("    <InitialUnknowns>\n");
        for i in &initial {
            let _ = writeln!(s, "      <Unknown index=\"{}\"/>", i + 1);
        }
        s.push_str("    </InitialUnknowns>\n");
    }
    s.push_str("  </ModelStructure>\n</fmiModelDescription>\n");
    s
}

/// `<UnitDefinitions>` with the units the model uses (the same in FMI 2.0 and 3.0).
/// `extra` names units used besides the model's variables.
pub(crate) fn unit_definitions(model: &ModelMeta, extra: &[&'static str]) -> String {
    let e = |t: &str| escape(t).into_owned();
    let mut s = String::new();
    let used: Vec<&str> = {
        let mut u: Vec<&str> =
            model.variables.iter().filter_map(|v| v.unit).chain(extra.iter().copied()).collect();
        u.sort_unstable();
        u.dedup();
        u
    };
    if !used.is_empty() {
        s.push_str("  <UnitDefinitions>\n");
        for unit in UNITS.iter().filter(|u| used.contains(&u.name)) {
            let _ = write!(s, "    <Unit name=\"{}\"><BaseUnit", e(unit.name));
            for (b, x) in unit.base {
                let _ = write!(s, " {b}=\"{x}\"");
            }
            s.push_str("/></Unit>\n");
        }
        s.push_str("  </UnitDefinitions>\n");
    }
    s
}

/// `<LogCategories>` and `<DefaultExperiment>` (the same in FMI 2.0 and 3.0).
pub(crate) fn log_categories_and_experiment(experiment: Option<DefaultExperiment>) -> String {
    let mut s = String::from("  <LogCategories>\n");
    for (name, desc) in LOG_CATEGORIES {
        let _ = writeln!(s, "    <Category name=\"{name}\" description=\"{}\"/>", escape(desc));
    }
    s.push_str("  </LogCategories>\n");
    if let Some(x) = experiment {
        let _ = writeln!(
            s,
            "  <DefaultExperiment startTime=\"{:?}\" stopTime=\"{:?}\" stepSize=\"{:?}\"/>",
            x.start_time, x.stop_time, x.step_size
        );
    }
    s
}

/// The ` dependencies="..." dependenciesKind="..."` attributes of the unknown `v` (an
/// output or a state derivative), with each known named by `reference` (in ascending
/// order; a known without a reference is left out); ` dependencies=""` when it depends on
/// none.
pub(crate) fn dependency_attributes(v: &VarMeta, reference: impl Fn(Known) -> Option<u32>) -> String {
    let mut deps: Vec<(u32, &str)> =
        v.dependencies.iter().filter_map(|&(k, kind)| Some((reference(k)?, kind.name()))).collect();
    deps.sort_unstable();
    if deps.is_empty() {
        return " dependencies=\"\"".into();
    }
    let refs: Vec<String> = deps.iter().map(|(r, _)| r.to_string()).collect();
    let kinds: Vec<&str> = deps.iter().map(|&(_, k)| k).collect();
    format!(" dependencies=\"{}\" dependenciesKind=\"{}\"", refs.join(" "), kinds.join(" "))
}

fn indices(model: &ModelMeta, keep: impl Fn(&super::VarMeta) -> bool) -> Vec<usize> {
    model.variables.iter().enumerate().filter(|(_, v)| keep(v)).map(|(i, _)| i + 1).collect()
}
