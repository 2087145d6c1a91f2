//! The FMI 3.0 Co-Simulation interface of the same models: the exported `fmi3*` C
//! functions. The instance, its state machine, the argument checks, the FMU states and
//! their byte format are those of [`crate::fmi2`]; this module only translates FMI 3.0's
//! calls, types and value references ([`crate::description::fmi3_vr`]) to them.

pub mod api;
pub mod types;
