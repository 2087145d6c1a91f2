//! The FMUs of this library as [`Model`](crate::fmi2::model::Model)s: each binds the
//! generated variable store of its `modelDescription/*.toml` to a plain Rust component of
//! [`wafer_core`] (the trajectory, the plant, the controllers), and [`REGISTRY`] is the
//! one list of them that the framework's exported functions dispatch through.
//!
//! A new model is a module here implementing `Model`, its `modelDescription/NAME.toml`
//! (from which `build.rs` generates the module `name` with its value references and
//! `Vars`), and one line in [`REGISTRY`].

mod controller;
mod plant;
mod testbed;
mod trajectory;

use crate::description::*;
use crate::fmi2::registry::Registration;

pub use controller::{Algorithm, ControllerModel};
pub use plant::PlantModel;
pub use testbed::TestbedModel;
pub use trajectory::TrajectoryModel;
pub use wafer_core::grid::{grid_instant, on_grid, INSTANT_TOLERANCE};

// The generated description modules (`scan_trajectory`, `wafer_stage_plant`, ...) and
// `DESCRIPTIONS`.
include!(concat!(env!("OUT_DIR"), "/models.rs"));

/// Every model of the library, in export order: the three loop components, then the
/// testbed that composes them.
pub static REGISTRY: [Registration; 4] = [
    Registration::of::<TrajectoryModel>(),
    Registration::of::<PlantModel>(),
    Registration::of::<ControllerModel>(),
    Registration::of::<TestbedModel>(),
];

#[cfg(test)]
mod tests {
    use super::*;
    use wafer_core::control::{ann_fsa::AnnFsaParams, fosta::FostaParams, pid::PidParams, smc::SmcParams};
    use wafer_core::plant::PlantParams;
    use wafer_core::trajectory::TrajectoryParams;

    /// `wafer-core`'s `Default` parameters (what a real-time target gets without a
    /// description) are the start values of `modelDescription/*.toml`, field by field.
    #[test]
    fn the_cores_defaults_are_the_descriptions_start_values() {
        assert_eq!(PlantModel::params(&wafer_stage_plant::Vars::default()).unwrap(), PlantParams::default());
        assert_eq!(
            TrajectoryModel::params(&scan_trajectory::Vars::default()).unwrap(),
            TrajectoryParams::default()
        );
        let c = wafer_stage_controller::Vars::default();
        assert_eq!(controller::pid_params(&c), PidParams::default());
        assert_eq!(controller::smc_params(&c), SmcParams::default());
        assert_eq!(controller::fosta_params(&c), FostaParams::default());
        assert_eq!(controller::ann_fsa_params(&c), AnnFsaParams::default());
    }

    #[test]
    fn every_description_is_registered_once_and_every_registration_has_a_description() {
        let registered: Vec<&str> = REGISTRY.iter().map(|r| (r.meta)().model_identifier).collect();
        let mut described: Vec<&str> = DESCRIPTIONS.iter().map(|m| m.model_identifier).collect();
        let mut sorted = registered.clone();
        sorted.sort();
        sorted.dedup();
        described.sort();
        assert_eq!(sorted.len(), registered.len(), "a model is registered twice: {registered:?}");
        assert_eq!(sorted, described, "models/REGISTRY against modelDescription/*.toml");
    }
}
