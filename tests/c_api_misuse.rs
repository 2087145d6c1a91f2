//! Misuse of the C API: NULL pointers, unknown value references, calls in forbidden
//! states, values the variables do not take, bad step sizes, and the recovery functions.
//! Every refusal must return the exact status, log a message naming the problem, and
//! leave the instance usable (the following valid calls return fmi2OK).

mod common;

use common::*;
use std::os::raw::c_int;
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

const STOP: f64 = 10.0;
/// The time after the three steps of `in_state(.., StepComplete)`.
const T3: f64 = ((0.0 + H) + H) + H;

/// Drives a plant or controller instance in StepComplete into the Error state with a
/// doStep whose model computation fails (non-finite state or output).
fn force_error(i: &Inst) {
    let s = match i.model {
        Model::Plant => {
            i.ok(i.set_real(&[plant::vr::EXTERNAL_FORCE], &[1e308]), "external_force = 1e308");
            i.do_step(i.time(), H)
        }
        Model::Controller => {
            i.ok(
                i.set_real(&[ctrl::vr::REFERENCE_POSITION, ctrl::vr::POSITION_MEASURED], &[1e308, -1e308]),
                "inputs 1e308, -1e308",
            );
            i.do_step(i.time(), H)
        }
        Model::Trajectory | Model::Testbed => panic!("{} has no failing step", i.model.id()),
    };
    i.refused(s, fmi2Error, "Error state", "the step that fails");
}

/// A fresh instance (logging on, the controller with `algorithm`) brought into `st`; the
/// log is cleared.
fn in_state(model: Model, algorithm: i32, st: St) -> Inst {
    let i = Inst::logging(model).with_algorithm(algorithm);
    if st == St::Error && model == Model::Plant {
        // A light stage: a huge force gives a non-finite acceleration at once.
        i.ok(i.set_real(&[plant::vr::MASS], &[1e-3]), "mass = 1e-3");
    }
    match st {
        St::Instantiated => {}
        St::InitMode => {
            i.ok(i.setup(0.0, Some(STOP)), "setup");
            i.ok(i.enter(), "enter");
        }
        St::StepComplete | St::Terminated | St::Error => {
            i.init(0.0, Some(STOP));
            for _ in 0..3 {
                i.step(H);
            }
            assert_eq!(i.time(), T3);
            if st == St::Terminated {
                i.ok(i.terminate(), "terminate");
            }
            if st == St::Error {
                force_error(&i);
            }
        }
    }
    i.log.clear();
    i
}

/// The instance in `st` still works: it finishes a normal run from there.
fn still_usable(i: &Inst, st: St) {
    let finish = |i: &Inst| {
        i.init(0.0, Some(STOP));
        i.step(H);
        i.ok(i.terminate(), "terminate");
    };
    match st {
        St::Instantiated => finish(i),
        St::InitMode => {
            i.exit_ok("exit after the refusal");
            i.step(H);
            i.ok(i.terminate(), "terminate");
        }
        St::StepComplete => {
            i.step(H);
            i.ok(i.terminate(), "terminate");
        }
        St::Terminated | St::Error => {
            let (s, _) = i.get_real(&i.model.outputs());
            i.ok(s, "fmi2GetReal after the refusal");
            i.ok(i.reset(), "reset");
            i.reapply();
            finish(i);
        }
    }
}

type Call = Box<dyn Fn(&Inst) -> fmi2Status>;
type After = Box<dyn Fn(&Inst)>;

struct Case {
    name: String,
    model: Model,
    st: St,
    want: fmi2Status,
    /// Text the logged message must contain (unused for fmi2OK).
    needle: &'static str,
    call: Call,
    /// Extra checks right after the call (values unchanged, ...).
    after: Option<After>,
    /// The state the instance is in after `call` and `after` (default: `st`).
    ends_in: Option<St>,
}

fn case(
    name: impl Into<String>,
    model: Model,
    st: St,
    want: fmi2Status,
    needle: &'static str,
    call: impl Fn(&Inst) -> fmi2Status + 'static,
) -> Case {
    Case { name: name.into(), model, st, want, needle, call: Box::new(call), after: None, ends_in: None }
}

impl Case {
    fn then(mut self, f: impl Fn(&Inst) + 'static) -> Case {
        self.after = Some(Box::new(f));
        self
    }

    fn ends_in(mut self, st: St) -> Case {
        self.ends_in = Some(st);
        self
    }
}

/// Real value check used by `then`.
fn real_is(vr: u32, want: f64) -> impl Fn(&Inst) {
    move |i: &Inst| {
        let got = i.real(vr);
        assert_eq!(got.to_bits(), want.to_bits(), "vr {vr}: {got} after the call, expected {want}");
    }
}

fn null_pointer_cases(cases: &mut Vec<Case>) {
    for m in Model::ALL {
        let st = St::StepComplete;
        let id = m.id();
        // n = 1 and one array NULL: fmi2Error naming the array.
        cases.push(case(format!("{id} GetReal vr NULL"), m, st, fmi2Error, "vr[]", |i| {
            let mut v = [0.0];
            unsafe { (i.api.GetReal)(i.c, ptr::null(), 1, v.as_mut_ptr()) }
        }));
        cases.push(case(format!("{id} GetReal value NULL"), m, st, fmi2Error, "value[]", |i| unsafe {
            (i.api.GetReal)(i.c, [0u32].as_ptr(), 1, ptr::null_mut())
        }));
        cases.push(case(format!("{id} GetInteger vr NULL"), m, st, fmi2Error, "vr[]", |i| {
            let mut v = [0];
            unsafe { (i.api.GetInteger)(i.c, ptr::null(), 1, v.as_mut_ptr()) }
        }));
        cases.push(case(format!("{id} GetInteger value NULL"), m, st, fmi2Error, "value[]", |i| unsafe {
            (i.api.GetInteger)(i.c, [0u32].as_ptr(), 1, ptr::null_mut())
        }));
        cases.push(case(format!("{id} GetBoolean vr NULL"), m, st, fmi2Error, "vr[]", |i| {
            let mut v = [0];
            unsafe { (i.api.GetBoolean)(i.c, ptr::null(), 1, v.as_mut_ptr()) }
        }));
        cases.push(case(format!("{id} GetBoolean value NULL"), m, st, fmi2Error, "value[]", |i| unsafe {
            (i.api.GetBoolean)(i.c, [0u32].as_ptr(), 1, ptr::null_mut())
        }));
        cases.push(case(format!("{id} GetString vr NULL"), m, st, fmi2Error, "vr[]", |i| {
            let mut v = [ptr::null()];
            unsafe { (i.api.GetString)(i.c, ptr::null(), 1, v.as_mut_ptr()) }
        }));
        cases.push(case(format!("{id} GetString value NULL"), m, st, fmi2Error, "value[]", |i| unsafe {
            (i.api.GetString)(i.c, [0u32].as_ptr(), 1, ptr::null_mut())
        }));
        cases.push(case(format!("{id} SetReal vr NULL"), m, st, fmi2Error, "vr[]", |i| unsafe {
            (i.api.SetReal)(i.c, ptr::null(), 1, [0.0].as_ptr())
        }));
        cases.push(case(format!("{id} SetReal value NULL"), m, st, fmi2Error, "value[]", |i| unsafe {
            (i.api.SetReal)(i.c, [0u32].as_ptr(), 1, ptr::null())
        }));
        cases.push(case(format!("{id} SetInteger vr NULL"), m, st, fmi2Error, "vr[]", |i| unsafe {
            (i.api.SetInteger)(i.c, ptr::null(), 1, [1].as_ptr())
        }));
        cases.push(case(format!("{id} SetInteger value NULL"), m, st, fmi2Error, "value[]", |i| unsafe {
            (i.api.SetInteger)(i.c, [0u32].as_ptr(), 1, ptr::null())
        }));
        cases.push(case(format!("{id} SetBoolean vr NULL"), m, st, fmi2Error, "vr[]", |i| unsafe {
            (i.api.SetBoolean)(i.c, ptr::null(), 1, [0].as_ptr())
        }));
        cases.push(case(format!("{id} SetBoolean value NULL"), m, st, fmi2Error, "value[]", |i| unsafe {
            (i.api.SetBoolean)(i.c, [0u32].as_ptr(), 1, ptr::null())
        }));
        cases.push(case(format!("{id} SetString vr NULL"), m, st, fmi2Error, "vr[]", |i| unsafe {
            (i.api.SetString)(i.c, ptr::null(), 1, [c"x".as_ptr()].as_ptr())
        }));
        cases.push(case(format!("{id} SetString value NULL"), m, st, fmi2Error, "value[]", |i| unsafe {
            (i.api.SetString)(i.c, [0u32].as_ptr(), 1, ptr::null())
        }));

        // nvr = 0 with NULL arrays: a valid call that does nothing.
        cases.push(case(format!("{id} GetReal nvr 0 NULL"), m, st, fmi2OK, "", |i| unsafe {
            (i.api.GetReal)(i.c, ptr::null(), 0, ptr::null_mut())
        }));
        cases.push(case(format!("{id} GetInteger nvr 0 NULL"), m, st, fmi2OK, "", |i| unsafe {
            (i.api.GetInteger)(i.c, ptr::null(), 0, ptr::null_mut())
        }));
        cases.push(case(format!("{id} GetBoolean nvr 0 NULL"), m, st, fmi2OK, "", |i| unsafe {
            (i.api.GetBoolean)(i.c, ptr::null(), 0, ptr::null_mut())
        }));
        cases.push(case(format!("{id} GetString nvr 0 NULL"), m, st, fmi2OK, "", |i| unsafe {
            (i.api.GetString)(i.c, ptr::null(), 0, ptr::null_mut())
        }));
        cases.push(case(format!("{id} SetReal nvr 0 NULL"), m, st, fmi2OK, "", |i| unsafe {
            (i.api.SetReal)(i.c, ptr::null(), 0, ptr::null())
        }));
        cases.push(case(format!("{id} SetInteger nvr 0 NULL"), m, st, fmi2OK, "", |i| unsafe {
            (i.api.SetInteger)(i.c, ptr::null(), 0, ptr::null())
        }));
        cases.push(case(format!("{id} SetBoolean nvr 0 NULL"), m, st, fmi2OK, "", |i| unsafe {
            (i.api.SetBoolean)(i.c, ptr::null(), 0, ptr::null())
        }));
        cases.push(case(format!("{id} SetString nvr 0 NULL"), m, st, fmi2OK, "", |i| unsafe {
            (i.api.SetString)(i.c, ptr::null(), 0, ptr::null())
        }));

        // Unknown value references, for each type, and the first one past the end.
        let u = "unknown value reference 9999";
        cases.push(case(format!("{id} GetReal vr 9999"), m, st, fmi2Error, u, |i| i.get_real(&[9999]).0));
        cases.push(case(format!("{id} GetInteger vr 9999"), m, st, fmi2Error, u, |i| {
            i.get_integer(&[9999]).0
        }));
        cases.push(case(format!("{id} GetBoolean vr 9999"), m, st, fmi2Error, u, |i| {
            i.get_boolean(&[9999]).0
        }));
        cases.push(case(format!("{id} SetReal vr 9999"), m, st, fmi2Error, u, |i| {
            i.set_real(&[9999], &[1.0])
        }));
        cases.push(case(format!("{id} SetInteger vr 9999"), m, st, fmi2Error, u, |i| {
            i.set_integer(&[9999], &[1])
        }));
        cases.push(case(format!("{id} SetBoolean vr 9999"), m, st, fmi2Error, u, |i| {
            i.set_boolean(&[9999], &[1])
        }));
        let (nr, ni, nb) = (
            m.count(VarType::Real) as u32,
            m.count(VarType::Integer) as u32,
            m.count(VarType::Boolean) as u32,
        );
        cases.push(case(
            format!("{id} GetReal vr {nr} (one past the end)"),
            m,
            st,
            fmi2Error,
            "unknown value reference",
            move |i| i.get_real(&[nr]).0,
        ));
        cases.push(case(
            format!("{id} GetInteger vr {ni} (one past the end)"),
            m,
            st,
            fmi2Error,
            "unknown value reference",
            move |i| i.get_integer(&[ni]).0,
        ));
        cases.push(case(
            format!("{id} GetBoolean vr {nb} (one past the end)"),
            m,
            st,
            fmi2Error,
            "unknown value reference",
            move |i| i.get_boolean(&[nb]).0,
        ));
        // No model has String variables: every String value reference is unknown.
        cases.push(case(format!("{id} GetString vr 0"), m, st, fmi2Error, "no String variables", |i| {
            let mut v = [ptr::null()];
            unsafe { (i.api.GetString)(i.c, [0u32].as_ptr(), 1, v.as_mut_ptr()) }
        }));
        cases.push(case(
            format!("{id} SetString vr 0"),
            m,
            st,
            fmi2Error,
            "no String variables",
            |i| unsafe { (i.api.SetString)(i.c, [0u32].as_ptr(), 1, [c"text".as_ptr()].as_ptr()) },
        ));
        // A refused get writes nothing; a refused set changes nothing.
        cases.push(case(
            format!("{id} GetReal [0, 9999] leaves value[] untouched"),
            m,
            st,
            fmi2Error,
            u,
            |i| {
                let mut v = [42.0, 43.0];
                let s = unsafe { (i.api.GetReal)(i.c, [0u32, 9999].as_ptr(), 2, v.as_mut_ptr()) };
                assert_eq!(v, [42.0, 43.0], "a refused fmi2GetReal wrote into value[]");
                s
            },
        ));

        // FMU state pointers.
        cases.push(case(format!("{id} GetFMUstate(NULL)"), m, st, fmi2Error, "FMUstate", |i| unsafe {
            (i.api.GetFMUstate)(i.c, ptr::null_mut())
        }));
        cases.push(case(format!("{id} SetFMUstate(NULL)"), m, st, fmi2Error, "FMUstate", |i| {
            i.set_state(ptr::null_mut())
        }));
        cases.push(case(format!("{id} FreeFMUstate(NULL)"), m, st, fmi2Error, "FMUstate", |i| unsafe {
            (i.api.FreeFMUstate)(i.c, ptr::null_mut())
        }));
        cases.push(case(format!("{id} FreeFMUstate(&NULL) is ignored"), m, st, fmi2OK, "", |i| {
            let mut s: fmi2FMUstate = ptr::null_mut();
            i.free_state(&mut s)
        }));
        cases.push(case(
            format!("{id} SerializedFMUstateSize(state, NULL)"),
            m,
            st,
            fmi2Error,
            "size",
            |i| {
                let mut s = ptr::null_mut();
                i.ok(i.get_state(&mut s), "get");
                let r = unsafe { (i.api.SerializedFMUstateSize)(i.c, s, ptr::null_mut()) };
                i.ok(i.free_state(&mut s), "free");
                r
            },
        ));
        cases.push(case(
            format!("{id} SerializedFMUstateSize(NULL, &size)"),
            m,
            st,
            fmi2Error,
            "FMUstate",
            |i| i.state_size(ptr::null_mut()).0,
        ));
        cases.push(case(
            format!("{id} SerializeFMUstate(state, NULL, n)"),
            m,
            st,
            fmi2Error,
            "serializedState",
            |i| {
                let mut s = ptr::null_mut();
                i.ok(i.get_state(&mut s), "get");
                let r = unsafe { (i.api.SerializeFMUstate)(i.c, s, ptr::null_mut(), 4096) };
                i.ok(i.free_state(&mut s), "free");
                r
            },
        ));
        cases.push(case(
            format!("{id} SerializeFMUstate(NULL, buf, n)"),
            m,
            st,
            fmi2Error,
            "FMUstate",
            |i| {
                let mut buf = vec![0u8; 4096];
                unsafe {
                    (i.api.SerializeFMUstate)(i.c, ptr::null_mut(), buf.as_mut_ptr() as *mut _, buf.len())
                }
            },
        ));
        cases.push(case(
            format!("{id} SerializeFMUstate into a buffer too small"),
            m,
            st,
            fmi2Error,
            "buffer holds",
            |i| {
                let mut s = ptr::null_mut();
                i.ok(i.get_state(&mut s), "get");
                let (st, n) = i.state_size(s);
                i.ok(st, "size");
                let mut buf = vec![0xAAu8; n];
                let r = unsafe { (i.api.SerializeFMUstate)(i.c, s, buf.as_mut_ptr() as *mut _, n - 1) };
                assert!(
                    buf.iter().all(|&b| b == 0xAA),
                    "a refused fmi2SerializeFMUstate wrote into the buffer"
                );
                i.ok(i.free_state(&mut s), "free");
                r
            },
        ));
        cases.push(case(
            format!("{id} DeSerializeFMUstate(NULL, n, &state)"),
            m,
            st,
            fmi2Error,
            "serializedState",
            |i| {
                let mut s: fmi2FMUstate = ptr::null_mut();
                let r = unsafe { (i.api.DeSerializeFMUstate)(i.c, ptr::null(), 100, &mut s) };
                assert!(s.is_null(), "a refused fmi2DeSerializeFMUstate wrote *FMUstate");
                r
            },
        ));
        cases.push(case(
            format!("{id} DeSerializeFMUstate(bytes, n, NULL)"),
            m,
            st,
            fmi2Error,
            "FMUstate",
            |i| {
                let mut s = ptr::null_mut();
                i.ok(i.get_state(&mut s), "get");
                let bytes = i.serialize(s);
                i.ok(i.free_state(&mut s), "free");
                unsafe {
                    (i.api.DeSerializeFMUstate)(i.c, bytes.as_ptr() as *const _, bytes.len(), ptr::null_mut())
                }
            },
        ));

        // Status value pointers.
        cases.push(case(format!("{id} GetStatus value NULL"), m, st, fmi2Error, "value", |i| unsafe {
            (i.api.GetStatus)(i.c, FMI2_DO_STEP_STATUS, ptr::null_mut())
        }));
        cases.push(case(format!("{id} GetRealStatus value NULL"), m, st, fmi2Error, "value", |i| unsafe {
            (i.api.GetRealStatus)(i.c, FMI2_LAST_SUCCESSFUL_TIME, ptr::null_mut())
        }));
        cases.push(case(
            format!("{id} GetIntegerStatus value NULL"),
            m,
            st,
            fmi2Error,
            "value",
            |i| unsafe { (i.api.GetIntegerStatus)(i.c, FMI2_LAST_SUCCESSFUL_TIME, ptr::null_mut()) },
        ));
        cases.push(case(
            format!("{id} GetBooleanStatus value NULL"),
            m,
            st,
            fmi2Error,
            "value",
            |i| unsafe { (i.api.GetBooleanStatus)(i.c, FMI2_TERMINATED, ptr::null_mut()) },
        ));
        cases.push(case(format!("{id} GetStringStatus value NULL"), m, st, fmi2Error, "value", |i| unsafe {
            (i.api.GetStringStatus)(i.c, FMI2_PENDING_STATUS, ptr::null_mut())
        }));

        // Categories of fmi2SetDebugLogging.
        cases.push(case(
            format!("{id} SetDebugLogging categories NULL, n = 2"),
            m,
            st,
            fmi2Error,
            "categories[]",
            |i| unsafe { (i.api.SetDebugLogging)(i.c, FMI2_TRUE, 2, ptr::null()) },
        ));
        cases.push(case(
            format!("{id} SetDebugLogging categories[0] NULL"),
            m,
            st,
            fmi2Error,
            "categories[0]",
            |i| unsafe { (i.api.SetDebugLogging)(i.c, FMI2_TRUE, 1, [ptr::null()].as_ptr()) },
        ));

        // Derivative functions: NULL arrays with n > 0, then the unsupported calls themselves.
        cases.push(case(
            format!("{id} GetDirectionalDerivative vUnknown NULL"),
            m,
            st,
            fmi2Error,
            "vUnknown_ref[]",
            |i| {
                let mut d = [0.0];
                unsafe {
                    (i.api.GetDirectionalDerivative)(
                        i.c,
                        ptr::null(),
                        1,
                        [0u32].as_ptr(),
                        1,
                        [1.0].as_ptr(),
                        d.as_mut_ptr(),
                    )
                }
            },
        ));
        cases.push(case(
            format!("{id} GetDirectionalDerivative dvUnknown NULL"),
            m,
            st,
            fmi2Error,
            "dvUnknown[]",
            |i| unsafe {
                (i.api.GetDirectionalDerivative)(
                    i.c,
                    [0u32].as_ptr(),
                    1,
                    [0u32].as_ptr(),
                    1,
                    [1.0].as_ptr(),
                    ptr::null_mut(),
                )
            },
        ));
        cases.push(case(
            format!("{id} SetRealInputDerivatives order NULL"),
            m,
            st,
            fmi2Error,
            "order[]",
            |i| unsafe {
                (i.api.SetRealInputDerivatives)(i.c, [0u32].as_ptr(), 1, ptr::null(), [1.0].as_ptr())
            },
        ));
        cases.push(case(
            format!("{id} GetRealOutputDerivatives value NULL"),
            m,
            st,
            fmi2Error,
            "value[]",
            |i| unsafe {
                (i.api.GetRealOutputDerivatives)(i.c, [0u32].as_ptr(), 1, [1].as_ptr(), ptr::null_mut())
            },
        ));
        cases.push(case(
            format!("{id} GetDirectionalDerivative vKnown NULL"),
            m,
            st,
            fmi2Error,
            "vKnown_ref[]",
            |i| {
                let mut d = [0.0];
                unsafe {
                    (i.api.GetDirectionalDerivative)(
                        i.c,
                        [0u32].as_ptr(),
                        1,
                        ptr::null(),
                        1,
                        [1.0].as_ptr(),
                        d.as_mut_ptr(),
                    )
                }
            },
        ));
        cases.push(case(
            format!("{id} GetDirectionalDerivative dvKnown NULL"),
            m,
            st,
            fmi2Error,
            "dvKnown[]",
            |i| {
                let mut d = [0.0];
                unsafe {
                    (i.api.GetDirectionalDerivative)(
                        i.c,
                        [0u32].as_ptr(),
                        1,
                        [0u32].as_ptr(),
                        1,
                        ptr::null(),
                        d.as_mut_ptr(),
                    )
                }
            },
        ));
        cases.push(case(
            format!("{id} SetRealInputDerivatives vr NULL"),
            m,
            st,
            fmi2Error,
            "vr[]",
            |i| unsafe { (i.api.SetRealInputDerivatives)(i.c, ptr::null(), 1, [1].as_ptr(), [1.0].as_ptr()) },
        ));
        cases.push(case(
            format!("{id} SetRealInputDerivatives value NULL"),
            m,
            st,
            fmi2Error,
            "value[]",
            |i| unsafe {
                (i.api.SetRealInputDerivatives)(i.c, [0u32].as_ptr(), 1, [1].as_ptr(), ptr::null())
            },
        ));
        cases.push(case(format!("{id} GetRealOutputDerivatives vr NULL"), m, st, fmi2Error, "vr[]", |i| {
            let mut d = [0.0];
            unsafe { (i.api.GetRealOutputDerivatives)(i.c, ptr::null(), 1, [1].as_ptr(), d.as_mut_ptr()) }
        }));
        cases.push(case(
            format!("{id} GetRealOutputDerivatives order NULL"),
            m,
            st,
            fmi2Error,
            "order[]",
            |i| {
                let mut d = [0.0];
                unsafe {
                    (i.api.GetRealOutputDerivatives)(i.c, [0u32].as_ptr(), 1, ptr::null(), d.as_mut_ptr())
                }
            },
        ));
        cases.push(case(
            format!("{id} GetDirectionalDerivative refused"),
            m,
            st,
            fmi2Error,
            // The plant provides them: its value reference 0 (the input current) is no unknown.
            if m == Model::Plant {
                "current, an input variable, not an unknown"
            } else {
                "providesDirectionalDerivative"
            },
            |i| {
                let mut d = [0.0];
                unsafe {
                    (i.api.GetDirectionalDerivative)(
                        i.c,
                        [0u32].as_ptr(),
                        1,
                        [0u32].as_ptr(),
                        1,
                        [1.0].as_ptr(),
                        d.as_mut_ptr(),
                    )
                }
            },
        ));
        cases.push(case(
            format!("{id} SetRealInputDerivatives refused"),
            m,
            st,
            fmi2Error,
            "canInterpolateInputs",
            |i| unsafe {
                (i.api.SetRealInputDerivatives)(i.c, [0u32].as_ptr(), 1, [1].as_ptr(), [1.0].as_ptr())
            },
        ));
        cases.push(case(
            format!("{id} GetRealOutputDerivatives refused"),
            m,
            st,
            fmi2Error,
            "maxOutputDerivativeOrder",
            |i| {
                let mut d = [0.0];
                unsafe {
                    (i.api.GetRealOutputDerivatives)(i.c, [0u32].as_ptr(), 1, [1].as_ptr(), d.as_mut_ptr())
                }
            },
        ));
    }
}

fn state_machine_cases(cases: &mut Vec<Case>) {
    let bad = "must not be called in state";
    for m in Model::ALL {
        let id = m.id();
        for st in [St::Instantiated, St::InitMode, St::Terminated] {
            cases.push(case(format!("{id} doStep in {st:?}"), m, st, fmi2Error, bad, |i| i.do_step(0.0, H)));
        }
        for st in [St::Instantiated, St::StepComplete, St::Terminated] {
            cases.push(case(format!("{id} exitInitializationMode in {st:?}"), m, st, fmi2Error, bad, |i| {
                i.exit()
            }));
        }
        for st in [St::InitMode, St::StepComplete, St::Terminated] {
            cases.push(case(format!("{id} enterInitializationMode in {st:?}"), m, st, fmi2Error, bad, |i| {
                i.enter()
            }));
            cases.push(case(format!("{id} setupExperiment in {st:?}"), m, st, fmi2Error, bad, |i| {
                i.setup(0.0, None)
            }));
        }
        for st in [St::Instantiated, St::InitMode, St::Terminated] {
            cases.push(case(format!("{id} terminate in {st:?}"), m, st, fmi2Error, bad, |i| i.terminate()));
        }
        cases.push(case(format!("{id} GetReal in Instantiated"), m, St::Instantiated, fmi2Error, bad, |i| {
            i.get_real(&[0]).0
        }));
        cases.push(case(
            format!("{id} GetInteger in Instantiated"),
            m,
            St::Instantiated,
            fmi2Error,
            bad,
            |i| i.get_integer(&[0]).0,
        ));
        cases.push(case(
            format!("{id} GetBoolean in Instantiated"),
            m,
            St::Instantiated,
            fmi2Error,
            bad,
            |i| i.get_boolean(&[0]).0,
        ));
        cases.push(case(
            format!("{id} GetString in Instantiated"),
            m,
            St::Instantiated,
            fmi2Error,
            bad,
            |i| unsafe { (i.api.GetString)(i.c, ptr::null(), 0, ptr::null_mut()) },
        ));
        cases.push(case(format!("{id} SetReal in Terminated"), m, St::Terminated, fmi2Error, bad, |i| {
            i.set_real(&[0], &[0.0])
        }));
        cases.push(case(format!("{id} SetInteger in Terminated"), m, St::Terminated, fmi2Error, bad, |i| {
            i.set_integer(&[0], &[1])
        }));
        cases.push(case(format!("{id} SetBoolean in Terminated"), m, St::Terminated, fmi2Error, bad, |i| {
            i.set_boolean(&[0], &[0])
        }));
        cases.push(case(
            format!("{id} GetReal in Terminated is allowed"),
            m,
            St::Terminated,
            fmi2OK,
            "",
            |i| i.get_real(&[0]).0,
        ));
        for st in [St::Instantiated, St::StepComplete, St::Terminated] {
            cases.push(case(
                format!("{id} CancelStep in {st:?}"),
                m,
                st,
                fmi2Error,
                "fmi2CancelStep must not be called",
                |i| unsafe { (i.api.CancelStep)(i.c) },
            ));
        }
        cases.push(case(
            format!("{id} GetRealStatus in Instantiated"),
            m,
            St::Instantiated,
            fmi2Error,
            bad,
            |i| i.real_status(FMI2_LAST_SUCCESSFUL_TIME).0,
        ));
        cases.push(case(
            format!("{id} GetBooleanStatus in InitMode"),
            m,
            St::InitMode,
            fmi2Error,
            bad,
            |i| {
                let mut b = 0;
                unsafe { (i.api.GetBooleanStatus)(i.c, FMI2_TERMINATED, &mut b) }
            },
        ));
        cases.push(case(
            format!("{id} GetDirectionalDerivative in Instantiated"),
            m,
            St::Instantiated,
            fmi2Error,
            bad,
            |i| unsafe {
                (i.api.GetDirectionalDerivative)(
                    i.c,
                    ptr::null(),
                    0,
                    ptr::null(),
                    0,
                    ptr::null(),
                    ptr::null_mut(),
                )
            },
        ));
        cases.push(case(
            format!("{id} GetRealOutputDerivatives in Instantiated"),
            m,
            St::Instantiated,
            fmi2Error,
            bad,
            |i| unsafe {
                (i.api.GetRealOutputDerivatives)(i.c, ptr::null(), 0, ptr::null(), ptr::null_mut())
            },
        ));
        cases.push(case(
            format!("{id} SetRealInputDerivatives in Terminated"),
            m,
            St::Terminated,
            fmi2Error,
            bad,
            |i| unsafe { (i.api.SetRealInputDerivatives)(i.c, ptr::null(), 0, ptr::null(), ptr::null()) },
        ));
        // fmi2SetDebugLogging is allowed in every state.
        for st in [St::Instantiated, St::InitMode, St::Terminated] {
            cases.push(case(format!("{id} SetDebugLogging in {st:?}"), m, st, fmi2OK, "", |i| unsafe {
                (i.api.SetDebugLogging)(i.c, FMI2_TRUE, 1, [c"logEvents".as_ptr()].as_ptr())
            }));
        }
    }
    for m in [Model::Plant, Model::Controller] {
        let id = m.id();
        cases.push(case(format!("{id} doStep in Error"), m, St::Error, fmi2Error, bad, |i| i.do_step(T3, H)));
        cases.push(case(format!("{id} SetReal in Error"), m, St::Error, fmi2Error, bad, |i| {
            i.set_real(&[0], &[0.0])
        }));
        cases.push(case(
            format!("{id} exitInitializationMode in Error"),
            m,
            St::Error,
            fmi2Error,
            bad,
            |i| i.exit(),
        ));
        cases.push(case(format!("{id} GetReal in Error is allowed"), m, St::Error, fmi2OK, "", |i| {
            i.get_real(&[0]).0
        }));
    }
}

fn variable_cases(cases: &mut Vec<Case>) {
    use Model::*;
    use St::*;
    let cannot = "cannot be set";
    let p = plant::vr::MASS;
    // Fixed parameters: before fmi2ExitInitializationMode only.
    cases.push(
        case("plant mass in StepComplete", Plant, StepComplete, fmi2Error, "fixed parameter", move |i| {
            i.set_real(&[p], &[12.0])
        })
        .then(real_is(p, 10.0)),
    );
    cases.push(
        case("plant mass in InitMode", Plant, InitMode, fmi2OK, "", move |i| i.set_real(&[p], &[12.0]))
            .then(real_is(p, 12.0)),
    );
    cases.push(case("plant mass in Instantiated", Plant, Instantiated, fmi2OK, "", move |i| {
        i.set_real(&[p], &[12.0])
    }));
    cases.push(case(
        "plant noise_seed (Integer) in StepComplete",
        Plant,
        StepComplete,
        fmi2Error,
        "fixed parameter",
        |i| i.set_integer(&[plant::vr::NOISE_SEED], &[5]),
    ));
    cases.push(case(
        "trajectory cycles in StepComplete",
        Trajectory,
        StepComplete,
        fmi2Error,
        "fixed parameter",
        |i| i.set_integer(&[traj::vr::CYCLES], &[3]),
    ));
    cases.push(case(
        "controller algorithm in StepComplete",
        Controller,
        StepComplete,
        fmi2Error,
        "fixed parameter",
        |i| i.set_integer(&[ctrl::vr::ALGORITHM], &[2]),
    ));
    cases.push(case(
        "controller pid_feedforward (Boolean) in StepComplete",
        Controller,
        StepComplete,
        fmi2Error,
        "fixed parameter",
        |i| i.set_boolean(&[ctrl::vr::PID_FEEDFORWARD], &[1]),
    ));
    // Tunable parameters and inputs: also in StepComplete.
    let da = plant::vr::DISTURBANCE_AMPLITUDE;
    cases.push(
        case(
            "plant disturbance_amplitude (tunable) in StepComplete",
            Plant,
            StepComplete,
            fmi2OK,
            "",
            move |i| i.set_real(&[da], &[0.03]),
        )
        .then(real_is(da, 0.03)),
    );
    cases.push(
        case("plant current (input) in StepComplete", Plant, StepComplete, fmi2OK, "", |i| {
            i.set_real(&[plant::vr::CURRENT], &[0.5])
        })
        .then(real_is(plant::vr::CURRENT, 0.5)),
    );
    cases.push(case(
        "controller position_measured (input) in Instantiated",
        Controller,
        Instantiated,
        fmi2OK,
        "",
        |i| i.set_real(&[ctrl::vr::POSITION_MEASURED], &[1e-3]),
    ));
    // Calculated parameters and calculated outputs: never; exact outputs: not in StepComplete.
    for st in [Instantiated, InitMode, StepComplete] {
        cases.push(case(
            format!("trajectory duration (calculatedParameter) in {st:?}"),
            Trajectory,
            st,
            fmi2Error,
            cannot,
            |i| i.set_real(&[traj::vr::DURATION], &[1.0]),
        ));
        cases.push(case(
            format!("plant position (calculated output) in {st:?}"),
            Plant,
            st,
            fmi2Error,
            cannot,
            |i| i.set_real(&[plant::vr::POSITION], &[1.0]),
        ));
        cases.push(case(
            format!("controller pid_kp (calculatedParameter) in {st:?}"),
            Controller,
            st,
            fmi2Error,
            cannot,
            |i| i.set_real(&[ctrl::vr::PID_KP], &[1.0]),
        ));
    }
    cases.push(case(
        "trajectory position (output) in StepComplete",
        Trajectory,
        StepComplete,
        fmi2Error,
        cannot,
        |i| i.set_real(&[traj::vr::POSITION], &[1.0]),
    ));
    cases.push(case(
        "controller current (exact output) in StepComplete",
        Controller,
        StepComplete,
        fmi2Error,
        cannot,
        |i| i.set_real(&[ctrl::vr::CURRENT], &[1.0]),
    ));
    cases.push(case(
        "controller current (exact output) in Instantiated",
        Controller,
        Instantiated,
        fmi2OK,
        "",
        |i| i.set_real(&[ctrl::vr::CURRENT], &[0.0]),
    ));

    // NaN and infinite values: refused, the old value stays.
    let cur = plant::vr::CURRENT;
    for (name, x) in [("NaN", f64::NAN), ("+inf", f64::INFINITY), ("-inf", f64::NEG_INFINITY)] {
        cases.push(
            case(
                format!("plant current = {name} in StepComplete"),
                Plant,
                StepComplete,
                fmi2Error,
                "not finite",
                move |i| {
                    i.ok(i.set_real(&[cur], &[0.5]), "current = 0.5");
                    i.set_real(&[cur], &[x])
                },
            )
            .then(real_is(cur, 0.5)),
        );
        cases.push(
            case(
                format!("plant mass = {name} in InitMode"),
                Plant,
                InitMode,
                fmi2Error,
                "not finite",
                move |i| i.set_real(&[p], &[x]),
            )
            .then(real_is(p, 10.0)),
        );
        cases.push(case(
            format!("plant mass = {name} in Instantiated"),
            Plant,
            Instantiated,
            fmi2Error,
            "not finite",
            move |i| i.set_real(&[p], &[x]),
        ));
        cases.push(
            case(
                format!("plant disturbance_amplitude = {name} in StepComplete"),
                Plant,
                StepComplete,
                fmi2Error,
                "not finite",
                move |i| i.set_real(&[da], &[x]),
            )
            .then(real_is(da, 0.0)),
        );
        cases.push(
            case(
                format!("controller reference_position = {name} in StepComplete"),
                Controller,
                StepComplete,
                fmi2Error,
                "not finite",
                move |i| i.set_real(&[ctrl::vr::REFERENCE_POSITION], &[x]),
            )
            .then(real_is(ctrl::vr::REFERENCE_POSITION, 0.0)),
        );
        cases.push(
            case(
                format!("trajectory scan_length = {name} in InitMode"),
                Trajectory,
                InitMode,
                fmi2Error,
                "not finite",
                move |i| i.set_real(&[traj::vr::SCAN_LENGTH], &[x]),
            )
            .then(real_is(traj::vr::SCAN_LENGTH, 0.04)),
        );
        cases.push(
            case(
                format!("controller sample_period = {name} in InitMode"),
                Controller,
                InitMode,
                fmi2Error,
                "not finite",
                move |i| i.set_real(&[ctrl::vr::SAMPLE_PERIOD], &[x]),
            )
            .then(real_is(ctrl::vr::SAMPLE_PERIOD, 0.001)),
        );
    }
    cases.push(
        case(
            "plant [current, external_force] = [1, NaN] changes neither",
            Plant,
            StepComplete,
            fmi2Error,
            "not finite",
            |i| i.set_real(&[plant::vr::CURRENT, plant::vr::EXTERNAL_FORCE], &[1.0, f64::NAN]),
        )
        .then(real_is(cur, 0.0)),
    );

    // Out-of-range parameters.
    for x in [-1.0, 0.0, 1e5] {
        cases.push(
            case(format!("plant mass = {x}"), Plant, InitMode, fmi2Error, "out of range", move |i| {
                i.set_real(&[p], &[x])
            })
            .then(real_is(p, 10.0)),
        );
    }
    cases.push(case(
        "plant sensor_noise = 1.0 (max 1e-2)",
        Plant,
        Instantiated,
        fmi2Error,
        "out of range",
        |i| i.set_real(&[plant::vr::SENSOR_NOISE], &[1.0]),
    ));
    cases.push(
        case(
            "plant disturbance_amplitude = 1e4 (max 1e3) in StepComplete",
            Plant,
            StepComplete,
            fmi2Error,
            "out of range",
            move |i| i.set_real(&[da], &[1e4]),
        )
        .then(real_is(da, 0.0)),
    );
    cases.push(case("plant noise_seed = -1", Plant, Instantiated, fmi2Error, "out of range", |i| {
        i.set_integer(&[plant::vr::NOISE_SEED], &[-1])
    }));
    cases.push(case("trajectory cycles = 0", Trajectory, InitMode, fmi2Error, "out of range", |i| {
        i.set_integer(&[traj::vr::CYCLES], &[0])
    }));
    for a in [0, 5, -1] {
        cases.push(case(
            format!("controller algorithm = {a}"),
            Controller,
            Instantiated,
            fmi2Error,
            "out of range",
            move |i| i.set_integer(&[ctrl::vr::ALGORITHM], &[a]),
        ));
    }
    // fmi2Boolean is a C int: any non-zero value is true and reads back as fmi2True.
    cases.push(case(
        "controller pid_feedforward = 2 reads back as 1",
        Controller,
        InitMode,
        fmi2OK,
        "",
        |i| {
            let s = i.set_boolean(&[ctrl::vr::PID_FEEDFORWARD], &[2]);
            assert_eq!(i.boolean(ctrl::vr::PID_FEEDFORWARD), FMI2_TRUE);
            s
        },
    ));
    // A Real value reference used through another type.
    cases.push(case(
        "plant SetInteger vr 2 (only noise_seed = 0 and integrator = 1 are Integers)",
        Plant,
        Instantiated,
        fmi2Error,
        "unknown value reference 2",
        |i| i.set_integer(&[2], &[1]),
    ));
    cases.push(case(
        "plant GetBoolean vr 0 (no Booleans)",
        Plant,
        StepComplete,
        fmi2Error,
        "unknown value reference 0",
        |i| i.get_boolean(&[0]).0,
    ));
}

fn step_cases(cases: &mut Vec<Case>) {
    use St::*;
    let time_is_t3 = |i: &Inst| assert_eq!(i.time(), T3, "a refused doStep must not advance the time");
    for m in Model::ALL {
        let id = m.id();
        let sz = "communicationStepSize";
        for (name, h) in
            [("0", 0.0), ("-1e-3", -1e-3), ("NaN", f64::NAN), ("+inf", f64::INFINITY), ("-0", -0.0)]
        {
            cases.push(
                case(format!("{id} doStep h = {name}"), m, StepComplete, fmi2Error, sz, move |i| {
                    i.do_step(T3, h)
                })
                .then(time_is_t3),
            );
        }
        cases.push(
            case(format!("{id} doStep past the stop time"), m, StepComplete, fmi2Error, "stop time", |i| {
                i.do_step(T3, 1e6)
            })
            .then(time_is_t3),
        );
        cases.push(
            case(format!("{id} doStep exactly to the stop time"), m, StepComplete, fmi2OK, "", |i| {
                i.do_step(T3, STOP - T3)
            })
            .then(|i| {
                assert_eq!(i.do_step(STOP, H), fmi2Error, "a step past the stop time");
                i.ok(i.terminate(), "terminate at the stop time");
            })
            .ends_in(Terminated),
        );
        let cp = "currentCommunicationPoint";
        cases.push(
            case(format!("{id} doStep from t + 0.5"), m, StepComplete, fmi2Error, cp, |i| {
                i.do_step(T3 + 0.5, H)
            })
            .then(time_is_t3),
        );
        cases.push(
            case(format!("{id} doStep from the previous point"), m, StepComplete, fmi2Error, cp, |i| {
                i.do_step(T3 - H, H)
            })
            .then(time_is_t3),
        );
        cases.push(
            case(format!("{id} doStep from NaN"), m, StepComplete, fmi2Error, cp, |i| i.do_step(f64::NAN, H))
                .then(time_is_t3),
        );
        cases.push(case(
            format!("{id} doStep from t + 1e-12 (within tolerance)"),
            m,
            StepComplete,
            fmi2OK,
            "",
            |i| i.do_step(T3 + 1e-12, H),
        ));
        // fmi2SetupExperiment arguments.
        cases.push(case(
            format!("{id} setupExperiment stop < start"),
            m,
            Instantiated,
            fmi2Error,
            "stopTime",
            |i| i.setup(1.0, Some(0.5)),
        ));
        cases.push(case(
            format!("{id} setupExperiment start NaN"),
            m,
            Instantiated,
            fmi2Error,
            "startTime",
            |i| i.setup(f64::NAN, None),
        ));
        cases.push(case(
            format!("{id} setupExperiment tolerance -1"),
            m,
            Instantiated,
            fmi2Error,
            "tolerance",
            |i| unsafe { (i.api.SetupExperiment)(i.c, FMI2_TRUE, -1.0, 0.0, FMI2_FALSE, 0.0) },
        ));
    }
}

fn status_cases(cases: &mut Vec<Case>) {
    use St::*;
    for m in Model::ALL {
        let id = m.id();
        cases.push(case(
            format!("{id} GetRealStatus(LastSuccessfulTime) = time"),
            m,
            StepComplete,
            fmi2OK,
            "",
            |i| {
                let (s, t) = i.real_status(FMI2_LAST_SUCCESSFUL_TIME);
                assert_eq!(t, T3);
                s
            },
        ));
        cases.push(case(
            format!("{id} GetRealStatus(LastSuccessfulTime) in Terminated"),
            m,
            Terminated,
            fmi2OK,
            "",
            |i| {
                let (s, t) = i.real_status(FMI2_LAST_SUCCESSFUL_TIME);
                assert_eq!(t, T3);
                s
            },
        ));
        cases.push(case(
            format!("{id} GetBooleanStatus(Terminated) = false"),
            m,
            StepComplete,
            fmi2OK,
            "",
            |i| {
                let mut b = 7;
                let s = unsafe { (i.api.GetBooleanStatus)(i.c, FMI2_TERMINATED, &mut b) };
                assert_eq!(b, FMI2_FALSE);
                s
            },
        ));
        // FMI 2.0 (2.1.3 and 4.2.3): "If a status is required which cannot be retrieved by
        // the slave it returns fmi2Discard." A synchronous slave has no pending status.
        let na = "status kind";
        cases.push(case(format!("{id} GetStatus(DoStepStatus)"), m, StepComplete, fmi2Discard, na, |i| {
            let mut v = fmi2OK;
            unsafe { (i.api.GetStatus)(i.c, FMI2_DO_STEP_STATUS, &mut v) }
        }));
        cases.push(case(format!("{id} GetStatus(PendingStatus)"), m, StepComplete, fmi2Discard, na, |i| {
            let mut v = fmi2OK;
            unsafe { (i.api.GetStatus)(i.c, FMI2_PENDING_STATUS, &mut v) }
        }));
        cases.push(case(
            format!("{id} GetStringStatus(PendingStatus)"),
            m,
            StepComplete,
            fmi2Discard,
            na,
            |i| {
                let mut v = ptr::null();
                unsafe { (i.api.GetStringStatus)(i.c, FMI2_PENDING_STATUS, &mut v) }
            },
        ));
        cases.push(case(
            format!("{id} GetIntegerStatus(LastSuccessfulTime)"),
            m,
            StepComplete,
            fmi2Discard,
            na,
            |i| {
                let mut v = 0;
                unsafe { (i.api.GetIntegerStatus)(i.c, FMI2_LAST_SUCCESSFUL_TIME, &mut v) }
            },
        ));
        cases.push(case(
            format!("{id} GetRealStatus(DoStepStatus)"),
            m,
            StepComplete,
            fmi2Discard,
            na,
            |i| i.real_status(FMI2_DO_STEP_STATUS).0,
        ));
        cases.push(case(
            format!("{id} GetBooleanStatus(PendingStatus)"),
            m,
            StepComplete,
            fmi2Discard,
            na,
            |i| {
                let mut v = 0;
                unsafe { (i.api.GetBooleanStatus)(i.c, FMI2_PENDING_STATUS, &mut v) }
            },
        ));
        // fmi2SetDebugLogging.
        cases.push(case(
            format!("{id} SetDebugLogging unknown category"),
            m,
            StepComplete,
            fmi2Error,
            "unknown log category",
            |i| unsafe {
                (i.api.SetDebugLogging)(
                    i.c,
                    FMI2_TRUE,
                    2,
                    [c"logEvents".as_ptr(), c"logEverything".as_ptr()].as_ptr(),
                )
            },
        ));
        cases.push(case(
            format!("{id} SetDebugLogging valid categories"),
            m,
            StepComplete,
            fmi2OK,
            "",
            |i| unsafe {
                let cats = [
                    c"logStatusError".as_ptr(),
                    c"logStatusWarning".as_ptr(),
                    c"logEvents".as_ptr(),
                    c"logCalls".as_ptr(),
                ];
                (i.api.SetDebugLogging)(i.c, FMI2_TRUE, cats.len(), cats.as_ptr())
            },
        ));
        cases.push(case(
            format!("{id} SetDebugLogging n = 0, NULL"),
            m,
            StepComplete,
            fmi2OK,
            "",
            |i| unsafe { (i.api.SetDebugLogging)(i.c, FMI2_FALSE, 0, ptr::null()) },
        ));
    }
}

fn all_cases() -> Vec<Case> {
    let mut cases = Vec::new();
    null_pointer_cases(&mut cases);
    state_machine_cases(&mut cases);
    variable_cases(&mut cases);
    step_cases(&mut cases);
    status_cases(&mut cases);
    cases
}

thread_local! {
    static QUIET: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// The table collects its failures itself: no panic report per failed case on this
/// thread; other threads (tests running in parallel) keep the default report.
fn quiet_panics_on_this_thread(on: bool) {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let prev = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET.with(|q| q.get()) {
                prev(info);
            }
        }));
    });
    QUIET.with(|q| q.set(on));
}

/// Every case, the controller's once per algorithm (each algorithm has its own
/// initialization, state and failing step).
#[test]
fn misuse_table() {
    let cases = all_cases();
    assert!(cases.len() >= 40);
    let runs: Vec<(&Case, i32)> =
        cases.iter().flat_map(|c| variants(&[c.model]).into_iter().map(move |(_, a)| (c, a))).collect();
    let mut failures = Vec::new();
    quiet_panics_on_this_thread(true);
    for &(c, alg) in &runs {
        let r = catch_unwind(AssertUnwindSafe(|| {
            let i = in_state(c.model, alg, c.st);
            i.expect(c.want, c.needle, &c.name, |i| (c.call)(i));
            if let Some(a) = &c.after {
                a(&i);
            }
            still_usable(&i, c.ends_in.unwrap_or(c.st));
        }));
        if let Err(p) = r {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            failures.push(format!("{} [{}] ({:?}): {msg}", c.name, variant_id(c.model, alg), c.st));
        }
    }
    quiet_panics_on_this_thread(false);
    println!(
        "{} misuse cases in {} runs (the controller's for each algorithm), {} failed",
        cases.len(),
        runs.len(),
        failures.len()
    );
    assert!(
        failures.is_empty(),
        "{} of {} misuse runs failed:\n  {}",
        failures.len(),
        runs.len(),
        failures.join("\n  ")
    );
}

#[test]
fn null_or_foreign_component_in_every_function() {
    let a = api();
    let mut zeros = vec![0u64; 64];
    for c in [ptr::null_mut(), zeros.as_mut_ptr() as fmi2Component] {
        let mut st: fmi2FMUstate = ptr::null_mut();
        let mut r = 0.0;
        let mut n = 0usize;
        let mut i = 0;
        let mut s = fmi2OK;
        let mut str_ = ptr::null();
        let mut buf = [0u8; 16];
        let vr = [0u32];
        // SAFETY: the FMU must recognise that `c` is not one of its instances.
        let got = unsafe {
            [
                ("SetDebugLogging", (a.SetDebugLogging)(c, 1, 0, ptr::null())),
                ("SetupExperiment", (a.SetupExperiment)(c, 0, 0.0, 0.0, 0, 0.0)),
                ("EnterInitializationMode", (a.EnterInitializationMode)(c)),
                ("ExitInitializationMode", (a.ExitInitializationMode)(c)),
                ("Terminate", (a.Terminate)(c)),
                ("Reset", (a.Reset)(c)),
                ("GetReal", (a.GetReal)(c, vr.as_ptr(), 1, &mut r)),
                ("GetInteger", (a.GetInteger)(c, vr.as_ptr(), 1, &mut i)),
                ("GetBoolean", (a.GetBoolean)(c, vr.as_ptr(), 1, &mut i)),
                ("GetString", (a.GetString)(c, vr.as_ptr(), 1, &mut str_)),
                ("SetReal", (a.SetReal)(c, vr.as_ptr(), 1, &r)),
                ("SetInteger", (a.SetInteger)(c, vr.as_ptr(), 1, &i)),
                ("SetBoolean", (a.SetBoolean)(c, vr.as_ptr(), 1, &i)),
                ("SetString", (a.SetString)(c, vr.as_ptr(), 1, &str_)),
                ("GetFMUstate", (a.GetFMUstate)(c, &mut st)),
                ("SetFMUstate", (a.SetFMUstate)(c, st)),
                ("FreeFMUstate", (a.FreeFMUstate)(c, &mut st)),
                ("SerializedFMUstateSize", (a.SerializedFMUstateSize)(c, st, &mut n)),
                ("SerializeFMUstate", (a.SerializeFMUstate)(c, st, buf.as_mut_ptr() as *mut _, 16)),
                ("DeSerializeFMUstate", (a.DeSerializeFMUstate)(c, buf.as_ptr() as *const _, 16, &mut st)),
                (
                    "GetDirectionalDerivative",
                    (a.GetDirectionalDerivative)(c, vr.as_ptr(), 1, vr.as_ptr(), 1, &r, &mut r),
                ),
                ("SetRealInputDerivatives", (a.SetRealInputDerivatives)(c, vr.as_ptr(), 1, &i, &r)),
                ("GetRealOutputDerivatives", (a.GetRealOutputDerivatives)(c, vr.as_ptr(), 1, &i, &mut r)),
                ("DoStep", (a.DoStep)(c, 0.0, 1e-3, 1)),
                ("CancelStep", (a.CancelStep)(c)),
                ("GetStatus", (a.GetStatus)(c, FMI2_DO_STEP_STATUS, &mut s)),
                ("GetRealStatus", (a.GetRealStatus)(c, FMI2_LAST_SUCCESSFUL_TIME, &mut r)),
                ("GetIntegerStatus", (a.GetIntegerStatus)(c, 0, &mut i)),
                ("GetBooleanStatus", (a.GetBooleanStatus)(c, FMI2_TERMINATED, &mut i)),
                ("GetStringStatus", (a.GetStringStatus)(c, FMI2_PENDING_STATUS, &mut str_)),
            ]
        };
        assert_eq!(got.len(), 30);
        for (name, status) in got {
            assert_eq!(status, fmi2Error, "fmi2{name} with component {c:?}");
        }
        assert!(st.is_null(), "no state was created for a NULL component");
        // SAFETY: must be a no-op for something that is not an instance.
        unsafe { (a.FreeInstance)(c) };
    }
    assert!(zeros.iter().all(|&z| z == 0), "a foreign pointer was written through");
    // The library is still fine.
    let i = Inst::new(Model::Plant);
    i.init(0.0, None);
    i.step(H);
}

#[test]
fn instantiate_refusals() {
    let base = Args::new(Model::Plant);
    let refused: Vec<(&str, Args, &str)> = vec![
        ("GUID NULL", Args { guid: None, ..base.clone() }, "fmuGUID is NULL"),
        ("instance name NULL", Args { name: None, ..base.clone() }, "instanceName"),
        ("instance name empty", Args { name: Some(String::new()), ..base.clone() }, "instanceName"),
        ("fmuType 7", Args { fmu_type: 7, ..base.clone() }, "fmuType"),
        (
            "GUID all zeros",
            Args { guid: Some("{00000000-0000-0000-0000-000000000000}".into()), ..base.clone() },
            "{00000000-0000-0000-0000-000000000000}",
        ),
        (
            "foreign GUID (Reference-FMUs BouncingBall)",
            Args { guid: Some("{1AE5E10D-9521-4DE3-80B9-D0EAAA7D5AF1}".into()), ..base.clone() },
            "is not one of this binary's models",
        ),
        ("GUID empty", Args { guid: Some(String::new()), ..base.clone() }, "fmuGUID"),
        (
            "GUID with a trailing space",
            Args { guid: Some(format!("{} ", Model::Plant.guid())), ..base.clone() },
            "is not one of this binary's models",
        ),
        (
            "remote resource host",
            Args { resources: Some("file://server/share/resources".into()), ..base.clone() },
            "remote host",
        ),
        (
            "resource location not a URI",
            Args { resources: Some("http://example.com/r".into()), ..base.clone() },
            "not a file URI",
        ),
    ];
    // Model Exchange: the plant only; the other models refuse it with a message.
    let me = Args { fmu_type: FMI2_MODEL_EXCHANGE, ..Args::new(Model::Controller) };
    let msgs = instantiate_with(api(), Model::Controller, &me).err().expect("ModelExchange controller");
    assert!(msgs.iter().any(|m| m.text.contains("supports only Co-Simulation")), "{}", describe(&msgs));
    assert!(instantiate_with(api(), Model::Plant, &Args { fmu_type: FMI2_MODEL_EXCHANGE, ..base.clone() })
        .is_ok());
    for (what, args, needle) in &refused {
        let r = instantiate_with(api(), Model::Plant, args);
        let msgs = match r {
            Ok(_) => panic!("fmi2Instantiate with {what} returned an instance"),
            Err(m) => m,
        };
        assert!(
            msgs.iter()
                .any(|m| m.text.contains(needle) && m.status == fmi2Error as c_int && m.format == "%s"),
            "fmi2Instantiate with {what}: no error message containing {needle:?}: {}",
            describe(&msgs)
        );
        // The library is still usable.
        Inst::new(Model::Plant).init(0.0, None);
    }
    // Every model's GUID instantiates only its own model; another model's GUID gives that one.
    for m in Model::ALL {
        let i = Inst::new(m).pid();
        i.init(0.0, None);
        let (s, v) = i.get_real(&m.outputs());
        i.ok(s, "outputs");
        assert_eq!(v.len(), m.outputs().len());
    }
    // functions = NULL: nowhere to log, but no crash and no instance.
    let name = c"x";
    let guid = std::ffi::CString::new(Model::Plant.guid()).unwrap();
    // SAFETY: the FMU must check the NULL callback struct.
    let c = unsafe {
        (api().Instantiate)(name.as_ptr(), FMI2_CO_SIMULATION, guid.as_ptr(), ptr::null(), ptr::null(), 0, 0)
    };
    assert!(c.is_null(), "fmi2Instantiate with functions = NULL returned an instance");
    // logger = NULL: a valid instance that never calls the logger.
    let quiet = Inst::with(Model::Plant, &Args { with_logger: false, logging_on: true, ..base.clone() });
    assert_eq!(quiet.do_step(0.0, H), fmi2Error);
    quiet.init(0.0, None);
    quiet.step(H);
}

/// A resource location that is not valid UTF-8 must not be silently replaced by "no
/// resources" (the compiled start values): it is refused with a message.
#[test]
fn instantiate_refuses_a_resource_location_that_is_not_utf8() {
    let log = Box::<Log>::default();
    let cb = callbacks(&log);
    let guid = std::ffi::CString::new(Model::Plant.guid()).unwrap();
    let res = std::ffi::CString::new(b"file:///tmp/r\xff\xfe/resources".to_vec()).unwrap();
    // SAFETY: valid NUL-terminated strings and callbacks.
    let c = unsafe {
        (api().Instantiate)(c"p".as_ptr(), FMI2_CO_SIMULATION, guid.as_ptr(), res.as_ptr(), &cb, 0, 1)
    };
    let msgs = log.take();
    if !c.is_null() {
        // SAFETY: a live instance.
        unsafe { (api().FreeInstance)(c) };
    }
    assert!(c.is_null(), "a non-UTF-8 fmuResourceLocation was accepted; log: {}", describe(&msgs));
    assert!(msgs.iter().any(|m| m.status == fmi2Error as c_int), "{}", describe(&msgs));
}

/// Changes the start values and the tunable parameters before and during the run, so a
/// reset that forgot to restore them would show.
fn perturb(i: &Inst, st: St) {
    match (i.model, st) {
        (Model::Plant, St::Error) => {} // `in_state` set mass = 1e-3 already
        (Model::Plant, _) => i.ok(
            i.set_real(&[plant::vr::MASS, plant::vr::DISTURBANCE_AMPLITUDE], &[12.0, 0.03]),
            "plant params",
        ),
        (Model::Trajectory, _) => i.ok(i.set_integer(&[traj::vr::CYCLES], &[3]), "cycles"),
        (Model::Controller, _) => i.ok(
            // PID's design parameter and the nominal gain of SMC, FOSTA and ANN-FSA.
            i.set_real(&[ctrl::vr::PID_CROSSOVER_FREQUENCY, ctrl::vr::B_NOMINAL], &[20.0, 3.5]),
            "crossover, B_nominal",
        ),
        (Model::Testbed, _) => unreachable!("the testbed is not in this matrix"),
    }
}

#[test]
fn reset_from_every_state_then_a_run_equals_a_fresh_instance() {
    let n = 300;
    for (m, alg) in variants(&Model::ALL) {
        let fresh = normal_run(&Inst::new(m).with_algorithm(alg), n);
        let mut states = vec![St::Instantiated, St::InitMode, St::StepComplete, St::Terminated];
        if m != Model::Trajectory {
            states.push(St::Error);
        }
        for st in states {
            let i = Inst::logging(m).with_algorithm(alg);
            perturb(&i, st);
            if st == St::Error && m == Model::Plant {
                i.ok(i.set_real(&[plant::vr::MASS], &[1e-3]), "mass");
            }
            match st {
                St::Instantiated => {}
                St::InitMode => {
                    i.ok(i.setup(0.5, Some(2.0)), "setup");
                    i.ok(i.enter(), "enter");
                }
                _ => {
                    i.init(0.25, None);
                    run_steps_from(&i, 0.25, 20);
                    if m == Model::Plant {
                        i.ok(i.set_real(&[plant::vr::DISTURBANCE_AMPLITUDE], &[0.05]), "tunable");
                    }
                    run_steps_from(&i, i.time(), 5);
                    if st == St::Terminated {
                        i.ok(i.terminate(), "terminate");
                    }
                    if st == St::Error {
                        force_error(&i);
                    }
                }
            }
            i.expect(fmi2OK, "", &format!("fmi2Reset in {st:?}"), |i| i.reset());
            let again = normal_run(&i, n);
            assert_eq!(
                first_difference(&fresh, &again),
                None,
                "{}: the run after fmi2Reset in {st:?} differs from a fresh instance's",
                variant_id(m, alg)
            );
            // And once more: reset after a complete run.
            i.ok(i.reset(), "second reset");
            assert_eq!(
                first_difference(&fresh, &normal_run(&i, n)),
                None,
                "{}: second reset",
                variant_id(m, alg)
            );
        }
    }
}

fn run_steps_from(i: &Inst, t0: f64, n: usize) {
    let mut t = t0;
    for k in 0..n {
        drive(i, k);
        i.ok(i.do_step(t, H), "doStep");
        t += H;
    }
}

#[test]
fn error_state_after_a_failed_step() {
    for (m, alg) in variants(&[Model::Plant, Model::Controller]) {
        let i = in_state(m, alg, St::Error);
        // Allowed: get values, get a state, reset.
        let (s, v) = i.get_real(&m.outputs());
        i.ok(s, "fmi2GetReal in Error");
        assert_eq!(v.len(), m.outputs().len());
        i.expect(fmi2Error, "must not be called in state Error", "doStep in Error", |i| i.do_step(T3, H));
        i.expect(fmi2Error, "must not be called in state Error", "SetReal in Error", |i| {
            i.set_real(&[0], &[0.0])
        });
        i.expect(fmi2OK, "", "reset from Error", |i| i.reset());
        i.expect(fmi2OK, "", &format!("{}: a run after the reset", variant_id(m, alg)), |i| {
            i.reapply();
            i.init(0.0, None);
            i.do_step(0.0, H)
        });
    }
}

#[test]
fn cancel_step_is_refused_in_every_state() {
    for st in [St::Instantiated, St::InitMode, St::StepComplete, St::Terminated, St::Error] {
        let i = in_state(Model::Plant, 0, st);
        i.expect(fmi2Error, "fmi2CancelStep", &format!("fmi2CancelStep in {st:?}"), |i| unsafe {
            (i.api.CancelStep)(i.c)
        });
        still_usable(&i, st);
    }
}
