//! Writes an FMU's `documentation/index.html` from the same metadata as
//! `modelDescription.xml` (the entry point of an archive's documentation in FMI 2.0 and
//! 3.0), for the FMI version of the archive.
//!
//! The page lists every variable with its causality, variability, initial, type, unit,
//! range, start value (with the exporter's overrides applied, exactly as [`super::xml`]
//! writes them) and description; the enumerations, the units, the default experiment and
//! the log categories; the model's equations and the deviations from the paper; and a
//! usage snippet for fmpy generated from the model's inputs and outputs.
//!
//! The prose (equations, deviations) has one copy: the model's sections of `docs/model.md`
//! ([`MODEL_REFERENCE`], [`SECTIONS`]), included here with `include_str!` and rendered by
//! the Markdown subset of [`markdown`]. All text is escaped.
//!
//! The page is self-contained and static: inline CSS, no scripts, no external resources,
//! links only to anchors within the page. It is well-formed XML as well as HTML5 (void
//! elements are self-closed), so XML and HTML parsers both read it. The output is
//! deterministic (no date), so archives rebuilt from the same inputs stay byte-identical.

use super::xml::DefaultExperiment;
use super::LOG_CATEGORIES;
use super::{fmi3_vr, Causality, FmiVersion, Known, ModelMeta, Start, VarMeta, VarType, UNITS};
use quick_xml::escape::escape;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// Path of the page inside an archive.
pub const DOCUMENTATION_FILE: &str = "documentation/index.html";

/// The model reference, `docs/model.md`: the one copy of the equations, the semantics and
/// the deviations from the paper. Each page includes the sections of its model
/// ([`SECTIONS`]) and the deviations (§8).
pub const MODEL_REFERENCE: &str = include_str!("../../../../docs/model.md");

/// The sections of [`MODEL_REFERENCE`] on each model's page, by number ("2" is a chapter
/// with its subsections, "1.4" one subsection); every page also gets §8, the deviations.
pub const SECTIONS: [(&str, &[&str]); 4] = [
    ("ScanTrajectory", &["3", "1.4"]),
    ("WaferStagePlant", &["2", "1.2", "1.4"]),
    ("WaferStageController", &["4", "5", "1.2", "1.4"]),
    ("WaferStageTestbed", &["1.1", "1.3", "1.4"]),
];

/// The number of the deviations chapter of [`MODEL_REFERENCE`].
const DEVIATIONS: &str = "8";

/// The section `number` of the reference `doc` (from its heading to the next heading of
/// the same or a higher level), as a chapter: a subsection's heading becomes a chapter
/// heading. `None` when the reference has no such section.
pub fn section<'a>(doc: &'a str, number: &str) -> Option<String> {
    let chapter = !number.contains('.');
    let (mark, head) =
        if chapter { ("## ", format!("## {number}. ")) } else { ("### ", format!("### {number} ")) };
    let start = doc.lines().position(|l| l.starts_with(&head))?;
    let lines: Vec<&'a str> = doc.lines().collect();
    let end = lines[start + 1..]
        .iter()
        .position(|l| l.starts_with("## ") || (!chapter && l.starts_with(mark)))
        .map_or(lines.len(), |k| start + 1 + k);
    let mut text = String::new();
    for (k, l) in lines[start..end].iter().enumerate() {
        if k == 0 && !chapter {
            text.push_str(&l.replacen("### ", "## ", 1));
        } else {
            text.push_str(l);
        }
        text.push('\n');
    }
    Some(text)
}

/// The sections of a model that [`SECTIONS`] does not list: the overview of the models and
/// the communication points.
const OVERVIEW: &[&str] = &["1.1", "1.4"];

/// The prose of a model's page: its sections of the reference, then the deviations.
pub fn prose(model_identifier: &str) -> Option<String> {
    let numbers = SECTIONS.iter().find(|(id, _)| *id == model_identifier).map_or(OVERVIEW, |(_, n)| *n);
    let mut text = String::new();
    for n in numbers.iter().copied().chain([DEVIATIONS]) {
        // SECTIONS names sections of MODEL_REFERENCE; a test checks that each exists.
        text.push_str(&section(MODEL_REFERENCE, n).unwrap_or_default());
        text.push('\n');
    }
    Some(text)
}

const STYLE: &str = "\
body { font-family: system-ui, -apple-system, 'Segoe UI', Roboto, Helvetica, Arial, sans-serif; \
margin: 2em auto; max-width: 92em; padding: 0 1em; color: #1b1b1b; line-height: 1.45; }
h1 { font-size: 1.7em; margin-bottom: 0.2em; }
h2 { font-size: 1.3em; margin-top: 1.8em; border-bottom: 1px solid #ccc; padding-bottom: 0.2em; }
h3 { font-size: 1.1em; margin-top: 1.4em; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.5em; text-align: left; vertical-align: top; }
th { background: #f0f0f0; }
td.num { font-family: ui-monospace, Consolas, monospace; white-space: nowrap; }
td.desc { min-width: 12em; }
div.wide { overflow-x: auto; }
#variable-table { font-size: 0.82em; width: 100%; }
#variable-table code { overflow-wrap: anywhere; }
#variable-table td.start { white-space: normal; }
#variable-table td.num { white-space: normal; overflow-wrap: anywhere; }
tr.override td.start { background: #fff4d6; }
code, pre { font-family: ui-monospace, Consolas, 'DejaVu Sans Mono', monospace; font-size: 0.92em; }
pre { background: #f6f6f6; border: 1px solid #ddd; padding: 0.7em; white-space: pre-wrap; overflow-wrap: anywhere; }
nav ul { columns: 3; list-style: none; padding-left: 0; }
dl.facts { display: grid; grid-template-columns: max-content auto; gap: 0.2em 1em; }
dl.facts dt { font-weight: 600; }
dl.facts dd { margin: 0; }
.note { color: #555; font-size: 0.9em; }
";

fn esc(text: &str) -> String {
    escape(text).into_owned()
}

/// A number as `modelDescription.xml` writes it (`min`, `max`).
fn number(v: &VarMeta, x: f64) -> String {
    if v.ty == VarType::Real {
        format!("{x:?}")
    } else {
        format!("{}", x as i64)
    }
}

/// The start value as `modelDescription.xml` writes it, with overrides applied.
pub fn start_text(v: &VarMeta, overrides: &BTreeMap<String, Start>) -> Option<String> {
    overrides.get(v.name).copied().or(v.start).map(|s| s.to_string())
}

fn enum_item(model: &ModelMeta, v: &VarMeta, value: Start) -> Option<&'static str> {
    let (Some(ty), Start::Integer(i)) = (v.declared_type, value) else {
        return None;
    };
    let en = model.enumerations.iter().find(|e| e.name == ty)?;
    en.items.iter().find(|(_, x, _)| *x == i64::from(i)).map(|(name, _, _)| *name)
}

/// Renders the page of an FMI 2.0 archive; `overrides` replace start values by variable
/// name, as in [`super::xml::render`].
pub fn render(
    model: &ModelMeta,
    overrides: &BTreeMap<String, Start>,
    experiment: Option<DefaultExperiment>,
) -> String {
    render_for(model, overrides, experiment, FmiVersion::V2, &[])
}

/// Renders the page of an archive of FMI `version` (its value references, binaries and
/// function names). `notices` are the model's warnings about its start values (gains
/// outside a theorem's conditions), shown in a section of their own after the summary.
pub fn render_for(
    model: &ModelMeta,
    overrides: &BTreeMap<String, Start>,
    experiment: Option<DefaultExperiment>,
    version: FmiVersion,
    notices: &[String],
) -> String {
    let id = model.model_identifier;
    let mut s = String::with_capacity(64 * 1024);
    s.push_str("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\" />\n");
    s.push_str("<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\" />\n");
    let _ = writeln!(s, "<title>{id}: FMU documentation</title>");
    let _ = writeln!(s, "<style>\n{STYLE}</style>\n</head>\n<body>");
    let _ = writeln!(s, "<h1>{id}</h1>\n<p>{}</p>", inline(model.description));

    let text = prose(id);
    let mut headings: Vec<Heading> = Vec::new();
    let prose_html = text.map(|t| markdown(&t, &mut headings)).unwrap_or_default();
    let has_inputs = model.variables.iter().any(|v| v.causality == Causality::Input);
    let has_outputs = model.variables.iter().any(|v| v.causality == Causality::Output);
    // (anchor, title as HTML): the prose's headings keep their inline code and bold.
    let mut toc: Vec<(String, String)> = vec![("facts".into(), "Summary".into())];
    if !notices.is_empty() {
        toc.push(("notices".into(), "Notices".into()));
    }
    if has_inputs || has_outputs {
        toc.push(("interface".into(), "Inputs and outputs".into()));
    }
    toc.push(("variables".into(), "Variables".into()));
    if !model.enumerations.is_empty() {
        toc.push(("types".into(), "Types".into()));
    }
    toc.push(("units".into(), "Units".into()));
    toc.extend(headings.iter().filter(|h| h.level == 2).map(|h| (h.id.clone(), inline(&h.title))));
    toc.push(("usage".into(), "Usage with fmpy".into()));
    toc.push(("logging".into(), "Log categories".into()));
    s.push_str("<nav>\n<ul>\n");
    for (anchor, title) in &toc {
        let _ = writeln!(s, "<li><a href=\"#{anchor}\">{title}</a></li>");
    }
    s.push_str("</ul>\n</nav>\n");

    facts(&mut s, model, experiment, version);
    if !notices.is_empty() {
        let exit = match version {
            FmiVersion::V2 => "fmi2ExitInitializationMode",
            FmiVersion::V3 => "fmi3ExitInitializationMode",
        };
        let _ = writeln!(
            s,
            "<h2 id=\"notices\">Notices</h2>\n<p>The start values of this archive are legal, but the \
             model notes the following. Each notice is also passed to the host's logger, with the \
             warning status and the category <code>logStatusWarning</code>, when <code>{exit}</code> \
             runs; the call itself returns OK.</p>\n<ul class=\"notices\">"
        );
        for n in notices {
            let _ = writeln!(s, "<li>{}</li>", esc(n));
        }
        s.push_str("</ul>\n");
    }
    if has_inputs || has_outputs {
        interface(&mut s, model);
    }
    variables(&mut s, model, overrides, version);
    if !model.enumerations.is_empty() {
        s.push_str("<h2 id=\"types\">Types</h2>\n");
        for en in model.enumerations {
            let _ = writeln!(
                s,
                "<h3>Enumeration {}</h3>\n<p>{}</p>\n<table>\n<tr><th>item</th><th>value</th><th>description</th></tr>",
                esc(en.name),
                inline(en.description)
            );
            for (name, value, desc) in en.items {
                let _ = writeln!(
                    s,
                    "<tr><td><code>{}</code></td><td class=\"num\">{value}</td><td>{}</td></tr>",
                    esc(name),
                    esc(desc)
                );
            }
            s.push_str("</table>\n");
        }
    }
    units(&mut s, model);
    s.push_str(&prose_html);
    usage(&mut s, model, overrides, experiment, version);
    s.push_str(match version {
        FmiVersion::V2 => "<h2 id=\"logging\">Log categories</h2>\n<p>Accepted by <code>fmi2SetDebugLogging</code>; the FMU calls the logger with the format <code>\"%s\"</code> and one message.</p>\n<table>\n<tr><th>category</th><th>what is logged</th></tr>\n",
        FmiVersion::V3 => "<h2 id=\"logging\">Log categories</h2>\n<p>Accepted by <code>fmi3SetDebugLogging</code>; the FMU calls <code>logMessage</code> with the category and one message, which starts with the instance name in brackets.</p>\n<table>\n<tr><th>category</th><th>what is logged</th></tr>\n",
    });
    for (name, desc) in LOG_CATEGORIES {
        let _ = writeln!(s, "<tr><td><code>{name}</code></td><td>{}</td></tr>", esc(desc));
    }
    s.push_str("</table>\n");
    let _ = writeln!(
        s,
        "<p class=\"note\">Generated by wafer-fmu {} from the same metadata as this archive's modelDescription.xml.</p>",
        env!("CARGO_PKG_VERSION")
    );
    s.push_str("</body>\n</html>\n");
    match version {
        FmiVersion::V2 => s,
        // The prose and the variable descriptions speak of the FMI 2.0 names.
        FmiVersion::V3 => [
            (
                "<code>fmi2Instantiate</code> selects the model by its GUID",
                "<code>fmi3InstantiateCoSimulation</code> selects the model by its instantiation token",
            ),
            ("fmi2SetFMUstate", "fmi3SetFMUState"),
            ("fmi2ExitInitializationMode", "fmi3ExitInitializationMode"),
            ("fmi2Error", "fmi3Error"),
            ("fmi2Warning", "fmi3Warning"),
        ]
        .iter()
        .fold(s, |s, (a, b)| s.replace(a, b)),
    }
}

fn facts(s: &mut String, model: &ModelMeta, experiment: Option<DefaultExperiment>, version: FmiVersion) {
    s.push_str("<h2 id=\"facts\">Summary</h2>\n<dl class=\"facts\">\n");
    let mut row = |k: &str, v: String| {
        let _ = writeln!(s, "<dt>{k}</dt><dd>{v}</dd>");
    };
    let clocked = version == FmiVersion::V3 && !model.clocks.is_empty();
    let interfaces = match (model.states.is_empty(), clocked) {
        (true, false) => "Co-Simulation",
        (false, false) => "Co-Simulation and Model Exchange",
        (true, true) => "Co-Simulation (with or without Event Mode) and Scheduled Execution",
        (false, true) => "Co-Simulation (with or without Event Mode), Model Exchange and Scheduled Execution",
    };
    row("FMI", format!("{}, {interfaces}", version.text()));
    if clocked {
        row("clocks", clocks_sentence(model));
    }
    row("modelIdentifier", format!("<code>{}</code>", esc(model.model_identifier)));
    row(
        if version == FmiVersion::V2 { "GUID" } else { "instantiationToken" },
        format!("<code>{}</code>", esc(model.guid)),
    );
    row("generationTool", super::GENERATION_TOOL.to_string());
    if let Some(x) = experiment {
        row(
            "DefaultExperiment",
            format!(
                "startTime = {:?} s, stopTime = {:?} s, stepSize = {:?} s",
                x.start_time, x.stop_time, x.step_size
            ),
        );
    }
    row(
        "capabilities",
        "variable communication step size; get, set and serialize FMU state; many instances per process; \
         no directional derivatives"
            .into(),
    );
    let instantiate = match version {
        FmiVersion::V2 => "fmi2Instantiate",
        FmiVersion::V3 => "fmi3InstantiateCoSimulation",
    };
    row("binaries", binaries_sentence(model, version));
    row(
        "start values",
        format!(
            "<code>resources/start_values.toml</code>, read at {instantiate}; the same values as modelDescription.xml"
        ),
    );
    s.push_str("</dl>\n");
}

/// The clocks of an FMI 3.0 description: each with its value reference, timing and clocked
/// variables, and how the three interfaces use it.
fn clocks_sentence(model: &ModelMeta) -> String {
    let mut parts = Vec::new();
    for (j, c) in model.clocks.iter().enumerate() {
        let clocked: Vec<String> = model
            .variables
            .iter()
            .filter(|v| v.clocks.contains(&j))
            .map(|v| format!("<a href=\"#v-{n}\"><code>{n}</code></a>", n = esc(v.name)))
            .collect();
        parts.push(format!(
            "<code>{}</code> (value reference {}): a constant periodic input clock, interval <code>{}</code> \
             (shift 0), clocking {}",
            esc(c.name),
            fmi3_vr::clock(j),
            esc(model.variables[c.interval].name),
            clocked.join(", ")
        ));
    }
    format!(
        "{}. With <code>eventModeUsed = true</code> the importer activates it at every tick in Event Mode \
         (<code>fmi3SetClock</code>, the inputs, <code>fmi3UpdateDiscreteStates</code>, the outputs, \
         <code>fmi3EnterStepMode</code>); in Scheduled Execution <code>fmi3ActivateModelPartition</code> runs a \
         tick; without Event Mode the model samples inside <code>fmi3DoStep</code>. The three give the same values.",
        parts.join("; ")
    )
}

/// Where the archive's binaries are, from the exporter's platform table: linux64's always,
/// the others' when exported with `--platforms`; in FMI 2.0, which names no aarch64
/// platform, where the aarch64-linux binary is instead.
fn binaries_sentence(model: &ModelMeta, version: FmiVersion) -> String {
    use crate::export::Platform;
    let id = esc(model.model_identifier);
    let path = |p: Platform, folder: &str| format!("<code>binaries/{folder}/{id}.{}</code>", p.extension());
    let first = Platform::Linux64;
    let others: Vec<Platform> = Platform::ALL.into_iter().filter(|p| *p != first).collect();
    let mut text = first.folder_for(version).map(|f| path(first, f)).unwrap_or_default();
    let carried: Vec<Platform> = others.iter().copied().filter(|p| p.folder_for(version).is_some()).collect();
    if !carried.is_empty() {
        let paths: Vec<String> =
            carried.iter().filter_map(|&p| p.folder_for(version).map(|f| path(p, f))).collect();
        let names: Vec<&str> =
            std::iter::once(first).chain(carried.iter().copied()).map(Platform::name).collect();
        let _ = write!(
            text,
            "; {} when exported with <code>--platforms {}</code>",
            paths.join(" and "),
            names.join(",")
        );
    }
    for p in others.iter().copied().filter(|p| p.folder_for(version).is_none()) {
        let _ = write!(
            text,
            "; FMI {} names no folder for {}: its binary, <code>binaries/{}/{id}.{}</code>, is in the FMI 3.0 \
             archive (<code>--fmi-version 3 --platforms linux64,{}</code>)",
            version.text(),
            p.name(),
            p.spec().fmi3_folder,
            p.extension(),
            p.name()
        );
    }
    text
}

fn interface(s: &mut String, model: &ModelMeta) {
    s.push_str("<h2 id=\"interface\">Inputs and outputs</h2>\n<table>\n<tr><th>port</th><th>name</th><th>unit</th><th>description</th></tr>\n");
    for (causality, label) in [(Causality::Input, "input"), (Causality::Output, "output")] {
        for v in model.variables.iter().filter(|v| v.causality == causality) {
            let _ = writeln!(
                s,
                "<tr><td>{label}</td><td><a href=\"#v-{n}\"><code>{n}</code></a></td><td>{}</td><td>{}</td></tr>",
                esc(v.unit.unwrap_or("")),
                inline(v.description),
                n = esc(v.name),
            );
        }
    }
    s.push_str("</table>\n");
    let inputs: Vec<usize> =
        (0..model.variables.len()).filter(|&i| model.variables[i].causality == Causality::Input).collect();
    let feedthrough: Vec<String> = model
        .variables
        .iter()
        .filter(|v| v.causality == Causality::Output)
        .filter(|v| v.dependencies.iter().any(|&(k, _)| matches!(k, Known::Var(j) if inputs.contains(&j))))
        .map(|v| format!("<code>{}</code>", esc(v.name)))
        .collect();
    if feedthrough.is_empty() {
        s.push_str("<p>No output depends directly on an input: an output at a communication point does not depend on the inputs set at that point.</p>\n");
    } else {
        let _ = writeln!(
            s,
            "<p>Direct feedthrough (the ModelStructure's <code>dependencies</code>): {} follow the inputs set at the same point; the other outputs do not depend on them.</p>",
            feedthrough.join(", ")
        );
    }
}

fn variables(s: &mut String, model: &ModelMeta, overrides: &BTreeMap<String, Start>, version: FmiVersion) {
    s.push_str("<h2 id=\"variables\">Variables</h2>\n");
    match version {
        FmiVersion::V2 => s.push_str("<p>In the order of modelDescription.xml (index = row number). Start values are those of this archive; a highlighted one was set by the exporter's configuration (the compiled default follows it).</p>\n"),
        FmiVersion::V3 => {
            let _ = writeln!(
                s,
                "<p>In the order of modelDescription.xml, after the independent variable <code>time</code> (Float64, value reference {}, in s). Value references are unique across all types; Enumerations are read and written with <code>fmi3GetInt64</code> and <code>fmi3SetInt64</code>. Start values are those of this archive; a highlighted one was set by the exporter's configuration (the compiled default follows it).</p>",
                fmi3_vr::TIME
            );
        }
    }
    s.push_str("<div class=\"wide\">\n<table id=\"variable-table\">\n<tr><th>#</th><th>name</th><th>value reference</th><th>causality</th><th>variability</th><th>initial</th><th>type</th><th>unit</th><th>min</th><th>max</th><th>start</th><th>description</th></tr>\n");
    // FMI 3.0 declares the clocks first, after time.
    let clocks = if version == FmiVersion::V3 { model.clocks } else { &[] };
    for (j, c) in clocks.iter().enumerate() {
        let _ = writeln!(
            s,
            "<tr id=\"v-{name}\" data-start=\"\"><td class=\"num\">{index}</td><td><code>{name}</code></td>\
             <td class=\"num\">{vr}</td><td>input</td><td>discrete</td><td></td><td>Clock</td>\
             <td></td><td class=\"num\"></td><td class=\"num\"></td><td class=\"num start\"></td><td class=\"desc\">{desc}</td></tr>",
            name = esc(c.name),
            index = j + 1,
            vr = fmi3_vr::clock(j),
            desc = inline(c.description),
        );
    }
    for (i, v) in model.variables.iter().enumerate() {
        let i = i + clocks.len();
        let start = start_text(v, overrides);
        let overridden = overrides.contains_key(v.name);
        let ty_name = if version == FmiVersion::V2 { v.ty.name() } else { v.fmi3_type() };
        let ty = match v.declared_type {
            Some(d) => format!("{ty_name} <code>{}</code>", esc(d)),
            None => ty_name.to_string(),
        };
        let (min, max) = if v.ty == VarType::Boolean {
            (String::new(), String::new())
        } else {
            (v.min.map(|m| number(v, m)).unwrap_or_default(), v.max.map(|m| number(v, m)).unwrap_or_default())
        };
        let mut start_cell = start.clone().map(|t| esc(&t)).unwrap_or_default();
        let value = overrides.get(v.name).copied().or(v.start);
        if let Some(item) = value.and_then(|x| enum_item(model, v, x)) {
            let _ = write!(start_cell, " ({})", esc(item));
        }
        if overridden {
            if let Some(default) = v.start {
                let _ = write!(
                    start_cell,
                    " <span class=\"note\">(default {})</span>",
                    esc(&default.to_string())
                );
            }
        }
        let _ = writeln!(
            s,
            "<tr id=\"v-{name}\"{class} data-start=\"{data}\"><td class=\"num\">{index}</td><td><code>{name}</code></td>\
             <td class=\"num\">{vr}</td><td>{causality}</td><td>{variability}</td><td>{initial}</td><td>{ty}</td>\
             <td>{unit}</td><td class=\"num\">{min}</td><td class=\"num\">{max}</td><td class=\"num start\">{start_cell}</td><td class=\"desc\">{desc}</td></tr>",
            name = esc(v.name),
            class = if overridden { " class=\"override\"" } else { "" },
            data = start.map(|t| esc(&t)).unwrap_or_default(),
            index = i + 1,
            vr = if version == FmiVersion::V2 { v.vr } else { v.fmi3_vr() },
            causality = v.causality.name(),
            variability =
                if version == FmiVersion::V2 { v.variability.name() } else { v.fmi3_variability().name() },
            initial = v.initial.map(|x| x.name()).unwrap_or(""),
            unit = esc(v.unit.unwrap_or("")),
            desc = inline(v.description),
        );
    }
    s.push_str("</table>\n</div>\n");
}

fn units(s: &mut String, model: &ModelMeta) {
    let mut used: Vec<&str> = model.variables.iter().filter_map(|v| v.unit).collect();
    used.sort_unstable();
    used.dedup();
    s.push_str("<h2 id=\"units\">Units</h2>\n<p>SI at every port.</p>\n<table>\n<tr><th>unit</th><th>in SI base units</th></tr>\n");
    for unit in UNITS.iter().filter(|u| used.contains(&u.name)) {
        let base: Vec<String> =
            unit.base.iter().map(|(b, x)| if *x == 1 { b.to_string() } else { format!("{b}^{x}") }).collect();
        let _ =
            writeln!(s, "<tr><td><code>{}</code></td><td>{}</td></tr>", esc(unit.name), esc(&base.join(" ")));
    }
    s.push_str("</table>\n");
}

fn usage(
    s: &mut String,
    model: &ModelMeta,
    overrides: &BTreeMap<String, Start>,
    experiment: Option<DefaultExperiment>,
    version: FmiVersion,
) {
    let id = model.model_identifier;
    let step = experiment.map_or(1e-3, |x| x.step_size);
    let stop = experiment.map_or(1.0, |x| x.stop_time);
    let inputs: Vec<&VarMeta> = model.variables.iter().filter(|v| v.causality == Causality::Input).collect();
    let outputs: Vec<&str> =
        model.variables.iter().filter(|v| v.causality == Causality::Output).map(|v| v.name).collect();
    let example = model.variables.iter().find(|v| v.is_parameter() && v.ty != VarType::Boolean);
    let mut py = String::from("import numpy as np\nfrom fmpy import dump, simulate_fmu\n\n");
    let _ = writeln!(py, "fmu = \"{id}.fmu\"\ndump(fmu)  # the variables, as in the table above\n");
    let _ = writeln!(py, "stop, step = {stop:?}, {step:?}  # stepSize is the communication step");
    if !inputs.is_empty() {
        py.push_str("t = np.arange(0.0, stop, step)\n");
        let fields: Vec<String> = std::iter::once("(\"time\", float)".to_string())
            .chain(inputs.iter().map(|v| format!("(\"{}\", float)", v.name)))
            .collect();
        let _ = writeln!(py, "signals = np.zeros(len(t), dtype=[{}])", fields.join(", "));
        py.push_str("signals[\"time\"] = t\n");
        for v in &inputs {
            let _ = writeln!(
                py,
                "signals[\"{}\"] = {}  # {} [{}]",
                v.name,
                start_text(v, overrides).unwrap_or_else(|| "0.0".into()),
                v.description.split(',').next().unwrap_or(""),
                v.unit.unwrap_or("1")
            );
        }
    }
    let start_values = example
        .map(|v| format!("{{\"{}\": {}}}", v.name, start_text(v, overrides).unwrap_or_else(|| "0".into())))
        .unwrap_or_else(|| "{}".into());
    let _ = writeln!(
        py,
        "result = simulate_fmu(fmu, start_values={start_values},{}\n                      output={:?},\n                      output_interval=step, stop_time=stop)",
        if inputs.is_empty() { "" } else { " input=signals," },
        outputs
    );
    if let Some(first) = outputs.first() {
        let _ = writeln!(py, "print(result[\"time\"][-1], result[\"{first}\"][-1])");
    }
    s.push_str("<h2 id=\"usage\">Usage with fmpy</h2>\n");
    let _ = writeln!(
        s,
        "<p>Any FMI {} Co-Simulation importer loads this archive. With fmpy (a Python package), one run with a start value changed:</p>",
        version.text()
    );
    let _ = writeln!(s, "<pre><code>{}</code></pre>", esc(&py));
    let _ = writeln!(s, "<p>The closed loop of the three FMUs (trajectory, controller, plant) comes as the SSP package <code>WaferStageLoop.ssp</code> (<code>wafer-fmu export --ssp</code>): <code>from fmpy.ssp.simulation import simulate_ssp; simulate_ssp(\"WaferStageLoop.ssp\", stop_time={stop:?}, step_size={step:?})</code>; the Open Simulation Platform (libcosim) loads it too. Tools that import single FMUs connect trajectory <code>position</code>, <code>velocity</code>, <code>acceleration</code> to the controller's <code>reference_*</code> inputs, the plant's <code>position_measured</code> to the controller's, and the controller's <code>current</code> to the plant's.</p>");
}

/// A heading of the prose: level (2 or 3), anchor (`s-<slug>`) and title.
#[derive(Debug, Clone, PartialEq)]
pub struct Heading {
    pub level: u8,
    pub id: String,
    pub title: String,
}

/// Renders the Markdown of [`MODEL_REFERENCE`]: `## ` chapters and `### ` sections,
/// paragraphs separated by blank lines, fenced blocks (preformatted), `- ` and `N. ` list
/// items (continuation lines indented), `| a | b |` tables (header, then the `|---|` row),
/// `> ` quotes, and inline `` `code` `` and `**bold**`; everything else is escaped text.
/// `headings` collects the headings with their (unique) anchors.
pub fn markdown(src: &str, headings: &mut Vec<Heading>) -> String {
    let mut out = String::new();
    let lines: Vec<&str> = src.lines().collect();
    let mut i = 0;
    while i < lines.len() {
        let line = lines[i];
        let t = line.trim_end();
        if t.trim().is_empty() {
            i += 1;
        } else if t.starts_with("```") {
            let mut body = String::new();
            i += 1;
            while i < lines.len() && !lines[i].trim_start().starts_with("```") {
                body.push_str(lines[i]);
                body.push('\n');
                i += 1;
            }
            i += 1; // the closing fence
            let _ = writeln!(out, "<pre>{}</pre>", esc(&body));
        } else if let Some(h) = t.strip_prefix("### ").or_else(|| t.strip_prefix("## ")) {
            let level = if t.starts_with("### ") { 3 } else { 2 };
            let anchor = unique(headings, &format!("s-{}", slug(h)));
            headings.push(Heading { level, id: anchor.clone(), title: h.trim().to_string() });
            let _ = writeln!(out, "<h{level} id=\"{anchor}\">{}</h{level}>", inline(h.trim()));
            i += 1;
        } else if t.starts_with("> ") || t == ">" {
            let mut quote: Vec<&str> = Vec::new();
            while i < lines.len() && lines[i].trim_start().starts_with('>') {
                quote.push(lines[i].trim_start().trim_start_matches('>').trim());
                i += 1;
            }
            let _ = writeln!(out, "<blockquote><p>{}</p></blockquote>", inline(&quote.join("\n")));
        } else if t.starts_with('|') {
            let mut rows: Vec<Vec<String>> = Vec::new();
            while i < lines.len() && lines[i].trim_start().starts_with('|') {
                let row = lines[i].trim();
                let cells: Vec<String> = row
                    .trim_start_matches('|')
                    .trim_end_matches('|')
                    .split('|')
                    .map(|c| c.trim().to_string())
                    .collect();
                let separator =
                    cells.iter().all(|c| !c.is_empty() && c.chars().all(|ch| ch == '-' || ch == ':'));
                if !separator {
                    rows.push(cells);
                }
                i += 1;
            }
            out.push_str("<table>\n");
            for (r, cells) in rows.iter().enumerate() {
                let tag = if r == 0 { "th" } else { "td" };
                out.push_str("<tr>");
                for c in cells {
                    let _ = write!(out, "<{tag}>{}</{tag}>", inline(c));
                }
                out.push_str("</tr>\n");
            }
            out.push_str("</table>\n");
        } else if let Some(marker) = list_marker(t) {
            let tag = if marker == "- " { "ul" } else { "ol" };
            match marker.trim_end_matches(". ").parse::<u32>() {
                Ok(n) if tag == "ol" && n != 1 => {
                    let _ = writeln!(out, "<ol start=\"{n}\">");
                }
                _ => {
                    let _ = writeln!(out, "<{tag}>");
                }
            }
            let mut item: Option<String> = None;
            while i < lines.len() && !lines[i].trim().is_empty() {
                let l = lines[i];
                if let Some(m) = list_marker(l) {
                    if let Some(it) = item.take() {
                        let _ = writeln!(out, "<li>{}</li>", inline(&it));
                    }
                    item = Some(l[m.len()..].trim().to_string());
                } else if let Some(it) = item.as_mut() {
                    it.push(' ');
                    it.push_str(l.trim());
                }
                i += 1;
            }
            if let Some(it) = item {
                let _ = writeln!(out, "<li>{}</li>", inline(&it));
            }
            let _ = writeln!(out, "</{tag}>");
        } else {
            let mut para: Vec<&str> = Vec::new();
            while i < lines.len() {
                let l = lines[i].trim();
                if l.is_empty()
                    || l.starts_with("```")
                    || l.starts_with('|')
                    || l.starts_with("## ")
                    || l.starts_with("### ")
                    || l.starts_with("> ")
                {
                    break;
                }
                para.push(l);
                i += 1;
            }
            let _ = writeln!(out, "<p>{}</p>", inline(&para.join("\n")));
        }
    }
    out
}

/// `- ` or `N. ` at the start of a line (the marker, including its space).
fn list_marker(line: &str) -> Option<&str> {
    if line.starts_with("- ") {
        return Some(&line[..2]);
    }
    let digits = line.bytes().take_while(u8::is_ascii_digit).count();
    (digits > 0 && line[digits..].starts_with(". ")).then(|| &line[..digits + 2])
}

/// Inline markup: `code` and **bold**; the rest escaped.
fn inline(text: &str) -> String {
    let mut out = String::new();
    for (k, part) in text.split('`').enumerate() {
        if k % 2 == 1 {
            let _ = write!(out, "<code>{}</code>", esc(part));
        } else {
            for (j, piece) in part.split("**").enumerate() {
                if j % 2 == 1 {
                    let _ = write!(out, "<strong>{}</strong>", esc(piece));
                } else {
                    out.push_str(&esc(piece));
                }
            }
        }
    }
    out
}

fn slug(text: &str) -> String {
    let mut s = String::new();
    for c in text.trim().chars() {
        if c.is_ascii_alphanumeric() {
            s.push(c.to_ascii_lowercase());
        } else if !s.ends_with('-') && !s.is_empty() {
            s.push('-');
        }
    }
    s.trim_end_matches('-').to_string()
}

fn unique(headings: &[Heading], base: &str) -> String {
    let mut id = base.to_string();
    let mut n = 2;
    while headings.iter().any(|h| h.id == id) {
        id = format!("{base}-{n}");
        n += 1;
    }
    id
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::description::xml;

    fn experiment() -> DefaultExperiment {
        DefaultExperiment { start_time: 0.0, stop_time: 6.796, step_size: 1e-3 }
    }

    /// Attribute `name` of every `<ScalarVariable>` / its type element, in order.
    fn xml_starts(xml: &str) -> Vec<(String, Option<String>)> {
        let mut out = Vec::new();
        let mut reader = quick_xml::Reader::from_str(xml);
        let mut name = None;
        loop {
            match reader.read_event().unwrap() {
                quick_xml::events::Event::Start(e) | quick_xml::events::Event::Empty(e) => {
                    let attr = |k: &[u8]| {
                        e.attributes()
                            .flatten()
                            .find(|a| a.key.as_ref() == k)
                            .map(|a| a.unescape_value().unwrap().into_owned())
                    };
                    match e.name().as_ref() {
                        b"ScalarVariable" => name = attr(b"name"),
                        b"Real" | b"Integer" | b"Enumeration" | b"Boolean" => {
                            if let Some(n) = name.take() {
                                out.push((n, attr(b"start")));
                            }
                        }
                        _ => {}
                    }
                }
                quick_xml::events::Event::Eof => break,
                _ => {}
            }
        }
        out
    }

    /// (id, data-start) of every variable row of the page, parsed as XML.
    fn html_rows(html: &str) -> Vec<(String, String)> {
        let mut out = Vec::new();
        let mut reader = quick_xml::Reader::from_str(html);
        loop {
            match reader.read_event().unwrap_or_else(|e| panic!("not well-formed: {e}")) {
                quick_xml::events::Event::Start(e) if e.name().as_ref() == b"tr" => {
                    let attr = |k: &[u8]| {
                        e.attributes()
                            .flatten()
                            .find(|a| a.key.as_ref() == k)
                            .map(|a| a.unescape_value().unwrap().into_owned())
                    };
                    if let (Some(id), Some(start)) = (attr(b"id"), attr(b"data-start")) {
                        out.push((id.trim_start_matches("v-").to_string(), start));
                    }
                }
                quick_xml::events::Event::Eof => break,
                _ => {}
            }
        }
        out
    }

    #[test]
    fn lists_every_variable_with_the_start_values_of_the_xml() {
        let overrides: BTreeMap<String, Start> =
            [("mass".to_string(), Start::Real(12.5)), ("noise_seed".to_string(), Start::Integer(7))].into();
        for model in ModelMeta::all() {
            for ov in [BTreeMap::new(), overrides.clone()] {
                let ov: BTreeMap<String, Start> =
                    ov.into_iter().filter(|(k, _)| model.by_name(k).is_some()).collect();
                let page = render(model, &ov, Some(experiment()));
                let xml = xml::render(model, &ov, Some(experiment()));
                let want: Vec<(String, String)> =
                    xml_starts(&xml).into_iter().map(|(n, s)| (n, s.unwrap_or_default())).collect();
                assert_eq!(want.len(), model.variables.len());
                assert_eq!(html_rows(&page), want, "{}", model.model_identifier);
            }
        }
    }

    #[test]
    fn overrides_are_marked_and_the_default_shown() {
        let m = ModelMeta::by_identifier("WaferStagePlant").unwrap();
        let ov = [("mass".to_string(), Start::Real(12.5))].into();
        let page = render(m, &ov, None);
        assert!(page.contains("<tr id=\"v-mass\" class=\"override\" data-start=\"12.5\">"), "{page}");
        assert!(page.contains("12.5 <span class=\"note\">(default 10.0)</span>"));
        let c = ModelMeta::by_identifier("WaferStageController").unwrap();
        let page = render(c, &BTreeMap::new(), None);
        assert!(page.contains("data-start=\"4\""), "algorithm start");
        assert!(page.contains("4 (ANN_FSA)"));
    }

    #[test]
    fn every_section_named_exists_in_the_reference() {
        for (id, numbers) in SECTIONS {
            assert!(ModelMeta::by_identifier(id).is_some(), "{id} is not a model");
            for n in numbers.iter().copied().chain([DEVIATIONS]) {
                let text = section(MODEL_REFERENCE, n).unwrap_or_else(|| panic!("{id}: no section {n}"));
                assert!(text.starts_with(&format!("## {n}")), "{id}: section {n} starts with {text:?}");
            }
        }
        for m in ModelMeta::all() {
            assert!(prose(m.model_identifier).is_some(), "{} has no sections", m.model_identifier);
        }
        // A subsection ends at the next subsection; a chapter runs to the next chapter.
        let doc = "## 1. A\n\n### 1.1 B\nb\n### 1.2 C\nc\n## 2. D\nd\n### 2.1 E\ne\n## 3. F\n";
        assert_eq!(section(doc, "1.1").unwrap(), "## 1.1 B\nb\n");
        assert_eq!(section(doc, "2").unwrap(), "## 2. D\nd\n### 2.1 E\ne\n");
        assert_eq!(section(doc, "3").unwrap(), "## 3. F\n");
        assert!(section(doc, "4").is_none() && section(doc, "1.3").is_none());
    }

    #[test]
    fn equations_and_deviations_of_each_loop_model() {
        for (id, needles) in [
            ("ScanTrajectory", &["T_j = A / J", "6.796 s"][..]),
            ("WaferStagePlant", &["M p'' = Ke i_sat", "0.03 m/s^2"][..]),
            (
                "WaferStageController",
                &["omega_{k+1} = omega_k - T h2 Phi2(z_k)", "100.24", "length_unit"][..],
            ),
        ] {
            let m = ModelMeta::by_identifier(id).unwrap();
            let page = render(m, &BTreeMap::new(), Some(experiment()));
            assert!(page.contains("<h2 id=\"s-1-4-communication-points-and-time-grids\">"), "{id}");
            assert!(
                page.contains("<h2 id=\"s-8-deviations-from-the-paper\">8. Deviations from the paper</h2>"),
                "{id}"
            );
            assert!(page.contains("<a href=\"#s-8-deviations-from-the-paper\">"), "{id}: table of contents");
            for n in needles {
                assert!(page.contains(&esc(n)), "{id}: {n:?} missing");
            }
        }
    }

    #[test]
    fn self_contained_and_deterministic() {
        for model in ModelMeta::all() {
            let a = render(model, &BTreeMap::new(), Some(experiment()));
            assert_eq!(a, render(model, &BTreeMap::new(), Some(experiment())));
            for bad in
                ["http://", "https://", "src=", "<script", "<link", "url(", "@import", "<img", "<iframe"]
            {
                assert!(!a.contains(bad), "{}: contains {bad:?}", model.model_identifier);
            }
            // Every link is an anchor within the page.
            for (pos, _) in a.match_indices("href=\"") {
                let target = &a[pos + 6..];
                assert!(
                    target.starts_with('#'),
                    "{}: external link {}",
                    model.model_identifier,
                    &target[..40]
                );
                let anchor = &target[1..target.find('"').unwrap()];
                assert!(
                    a.contains(&format!("id=\"{anchor}\"")),
                    "{}: dangling #{anchor}",
                    model.model_identifier
                );
            }
        }
    }

    #[test]
    fn markdown_subset() {
        let mut heads = Vec::new();
        let h = markdown(
            "## A b\n\npara `x<y` and **bold**\nnext line\n\n```\nu = a < b & c\n```\n\n- one\n  two\n- three\n\n1. first\n2. second\n\n| h1 | h2 |\n|---|---|\n| a | `b` |\n\n## A b\n",
            &mut heads,
        );
        assert_eq!(heads.iter().map(|h| h.id.as_str()).collect::<Vec<_>>(), ["s-a-b", "s-a-b-2"]);
        assert_eq!(
            h,
            "<h2 id=\"s-a-b\">A b</h2>\n<p>para <code>x&lt;y</code> and <strong>bold</strong>\nnext line</p>\n\
             <pre>u = a &lt; b &amp; c\n</pre>\n<ul>\n<li>one two</li>\n<li>three</li>\n</ul>\n\
             <ol>\n<li>first</li>\n<li>second</li>\n</ol>\n\
             <table>\n<tr><th>h1</th><th>h2</th></tr>\n<tr><td>a</td><td><code>b</code></td></tr>\n</table>\n\
             <h2 id=\"s-a-b-2\">A b</h2>\n"
        );
    }
}
