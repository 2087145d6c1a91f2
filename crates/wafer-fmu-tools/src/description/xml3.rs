//! Writes an FMI 3.0 `modelDescription.xml` from the same metadata as the FMI 2.0 one
//! ([`super::xml`]): Co-Simulation for every model, and Model Exchange beside it for a
//! model with continuous states (`ModelMeta::states`).
//!
//! What differs from FMI 2.0: `instantiationToken` (the model's GUID) instead of `guid`;
//! one element per type (`<Float64>`, `<Int32>`, `<Boolean>`, `<Enumeration>`) instead of
//! `<ScalarVariable>`; `<EnumerationType>` in TypeDefinitions; the independent variable
//! `time` first; value references unique across all types ([`super::fmi3_vr`]); and
//! ModelStructure listing `<Output>`, `<ContinuousStateDerivative>` and `<InitialUnknown>`
//! by value reference. A state derivative names its state by value reference
//! (`derivative="..."`); the InitialUnknowns add the states and derivatives computed in
//! Initialization Mode (FMI 3.0, section 2.4.8); there are no event indicators (time
//! events only). Outputs and state derivatives list their dependencies as in FMI 2.0
//! ([`super::xml::dependency_attributes`]), and here the trajectory's outputs name the
//! independent variable `time` (value reference 0) they are functions of.
//!
//! A model with clocks (`[[clock]]` in its TOML: the controller's `sample`) declares each as
//! a `<Clock>` after `time`: a constant periodic input clock whose `intervalDecimal` is the
//! value of its interval parameter (the start value, or the exporter's override), with
//! `shiftDecimal="0"`, the same as `intervalCounter / resolution` when that fraction is
//! exact (`supportsFraction`), and `priority="0"` for Scheduled Execution. Its clocked
//! variables name it in `clocks` and are `discrete`; their outputs depend on it. The
//! `<CoSimulation>` element has `hasEventMode="true"`, and a `<ScheduledExecution>` element
//! follows. The output is deterministic.

use super::xml::{dependency_attributes, log_categories_and_experiment, unit_definitions, DefaultExperiment};
use super::{decimal_fraction, fmi3_vr, Causality, Known, ModelMeta, Start, VarType};
use quick_xml::escape::escape;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// Description of the independent variable.
pub const TIME_DESCRIPTION: &str = "Simulation time (the independent variable)";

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
        "<fmiModelDescription fmiVersion=\"3.0\" modelName=\"{id}\" instantiationToken=\"{guid}\" description=\"{desc}\" \
         generationTool=\"{tool}\" variableNamingConvention=\"flat\">",
        id = model.model_identifier,
        guid = model.guid,
        desc = e(model.description),
        tool = super::GENERATION_TOOL,
    );
    if !model.states.is_empty() {
        let _ = writeln!(
            s,
            "  <ModelExchange modelIdentifier=\"{}\" needsExecutionTool=\"false\" canBeInstantiatedOnlyOncePerProcess=\"false\" \
             canGetAndSetFMUState=\"true\" canSerializeFMUState=\"true\" providesDirectionalDerivatives=\"{dd}\" \
             providesAdjointDerivatives=\"{dd}\" providesPerElementDependencies=\"false\" \
             needsCompletedIntegratorStep=\"false\" providesEvaluateDiscreteStates=\"false\"/>",
            model.model_identifier,
            dd = model.directional_derivatives
        );
    }
    let _ = writeln!(
        s,
        "  <CoSimulation modelIdentifier=\"{}\" needsExecutionTool=\"false\" canBeInstantiatedOnlyOncePerProcess=\"false\" \
         canGetAndSetFMUState=\"true\" canSerializeFMUState=\"true\" providesDirectionalDerivatives=\"{dd}\" \
         providesAdjointDerivatives=\"{dd}\" providesPerElementDependencies=\"false\" \
         canHandleVariableCommunicationStepSize=\"true\" maxOutputDerivativeOrder=\"0\" providesIntermediateUpdate=\"false\" \
         mightReturnEarlyFromDoStep=\"false\" canReturnEarlyAfterIntermediateUpdate=\"false\" hasEventMode=\"{events}\" \
         providesEvaluateDiscreteStates=\"false\"/>",
        model.model_identifier,
        dd = model.directional_derivatives,
        events = !model.clocks.is_empty(),
    );
    if !model.clocks.is_empty() {
        let _ = writeln!(
            s,
            "  <ScheduledExecution modelIdentifier=\"{}\" needsExecutionTool=\"false\" canBeInstantiatedOnlyOncePerProcess=\"false\" \
             canGetAndSetFMUState=\"true\" canSerializeFMUState=\"true\" providesDirectionalDerivatives=\"{dd}\" \
             providesAdjointDerivatives=\"{dd}\" providesPerElementDependencies=\"false\"/>",
            model.model_identifier,
            dd = model.directional_derivatives
        );
    }
    s.push_str(&unit_definitions(model, &["s"]));
    if !model.enumerations.is_empty() {
        s.push_str("  <TypeDefinitions>\n");
        for en in model.enumerations {
            let _ = writeln!(
                s,
                "    <EnumerationType name=\"{}\" description=\"{}\">",
                e(en.name),
                e(en.description)
            );
            for (name, value, desc) in en.items {
                let _ = writeln!(
                    s,
                    "      <Item name=\"{}\" value=\"{value}\" description=\"{}\"/>",
                    e(name),
                    e(desc)
                );
            }
            s.push_str("    </EnumerationType>\n");
        }
        s.push_str("  </TypeDefinitions>\n");
    }
    s.push_str(&log_categories_and_experiment(experiment));
    s.push_str("  <ModelVariables>\n");
    let _ = writeln!(
        s,
        "    <Float64 name=\"time\" valueReference=\"{}\" description=\"{TIME_DESCRIPTION}\" causality=\"independent\" variability=\"continuous\" unit=\"s\"/>",
        fmi3_vr::TIME
    );
    for (j, c) in model.clocks.iter().enumerate() {
        let p = &model.variables[c.interval];
        let interval = match overrides.get(p.name).copied().or(p.start) {
            Some(Start::Real(x)) => x,
            Some(Start::Integer(i)) => f64::from(i),
            _ => 0.0,
        };
        let _ = write!(
            s,
            "    <Clock name=\"{}\" valueReference=\"{}\" description=\"{}\" causality=\"input\" variability=\"discrete\" \
             priority=\"{j}\" intervalVariability=\"constant\" intervalDecimal=\"{interval:?}\" shiftDecimal=\"0.0\"",
            e(c.name),
            fmi3_vr::clock(j),
            e(c.description),
        );
        match decimal_fraction(interval) {
            Some((counter, resolution)) => {
                let _ = writeln!(
                    s,
                    " supportsFraction=\"true\" resolution=\"{resolution}\" intervalCounter=\"{counter}\" shiftCounter=\"0\"/>"
                );
            }
            None => s.push_str(" supportsFraction=\"false\"/>\n"),
        }
    }
    for (i, v) in model.variables.iter().enumerate() {
        let _ = write!(
            s,
            "    <{ty} name=\"{}\" valueReference=\"{}\" description=\"{}\" causality=\"{}\" variability=\"{}\"",
            e(v.name),
            v.fmi3_vr(),
            e(v.description),
            v.causality.name(),
            v.fmi3_variability().name(),
            ty = v.fmi3_type(),
        );
        if let Some(init) = v.initial {
            let _ = write!(s, " initial=\"{}\"", init.name());
        }
        if let Some(d) = v.declared_type {
            let _ = write!(s, " declaredType=\"{}\"", e(d));
        }
        if let Some(u) = v.unit {
            let _ = write!(s, " unit=\"{}\"", e(u));
        }
        if let Some(&(state, _)) = model.states.iter().find(|&&(_, d)| d == i) {
            let _ = write!(s, " derivative=\"{}\"", model.variables[state].fmi3_vr());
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
        if let Some(st) = overrides.get(v.name).copied().or(v.start) {
            let _ = write!(s, " start=\"{st}\"");
        }
        if !v.clocks.is_empty() {
            let refs: Vec<String> = v.clocks.iter().map(|&j| fmi3_vr::clock(j).to_string()).collect();
            let _ = write!(s, " clocks=\"{}\"", refs.join(" "));
        }
        s.push_str("/>\n");
    }
    s.push_str("  </ModelVariables>\n  <ModelStructure>\n");
    let vr = |k: Known| {
        Some(match k {
            Known::Time => fmi3_vr::TIME,
            Known::Var(j) => model.variables[j].fmi3_vr(),
            Known::Clock(j) => fmi3_vr::clock(j),
        })
    };
    for v in model.variables.iter().filter(|v| v.causality == Causality::Output) {
        let deps = dependency_attributes(v, vr);
        let _ = writeln!(s, "    <Output valueReference=\"{}\"{deps}/>", v.fmi3_vr());
    }
    for &(_, d) in model.states {
        let v = &model.variables[d];
        let deps = dependency_attributes(v, vr);
        let _ = writeln!(s, "    <ContinuousStateDerivative valueReference=\"{}\"{deps}/>", v.fmi3_vr());
    }
    for i in model.initial_unknowns() {
        let _ = writeln!(s, "    <InitialUnknown valueReference=\"{}\"/>", model.variables[i].fmi3_vr());
    }
    s.push_str("  </ModelStructure>\n</fmiModelDescription>\n");
    s
}
