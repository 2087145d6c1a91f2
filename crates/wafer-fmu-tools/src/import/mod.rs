//! Other FMUs, as a master sees them: [`description`] reads any FMU's
//! `modelDescription.xml` (FMI 2.0 or 3.0: variables, causality, units, binaries); [`host`]
//! loads an FMI 2.0 Co-Simulation binary and calls it through the C API, [`host3`] an FMI
//! 3.0 one; [`any`] picks the host from the archive's FMI version.

pub mod any;
pub mod description;
pub mod host;
pub mod host3;
