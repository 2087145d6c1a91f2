//! The misuse matrix, part 2 (part 1 is `c_api_misuse.rs`): every function of the interface
//! in every state, generated from the standard's state table (FMI 2.0, section 4.2.4,
//! written down here independently of the framework's masks), for all three models; the
//! functions allowed in every state (fmi2Reset, the FMU-state functions) in every state;
//! and the double frees and dangling FMU-state pointers a careless host passes.
//!
//! A call the standard forbids in a state must return fmi2Error with a message saying so
//! and leave the instance usable in that state. Every instance of this file is named
//! `%s%n%x` so that every message also checks that a '%' in logged text never reaches the
//! host's printf-style logger as a format.

mod common;

use common::*;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::ptr;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum St {
    Instantiated,
    InitMode,
    StepComplete,
    Terminated,
    Error,
}

const STATES: [St; 5] = [St::Instantiated, St::InitMode, St::StepComplete, St::Terminated, St::Error];
const NAME: &str = "%s%n%x";
const STOP: f64 = 10.0;

fn states_of(m: Model) -> Vec<St> {
    // The trajectory's step never fails: it has no Error state.
    STATES.into_iter().filter(|&s| !(m == Model::Trajectory && s == St::Error)).collect()
}

/// A fresh instance (logging on, the controller with `algorithm`) brought into `st`; the
/// log is cleared.
fn in_state(model: Model, algorithm: i32, st: St) -> Inst {
    let i = Inst::with(model, &Args { name: Some(NAME.into()), logging_on: true, ..Args::new(model) })
        .with_algorithm(algorithm);
    if st == St::Error && model == Model::Plant {
        // A light stage: a huge force gives a non-finite state at once.
        i.ok(i.set_real(&[plant::vr::MASS], &[1e-3]), "mass = 1e-3");
    }
    match st {
        St::Instantiated => {}
        St::InitMode => {
            i.ok(i.setup(0.0, Some(STOP)), "setup");
            i.ok(i.enter(), "enter");
        }
        _ => {
            i.init(0.0, Some(STOP));
            for _ in 0..3 {
                i.step(H);
            }
            if st == St::Terminated {
                i.ok(i.terminate(), "terminate");
            }
            if st == St::Error {
                let s = match model {
                    Model::Plant => {
                        i.ok(i.set_real(&[plant::vr::EXTERNAL_FORCE], &[1e308]), "force");
                        i.do_step(i.time(), H)
                    }
                    _ => {
                        i.ok(
                            i.set_real(
                                &[ctrl::vr::REFERENCE_POSITION, ctrl::vr::POSITION_MEASURED],
                                &[1e308, -1e308],
                            ),
                            "inputs",
                        );
                        i.do_step(i.time(), H)
                    }
                };
                i.refused(s, fmi2Error, "Error state", "the failing step");
            }
        }
    }
    i.log.clear();
    i
}

/// The instance works on from `st`: what the standard allows next, up to a step.
fn still_usable(i: &Inst, st: St) {
    match st {
        St::Instantiated => {
            i.init(0.0, Some(STOP));
            i.step(H);
        }
        St::InitMode => {
            i.exit_ok("exit");
            i.step(H);
        }
        St::StepComplete => i.step(H),
        St::Terminated | St::Error => {
            let (s, v) = i.get_real(&i.model.outputs());
            i.ok(s, "fmi2GetReal");
            assert!(v.iter().all(|x| x.is_finite()), "outputs {v:?}");
            i.ok(i.reset(), "reset");
            i.reapply();
            i.init(0.0, None);
            i.step(H);
        }
    }
}

/// The functions of the interface that take an instance, each with arguments that are
/// valid apart from the state, and the states where the standard allows it.
type Call = fn(&Inst) -> fmi2Status;

fn functions() -> Vec<(&'static str, &'static [St], Call)> {
    use St::*;
    const ANY: &[St] = &[Instantiated, InitMode, StepComplete, Terminated, Error];
    const GET: &[St] = &[InitMode, StepComplete, Terminated, Error];
    const SET: &[St] = &[Instantiated, InitMode, StepComplete];
    const STATUS: &[St] = &[StepComplete, Terminated];
    vec![
        ("fmi2SetupExperiment", &[Instantiated], |i| i.setup(0.0, Some(STOP))),
        ("fmi2EnterInitializationMode", &[Instantiated], |i| i.enter()),
        ("fmi2ExitInitializationMode", &[InitMode], |i| i.exit()),
        ("fmi2Terminate", &[StepComplete], |i| i.terminate()),
        ("fmi2DoStep", &[StepComplete], |i| {
            let t =
                if matches!(i.real_status(FMI2_LAST_SUCCESSFUL_TIME), (fmi2OK, _)) { i.time() } else { 0.0 };
            i.log.clear();
            i.do_step(t, H)
        }),
        ("fmi2GetReal", GET, |i| i.get_real(&[0]).0),
        ("fmi2GetInteger", GET, |i| i.get_integer(&[]).0),
        ("fmi2GetBoolean", GET, |i| i.get_boolean(&[]).0),
        ("fmi2GetString", GET, |i| unsafe { (i.api.GetString)(i.c, ptr::null(), 0, ptr::null_mut()) }),
        ("fmi2SetReal", SET, |i| {
            let vr = match i.model {
                Model::Plant => plant::vr::CURRENT,
                Model::Controller => ctrl::vr::POSITION_MEASURED,
                Model::Trajectory | Model::Testbed => return i.set_real(&[], &[]),
            };
            i.set_real(&[vr], &[1e-4])
        }),
        ("fmi2SetInteger", SET, |i| i.set_integer(&[], &[])),
        ("fmi2SetBoolean", SET, |i| i.set_boolean(&[], &[])),
        ("fmi2SetString", SET, |i| unsafe { (i.api.SetString)(i.c, ptr::null(), 0, ptr::null()) }),
        ("fmi2SetDebugLogging", ANY, |i| unsafe {
            (i.api.SetDebugLogging)(i.c, FMI2_TRUE, 1, [c"logEvents".as_ptr()].as_ptr())
        }),
        ("fmi2GetStatus", STATUS, |i| {
            // fmi2Discard where allowed: no asynchronous step exists.
            let mut v = fmi2OK;
            let s = unsafe { (i.api.GetStatus)(i.c, FMI2_DO_STEP_STATUS, &mut v) };
            if s == fmi2Discard {
                fmi2OK
            } else {
                s
            }
        }),
        ("fmi2GetRealStatus", STATUS, |i| i.real_status(FMI2_LAST_SUCCESSFUL_TIME).0),
        ("fmi2GetIntegerStatus", STATUS, |i| {
            let mut v = 0;
            let s = unsafe { (i.api.GetIntegerStatus)(i.c, FMI2_LAST_SUCCESSFUL_TIME, &mut v) };
            if s == fmi2Discard {
                fmi2OK
            } else {
                s
            }
        }),
        ("fmi2GetBooleanStatus", STATUS, |i| {
            let mut v = 7;
            unsafe { (i.api.GetBooleanStatus)(i.c, FMI2_TERMINATED, &mut v) }
        }),
        ("fmi2GetStringStatus", STATUS, |i| {
            let mut v = ptr::null();
            let s = unsafe { (i.api.GetStringStatus)(i.c, FMI2_PENDING_STATUS, &mut v) };
            if s == fmi2Discard {
                fmi2OK
            } else {
                s
            }
        }),
        ("fmi2GetDirectionalDerivative", GET, |i| unsafe {
            (i.api.GetDirectionalDerivative)(
                i.c,
                ptr::null(),
                0,
                ptr::null(),
                0,
                ptr::null(),
                ptr::null_mut(),
            )
        }),
        ("fmi2SetRealInputDerivatives", SET, |i| unsafe {
            (i.api.SetRealInputDerivatives)(i.c, ptr::null(), 0, ptr::null(), ptr::null())
        }),
        ("fmi2GetRealOutputDerivatives", &[StepComplete, Terminated, Error], |i| unsafe {
            (i.api.GetRealOutputDerivatives)(i.c, ptr::null(), 0, ptr::null(), ptr::null_mut())
        }),
        // Only while an asynchronous step is in progress, which a synchronous slave never has.
        ("fmi2CancelStep", &[], |i| unsafe { (i.api.CancelStep)(i.c) }),
    ]
}

/// The derivative functions are refused even where allowed: the FMU declares it does not
/// provide them (the plant provides directional derivatives: an empty call succeeds).
fn unsupported(model: Model, name: &str) -> Option<&'static str> {
    match name {
        "fmi2GetDirectionalDerivative" if model == Model::Plant => None,
        "fmi2GetDirectionalDerivative" => Some("providesDirectionalDerivative"),
        "fmi2SetRealInputDerivatives" => Some("canInterpolateInputs"),
        "fmi2GetRealOutputDerivatives" => Some("maxOutputDerivativeOrder"),
        _ => None,
    }
}

/// The state the instance is in after an allowed call.
fn after(name: &str, st: St) -> St {
    match name {
        "fmi2EnterInitializationMode" => St::InitMode,
        "fmi2ExitInitializationMode" => St::StepComplete,
        "fmi2Terminate" => St::Terminated,
        _ => st,
    }
}

struct Case {
    name: String,
    model: Model,
    st: St,
    run: Box<dyn Fn(&Inst) -> St>,
}

fn case(name: String, model: Model, st: St, run: impl Fn(&Inst) -> St + 'static) -> Case {
    Case { name, model, st, run: Box::new(run) }
}

fn state_table_cases(cases: &mut Vec<Case>) {
    for m in Model::ALL {
        for st in states_of(m) {
            for (name, allowed, call) in functions() {
                let what = format!("{} {name} in {st:?}", m.id());
                if !allowed.contains(&st) {
                    cases.push(case(what.clone(), m, st, move |i| {
                        i.expect(fmi2Error, "must not be called in state", &what, call);
                        st
                    }));
                } else if let Some(needle) = unsupported(m, name) {
                    cases.push(case(what.clone(), m, st, move |i| {
                        i.expect(fmi2Error, needle, &what, call);
                        st
                    }));
                } else if name == "fmi2ExitInitializationMode" {
                    // fmi2Warning where the model warns about its parameters (ANN_FSA with
                    // the paper's gains).
                    cases.push(case(what.clone(), m, st, move |i| {
                        i.expect_done(&what, call);
                        after(name, st)
                    }));
                } else {
                    cases.push(case(what.clone(), m, st, move |i| {
                        i.expect(fmi2OK, "", &what, call);
                        after(name, st)
                    }));
                }
            }
        }
    }
}

fn any_state_cases(cases: &mut Vec<Case>) {
    for m in Model::ALL {
        for st in states_of(m) {
            let id = m.id();
            cases.push(case(format!("{id} fmi2Reset in {st:?}"), m, st, move |i| {
                i.expect(fmi2OK, "", "fmi2Reset", |i| i.reset());
                i.reapply();
                St::Instantiated
            }));
            cases.push(case(format!("{id} fmi2Reset twice in {st:?}"), m, st, move |i| {
                i.expect(fmi2OK, "", "fmi2Reset", |i| i.reset());
                i.expect(fmi2OK, "", "fmi2Reset again", |i| i.reset());
                i.reapply();
                St::Instantiated
            }));
            cases.push(case(
                format!("{id} get, serialize, deserialize, set FMU state in {st:?}"),
                m,
                st,
                move |i| {
                    let mut s: fmi2FMUstate = ptr::null_mut();
                    i.expect(fmi2OK, "", "fmi2GetFMUstate", |i| i.get_state(&mut s));
                    let bytes = i.serialize(s);
                    let mut d: fmi2FMUstate = ptr::null_mut();
                    i.expect(fmi2OK, "", "fmi2DeSerializeFMUstate", |i| i.deserialize(&bytes, &mut d));
                    i.expect(fmi2OK, "", "fmi2SetFMUstate", |i| i.set_state(d));
                    i.expect(fmi2OK, "", "fmi2FreeFMUstate", |i| i.free_state(&mut s));
                    i.expect(fmi2OK, "", "fmi2FreeFMUstate", |i| i.free_state(&mut d));
                    st
                },
            ));
        }
    }
}

/// Pointers a host keeps after freeing them.
fn dangling_cases(cases: &mut Vec<Case>) {
    let live = "not a live state";
    for m in Model::ALL {
        let id = m.id();
        let st = St::StepComplete;
        // A state freed through one copy of its pointer, then used through another.
        let freed = |i: &Inst| {
            let mut s: fmi2FMUstate = ptr::null_mut();
            i.ok(i.get_state(&mut s), "get");
            let copy = s;
            i.ok(i.free_state(&mut s), "free");
            i.log.clear();
            copy
        };
        cases.push(case(format!("{id} fmi2FreeFMUstate of a freed state (double free)"), m, st, move |i| {
            let mut c = freed(i);
            let d = c;
            i.expect(fmi2Error, live, "second fmi2FreeFMUstate", |i| i.free_state(&mut c));
            assert_eq!(c, d, "a refused free changed the pointer");
            st
        }));
        cases.push(case(format!("{id} fmi2SetFMUstate of a freed state"), m, st, move |i| {
            let c = freed(i);
            i.expect(fmi2Error, live, "fmi2SetFMUstate", |i| i.set_state(c));
            st
        }));
        cases.push(case(format!("{id} fmi2SerializedFMUstateSize of a freed state"), m, st, move |i| {
            let c = freed(i);
            i.expect(fmi2Error, live, "fmi2SerializedFMUstateSize", |i| i.state_size(c).0);
            st
        }));
        cases.push(case(format!("{id} fmi2SerializeFMUstate of a freed state"), m, st, move |i| {
            let c = freed(i);
            let mut buf = vec![0u8; 1 << 16];
            i.expect(fmi2Error, live, "fmi2SerializeFMUstate", |i| unsafe {
                (i.api.SerializeFMUstate)(i.c, c, buf.as_mut_ptr() as *mut _, buf.len())
            });
            st
        }));
        cases.push(case(format!("{id} fmi2GetFMUstate into a freed state"), m, st, move |i| {
            let mut c = freed(i);
            let d = c;
            i.expect(fmi2Error, live, "fmi2GetFMUstate(&freed)", |i| i.get_state(&mut c));
            assert_eq!(c, d);
            st
        }));
        cases.push(case(format!("{id} fmi2DeSerializeFMUstate into a freed state"), m, st, move |i| {
            let mut s: fmi2FMUstate = ptr::null_mut();
            i.ok(i.get_state(&mut s), "get");
            let bytes = i.serialize(s);
            let mut c = freed(i);
            i.expect(fmi2Error, live, "fmi2DeSerializeFMUstate(&freed)", |i| i.deserialize(&bytes, &mut c));
            i.ok(i.free_state(&mut s), "free");
            st
        }));
        cases.push(case(
            format!("{id} fmi2SetFMUstate of a pointer that was never a state"),
            m,
            st,
            move |i| {
                let fake = [0x5746_4d55_5354_4154u64; 8];
                i.expect(fmi2Error, live, "fmi2SetFMUstate(fake)", |i| {
                    i.set_state(fake.as_ptr() as fmi2FMUstate)
                });
                st
            },
        ));
        // fmi2FreeInstance twice: the second call must not touch the freed instance (and
        // must not free whatever took its place): examples/leak_check.rs makes the same
        // calls under valgrind, which would report a read of freed memory.
        cases.push(case(format!("{id} fmi2FreeInstance twice"), m, st, move |i| {
            let other = Inst::new(m).with_algorithm(i.algorithm);
            other.init(0.0, None);
            let mut x = Inst::with(m, &Args::new(m));
            let c = x.c;
            x.c = ptr::null_mut(); // freed below, not by Drop
                                   // SAFETY: a live instance, then the same freed pointer.
            unsafe {
                (i.api.FreeInstance)(c);
                (i.api.FreeInstance)(c);
            }
            other.step(H);
            st
        }));
    }
}

#[test]
fn misuse_by_state() {
    let mut cases = Vec::new();
    state_table_cases(&mut cases);
    let table = cases.len();
    let forbidden: usize = Model::ALL
        .into_iter()
        .map(|m| {
            states_of(m)
                .iter()
                .map(|st| functions().iter().filter(|(_, a, _)| !a.contains(st)).count())
                .sum::<usize>()
        })
        .sum();
    any_state_cases(&mut cases);
    let any = cases.len() - table;
    dangling_cases(&mut cases);
    let dangling = cases.len() - table - any;
    // The controller's cases once per algorithm (each has its own initialization, state
    // and failing step).
    let runs: Vec<(&Case, i32)> =
        cases.iter().flat_map(|c| variants(&[c.model]).into_iter().map(move |(_, a)| (c, a))).collect();
    let mut failures = Vec::new();
    for &(c, alg) in &runs {
        let r = catch_unwind(AssertUnwindSafe(|| {
            let i = in_state(c.model, alg, c.st);
            let ends = (c.run)(&i);
            for m in i.log.all() {
                assert_eq!(m.instance, NAME, "the logger got the instance name {:?}", m.instance);
            }
            still_usable(&i, ends);
        }));
        if let Err(p) = r {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            failures.push(format!("{} [{}]: {msg}", c.name, variant_id(c.model, alg)));
        }
    }
    println!(
        "{} misuse-by-state cases: {table} (function, state) pairs of the state table ({forbidden} forbidden by the standard), \
         {any} allowed-in-every-state calls, {dangling} freed or fake pointers; {} runs (the controller's \
         for each algorithm), {} failed",
        cases.len(),
        runs.len(),
        failures.len()
    );
    assert_eq!(
        functions().len(),
        23,
        "23 functions besides fmi2Reset, fmi2FreeInstance and the six FMU-state ones"
    );
    assert!(
        failures.is_empty(),
        "{} of {} runs failed:\n  {}",
        failures.len(),
        runs.len(),
        failures.join("\n  ")
    );
}
