//! Random call sequences through the exported FMI 3.0 functions (property-based,
//! proptest), Co-Simulation and Model Exchange: the FMI 3.0 counterpart of `fuzz_calls.rs`.
//!
//! Each case instantiates a random model for Co-Simulation or (the plant) Model Exchange
//! from the cdylib opened with `dlopen` and makes a random sequence of calls with random
//! arguments: the life cycle (initialization with good and bad times and tolerances,
//! termination, reset, re-instantiation, also for Model Exchange of a model without
//! states), Event Mode, the discrete-state update, Continuous-Time Mode, integrator steps,
//! time and continuous states (NaN, infinite, huge and ordinary values, wrong counts, NULL
//! arrays), derivatives, nominals, event indicators, doStep on and off the instance's
//! time, Float64 access by known, unknown and mistyped value references, FMU states got,
//! set and freed.
//!
//! The test keeps its own model of FMI 3.0's state machine ([`allowed`], written from the
//! standard's chapters 3 and 4 and the Reference FMUs, not from the framework's masks) and
//! checks after every call:
//!
//! * the status is the one the standard gives for the call in that state with those
//!   arguments (fmi3Error for a call not allowed in the state or of the other interface;
//!   exact outcomes where the arguments decide it, a stated choice where the model's
//!   computation does), and a call that returned fmi3Error leaves the instance in
//!   Terminated (section 2.3.1);
//! * every fmi3Error came with an error message, no fmi3OK with one, and none reports a
//!   caught panic ("internal error");
//! * the continuous states read back are the ones set (bit for bit), the derivative of the
//!   position is the velocity, the time read back is the one set or stepped to, a restored
//!   FMU state gives back its states and time, and every Float64 read is finite.
//!
//! A watchdog (`tests/watchdog`) aborts the process with the offending call when a call
//! does not return within 60 s. The normal suite runs `SMOKE_CASES` sequences with a fixed
//! seed; `WAFER_FMU_LONG_FUZZ=1` runs `LONG_CASES` (or `WAFER_FMU_FUZZ_CASES`) with a seed
//! from `WAFER_FMU_FUZZ_SEED` or the clock, printed.

mod common3;
mod watchdog;

use common3::*;
use proptest::prelude::*;
use proptest::test_runner::{Config as PtConfig, RngAlgorithm, TestCaseError, TestRng, TestRunner};
use std::collections::BTreeMap;
use std::ffi::{c_void, CString};
use std::ptr;
use std::sync::Mutex;
use watchdog::watched;

const SMOKE_CASES: u32 = 5000;
const LONG_CASES: u32 = 50_000;
const SMOKE_SEED: u64 = 0x5746_4d55_3346_555a;

const MODELS: [&str; 4] = ["ScanTrajectory", "WaferStagePlant", "WaferStageController", "WaferStageTestbed"];

// ---------------------------------------------------------------- the standard's table

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fsm {
    Instantiated,
    InitMode,
    StepMode,
    EventMode,
    ContinuousTimeMode,
    Terminated,
}

#[derive(Debug, Clone, Copy)]
enum F {
    EnterInit,
    ExitInit,
    EnterEventMode,
    UpdateDiscrete,
    EnterContinuousTimeMode,
    CompletedIntegratorStep,
    SetTime,
    SetStates,
    GetStates,
    NumberOf,
    DoStep,
    EnterStepMode,
    Terminate,
}

/// Whether FMI 3.0 allows `f` in state `s` for an instance of the interface `me` (Model
/// Exchange) or Co-Simulation without Event Mode.
fn allowed(f: F, me: bool, s: Fsm) -> bool {
    use Fsm::*;
    match f {
        F::EnterInit => s == Instantiated,
        F::ExitInit => s == InitMode,
        // Co-Simulation: hasEventMode="false", so never.
        F::EnterEventMode => me && s == ContinuousTimeMode,
        F::UpdateDiscrete | F::EnterContinuousTimeMode => me && s == EventMode,
        F::CompletedIntegratorStep | F::SetStates => me && s == ContinuousTimeMode,
        F::SetTime => me && matches!(s, EventMode | ContinuousTimeMode),
        F::GetStates => me && matches!(s, InitMode | EventMode | ContinuousTimeMode | Terminated),
        F::NumberOf => me,
        F::DoStep => !me && s == StepMode,
        F::EnterStepMode => false,
        F::Terminate => matches!(s, StepMode | EventMode | ContinuousTimeMode),
    }
}

// ---------------------------------------------------------------- generated calls

#[derive(Debug, Clone, Copy)]
enum Val {
    Small(f64),
    Huge,
    Nan,
    Inf,
}

impl Val {
    fn get(self) -> f64 {
        match self {
            Val::Small(x) => x,
            Val::Huge => 1e300,
            Val::Nan => f64::NAN,
            Val::Inf => f64::NEG_INFINITY,
        }
    }
}

fn val() -> impl Strategy<Value = Val> {
    prop_oneof![
        6 => (-1.0f64..1.0).prop_map(Val::Small),
        1 => Just(Val::Huge),
        1 => Just(Val::Nan),
        1 => Just(Val::Inf),
    ]
}

/// A value reference: `time`, the k-th Float64 variable, an unknown one or one of another
/// type.
#[derive(Debug, Clone, Copy)]
enum Vr {
    Time,
    Float(usize),
    Unknown(u32),
    OtherType,
}

fn vr() -> impl Strategy<Value = Vr> {
    prop_oneof![
        1 => Just(Vr::Time),
        6 => (0usize..64).prop_map(Vr::Float),
        1 => prop::sample::select(vec![1u32, 999, 1999, 4000, u32::MAX]).prop_map(Vr::Unknown),
        1 => Just(Vr::OtherType),
    ]
}

#[derive(Debug, Clone)]
enum Op {
    EnterInit {
        tolerance: u8,
        start: u8,
        stop: u8,
    },
    ExitInit,
    EnterEventMode,
    UpdateDiscrete {
        null: u8,
    },
    EnterContinuousTimeMode,
    Completed {
        null: u8,
    },
    SetTime {
        dt: Val,
    },
    SetStates {
        n: usize,
        null: bool,
        x: [Val; 2],
    },
    GetStates {
        which: u8,
        n: usize,
        null: bool,
    },
    GetEventIndicators {
        n: usize,
        null: bool,
    },
    NumberOf {
        which: bool,
        null: bool,
    },
    DoStep {
        off: bool,
        h: u8,
        null: u8,
    },
    EnterStepMode,
    GetFloat64 {
        vr: Vr,
        null: bool,
    },
    SetFloat64 {
        vr: Vr,
        x: Val,
    },
    GetState {
        slot: usize,
    },
    SetState {
        slot: usize,
    },
    FreeState {
        slot: usize,
    },
    Terminate,
    Reset,
    Reinstantiate {
        model: usize,
        me: bool,
    },
    /// The call that moves a well-behaved host on from the current state (so that the
    /// sequences reach the later states despite the misuse around them).
    Advance {
        x: [f64; 2],
    },
}

fn op() -> impl Strategy<Value = Op> {
    let n = prop_oneof![8 => Just(2usize), 1 => Just(0usize), 1 => Just(1usize), 1 => Just(3usize)];
    prop_oneof![
        3 => (0u8..4, 0u8..5, 0u8..4).prop_map(|(tolerance, start, stop)| Op::EnterInit { tolerance, start, stop }),
        3 => Just(Op::ExitInit),
        3 => Just(Op::EnterEventMode),
        3 => (0u8..10).prop_map(|null| Op::UpdateDiscrete { null }),
        3 => Just(Op::EnterContinuousTimeMode),
        2 => (0u8..5).prop_map(|null| Op::Completed { null }),
        4 => val().prop_map(|dt| Op::SetTime { dt }),
        5 => (n.clone(), prop::bool::weighted(0.1), [val(), val()]).prop_map(|(n, null, x)| Op::SetStates { n, null, x }),
        4 => (0u8..3, n.clone(), prop::bool::weighted(0.1)).prop_map(|(which, n, null)| Op::GetStates { which, n, null }),
        1 => (prop_oneof![Just(0usize), Just(1usize)], any::<bool>()).prop_map(|(n, null)| Op::GetEventIndicators { n, null }),
        1 => (any::<bool>(), prop::bool::weighted(0.2)).prop_map(|(which, null)| Op::NumberOf { which, null }),
        4 => (prop::bool::weighted(0.1), 0u8..8, 0u8..12).prop_map(|(off, h, null)| Op::DoStep { off, h, null }),
        1 => Just(Op::EnterStepMode),
        3 => (vr(), prop::bool::weighted(0.1)).prop_map(|(vr, null)| Op::GetFloat64 { vr, null }),
        2 => (vr(), val()).prop_map(|(vr, x)| Op::SetFloat64 { vr, x }),
        2 => (0usize..2).prop_map(|slot| Op::GetState { slot }),
        2 => (0usize..2).prop_map(|slot| Op::SetState { slot }),
        1 => (0usize..2).prop_map(|slot| Op::FreeState { slot }),
        2 => Just(Op::Terminate),
        2 => Just(Op::Reset),
        1 => (model_index(), prop::bool::weighted(0.7)).prop_map(|(model, me)| Op::Reinstantiate { model, me }),
        30 => [-1e-2f64..1e-2, -1.0f64..1.0].prop_map(|x| Op::Advance { x }),
    ]
}

/// A model, the plant (the one with Model Exchange) half of the time.
fn model_index() -> impl Strategy<Value = usize> {
    prop_oneof![1 => Just(1usize), 1 => 0usize..4]
}

#[derive(Debug, Clone)]
struct Case {
    model: usize,
    me: bool,
    ops: Vec<Op>,
}

fn case() -> impl Strategy<Value = Case> {
    (model_index(), prop::bool::weighted(0.6), prop::collection::vec(op(), 1..60))
        .prop_map(|(model, me, ops)| Case { model, me, ops })
}

// ---------------------------------------------------------------- the run

/// What an FMU state slot holds: the state it was taken in, its time and states.
#[derive(Debug, Clone, Copy)]
struct Slot {
    st: fmi3FMUState,
    fsm: Fsm,
    time: Option<f64>,
    x: Option<[f64; 2]>,
}

struct Run {
    c: fmi3Instance,
    log: Box<Log3>,
    meta: &'static ModelMeta,
    me: bool,
    fsm: Fsm,
    /// The instance's time, when the test knows it exactly.
    time: Option<f64>,
    /// The continuous states, when the test knows them exactly.
    x: Option<[f64; 2]>,
    slots: [Option<Slot>; 2],
    stats: BTreeMap<String, u64>,
}

fn fail(msg: String) -> TestCaseError {
    TestCaseError::fail(msg)
}

fn instantiate(meta: &'static ModelMeta, me: bool, log: &Log3) -> fmi3Instance {
    let api = api3();
    let name = CString::new("fuzz3").unwrap();
    let token = CString::new(meta.guid).unwrap();
    let env = log as *const Log3 as *mut c_void;
    // SAFETY: valid strings; the log outlives the instance.
    unsafe {
        if me {
            (api.InstantiateModelExchange)(
                name.as_ptr(),
                token.as_ptr(),
                ptr::null(),
                0,
                1,
                env,
                Some(collect_log3),
            )
        } else {
            (api.InstantiateCoSimulation)(
                name.as_ptr(),
                token.as_ptr(),
                ptr::null(),
                0,
                1,
                0,
                0,
                ptr::null(),
                0,
                env,
                Some(collect_log3),
                None,
            )
        }
    }
}

fn model(i: usize) -> &'static ModelMeta {
    ModelMeta::by_identifier(MODELS[i % MODELS.len()]).unwrap()
}

/// The FMI 3.0 value reference of a generated `Vr` for `meta`, and whether it names a
/// Float64 variable (or time).
fn resolve(meta: &ModelMeta, v: Vr) -> (u32, bool) {
    let floats: Vec<u32> =
        meta.variables.iter().filter(|v| v.fmi3_type() == "Float64").map(|v| v.fmi3_vr()).collect();
    match v {
        Vr::Time => (fmi3_vr::TIME, true),
        Vr::Float(k) => (floats[k % floats.len()], true),
        Vr::Unknown(r) => (r, false),
        Vr::OtherType => match meta.variables.iter().find(|v| v.fmi3_type() != "Float64") {
            Some(v) => (v.fmi3_vr(), false),
            None => (u32::MAX - 1, false),
        },
    }
}

impl Run {
    fn new(meta: &'static ModelMeta, me: bool) -> Result<Run, TestCaseError> {
        let mut r = Run {
            c: ptr::null_mut(),
            log: Box::<Log3>::default(),
            meta,
            me: false,
            fsm: Fsm::Instantiated,
            time: Some(0.0),
            x: None,
            slots: [None, None],
            stats: BTreeMap::new(),
        };
        r.create(meta, me)?;
        Ok(r)
    }

    /// (Re)creates the instance; Model Exchange of a model without states must be refused
    /// with a message, and then the model is instantiated for Co-Simulation.
    fn create(&mut self, meta: &'static ModelMeta, me: bool) -> Result<(), TestCaseError> {
        self.log.take();
        let mut c = instantiate(meta, me, &self.log);
        let mut me = me;
        if me && meta.states.is_empty() {
            if !c.is_null() {
                return Err(fail(format!(
                    "fmi3InstantiateModelExchange of {} returned an instance",
                    meta.model_identifier
                )));
            }
            if !self.log.text().contains("has no continuous states") {
                return Err(fail(format!(
                    "no message for ME of {}: {}",
                    meta.model_identifier,
                    self.log.text()
                )));
            }
            self.count("ME instantiation of a model without states refused");
            self.log.take();
            me = false;
            c = instantiate(meta, false, &self.log);
        }
        if c.is_null() {
            return Err(fail(format!(
                "instantiation of {} failed: {}",
                meta.model_identifier,
                self.log.text()
            )));
        }
        self.c = c;
        self.meta = meta;
        self.me = me;
        self.fsm = Fsm::Instantiated;
        self.time = Some(0.0);
        self.x = None;
        self.log.take();
        Ok(())
    }

    fn free(&mut self) {
        let api = api3();
        for s in self.slots.iter_mut() {
            if let Some(slot) = s.take() {
                let mut st = slot.st;
                // SAFETY: a live state of this live instance.
                unsafe { (api.FreeFMUState)(self.c, &mut st) };
            }
        }
        // SAFETY: a live instance, freed once.
        unsafe { (api.FreeInstance)(self.c) };
        self.c = ptr::null_mut();
    }

    fn count(&mut self, what: &str) {
        *self.stats.entry(what.to_string()).or_default() += 1;
    }

    /// Checks the status against the expectation (`Some(ok)`: OK when `ok`, else Error;
    /// `None`: either), the messages against the status, and applies FMI 3.0's rule that
    /// an error leaves the instance in Terminated. Returns whether the call succeeded.
    fn check(&mut self, what: &str, s: fmi3Status, expect: Option<bool>) -> Result<bool, TestCaseError> {
        let msgs = self.log.take();
        let iface = if self.me { "ME" } else { "CS" };
        let key = format!("{what} {s:?} in {:?} ({iface})", self.fsm);
        *self.stats.entry(key.clone()).or_default() += 1;
        let text = || msgs.iter().map(|m| m.text.clone()).collect::<Vec<_>>().join("\n");
        if msgs.iter().any(|m| m.text.contains("internal error")) {
            return Err(fail(format!("{key}: a caught panic: {}", text())));
        }
        let errors = msgs.iter().filter(|m| m.status == fmi3Error as i32).count();
        let ok = match s {
            fmi3OK | fmi3Warning => {
                if errors > 0 {
                    return Err(fail(format!("{key} logged an error: {}", text())));
                }
                true
            }
            fmi3Error => {
                if errors == 0 {
                    return Err(fail(format!("{key} without an error message")));
                }
                false
            }
            other => return Err(fail(format!("{key}: unexpected status {other:?}: {}", text()))),
        };
        if let Some(want) = expect {
            if want != ok {
                return Err(fail(format!(
                    "{key}: expected {}: {}",
                    if want { "OK" } else { "fmi3Error" },
                    text()
                )));
            }
        }
        if !ok {
            self.fsm = Fsm::Terminated;
        }
        Ok(ok)
    }

    fn apply(&mut self, op: &Op) -> Result<(), TestCaseError> {
        let api = api3();
        let c = self.c;
        let me = self.me;
        let s0 = self.fsm;
        let has_states = me && !self.meta.states.is_empty();
        // SAFETY (for every call below): the arguments are valid pointers with the announced
        // counts, or NULL where the case asks for it.
        unsafe {
            match *op {
                Op::Advance { x } => {
                    let next = match s0 {
                        Fsm::Instantiated => Op::EnterInit { tolerance: 0, start: 0, stop: 0 },
                        Fsm::InitMode => Op::ExitInit,
                        Fsm::EventMode if x[0] < 0.0 => Op::UpdateDiscrete { null: 9 },
                        Fsm::EventMode => Op::EnterContinuousTimeMode,
                        Fsm::ContinuousTimeMode if x[1] < -0.5 => Op::EnterEventMode,
                        Fsm::ContinuousTimeMode if x[1] < -0.25 => Op::Completed { null: 0 },
                        Fsm::ContinuousTimeMode if x[1] < 0.0 => Op::SetTime { dt: Val::Small(x[1]) },
                        Fsm::ContinuousTimeMode => {
                            Op::SetStates { n: 2, null: false, x: [Val::Small(x[0] * 1e2), Val::Small(x[1])] }
                        }
                        Fsm::StepMode => Op::DoStep { off: false, h: 0, null: 0 },
                        Fsm::Terminated => Op::Reset,
                    };
                    return self.apply(&next);
                }
                Op::EnterInit { tolerance, start, stop } => {
                    let t0 = [0.0, 1.5, -2.0, 1e3, f64::NAN][start as usize];
                    let (tol_def, tol) =
                        [(0u8, 0.0), (1, 1e-6), (1, -1.0), (1, f64::NAN)][tolerance as usize];
                    let (stop_def, t1) =
                        [(0u8, 0.0), (1, t0 + 10.0), (1, t0 - 1.0), (1, t0 + 10.0)][stop as usize];
                    let good = t0.is_finite() && (tol_def == 0 || tol > 0.0) && (stop_def == 0 || t1 >= t0);
                    let s = (api.EnterInitializationMode)(c, tol_def, tol, t0, stop_def, t1);
                    let allowed = allowed(F::EnterInit, me, s0);
                    if self.check("fmi3EnterInitializationMode", s, Some(allowed && good))? {
                        self.fsm = Fsm::InitMode;
                        self.time = Some(t0);
                        self.x = None;
                    }
                }
                Op::ExitInit => {
                    let s =
                        watched(|| "fmi3ExitInitializationMode".into(), || (api.ExitInitializationMode)(c));
                    // Random parameters may make the initialization fail.
                    let e = if allowed(F::ExitInit, me, s0) { None } else { Some(false) };
                    if self.check("fmi3ExitInitializationMode", s, e)? {
                        self.fsm = if me { Fsm::EventMode } else { Fsm::StepMode };
                    }
                }
                Op::EnterEventMode => {
                    let s = (api.EnterEventMode)(c);
                    if self.check("fmi3EnterEventMode", s, Some(allowed(F::EnterEventMode, me, s0)))? {
                        self.fsm = Fsm::EventMode;
                    }
                }
                Op::UpdateDiscrete { null } => {
                    let mut b = [7u8; 5];
                    let mut t = f64::NAN;
                    let bp = b.as_mut_ptr();
                    let mut p: [*mut u8; 5] = [bp, bp.add(1), bp.add(2), bp.add(3), bp.add(4)];
                    let mut tp: *mut f64 = &mut t;
                    match null {
                        0..=4 => p[null as usize] = ptr::null_mut(),
                        5 => tp = ptr::null_mut(),
                        _ => {}
                    }
                    let s = (api.UpdateDiscreteStates)(c, p[0], p[1], p[2], p[3], p[4], tp);
                    let e = allowed(F::UpdateDiscrete, me, s0) && null > 5;
                    if self.check("fmi3UpdateDiscreteStates", s, Some(e))? {
                        if b[..4] != [0, 0, 0, 0] || b[4] > 1 {
                            return Err(fail(format!("fmi3UpdateDiscreteStates flags {b:?}")));
                        }
                        // The sensor's next sample; none only where the sensor period is
                        // below the resolution of the time.
                        if let Some(now) = self.time {
                            if b[4] == 1 && !(t > now && t.is_finite()) {
                                return Err(fail(format!("next time event {t} is not after the time {now}")));
                            }
                            if b[4] == 0 && now.abs() < 1e9 {
                                return Err(fail(format!("no next time event at t = {now}")));
                            }
                        }
                    }
                }
                Op::EnterContinuousTimeMode => {
                    let s = (api.EnterContinuousTimeMode)(c);
                    let e = allowed(F::EnterContinuousTimeMode, me, s0);
                    if self.check("fmi3EnterContinuousTimeMode", s, Some(e))? {
                        self.fsm = Fsm::ContinuousTimeMode;
                    }
                }
                Op::Completed { null } => {
                    let (mut a, mut b) = (7u8, 7u8);
                    let pa: *mut u8 = if null == 1 { ptr::null_mut() } else { &mut a };
                    let pb: *mut u8 = if null == 2 { ptr::null_mut() } else { &mut b };
                    let s = (api.CompletedIntegratorStep)(c, 1, pa, pb);
                    let e = allowed(F::CompletedIntegratorStep, me, s0) && null != 1 && null != 2;
                    if self.check("fmi3CompletedIntegratorStep", s, Some(e))? && (a, b) != (0, 0) {
                        return Err(fail(format!("fmi3CompletedIntegratorStep flags {a} {b}")));
                    }
                }
                Op::SetTime { dt } => {
                    let t = self.time.unwrap_or(0.0) + dt.get().abs() * 1e-3;
                    let t = if matches!(dt, Val::Nan | Val::Inf) { dt.get() } else { t };
                    let s = (api.SetTime)(c, t);
                    // A huge time may make an output overflow: either outcome.
                    let e = if !allowed(F::SetTime, me, s0) || !t.is_finite() {
                        Some(false)
                    } else if matches!(dt, Val::Huge) {
                        None
                    } else {
                        Some(true)
                    };
                    if self.check("fmi3SetTime", s, e)? {
                        self.time = Some(t);
                    }
                }
                Op::SetStates { n, null, x } => {
                    let v = [x[0].get() * 1e-2, x[1].get()];
                    let buf = [v[0], v[1], 0.0];
                    let pv = if null { ptr::null() } else { buf.as_ptr() };
                    let s = (api.SetContinuousStates)(c, pv, n);
                    let finite = v.iter().all(|x| x.is_finite());
                    let huge = matches!(x[0], Val::Huge) || matches!(x[1], Val::Huge);
                    let e = if !allowed(F::SetStates, me, s0) || null || n != 2 || !finite || !has_states {
                        Some(false)
                    } else if huge {
                        None
                    } else {
                        Some(true)
                    };
                    if self.check("fmi3SetContinuousStates", s, e)? {
                        self.x = Some(v);
                    }
                }
                Op::GetStates { which, n, null } => {
                    let mut out = [f64::NAN; 3];
                    let po = if null { ptr::null_mut() } else { out.as_mut_ptr() };
                    let (s, name) = match which {
                        0 => ((api.GetContinuousStates)(c, po, n), "fmi3GetContinuousStates"),
                        1 => (
                            (api.GetContinuousStateDerivatives)(c, po, n),
                            "fmi3GetContinuousStateDerivatives",
                        ),
                        _ => (
                            (api.GetNominalsOfContinuousStates)(c, po, n),
                            "fmi3GetNominalsOfContinuousStates",
                        ),
                    };
                    let good = allowed(F::GetStates, me, s0) && !null && n == 2 && has_states;
                    // In Initialization Mode the initial values are computed on demand,
                    // which random parameters may make fail; derivatives of huge states may
                    // overflow.
                    // Terminated may follow a refusal in Instantiated, before any model.
                    let e = if !good {
                        Some(false)
                    } else if matches!(s0, Fsm::InitMode | Fsm::Terminated) || which == 1 {
                        None
                    } else {
                        Some(true)
                    };
                    if self.check(name, s, e)? {
                        let got = [out[0], out[1]];
                        if !got.iter().all(|v| v.is_finite()) || !out[2].is_nan() {
                            return Err(fail(format!("{name} wrote {out:?}")));
                        }
                        match which {
                            0 => {
                                if let Some(x) = self.x {
                                    if got.map(f64::to_bits) != x.map(f64::to_bits) {
                                        return Err(fail(format!(
                                            "{name}: {got:?}, but the states set were {x:?}"
                                        )));
                                    }
                                }
                                self.x = Some(got);
                            }
                            1 => {
                                if let Some(x) = self.x {
                                    if got[0].to_bits() != x[1].to_bits() {
                                        return Err(fail(format!(
                                            "der(position) = {} but velocity = {}",
                                            got[0], x[1]
                                        )));
                                    }
                                }
                            }
                            _ => {
                                if !got.iter().all(|&v| v > 0.0) {
                                    return Err(fail(format!("nominals {got:?}")));
                                }
                            }
                        }
                    }
                }
                Op::GetEventIndicators { n, null } => {
                    let mut out = [f64::NAN; 2];
                    let po = if null { ptr::null_mut() } else { out.as_mut_ptr() };
                    let s = (api.GetEventIndicators)(c, po, n);
                    let e = allowed(F::GetStates, me, s0) && n == 0 && has_states;
                    self.check("fmi3GetEventIndicators", s, Some(e))?;
                }
                Op::NumberOf { which, null } => {
                    let mut n = 99usize;
                    let pn: *mut usize = if null { ptr::null_mut() } else { &mut n };
                    let (s, name, want) = if which {
                        ((api.GetNumberOfContinuousStates)(c, pn), "fmi3GetNumberOfContinuousStates", 2)
                    } else {
                        ((api.GetNumberOfEventIndicators)(c, pn), "fmi3GetNumberOfEventIndicators", 0)
                    };
                    if self.check(name, s, Some(allowed(F::NumberOf, me, s0) && !null && has_states))?
                        && n != want
                    {
                        return Err(fail(format!("{name} = {n}; expected {want}")));
                    }
                }
                Op::DoStep { off, h, null } => {
                    let now = self.time.unwrap_or(0.0);
                    let t = if off { now + 0.5 } else { now };
                    let hh = [1e-3, 2.5e-4, 1e-2, 0.05, 0.0, -1e-3, f64::NAN, f64::INFINITY][h as usize];
                    let (mut e1, mut e2, mut e3, mut last) = (7u8, 7u8, 7u8, f64::NAN);
                    let p1: *mut u8 = if null == 1 { ptr::null_mut() } else { &mut e1 };
                    let p2: *mut u8 = if null == 2 { ptr::null_mut() } else { &mut e2 };
                    let p3: *mut u8 = if null == 3 { ptr::null_mut() } else { &mut e3 };
                    let pl: *mut f64 = if null == 4 { ptr::null_mut() } else { &mut last };
                    let s = watched(
                        || format!("fmi3DoStep({t}, {hh}) of {}", self.meta.model_identifier),
                        || (api.DoStep)(c, t, hh, 1, p1, p2, p3, pl),
                    );
                    let good = allowed(F::DoStep, me, s0)
                        && !(1..=4).contains(&null)
                        && hh.is_finite()
                        && hh > 0.0
                        && !off
                        && self.time.is_some();
                    // A step may fail in the model (random parameters, the stop time, the
                    // testbed's whole number of internal steps).
                    let e = if good { None } else { Some(false) };
                    if self.check("fmi3DoStep", s, e)? {
                        if (e1, e2, e3) != (0, 0, 0) || last != t + hh {
                            return Err(fail(format!("fmi3DoStep outputs {e1} {e2} {e3} {last}")));
                        }
                        self.time = Some(t + hh);
                    }
                }
                Op::EnterStepMode => {
                    let s = (api.EnterStepMode)(c);
                    self.check("fmi3EnterStepMode", s, Some(allowed(F::EnterStepMode, me, s0)))?;
                }
                Op::GetFloat64 { vr, null } => {
                    let (r, float) = resolve(self.meta, vr);
                    let mut out = [f64::NAN];
                    let po = if null { ptr::null_mut() } else { out.as_mut_ptr() };
                    let s = (api.GetFloat64)(c, [r].as_ptr(), 1, po, 1);
                    let e = if null || !float {
                        Some(false)
                    } else if s0 == Fsm::InitMode {
                        None
                    } else {
                        Some(true)
                    };
                    if self.check("fmi3GetFloat64", s, e)? {
                        if !out[0].is_finite() {
                            return Err(fail(format!("fmi3GetFloat64({r}) = {}", out[0])));
                        }
                        if r == fmi3_vr::TIME {
                            if let Some(t) = self.time {
                                if out[0].to_bits() != t.to_bits() {
                                    return Err(fail(format!("time = {}, expected {t}", out[0])));
                                }
                            }
                        }
                    }
                }
                Op::SetFloat64 { vr, x } => {
                    let (r, float) = resolve(self.meta, vr);
                    let v = x.get();
                    let s = (api.SetFloat64)(c, [r].as_ptr(), 1, [v].as_ptr(), 1);
                    // Whether a known variable is settable in the state, and the value in
                    // its range, is the instance's to decide.
                    let e = if !float || !v.is_finite() || r == fmi3_vr::TIME { Some(false) } else { None };
                    if self.check("fmi3SetFloat64", s, e)? {
                        // An input or parameter may change the computed values.
                        if s0 == Fsm::InitMode {
                            self.x = None;
                        }
                    }
                }
                Op::GetState { slot } => {
                    if let Some(old) = self.slots[slot].take() {
                        let mut st = old.st;
                        let s = (api.FreeFMUState)(c, &mut st);
                        self.check("fmi3FreeFMUState", s, Some(true))?;
                    }
                    let mut st: fmi3FMUState = ptr::null_mut();
                    let s = (api.GetFMUState)(c, &mut st);
                    if self.check("fmi3GetFMUState", s, Some(true))? {
                        self.slots[slot] = Some(Slot { st, fsm: self.fsm, time: self.time, x: self.x });
                    }
                }
                Op::SetState { slot } => {
                    let Some(sl) = self.slots[slot] else { return Ok(()) };
                    let s = (api.SetFMUState)(c, sl.st);
                    if self.check("fmi3SetFMUState", s, Some(true))? {
                        self.fsm = sl.fsm;
                        self.time = sl.time;
                        self.x = sl.x;
                    }
                }
                Op::FreeState { slot } => {
                    let Some(sl) = self.slots[slot].take() else { return Ok(()) };
                    let mut st = sl.st;
                    let s = (api.FreeFMUState)(c, &mut st);
                    self.check("fmi3FreeFMUState", s, Some(true))?;
                    if !st.is_null() {
                        return Err(fail("fmi3FreeFMUState left the pointer set".into()));
                    }
                }
                Op::Terminate => {
                    let s = (api.Terminate)(c);
                    if self.check("fmi3Terminate", s, Some(allowed(F::Terminate, me, s0)))? {
                        self.fsm = Fsm::Terminated;
                    }
                }
                Op::Reset => {
                    let s = (api.Reset)(c);
                    if self.check("fmi3Reset", s, Some(true))? {
                        self.fsm = Fsm::Instantiated;
                        self.time = Some(0.0);
                        self.x = None;
                    }
                }
                Op::Reinstantiate { model: m, me } => {
                    self.free();
                    self.create(model(m), me)?;
                }
            }
        }
        Ok(())
    }
}

fn run_case(c: &Case, stats: &Mutex<BTreeMap<String, u64>>) -> Result<(), TestCaseError> {
    let mut r = Run::new(model(c.model), c.me)?;
    let mut result = Ok(());
    for (k, op) in c.ops.iter().enumerate() {
        if let Err(e) = r.apply(op) {
            result = Err(fail(format!("call {k} ({op:?}): {e}")));
            break;
        }
    }
    r.free();
    let mut s = stats.lock().unwrap();
    for (k, v) in std::mem::take(&mut r.stats) {
        *s.entry(k).or_default() += v;
    }
    result
}

#[test]
fn random_fmi3_call_sequences_respect_the_state_machine() {
    let long = std::env::var_os("WAFER_FMU_LONG_FUZZ").is_some();
    let (cases, seed) = if long {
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
    let mut seed_bytes = [0u8; 32];
    seed_bytes[..8].copy_from_slice(&seed.to_le_bytes());
    let mut runner = TestRunner::new_with_rng(
        PtConfig { cases, failure_persistence: None, ..PtConfig::default() },
        TestRng::from_seed(RngAlgorithm::ChaCha, &seed_bytes),
    );
    let stats = Mutex::new(BTreeMap::new());
    let t = std::time::Instant::now();
    if let Err(e) = runner.run(&case(), |c| run_case(&c, &stats)) {
        panic!("seed {seed:#x}: {e}");
    }
    let stats = stats.into_inner().unwrap();
    let count = |pat: &str| stats.iter().filter(|(k, _)| k.contains(pat)).map(|(_, v)| v).sum::<u64>();
    println!(
        "fuzz_calls_fmi3: {cases} sequences, {} calls in {:.1} s, seed {seed:#x}",
        count(" "),
        t.elapsed().as_secs_f64()
    );
    if std::env::var_os("WAFER_FMU_FUZZ_STATS").is_some() {
        for (k, v) in &stats {
            println!("  {v:>9} {k}");
        }
    }
    // The sequences reach every state of both interfaces and the interesting outcomes.
    for pat in [
        "fmi3DoStep fmi3OK in StepMode (CS)",
        "fmi3SetContinuousStates fmi3OK in ContinuousTimeMode (ME)",
        "fmi3GetContinuousStateDerivatives fmi3OK in ContinuousTimeMode (ME)",
        "fmi3UpdateDiscreteStates fmi3OK in EventMode (ME)",
        "fmi3EnterEventMode fmi3OK in ContinuousTimeMode (ME)",
        "fmi3CompletedIntegratorStep fmi3OK",
        "fmi3SetTime fmi3OK",
        "fmi3SetContinuousStates fmi3Error in ContinuousTimeMode (ME)",
        "fmi3SetTime fmi3Error in StepMode (CS)",
        "fmi3DoStep fmi3Error in EventMode (ME)",
        "in Terminated (ME)",
        "fmi3SetFMUState fmi3OK in Terminated",
        "ME instantiation of a model without states refused",
    ] {
        assert!(count(pat) > 0, "no call matched {pat:?}: the generator does not reach it");
    }
}
