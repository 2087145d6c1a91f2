//! The generic instance, shared by every model and by both FMI versions (an instance knows
//! which one it serves, for the names in its messages and the few rules that differ): the
//! state machine with its one mask table ([`mask`]), argument checks and the variable
//! store. The calls of each interface live in a room of their own, as in the Modelica
//! Reference FMUs: `co_simulation.rs` (the step) and `model_exchange.rs` (Event Mode,
//! Continuous-Time Mode, the continuous states) and `derivatives.rs` (the partial
//! derivatives). Safe Rust; `api.rs` (and
//! `crate::fmi3::api`) turn C arguments into the slices used here.
//!
//! The setters decide each value with one test against the instance's `SetRule`s, built
//! once from the description (in which states a variable may be set, whether it is a
//! parameter, its type): a value of a variable that is not a parameter is stored when its
//! state bit is set and the value passes the type's plain check (finite for a Real; for
//! the whole call, one test of the values' sum, `Plain::all_plain`). Any other value goes
//! through the full checks (`check_settable`, the range of a parameter), which give the
//! refusals their words; a refused call changes nothing. After a step the
//! computed Reals are tested for finiteness by one generated function
//! (`VarStore::computed_reals_finite`: their sum is finite); only a failure looks for the
//! variable to name (a sum of finite values can also overflow: then none is found).

use super::logger::{Category, Logger};
use super::model::Model;
use super::state;
use crate::description::{
    fmi3_vr, Causality, DependencyKind, Fmi3Ref, FmiVersion, Initial, Kind, Known, ModelMeta, VarMeta,
    VarStore, VarType, Variability,
};
use serde::{Deserialize, Serialize};
use std::any::Any;

mod clocks;
mod co_simulation;
mod derivatives;
mod model_exchange;
pub use clocks::{ClockTiming, Clocking, Clocks};
pub use co_simulation::CoSimulation;
pub use derivatives::Derivatives;
pub use model_exchange::ModelExchange;

/// Co-simulation states of the standard (section 4.2.4) that a synchronous slave reaches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum FsmState {
    Instantiated = 1,
    InitializationMode = 2,
    StepComplete = 4,
    StepFailed = 8,
    Terminated = 16,
    Error = 32,
    /// Model Exchange (FMI 2.0, section 3.2.3), and FMI 3.0 Co-Simulation with Event Mode.
    EventMode = 64,
    ContinuousTimeMode = 128,
    /// FMI 3.0 Scheduled Execution (section 5.2): where model partitions are activated.
    ClockActivationMode = 256,
}

impl FsmState {
    /// The state's name in the standard of `version` (FMI 3.0 calls StepComplete Step Mode
    /// and StepFailed Step Discarded).
    fn name(self, version: FmiVersion) -> &'static str {
        match (self, version) {
            (FsmState::Instantiated, _) => "Instantiated",
            (FsmState::InitializationMode, _) => "InitializationMode",
            (FsmState::StepComplete, FmiVersion::V2) => "StepComplete",
            (FsmState::StepComplete, FmiVersion::V3) => "StepMode",
            (FsmState::StepFailed, FmiVersion::V2) => "StepFailed",
            (FsmState::StepFailed, FmiVersion::V3) => "StepDiscarded",
            (FsmState::Terminated, _) => "Terminated",
            (FsmState::Error, _) => "Error",
            (FsmState::EventMode, _) => "EventMode",
            (FsmState::ContinuousTimeMode, _) => "ContinuousTimeMode",
            (FsmState::ClockActivationMode, _) => "ClockActivationMode",
        }
    }
}

/// The FMI 3.0 name of an FMI 2.0 function whose checks both versions share.
pub fn function_name(version: FmiVersion, fmi2: &'static str) -> &'static str {
    if version == FmiVersion::V2 {
        return fmi2;
    }
    match fmi2 {
        "fmi2SetupExperiment" | "fmi2EnterInitializationMode" => "fmi3EnterInitializationMode",
        "fmi2ExitInitializationMode" => "fmi3ExitInitializationMode",
        "fmi2DoStep" => "fmi3DoStep",
        "fmi2Reset" => "fmi3Reset",
        "fmi2GetFMUstate" => "fmi3GetFMUState",
        "fmi2SetFMUstate" => "fmi3SetFMUState",
        "fmi2DeSerializeFMUstate" => "fmi3DeserializeFMUState",
        "fmi2SetTime" => "fmi3SetTime",
        "fmi2SetContinuousStates" => "fmi3SetContinuousStates",
        "fmi2GetContinuousStates" => "fmi3GetContinuousStates",
        "fmi2GetDerivatives" => "fmi3GetContinuousStateDerivatives",
        "fmi2GetNominalsOfContinuousStates" => "fmi3GetNominalsOfContinuousStates",
        "fmi2GetEventIndicators" => "fmi3GetEventIndicators",
        "fmi2EnterEventMode" => "fmi3EnterEventMode",
        "fmi2NewDiscreteStates" => "fmi3UpdateDiscreteStates",
        "fmi2EnterContinuousTimeMode" => "fmi3EnterContinuousTimeMode",
        "fmi2CompletedIntegratorStep" => "fmi3CompletedIntegratorStep",
        other => other,
    }
}

/// States in which each function may be called (a bit mask of [`FsmState`]).
pub mod mask {
    use super::FsmState::*;
    /// A set of states: the bits of [`super::FsmState`].
    pub type Mask = u16;
    pub const ANY: Mask = Instantiated as Mask
        | InitializationMode as Mask
        | StepComplete as Mask
        | StepFailed as Mask
        | Terminated as Mask
        | Error as Mask
        | EventMode as Mask
        | ContinuousTimeMode as Mask
        | ClockActivationMode as Mask;
    pub const SETUP_EXPERIMENT: Mask = Instantiated as Mask;
    pub const ENTER_INIT: Mask = Instantiated as Mask;
    pub const EXIT_INIT: Mask = InitializationMode as Mask;
    pub const TERMINATE: Mask = StepComplete as Mask
        | StepFailed as Mask
        | EventMode as Mask
        | ContinuousTimeMode as Mask
        | ClockActivationMode as Mask;
    pub const RESET: Mask = ANY;
    pub const GET: Mask = InitializationMode as Mask
        | StepComplete as Mask
        | StepFailed as Mask
        | Terminated as Mask
        | Error as Mask
        | EventMode as Mask
        | ContinuousTimeMode as Mask
        | ClockActivationMode as Mask;
    pub const SET_REAL: Mask = Instantiated as Mask
        | InitializationMode as Mask
        | StepComplete as Mask
        | EventMode as Mask
        | ContinuousTimeMode as Mask
        | ClockActivationMode as Mask;
    pub const SET_OTHER: Mask = Instantiated as Mask
        | InitializationMode as Mask
        | StepComplete as Mask
        | EventMode as Mask
        | ClockActivationMode as Mask;
    pub const FMU_STATE: Mask = ANY;
    pub const INPUT_DERIVATIVES: Mask =
        Instantiated as Mask | InitializationMode as Mask | StepComplete as Mask;
    pub const OUTPUT_DERIVATIVES: Mask =
        StepComplete as Mask | StepFailed as Mask | Terminated as Mask | Error as Mask;
    pub const DIRECTIONAL_DERIVATIVE: Mask = GET;
    pub const DO_STEP: Mask = StepComplete as Mask;
    pub const STATUS: Mask = StepComplete as Mask | StepFailed as Mask | Terminated as Mask;
    /// fmi2CancelStep is only allowed while an asynchronous step is in progress, which a
    /// synchronous slave never has.
    pub const CANCEL_STEP: Mask = 0;

    /// FMI 3.0 (section 2.3): getters also serve the start values in Instantiated.
    pub const GET3: Mask = GET | Instantiated as Mask;
    /// Model Exchange (the Reference FMUs' masks).
    pub const ENTER_EVENT_MODE: Mask = EventMode as Mask | ContinuousTimeMode as Mask;
    pub const NEW_DISCRETE_STATES: Mask = EventMode as Mask;
    pub const ENTER_CONTINUOUS_TIME_MODE: Mask = EventMode as Mask;
    pub const COMPLETED_INTEGRATOR_STEP: Mask = ContinuousTimeMode as Mask;
    pub const SET_TIME: Mask = EventMode as Mask | ContinuousTimeMode as Mask;
    pub const SET_CONTINUOUS_STATES: Mask = ContinuousTimeMode as Mask;
    pub const GET_EVENT_INDICATORS: Mask = InitializationMode as Mask
        | EventMode as Mask
        | ContinuousTimeMode as Mask
        | Terminated as Mask
        | Error as Mask;
    pub const GET_CONTINUOUS_STATES: Mask = GET_EVENT_INDICATORS;
    /// FMI 2.0.1, section 3.2.3 table: the derivatives and nominals also in
    /// Initialization Mode (as the continuous states).
    pub const GET_DERIVATIVES: Mask = GET_CONTINUOUS_STATES;
    pub const GET_NOMINALS: Mask = Instantiated as Mask | GET_CONTINUOUS_STATES;

    /// FMI 3.0 Model Exchange (section 3.2; the Reference FMUs' masks): fmi3EnterEventMode
    /// leaves Continuous-Time Mode only (Initialization Mode already ends in Event Mode);
    /// the state, derivative and event-indicator getters also serve Initialization Mode.
    /// An FMI 3.0 instance is never in Error: a failed call leaves it in Terminated.
    pub const ENTER_EVENT_MODE3: Mask = ContinuousTimeMode as Mask;
    pub const GET_CONTINUOUS3: Mask =
        InitializationMode as Mask | EventMode as Mask | ContinuousTimeMode as Mask | Terminated as Mask;
    pub const GET_NOMINALS3: Mask = GET_CONTINUOUS3;

    /// FMI 3.0 clocks (section 2.2.8; Co-Simulation with Event Mode, section 4.2, and
    /// Scheduled Execution, section 5.2): Event Mode is entered from Step Mode and left for
    /// it; clocks are set and the partitions updated in Event Mode, activated in Clock
    /// Activation Mode; the interval and shift are read in Initialization Mode, Event Mode
    /// and Clock Activation Mode.
    pub const ENTER_EVENT_MODE_CS: Mask = StepComplete as Mask;
    pub const ENTER_STEP_MODE: Mask = EventMode as Mask;
    pub const SET_CLOCK: Mask = EventMode as Mask;
    pub const ACTIVATE_MODEL_PARTITION: Mask = ClockActivationMode as Mask;
    pub const CLOCK_TIMING: Mask =
        InitializationMode as Mask | EventMode as Mask | ClockActivationMode as Mask;

    /// Functions of modes this FMU never enters (Event Mode, Configuration Mode, ...).
    pub const NEVER: Mask = 0;
}

/// A refused call: the status to return and the message to log.
#[derive(Debug, Clone, PartialEq)]
pub struct Refusal {
    pub status: super::types::fmi2Status,
    pub message: String,
}

impl Refusal {
    pub fn error(message: impl Into<String>) -> Self {
        Refusal { status: super::types::fmi2Status::fmi2Error, message: message.into() }
    }

    /// fmi2Discard: "returned also if the slave is not able to return the required status
    /// information" (FMI 2.0, section 2.1.3).
    pub fn discard(message: impl Into<String>) -> Self {
        Refusal { status: super::types::fmi2Status::fmi2Discard, message: message.into() }
    }
}

/// Result of a call: Ok(true) means "OK with a warning already logged".
pub type CallResult = Result<bool, Refusal>;

/// Relative and absolute tolerance of `currentCommunicationPoint` against the
/// instance's time (as the Reference FMUs).
pub const TIME_TOLERANCE: f64 = 1e-9;

/// The most continuous states a Model Exchange model may have (a stack buffer's size).
pub const MAX_STATES: usize = 16;

/// Snapshot of everything that evolves: what `fmi2GetFMUstate` copies.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct Snapshot<M: Model> {
    fsm: FsmState,
    time: f64,
    start_time: f64,
    stop_time: Option<f64>,
    vars: M::Vars,
    model: Option<M>,
    dirty: bool,
    /// The clocks set active in the current Event Mode, one bit per clock index, until
    /// fmi3UpdateDiscreteStates runs their partitions ([`Clocks`]).
    active_clocks: u32,
}

/// The type-erased interface of an instance, used by `api.rs`.
pub trait Component: CoSimulation + ModelExchange + Derivatives + Clocks {
    fn meta(&self) -> &'static ModelMeta;
    fn logger(&self) -> &Logger;
    fn logger_mut(&mut self) -> &mut Logger;
    /// Whether the current state is one of `allowed` (a mask of [`FsmState`] bits).
    fn allows(&self, allowed: mask::Mask) -> bool;
    /// The refusal of a call of `function` in a state outside `allowed`, with the states
    /// it is allowed in.
    fn state_refusal(&self, function: &str, allowed: mask::Mask) -> Refusal;
    /// [`Component::allows`], refused with [`Component::state_refusal`]'s message.
    fn check_state(&self, function: &str, allowed: mask::Mask) -> Result<(), Refusal> {
        if self.allows(allowed) {
            return Ok(());
        }
        Err(self.state_refusal(function, allowed))
    }
    fn setup_experiment(&mut self, tolerance: Option<f64>, start: f64, stop: Option<f64>) -> CallResult;
    fn enter_initialization_mode(&mut self) -> CallResult;
    fn exit_initialization_mode(&mut self) -> CallResult;
    fn terminate(&mut self) -> CallResult;
    fn reset(&mut self) -> CallResult;
    fn get_real(&mut self, vr: &[u32], out: &mut [f64]) -> CallResult;
    fn get_integer(&mut self, vr: &[u32], out: &mut [i32]) -> CallResult;
    fn get_boolean(&mut self, vr: &[u32], out: &mut [i32]) -> CallResult;
    fn set_real(&mut self, vr: &[u32], values: &[f64]) -> CallResult;
    fn set_integer(&mut self, vr: &[u32], values: &[i32]) -> CallResult;
    fn set_boolean(&mut self, vr: &[u32], values: &[i32]) -> CallResult;
    /// Checks value references for String access (no model has String variables).
    fn check_string_refs(&self, function: &str, vr: &[u32]) -> CallResult;
    /// The FMI version this instance serves.
    fn version(&self) -> FmiVersion;
    /// FMI 3.0 (section 2.3.1): a call that returned fmi3Error leaves the instance in
    /// Terminated.
    fn enter_terminated(&mut self);
    /// FMI 3.0 getters and setters by FMI 3.0 value reference ([`fmi3_vr`]); `time` (value
    /// reference 0) is read through Float64. Enumerations go through Int64.
    fn get_float64(&mut self, function: &str, vr: &[u32], out: &mut [f64]) -> CallResult;
    fn set_float64(&mut self, function: &str, vr: &[u32], values: &[f64]) -> CallResult;
    fn get_int32(&mut self, function: &str, vr: &[u32], out: &mut [i32]) -> CallResult;
    fn set_int32(&mut self, function: &str, vr: &[u32], values: &[i32]) -> CallResult;
    fn get_int64(&mut self, function: &str, vr: &[u32], out: &mut [i64]) -> CallResult;
    fn set_int64(&mut self, function: &str, vr: &[u32], values: &[i64]) -> CallResult;
    /// fmi3Boolean is a C `bool`: one byte, written as 0 or 1, read as "non-zero is true".
    fn get_boolean3(&mut self, function: &str, vr: &[u32], out: &mut [u8]) -> CallResult;
    fn set_boolean3(&mut self, function: &str, vr: &[u32], values: &[u8]) -> CallResult;
    /// Refuses value references for an FMI 3.0 type none of the models has (`type_name`:
    /// Float32, Int8, ..., String, Binary, Clock); no references is a successful no-op.
    fn check_fmi3_refs(&self, function: &str, type_name: &str, vr: &[u32]) -> CallResult;
    /// What the unknown with FMI 3.0 value reference `vr` depends on in the current state
    /// (fmi3GetNumberOfVariableDependencies, fmi3GetVariableDependencies): the knowns' value
    /// references in ascending order, each with how it enters, as the description's
    /// ModelStructure declares them.
    fn dependencies(&self, function: &str, vr: u32) -> Result<Vec<(u32, DependencyKind)>, Refusal>;
    /// Whether the instance was instantiated for Model Exchange.
    fn is_model_exchange(&self) -> bool;
    fn time(&self) -> f64;
    fn snapshot(&self) -> Box<dyn Any + Send>;
    fn restore(&mut self, snapshot: &(dyn Any + Send)) -> CallResult;
    fn serialize(&self, snapshot: &(dyn Any + Send)) -> Result<Vec<u8>, Refusal>;
    fn deserialize(&self, bytes: &[u8]) -> Result<Box<dyn Any + Send>, Refusal>;
}

/// How one variable may be set, worked out once per instance from its causality and
/// variability ([`Instance::settable_in`]), so that a setter decides with one test per
/// value and reaches the full checks, which word the refusals, only for a value that fails
/// the test or a parameter.
#[derive(Debug, Clone, Copy)]
struct SetRule {
    /// The states ([`FsmState`] bits) in which a value is stored after its plain check
    /// alone: those in which the variable may be set, none for a parameter (the full check
    /// tests its value against its range).
    states: mask::Mask,
    ty: VarType,
}

impl SetRule {
    /// Whether a value `x` may be stored without the full checks: settable in the state
    /// `fsm`, not a parameter, and [`Plain::plain`].
    #[inline]
    fn passes<T: Plain>(&self, fsm: mask::Mask, x: T) -> bool {
        self.states & fsm != 0 && x.plain()
    }
}

/// A value type of the setters, with the whole check of a value for a variable that is
/// not a parameter.
trait Plain: Copy {
    /// What [`Instance::quick_set`] carries over a call's values for its one test of them
    /// ([`Plain::all_plain`]).
    type Sum: Copy;
    /// The `Sum` of no values.
    const NONE: Self::Sum;

    /// The value's check: finite for a Real (Float64), none for an Integer or a Boolean;
    /// an Int64 (an Enumeration) is narrowed to 32 bits by the full check, so none passes.
    fn plain(self) -> bool;

    /// `sum` with the value added.
    fn add(sum: Self::Sum, x: Self) -> Self::Sum;

    /// The quick test of a whole call's values from their `sum`: `true` only when every
    /// value is [`Plain::plain`] (`false` can also mean that each is, and the per-value
    /// checks then find none to refuse).
    fn all_plain(sum: Self::Sum) -> bool;
}

/// A call's Reals are tested by their sum: it is finite only when every value is (an
/// infinity or a NaN among them makes it one; a sum of finite values that overflows fails
/// too). One addition per value, one test.
impl Plain for f64 {
    type Sum = f64;
    const NONE: f64 = 0.0;

    #[inline]
    fn plain(self) -> bool {
        self.is_finite()
    }

    #[inline]
    fn add(sum: f64, x: f64) -> f64 {
        sum + x
    }

    #[inline]
    fn all_plain(sum: f64) -> bool {
        sum.is_finite()
    }
}

/// The types whose values need no test of their own (`plain` true: Integer, Boolean) or
/// always take the full check (`plain` false: Int64, narrowed there): nothing to sum.
macro_rules! plain_without_sum {
    ($($t:ty => $plain:literal),*) => {$(
        impl Plain for $t {
            type Sum = ();
            const NONE: () = ();

            #[inline]
            fn plain(self) -> bool {
                $plain
            }

            #[inline]
            fn add(_: (), _: $t) {}

            #[inline]
            fn all_plain(_: ()) -> bool {
                $plain
            }
        }
    )*};
}

plain_without_sum!(i32 => true, u8 => true, i64 => false);

/// The [`SetRule`]s of the Real, Integer and Boolean variables, each table indexed by the
/// FMI 2.0 value reference (as [`ModelMeta::lookup`]).
#[derive(Debug, Default)]
struct SetRules([Vec<SetRule>; 3]);

impl SetRules {
    fn of(kind: Kind) -> usize {
        match kind {
            Kind::Real => 0,
            Kind::Integer => 1,
            Kind::Boolean => 2,
        }
    }

    #[inline]
    fn get(&self, kind: Kind, vr: u32) -> Option<&SetRule> {
        self.0[Self::of(kind)].get(vr as usize)
    }

    /// The rule of the variable of type `ty` with FMI 3.0 value reference `vr` (not
    /// `time`): the table of `ty`'s base type indexed by `vr` less the type's offset
    /// ([`fmi3_vr::offset`]; a value reference below it wraps past every table).
    #[inline]
    fn get3(&self, ty: VarType, vr: u32) -> Option<&SetRule> {
        let kind = kind_of(ty);
        let rule = self.get(kind, vr.wrapping_sub(fmi3_vr::offset(kind)))?;
        // Only the Integer table holds two types (Integer and Enumeration).
        (kind != Kind::Integer || rule.ty == ty).then_some(rule)
    }
}

/// The base type of the variables of type `ty`.
#[inline]
fn kind_of(ty: VarType) -> Kind {
    match ty {
        VarType::Real => Kind::Real,
        VarType::Integer | VarType::Enumeration => Kind::Integer,
        VarType::Boolean => Kind::Boolean,
    }
}

/// One instance of model `M`.
pub struct Instance<M: Model> {
    logger: Logger,
    version: FmiVersion,
    /// Instantiated for Model Exchange (fmi2ModelExchange, fmi3InstantiateModelExchange).
    model_exchange: bool,
    /// FMI 3.0: whether the model's clocks are used, and through which interface.
    clocking: Clocking,
    /// Built when the instance is created (and again when it becomes Model Exchange).
    rules: SetRules,
    /// Start values (the description's, overridden by the archive's resources): what
    /// `fmi2Reset` returns to.
    start_vars: M::Vars,
    s: Snapshot<M>,
}

impl<M: Model> Instance<M> {
    pub fn new(logger: Logger, start_vars: M::Vars) -> Self {
        Self::for_version(logger, start_vars, FmiVersion::V2)
    }

    /// An instance serving the FMI `version`.
    pub fn for_version(logger: Logger, start_vars: M::Vars, version: FmiVersion) -> Self {
        let s = Snapshot {
            fsm: FsmState::Instantiated,
            time: 0.0,
            start_time: 0.0,
            stop_time: None,
            vars: start_vars.clone(),
            model: None,
            dirty: true,
            active_clocks: 0,
        };
        let mut i = Instance {
            logger,
            version,
            model_exchange: false,
            clocking: Clocking::Off,
            rules: SetRules::default(),
            start_vars,
            s,
        };
        i.build_rules();
        i
    }

    /// Fills [`Instance::rules`] for the interface and version the instance serves.
    fn build_rules(&mut self) {
        const STATES: [FsmState; 9] = [
            FsmState::Instantiated,
            FsmState::InitializationMode,
            FsmState::StepComplete,
            FsmState::StepFailed,
            FsmState::Terminated,
            FsmState::Error,
            FsmState::EventMode,
            FsmState::ContinuousTimeMode,
            FsmState::ClockActivationMode,
        ];
        let meta = Self::meta_of();
        let rule = |i: usize| {
            let v = &meta.variables[i];
            let states = STATES
                .iter()
                .filter(|&&fsm| self.settable_in(v, fsm))
                .fold(0, |bits, &fsm| bits | fsm as mask::Mask);
            let parameter = v.causality == Causality::Parameter;
            SetRule { states: if parameter { 0 } else { states }, ty: v.ty }
        };
        let rules = SetRules([
            meta.reals.iter().map(|&i| rule(i)).collect(),
            meta.integers.iter().map(|&i| rule(i)).collect(),
            meta.booleans.iter().map(|&i| rule(i)).collect(),
        ]);
        self.rules = rules;
    }

    /// Co-Simulation step state: after initialization, before termination.
    fn running(&self) -> bool {
        matches!(
            self.s.fsm,
            FsmState::StepComplete
                | FsmState::EventMode
                | FsmState::ContinuousTimeMode
                | FsmState::ClockActivationMode
        )
    }

    fn meta_of() -> &'static ModelMeta {
        M::Vars::meta()
    }

    /// The states of the interface this instance serves, in the standard's order.
    fn interface_states(&self) -> &'static [FsmState] {
        use FsmState::*;
        if self.model_exchange {
            return &[Instantiated, InitializationMode, EventMode, ContinuousTimeMode, Terminated, Error];
        }
        match self.clocking {
            Clocking::Off => &[Instantiated, InitializationMode, StepComplete, StepFailed, Terminated, Error],
            Clocking::EventMode => &[Instantiated, InitializationMode, EventMode, StepComplete, Terminated],
            Clocking::Scheduled => &[Instantiated, InitializationMode, ClockActivationMode, Terminated],
        }
    }

    fn lookup(&self, function: &str, kind: Kind, vr: u32) -> Result<&'static VarMeta, Refusal> {
        Self::meta_of().lookup(kind, vr).ok_or_else(|| {
            let n = match kind {
                Kind::Real => Self::meta_of().reals.len(),
                Kind::Integer => Self::meta_of().integers.len(),
                Kind::Boolean => Self::meta_of().booleans.len(),
            };
            let id = Self::meta_of().model_identifier;
            Refusal::error(if n == 0 {
                format!("{function}: unknown value reference {vr}; {id} has no {} variables", kind.name())
            } else {
                format!(
                    "{function}: unknown value reference {vr}; {id} has {n} {} variables, value references 0 to {}",
                    kind.name(),
                    n - 1
                )
            })
        })
    }

    /// The first computed Real variable (output, local or calculated parameter) of `vars`
    /// that is not finite, from a precomputed list of value references, so the per-step
    /// check stays cheap. Inputs and parameters are checked when they are set.
    fn non_finite(vars: &M::Vars) -> Option<(&'static str, f64)> {
        if vars.computed_reals_finite() {
            return None;
        }
        let meta = Self::meta_of();
        meta.computed_reals.iter().find_map(|&vr| {
            let x = vars.get_real(vr)?;
            (!x.is_finite()).then(|| (meta.variables[meta.reals[vr as usize]].name, x))
        })
    }

    /// `M::initialize` on a copy of the variables, refusing non-finite initial values.
    fn initialized(&self, warnings: &mut Vec<String>) -> Result<(M::Vars, M), String> {
        let mut vars = self.s.vars.clone();
        let model = M::initialize(&mut vars, self.s.start_time, warnings)?;
        match Self::non_finite(&vars) {
            Some((name, x)) => Err(format!("the initial value {name} = {x} is not finite")),
            None => Ok((vars, model)),
        }
    }

    /// Outputs computed on demand: in Initialization Mode the outputs and calculated
    /// parameters after a variable was set; in Model Exchange's Event and Continuous-Time
    /// Modes the continuous outputs after a new time (fmi2SetTime).
    #[inline]
    fn refresh(&mut self, function: &str) -> CallResult {
        if self.s.dirty {
            return self.refresh_dirty(function);
        }
        Ok(false)
    }

    #[inline(never)]
    fn refresh_dirty(&mut self, function: &str) -> CallResult {
        match self.s.fsm {
            FsmState::InitializationMode => self.recompute(function),
            FsmState::EventMode | FsmState::ContinuousTimeMode if self.model_exchange => {
                self.me_refresh(function)
            }
            _ => Ok(false),
        }
    }

    /// The initial values computed from the variables as they are set now.
    #[inline(never)]
    fn recompute(&mut self, function: &str) -> CallResult {
        let mut warnings = Vec::new();
        let (vars, model) = self
            .initialized(&mut warnings)
            .map_err(|e| Refusal::error(format!("{function}: cannot compute the initial values: {e}")))?;
        self.s.vars = vars;
        self.s.model = Some(model);
        self.s.dirty = false;
        Ok(false)
    }

    /// Whether `v` may be set in state `fsm` (FMI 2.0, section 4.2.4 table).
    fn settable_in(&self, v: &VarMeta, fsm: FsmState) -> bool {
        // FMI 2.0.1 (section 3.2.3 table): in Continuous-Time Mode fmi2SetReal also sets a
        // continuous state (FMI 3.0 has fmi3SetContinuousStates only).
        let meta = Self::meta_of();
        if self.model_exchange
            && self.version == FmiVersion::V2
            && fsm == FsmState::ContinuousTimeMode
            && meta.states.iter().any(|&(x, _)| std::ptr::eq(&meta.variables[x], v))
        {
            return true;
        }
        let running = matches!(
            fsm,
            FsmState::StepComplete
                | FsmState::EventMode
                | FsmState::ContinuousTimeMode
                | FsmState::ClockActivationMode
        );
        match (v.causality, v.variability) {
            (_, Variability::Constant) => false,
            (Causality::Input, _) => true,
            // Model Exchange: tunable parameters change at events only.
            (Causality::Parameter, Variability::Tunable) => fsm != FsmState::ContinuousTimeMode,
            (Causality::Parameter, _) => !running,
            (Causality::Output, _) => !running && v.initial == Some(Initial::Exact),
            _ => false,
        }
    }

    /// Whether `v` may be set in the current state, refused with the reason.
    fn check_settable(&self, function: &str, v: &VarMeta) -> Result<(), Refusal> {
        let fsm = self.s.fsm;
        if self.settable_in(v, fsm) {
            return Ok(());
        }
        let why = match (v.causality, v.variability) {
            (_, Variability::Constant) => "it is a constant".to_string(),
            (Causality::Parameter, Variability::Tunable) => {
                "a tunable parameter changes in EventMode only".to_string()
            }
            (Causality::Parameter, Variability::Fixed) => format!(
                "it is a fixed parameter, settable only before {}",
                self.n("fmi2ExitInitializationMode")
            ),
            (c, _) => format!("its causality is {}", c.name()),
        };
        Err(Refusal::error(format!(
            "{function}: {} cannot be set in state {}: {why}",
            v.name,
            fsm.name(self.version)
        )))
    }

    fn check_real_value(&self, function: &str, v: &VarMeta, x: f64) -> Result<(), Refusal> {
        if !x.is_finite() {
            return Err(Refusal::error(format!(
                "{function}: {} = {x} is not finite; expected a finite number",
                v.name
            )));
        }
        if v.causality == Causality::Parameter {
            v.check_range(x).map_err(|e| Refusal::error(format!("{function}: {e}")))?;
        }
        Ok(())
    }

    #[inline]
    fn after_set(&mut self, function: &str) -> CallResult {
        if !self.running() {
            self.s.dirty = true;
        } else if self.model_exchange && self.s.fsm != FsmState::Terminated {
            return self.me_after_set(function);
        } else if let Some(model) = self.s.model.as_mut() {
            // Co-Simulation: the outputs with direct feedthrough.
            model.inputs_set(&mut self.s.vars);
        }
        Ok(false)
    }

    /// Model Exchange: the outputs that follow from the inputs (an input sets no discrete
    /// state) and from a continuous state set by value reference.
    #[inline(never)]
    fn me_after_set(&mut self, function: &str) -> CallResult {
        self.me_refresh_from_store(function)?;
        Ok(false)
    }

    /// Whether every value of a call may be stored without the full checks: each
    /// variable's `rule` allows the current state (a parameter's none) and the values are
    /// [`Plain::all_plain`]. When not, the per-value checks decide (and word a refusal).
    #[inline]
    fn quick_set<'a, T: Plain>(
        &'a self,
        vr: &[u32],
        values: &[T],
        rule: impl Fn(&'a SetRules, u32) -> Option<&'a SetRule>,
    ) -> bool {
        let fsm = self.s.fsm as mask::Mask;
        let mut sum = T::NONE;
        for (&r, &x) in vr.iter().zip(values) {
            let settable = rule(&self.rules, r).is_some_and(|rule| rule.states & fsm != 0);
            if !settable {
                return false;
            }
            sum = T::add(sum, x);
        }
        T::all_plain(sum)
    }

    // The value's full check (`check`) and its store, each a closure of the setter.
    fn set_values<T: Plain>(
        &mut self,
        function: &str,
        kind: Kind,
        vr: &[u32],
        values: &[T],
        check: impl Fn(&Self, &VarMeta, T) -> Result<(), Refusal>,
        store: impl Fn(&mut M::Vars, u32, T) -> bool,
    ) -> CallResult {
        // Check everything first: a refused call changes nothing.
        if !self.quick_set(vr, values, |rules, r| rules.get(kind, r)) {
            self.check_values(
                vr,
                values,
                |rules, r| rules.get(kind, r),
                |r, x| self.check_set(function, kind, r, x, &check),
            )?;
        }
        for (&r, &x) in vr.iter().zip(values) {
            store(&mut self.s.vars, r, x);
        }
        self.after_set(function)
    }

    /// Each value of a call that did not pass [`Instance::quick_set`] as a whole: its
    /// [`SetRule`] (`rule`), and the full checks (`full`) when it does not pass that.
    #[inline(never)]
    fn check_values<'a, T: Plain>(
        &'a self,
        vr: &[u32],
        values: &[T],
        rule: impl Fn(&'a SetRules, u32) -> Option<&'a SetRule>,
        full: impl Fn(u32, T) -> Result<(), Refusal>,
    ) -> Result<(), Refusal> {
        let fsm = self.s.fsm as mask::Mask;
        for (&r, &x) in vr.iter().zip(values) {
            if !rule(&self.rules, r).is_some_and(|rule| rule.passes(fsm, x)) {
                full(r, x)?;
            }
        }
        Ok(())
    }

    /// The full checks of setting the variable `kind`, `r` to `x`, for a value that does
    /// not pass its [`SetRule`]: the refusal, or Ok for a parameter in its range.
    #[inline(never)]
    fn check_set<T: Copy>(
        &self,
        function: &str,
        kind: Kind,
        r: u32,
        x: T,
        check: impl Fn(&Self, &VarMeta, T) -> Result<(), Refusal>,
    ) -> Result<(), Refusal> {
        let v = self.lookup(function, kind, r)?;
        self.check_settable(function, v)?;
        check(self, v, x)
    }

    fn get_values<T: Copy>(
        &mut self,
        function: &str,
        kind: Kind,
        vr: &[u32],
        out: &mut [T],
        load: impl Fn(&M::Vars, u32) -> Option<T>,
    ) -> CallResult {
        self.refresh(function)?;
        let n = self.rules.0[SetRules::of(kind)].len();
        if vr.iter().any(|&r| r as usize >= n) {
            self.lookup_each(function, kind, vr)?;
        }
        for (o, &r) in out.iter_mut().zip(vr) {
            if let Some(x) = load(&self.s.vars, r) {
                *o = x;
            }
        }
        Ok(false)
    }

    /// Every value reference in `vr` looked up: the refusal of the first that names no
    /// variable of `kind`.
    #[cold]
    #[inline(never)]
    fn lookup_each(&self, function: &str, kind: Kind, vr: &[u32]) -> Result<(), Refusal> {
        for &r in vr {
            self.lookup(function, kind, r)?;
        }
        Ok(())
    }

    fn n(&self, fmi2: &'static str) -> &'static str {
        function_name(self.version, fmi2)
    }

    /// The valid FMI 3.0 value references, in words.
    fn fmi3_ranges() -> String {
        let meta = Self::meta_of();
        let mut parts = vec![format!("{} (time)", fmi3_vr::TIME)];
        for (kind, n, what) in [
            (Kind::Real, meta.reals.len(), "Float64"),
            (Kind::Integer, meta.integers.len(), "Int32 and Enumeration"),
            (Kind::Boolean, meta.booleans.len(), "Boolean"),
        ] {
            if n > 0 {
                let first = fmi3_vr::of(kind, 0);
                parts.push(format!("{first} to {} ({what})", first + n as u32 - 1));
            }
        }
        match meta.clocks.len() {
            0 => {}
            1 => parts.push(format!("{} (Clock)", fmi3_vr::CLOCKS)),
            n => parts.push(format!("{} to {} (Clock)", fmi3_vr::CLOCKS, fmi3_vr::clock(n - 1))),
        }
        parts.join(", ")
    }

    /// Resolves an FMI 3.0 value reference for `function`, which accepts variables of
    /// type `ty` (and `time` when `ty` is Real).
    fn resolve3(function: &str, vr: u32, ty: VarType) -> Result<Fmi3Ref, Refusal> {
        let meta = Self::meta_of();
        let r = meta.lookup_fmi3(vr).ok_or_else(|| {
            Refusal::error(format!(
                "{function}: unknown value reference {vr}; {} has value references {}",
                meta.model_identifier,
                Self::fmi3_ranges()
            ))
        })?;
        match r {
            Fmi3Ref::Time if ty == VarType::Real => Ok(r),
            Fmi3Ref::Time => Err(Refusal::error(format!(
                "{function}: value reference {vr} is time, the independent variable, a Float64 variable; use fmi3GetFloat64"
            ))),
            Fmi3Ref::Var(v) if v.ty == ty => Ok(r),
            Fmi3Ref::Clock(_, c) => Err(Refusal::error(format!(
                "{function}: value reference {vr} is the clock {}; use fmi3GetClock or fmi3SetClock",
                c.name
            ))),
            Fmi3Ref::Var(v) => Err(Refusal::error(format!(
                "{function}: value reference {vr} is {}, a{} {} variable; use fmi3Get{t} or fmi3Set{t}",
                v.name,
                if v.ty == VarType::Enumeration { "n" } else { "" },
                v.fmi3_type(),
                t = match v.ty {
                    VarType::Enumeration => "Int64",
                    _ => v.fmi3_type(),
                }
            ))),
        }
    }

    /// The FMI 3.0 getter of the variables of type `ty` (and `time` when `ty` is Real).
    /// When every value reference names a variable of `ty` (one test each against its
    /// rule table), the values are loaded at once; otherwise each is resolved, which
    /// words the refusal, and `time` is read.
    fn get3<T: Copy>(
        &mut self,
        function: &str,
        ty: VarType,
        vr: &[u32],
        out: &mut [T],
        time: impl Fn(f64) -> T,
        load: impl Fn(&M::Vars, u32) -> Option<T>,
    ) -> CallResult {
        self.refresh(function)?;
        let offset = fmi3_vr::offset(kind_of(ty));
        if !vr.iter().all(|&r| self.rules.get3(ty, r).is_some()) {
            return self.get3_resolved(function, ty, vr, out, time, load);
        }
        for (o, &r) in out.iter_mut().zip(vr) {
            if let Some(x) = load(&self.s.vars, r.wrapping_sub(offset)) {
                *o = x;
            }
        }
        Ok(false)
    }

    /// [`Instance::get3`] for value references that are not all variables of type `ty`:
    /// `time`, or a refusal.
    #[inline(never)]
    fn get3_resolved<T: Copy>(
        &self,
        function: &str,
        ty: VarType,
        vr: &[u32],
        out: &mut [T],
        time: impl Fn(f64) -> T,
        load: impl Fn(&M::Vars, u32) -> Option<T>,
    ) -> CallResult {
        for &r in vr {
            if self.rules.get3(ty, r).is_none() {
                Self::resolve3(function, r, ty)?;
            }
        }
        for (o, &r) in out.iter_mut().zip(vr) {
            match fmi3_vr::split(r) {
                None => *o = time(self.s.time),
                Some((_, r2)) => {
                    if let Some(x) = load(&self.s.vars, r2) {
                        *o = x;
                    }
                }
            }
        }
        Ok(false)
    }

    /// The full checks of setting the FMI 3.0 value reference `r` of type `ty` to `x`, for
    /// a value that does not pass its [`SetRule`].
    #[inline(never)]
    fn check_set3<T: Copy>(
        &self,
        function: &str,
        ty: VarType,
        r: u32,
        x: T,
        check: impl Fn(&Self, &VarMeta, T) -> Result<(), Refusal>,
    ) -> Result<(), Refusal> {
        let v = match Self::resolve3(function, r, ty)? {
            Fmi3Ref::Var(v) => v,
            // `resolve3` refuses a clock.
            Fmi3Ref::Clock(_, c) => {
                return Err(Refusal::error(format!("{function}: value reference {r} is the clock {}", c.name)))
            }
            Fmi3Ref::Time => {
                return Err(Refusal::error(format!(
                    "{function}: value reference {r} is time, the independent variable; it cannot be set (fmi3EnterInitializationMode, fmi3DoStep and fmi3SetTime advance it)"
                )))
            }
        };
        self.check_settable(function, v)?;
        check(self, v, x)
    }

    // The value's full check (`check`) and its store, each a closure of the setter.
    fn set3<T: Plain>(
        &mut self,
        function: &str,
        ty: VarType,
        vr: &[u32],
        values: &[T],
        check: impl Fn(&Self, &VarMeta, T) -> Result<(), Refusal>,
        store: impl Fn(&mut M::Vars, u32, T) -> bool,
    ) -> CallResult {
        // Check everything first: a refused call changes nothing.
        if !self.quick_set(vr, values, |rules, r| rules.get3(ty, r)) {
            self.check_values(
                vr,
                values,
                |rules, r| rules.get3(ty, r),
                |r, x| self.check_set3(function, ty, r, x, &check),
            )?;
        }
        // Every value reference names a variable of type `ty` now (`check_set3` refuses
        // the others, `time` too).
        let offset = fmi3_vr::offset(kind_of(ty));
        for (&r, &x) in vr.iter().zip(values) {
            store(&mut self.s.vars, r.wrapping_sub(offset), x);
        }
        self.after_set(function)
    }

    /// The model's notices about its parameters (ANN_FSA with gains outside Theorem 1),
    /// each passed to the host's logger with the warning status and category. The call
    /// that gives them still returns OK: the parameters are legal, and masters that stop
    /// at any status but OK (container runtimes, fmusim) must run the default archives.
    fn log_notices(&self, notices: &[String]) {
        for w in notices {
            self.logger.notice(w);
        }
    }
}

impl<M: Model> Component for Instance<M> {
    fn meta(&self) -> &'static ModelMeta {
        Self::meta_of()
    }

    fn logger(&self) -> &Logger {
        &self.logger
    }

    fn logger_mut(&mut self) -> &mut Logger {
        &mut self.logger
    }

    #[inline]
    fn allows(&self, allowed: mask::Mask) -> bool {
        allowed & self.s.fsm as mask::Mask != 0
    }

    #[cold]
    #[inline(never)]
    fn state_refusal(&self, function: &str, allowed: mask::Mask) -> Refusal {
        let interface = self.interface_states();
        // FMI 3.0 has neither an Error state (a failed call leaves the instance in
        // Terminated) nor FMI 2.0's StepFailed: its messages name only its own states.
        let in_version = |s: &FsmState| {
            self.version == FmiVersion::V2 || !matches!(s, FsmState::Error | FsmState::StepFailed)
        };
        let expected: Vec<&str> = interface
            .iter()
            .copied()
            .filter(|s| allowed & *s as mask::Mask != 0 && in_version(s))
            .map(|s| s.name(self.version))
            .collect();
        Refusal::error(format!(
            "{function} must not be called in state {}; allowed in: {}",
            self.s.fsm.name(self.version),
            if expected.is_empty() {
                "none (not supported by this slave)".to_string()
            } else {
                expected.join(", ")
            }
        ))
    }

    fn setup_experiment(&mut self, tolerance: Option<f64>, start: f64, stop: Option<f64>) -> CallResult {
        let f = self.n("fmi2SetupExperiment");
        if !start.is_finite() {
            return Err(Refusal::error(format!("{f}: startTime = {start}; expected a finite number")));
        }
        if let Some(tol) = tolerance {
            if !(tol.is_finite() && tol > 0.0) {
                return Err(Refusal::error(format!("{f}: tolerance = {tol}; expected > 0")));
            }
        }
        if let Some(stop) = stop {
            if !(stop.is_finite() && stop >= start) {
                return Err(Refusal::error(format!(
                    "{f}: stopTime = {stop}; expected a finite number >= startTime = {start}"
                )));
            }
        }
        self.s.start_time = start;
        self.s.time = start;
        self.s.stop_time = stop;
        self.s.dirty = true;
        Ok(false)
    }

    fn enter_initialization_mode(&mut self) -> CallResult {
        self.s.fsm = FsmState::InitializationMode;
        self.s.time = self.s.start_time;
        self.s.dirty = true;
        self.logger.log(Category::Events, "entered initialization mode");
        Ok(false)
    }

    fn exit_initialization_mode(&mut self) -> CallResult {
        let mut warnings = Vec::new();
        let (vars, model) = self
            .initialized(&mut warnings)
            .map_err(|e| Refusal::error(format!("{}: {e}", self.n("fmi2ExitInitializationMode"))))?;
        if self.clocking != Clocking::Off {
            self.check_clock_intervals(&vars)?;
        }
        self.s.vars = vars;
        self.s.model = Some(model);
        self.s.dirty = false;
        self.s.active_clocks = 0;
        self.s.fsm = match (self.model_exchange, self.clocking) {
            // FMI 2.0, section 3.2.3: Model Exchange continues in Event Mode.
            (true, _) => FsmState::EventMode,
            (false, Clocking::Off) => FsmState::StepComplete,
            // FMI 3.0, sections 4.2 and 5.2.
            (false, Clocking::EventMode) => FsmState::EventMode,
            (false, Clocking::Scheduled) => FsmState::ClockActivationMode,
        };
        self.log_notices(&warnings);
        self.logger.log(Category::Events, "initialized");
        Ok(false)
    }

    fn terminate(&mut self) -> CallResult {
        self.s.fsm = FsmState::Terminated;
        self.logger.log(Category::Events, "terminated");
        Ok(false)
    }

    fn reset(&mut self) -> CallResult {
        self.s = Snapshot {
            fsm: FsmState::Instantiated,
            time: 0.0,
            start_time: 0.0,
            stop_time: None,
            vars: self.start_vars.clone(),
            model: None,
            dirty: true,
            active_clocks: 0,
        };
        self.logger.log(Category::Events, "reset to the instantiated state with the start values");
        Ok(false)
    }

    fn get_real(&mut self, vr: &[u32], out: &mut [f64]) -> CallResult {
        self.get_values("fmi2GetReal", Kind::Real, vr, out, |v, r| v.get_real(r))
    }

    fn get_integer(&mut self, vr: &[u32], out: &mut [i32]) -> CallResult {
        self.get_values("fmi2GetInteger", Kind::Integer, vr, out, |v, r| v.get_integer(r))
    }

    fn get_boolean(&mut self, vr: &[u32], out: &mut [i32]) -> CallResult {
        self.get_values("fmi2GetBoolean", Kind::Boolean, vr, out, |v, r| v.get_boolean(r).map(i32::from))
    }

    fn set_real(&mut self, vr: &[u32], values: &[f64]) -> CallResult {
        self.set_values(
            "fmi2SetReal",
            Kind::Real,
            vr,
            values,
            |s, v, x| s.check_real_value("fmi2SetReal", v, x),
            |vars, r, x| vars.set_real(r, x),
        )
    }

    fn set_integer(&mut self, vr: &[u32], values: &[i32]) -> CallResult {
        self.set_values(
            "fmi2SetInteger",
            Kind::Integer,
            vr,
            values,
            |_, v, x| {
                if v.causality == Causality::Parameter {
                    v.check_range(f64::from(x))
                        .map_err(|e| Refusal::error(format!("fmi2SetInteger: {e}")))?;
                }
                Ok(())
            },
            |vars, r, x| vars.set_integer(r, x),
        )
    }

    /// fmi2Boolean is a C int: 0 is false, any other value true.
    fn set_boolean(&mut self, vr: &[u32], values: &[i32]) -> CallResult {
        self.set_values(
            "fmi2SetBoolean",
            Kind::Boolean,
            vr,
            values,
            |_, _, _| Ok(()),
            |vars, r, x| vars.set_boolean(r, x != 0),
        )
    }

    fn version(&self) -> FmiVersion {
        self.version
    }

    fn enter_terminated(&mut self) {
        if self.version == FmiVersion::V3 {
            self.s.fsm = FsmState::Terminated;
        }
    }

    fn get_float64(&mut self, function: &str, vr: &[u32], out: &mut [f64]) -> CallResult {
        self.get3(function, VarType::Real, vr, out, |t| t, |v, r| v.get_real(r))
    }

    fn set_float64(&mut self, function: &str, vr: &[u32], values: &[f64]) -> CallResult {
        self.set3(
            function,
            VarType::Real,
            vr,
            values,
            |s, v, x| s.check_real_value(function, v, x),
            |vars, r, x| vars.set_real(r, x),
        )
    }

    fn get_int32(&mut self, function: &str, vr: &[u32], out: &mut [i32]) -> CallResult {
        self.get3(function, VarType::Integer, vr, out, |_| 0, |v, r| v.get_integer(r))
    }

    fn set_int32(&mut self, function: &str, vr: &[u32], values: &[i32]) -> CallResult {
        self.set3(
            function,
            VarType::Integer,
            vr,
            values,
            |_, v, x| {
                if v.causality == Causality::Parameter {
                    v.check_range(f64::from(x)).map_err(|e| Refusal::error(format!("{function}: {e}")))?;
                }
                Ok(())
            },
            |vars, r, x| vars.set_integer(r, x),
        )
    }

    fn get_int64(&mut self, function: &str, vr: &[u32], out: &mut [i64]) -> CallResult {
        self.get3(function, VarType::Enumeration, vr, out, |_| 0, |v, r| v.get_integer(r).map(i64::from))
    }

    fn set_int64(&mut self, function: &str, vr: &[u32], values: &[i64]) -> CallResult {
        self.set3(
            function,
            VarType::Enumeration,
            vr,
            values,
            |_, v, x| {
                // Every item value fits in 32 bits; a wider value is no item.
                let narrow = i32::try_from(x).map_err(|_| {
                    Refusal::error(format!(
                        "{function}: {} = {x} is out of range; expected a value in {}",
                        v.name,
                        v.range_text().unwrap_or_default()
                    ))
                })?;
                v.check_range(f64::from(narrow)).map_err(|e| Refusal::error(format!("{function}: {e}")))
            },
            |vars, r, x| vars.set_integer(r, x as i32),
        )
    }

    fn get_boolean3(&mut self, function: &str, vr: &[u32], out: &mut [u8]) -> CallResult {
        self.get3(function, VarType::Boolean, vr, out, |_| 0, |v, r| v.get_boolean(r).map(u8::from))
    }

    fn set_boolean3(&mut self, function: &str, vr: &[u32], values: &[u8]) -> CallResult {
        self.set3(
            function,
            VarType::Boolean,
            vr,
            values,
            |_, _, _| Ok(()),
            |vars, r, x| vars.set_boolean(r, x != 0),
        )
    }

    fn check_fmi3_refs(&self, function: &str, type_name: &str, vr: &[u32]) -> CallResult {
        let Some(&r) = vr.first() else { return Ok(false) };
        let meta = Self::meta_of();
        let id = meta.model_identifier;
        Err(Refusal::error(match meta.lookup_fmi3(r) {
            Some(Fmi3Ref::Time) => {
                format!("{function}: value reference {r} is time, a Float64 variable; {id} has no {type_name} variables")
            }
            Some(Fmi3Ref::Clock(_, c)) => format!(
                "{function}: value reference {r} is the clock {}, a Clock variable; {id} has no {type_name} variables",
                c.name
            ),
            Some(Fmi3Ref::Var(v)) => format!(
                "{function}: value reference {r} is {}, a {} variable; {id} has no {type_name} variables",
                v.name,
                v.fmi3_type(),
            ),
            None => format!(
                "{function}: unknown value reference {r}; {id} has no {type_name} variables (its value references: {})",
                Self::fmi3_ranges()
            ),
        }))
    }

    /// In Instantiated and Initialization Mode an InitialUnknown depends on every known of
    /// Initialization Mode (the description gives it no `dependencies`); afterwards an
    /// output or a state derivative depends on the knowns its `dependencies` list, and a
    /// calculated parameter, fixed from then on, on none.
    fn dependencies(&self, function: &str, vr: u32) -> Result<Vec<(u32, DependencyKind)>, Refusal> {
        let meta = Self::meta_of();
        let v = match meta.lookup_fmi3(vr) {
            None => {
                return Err(Refusal::error(format!(
                    "{function}: unknown value reference {vr}; {} has value references {}",
                    meta.model_identifier,
                    Self::fmi3_ranges()
                )))
            }
            Some(Fmi3Ref::Time) => {
                return Err(Refusal::error(format!(
                    "{function}: value reference {vr} is time, the independent variable, not an unknown"
                )))
            }
            Some(Fmi3Ref::Clock(_, c)) => {
                return Err(Refusal::error(format!(
                    "{function}: value reference {vr} is the input clock {}, a known, not an unknown",
                    c.name
                )))
            }
            Some(Fmi3Ref::Var(v)) => v,
        };
        let i = meta.variables.iter().position(|w| std::ptr::eq(w, v)).unwrap_or_default();
        let reference = |k: Known| match k {
            Known::Time => fmi3_vr::TIME,
            Known::Var(j) => meta.variables[j].fmi3_vr(),
            Known::Clock(j) => fmi3_vr::clock(j),
        };
        let initializing = matches!(self.s.fsm, FsmState::Instantiated | FsmState::InitializationMode);
        let mut deps: Vec<(u32, DependencyKind)> = if initializing && meta.initial_unknowns().contains(&i) {
            meta.initialization_knowns()
                .into_iter()
                .map(|k| (reference(k), DependencyKind::Dependent))
                .collect()
        } else if v.causality == Causality::Output || meta.is_derivative(i) {
            v.dependencies.iter().map(|&(k, kind)| (reference(k), kind)).collect()
        } else if v.causality == Causality::CalculatedParameter {
            Vec::new()
        } else {
            return Err(Refusal::error(format!(
                "{function}: {} (value reference {vr}) is a{} {} variable, not an unknown; dependencies are given for the outputs and state derivatives (ModelStructure/Output, ContinuousStateDerivative), the calculated parameters and, in Instantiated and InitializationMode, the InitialUnknowns",
                v.name,
                if v.causality == Causality::Input { "n" } else { "" },
                v.causality.name()
            )));
        };
        deps.sort_unstable_by_key(|&(r, _)| r);
        Ok(deps)
    }

    fn check_string_refs(&self, function: &str, vr: &[u32]) -> CallResult {
        match vr.first() {
            None => Ok(false),
            Some(r) => Err(Refusal::error(format!(
                "{function}: unknown value reference {r}; {} has no String variables",
                Self::meta_of().model_identifier
            ))),
        }
    }

    fn is_model_exchange(&self) -> bool {
        self.model_exchange
    }

    fn time(&self) -> f64 {
        self.s.time
    }

    fn snapshot(&self) -> Box<dyn Any + Send> {
        Box::new(self.s.clone())
    }

    fn restore(&mut self, snapshot: &(dyn Any + Send)) -> CallResult {
        let s = snapshot.downcast_ref::<Snapshot<M>>().ok_or_else(|| {
            Refusal::error(format!(
                "{}: the state was taken from another model, not {}",
                self.n("fmi2SetFMUstate"),
                Self::meta_of().model_identifier
            ))
        })?;
        if !self.interface_states().contains(&s.fsm) {
            return Err(Refusal::error(format!(
                "{}: the state was taken in state {}, which the interface of this instance does not have (Co-Simulation with or without Event Mode, Model Exchange or Scheduled Execution)",
                self.n("fmi2SetFMUstate"),
                s.fsm.name(self.version)
            )));
        }
        self.s.clone_from(s);
        Ok(false)
    }

    fn serialize(&self, snapshot: &(dyn Any + Send)) -> Result<Vec<u8>, Refusal> {
        let s = snapshot.downcast_ref::<Snapshot<M>>().ok_or_else(|| {
            Refusal::error(format!(
                "the FMU state was taken from another model, not {}",
                Self::meta_of().model_identifier
            ))
        })?;
        state::serialize(Self::meta_of().guid, s).map_err(Refusal::error)
    }

    fn deserialize(&self, bytes: &[u8]) -> Result<Box<dyn Any + Send>, Refusal> {
        let s: Snapshot<M> = state::deserialize(Self::meta_of().guid, bytes)
            .map_err(|e| Refusal::error(format!("{}: {e}", self.n("fmi2DeSerializeFMUstate"))))?;
        let function = self.n("fmi2DeSerializeFMUstate");
        let refuse = |e: String| Refusal::error(format!("{function}: the state is not valid: {e}"));
        for (name, t) in
            [("time", s.time), ("start time", s.start_time), ("stop time", s.stop_time.unwrap_or(0.0))]
        {
            if !t.is_finite() {
                return Err(refuse(format!("its {name} is {t}; expected a finite number")));
            }
        }
        if let Some(model) = &s.model {
            model.check_restored(&s.vars).map_err(refuse)?;
        }
        Ok(Box::new(s))
    }
}
