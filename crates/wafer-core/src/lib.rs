//! The wafer stage's models as plain `no_std` Rust: what an FMU simulates is what a
//! real-time target runs.
//!
//! * [`control`]: the sampled-data controllers PID, SMC, FOSTA and ANN-FSA, and the
//!   compressed Grunwald-Letnikov fractional operator (`docs/model.md` §4, §5).
//! * [`plant`]: the stage, its disturbances, sensor and integrators (`docs/model.md` §2).
//! * [`trajectory`]: the scan reference in closed form (`docs/model.md` §3).
//! * [`grid`]: how a time instant is read on a sample grid (`docs/model.md` §1.4).
//! * [`shown`]: numbers in messages as people write them.
//!
//! No FMI type appears here. With the default feature `std` the math is the standard
//! library's (the FMUs' results); without it (e.g. `thumbv7em-none-eabihf`) the same code
//! runs on the `libm` crate. Memory is allocated only when a controller is built (the
//! fractional operator's buffers, error messages); [`control::Controller::step`] and the
//! plant's integration step allocate nothing.

#![cfg_attr(not(test), no_std)]
#![deny(unsafe_code)]

extern crate alloc;

pub mod control;
pub mod grid;
#[cfg(not(feature = "std"))]
mod math;
pub mod plant;
pub mod shown;
pub mod trajectory;
