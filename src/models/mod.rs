//! The three FMUs as [`Model`](crate::fmi2::model::Model)s: each binds the generated
//! variable store of its `modelDescription/*.toml` to a plain Rust component
//! ([`crate::trajectory`], [`crate::plant`], [`crate::control`]).

mod controller;
mod plant;
mod testbed;
mod trajectory;

pub use controller::{Algorithm, ControllerModel};
pub use plant::PlantModel;
pub use testbed::TestbedModel;
pub use trajectory::TrajectoryModel;

/// Sample instants and communication points closer than this fraction of a period are
/// the same instant.
pub(crate) const INSTANT_TOLERANCE: f64 = 1e-9;
