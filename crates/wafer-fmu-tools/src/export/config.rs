//! The exporter's configuration: start-value overrides per model, checked completely
//! before any file is written.
//!
//! ```toml
//! [trajectory]            # ScanTrajectory parameters
//! scan_length = 0.04
//! [plant]                 # WaferStagePlant parameters
//! disturbance_amplitude = 0.03
//! [controller]            # WaferStageController parameters
//! preset = "paper"        # or "theorem": h2 = rho^2 + rho (1 + h1) (Theorem 1)
//! algorithm = "FOSTA"     # item name or value of the Algorithm enumeration
//! ```
//!
//! Each key must be a parameter of its model, with the variable's type and within its
//! declared range; then the model is initialized with the values, so cross-parameter
//! conditions (a scan velocity not reachable within the stroke, a crossover above the
//! Nyquist frequency, ...) are rejected too, each with a message naming the key.

use crate::description::{ModelMeta, Start};
use std::collections::BTreeMap;
use wafer_fmu::fmi2::registry;
use wafer_fmu::fmi2::resources::check_value;

/// The sections of a configuration file and the model each configures. The testbed's
/// `trajectory.*`, `plant.*` and `controller.*` parameters take the values of the
/// component sections; `[testbed]` sets its own (`step`, `divergence_limit`).
pub const SECTIONS: [(&str, &str); 4] = [
    ("trajectory", "ScanTrajectory"),
    ("plant", "WaferStagePlant"),
    ("controller", "WaferStageController"),
    ("testbed", "WaferStageTestbed"),
];

/// The model whose section also takes the component sections' values.
const TESTBED: &str = "WaferStageTestbed";

/// The section of a configuration file that configures `model_identifier` (a model
/// without a short name is configured by its identifier, `[ModelIdentifier]`).
pub fn section_of(model_identifier: &str) -> &str {
    SECTIONS.iter().find(|(_, id)| *id == model_identifier).map_or(model_identifier, |(s, _)| *s)
}

/// Gain presets of the controller (`docs/model.md` §4.8, item 4).
pub const PRESETS: [&str; 2] = ["paper", "theorem"];

/// A checked configuration: start-value overrides per model identifier, and the
/// warnings the models raised.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Config {
    pub overrides: BTreeMap<&'static str, BTreeMap<String, Start>>,
    pub warnings: Vec<String>,
}

impl Config {
    /// The overrides of one model (empty when the file did not mention it). For the
    /// testbed: its own section plus the component sections under their prefixes.
    pub fn of(&self, model_identifier: &str) -> BTreeMap<String, Start> {
        let mut out = self.overrides.get(model_identifier).cloned().unwrap_or_default();
        if model_identifier == TESTBED {
            for (section, id) in &SECTIONS[..3] {
                for (k, v) in self.overrides.get(id).into_iter().flatten() {
                    out.insert(format!("{section}.{k}"), *v);
                }
            }
        }
        out
    }

    /// The start values as compiled, checked like a file, so that their notices (ANN_FSA's
    /// gains outside Theorem 1) are in `warnings` too.
    pub fn compiled() -> Result<Self, String> {
        Self::parse("", "the default configuration")
    }

    /// Parses and checks a configuration file's text; `source` names it in messages.
    pub fn parse(text: &str, source: &str) -> Result<Self, String> {
        let table: toml::Table =
            toml::from_str(text).map_err(|e| format!("{source}: not valid TOML: {e}"))?;
        let mut cfg = Config::default();
        for (section, value) in &table {
            let named = SECTIONS.iter().find(|(s, _)| s == section).map(|(_, id)| *id);
            let unnamed = || {
                ModelMeta::by_identifier(section)
                    .map(|m| m.model_identifier)
                    .filter(|id| section_of(id) == *id)
            };
            let Some(id) = named.or_else(unnamed) else {
                let names: Vec<&str> = SECTIONS.iter().map(|(s, _)| *s).collect();
                return Err(format!(
                    "{source}: unknown key or section [{section}]; expected one of [{}]",
                    names.join("], [")
                ));
            };
            let model = ModelMeta::by_identifier(id).expect("section names a model of this crate");
            let entries =
                value.as_table().ok_or_else(|| format!("{source}: {section} must be a table [{section}]"))?;
            let mut values = BTreeMap::new();
            let mut preset = None;
            for (key, v) in entries {
                if section == "controller" && key == "preset" {
                    let p = v.as_str().filter(|p| PRESETS.contains(p)).ok_or_else(|| {
                        format!("{source}: [controller] preset = {v}; expected \"paper\" or \"theorem\"")
                    })?;
                    preset = Some(p);
                    continue;
                }
                let start = check_value(model, key, v).map_err(|e| format!("{source}: [{section}] {e}"))?;
                values.insert(key.clone(), start);
            }
            if let Some(p) = preset {
                if values.contains_key("h2") {
                    return Err(format!(
                        "{source}: [controller] gives both preset = \"{p}\" and h2; a preset sets h2, so give one of them"
                    ));
                }
                let real = |name: &str, default: f64| match values.get(name) {
                    Some(Start::Real(x)) => *x,
                    _ => default,
                };
                let h2 = match p {
                    "paper" => 30.0,
                    _ => {
                        let rho = real("rho", 0.2);
                        rho * rho + rho * (1.0 + real("h1", 500.0))
                    }
                };
                let h2_var = model.by_name("h2").expect("controller has h2");
                h2_var.check_range(h2).map_err(|e| format!("{source}: [controller] preset \"{p}\": {e}"))?;
                values.insert("h2".into(), Start::Real(h2));
            }
            cfg.overrides.insert(id, values);
        }
        cfg.check_models(source)?;
        Ok(cfg)
    }

    /// Initializes each model with its overrides to catch conditions across parameters.
    fn check_models(&mut self, source: &str) -> Result<(), String> {
        for model in registry::models() {
            let id = model.model_identifier;
            let section = section_of(id);
            let values: Vec<(String, Start)> = self.of(id).into_iter().collect();
            let r = registry::by_identifier(id).expect("a registered model");
            let warnings = (r.check)(&values).map_err(|e| format!("{source}: [{section}] {e}"))?;
            // The testbed repeats its components' warnings.
            if id != TESTBED {
                self.warnings.extend(warnings.into_iter().map(|w| format!("[{section}] {w}")));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(text: &str) -> String {
        Config::parse(text, "cfg.toml").unwrap_err()
    }

    #[test]
    fn accepts_overrides_and_presets() {
        let c =
            Config::parse("[plant]\ndisturbance_amplitude = 0.03\n[controller]\nalgorithm = \"PID\"\n", "x")
                .unwrap();
        assert_eq!(c.of("WaferStagePlant")["disturbance_amplitude"], Start::Real(0.03));
        assert_eq!(c.of("WaferStageController")["algorithm"], Start::Integer(1));
        let t = Config::parse("[controller]\nalgorithm = 1\npreset = \"theorem\"\n", "x").unwrap();
        match t.of("WaferStageController")["h2"] {
            Start::Real(h2) => assert!((h2 - 100.24).abs() < 1e-9),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn rejects_with_the_key_and_range() {
        assert!(err("[plantt]\nmass = 1\n").contains("unknown key or section [plantt]"));
        let e = err("[plant]\nmas = 1.0\n");
        assert!(e.contains("no parameter mas") && e.contains("mass"), "{e}");
        let e = err("[plant]\nmass = \"heavy\"\n");
        assert!(e.contains("mass must be a Real"), "{e}");
        let e = err("[plant]\nmass = -1.0\n");
        assert!(e.contains("mass = -1 is out of range") && e.contains("[0.001, 10000.0] kg"), "{e}");
        let e = err("[plant]\nposition = 1.0\n");
        assert!(e.contains("not a parameter"), "{e}");
        let e = err("[trajectory]\nscan_length = 0.001\n");
        assert!(e.contains("scan_velocity") && e.contains("reachable"), "{e}");
        let e = err("[controller]\nalgorithm = \"LQR\"\n");
        assert!(e.contains("PID") && e.contains("ANN_FSA"), "{e}");
        let e = err("[controller]\npreset = \"best\"\n");
        assert!(e.contains("\"paper\" or \"theorem\""), "{e}");
        let e = err("[controller]\nalgorithm = \"PID\"\npid_crossover_frequency = 600.0\n");
        assert!(e.contains("pid_crossover_frequency") && e.contains("Nyquist"), "{e}");
        assert!(err("[plant\n").contains("not valid TOML"));
    }
}
