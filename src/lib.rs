//! The FMU library: FMI 2.0 and FMI 3.0 Co-Simulation (and Model Exchange for the plant)
//! FMUs of a wafer-stage motion-control loop, built as the cdylib inside every archive.
//!
//! * [`description`], [`fmi2`], [`fmi3`]: the FMI framework. It names no model: the
//!   exported C functions find the models in [`models::REGISTRY`]. All `extern "C"`, raw
//!   pointers and `unsafe` live in `fmi2/api.rs`, `fmi2/logger.rs`, `fmi2/types.rs`,
//!   `fmi3/api.rs`, `fmi3/model_exchange.rs` and `fmi3/types.rs`.
//! * [`models`]: the FMUs, binding the variables generated from `modelDescription/` to the
//!   components of [`wafer_core`] (re-exported here as [`control`], [`plant`],
//!   [`trajectory`]).
//!
//! The tools that write, import and study these FMUs (the exporter, the masters, the
//! experiment) are the `wafer-fmu-tools` package; none of their dependencies is linked
//! into an FMU.

#![deny(unsafe_code)]

pub mod description;
pub mod fmi2;
pub mod fmi3;
pub mod models;

pub use wafer_core::{control, grid, plant, trajectory};
