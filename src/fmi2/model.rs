//! What a model provides to the framework (plain safe Rust: no FMI types).

use crate::description::VarStore;
use serde::{de::DeserializeOwned, Serialize};
use std::fmt::Debug;

/// A co-simulation model. The framework owns the FMI state machine, the checks of every
/// argument and the variable store; the model only computes.
pub trait Model: Sized + Clone + Debug + PartialEq + Send + Serialize + DeserializeOwned + 'static {
    /// The generated variable store of this model.
    type Vars: VarStore + Debug + PartialEq + Serialize + DeserializeOwned;

    /// Builds the model from the parameters in `vars` at `start_time` (validating them) and
    /// writes the initial outputs and calculated parameters into `vars`. Conditions worth a
    /// warning (not an error) go to `warnings`.
    fn initialize(vars: &mut Self::Vars, start_time: f64, warnings: &mut Vec<String>)
        -> Result<Self, String>;

    /// The longest communication step the model accepts [s]; longer steps are refused
    /// before any work, so a host cannot make one call run for hours.
    fn max_step(&self) -> f64 {
        f64::INFINITY
    }

    /// Advances from `t` to `t + h` with the inputs and tunable parameters in `vars`, and
    /// writes the outputs at `t + h`. The framework has checked `t` and `h`. Must not
    /// allocate on success.
    fn do_step(&mut self, vars: &mut Self::Vars, t: f64, h: f64) -> Result<(), String>;
}
