//! Sampled-data controllers of the wafer stage (safe Rust, no FMI types).
//!
//! Every controller implements [`Controller`]: one call of [`Controller::step`] is one
//! sample at instant `k T`. The common conventions (`docs/model.md` §4.2):
//!
//! * tracking error `e = p_meas - r` (the sliding-mode family; PID works on `-e`),
//! * velocity estimate `v = r' + (e_k - e_{k-1}) / T` (with `e_{-1} = e_0`),
//! * output saturation `u = clamp(u_raw, -current_limit, +current_limit)` in amperes,
//! * the controller only knows the nominal model `p'' = A_bar p' + B_bar u`.
//!
//! Controllers allocate in `new` only; `step` never allocates.

#[cfg(not(feature = "std"))]
use crate::math::Float;
use alloc::{format, string::String};
pub mod ann_fsa;
pub mod fosta;
pub mod fractional;
pub mod pid;
pub mod smc;
#[cfg(test)]
mod test_support;

use core::fmt;
use serde::{Deserialize, Serialize};

/// Inputs sampled at one sample instant.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sample {
    /// Measured stage position p_meas [m].
    pub position_measured: f64,
    /// Reference position r [m].
    pub reference_position: f64,
    /// Reference velocity r' [m/s].
    pub reference_velocity: f64,
    /// Reference acceleration r'' [m/s^2].
    pub reference_acceleration: f64,
}

impl Sample {
    /// Returns the name and value of the first non-finite field, if any.
    pub fn first_non_finite(&self) -> Option<(&'static str, f64)> {
        [
            ("position_measured", self.position_measured),
            ("reference_position", self.reference_position),
            ("reference_velocity", self.reference_velocity),
            ("reference_acceleration", self.reference_acceleration),
        ]
        .into_iter()
        .find(|(_, v)| !v.is_finite())
    }
}

/// What one sample produces: the (saturated) current command and diagnostics.
/// Diagnostics that a controller does not have are 0.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Command {
    /// Current command after saturation [A].
    pub current: f64,
    /// Tracking error e = p_meas - r [m].
    pub tracking_error: f64,
    /// Sliding variable (SMC: s in m/s; FOSTA/ANN-FSA: z in length_unit/s).
    pub sliding_variable: f64,
    /// Equivalent-control part of the current [A] (before saturation).
    pub u_eq: f64,
    /// Super-twisting (or switching) part of the current [A] (before saturation).
    pub u_st: f64,
    /// Neural-network compensation part of the current [A] (before saturation).
    pub u_nn: f64,
    /// Network estimate f_hat = W^T h(x) [length_unit/s^2].
    pub nn_estimate: f64,
}

/// Why a sample could not be computed. The controller state is left unchanged.
#[derive(Debug, Clone, PartialEq)]
pub enum StepError {
    /// An input was NaN or infinite.
    NonFiniteInput { name: &'static str, value: f64 },
    /// The control law produced a NaN or infinite value (diverged).
    NonFiniteOutput { name: &'static str, value: f64 },
}

impl fmt::Display for StepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StepError::NonFiniteInput { name, value } => {
                write!(f, "input {name} = {value} is not finite; expected a finite number")
            }
            StepError::NonFiniteOutput { name, value } => write!(
                f,
                "the control law produced {name} = {value}; expected a finite number (the loop diverged)"
            ),
        }
    }
}

impl core::error::Error for StepError {}

/// A parameter outside its valid range.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamError {
    /// Parameter name, as in the FMU interface (e.g. `h1`, `sample_period`).
    pub name: &'static str,
    /// The rejected value.
    pub value: f64,
    /// The valid range in words, e.g. "(0, 1)" or "> 0 and finite".
    pub expected: String,
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "parameter {} = {} is out of range; expected {}", self.name, self.value, self.expected)
    }
}

impl core::error::Error for ParamError {}

/// Checks `value > 0` and finite.
pub fn require_positive(name: &'static str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ParamError { name, value, expected: "> 0 and finite".into() })
    }
}

/// Checks `value >= 0` and finite.
pub fn require_non_negative(name: &'static str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ParamError { name, value, expected: ">= 0 and finite".into() })
    }
}

/// Checks `lo < value < hi` (open interval).
pub fn require_open(name: &'static str, value: f64, lo: f64, hi: f64) -> Result<(), ParamError> {
    if value.is_finite() && value > lo && value < hi {
        Ok(())
    } else {
        Err(ParamError { name, value, expected: format!("in ({lo}, {hi})") })
    }
}

/// Checks `lo < value <= hi`.
pub fn require_half_open(name: &'static str, value: f64, lo: f64, hi: f64) -> Result<(), ParamError> {
    if value.is_finite() && value > lo && value <= hi {
        Ok(())
    } else {
        Err(ParamError { name, value, expected: format!("in ({lo}, {hi}]") })
    }
}

/// The sign function with `sgn(0) = 0` (unlike `f64::signum`, which gives 1 at +0).
pub fn sgn(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// `sig^a(x) = sgn(x) |x|^a`.
pub fn sig_pow(x: f64, a: f64) -> f64 {
    sgn(x) * x.abs().powf(a)
}

/// Parameters every controller shares (`docs/model.md` §4.2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CommonParams {
    /// Sample period T [s] (default 1e-3).
    pub sample_period: f64,
    /// Nominal A_bar of p'' = A_bar p' + B_bar u [1/s] (default -1.092).
    pub a_nominal: f64,
    /// Nominal B_bar [m/(s^2 A)] (default 3.9124).
    pub b_nominal: f64,
    /// Output saturation [A] (default 3).
    pub current_limit: f64,
}

impl Default for CommonParams {
    fn default() -> Self {
        CommonParams { sample_period: 1e-3, a_nominal: -1.092, b_nominal: 3.9124, current_limit: 3.0 }
    }
}

impl CommonParams {
    /// `docs/model.md` §4.9: T > 0 finite, B_bar non-zero finite, A_bar finite,
    /// current_limit > 0.
    pub fn validate(&self) -> Result<(), ParamError> {
        require_positive("sample_period", self.sample_period)?;
        if !(self.b_nominal.is_finite() && self.b_nominal != 0.0) {
            return Err(ParamError {
                name: "B_nominal",
                value: self.b_nominal,
                expected: "non-zero and finite".into(),
            });
        }
        if !self.a_nominal.is_finite() {
            return Err(ParamError { name: "A_nominal", value: self.a_nominal, expected: "finite".into() });
        }
        require_positive("current_limit", self.current_limit)
    }

    /// `clamp(u, -current_limit, current_limit)`.
    pub fn saturate(&self, u: f64) -> f64 {
        u.clamp(-self.current_limit, self.current_limit)
    }
}

/// Backward-difference velocity estimate shared by all controllers:
/// `v = r' + (e_k - e_{k-1}) / T`, with `e_{-1} = e_0` on the first sample.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ErrorHistory {
    previous: Option<f64>,
}

impl ErrorHistory {
    /// Returns `(e_k - e_{k-1}) / T` and remembers `e_k`.
    pub fn difference(&mut self, e: f64, t: f64) -> f64 {
        let d = match self.previous {
            Some(p) => (e - p) / t,
            None => 0.0,
        };
        self.previous = Some(e);
        d
    }

    /// The error of the previous sample, if there was one.
    pub fn previous(&self) -> Option<f64> {
        self.previous
    }

    /// Checks a restored history: the previous error is finite.
    pub fn check(&self, what: &str) -> Result<(), String> {
        require_finite_state(what, &[("previous error", self.previous.unwrap_or(0.0))])
    }
}

/// One sampled-data controller. `step` is one sample; it never allocates and, on an
/// error, leaves the state as it was before the call.
pub trait Controller {
    /// Executes one sample with the inputs `s` and returns the saturated command.
    fn step(&mut self, s: &Sample) -> Result<Command, StepError>;
    /// Returns to the state right after construction (same parameters).
    fn reset(&mut self);
    /// Checks a restored state field by field: the parameters valid, every derived
    /// coefficient the one they give, every state finite. A forged FMU state is refused
    /// here instead of reaching a later failure.
    fn check_restored(&self) -> Result<(), String>;
}

/// `Err` naming the first non-finite value of `values`.
pub fn require_finite_state(what: &str, values: &[(&str, f64)]) -> Result<(), String> {
    match values.iter().find(|(_, v)| !v.is_finite()) {
        Some((name, v)) => Err(format!("{what}: {name} = {v}; expected a finite number")),
        None => Ok(()),
    }
}

/// Checks the inputs of a sample (`docs/model.md` §4.9: a NaN input is an error, never
/// silently propagated).
pub fn check_sample(s: &Sample) -> Result<(), StepError> {
    match s.first_non_finite() {
        Some((name, value)) => Err(StepError::NonFiniteInput { name, value }),
        None => Ok(()),
    }
}

/// Checks every field of a command before it leaves the controller.
pub fn check_command(c: &Command) -> Result<(), StepError> {
    for (name, value) in [
        ("current", c.current),
        ("tracking_error", c.tracking_error),
        ("sliding_variable", c.sliding_variable),
        ("u_eq", c.u_eq),
        ("u_st", c.u_st),
        ("u_nn", c.u_nn),
        ("nn_estimate", c.nn_estimate),
    ] {
        if !value.is_finite() {
            return Err(StepError::NonFiniteOutput { name, value });
        }
    }
    Ok(())
}
