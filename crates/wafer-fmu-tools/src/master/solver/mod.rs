//! The integrator behind a Model Exchange plant, as one small interface: the master's
//! Model Exchange stepping ([`super::me`]) hands a [`System`] (the FMU's derivatives
//! dx/dt = f(t, x) and event indicators z(t, x)) to a [`Solver`], which advances it one
//! accepted, error-controlled step at a time, never past a stop time, and stops at the
//! first sign change of an event indicator (located to the event instant). After every
//! event the master restarts it from the FMU's states ([`Solver::reset`]).
//!
//! Another solver is one more file here implementing [`Solver`]; today's is SUNDIALS
//! CVODE's BDF ([`cvode`]).

#[cfg(feature = "model-exchange")]
pub mod cvode;

use crate::import::host::HostError;

/// The continuous part of a Model Exchange FMU, as the solver sees it.
pub trait System {
    /// dx/dt at (t, x).
    fn derivatives(&mut self, t: f64, x: &[f64], dx: &mut [f64]) -> Result<(), HostError>;
    /// The event indicators at (t, x); a sign change between two points is a state event.
    fn indicators(&mut self, t: f64, x: &[f64], z: &mut [f64]) -> Result<(), HostError>;
}

/// Where one solver step ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reached {
    /// The time reached (at most the stop time).
    pub t: f64,
    /// An event indicator changed sign: `t` is its root, the state event's instant.
    pub root: bool,
}

/// Relative and absolute tolerances of the error control: the local error of each state
/// x_i is kept below `rtol |x_i| + atol nominal_i`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    pub rtol: f64,
    pub atol: f64,
}

impl Default for Tolerances {
    /// rtol 1e-11, atol 1e-13: the Model Exchange plant follows the co-simulation plant
    /// (DOPRI5 at 1e-13 m) to 6e-12 m over the whole scan (PID, SMC).
    fn default() -> Self {
        Tolerances { rtol: 1e-11, atol: 1e-13 }
    }
}

impl Tolerances {
    /// Checks both: finite, greater than 0, rtol less than 1.
    pub fn new(rtol: f64, atol: f64) -> Result<Self, String> {
        if !(rtol.is_finite() && rtol > 0.0 && rtol < 1.0) {
            return Err(format!(
                "--plant-rtol {rtol}: expected a finite number greater than 0 and less than 1"
            ));
        }
        if !(atol.is_finite() && atol > 0.0) {
            return Err(format!("--plant-atol {atol}: expected a finite number greater than 0"));
        }
        Ok(Tolerances { rtol, atol })
    }
}

/// An error-controlled integrator with root finding.
pub trait Solver {
    /// The method, for messages (e.g. "CVODE BDF").
    fn name(&self) -> &'static str;
    /// Starts (or restarts, after an event) at time `t` from state `x`; `nominal` scales
    /// the absolute tolerance of each state.
    fn reset(&mut self, t: f64, x: &[f64], nominal: &[f64]) -> Result<(), HostError>;
    /// One accepted step towards `stop`, never past it; `x` is the state at the time
    /// reached. Stops earlier at a root of the event indicators.
    fn step(&mut self, system: &mut dyn System, stop: f64, x: &mut [f64]) -> Result<Reached, HostError>;
}

/// The solver the master integrates Model Exchange plants with, for `nx` states and `nz`
/// event indicators.
#[cfg(feature = "model-exchange")]
pub fn default_solver(nx: usize, nz: usize, tolerances: Tolerances) -> Result<Box<dyn Solver>, HostError> {
    Ok(Box::new(cvode::Cvode::new(nx, nz, tolerances)?))
}

/// Without the `model-exchange` feature there is no integrator: a Model Exchange plant is
/// refused with a message.
#[cfg(not(feature = "model-exchange"))]
pub fn default_solver(nx: usize, nz: usize, tolerances: Tolerances) -> Result<Box<dyn Solver>, HostError> {
    let _ = (nx, nz, tolerances);
    Err(HostError(
        "this build of the tools has no Model Exchange integrator (built without the feature \
         model-exchange); run the plant as Co-Simulation or rebuild with the default features"
            .into(),
    ))
}

/// The name of [`default_solver`]'s method.
#[cfg(feature = "model-exchange")]
pub const DEFAULT_SOLVER: &str = cvode::NAME;
/// The name of [`default_solver`]'s method.
#[cfg(not(feature = "model-exchange"))]
pub const DEFAULT_SOLVER: &str = "no integrator (built without the model-exchange feature)";
