//! FMI 2.0 and FMI 3.0 Co-Simulation FMUs of a wafer-stage motion-control loop and their exporter.
//!
//! * [`control`], [`plant`], [`trajectory`]: the controllers (PID, SMC, FOSTA, ANN-FSA),
//!   the stage and the scan reference as plain Rust.
//! * [`description`]: the variables of each model, generated from `modelDescription/`.
//! * [`fmi2`]: the FMI framework and the exported FMI 2.0 C API (with [`fmi3`], the only
//!   `unsafe` code).
//! * [`fmi3`]: the exported FMI 3.0 C API on the same framework.
//! * [`models`]: the three FMUs binding the variables to the components.

pub mod control;
pub mod description;
pub mod experiment;
pub mod export;
pub mod fmi2;
pub mod fmi3;
pub mod master;
pub mod models;
pub mod plant;
pub mod trajectory;
