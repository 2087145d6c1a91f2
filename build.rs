//! Turns `modelDescription/*.toml` (the one source of truth for every variable) into Rust:
//! value-reference constants, a `Vars` struct per model with its start values and its
//! get/set dispatch, and the static metadata from which `modelDescription.xml` is written.
//! Value references are assigned per FMI base type (Real; Integer and Enumeration;
//! Boolean) in file order, starting at 0, so a value reference indexes its type's table.

use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// The descriptions that are not a model.
const NOT_MODELS: [&str; 1] = ["units.toml"];
/// Namespace of the GUIDs: a model's GUID is UUID v5 of (this, its TOML, units.toml).
const GUID_NAMESPACE: uuid::Uuid = uuid::Uuid::from_u128(0x6f1d_2c8e_93a4_4b57_8e0c_5d7a_1b2f_9c30);

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFile {
    model: ModelHeader,
    #[serde(default)]
    enumeration: Vec<Enumeration>,
    /// FMI 3.0 clocks (constant periodic input clocks).
    #[serde(default)]
    clock: Vec<ClockDecl>,
    variable: Vec<Variable>,
}

/// A constant periodic input clock (FMI 3.0): its interval is the value of a Real
/// parameter, its shift 0; the variables that name it in `clocks` are clocked by it.
#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
struct ClockDecl {
    name: String,
    causality: String,
    /// The Real parameter whose value (its start, or the exporter's override) is the
    /// clock's constant interval.
    interval: String,
    description: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelHeader {
    name: String,
    description: String,
    /// Components whose parameters this model exposes as `prefix.name`.
    #[serde(default)]
    compose: Vec<Compose>,
    /// Continuous states for Model Exchange (empty: Co-Simulation only).
    #[serde(default)]
    state: Vec<StateDecl>,
    /// Whether the model provides directional (and, in FMI 3.0, adjoint) derivatives.
    #[serde(default)]
    directional_derivatives: bool,
}

/// A continuous state and the variable that is its derivative.
#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
struct StateDecl {
    name: String,
    derivative: String,
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
struct Compose {
    model: String,
    prefix: String,
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
struct Enumeration {
    name: String,
    description: String,
    items: Vec<EnumItem>,
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
struct EnumItem {
    name: String,
    value: i64,
    description: String,
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
struct Variable {
    name: String,
    #[serde(rename = "type")]
    ty: String,
    causality: String,
    variability: String,
    initial: Option<String>,
    start: Option<toml::Value>,
    min: Option<toml::Value>,
    max: Option<toml::Value>,
    unit: Option<String>,
    declared_type: Option<String>,
    description: String,
    /// The nominal magnitude of a Real (a continuous state's, for the solver's error
    /// control).
    nominal: Option<f64>,
    /// ModelStructure: the knowns (variable names, or `time`) an output or a state
    /// derivative depends on after initialization; none: `dependencies=""`.
    #[serde(default)]
    dependencies: Vec<String>,
    /// How each of `dependencies` enters (`dependent`, `constant`, `fixed`, `tunable`,
    /// `discrete`).
    #[serde(default)]
    dependencies_kind: Vec<String>,
    /// FMI 3.0: the clocks this variable is clocked by (names of `[[clock]]` entries).
    #[serde(default)]
    clocks: Vec<String>,
}

#[derive(Deserialize)]
struct UnitsFile {
    units: BTreeMap<String, BTreeMap<String, i64>>,
}

/// The source revision (`git rev-parse --short=12 HEAD`), or "unknown" outside a git
/// checkout; reruns when HEAD or the branch it names moves.
fn revision() -> String {
    let git = |args: &[&str]| -> Option<String> {
        let out = std::process::Command::new("git").args(args).output().ok()?;
        out.status.success().then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
    };
    for path in ["HEAD", "packed-refs"] {
        if let Some(p) = git(&["rev-parse", "--git-path", path]) {
            println!("cargo:rerun-if-changed={p}");
        }
    }
    if let Some(branch) = git(&["symbolic-ref", "-q", "HEAD"]) {
        if let Some(p) = git(&["rev-parse", "--git-path", &branch]) {
            println!("cargo:rerun-if-changed={p}");
        }
    }
    git(&["rev-parse", "--short=12", "HEAD"]).unwrap_or_else(|| "unknown".into())
}

fn main() {
    let dir = Path::new("modelDescription");
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rustc-env=WAFER_FMU_REVISION={}", revision());
    let units_path = dir.join("units.toml");
    println!("cargo:rerun-if-changed={}", units_path.display());
    let units_text = std::fs::read_to_string(&units_path).expect("read modelDescription/units.toml");
    let units: UnitsFile =
        toml::from_str(&units_text).unwrap_or_else(|e| panic!("modelDescription/units.toml: {e}"));

    let out_dir = std::env::var("OUT_DIR").unwrap();
    let header = "// Generated by build.rs from modelDescription/*.toml. Do not edit.\n\n";
    std::fs::write(Path::new(&out_dir).join("units.rs"), format!("{header}{}", unit_table(&units))).unwrap();

    let mut out = String::from(header);
    let mut parsed: BTreeMap<String, (ModelFile, String)> = BTreeMap::new();
    for (name, path, text) in model_files(dir) {
        let mut file: ModelFile = toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(file.model.name, name, "{}: model.name must be {name} (the file's name)", path.display());
        let mut seed = text.clone().into_bytes();
        seed.extend_from_slice(units_text.as_bytes());
        for c in file.model.compose.clone() {
            let (component, ctext) = parsed
                .get(&c.model)
                .unwrap_or_else(|| panic!("{name}: compose names unknown model {}", c.model));
            seed.extend_from_slice(ctext.as_bytes());
            compose(&mut file, component, &c);
        }
        let guid = format!("{{{}}}", uuid::Uuid::new_v5(&GUID_NAMESPACE, &seed));
        out.push_str(&generate_model(&file, &guid, &units, &parsed));
        parsed.insert(name.to_string(), (file, text));
    }
    let all: Vec<String> = parsed.keys().map(|n| format!("&{}::MODEL", snake(n))).collect();
    let _ = writeln!(
        out,
        "/// Every description in `modelDescription/`, by model identifier.\npub static DESCRIPTIONS: [&ModelMeta; {}] = [{}];",
        all.len(),
        all.join(", ")
    );
    std::fs::write(Path::new(&out_dir).join("models.rs"), out).unwrap();
}

/// Every model description in `dir` (name, path, text), in generation order: a composed
/// model comes after the models it composes.
fn model_files(dir: &Path) -> Vec<(String, std::path::PathBuf, String)> {
    println!("cargo:rerun-if-changed={}", dir.display());
    let mut pending: Vec<(String, std::path::PathBuf, String, Vec<String>)> = Vec::new();
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .filter(|p| !NOT_MODELS.iter().any(|n| p.file_name().is_some_and(|f| f == *n)))
        .collect();
    entries.sort();
    for path in entries {
        println!("cargo:rerun-if-changed={}", path.display());
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let file: ModelFile = toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let name = path.file_stem().unwrap().to_string_lossy().into_owned();
        let needs = file.model.compose.iter().map(|c| c.model.clone()).collect();
        pending.push((name, path, text, needs));
    }
    let mut ordered: Vec<(String, std::path::PathBuf, String)> = Vec::new();
    while !pending.is_empty() {
        let ready = pending
            .iter()
            .position(|(_, _, _, needs)| needs.iter().all(|n| ordered.iter().any(|(o, _, _)| o == n)))
            .unwrap_or_else(|| {
                let names: Vec<&str> = pending.iter().map(|p| p.0.as_str()).collect();
                panic!(
                    "modelDescription/: {} compose unknown models or each other in a cycle",
                    names.join(", ")
                )
            });
        let (name, path, text, _) = pending.remove(ready);
        ordered.push((name, path, text));
    }
    ordered
}

/// Adds the parameters and calculated parameters of `component` to `file` as
/// `prefix.name`, and the enumerations they use.
fn compose(file: &mut ModelFile, component: &ModelFile, c: &Compose) {
    for v in &component.variable {
        if v.causality == "parameter" || v.causality == "calculatedParameter" {
            let mut w = v.clone();
            w.name = format!("{}.{}", c.prefix, v.name);
            w.description = format!("{}: {}", component.model.name, v.description);
            file.variable.push(w);
        }
    }
    for e in &component.enumeration {
        if !file.enumeration.iter().any(|x| x.name == e.name) {
            file.enumeration.push(e.clone());
        }
    }
}

/// The Rust field of a variable: its name with '.' replaced by '_'.
fn field(name: &str) -> String {
    name.replace('.', "_")
}

fn unit_table(units: &UnitsFile) -> String {
    let mut s = String::from("/// Every unit the models may use, with its SI base-unit exponents.\npub static UNITS: &[UnitMeta] = &[\n");
    for (name, exps) in &units.units {
        let _ = write!(s, "    UnitMeta {{ name: {name:?}, base: &[");
        for (b, e) in exps {
            let _ = write!(s, "({b:?}, {e}), ");
        }
        s.push_str("] },\n");
    }
    s.push_str("];\n\n");
    s
}

fn camel(s: &str) -> String {
    s.split('_')
        .map(|w| {
            let mut c = w.chars();
            match c.next() {
                Some(f) => f.to_uppercase().collect::<String>() + c.as_str(),
                None => String::new(),
            }
        })
        .collect()
}

fn snake(model: &str) -> String {
    let mut s = String::new();
    for (i, ch) in model.chars().enumerate() {
        if ch.is_uppercase() && i > 0 {
            s.push('_');
        }
        s.extend(ch.to_lowercase());
    }
    s
}

fn float(v: &toml::Value, what: &str) -> f64 {
    match v {
        toml::Value::Float(f) => *f,
        toml::Value::Integer(i) => *i as f64,
        _ => panic!("{what}: expected a number"),
    }
}

fn int(v: &toml::Value, what: &str) -> i64 {
    match v {
        toml::Value::Integer(i) => *i,
        _ => panic!("{what}: expected an integer"),
    }
}

fn opt_f64(v: Option<f64>) -> String {
    match v {
        Some(x) => format!("Some({x:?})"),
        None => "None".into(),
    }
}

fn opt_str(v: &Option<String>) -> String {
    match v {
        Some(x) => format!("Some({x:?})"),
        None => "None".into(),
    }
}

fn generate_model(
    file: &ModelFile,
    guid: &str,
    units: &UnitsFile,
    parsed: &BTreeMap<String, (ModelFile, String)>,
) -> String {
    let model = &file.model.name;
    let module = snake(model);
    let mut counters: BTreeMap<&str, u32> = BTreeMap::new();
    let mut meta = String::new();
    let mut fields = String::new();
    let mut defaults = String::new();
    let mut consts = String::new();
    let mut get: BTreeMap<&str, String> = BTreeMap::new();
    // The body of `computed_reals_finite`: the sum of every computed Real (as
    // `computed_reals`), one addition per variable and one test at the end.
    let mut finite = String::new();
    let mut set: BTreeMap<&str, String> = BTreeMap::new();
    let mut names = std::collections::BTreeSet::new();
    let mut index: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
    for (decl, v) in file.variable.iter().enumerate() {
        let what = format!("{model}.{}", v.name);
        assert!(names.insert(v.name.clone()), "{what}: duplicate variable name");
        let (kind, rust_ty) = match v.ty.as_str() {
            "Real" => ("real", "f64"),
            "Integer" | "Enumeration" => ("integer", "i32"),
            "Boolean" => ("boolean", "bool"),
            other => panic!("{what}: unsupported type {other}"),
        };
        if v.ty == "Enumeration" {
            let d = v
                .declared_type
                .as_ref()
                .unwrap_or_else(|| panic!("{what}: an Enumeration needs declared_type"));
            assert!(file.enumeration.iter().any(|e| &e.name == d), "{what}: unknown enumeration {d}");
        }
        if let Some(u) = &v.unit {
            assert!(units.units.contains_key(u), "{what}: unit {u} is not in units.toml");
        }
        index.entry(kind).or_default().push(decl);
        let vr = *counters.entry(kind).or_insert(0);
        *counters.get_mut(kind).unwrap() += 1;
        // FMI 3.0 value references are these plus a per-type offset in steps of 1000
        // (src/description/mod.rs, fmi3_vr).
        assert!(vr < 1000, "{what}: more than 1000 variables of one base type");
        let start = match (&v.start, rust_ty) {
            (None, "f64") => ("None".to_string(), "0.0".to_string()),
            (None, "i32") => ("None".to_string(), "0".to_string()),
            (None, _) => ("None".to_string(), "false".to_string()),
            (Some(s), "f64") => {
                let x = float(s, &what);
                (format!("Some(Start::Real({x:?}))"), format!("{x:?}"))
            }
            (Some(s), "i32") => {
                let x = int(s, &what);
                assert!(i32::try_from(x).is_ok(), "{what}: start out of i32 range");
                (format!("Some(Start::Integer({x}))"), format!("{x}"))
            }
            (Some(toml::Value::Boolean(b)), _) => (format!("Some(Start::Boolean({b}))"), format!("{b}")),
            (Some(_), _) => panic!("{what}: a Boolean start must be true or false"),
        };
        let min = v.min.as_ref().map(|x| float(x, &what));
        let max = v.max.as_ref().map(|x| float(x, &what));
        let ty_variant = match v.ty.as_str() {
            "Real" => "Real",
            "Integer" => "Integer",
            "Enumeration" => "Enumeration",
            _ => "Boolean",
        };
        let causality = camel(&v.causality);
        let variability = camel(&v.variability);
        let initial = match &v.initial {
            Some(i) => format!("Some(Initial::{})", camel(i)),
            None => "None".into(),
        };
        assert!(
            v.nominal.map_or(true, |n| v.ty == "Real" && n.is_finite() && n > 0.0),
            "{what}: nominal must be a finite number > 0 on a Real"
        );
        assert_eq!(
            v.dependencies.len(),
            v.dependencies_kind.len(),
            "{what}: dependencies and dependencies_kind must have one entry each"
        );
        assert!(
            v.dependencies.is_empty() || v.causality == "output" || v.causality == "local",
            "{what}: dependencies are declared for outputs and state derivatives"
        );
        let mut dependencies = String::new();
        for (known, kind) in v.dependencies.iter().zip(&v.dependencies_kind) {
            let known = if known == "time" {
                "Known::Time".to_string()
            } else if let Some(j) = file.clock.iter().position(|c| &c.name == known) {
                format!("Known::Clock({j})")
            } else {
                let i = file.variable.iter().position(|w| &w.name == known);
                let i = i.unwrap_or_else(|| panic!("{what}: depends on {known}, which is not a variable"));
                format!("Known::Var({i})")
            };
            assert!(
                ["dependent", "constant", "fixed", "tunable", "discrete"].contains(&kind.as_str()),
                "{what}: dependencies_kind {kind}; expected dependent, constant, fixed, tunable or discrete"
            );
            let _ = write!(dependencies, "({known}, DependencyKind::{}), ", camel(kind));
        }
        let mut clocks = Vec::new();
        for c in &v.clocks {
            let j = file.clock.iter().position(|k| &k.name == c);
            clocks.push(j.unwrap_or_else(|| panic!("{what}: clocked by {c}, which is not a [[clock]]")));
        }
        assert!(
            v.clocks.is_empty() || matches!(v.causality.as_str(), "input" | "output" | "local"),
            "{what}: only inputs, outputs and locals are clocked"
        );
        let _ = writeln!(
            meta,
            "    VarMeta {{ name: {:?}, vr: {vr}, ty: VarType::{ty_variant}, causality: Causality::{causality}, variability: Variability::{variability}, initial: {initial}, start: {}, min: {}, max: {}, nominal: {}, unit: {}, declared_type: {}, description: {:?}, dependencies: &[{dependencies}], clocks: &{clocks:?} }},",
            v.name, start.0, opt_f64(min), opt_f64(max), opt_f64(v.nominal), opt_str(&v.unit), opt_str(&v.declared_type), v.description
        );
        let f = field(&v.name);
        let unit = v.unit.as_ref().map(|u| format!(", {u}")).unwrap_or_default();
        let _ = writeln!(
            fields,
            "    /// {} ({}, {}{unit})\n    pub {f}: {rust_ty},",
            v.description, v.causality, v.variability
        );
        let _ = writeln!(defaults, "            {f}: {},", start.1);
        let _ = writeln!(
            consts,
            "        /// `{}` ({})\n        pub const {}: u32 = {vr};",
            v.name,
            v.ty,
            f.to_uppercase()
        );
        if kind == "real" && matches!(v.causality.as_str(), "output" | "local" | "calculatedParameter") {
            let _ = write!(finite, " + self.{f}");
        }
        let _ = writeln!(get.entry(kind).or_default(), "            {vr} => Some(self.{f}),");
        let _ = writeln!(set.entry(kind).or_default(), "            {vr} => self.{f} = value,");
    }
    let mut clock_meta = String::new();
    // The instance keeps the active clocks as the bits of a u32.
    assert!(file.clock.len() <= 32, "{model}: more than 32 clocks");
    for c in &file.clock {
        let what = format!("{model}.{}", c.name);
        assert_eq!(c.causality, "input", "{what}: only input clocks are supported");
        assert!(!names.contains(&c.name), "{what}: a clock and a variable share the name");
        let p = file.variable.iter().position(|v| v.name == c.interval);
        let p = p.unwrap_or_else(|| panic!("{what}: interval {} is not a variable", c.interval));
        let iv = &file.variable[p];
        assert!(
            iv.ty == "Real" && iv.causality == "parameter" && iv.variability == "fixed",
            "{what}: interval {} must be a fixed Real parameter",
            c.interval
        );
        let _ = writeln!(
            clock_meta,
            "    ClockMeta {{ name: {:?}, description: {:?}, interval: {p} }},",
            c.name, c.description
        );
    }
    let mut enums = String::new();
    for e in &file.enumeration {
        let _ =
            write!(enums, "    EnumMeta {{ name: {:?}, description: {:?}, items: &[", e.name, e.description);
        for it in &e.items {
            let _ = write!(enums, "({:?}, {}, {:?}), ", it.name, it.value, it.description);
        }
        enums.push_str("] },\n");
    }
    let table = |kind: &str| format!("&{:?}", index.get(kind).cloned().unwrap_or_default());
    // Value references of the Real outputs, locals and calculated parameters: what the
    // model computes.
    let computed: Vec<u32> = {
        let mut vr = 0u32;
        let mut out = vec![];
        for v in &file.variable {
            if v.ty == "Real" {
                if matches!(v.causality.as_str(), "output" | "local" | "calculatedParameter") {
                    out.push(vr);
                }
                vr += 1;
            }
        }
        out
    };
    let computed_reals = format!("&{computed:?}");
    let decl_of = |name: &str| -> usize {
        let i = file.variable.iter().position(|v| v.name == name);
        let i = i.unwrap_or_else(|| panic!("{model}: state or derivative {name} is not a variable"));
        let v = &file.variable[i];
        assert!(
            v.ty == "Real" && v.variability == "continuous",
            "{model}: state or derivative {name} must be a continuous Real"
        );
        i
    };
    let states: Vec<(usize, usize)> =
        file.model.state.iter().map(|s| (decl_of(&s.name), decl_of(&s.derivative))).collect();
    let states = format!("&{states:?}");
    let (reals, integers, booleans) = (table("real"), table("integer"), table("boolean"));
    let mut accessors = String::new();
    for (kind, ty) in [("real", "f64"), ("integer", "i32"), ("boolean", "bool")] {
        let g = get.get(kind).cloned().unwrap_or_default();
        let s = set.get(kind).cloned().unwrap_or_default();
        let _ = write!(
            accessors,
            "    #[inline]\n    fn get_{kind}(&self, vr: u32) -> Option<{ty}> {{\n        match vr {{\n{g}            _ => None,\n        }}\n    }}\n\n    #[inline(always)]\n    fn set_{kind}(&mut self, vr: u32, value: {ty}) -> bool {{\n        match vr {{\n{s}            _ => return false,\n        }}\n        #[allow(unreachable_code)]\n        true\n    }}\n\n"
        );
    }
    let mut composition = String::new();
    for c in &file.model.compose {
        let component = &parsed[&c.model].0;
        let cmod = snake(&c.model);
        let (mut write_body, mut read_body) = (String::new(), String::new());
        for v in &component.variable {
            let own = field(&format!("{}.{}", c.prefix, v.name));
            match v.causality.as_str() {
                "parameter" => {
                    let _ = writeln!(write_body, "            v.{} = self.{own};", v.name);
                }
                "calculatedParameter" => {
                    let _ = writeln!(read_body, "            self.{own} = v.{};", v.name);
                }
                _ => {}
            }
        }
        let _ = write!(
            composition,
            "        /// Copies the `{p}.*` parameters into the component's variables.\n        pub fn write_{p}(&self, v: &mut super::{cmod}::Vars) {{\n{write_body}        }}\n\n        /// Copies the component's calculated parameters into `{p}.*`.\n        pub fn read_{p}(&mut self, v: &super::{cmod}::Vars) {{\n{read_body}        }}\n\n",
            p = c.prefix
        );
    }
    let composition = if composition.is_empty() {
        String::new()
    } else {
        format!("    impl Vars {{\n{composition}    }}\n\n")
    };
    format!(
        r#"/// Generated from `modelDescription/{model}.toml`.
#[allow(non_snake_case, unused_variables)]
pub mod {module} {{
    use super::*;

    /// Value references, per FMI base type.
    pub mod vr {{
{consts}    }}

    /// Every variable in declaration order (the order of modelDescription.xml).
    pub static VARIABLES: &[VarMeta] = &[
{meta}    ];

    /// The clocks of this model (FMI 3.0), by clock index.
    pub static CLOCKS: &[ClockMeta] = &[
{clock_meta}    ];

    /// Enumeration types declared by this model.
    pub static ENUMERATIONS: &[EnumMeta] = &[
{enums}    ];

    /// The model's metadata.
    pub static MODEL: ModelMeta = ModelMeta {{
        model_identifier: {model:?},
        guid: {guid:?},
        description: {desc:?},
        variables: VARIABLES,
        enumerations: ENUMERATIONS,
        clocks: CLOCKS,
        reals: {reals},
        integers: {integers},
        booleans: {booleans},
        computed_reals: {computed_reals},
        states: {states},
        directional_derivatives: {dd},
    }};

    /// Values of every variable, initialised with the start values of the description.
    #[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
    pub struct Vars {{
{fields}    }}

    impl Default for Vars {{
        fn default() -> Self {{
            Vars {{
{defaults}            }}
        }}
    }}

    impl VarStore for Vars {{
        fn meta() -> &'static ModelMeta {{
            &MODEL
        }}

        #[inline(always)]
        fn computed_reals_finite(&self) -> bool {{
            (0.0{finite}).is_finite()
        }}

{accessors}    }}

{composition}}}

"#,
        desc = file.model.description,
        dd = file.model.directional_derivatives
    )
}
