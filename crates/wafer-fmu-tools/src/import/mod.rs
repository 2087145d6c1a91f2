//! Other FMUs, as a master sees them: [`description`] reads any FMU's
//! `modelDescription.xml` (variables, causality, units, binaries); [`host`] loads an FMI 2.0
//! Co-Simulation binary and calls it through the C API.

pub mod description;
pub mod host;
