//! The FMI 3.0 Co-Simulation and Model Exchange interfaces of the same models: the
//! exported `fmi3*` C functions. The instance, its state machine, the argument checks, the
//! FMU states and their byte format are those of [`crate::fmi2`]; this module only
//! translates FMI 3.0's calls, types and value references ([`crate::description::fmi3_vr`])
//! to them. [`api`] holds the functions of every interface and Co-Simulation's,
//! [`model_exchange`] those of Model Exchange (the models with continuous states).

pub mod api;
pub mod model_exchange;
pub mod types;
