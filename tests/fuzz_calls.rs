//! Random call sequences through the exported C functions (property-based, proptest).
//!
//! Each case instantiates two instances (random models) from the cdylib opened with
//! `dlopen` and makes a random sequence of FMI calls with random arguments on them: NULL
//! arrays and pointers, known and unknown value references, NaN, infinite, huge and
//! subnormal values, random start/stop times and step sizes, communication points on and
//! off the instance's time, FMU states got, set, freed (also through a copy of a freed
//! pointer), serialized into right-sized, short and NULL buffers, deserialized from intact,
//! truncated, bit-flipped, foreign and random bytes, reset, terminate, free and
//! re-instantiate (also with bad arguments, and freeing the freed instance once more).
//!
//! The test keeps its own model of the standard's state machine ([`allowed`], written from
//! FMI 2.0 section 4.2.4, not from the framework's masks) and of the time, and checks after
//! every call:
//!
//! * the status is the one the standard gives for the call in that state with those
//!   arguments (fmi2Error for a call not allowed in the state; exact outcomes where the
//!   arguments decide it, a stated choice where the model's computation does: an
//!   initialization may fail for random parameters, a step may fail into the Error state);
//! * every fmi2Error came with an error message, no fmi2OK with one, every message went
//!   through the format "%s", and none reports a caught panic ("internal error");
//! * a refused get wrote nothing; an OK doStep advanced the time to exactly
//!   `currentCommunicationPoint + communicationStepSize` and a refused one not at all;
//!   a restored FMU state gives back its time and outputs bit for bit;
//! * after every call that did not fail, every Real variable is finite and every Boolean is
//!   0 or 1.
//!
//! A watchdog (`tests/watchdog`) aborts the process with the offending call when a step
//! does not return within 60 s, so that a hang fails the test instead of stalling it.
//!
//! The normal suite runs a bounded smoke run (`SMOKE_CASES` sequences, fixed seed). The
//! long run: `WAFER_FMU_LONG_FUZZ=1 cargo test --release --test fuzz_calls -- --nocapture`
//! (`LONG_CASES` sequences, or `WAFER_FMU_FUZZ_CASES`; seed from `WAFER_FMU_FUZZ_SEED`,
//! else from the clock, printed).

mod common;
mod watchdog;

use common::*;
use proptest::prelude::*;
use proptest::test_runner::{Config as PtConfig, RngAlgorithm, TestCaseError, TestRng, TestRunner};
use std::os::raw::{c_char, c_int};
use std::ptr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use wafer_fmu::description::{Initial, Kind, Start, VarMeta, Variability};
use wafer_fmu::fmi2::instance::TIME_TOLERANCE;
use watchdog::watched;

/// Sequences of the smoke run in the normal suite.
const SMOKE_CASES: u32 = 2000;
/// Sequences of the long run.
const LONG_CASES: u32 = 100_000;
/// Fixed seed of the smoke run (reproducible in CI).
const SMOKE_SEED: u64 = 0x5741_4645_5246_4d55;

// ---------------------------------------------------------------- the standard's table

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fsm {
    Instantiated,
    InitMode,
    StepComplete,
    Terminated,
    /// After a step whose computation failed (fmi2Error).
    Error,
}

/// Function groups of the state table.
#[derive(Debug, Clone, Copy)]
enum F {
    SetupExperiment,
    EnterInit,
    ExitInit,
    Terminate,
    Reset,
    Get,
    Set,
    FmuState,
    Status,
    DirectionalDerivative,
    InputDerivatives,
    OutputDerivatives,
    DoStep,
    CancelStep,
    DebugLogging,
}

/// FMI 2.0, section 4.2.4 (Co-Simulation state table), for a synchronous slave without
/// asynchronous steps: stepInProgress and stepCanceled never occur, and the slave never
/// returns fmi2Discard from doStep, so stepFailed does not either.
fn allowed(f: F, s: Fsm) -> bool {
    use Fsm::*;
    match f {
        F::SetupExperiment | F::EnterInit => s == Instantiated,
        F::ExitInit => s == InitMode,
        F::Terminate | F::DoStep => s == StepComplete,
        F::Reset | F::FmuState | F::DebugLogging => true,
        F::Get | F::DirectionalDerivative => s != Instantiated,
        F::Set | F::InputDerivatives => matches!(s, Instantiated | InitMode | StepComplete),
        F::OutputDerivatives => matches!(s, StepComplete | Terminated | Error),
        F::Status => matches!(s, StepComplete | Terminated),
        // Only while an asynchronous step is in progress.
        F::CancelStep => false,
    }
}

/// Whether variable `v` may be set in state `s` (FMI 2.0, section 4.2.4 and the
/// causality/variability/initial rules of 2.2.7): inputs and tunable parameters always
/// (where fmi2SetXXX is allowed at all), fixed parameters and exact outputs before
/// slaveInitialized, constants, calculated parameters and calculated outputs never.
fn settable(v: &VarMeta, s: Fsm) -> bool {
    use wafer_fmu::description::Causality::*;
    if v.variability == Variability::Constant {
        return false;
    }
    match v.causality {
        Input => true,
        Parameter if v.variability == Variability::Tunable => true,
        Parameter => s != Fsm::StepComplete,
        Output => s != Fsm::StepComplete && v.initial == Some(Initial::Exact),
        _ => false,
    }
}

fn in_range(v: &VarMeta, x: f64) -> bool {
    !(v.min.is_some_and(|m| x < m) || v.max.is_some_and(|m| x > m))
}

// ---------------------------------------------------------------- random operations

const SPECIAL_REAL: [f64; 13] = [
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    1e308,
    -1e308,
    f64::MAX,
    f64::MIN_POSITIVE,
    5e-324,
    0.0,
    -0.0,
    1e-300,
    -1.0,
    1e300,
];
const SPECIAL_INT: [i32; 10] = [0, 1, 2, 3, 4, 5, -1, i32::MIN, i32::MAX, 1000];
const START_TIMES: [f64; 12] =
    [0.0, 0.0, 0.25, -1.0, 1e3, 1e9, 1e13, 1e300, -1e300, f64::NAN, f64::INFINITY, 5e-324];
const STEPS: [f64; 7] = [1e-3, 2.5e-4, 1e-2, 3.3e-3, 0.05, 1e-6, 0.1];
const BAD_STEPS: [f64; 11] =
    [0.0, -0.0, -1e-3, f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e12, 1e300, f64::MAX, 5e-324, -1e300];

#[derive(Debug, Clone)]
enum Vr {
    /// Index into the type's table, past its end by up to 2 (unknown).
    Known(u16),
    Raw(u32),
}

#[derive(Debug, Clone)]
enum Val {
    Start,
    /// The start value times a factor in [0.5, 2].
    Scaled(f64),
    /// Uniform in the declared range.
    Range(f64),
    Min,
    Max,
    Special(u8),
    Raw(f64),
    RawInt(i32),
}

#[derive(Debug, Clone, Copy)]
enum Null {
    None,
    Vr,
    Value,
    Both,
}

#[derive(Debug, Clone)]
enum TimeSel {
    Now,
    /// Within the tolerance: now + x * 0.5 tolerance.
    Near(f64),
    /// Off by a step or by half a second.
    Off(bool, bool),
    Special(u8),
}

#[derive(Debug, Clone)]
enum StepSel {
    Normal(u8),
    Random(f64),
    Bad(u8),
}

#[derive(Debug, Clone)]
struct Setup {
    tolerance: Option<u8>,
    start: u8,
    stop: Option<u8>,
}

#[derive(Debug, Clone)]
enum StateRef {
    Held(u8),
    Null,
    /// A copy of the pointer of a state freed before.
    Dangling(u8),
    /// A pointer to a zeroed buffer that was never a state.
    Garbage,
}

#[derive(Debug, Clone)]
enum Dest {
    New,
    Existing(u8),
    NullPtr,
}

#[derive(Debug, Clone)]
enum Buf {
    Exact,
    Short,
    Null,
    SizeNull,
}

#[derive(Debug, Clone)]
enum Mutation {
    None,
    Truncate(f64),
    Flip(f64, u8),
    Append(u8),
    /// The GUID of another model written over the GUID (checksum not fixed).
    OtherGuid,
    /// Format version + 1 (checksum not fixed).
    Version,
    Random(Vec<u8>),
    NullBytes,
}

#[derive(Debug, Clone)]
enum Op {
    Setup(Setup),
    Enter,
    Exit,
    Terminate,
    Reset,
    /// Setup, enter and exit initialization mode: three calls.
    Init(Setup),
    /// `n` times: set the inputs, doStep(now, h).
    Run(u8, u8),
    Get(u8, Vec<Vr>, Null),
    Set(u8, Vec<(Vr, Val)>, Null),
    Str(bool, u8, Null),
    DoStep(TimeSel, StepSel),
    GetState(Dest),
    SetState(StateRef),
    FreeState(StateRef),
    FreeStateNullArg,
    Serialize(StateRef, Buf),
    Deserialize(u8, Mutation, Dest),
    Status(u8, i32, bool),
    Derivative(u8, u8, u8),
    Cancel,
    DebugLogging(bool, Vec<u8>, bool),
    /// Inputs set to huge values of both signs (a failing step, the Error state).
    Extreme(u8),
    /// Free the instance (twice), maybe a refused fmi2Instantiate, then a new instance.
    Reinstantiate(u8, bool, Option<u8>),
}

fn vr() -> impl Strategy<Value = Vr> {
    prop_oneof![12 => any::<u16>().prop_map(Vr::Known), 1 => any::<u32>().prop_map(Vr::Raw)]
}

fn val() -> impl Strategy<Value = Val> {
    prop_oneof![
        2 => Just(Val::Start),
        6 => (0.5..2.0f64).prop_map(Val::Scaled),
        3 => (0.0..1.0f64).prop_map(Val::Range),
        1 => Just(Val::Min),
        1 => Just(Val::Max),
        2 => any::<u8>().prop_map(Val::Special),
        1 => any::<f64>().prop_map(Val::Raw),
        1 => any::<i32>().prop_map(Val::RawInt),
    ]
}

fn null() -> impl Strategy<Value = Null> {
    prop_oneof![12 => Just(Null::None), 1 => Just(Null::Vr), 1 => Just(Null::Value), 1 => Just(Null::Both)]
}

fn setup() -> impl Strategy<Value = Setup> {
    (
        prop::option::weighted(0.3, any::<u8>()),
        prop_oneof![4 => Just(0u8), 1 => any::<u8>()],
        prop::option::weighted(0.5, any::<u8>()),
    )
        .prop_map(|(tolerance, start, stop)| Setup { tolerance, start, stop })
}

fn state_ref() -> impl Strategy<Value = StateRef> {
    prop_oneof![
        10 => any::<u8>().prop_map(StateRef::Held),
        1 => Just(StateRef::Null),
        2 => any::<u8>().prop_map(StateRef::Dangling),
        1 => Just(StateRef::Garbage),
    ]
}

fn into() -> impl Strategy<Value = Dest> {
    prop_oneof![6 => Just(Dest::New), 3 => any::<u8>().prop_map(Dest::Existing), 1 => Just(Dest::NullPtr)]
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        6 => Just(Mutation::None),
        2 => (0.0..1.0f64).prop_map(Mutation::Truncate),
        2 => (0.0..1.0f64, 0u8..8).prop_map(|(p, b)| Mutation::Flip(p, b)),
        1 => any::<u8>().prop_map(Mutation::Append),
        1 => Just(Mutation::OtherGuid),
        1 => Just(Mutation::Version),
        1 => prop::collection::vec(any::<u8>(), 0..200).prop_map(Mutation::Random),
        1 => Just(Mutation::NullBytes),
    ]
}

fn op() -> impl Strategy<Value = Op> {
    let time = prop_oneof![
        8 => Just(TimeSel::Now),
        2 => (-1.0..1.0f64).prop_map(TimeSel::Near),
        1 => (any::<bool>(), any::<bool>()).prop_map(|(a, b)| TimeSel::Off(a, b)),
        1 => any::<u8>().prop_map(TimeSel::Special),
    ];
    let step = prop_oneof![
        6 => any::<u8>().prop_map(StepSel::Normal),
        2 => (1e-7..0.02f64).prop_map(StepSel::Random),
        2 => any::<u8>().prop_map(StepSel::Bad),
    ];
    prop_oneof![
        3 => setup().prop_map(Op::Setup),
        3 => Just(Op::Enter),
        3 => Just(Op::Exit),
        2 => Just(Op::Terminate),
        2 => Just(Op::Reset),
        6 => setup().prop_map(Op::Init),
        6 => (1u8..20, any::<u8>()).prop_map(|(n, h)| Op::Run(n, h)),
        4 => (0u8..3, prop::collection::vec(vr(), 0..4), null()).prop_map(|(k, v, n)| Op::Get(k, v, n)),
        8 => (0u8..3, prop::collection::vec((vr(), val()), 0..4), null()).prop_map(|(k, v, n)| Op::Set(k, v, n)),
        1 => (any::<bool>(), 0u8..3, null()).prop_map(|(s, n, z)| Op::Str(s, n, z)),
        8 => (time, step).prop_map(|(t, h)| Op::DoStep(t, h)),
        4 => into().prop_map(Op::GetState),
        3 => state_ref().prop_map(Op::SetState),
        3 => state_ref().prop_map(Op::FreeState),
        1 => Just(Op::FreeStateNullArg),
        3 => (state_ref(), prop_oneof![6 => Just(Buf::Exact), 1 => Just(Buf::Short), 1 => Just(Buf::Null), 1 => Just(Buf::SizeNull)])
            .prop_map(|(s, b)| Op::Serialize(s, b)),
        3 => (any::<u8>(), mutation(), into()).prop_map(|(b, m, i)| Op::Deserialize(b, m, i)),
        3 => (0u8..5, prop_oneof![Just(0), Just(1), Just(2), Just(3), any::<i32>()], prop::bool::weighted(0.1))
            .prop_map(|(f, k, n)| Op::Status(f, k, n)),
        1 => (0u8..3, 0u8..3, any::<u8>()).prop_map(|(f, n, z)| Op::Derivative(f, n, z)),
        2 => any::<u8>().prop_map(Op::Extreme),
        1 => Just(Op::Cancel),
        1 => (any::<bool>(), prop::collection::vec(any::<u8>(), 0..3), prop::bool::weighted(0.1))
            .prop_map(|(on, c, n)| Op::DebugLogging(on, c, n)),
        1 => (0u8..4, any::<bool>(), prop::option::weighted(0.4, any::<u8>()))
            .prop_map(|(m, l, b)| Op::Reinstantiate(m, l, b)),
    ]
}

/// One case: the models of the two instances, their logging, and the calls (each on
/// instance 0 or 1).
#[derive(Debug, Clone)]
struct Case {
    models: [u8; 2],
    logging: [bool; 2],
    ops: Vec<(bool, Op)>,
}

fn case() -> impl Strategy<Value = Case> {
    (
        [0u8..4, 0u8..4],
        [any::<bool>(), any::<bool>()],
        prop::collection::vec((prop::bool::weighted(0.3), op()), 1..40),
    )
        .prop_map(|(models, logging, ops)| Case { models, logging, ops })
}

// ---------------------------------------------------------------- the test's model

/// What the test knows of an instance.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Shadow {
    fsm: Fsm,
    time: f64,
    start: f64,
    stop: Option<f64>,
}

impl Shadow {
    const NEW: Shadow = Shadow { fsm: Fsm::Instantiated, time: 0.0, start: 0.0, stop: None };
}

/// What a taken FMU state holds, as the test knows it.
#[derive(Debug, Clone)]
struct Snap {
    sh: Shadow,
    /// The Real variables' bits when the state was taken (in states where reading them has
    /// no side effect).
    reals: Option<Vec<u64>>,
}

struct Held {
    ptr: fmi2FMUstate,
    model: Model,
    snap: Snap,
}

struct Bytes {
    model: Model,
    bytes: Vec<u8>,
    snap: Snap,
}

struct Slot {
    inst: Inst,
    sh: Shadow,
}

type R = Result<(), TestCaseError>;

fn fail(msg: String) -> TestCaseError {
    TestCaseError::fail(msg)
}

/// The models of the binary: the three loop FMUs and the testbed.
fn model_of(i: u8) -> Model {
    Model::EVERY[i as usize % Model::EVERY.len()]
}

fn kind_of(k: u8) -> Kind {
    [Kind::Real, Kind::Integer, Kind::Boolean][k as usize % 3]
}

fn count(m: Model, k: Kind) -> usize {
    let meta = m.meta();
    match k {
        Kind::Real => meta.reals.len(),
        Kind::Integer => meta.integers.len(),
        Kind::Boolean => meta.booleans.len(),
    }
}

fn resolve_vr(m: Model, k: Kind, v: &Vr) -> u32 {
    match *v {
        Vr::Known(i) => (i as usize % (count(m, k) + 2)) as u32,
        Vr::Raw(r) => r,
    }
}

fn real_value(v: Option<&VarMeta>, val: &Val) -> f64 {
    let start = match v.and_then(|v| v.start) {
        Some(Start::Real(x)) => x,
        Some(Start::Integer(i)) => f64::from(i),
        _ => 0.0,
    };
    let (lo, hi) = (v.and_then(|v| v.min), v.and_then(|v| v.max));
    match *val {
        Val::Start => start,
        Val::Scaled(f) => {
            if start == 0.0 {
                (f - 1.25) * 1e-2
            } else {
                start * f
            }
        }
        Val::Range(x) => match (lo, hi) {
            (Some(lo), Some(hi)) => lo + x * (hi - lo),
            (Some(lo), None) => lo + x * 2.0 * start.abs().max(1.0),
            (None, Some(hi)) => hi - x * 2.0 * start.abs().max(1.0),
            (None, None) => start + (x - 0.5) * 2.0 * start.abs().max(1.0),
        },
        Val::Min => lo.unwrap_or(-1e300),
        Val::Max => hi.unwrap_or(1e300),
        Val::Special(i) => SPECIAL_REAL[i as usize % SPECIAL_REAL.len()],
        Val::Raw(x) => x,
        Val::RawInt(i) => f64::from(i),
    }
}

fn int_value(v: Option<&VarMeta>, val: &Val) -> i32 {
    match *val {
        Val::Special(i) => SPECIAL_INT[i as usize % SPECIAL_INT.len()],
        Val::RawInt(i) => i,
        Val::Raw(x) => x as i32,
        _ => {
            let x = real_value(v, val).round();
            x.clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
        }
    }
}

fn bool_value(val: &Val) -> i32 {
    match *val {
        Val::Start => 0,
        Val::Special(i) => [0, 1, 2, -1, i32::MIN][i as usize % 5],
        Val::RawInt(i) => i,
        Val::Scaled(f) | Val::Range(f) => i32::from(f > 1.0),
        Val::Min => 0,
        Val::Max => 1,
        Val::Raw(x) => x as i32,
    }
}

/// Pointer to `n` elements of `v`, or NULL.
fn p<T>(v: &[T], null: bool) -> *const T {
    if null {
        ptr::null()
    } else {
        v.as_ptr()
    }
}

fn pm<T>(v: &mut [T], null: bool) -> *mut T {
    if null {
        ptr::null_mut()
    } else {
        v.as_mut_ptr()
    }
}

fn nulls(n: Null) -> (bool, bool) {
    match n {
        Null::None => (false, false),
        Null::Vr => (true, false),
        Null::Value => (false, true),
        Null::Both => (true, true),
    }
}

// ---------------------------------------------------------------- the run

struct Run {
    slots: Vec<Slot>,
    held: Vec<Held>,
    /// Addresses of states freed in this run (the dangling copies a host may keep).
    freed: Vec<usize>,
    bytes: Vec<Bytes>,
    calls: u64,
    /// The status of the last call.
    last: fmi2Status,
    /// Calls by function, status and state.
    stats: std::collections::BTreeMap<String, u64>,
    /// The current operation, for messages.
    what: String,
}

impl Run {
    fn new(c: &Case) -> Run {
        let slots = (0..2)
            .map(|k| {
                let m = model_of(c.models[k]);
                Slot {
                    inst: Inst::with(m, &Args { logging_on: c.logging[k], ..Args::new(m) }),
                    sh: Shadow::NEW,
                }
            })
            .collect();
        Run {
            slots,
            held: vec![],
            freed: vec![],
            bytes: vec![],
            calls: 0,
            last: fmi2OK,
            stats: Default::default(),
            what: String::new(),
        }
    }

    /// Checks a call's status against the allowed ones and its log.
    fn status(&mut self, k: usize, got: fmi2Status, want: &[fmi2Status], call: &str) -> R {
        self.calls += 1;
        self.last = got;
        let name = call.split(['(', ' ']).next().unwrap_or(call);
        *self.stats.entry(format!("{name} {got:?} in {:?}", self.slots[k].sh.fsm)).or_default() += 1;
        let slot = &self.slots[k];
        let msgs = slot.inst.log.take();
        let ctx = || {
            format!(
                "{} (instance {k}, {}, {:?}, t = {}): {call}",
                self.what,
                slot.inst.model.id(),
                slot.sh.fsm,
                slot.sh.time
            )
        };
        if !want.contains(&got) {
            return Err(fail(format!(
                "{}: returned {got:?}, expected one of {want:?}; log: {}",
                ctx(),
                describe(&msgs)
            )));
        }
        for m in &msgs {
            if m.format != "%s" {
                return Err(fail(format!("{}: logger called with format {:?}", ctx(), m.format)));
            }
            if m.text.contains("internal error") {
                return Err(fail(format!("{}: a panic was caught: {m}", ctx())));
            }
        }
        let errors = msgs.iter().filter(|m| m.status >= fmi2Error as c_int).count();
        if got >= fmi2Error && errors == 0 {
            return Err(fail(format!(
                "{}: {got:?} without an error message; log: {}",
                ctx(),
                describe(&msgs)
            )));
        }
        if got == fmi2OK && errors > 0 {
            return Err(fail(format!("{}: fmi2OK but errors were logged: {}", ctx(), describe(&msgs))));
        }
        Ok(())
    }

    /// Checks a refusal's message mentions `needle` (one of `|`-separated alternatives).
    fn last_error_mentions(&self, msgs: &[Message], needle: &str, call: &str) -> R {
        if msgs.iter().any(|m| needle.split('|').any(|n| m.text.contains(n))) {
            Ok(())
        } else {
            Err(fail(format!("{}: {call}: no message mentions {needle:?}: {}", self.what, describe(msgs))))
        }
    }

    fn inst(&self, k: usize) -> &Inst {
        &self.slots[k].inst
    }

    fn model(&self, k: usize) -> Model {
        self.slots[k].inst.model
    }

    /// Every Real finite, every Boolean 0 or 1, after a call that did not fail. Not in the
    /// Error state: there the values are those of the failed step, for diagnosis.
    fn values_are_sane(&mut self, k: usize) -> R {
        let fsm = self.slots[k].sh.fsm;
        if !allowed(F::Get, fsm) || fsm == Fsm::Error || self.last > fmi2Warning {
            return Ok(());
        }
        let m = self.model(k);
        let vr: Vec<u32> = (0..count(m, Kind::Real) as u32).collect();
        let (s, v) = self.inst(k).get_real(&vr);
        if fsm == Fsm::InitMode && s == fmi2Error {
            // The initial values could not be computed from the parameters set.
            let msgs = self.inst(k).log.all();
            self.status(k, s, &[fmi2Error], "fmi2GetReal(all) in initialization mode")?;
            return self.last_error_mentions(&msgs, "cannot compute the initial values", "fmi2GetReal");
        }
        self.status(k, s, &[fmi2OK], "fmi2GetReal(all)")?;
        if let Some(j) = v.iter().position(|x| !x.is_finite()) {
            let name = m.meta().variables[m.meta().reals[j]].name;
            return Err(fail(format!(
                "{}: {} in {fsm:?}: Real {name} = {} is not finite after a call that did not fail",
                self.what,
                m.id(),
                v[j]
            )));
        }
        let vb: Vec<u32> = (0..count(m, Kind::Boolean) as u32).collect();
        let (s, b) = self.inst(k).get_boolean(&vb);
        self.status(k, s, &[fmi2OK], "fmi2GetBoolean(all)")?;
        if b.iter().any(|&b| b != FMI2_TRUE && b != FMI2_FALSE) {
            return Err(fail(format!("{}: a Boolean is not 0 or 1: {b:?}", self.what)));
        }
        let vi: Vec<u32> = (0..count(m, Kind::Integer) as u32).collect();
        let (s, _) = self.inst(k).get_integer(&vi);
        self.status(k, s, &[fmi2OK], "fmi2GetInteger(all)")
    }

    /// The bits of every Real, where reading them has no side effect.
    fn reals_bits(&mut self, k: usize) -> Result<Option<Vec<u64>>, TestCaseError> {
        if !matches!(self.slots[k].sh.fsm, Fsm::StepComplete | Fsm::Terminated | Fsm::Error) {
            return Ok(None);
        }
        let vr: Vec<u32> = (0..count(self.model(k), Kind::Real) as u32).collect();
        let (s, v) = self.inst(k).get_real(&vr);
        self.status(k, s, &[fmi2OK], "fmi2GetReal(all)")?;
        Ok(Some(v.into_iter().map(f64::to_bits).collect()))
    }

    /// fmi2GetRealStatus(fmi2LastSuccessfulTime) equals the test's time (bit for bit).
    fn time_is(&mut self, k: usize, call: &str) -> R {
        if !allowed(F::Status, self.slots[k].sh.fsm) {
            return Ok(());
        }
        let (s, t) = self.inst(k).real_status(FMI2_LAST_SUCCESSFUL_TIME);
        self.status(k, s, &[fmi2OK], "fmi2GetRealStatus(fmi2LastSuccessfulTime)")?;
        let want = self.slots[k].sh.time;
        if t.to_bits() != want.to_bits() {
            return Err(fail(format!(
                "{}: after {call}: the FMU's time is {t:e}, expected {want:e}",
                self.what
            )));
        }
        Ok(())
    }

    fn fsm(&self, k: usize) -> Fsm {
        self.slots[k].sh.fsm
    }

    fn set_fsm(&mut self, k: usize, f: Fsm) {
        self.slots[k].sh.fsm = f;
    }

    // ------------------------------------------------ life cycle

    fn setup(&mut self, k: usize, s: &Setup) -> R {
        let start = START_TIMES[s.start as usize % START_TIMES.len()];
        let tol =
            s.tolerance.map(|t| [1e-6, 1e-4, 0.0, -1.0, f64::NAN, f64::INFINITY, 1e-300][t as usize % 7]);
        let stop = s.stop.map(|t| match t % 9 {
            0 => start + 1.0,
            1 => start + 0.05,
            2 => start,
            3 => start - 1.0,
            4 => 10.0,
            5 => f64::NAN,
            6 => f64::INFINITY,
            7 => start + 1e-3,
            _ => start + 100.0,
        });
        let c = self.inst(k).c;
        // SAFETY: a live instance.
        let got = unsafe {
            (self.inst(k).api.SetupExperiment)(
                c,
                fmi2Boolean::from(tol.is_some()),
                tol.unwrap_or(0.0),
                start,
                fmi2Boolean::from(stop.is_some()),
                stop.unwrap_or(0.0),
            )
        };
        let valid = start.is_finite()
            && tol.is_none_or(|t| t.is_finite() && t > 0.0)
            && stop.is_none_or(|s| s.is_finite() && s >= start);
        let ok = allowed(F::SetupExperiment, self.fsm(k)) && valid;
        self.status(
            k,
            got,
            if ok { &[fmi2OK] } else { &[fmi2Error] },
            &format!("fmi2SetupExperiment({tol:?}, {start}, {stop:?})"),
        )?;
        if ok {
            let sh = &mut self.slots[k].sh;
            sh.start = start;
            sh.time = start;
            sh.stop = stop;
        }
        Ok(())
    }

    fn enter(&mut self, k: usize) -> R {
        let got = self.inst(k).enter();
        let ok = allowed(F::EnterInit, self.fsm(k));
        self.status(k, got, if ok { &[fmi2OK] } else { &[fmi2Error] }, "fmi2EnterInitializationMode")?;
        if ok {
            let sh = &mut self.slots[k].sh;
            sh.fsm = Fsm::InitMode;
            sh.time = sh.start;
        }
        Ok(())
    }

    fn exit(&mut self, k: usize) -> R {
        let got = self.inst(k).exit();
        if !allowed(F::ExitInit, self.fsm(k)) {
            return self.status(k, got, &[fmi2Error], "fmi2ExitInitializationMode");
        }
        // Random parameters may not initialize: an error with a message, still in
        // initialization mode.
        self.status(k, got, &[fmi2OK, fmi2Warning, fmi2Error], "fmi2ExitInitializationMode")?;
        if got != fmi2Error {
            self.set_fsm(k, Fsm::StepComplete);
        }
        Ok(())
    }

    fn terminate(&mut self, k: usize) -> R {
        let got = self.inst(k).terminate();
        let ok = allowed(F::Terminate, self.fsm(k));
        self.status(k, got, if ok { &[fmi2OK] } else { &[fmi2Error] }, "fmi2Terminate")?;
        if ok {
            self.set_fsm(k, Fsm::Terminated);
        }
        Ok(())
    }

    fn reset(&mut self, k: usize) -> R {
        let got = self.inst(k).reset();
        assert!(allowed(F::Reset, self.fsm(k)));
        self.status(k, got, &[fmi2OK], "fmi2Reset")?;
        self.slots[k].sh = Shadow::NEW;
        Ok(())
    }

    // ------------------------------------------------ values

    fn get(&mut self, k: usize, kind: Kind, vrs: &[Vr], null: Null) -> R {
        let m = self.model(k);
        let vr: Vec<u32> = vrs.iter().map(|v| resolve_vr(m, kind, v)).collect();
        let n = vr.len();
        let (nv, nx) = nulls(null);
        let fsm = self.fsm(k);
        let args_ok = n == 0 || !(nv || nx);
        let known = vr.iter().all(|&r| m.meta().lookup(kind, r).is_some());
        let i = self.inst(k);
        let (got, unchanged, values): (fmi2Status, bool, Vec<f64>) = match kind {
            Kind::Real => {
                let mut out = vec![-7.5; n];
                // SAFETY: arrays of n elements or NULL.
                let s = unsafe { (i.api.GetReal)(i.c, p(&vr, nv), n, pm(&mut out, nx)) };
                (s, out.iter().all(|&x| x == -7.5), out)
            }
            Kind::Integer => {
                let mut out = vec![-77; n];
                // SAFETY: arrays of n elements or NULL.
                let s = unsafe { (i.api.GetInteger)(i.c, p(&vr, nv), n, pm(&mut out, nx)) };
                (s, out.iter().all(|&x| x == -77), vec![])
            }
            Kind::Boolean => {
                let mut out = vec![-77; n];
                // SAFETY: arrays of n elements or NULL.
                let s = unsafe { (i.api.GetBoolean)(i.c, p(&vr, nv), n, pm(&mut out, nx)) };
                if s == fmi2OK && out.iter().any(|&b| b != 0 && b != 1) {
                    return Err(fail(format!("{}: fmi2GetBoolean returned {out:?}", self.what)));
                }
                (s, out.iter().all(|&x| x == -77), vec![])
            }
        };
        let call = format!("fmi2Get{kind:?}({vr:?}, {null:?})");
        let ok = allowed(F::Get, fsm) && args_ok && known;
        if ok && fsm == Fsm::InitMode {
            self.status(k, got, &[fmi2OK, fmi2Error], &call)?;
        } else {
            self.status(k, got, if ok { &[fmi2OK] } else { &[fmi2Error] }, &call)?;
        }
        if got != fmi2OK && !unchanged {
            return Err(fail(format!("{}: a refused {call} wrote into value[]", self.what)));
        }
        // In the Error state the values are those of the failed step, for diagnosis.
        if got == fmi2OK && fsm != Fsm::Error && values.iter().any(|x| !x.is_finite()) {
            return Err(fail(format!("{}: {call} returned {values:?}", self.what)));
        }
        Ok(())
    }

    fn set(&mut self, k: usize, kind: Kind, items: &[(Vr, Val)], null: Null) -> R {
        let m = self.model(k);
        let fsm = self.fsm(k);
        let (nv, nx) = nulls(null);
        let vr: Vec<u32> = items.iter().map(|(v, _)| resolve_vr(m, kind, v)).collect();
        let n = vr.len();
        let meta: Vec<Option<&VarMeta>> = vr.iter().map(|&r| m.meta().lookup(kind, r)).collect();
        let i = self.inst(k);
        let mut each_ok = true;
        let (got, shown) = match kind {
            Kind::Real => {
                let x: Vec<f64> = items.iter().zip(&meta).map(|((_, v), mv)| real_value(*mv, v)).collect();
                for (mv, &x) in meta.iter().zip(&x) {
                    each_ok &= mv.is_some_and(|v| {
                        settable(v, fsm)
                            && x.is_finite()
                            && (v.causality != wafer_fmu::description::Causality::Parameter || in_range(v, x))
                    });
                }
                // SAFETY: arrays of n elements or NULL.
                (unsafe { (i.api.SetReal)(i.c, p(&vr, nv), n, p(&x, nx)) }, format!("{x:?}"))
            }
            Kind::Integer => {
                let x: Vec<i32> = items.iter().zip(&meta).map(|((_, v), mv)| int_value(*mv, v)).collect();
                for (mv, &x) in meta.iter().zip(&x) {
                    each_ok &= mv.is_some_and(|v| {
                        settable(v, fsm)
                            && (v.causality != wafer_fmu::description::Causality::Parameter
                                || in_range(v, f64::from(x)))
                    });
                }
                // SAFETY: arrays of n elements or NULL.
                (unsafe { (i.api.SetInteger)(i.c, p(&vr, nv), n, p(&x, nx)) }, format!("{x:?}"))
            }
            Kind::Boolean => {
                let x: Vec<i32> = items.iter().map(|(_, v)| bool_value(v)).collect();
                for mv in &meta {
                    each_ok &= mv.is_some_and(|v| settable(v, fsm));
                }
                // SAFETY: arrays of n elements or NULL.
                (unsafe { (i.api.SetBoolean)(i.c, p(&vr, nv), n, p(&x, nx)) }, format!("{x:?}"))
            }
        };
        let ok = allowed(F::Set, fsm) && (n == 0 || !(nv || nx)) && each_ok;
        self.status(
            k,
            got,
            if ok { &[fmi2OK] } else { &[fmi2Error] },
            &format!("fmi2Set{kind:?}({vr:?}, {shown}, {null:?})"),
        )
    }

    fn strings(&mut self, k: usize, set: bool, n: u8, null: Null) -> R {
        let n = n as usize;
        let (nv, nx) = nulls(null);
        let vr: Vec<u32> = (0..n as u32).collect();
        let i = self.inst(k);
        let got = if set {
            let v: Vec<*const c_char> = vec![c"text".as_ptr(); n];
            // SAFETY: arrays of n elements or NULL.
            unsafe { (i.api.SetString)(i.c, p(&vr, nv), n, p(&v, nx)) }
        } else {
            let mut v: Vec<*const c_char> = vec![ptr::null(); n];
            // SAFETY: arrays of n elements or NULL.
            unsafe { (i.api.GetString)(i.c, p(&vr, nv), n, pm(&mut v, nx)) }
        };
        // No model has String variables: only n = 0 succeeds.
        let ok = allowed(if set { F::Set } else { F::Get }, self.fsm(k)) && n == 0;
        self.status(
            k,
            got,
            if ok { &[fmi2OK] } else { &[fmi2Error] },
            &format!("fmi2{}String(n = {n}, {null:?})", if set { "Set" } else { "Get" }),
        )
    }

    // ------------------------------------------------ stepping

    /// The parameter that sets the cost of a step and the longest step (FMU-specific: the
    /// plant's RK4 substep, the controller's sample period, 1e7 of them at most per step;
    /// the testbed's internal step, 1e8 of them at most, and a doStep must span a whole
    /// number of them).
    fn work_unit(&mut self, k: usize) -> Result<Option<f64>, TestCaseError> {
        let vr = match self.model(k) {
            Model::Trajectory => return Ok(None),
            Model::Plant => plant::vr::INTEGRATOR_STEP,
            Model::Controller => ctrl::vr::SAMPLE_PERIOD,
            Model::Testbed => testbed::vr::STEP,
        };
        let (s, v) = self.inst(k).get_real(&[vr]);
        self.status(k, s, &[fmi2OK], "fmi2GetReal(step parameter)")?;
        Ok(Some(v[0]))
    }

    /// The testbed's work per internal step, in component substeps: the larger of its
    /// plant's RK4 substeps and its controller's samples per internal step (at least 1).
    fn testbed_inner_work(&mut self, k: usize, step: f64) -> Result<f64, TestCaseError> {
        let m = Model::Testbed;
        let vr = [m.var("plant.integrator_step").vr, m.var("controller.sample_period").vr];
        let (s, v) = self.inst(k).get_real(&vr);
        self.status(k, s, &[fmi2OK], "fmi2GetReal(plant.integrator_step, controller.sample_period)")?;
        Ok((step / v[0]).max(step / v[1]).max(1.0))
    }

    fn do_step(&mut self, k: usize, ts: &TimeSel, hs: &StepSel) -> R {
        let sh = self.slots[k].sh;
        let now = sh.time;
        let tol = TIME_TOLERANCE * now.abs().max(1.0);
        let t = match *ts {
            TimeSel::Now => now,
            TimeSel::Near(x) => now + x * 0.5 * tol,
            TimeSel::Off(big, up) => {
                let d = if big { 0.5 * now.abs().max(1.0) } else { 1e-3 * now.abs().max(1.0) };
                if up {
                    now + d
                } else {
                    now - d
                }
            }
            TimeSel::Special(i) => [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 0.0, -1.0][i as usize % 5],
        };
        let mut h = match *hs {
            StepSel::Normal(i) => STEPS[i as usize % STEPS.len()],
            StepSel::Random(h) => h,
            StepSel::Bad(i) => BAD_STEPS[i as usize % BAD_STEPS.len()],
        };
        let unit = if sh.fsm == Fsm::StepComplete { self.work_unit(k)? } else { None };
        let is_testbed = self.model(k) == Model::Testbed;
        let max_step = unit.map_or(f64::INFINITY, |u| if is_testbed { 1e8 * u } else { 1e7 * u });
        // Keep the run fast: a valid step of more than 2e4 substeps or samples (possible
        // with a tiny substep or sample period set at random) becomes one of 100. The
        // testbed's: at most 2e4 component substeps, in a whole number of internal steps.
        if let Some(u) = unit {
            if h.is_finite() && h > 0.0 && h <= max_step {
                if is_testbed {
                    let inner = self.testbed_inner_work(k, u)?;
                    if (h / u) * inner > 2e4 {
                        h = u * (2e4 / inner).floor().max(1.0);
                    }
                } else if h / u > 2e4 {
                    h = 100.0 * u;
                }
            }
        }
        let end = t + h;
        // The span the model covers: from its own time to t + h.
        let span = (end - now).max(h);
        let valid = t.is_finite()
            && h.is_finite()
            && h > 0.0
            && (t - now).abs() <= tol
            && end.is_finite()
            && sh.stop.is_none_or(|stop| end <= stop + TIME_TOLERANCE * stop.abs().max(1.0))
            && span <= max_step;
        // The testbed's span must be a whole number n >= 1 of its internal steps, to
        // rounding: clearly whole (within 0.5e-9 relative) must be taken, clearly not
        // (beyond 2e-9) refused with a message saying so; in between either.
        let whole = match unit {
            Some(u) if is_testbed && valid => {
                let n = (span / u).round();
                let off = (n * u - span).abs() / u.max(span);
                if n < 1.0 || off > 2e-9 {
                    Some(false)
                } else if off <= 0.5e-9 {
                    Some(true)
                } else {
                    None
                }
            }
            _ => Some(true),
        };
        let call = format!("fmi2DoStep({t:e}, {h:e})");
        let id = self.model(k).id();
        let inst = self.inst(k);
        let got = watched(
            || format!("{}: {call} on {id} with t0 = {:e}", self.what, sh.start),
            || inst.do_step(t, h),
        );
        if is_testbed && allowed(F::DoStep, sh.fsm) && valid {
            let what = match whole {
                Some(false) => "refused: not a whole multiple".to_string(),
                _ => format!("whole multiple: {got:?}"),
            };
            *self.stats.entry(format!("testbed doStep {what}")).or_default() += 1;
        }
        if !allowed(F::DoStep, sh.fsm) || !valid || whole == Some(false) {
            let msgs = self.inst(k).log.all();
            self.status(k, got, &[fmi2Error], &call)?;
            if allowed(F::DoStep, sh.fsm) && valid {
                self.last_error_mentions(&msgs, "whole multiple", &call)?;
            }
            return self.time_is(k, &call);
        }
        if whole.is_none()
            && got == fmi2Error
            && !self.inst(k).log.all().iter().any(|m| m.text.contains("Error state"))
        {
            // At the rounding border the testbed may refuse the span: a clean refusal.
            let msgs = self.inst(k).log.all();
            self.status(k, got, &[fmi2Error], &call)?;
            self.last_error_mentions(&msgs, "whole multiple", &call)?;
            return self.time_is(k, &call);
        }
        // The model's computation may fail (non-finite state or output): the Error state.
        // A step may also complete with a warning.
        let msgs = self.inst(k).log.all();
        self.status(k, got, &[fmi2OK, fmi2Warning, fmi2Error], &call)?;
        if got != fmi2Error {
            self.slots[k].sh.time = end;
            self.time_is(k, &call)
        } else {
            self.set_fsm(k, Fsm::Error);
            self.last_error_mentions(&msgs, "Error state", &call)
        }
    }

    fn run(&mut self, k: usize, n: u8, h: u8) -> R {
        let h = STEPS[h as usize % 3];
        for j in 0..n {
            let m = self.model(k);
            let x = 0.5 * (f64::from(j) * 0.7).sin();
            let (vr, v): (Vec<u32>, Vec<f64>) = match m {
                Model::Trajectory | Model::Testbed => (vec![], vec![]),
                Model::Plant => (vec![plant::vr::CURRENT, plant::vr::EXTERNAL_FORCE], vec![x, 0.1 * x]),
                Model::Controller => (
                    vec![
                        ctrl::vr::POSITION_MEASURED,
                        ctrl::vr::REFERENCE_POSITION,
                        ctrl::vr::REFERENCE_VELOCITY,
                    ],
                    vec![1e-3 * x, 1e-3 * x + 1e-6, 1e-2 * x],
                ),
            };
            let got = self.inst(k).set_real(&vr, &v);
            let ok = allowed(F::Set, self.fsm(k));
            self.status(k, got, if ok { &[fmi2OK] } else { &[fmi2Error] }, "fmi2SetReal(inputs)")?;
            self.do_step(k, &TimeSel::Now, &StepSel::Random(h))?;
            if self.fsm(k) != Fsm::StepComplete {
                break;
            }
        }
        Ok(())
    }

    // ------------------------------------------------ FMU states

    fn held_index(&self, i: u8) -> Option<usize> {
        (!self.held.is_empty()).then(|| i as usize % self.held.len())
    }

    /// A state pointer to pass, and the held state it is (if any).
    fn state_ptr(&self, r: &StateRef) -> (fmi2FMUstate, Option<usize>) {
        match *r {
            StateRef::Held(i) => match self.held_index(i) {
                Some(j) => (self.held[j].ptr, Some(j)),
                None => (ptr::null_mut(), None),
            },
            StateRef::Null => (ptr::null_mut(), None),
            StateRef::Dangling(i) => {
                if self.freed.is_empty() {
                    return (ptr::null_mut(), None);
                }
                let a = self.freed[i as usize % self.freed.len()];
                // The allocator may have given the address to a new state: then it is that one.
                let live = self.held.iter().position(|h| h.ptr as usize == a);
                (a as fmi2FMUstate, live)
            }
            StateRef::Garbage => (GARBAGE.as_ptr() as fmi2FMUstate, None),
        }
    }

    fn get_state(&mut self, k: usize, into: &Dest) -> R {
        assert!(allowed(F::FmuState, self.fsm(k)), "the FMU-state functions are allowed in every state");
        let m = self.model(k);
        let reals = self.reals_bits(k)?;
        let snap = Snap { sh: self.slots[k].sh, reals };
        let i = self.inst(k);
        match *into {
            Dest::NullPtr => {
                // SAFETY: NULL is refused.
                let got = unsafe { (i.api.GetFMUstate)(i.c, ptr::null_mut()) };
                self.status(k, got, &[fmi2Error], "fmi2GetFMUstate(NULL)")
            }
            Dest::New => {
                let mut s: fmi2FMUstate = ptr::null_mut();
                let got = i.get_state(&mut s);
                self.status(k, got, &[fmi2OK], "fmi2GetFMUstate(&NULL)")?;
                if s.is_null() {
                    return Err(fail(format!("{}: fmi2GetFMUstate returned OK and no state", self.what)));
                }
                self.held.push(Held { ptr: s, model: m, snap });
                Ok(())
            }
            Dest::Existing(j) => {
                let Some(j) = self.held_index(j) else { return self.get_state(k, &Dest::New) };
                let mut s = self.held[j].ptr;
                let got = i.get_state(&mut s);
                let same = self.held[j].model == m;
                self.status(
                    k,
                    got,
                    if same { &[fmi2OK] } else { &[fmi2Error] },
                    "fmi2GetFMUstate(&existing)",
                )?;
                if s != self.held[j].ptr {
                    return Err(fail(format!(
                        "{}: fmi2GetFMUstate into an existing state moved it",
                        self.what
                    )));
                }
                if same {
                    self.held[j].snap = snap;
                }
                Ok(())
            }
        }
    }

    fn set_state(&mut self, k: usize, r: &StateRef) -> R {
        let (s, j) = self.state_ptr(r);
        let got = self.inst(k).set_state(s);
        let m = self.model(k);
        let ok = j.is_some_and(|j| self.held[j].model == m);
        self.status(k, got, if ok { &[fmi2OK] } else { &[fmi2Error] }, &format!("fmi2SetFMUstate({r:?})"))?;
        if let (true, Some(j)) = (ok, j) {
            let snap = self.held[j].snap.clone();
            self.slots[k].sh = snap.sh;
            self.time_is(k, "fmi2SetFMUstate")?;
            if let Some(want) = snap.reals {
                if self.reals_bits(k)?.as_ref() != Some(&want) {
                    return Err(fail(format!(
                        "{}: the restored state's Real values differ from the taken ones",
                        self.what
                    )));
                }
            }
        }
        Ok(())
    }

    fn free_state(&mut self, k: usize, r: &StateRef) -> R {
        let (s, j) = self.state_ptr(r);
        let mut v = s;
        let got = self.inst(k).free_state(&mut v);
        let m = self.model(k);
        // fmi2FreeFMUstate(c, &NULL) is a no-op.
        let ok = s.is_null() || j.is_some_and(|j| self.held[j].model == m);
        self.status(k, got, if ok { &[fmi2OK] } else { &[fmi2Error] }, &format!("fmi2FreeFMUstate({r:?})"))?;
        if got == fmi2OK {
            if !v.is_null() {
                return Err(fail(format!("{}: fmi2FreeFMUstate did not set *FMUstate = NULL", self.what)));
            }
            if let Some(j) = j {
                let h = self.held.swap_remove(j);
                self.freed.push(h.ptr as usize);
                if self.freed.len() > 8 {
                    self.freed.remove(0);
                }
            }
        } else if v != s {
            return Err(fail(format!("{}: a refused fmi2FreeFMUstate changed *FMUstate", self.what)));
        }
        Ok(())
    }

    fn free_state_null_arg(&mut self, k: usize) -> R {
        let i = self.inst(k);
        // SAFETY: NULL is refused.
        let got = unsafe { (i.api.FreeFMUstate)(i.c, ptr::null_mut()) };
        self.status(k, got, &[fmi2Error], "fmi2FreeFMUstate(NULL)")
    }

    fn serialize(&mut self, k: usize, r: &StateRef, b: &Buf) -> R {
        let (s, j) = self.state_ptr(r);
        let m = self.model(k);
        let ok = j.is_some_and(|j| self.held[j].model == m);
        let i = self.inst(k);
        let mut n = usize::MAX;
        let got = match b {
            // SAFETY: NULL is refused.
            Buf::SizeNull => unsafe { (i.api.SerializedFMUstateSize)(i.c, s, ptr::null_mut()) },
            // SAFETY: a valid out-pointer.
            _ => unsafe { (i.api.SerializedFMUstateSize)(i.c, s, &mut n) },
        };
        let size_ok = ok && !matches!(b, Buf::SizeNull);
        self.status(
            k,
            got,
            if size_ok { &[fmi2OK] } else { &[fmi2Error] },
            &format!("fmi2SerializedFMUstateSize({r:?})"),
        )?;
        if !size_ok {
            return Ok(());
        }
        let mut buf = vec![0xA5u8; n];
        let i = self.inst(k);
        let got = match b {
            // SAFETY: NULL is refused.
            Buf::Null => unsafe { (i.api.SerializeFMUstate)(i.c, s, ptr::null_mut(), n) },
            // SAFETY: the buffer holds n bytes, n - 1 are announced.
            Buf::Short => unsafe { (i.api.SerializeFMUstate)(i.c, s, buf.as_mut_ptr() as *mut _, n - 1) },
            // SAFETY: the buffer holds n bytes.
            _ => unsafe { (i.api.SerializeFMUstate)(i.c, s, buf.as_mut_ptr() as *mut _, n) },
        };
        let ok = matches!(b, Buf::Exact);
        self.status(
            k,
            got,
            if ok { &[fmi2OK] } else { &[fmi2Error] },
            &format!("fmi2SerializeFMUstate({r:?}, {b:?})"),
        )?;
        if !ok {
            if buf.iter().any(|&x| x != 0xA5) {
                return Err(fail(format!(
                    "{}: a refused fmi2SerializeFMUstate wrote into the buffer",
                    self.what
                )));
            }
            return Ok(());
        }
        let snap = self.held[j.expect("ok implies a held state")].snap.clone();
        self.bytes.push(Bytes { model: m, bytes: buf, snap });
        if self.bytes.len() > 6 {
            self.bytes.remove(0);
        }
        Ok(())
    }

    fn deserialize(&mut self, k: usize, b: u8, mutation: &Mutation, into: &Dest) -> R {
        let m = self.model(k);
        let (mut bytes, from, snap) = match (self.bytes.is_empty(), mutation) {
            (_, Mutation::Random(r)) => (r.clone(), None, None),
            (true, _) => (vec![0u8; 40], None, None),
            (false, _) => {
                let x = &self.bytes[b as usize % self.bytes.len()];
                (x.bytes.clone(), Some(x.model), Some(x.snap.clone()))
            }
        };
        let intact = from.is_some() && matches!(mutation, Mutation::None);
        let n = bytes.len();
        match *mutation {
            Mutation::Truncate(f) => bytes.truncate(((n as f64) * f) as usize % n.max(1)),
            Mutation::Flip(f, bit) => {
                let at = ((n as f64) * f) as usize % n.max(1);
                if n > 0 {
                    bytes[at] ^= 1 << bit;
                }
            }
            Mutation::Append(x) => bytes.push(x),
            Mutation::OtherGuid => {
                // The GUID starts at offset 14; another model's GUID has the same length.
                let other = Model::EVERY.into_iter().find(|&o| Some(o) != from).unwrap_or(Model::Plant);
                let g = other.guid().as_bytes();
                if n >= 14 + g.len() {
                    bytes[14..14 + g.len()].copy_from_slice(g);
                }
            }
            Mutation::Version if n >= 12 => {
                let v = u32::from_le_bytes(bytes[8..12].try_into().unwrap()).wrapping_add(1);
                bytes[8..12].copy_from_slice(&v.to_le_bytes());
            }
            _ => {}
        }
        let null_bytes = matches!(mutation, Mutation::NullBytes);
        let target = match *into {
            Dest::Existing(j) => self.held_index(j),
            _ => None,
        };
        let mut s: fmi2FMUstate = target.map_or(ptr::null_mut(), |j| self.held[j].ptr);
        let out: *mut fmi2FMUstate = if matches!(into, Dest::NullPtr) { ptr::null_mut() } else { &mut s };
        let i = self.inst(k);
        // A non-NULL pointer even for 0 bytes.
        let one = [0u8; 1];
        let src = if null_bytes {
            ptr::null()
        } else if bytes.is_empty() {
            one.as_ptr()
        } else {
            bytes.as_ptr()
        };
        // SAFETY: `src` holds bytes.len() bytes or is NULL; `out` is valid or NULL.
        let got = unsafe { (i.api.DeSerializeFMUstate)(i.c, src as *const _, bytes.len(), out) };
        let ok = intact
            && from == Some(m)
            && !matches!(into, Dest::NullPtr)
            && target.is_none_or(|j| self.held[j].model == m);
        let call = format!("fmi2DeSerializeFMUstate({} bytes, {mutation:?}, {into:?})", bytes.len());
        self.status(k, got, if ok { &[fmi2OK] } else { &[fmi2Error] }, &call)?;
        match (ok, target) {
            (true, Some(j)) => {
                if s != self.held[j].ptr {
                    return Err(fail(format!("{}: {call} moved the existing state", self.what)));
                }
                self.held[j].snap = snap.expect("intact bytes have a snapshot");
            }
            (true, None) => self.held.push(Held { ptr: s, model: m, snap: snap.expect("intact") }),
            (false, _) => {
                if s != target.map_or(ptr::null_mut(), |j| self.held[j].ptr) {
                    return Err(fail(format!("{}: a refused {call} wrote *FMUstate", self.what)));
                }
            }
        }
        Ok(())
    }

    // ------------------------------------------------ the rest

    fn status_call(&mut self, k: usize, f: u8, kind: i32, null: bool) -> R {
        let i = self.inst(k);
        let fsm = self.fsm(k);
        let time = self.slots[k].sh.time;
        let (got, value_ok, name) = match f {
            0 => {
                let mut v = fmi2Pending;
                // SAFETY: a valid out-pointer or NULL.
                let s = unsafe { (i.api.GetStatus)(i.c, kind, if null { ptr::null_mut() } else { &mut v }) };
                (s, true, "fmi2GetStatus")
            }
            1 => {
                let mut v = f64::NAN;
                // SAFETY: a valid out-pointer or NULL.
                let s =
                    unsafe { (i.api.GetRealStatus)(i.c, kind, if null { ptr::null_mut() } else { &mut v }) };
                (s, s != fmi2OK || v.to_bits() == time.to_bits(), "fmi2GetRealStatus")
            }
            2 => {
                let mut v = -5;
                // SAFETY: a valid out-pointer or NULL.
                let s = unsafe {
                    (i.api.GetIntegerStatus)(i.c, kind, if null { ptr::null_mut() } else { &mut v })
                };
                (s, true, "fmi2GetIntegerStatus")
            }
            3 => {
                let mut v = -5;
                // SAFETY: a valid out-pointer or NULL.
                let s = unsafe {
                    (i.api.GetBooleanStatus)(i.c, kind, if null { ptr::null_mut() } else { &mut v })
                };
                (s, s != fmi2OK || v == FMI2_FALSE, "fmi2GetBooleanStatus")
            }
            _ => {
                let mut v: *const c_char = ptr::null();
                // SAFETY: a valid out-pointer or NULL.
                let s = unsafe {
                    (i.api.GetStringStatus)(i.c, kind, if null { ptr::null_mut() } else { &mut v })
                };
                (s, true, "fmi2GetStringStatus")
            }
        };
        // Only fmi2LastSuccessfulTime (Real) and fmi2Terminated (Boolean) exist for a
        // synchronous slave; any other kind cannot be retrieved: fmi2Discard (FMI 2.0, 2.1.3).
        let want = if !allowed(F::Status, fsm) || null {
            fmi2Error
        } else if (f == 1 && kind == FMI2_LAST_SUCCESSFUL_TIME) || (f == 3 && kind == FMI2_TERMINATED) {
            fmi2OK
        } else {
            fmi2Discard
        };
        self.status(k, got, &[want], &format!("{name}({kind}, null = {null})"))?;
        if !value_ok {
            return Err(fail(format!("{}: {name}({kind}) returned a wrong value", self.what)));
        }
        Ok(())
    }

    fn derivative(&mut self, k: usize, f: u8, n: u8, z: u8) -> R {
        let n = n as usize;
        let vr = vec![0u32; n];
        let order = vec![1i32; n];
        let mut v = vec![0.0f64; n];
        let known = vec![1.0f64; n];
        let null = |bit: u8| z & (1 << bit) != 0 && z & 0x80 != 0;
        let i = self.inst(k);
        // SAFETY: arrays of n elements or NULL.
        let got = unsafe {
            match f {
                0 => (i.api.GetDirectionalDerivative)(
                    i.c,
                    p(&vr, null(0)),
                    n,
                    p(&vr, null(1)),
                    n,
                    p(&known, null(2)),
                    pm(&mut v, null(3)),
                ),
                1 => (i.api.SetRealInputDerivatives)(
                    i.c,
                    p(&vr, null(0)),
                    n,
                    p(&order, null(1)),
                    p(&known, null(2)),
                ),
                _ => (i.api.GetRealOutputDerivatives)(
                    i.c,
                    p(&vr, null(0)),
                    n,
                    p(&order, null(1)),
                    pm(&mut v, null(2)),
                ),
            }
        };
        // Not provided by these FMUs: always fmi2Error, for the state or for the capability.
        // The plant provides directional derivatives: an empty call succeeds where allowed,
        // and value reference 0 (the input current) is no unknown.
        let msgs = self.inst(k).log.all();
        let group = [F::DirectionalDerivative, F::InputDerivatives, F::OutputDerivatives][f.min(2) as usize];
        let call = format!("derivative function {group:?} (n = {n}, NULL mask {z:#x})");
        let provided = f == 0 && self.model(k) == Model::Plant;
        if provided && n == 0 && allowed(group, self.fsm(k)) {
            return self.status(k, got, &[fmi2OK], &call);
        }
        self.status(k, got, &[fmi2Error], &call)?;
        let needle = if !allowed(group, self.fsm(k)) {
            "must not be called"
        } else if n > 0 && z & 0x80 != 0 && z & 0x0f != 0 {
            "is NULL|providesDirectionalDerivative|canInterpolateInputs|maxOutputDerivativeOrder"
        } else {
            "providesDirectionalDerivative|canInterpolateInputs|maxOutputDerivativeOrder|not an unknown|cannot compute the initial values"
        };
        self.last_error_mentions(&msgs, needle, &call)
    }

    fn cancel(&mut self, k: usize) -> R {
        let i = self.inst(k);
        // SAFETY: a live instance.
        let got = unsafe { (i.api.CancelStep)(i.c) };
        let msgs = self.inst(k).log.all();
        assert!(!allowed(F::CancelStep, self.fsm(k)));
        self.status(k, got, &[fmi2Error], "fmi2CancelStep")?;
        self.last_error_mentions(&msgs, "must not be called", "fmi2CancelStep")
    }

    fn debug_logging(&mut self, k: usize, on: bool, cats: &[u8], null: bool) -> R {
        const NAMES: [&std::ffi::CStr; 6] =
            [c"logStatusError", c"logStatusWarning", c"logEvents", c"logCalls", c"logAll", c"log%s%n"];
        let mut valid = true;
        let ptrs: Vec<*const c_char> = cats
            .iter()
            .map(|&c| match c as usize % 7 {
                6 => {
                    valid = false;
                    ptr::null()
                }
                j => {
                    valid &= j < 4;
                    NAMES[j].as_ptr()
                }
            })
            .collect();
        let i = self.inst(k);
        // SAFETY: an array of ptrs.len() strings (or NULL ones), or NULL.
        let got = unsafe { (i.api.SetDebugLogging)(i.c, fmi2Boolean::from(on), ptrs.len(), p(&ptrs, null)) };
        let ok = allowed(F::DebugLogging, self.fsm(k)) && valid && (ptrs.is_empty() || !null);
        self.status(
            k,
            got,
            if ok { &[fmi2OK] } else { &[fmi2Error] },
            &format!("fmi2SetDebugLogging({on}, {cats:?}, {null})"),
        )
    }

    fn reinstantiate(&mut self, k: usize, m: u8, logging: bool, bad: Option<u8>) -> R {
        let api = self.inst(k).api;
        let old = self.slots[k].inst.c;
        self.slots[k].inst.c = ptr::null_mut();
        // SAFETY: a live instance; then the same, freed pointer, which must be left alone.
        unsafe {
            (api.FreeInstance)(old);
            (api.FreeInstance)(old);
        }
        let model = model_of(m);
        if let Some(b) = bad {
            let base = Args { logging_on: logging, ..Args::new(model) };
            let args = match b % 6 {
                0 => Args { name: None, ..base },
                1 => Args { name: Some(String::new()), ..base },
                2 => Args { guid: Some("{1AE5E10D-9521-4DE3-80B9-D0EAAA7D5AF1}".into()), ..base },
                3 => Args { guid: None, ..base },
                // Model Exchange is refused by every model but the plant; fmuType 2 by all.
                4 if model != Model::Plant => Args { fmu_type: FMI2_MODEL_EXCHANGE, ..base },
                4 => Args { fmu_type: 2, ..base },
                _ => Args { resources: Some("file://host%s%n/r".into()), ..base },
            };
            self.calls += 1;
            match instantiate_with(api, model, &args) {
                Ok(_) => {
                    return Err(fail(format!(
                        "{}: fmi2Instantiate with {args:?} returned an instance",
                        self.what
                    )))
                }
                Err(msgs) => {
                    if !msgs.iter().any(|m| m.status == fmi2Error as c_int && m.format == "%s") {
                        return Err(fail(format!(
                            "{}: a refused fmi2Instantiate logged no error: {}",
                            self.what,
                            describe(&msgs)
                        )));
                    }
                }
            }
        }
        self.calls += 1;
        self.slots[k] = Slot {
            inst: Inst::with(model, &Args { logging_on: logging, ..Args::new(model) }),
            sh: Shadow::NEW,
        };
        Ok(())
    }

    fn apply(&mut self, k: usize, op: &Op) -> R {
        match op {
            Op::Setup(s) => self.setup(k, s),
            Op::Enter => self.enter(k),
            Op::Exit => self.exit(k),
            Op::Terminate => self.terminate(k),
            Op::Reset => self.reset(k),
            Op::Init(s) => {
                self.setup(k, s)?;
                self.enter(k)?;
                self.exit(k)
            }
            Op::Run(n, h) => self.run(k, *n, *h),
            Op::Get(kind, vrs, n) => self.get(k, kind_of(*kind), vrs, *n),
            Op::Set(kind, items, n) => self.set(k, kind_of(*kind), items, *n),
            Op::Str(set, n, z) => self.strings(k, *set, *n, *z),
            Op::DoStep(t, h) => self.do_step(k, t, h),
            Op::GetState(i) => self.get_state(k, i),
            Op::SetState(r) => self.set_state(k, r),
            Op::FreeState(r) => self.free_state(k, r),
            Op::FreeStateNullArg => self.free_state_null_arg(k),
            Op::Serialize(r, b) => self.serialize(k, r, b),
            Op::Deserialize(b, m, i) => self.deserialize(k, *b, m, i),
            Op::Status(f, kind, n) => self.status_call(k, *f, *kind, *n),
            Op::Derivative(f, n, z) => self.derivative(k, *f, *n, *z),
            Op::Cancel => self.cancel(k),
            Op::DebugLogging(on, c, n) => self.debug_logging(k, *on, c, *n),
            Op::Extreme(x) => {
                let big = |j: u8| Val::Special([3u8, 4, 5, 12][(x >> j) as usize % 4]);
                let items: Vec<(Vr, Val)> = match self.model(k) {
                    Model::Trajectory | Model::Testbed => vec![],
                    Model::Plant => vec![
                        (Vr::Raw(plant::vr::EXTERNAL_FORCE), big(0)),
                        (Vr::Raw(plant::vr::CURRENT), big(2)),
                    ],
                    Model::Controller => vec![
                        (Vr::Raw(ctrl::vr::REFERENCE_POSITION), big(0)),
                        (Vr::Raw(ctrl::vr::POSITION_MEASURED), big(2)),
                    ],
                };
                self.set(k, Kind::Real, &items, Null::None)
            }
            Op::Reinstantiate(m, l, b) => self.reinstantiate(k, *m, *l, *b),
        }
    }

    /// Frees every state still held, each through an instance of its model.
    fn finish(&mut self) -> R {
        while let Some(h) = self.held.pop() {
            let own = self.slots.iter().position(|s| s.inst.model == h.model);
            let tmp;
            let inst = match own {
                Some(k) => &self.slots[k].inst,
                None => {
                    tmp = Inst::new(h.model);
                    &tmp
                }
            };
            let mut s = h.ptr;
            let got = inst.free_state(&mut s);
            if got != fmi2OK || !s.is_null() {
                return Err(fail(format!(
                    "freeing a held state at the end: {got:?}: {}",
                    describe(&inst.log.all())
                )));
            }
        }
        Ok(())
    }
}

/// Never a state: a refused pointer must not be read.
static GARBAGE: [u64; 8] = [0; 8];

type Stats = std::sync::Mutex<std::collections::BTreeMap<String, u64>>;

fn run_case(c: &Case, counter: &AtomicU64, calls: &AtomicU64, stats: &Stats) -> R {
    counter.fetch_add(1, Ordering::Relaxed);
    let mut run = Run::new(c);
    let mut result = Ok(());
    for (j, (second, op)) in c.ops.iter().enumerate() {
        let k = usize::from(*second);
        run.what = format!("op {j} {op:?}");
        result = run.apply(k, op).and_then(|_| {
            run.what = format!("after op {j} {op:?}");
            run.values_are_sane(k)
        });
        if result.is_err() {
            break;
        }
    }
    let end = run.finish();
    calls.fetch_add(run.calls, Ordering::Relaxed);
    if let Ok(mut s) = stats.lock() {
        for (k, v) in std::mem::take(&mut run.stats) {
            *s.entry(k).or_default() += v;
        }
    }
    result.and(end)
}

fn fuzz(cases: u32, seed: u64) -> (u64, u64, Duration, std::collections::BTreeMap<String, u64>) {
    let mut bytes = [0u8; 32];
    bytes[..8].copy_from_slice(&seed.to_le_bytes());
    let config = PtConfig { cases, failure_persistence: None, max_shrink_iters: 4096, ..PtConfig::default() };
    let mut runner = TestRunner::new_with_rng(config, TestRng::from_seed(RngAlgorithm::ChaCha, &bytes));
    let counter = AtomicU64::new(0);
    let calls = AtomicU64::new(0);
    let stats = Stats::default();
    let started = Instant::now();
    let r = runner.run(&case(), |c| run_case(&c, &counter, &calls, &stats));
    let took = started.elapsed();
    if let Err(e) = r {
        panic!("fuzz_calls (seed {seed:#x}) failed: {e}");
    }
    (
        counter.load(Ordering::Relaxed),
        calls.load(Ordering::Relaxed),
        took,
        stats.into_inner().unwrap_or_default(),
    )
}

fn long_run() -> bool {
    std::env::var_os("WAFER_FMU_LONG_FUZZ").is_some_and(|v| v != "0" && !v.is_empty())
}

#[test]
fn random_call_sequences_respect_the_state_machine() {
    let (cases, seed) = if long_run() {
        let cases =
            std::env::var("WAFER_FMU_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(LONG_CASES);
        let seed = std::env::var("WAFER_FMU_FUZZ_SEED")
            .ok()
            .and_then(|v| u64::from_str_radix(v.trim_start_matches("0x"), 16).ok())
            .unwrap_or_else(|| {
                std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() as u64
            });
        (cases, seed)
    } else {
        (SMOKE_CASES, SMOKE_SEED)
    };
    let (n, calls, took, stats) = fuzz(cases, seed);
    println!(
        "fuzz_calls: {n} sequences ({cases} cases), {calls} FMI calls in {:.1} s, seed {seed:#x}",
        took.as_secs_f64()
    );
    let count = |pat: &str| stats.iter().filter(|(k, _)| k.contains(pat)).map(|(_, v)| v).sum::<u64>();
    for (what, pat) in [
        ("OK steps", "fmi2DoStep fmi2OK"),
        ("refused steps", "fmi2DoStep fmi2Error in StepComplete"),
        ("calls in StepComplete", "in StepComplete"),
        ("calls in Terminated", "in Terminated"),
        ("calls in the Error state", "in Error"),
        ("states restored", "fmi2SetFMUstate fmi2OK"),
        ("states deserialized", "fmi2DeSerializeFMUstate fmi2OK"),
        ("deserializations refused", "fmi2DeSerializeFMUstate fmi2Error"),
        ("failed initializations", "fmi2ExitInitializationMode fmi2Error in InitMode"),
        ("testbed steps of a whole number of internal steps", "testbed doStep whole multiple"),
        ("testbed steps refused (not a whole multiple)", "testbed doStep refused: not a whole multiple"),
    ] {
        println!("  {what}: {}", count(pat));
    }
    if std::env::var_os("WAFER_FMU_FUZZ_STATS").is_some() {
        for (k, v) in &stats {
            println!("  {v:>9} {k}");
        }
    }
    assert!(n >= u64::from(cases), "only {n} of {cases} sequences ran");
    // The sequences reach every state and the interesting outcomes.
    for pat in [
        "fmi2DoStep fmi2OK",
        "in Terminated",
        "in Error",
        "fmi2SetFMUstate fmi2OK",
        "fmi2DeSerializeFMUstate fmi2OK",
        "testbed doStep whole multiple: fmi2OK",
        "testbed doStep refused: not a whole multiple",
    ] {
        assert!(count(pat) > 0, "no call matched {pat:?}: the generator does not reach it");
    }
}

/// A step at a large time must return: the plant's RK4 loop must not stall when its substep
/// is below the resolution of the time (1e-4 s substeps at t = 1e13 s, where one ulp is
/// 2e-3 s), and the trajectory, the controller and the testbed must give finite outputs.
#[test]
fn steps_at_large_times_return() {
    for model in Model::EVERY {
        for t0 in [1e9, 1e13, 1e16, 1e300] {
            let i = Inst::new(model);
            i.init(t0, None);
            for _ in 0..3 {
                let t = i.time();
                let s = watched(
                    || format!("{}: fmi2DoStep({t:e}, 1e-2) after a start at {t0:e}", model.id()),
                    || i.do_step(t, 1e-2),
                );
                assert!(s == fmi2OK || s == fmi2Error, "{}: {s:?}", model.id());
                if s == fmi2Error {
                    break;
                }
                let (g, v) = i.get_real(&model.outputs());
                i.ok(g, "outputs");
                assert!(v.iter().all(|x| x.is_finite()), "{} at t = {t:e}: outputs {v:?}", model.id());
            }
        }
    }
}
