//! A loop as the command line (`wafer-fmu simulate`, `tune`) and the Python extension
//! describe it: the settings `MODEL.NAME=VALUE`, and the user's plant with its interface,
//! tolerances, mapping `ROLE=NAME*FACTOR` and start values `NAME=VALUE`. Everything is
//! checked against the plant's description before any binary is loaded.

use super::solver::Tolerances;
use super::{LoopFmus, PlantMap, PlantOptions};
use crate::description::{Kind, Start};
use crate::export::config::Config;
use crate::import::any::AnyFmu;
use crate::import::description::{Description, Interface};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Parses `MODEL.NAME=VALUE` settings into a configuration-file text and checks it like one.
pub fn settings(set: &[String]) -> Result<Config, String> {
    let mut sections: BTreeMap<&str, Vec<String>> = BTreeMap::new();
    for s in set {
        let (key, value) =
            s.split_once('=').ok_or_else(|| format!("--set {s}: expected MODEL.NAME=VALUE"))?;
        let (model, name) =
            key.split_once('.').ok_or_else(|| format!("--set {s}: expected MODEL.NAME=VALUE"))?;
        let value = value.trim();
        let is_literal = value.parse::<f64>().is_ok() || value == "true" || value == "false";
        let v = if is_literal { value.to_string() } else { format!("{value:?}") };
        sections.entry(model).or_default().push(format!("{name} = {v}"));
    }
    let mut text = String::new();
    for (m, lines) in sections {
        text.push_str(&format!("[{m}]\n{}\n", lines.join("\n")));
    }
    Config::parse(&text, "--set")
}

/// The user's plant as asked for (`--plant`, `--plant-interface`, `--plant-rtol`,
/// `--plant-atol`, `--map`, `--plant-set`); no plant: this project's `WaferStagePlant`.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantRequest {
    pub plant: Option<PathBuf>,
    pub interface: Option<String>,
    pub rtol: f64,
    pub atol: f64,
    pub map: Vec<String>,
    pub plant_set: Vec<String>,
}

impl Default for PlantRequest {
    fn default() -> Self {
        let t = Tolerances::default();
        PlantRequest {
            plant: None,
            interface: None,
            rtol: t.rtol,
            atol: t.atol,
            map: vec![],
            plant_set: vec![],
        }
    }
}

impl PlantRequest {
    /// Refuses `--set plant.NAME=...` with a plant of the user's (its parameters go
    /// through `--plant-set`).
    pub fn check_settings(&self, set: &[String]) -> Result<(), String> {
        if self.plant.is_some() {
            if let Some(s) = set.iter().find(|s| s.starts_with("plant.")) {
                return Err(format!(
                    "--set {s}: with --plant, set the plant's parameters with --plant-set NAME=VALUE"
                ));
            }
        }
        Ok(())
    }

    /// The interface asked for and the tolerances, checked.
    pub fn options(&self) -> Result<PlantOptions, String> {
        let interface = self.interface.as_deref().map(PlantOptions::parse_interface).transpose()?;
        Ok(PlantOptions { interface, tolerances: Tolerances::new(self.rtol, self.atol)? })
    }

    /// The loop's archives from `dir` with this plant (checked before anything runs), and
    /// the plant's start values.
    pub fn open(&self, dir: &Path) -> Result<(LoopFmus, BTreeMap<String, Start>), String> {
        let Some(plant) = &self.plant else {
            if let Some(first) = self.map.first().or(self.plant_set.first()) {
                return Err(format!("{first}: --map and --plant-set need --plant FILE.fmu"));
            }
            if let Some(i) = &self.interface {
                return Err(format!("--plant-interface {i}: needs --plant FILE.fmu"));
            }
            return Ok((LoopFmus::open(dir)?, BTreeMap::new()));
        };
        let (map, options, values, _) = self.checked(plant)?;
        let loaded = LoopFmus::with_plant_options(dir, plant, map, options)?;
        Ok((loaded, values))
    }

    /// The plant alone (`--plant` required), checked like [`PlantRequest::open`]: the archive
    /// opened for the interface taken, its mapping, options and start values.
    pub fn open_plant(&self) -> Result<(AnyFmu, PlantMap, PlantOptions, BTreeMap<String, Start>), String> {
        let plant = self.plant.as_ref().ok_or("--plant FILE.fmu is needed")?;
        let (map, options, values, _) = self.checked(plant)?;
        let interface = options.interface.unwrap_or(Interface::CoSimulation);
        let fmu =
            AnyFmu::open_as(plant, interface).map_err(|e| format!("--plant {}: {e}", plant.display()))?;
        Ok((fmu, map, options, values))
    }

    /// The plant (`--plant` required) checked like [`PlantRequest::open`], without loading
    /// its binary: its description and the interface it runs as.
    pub fn check(&self) -> Result<(Description, Interface), String> {
        let plant = self.plant.as_ref().ok_or("--plant FILE.fmu is needed")?;
        let (_, options, _, d) = self.checked(plant)?;
        Ok((d, options.interface.unwrap_or(Interface::CoSimulation)))
    }

    /// The mapping, the options (the interface the plant runs as) and the start values of
    /// `plant`, checked against its description, and the description.
    fn checked(
        &self,
        plant: &Path,
    ) -> Result<(PlantMap, PlantOptions, BTreeMap<String, Start>, Description), String> {
        let map = PlantMap::parse(&self.map)?;
        let options = self.options()?;
        let (d, interface) = LoopFmus::check_plant_as(plant, &map, options.interface)?;
        let values = plant_values(&self.plant_set, &d)?;
        Ok((map, PlantOptions { interface: Some(interface), ..options }, values, d))
    }
}

/// The plant's start values from `--plant-set NAME=VALUE` entries, each checked against
/// the plant's description `d`: a parameter or input of it, the value of its type.
pub fn plant_values(entries: &[String], d: &Description) -> Result<BTreeMap<String, Start>, String> {
    let mut values = BTreeMap::new();
    for entry in entries {
        let (name, value) =
            entry.split_once('=').ok_or_else(|| format!("--plant-set {entry}: expected NAME=VALUE"))?;
        let (name, value) = (name.trim(), value.trim());
        let v = d.variable(name).ok_or_else(|| {
            format!(
                "--plant-set {entry}: the plant {} has no variable {name:?}; its parameters: {}",
                d.model_name,
                d.list("parameter")
            )
        })?;
        if !matches!(v.causality.as_str(), "parameter" | "input") {
            return Err(format!(
                "--plant-set {entry}: {name} is a {} variable; expected a parameter or an input; its parameters: {}",
                v.causality,
                d.list("parameter")
            ));
        }
        let start = match v.kind {
            Some(Kind::Real) => value.parse().ok().filter(|x: &f64| x.is_finite()).map(Start::Real),
            Some(Kind::Integer) => value.parse().ok().map(Start::Integer),
            Some(Kind::Boolean) => value.parse().ok().map(Start::Boolean),
            None => None,
        }
        .ok_or_else(|| {
            format!(
                "--plant-set {entry}: {value:?} is not a valid value for {name}, a {} variable",
                v.type_name
            )
        })?;
        values.insert(name.to_string(), start);
    }
    Ok(values)
}
