//! Random call sequences through the controller's clocked interfaces (FMI 3.0,
//! property-based, proptest): Co-Simulation with Event Mode and Scheduled Execution, the
//! counterpart of `fuzz_calls_fmi3.rs` for `src/fmi2/instance/clocks.rs`.
//!
//! Each case instantiates `WaferStageController` with `eventModeUsed = true` or for
//! Scheduled Execution and makes a random sequence of: initialization, Event Mode and Step
//! Mode, fmi3SetClock (on and off, the clock or another value reference, at the tick and
//! off it), clocked inputs (finite and not), fmi3UpdateDiscreteStates, fmi3DoStep of steps
//! shorter than, equal to and longer than the period (running the ticks not activated), fmi3ActivateModelPartition at the
//! next tick, the one before, the one after, off the grid and at NaN, the clock's interval,
//! fmi3GetClock, FMU states got and set, termination and reset.
//!
//! The test keeps its own model of the two state machines ([`Model`], written from the
//! standard's sections 4.2 and 5.2: the states, the next tick `k T` and whether the clock
//! is active) and checks after every call that the status is the one the standard and the
//! clock give (exact for every call), that every fmi3Error came with an error message and
//! none with fmi3OK, that none reports a caught panic, that a refusal leaves the instance
//! in Terminated, and that the current read after a tick is finite.

mod common3;

use common3::*;
use proptest::prelude::*;
use proptest::test_runner::{Config as PtConfig, RngAlgorithm, TestCaseError, TestRng, TestRunner};
use std::collections::BTreeMap;
use std::ptr;
use std::sync::Mutex;

const CASES: u32 = 5000;
const SEED: u64 = 0x434c_4f43_4b53_3346;
const T: f64 = 1e-3;
/// The controller's tolerance of a tick's instant (`wafer_core::grid::INSTANT_TOLERANCE`
/// periods).
const TOL: f64 = 1e-6 * T;
const STOP: f64 = 0.02;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fsm {
    Instantiated,
    InitMode,
    EventMode,
    StepMode,
    ClockActivation,
    Terminated,
}

#[derive(Debug, Clone, Copy)]
enum Op {
    EnterInit {
        stop: bool,
    },
    ExitInit,
    EnterEventMode,
    SetClock {
        on: bool,
        clock: bool,
    },
    SetInput {
        x: f64,
    },
    Update,
    EnterStepMode,
    DoStep {
        h: u8,
    },
    Activate {
        at: u8,
        clock: bool,
    },
    GetInterval,
    GetClock,
    GetState {
        slot: usize,
    },
    SetState {
        slot: usize,
    },
    Terminate,
    Reset,
    /// The call that moves a well-behaved importer on from the current state.
    Advance {
        x: f64,
    },
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        2 => any::<bool>().prop_map(|stop| Op::EnterInit { stop }),
        2 => Just(Op::ExitInit),
        2 => Just(Op::EnterEventMode),
        4 => (prop::bool::weighted(0.8), prop::bool::weighted(0.9)).prop_map(|(on, clock)| Op::SetClock { on, clock }),
        3 => prop_oneof![8 => -1.0f64..1.0, 1 => Just(f64::NAN), 1 => Just(f64::INFINITY)].prop_map(|x| Op::SetInput { x }),
        3 => Just(Op::Update),
        2 => Just(Op::EnterStepMode),
        4 => (0u8..6).prop_map(|h| Op::DoStep { h }),
        4 => (0u8..6, prop::bool::weighted(0.9)).prop_map(|(at, clock)| Op::Activate { at, clock }),
        1 => Just(Op::GetInterval),
        1 => Just(Op::GetClock),
        1 => (0usize..2).prop_map(|slot| Op::GetState { slot }),
        1 => (0usize..2).prop_map(|slot| Op::SetState { slot }),
        1 => Just(Op::Terminate),
        1 => Just(Op::Reset),
        25 => (-1.0f64..1.0).prop_map(|x| Op::Advance { x }),
    ]
}

/// What the test knows of the instance.
#[derive(Debug, Clone, Copy)]
struct Model {
    fsm: Fsm,
    time: f64,
    /// The next tick's index.
    k: u64,
    active: bool,
    stop: Option<f64>,
}

impl Model {
    fn new() -> Self {
        Model { fsm: Fsm::Instantiated, time: 0.0, k: 0, active: false, stop: None }
    }

    fn tick(&self) -> f64 {
        self.k as f64 * T
    }
}

struct Run {
    i: Inst3,
    scheduled: bool,
    m: Model,
    slots: [Option<(fmi3FMUState, Model)>; 2],
    stats: BTreeMap<String, u64>,
}

fn fail(msg: String) -> TestCaseError {
    TestCaseError::fail(msg)
}

impl Run {
    fn check(&mut self, what: &str, s: fmi3Status, ok_expected: bool) -> Result<bool, TestCaseError> {
        let msgs = self.i.log.take();
        let iface = if self.scheduled { "SE" } else { "CS events" };
        let key = format!("{what} {s:?} in {:?} ({iface})", self.m.fsm);
        *self.stats.entry(key.clone()).or_default() += 1;
        let text = || msgs.iter().map(|m| m.text.clone()).collect::<Vec<_>>().join("\n");
        if msgs.iter().any(|m| m.text.contains("internal error")) {
            return Err(fail(format!("{key}: a caught panic: {}", text())));
        }
        let errors = msgs.iter().filter(|m| m.status == fmi3Error as i32).count();
        let ok = match s {
            fmi3OK | fmi3Warning if errors == 0 => true,
            fmi3Error if errors > 0 => false,
            other => {
                return Err(fail(format!("{key}: status {other:?} with {errors} error messages: {}", text())))
            }
        };
        if ok != ok_expected {
            return Err(fail(format!(
                "{key}: expected {} ({:?}): {}",
                if ok_expected { "OK" } else { "fmi3Error" },
                self.m,
                text()
            )));
        }
        if !ok {
            self.m.fsm = Fsm::Terminated;
        }
        Ok(ok)
    }

    fn apply(&mut self, op: Op) -> Result<(), TestCaseError> {
        let api = api3();
        let c = self.i.c;
        let m = self.m;
        let events = !self.scheduled;
        let sample = fmi3_vr::clock(0);
        let other = self.i.vr("current");
        let on_tick = |t: f64| (t - m.tick()).abs() <= TOL;
        // SAFETY (every call below): valid pointers with the counts announced.
        unsafe {
            match op {
                Op::Advance { x } => {
                    let next = match m.fsm {
                        Fsm::Instantiated => Op::EnterInit { stop: x < 0.0 },
                        Fsm::InitMode => Op::ExitInit,
                        Fsm::EventMode if !m.active && on_tick(m.time) => {
                            Op::SetClock { on: true, clock: true }
                        }
                        Fsm::EventMode if m.active && x < -0.5 => Op::SetInput { x },
                        Fsm::EventMode if m.active => Op::Update,
                        Fsm::EventMode => Op::EnterStepMode,
                        Fsm::StepMode if on_tick(m.time) => Op::EnterEventMode,
                        Fsm::StepMode => Op::DoStep { h: if x < 0.0 { 1 } else { 0 } },
                        Fsm::ClockActivation if x < -0.3 => Op::SetInput { x },
                        Fsm::ClockActivation => Op::Activate { at: 0, clock: true },
                        Fsm::Terminated => Op::Reset,
                    };
                    return self.apply(next);
                }
                Op::EnterInit { stop } => {
                    let s = (api.EnterInitializationMode)(c, 0, 0.0, 0.0, u8::from(stop), STOP);
                    if self.check("fmi3EnterInitializationMode", s, m.fsm == Fsm::Instantiated)? {
                        self.m = Model { fsm: Fsm::InitMode, stop: stop.then_some(STOP), ..Model::new() };
                    }
                }
                Op::ExitInit => {
                    let s = (api.ExitInitializationMode)(c);
                    if self.check("fmi3ExitInitializationMode", s, m.fsm == Fsm::InitMode)? {
                        self.m.fsm = if events { Fsm::EventMode } else { Fsm::ClockActivation };
                    }
                }
                Op::EnterEventMode => {
                    let s = (api.EnterEventMode)(c);
                    if self.check("fmi3EnterEventMode", s, events && m.fsm == Fsm::StepMode)? {
                        self.m.fsm = Fsm::EventMode;
                    }
                }
                Op::SetClock { on, clock } => {
                    let s = (api.SetClock)(
                        c,
                        [if clock { sample } else { other }].as_ptr(),
                        1,
                        [u8::from(on)].as_ptr(),
                    );
                    let ok = events
                        && m.fsm == Fsm::EventMode
                        && clock
                        && if on { !m.active && on_tick(m.time) } else { !m.active };
                    if self.check("fmi3SetClock", s, ok)? && on {
                        self.m.active = true;
                    }
                }
                Op::SetInput { x } => {
                    let s = self.i.set_f64(&[self.i.vr("position_measured")], &[x]);
                    let settable = match m.fsm {
                        Fsm::Instantiated | Fsm::InitMode => true,
                        Fsm::EventMode | Fsm::StepMode => events,
                        Fsm::ClockActivation => !events,
                        Fsm::Terminated => false,
                    };
                    self.check("fmi3SetFloat64", s, settable && x.is_finite())?;
                }
                Op::Update => {
                    let s = self.i.update();
                    if self.check("fmi3UpdateDiscreteStates", s, events && m.fsm == Fsm::EventMode)?
                        && m.active
                    {
                        self.m.active = false;
                        self.m.k += 1;
                        self.current_is_finite()?;
                    }
                }
                Op::EnterStepMode => {
                    let s = (api.EnterStepMode)(c);
                    if self.check("fmi3EnterStepMode", s, events && m.fsm == Fsm::EventMode && !m.active)? {
                        self.m.fsm = Fsm::StepMode;
                    }
                }
                Op::DoStep { h } => {
                    let h = [T, T / 4.0, 2.0 * T, 0.4 * T, -T, f64::NAN][h as usize];
                    let (t, end) = (m.time, m.time + h);
                    let (mut e1, mut e2, mut e3, mut last) = (7u8, 7u8, 7u8, f64::NAN);
                    let s = (api.DoStep)(c, t, h, 1, &mut e1, &mut e2, &mut e3, &mut last);
                    let ok = events
                        && m.fsm == Fsm::StepMode
                        && h.is_finite()
                        && h > 0.0
                        && m.stop.is_none_or(|stop| end <= stop + 1e-9);
                    if self.check("fmi3DoStep", s, ok)? {
                        if (e1, e2, e3, last) != (0, 0, 0, end) {
                            return Err(fail(format!("fmi3DoStep outputs {e1} {e2} {e3} {last}")));
                        }
                        // The ticks in [t, t + h) that were not activated ran in the step.
                        while (self.m.k as f64 * T) < end - TOL {
                            self.m.k += 1;
                        }
                        self.m.time = end;
                    }
                }
                Op::Activate { at, clock } => {
                    let t = match at {
                        0 => m.tick(),
                        1 => m.tick() - T,
                        2 => m.tick() + T,
                        3 => m.tick() + 0.5 * T,
                        4 => m.tick() + 0.1 * TOL,
                        _ => f64::NAN,
                    };
                    let s = self.i.activate(if clock { sample } else { other }, t);
                    let ok = !events
                        && m.fsm == Fsm::ClockActivation
                        && clock
                        && t.is_finite()
                        && m.stop.is_none_or(|stop| t <= stop + 1e-9)
                        && on_tick(t);
                    if self.check("fmi3ActivateModelPartition", s, ok)? {
                        self.m.time = t;
                        self.m.k += 1;
                        self.current_is_finite()?;
                    }
                }
                Op::GetInterval => {
                    let (mut iv, mut q) = ([0.0], [0]);
                    let s =
                        (api.GetIntervalDecimal)(c, [sample].as_ptr(), 1, iv.as_mut_ptr(), q.as_mut_ptr());
                    let ok = matches!(m.fsm, Fsm::InitMode | Fsm::EventMode | Fsm::ClockActivation);
                    if self.check("fmi3GetIntervalDecimal", s, ok)? && (iv[0], q[0]) != (T, 1) {
                        return Err(fail(format!("interval {} qualifier {}", iv[0], q[0])));
                    }
                }
                Op::GetClock => {
                    let mut on = [7u8];
                    let s = (api.GetClock)(c, [sample].as_ptr(), 1, on.as_mut_ptr());
                    if self.check("fmi3GetClock", s, true)? && on[0] != u8::from(m.active) {
                        return Err(fail(format!("fmi3GetClock = {}, but the clock is {}", on[0], m.active)));
                    }
                }
                Op::GetState { slot } => {
                    let mut st: fmi3FMUState = ptr::null_mut();
                    if let Some((old, _)) = self.slots[slot].take() {
                        let mut old = old;
                        (api.FreeFMUState)(c, &mut old);
                    }
                    let s = (api.GetFMUState)(c, &mut st);
                    if self.check("fmi3GetFMUState", s, true)? {
                        self.slots[slot] = Some((st, self.m));
                    }
                }
                Op::SetState { slot } => {
                    if let Some((st, saved)) = self.slots[slot] {
                        let s = (api.SetFMUState)(c, st);
                        if self.check("fmi3SetFMUState", s, true)? {
                            self.m = saved;
                        }
                    }
                }
                Op::Terminate => {
                    let s = (api.Terminate)(c);
                    let ok = matches!(m.fsm, Fsm::EventMode | Fsm::StepMode | Fsm::ClockActivation);
                    if self.check("fmi3Terminate", s, ok)? {
                        self.m.fsm = Fsm::Terminated;
                    }
                }
                Op::Reset => {
                    let s = (api.Reset)(c);
                    if self.check("fmi3Reset", s, true)? {
                        self.m = Model::new();
                    }
                }
            }
        }
        Ok(())
    }

    fn current_is_finite(&mut self) -> Result<(), TestCaseError> {
        let mut u = [f64::NAN];
        let vr = [self.i.vr("current")];
        // SAFETY: one value reference and one value.
        let s = unsafe { (api3().GetFloat64)(self.i.c, vr.as_ptr(), 1, u.as_mut_ptr(), 1) };
        if s != fmi3OK || !u[0].is_finite() {
            return Err(fail(format!("current after a tick: {s:?} {}", u[0])));
        }
        Ok(())
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        for (st, _) in self.slots.iter_mut().filter_map(Option::take) {
            let mut st = st;
            // SAFETY: a live state of the live instance.
            unsafe { (api3().FreeFMUState)(self.i.c, &mut st) };
        }
    }
}

#[test]
fn random_clocked_call_sequences_follow_the_state_machines_and_the_ticks() {
    let meta = ModelMeta::by_identifier("WaferStageController").unwrap();
    let mut seed_bytes = [0u8; 32];
    seed_bytes[..8].copy_from_slice(&SEED.to_le_bytes());
    let mut runner = TestRunner::new_with_rng(
        PtConfig { cases: CASES, failure_persistence: None, ..PtConfig::default() },
        TestRng::from_seed(RngAlgorithm::ChaCha, &seed_bytes),
    );
    let stats = Mutex::new(BTreeMap::<String, u64>::new());
    let strategy = (any::<bool>(), prop::collection::vec(op(), 1..80));
    let result = runner.run(&strategy, |(scheduled, ops)| {
        let mut run = Run {
            i: Inst3::clocked(meta, "fuzz", scheduled),
            scheduled,
            m: Model::new(),
            slots: [None, None],
            stats: BTreeMap::new(),
        };
        for op in ops {
            run.apply(op)?;
        }
        let mut all = stats.lock().unwrap();
        for (k, v) in std::mem::take(&mut run.stats) {
            *all.entry(k).or_default() += v;
        }
        Ok(())
    });
    if let Err(e) = result {
        panic!("seed {SEED:#x}: {e}");
    }
    let stats = stats.into_inner().unwrap();
    let count = |pat: &str| stats.iter().filter(|(k, _)| k.contains(pat)).map(|(_, v)| v).sum::<u64>();
    println!("fuzz_clocks_fmi3: {CASES} sequences, {} calls", count(""));
    // The sequences reach what they are for, both ways.
    for (what, min) in [
        ("fmi3UpdateDiscreteStates fmi3OK in EventMode (CS events)", 1000),
        ("fmi3ActivateModelPartition fmi3OK in ClockActivation (SE)", 2000),
        ("fmi3ActivateModelPartition fmi3Error in ClockActivation (SE)", 300),
        ("fmi3SetClock fmi3Error in EventMode (CS events)", 150),
        ("fmi3DoStep fmi3OK in StepMode (CS events)", 300),
        ("fmi3DoStep fmi3Error in StepMode (CS events)", 10),
        ("fmi3SetFloat64 fmi3OK in StepMode (CS events)", 30),
        ("fmi3SetFMUState fmi3OK", 300),
    ] {
        assert!(count(what) >= min, "{what}: {} < {min}\n{stats:#?}", count(what));
    }
}
