//! The FMI 2.0 Co-Simulation and Model Exchange framework (its instance also serves
//! [`crate::fmi3`]): the generic instance with the standard's state machine, argument
//! checks, logging, FMU states and the exported C functions. Models implement
//! [`model::Model`] and never see an FMI type; all `extern "C"`, raw pointers and `unsafe`
//! live in `api.rs`, `logger.rs` and `types.rs`.

pub mod api;
pub mod instance;
pub mod logger;
pub mod model;
pub mod registry;
pub mod resources;
pub mod state;
pub mod types;
