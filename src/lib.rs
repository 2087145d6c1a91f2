//! FMI 2.0 Co-Simulation FMUs of a wafer-stage motion-control loop and their exporter.
//!
//! * [`control`], [`plant`], [`trajectory`]: the controllers (PID, SMC, FOSTA, ANN-FSA),
//!   the stage and the scan reference as plain Rust.
//! * [`description`]: the variables of each model, generated from `modelDescription/`.
//! * [`fmi2`]: the FMI framework and the exported C API (the only `unsafe` code).
//! * [`models`]: the three FMUs binding the variables to the components.

pub mod control;
pub mod description;
pub mod experiment;
pub mod export;
pub mod fmi2;
pub mod master;
pub mod models;
pub mod plant;
pub mod trajectory;
