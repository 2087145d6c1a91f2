//! The tools around the wafer-stage FMUs (the `wafer-fmu` command): everything that
//! writes, imports and studies FMUs, and nothing an FMU links.
//!
//! * [`description`]: `modelDescription.xml` (FMI 2.0 and 3.0) and the HTML documentation
//!   written from the FMU library's metadata.
//! * [`export`]: the exporter (configuration, archives, the SSP package).
//! * [`import`]: reading any FMU's description, and loading its binary (the host).
//! * [`master`]: the Jacobi co-simulation of the loop through the C API.
//! * [`experiment`]: the paper's experiment, its metrics, the tuning and the plots.
//! * [`cli`]: the `wafer-fmu` command line (its binary and the Python package run it).

#![deny(unsafe_code)]

pub mod analyze;
pub mod cli;
pub mod description;
pub mod experiment;
pub mod export;
pub mod import;
pub mod master;
