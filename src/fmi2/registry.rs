//! The table through which the exported functions reach the models.
//!
//! The framework names no model: `fmi2Instantiate` and `fmi3Instantiate*` find the model
//! whose GUID (instantiation token) they are given in the table the models provide,
//! [`crate::models::REGISTRY`], and create its instance through the function recorded
//! there. A new model is one module implementing [`Model`] plus its description in
//! `modelDescription/`, registered with one line, [`Registration::of`].

use super::instance::{Component, Instance};
use super::logger::Logger;
use super::model::Model;
use super::resources::StartValues;
use crate::description::{FmiVersion, ModelMeta, Start, VarStore};

/// Creates an instance of one model for the FMI version given: Model Exchange when the flag
/// is set, else Co-Simulation.
pub type Create = fn(Logger, &StartValues, FmiVersion, bool) -> Result<Box<dyn Component>, String>;

/// One model of the library: its description and how to instantiate it.
#[derive(Clone, Copy)]
pub struct Registration {
    /// The model's description (generated from its `modelDescription/*.toml`).
    pub meta: fn() -> &'static ModelMeta,
    /// Its instance constructor.
    pub create: Create,
    /// Checks a set of start values as instantiation and initialization would (each value,
    /// then the conditions across parameters), returning the model's warnings.
    pub check: fn(&[(String, Start)]) -> Result<Vec<String>, String>,
}

impl Registration {
    /// The registration of the model `M`.
    pub const fn of<M: Model>() -> Registration {
        Registration { meta: <M::Vars as VarStore>::meta, create: create::<M>, check: check::<M> }
    }
}

/// A new instance of `M` with the start values `start` applied to its variables.
fn create<M: Model>(
    logger: Logger,
    start: &StartValues,
    version: FmiVersion,
    model_exchange: bool,
) -> Result<Box<dyn Component>, String> {
    let mut vars = M::Vars::default();
    for (name, value) in &start.values {
        vars.set_start(name, *value)?;
    }
    if model_exchange {
        return Ok(Box::new(Instance::<M>::model_exchange(logger, vars, version)?));
    }
    Ok(Box::new(Instance::<M>::for_version(logger, vars, version)))
}

/// Applies `values` to the start values of `M` and initializes it at t = 0.
fn check<M: Model>(values: &[(String, Start)]) -> Result<Vec<String>, String> {
    let mut vars = M::Vars::default();
    for (name, value) in values {
        vars.set_start(name, *value)?;
    }
    let mut warnings = Vec::new();
    M::initialize(&mut vars, 0.0, &mut warnings)?;
    Ok(warnings)
}

/// The registered models' descriptions, in the order of the registry.
pub fn models() -> impl Iterator<Item = &'static ModelMeta> {
    crate::models::REGISTRY.iter().map(|r| (r.meta)())
}

/// The registration of the model with this model identifier.
pub fn by_identifier(id: &str) -> Option<&'static Registration> {
    crate::models::REGISTRY.iter().find(|r| (r.meta)().model_identifier == id)
}
