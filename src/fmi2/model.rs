//! What a model provides to the framework (plain safe Rust: no FMI types).

use crate::description::VarStore;
use serde::{de::DeserializeOwned, Serialize};
use std::fmt::Debug;

/// A clock's next tick: its index and its instant, and how far from the instant an
/// activation time may lie and still be that tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tick {
    pub index: u64,
    pub at: f64,
    pub tolerance: f64,
}

/// What a partial derivative is taken with respect to (a known of
/// [`Model::partial_derivative`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wrt {
    /// The Real variable with this FMI 2.0 value reference: a continuous state or an input.
    Real(u32),
    /// The time (FMI 3.0's independent variable).
    Time,
}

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

    /// Checks a communication step size before any work (the framework has checked that
    /// it is finite and positive). A refused step leaves the instance usable; models use it
    /// to bound the work of one call, so a host cannot make one call run for hours.
    fn check_step(&self, h: f64) -> Result<(), String> {
        let _ = h;
        Ok(())
    }

    /// Advances from `t` to `t + h` with the inputs and tunable parameters in `vars`, and
    /// writes the outputs at `t + h`. The framework has checked `t` and `h`. Must not
    /// allocate on success. `Ok(Some(text))` completes the step with a warning (logged,
    /// status fmi2Warning); `Err` puts the instance in the Error state.
    fn do_step(&mut self, vars: &mut Self::Vars, t: f64, h: f64) -> Result<Option<String>, String>;

    /// Checks a model decoded from a serialized FMU state, field by field, against the
    /// variables restored with it: valid parameters, derived values that follow from them,
    /// finite states. The checksum only proves that the bytes are what was written, not
    /// that a writer made them from a valid state; a forged state is refused here with a
    /// message, before it can reach a later failure.
    fn check_restored(&self, vars: &Self::Vars) -> Result<(), String>;

    /// Co-Simulation: inputs were set at the current communication point; writes the
    /// outputs that follow from them at once (direct feedthrough: the outputs whose
    /// `dependencies` name an input), so that a getter before the next step reads them.
    /// Must not allocate.
    fn inputs_set(&mut self, vars: &mut Self::Vars) {
        let _ = vars;
    }

    /// Model Exchange (only for a model whose description declares continuous states,
    /// `ModelMeta::states`): writes the continuous states, in the order of the
    /// description, into `x` (the framework checks the length).
    fn states(&self, x: &mut [f64]) -> Result<(), String> {
        let _ = x;
        Err("this model has no continuous states (Co-Simulation only)".into())
    }

    /// Model Exchange: the solver's states `x` at time `t` (the framework has checked the
    /// length and that every value is finite). Writes the outputs and locals that follow
    /// from them and from the inputs in `vars` (not the discrete states).
    fn set_states(&mut self, vars: &mut Self::Vars, t: f64, x: &[f64]) -> Result<(), String> {
        let _ = (vars, t, x);
        Err("this model has no continuous states (Co-Simulation only)".into())
    }

    /// Model Exchange: the derivatives of the states at the current time and states with
    /// the inputs in `vars`. The framework calls it after [`Model::set_states`] (or
    /// [`Model::initialize`]) has written the outputs and locals of that time, states and
    /// inputs into `vars`, so a derivative that is one of them may be read from there.
    fn derivatives(&mut self, vars: &Self::Vars, dx: &mut [f64]) -> Result<(), String> {
        let _ = (vars, dx);
        Err("this model has no continuous states (Co-Simulation only)".into())
    }

    /// Model Exchange: the pending time event, the first one not yet handled by
    /// [`Model::update_discrete`], if it lies after the current time (None: no more time
    /// events). The model keeps which one is pending, so an FMU state carries it.
    fn next_event_time(&self) -> Option<f64> {
        None
    }

    /// Model Exchange: the discrete-state update at an event at the current time, which
    /// may lie after the pending time event (an importer may reach it late): handles every
    /// time event that is due and writes the discrete variables into `vars`.
    fn update_discrete(&mut self, vars: &mut Self::Vars) -> Result<(), String> {
        let _ = vars;
        Ok(())
    }

    /// Clocked execution (FMI 3.0, only for a model whose description declares clocks,
    /// `ModelMeta::clocks`): the next tick of the clock with index `clock`, which the
    /// importer activates next (fmi3SetClock in Event Mode, fmi3ActivateModelPartition).
    fn next_tick(&self, clock: usize) -> Option<Tick> {
        let _ = clock;
        None
    }

    /// Clocked execution: runs the model partition of the clock with index `clock` at its
    /// tick [`Model::next_tick`] (the framework has checked the time), with the clocked
    /// inputs in `vars`, and writes the clocked outputs; the same computation as a sample
    /// inside [`Model::do_step`], which runs the ticks that were not activated, so that
    /// every interface gives the same values bit for bit. Must not allocate on success.
    /// `Err` ends the instance as a failed step does.
    fn activate_clock(&mut self, vars: &mut Self::Vars, clock: usize) -> Result<(), String> {
        let _ = (vars, clock);
        Err("this model has no clocks".into())
    }

    /// Directional derivatives (only for a model whose description sets
    /// `directional_derivatives`, `ModelMeta::directional_derivatives`): the partial
    /// derivative of the Real unknown with FMI 2.0 value reference `unknown` (an output or
    /// a state derivative) with respect to `known` at the current time and states with the
    /// inputs in `vars`, the other knowns and the discrete states held. The framework has
    /// checked that the pair is one the standard allows in the current state; the answer
    /// must be zero for a known the unknown's `dependencies` do not list. Must not
    /// allocate.
    fn partial_derivative(&mut self, vars: &Self::Vars, unknown: u32, known: Wrt) -> Result<f64, String> {
        let _ = (vars, unknown, known);
        Err("this model provides no directional derivatives".into())
    }
}
