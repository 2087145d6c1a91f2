//! Misuse of the FMI 3.0 functions through dlopen: NULL for every pointer argument,
//! unknown and mistyped value references, calls in the wrong state, NaN and bad steps,
//! fmi3Boolean as a one-byte C bool, the refused interfaces and types. Every misuse
//! returns fmi3Error (never crashes), logs a message naming the problem, and leaves the
//! instance in Terminated, from which fmi3Reset recovers it (FMI 3.0, section 2.3.1).

mod common3;

use common3::*;
use std::cell::Cell;
use std::ffi::{c_void, CString};
use std::ptr;

fn meta(id: &str) -> &'static ModelMeta {
    ModelMeta::by_identifier(id).unwrap()
}

thread_local! {
    static CASES: Cell<usize> = const { Cell::new(0) };
    /// The state the matrix is testing in (see `at`); `refused` returns the instance to it.
    static STATE: Cell<u8> = const { Cell::new(0) };
}

/// Asserts a refusal: fmi3Error and a logged error containing `needle`; then checks that
/// the instance is in Terminated (fmi3DoStep refused), resets it and brings it back to the
/// state of the last `at`.
fn refused(i: &Inst3, status: fmi3Status, needle: &str) {
    CASES.with(|c| c.set(c.get() + 1));
    let text = i.log.text();
    assert_eq!(status, fmi3Error, "expected fmi3Error for {needle:?}; log: {text}");
    assert!(text.contains(needle), "the log does not mention {needle:?}:\n{text}");
    assert!(
        i.log
            .messages
            .lock()
            .unwrap()
            .iter()
            .any(|m| m.status == fmi3Error as i32 && m.category == "logStatusError"),
        "no message with status fmi3Error"
    );
    let (s, _) = i.step(0.0, 1e-3);
    assert_eq!(s, fmi3Error, "after an error the instance must be in Terminated");
    assert!(i.log.text().contains("must not be called in state Terminated"), "{}", i.log.text());
    assert_eq!(unsafe { (api3().Reset)(i.c) }, fmi3OK);
    i.log.take();
    at(i, STATE.with(|s| s.get()));
}

/// An instance of the controller in state `state`: 0 Instantiated, 1 InitializationMode,
/// 2 StepMode, 3 Terminated.
fn at(i: &Inst3, state: u8) {
    STATE.with(|s| s.set(state));
    let api = api3();
    assert_eq!(unsafe { (api.Reset)(i.c) }, fmi3OK);
    unsafe {
        if state >= 1 {
            assert_eq!((api.EnterInitializationMode)(i.c, 0, 0.0, 0.0, 0, 0.0), fmi3OK);
        }
        if state >= 2 {
            assert!(matches!((api.ExitInitializationMode)(i.c), fmi3OK | fmi3Warning));
        }
        if state >= 3 {
            assert_eq!((api.Terminate)(i.c), fmi3OK);
        }
    }
    i.log.take();
}

#[test]
fn misuse_matrix() {
    let api = api3();
    let ctrl = meta("WaferStageController");
    let i = Inst3::new(ctrl, "misuse");
    let x = [0.0f64; 4];
    let mut y = [0.0f64; 4];
    let vr = [i.vr("current")];
    let nul_vr: *const u32 = ptr::null();
    unsafe {
        // ---- NULL arrays with a non-zero length, for every typed accessor.
        at(&i, 2);
        refused(&i, (api.GetFloat64)(i.c, nul_vr, 1, y.as_mut_ptr(), 1), "valueReferences[] is NULL");
        refused(&i, (api.GetFloat64)(i.c, vr.as_ptr(), 1, ptr::null_mut(), 1), "values[] is NULL");
        refused(&i, (api.SetFloat64)(i.c, nul_vr, 1, x.as_ptr(), 1), "valueReferences[] is NULL");
        refused(&i, (api.SetFloat64)(i.c, vr.as_ptr(), 1, ptr::null(), 1), "values[] is NULL");
        let mut n32 = [0i32];
        let mut n64 = [0i64];
        let mut b = [0u8];
        refused(&i, (api.GetInt32)(i.c, nul_vr, 1, n32.as_mut_ptr(), 1), "valueReferences[] is NULL");
        refused(&i, (api.GetInt64)(i.c, vr.as_ptr(), 1, ptr::null_mut(), 1), "values[] is NULL");
        refused(&i, (api.GetBoolean)(i.c, vr.as_ptr(), 1, ptr::null_mut(), 1), "values[] is NULL");
        refused(&i, (api.SetInt32)(i.c, nul_vr, 1, n32.as_ptr(), 1), "valueReferences[] is NULL");
        refused(&i, (api.SetInt64)(i.c, vr.as_ptr(), 1, ptr::null(), 1), "values[] is NULL");
        refused(&i, (api.SetBoolean)(i.c, vr.as_ptr(), 1, ptr::null(), 1), "values[] is NULL");
        refused(&i, (api.GetString)(i.c, vr.as_ptr(), 1, ptr::null_mut(), 1), "values[] is NULL");
        refused(&i, (api.SetString)(i.c, nul_vr, 1, ptr::null(), 1), "valueReferences[] is NULL");
        let mut sizes = [0usize];
        refused(
            &i,
            (api.GetBinary)(i.c, vr.as_ptr(), 1, ptr::null_mut(), ptr::null_mut(), 1),
            "valueSizes[] is NULL",
        );
        refused(&i, (api.SetBinary)(i.c, vr.as_ptr(), 1, sizes.as_ptr(), ptr::null(), 1), "values[] is NULL");
        refused(&i, (api.GetClock)(i.c, vr.as_ptr(), 1, ptr::null_mut()), "values[] is NULL");
        refused(&i, (api.SetClock)(i.c, nul_vr, 1, b.as_ptr()), "valueReferences[] is NULL");
        // nValues must match the scalar value references.
        refused(&i, (api.GetFloat64)(i.c, vr.as_ptr(), 1, y.as_mut_ptr(), 2), "nValues = 2");
        refused(&i, (api.SetFloat64)(i.c, vr.as_ptr(), 1, x.as_ptr(), 0), "nValues = 0");

        // ---- NULL output pointers of the other functions.
        let (mut e, mut t, mut er, mut last) = (0u8, 0u8, 0u8, 0.0f64);
        refused(
            &i,
            (api.DoStep)(i.c, 0.0, 1e-3, 1, ptr::null_mut(), &mut t, &mut er, &mut last),
            "eventHandlingNeeded is NULL",
        );
        at(&i, 2);
        refused(
            &i,
            (api.DoStep)(i.c, 0.0, 1e-3, 1, &mut e, ptr::null_mut(), &mut er, &mut last),
            "terminateSimulation is NULL",
        );
        at(&i, 2);
        refused(
            &i,
            (api.DoStep)(i.c, 0.0, 1e-3, 1, &mut e, &mut t, ptr::null_mut(), &mut last),
            "earlyReturn is NULL",
        );
        at(&i, 2);
        refused(
            &i,
            (api.DoStep)(i.c, 0.0, 1e-3, 1, &mut e, &mut t, &mut er, ptr::null_mut()),
            "lastSuccessfulTime is NULL",
        );
        refused(&i, (api.GetFMUState)(i.c, ptr::null_mut()), "FMUState is NULL");
        refused(&i, (api.SetFMUState)(i.c, ptr::null_mut()), "FMUstate is NULL");
        refused(&i, (api.FreeFMUState)(i.c, ptr::null_mut()), "FMUState is NULL");
        let mut st: fmi3FMUState = ptr::null_mut();
        assert_eq!((api.GetFMUState)(i.c, &mut st), fmi3OK);
        refused(&i, (api.SerializedFMUStateSize)(i.c, st, ptr::null_mut()), "size is NULL");
        refused(&i, (api.SerializeFMUState)(i.c, st, ptr::null_mut(), 100), "serializedState is NULL");
        refused(&i, (api.SerializedFMUStateSize)(i.c, ptr::null_mut(), &mut sizes[0]), "is NULL");
        let mut small = [0u8; 4];
        refused(&i, (api.SerializeFMUState)(i.c, st, small.as_mut_ptr(), 4), "the buffer holds 4 bytes");
        refused(&i, (api.DeserializeFMUState)(i.c, ptr::null(), 10, &mut st), "serializedState is NULL");
        refused(&i, (api.DeserializeFMUState)(i.c, small.as_ptr(), 4, ptr::null_mut()), "FMUState is NULL");
        refused(&i, (api.DeserializeFMUState)(i.c, small.as_ptr(), 4, &mut st), "serialized FMU state");
        assert_eq!((api.FreeFMUState)(i.c, &mut st), fmi3OK);
        let fake = 0x1000 as fmi3FMUState;
        refused(&i, (api.SetFMUState)(i.c, fake), "not a live state");
        refused(
            &i,
            (api.GetNumberOfVariableDependencies)(i.c, vr[0], ptr::null_mut()),
            "nDependencies is NULL",
        );
        refused(
            &i,
            (api.GetVariableDependencies)(
                i.c,
                vr[0],
                ptr::null_mut(),
                ptr::null_mut(),
                ptr::null_mut(),
                ptr::null_mut(),
                1,
            ),
            "is NULL",
        );
        refused(&i, (api.SetDebugLogging)(i.c, 1, 1, ptr::null()), "categories[] is NULL");
        let nul_cat: [fmi3String; 1] = [ptr::null()];
        refused(&i, (api.SetDebugLogging)(i.c, 1, 1, nul_cat.as_ptr()), "categories[0] is NULL");
        let bad = CString::new("logNothing").unwrap();
        refused(&i, (api.SetDebugLogging)(i.c, 1, 1, [bad.as_ptr()].as_ptr()), "unknown log category");
        at(&i, 2);
        refused(
            &i,
            (api.GetDirectionalDerivative)(i.c, nul_vr, 1, vr.as_ptr(), 1, x.as_ptr(), 1, y.as_mut_ptr(), 1),
            "unknowns[] is NULL",
        );
        at(&i, 2);
        refused(
            &i,
            (api.GetAdjointDerivative)(
                i.c,
                vr.as_ptr(),
                1,
                vr.as_ptr(),
                1,
                x.as_ptr(),
                1,
                ptr::null_mut(),
                1,
            ),
            "sensitivity[] is NULL",
        );
        at(&i, 2);
        refused(
            &i,
            (api.GetOutputDerivatives)(i.c, vr.as_ptr(), 1, ptr::null(), y.as_mut_ptr(), 1),
            "orders[] is NULL",
        );
        refused(
            &i,
            (api.GetIntervalDecimal)(i.c, vr.as_ptr(), 1, ptr::null_mut(), ptr::null_mut()),
            "intervals[] is NULL",
        );
        refused(
            &i,
            (api.GetShiftFraction)(i.c, vr.as_ptr(), 1, ptr::null_mut(), ptr::null_mut()),
            "counters[] is NULL",
        );
        refused(
            &i,
            (api.SetIntervalFraction)(i.c, nul_vr, 1, ptr::null(), ptr::null()),
            "valueReferences[] is NULL",
        );
        let mut bb = [0u8; 6];
        let mut tt = 0.0;
        refused(
            &i,
            (api.UpdateDiscreteStates)(
                i.c,
                ptr::null_mut(),
                &mut bb[1],
                &mut bb[2],
                &mut bb[3],
                &mut bb[4],
                &mut tt,
            ),
            "discreteStatesNeedUpdate is NULL",
        );
        refused(
            &i,
            (api.UpdateDiscreteStates)(
                i.c,
                &mut bb[0],
                &mut bb[1],
                &mut bb[2],
                &mut bb[3],
                &mut bb[4],
                ptr::null_mut(),
            ),
            "nextEventTime is NULL",
        );

        // ---- Unknown and mistyped value references.
        at(&i, 2);
        for bad in [1u32, 999, 1000 + 200, 4001, u32::MAX] {
            refused(
                &i,
                (api.GetFloat64)(i.c, [bad].as_ptr(), 1, y.as_mut_ptr(), 1),
                &format!("unknown value reference {bad}"),
            );
            at(&i, 2);
        }
        // The clock is no Float64.
        refused(
            &i,
            (api.GetFloat64)(i.c, [fmi3_vr::clock(0)].as_ptr(), 1, y.as_mut_ptr(), 1),
            "value reference 4000 is the clock sample; use fmi3GetClock or fmi3SetClock",
        );
        at(&i, 2);
        let alg = i.vr("algorithm");
        let ff = i.vr("pid_feedforward");
        refused(
            &i,
            (api.GetInt32)(i.c, [alg].as_ptr(), 1, n32.as_mut_ptr(), 1),
            "an Enumeration variable; use fmi3GetInt64",
        );
        refused(&i, (api.GetFloat64)(i.c, [ff].as_ptr(), 1, y.as_mut_ptr(), 1), "a Boolean variable");
        refused(&i, (api.GetInt64)(i.c, [vr[0]].as_ptr(), 1, n64.as_mut_ptr(), 1), "a Float64 variable");
        refused(&i, (api.GetBoolean)(i.c, [fmi3_vr::TIME].as_ptr(), 1, b.as_mut_ptr(), 1), "is time");
        refused(&i, (api.SetFloat64)(i.c, [fmi3_vr::TIME].as_ptr(), 1, x.as_ptr(), 1), "it cannot be set");
        refused(
            &i,
            (api.GetFloat32)(i.c, vr.as_ptr(), 1, [0f32].as_mut_ptr(), 1),
            "has no Float32 variables",
        );
        refused(&i, (api.SetUInt8)(i.c, vr.as_ptr(), 1, [0u8].as_ptr(), 1), "has no UInt8 variables");
        refused(
            &i,
            (api.GetString)(i.c, [77u32].as_ptr(), 1, [ptr::null()].as_mut_ptr(), 1),
            "has no String variables",
        );
        refused(&i, (api.GetClock)(i.c, vr.as_ptr(), 1, b.as_mut_ptr()), "a Float64 variable, not a clock");
        // A refused call changes nothing: the first value reference was valid.
        let inputs = [i.vr("position_measured"), 5];
        refused(
            &i,
            (api.SetFloat64)(i.c, inputs.as_ptr(), 2, [1.0, 2.0].as_ptr(), 2),
            "unknown value reference 5",
        );

        // ---- Variable dependencies.
        at(&i, 2);
        let mut n = 9usize;
        assert_eq!((api.GetNumberOfVariableDependencies)(i.c, vr[0], &mut n), fmi3OK);
        // No direct feedthrough: an output depends on its clock only.
        assert_eq!(n, 1, "outputs depend on the clock sample only");
        let (mut e1, mut v1, mut e2, mut k1) = ([9usize], [0u32], [9usize], [0i32]);
        assert_eq!(
            (api.GetVariableDependencies)(
                i.c,
                vr[0],
                e1.as_mut_ptr(),
                v1.as_mut_ptr(),
                e2.as_mut_ptr(),
                k1.as_mut_ptr(),
                1
            ),
            fmi3OK
        );
        assert_eq!((v1[0], k1[0], e1[0], e2[0]), (fmi3_vr::clock(0), 5, 0, 0), "sample, fmi3Dependent");
        refused(
            &i,
            (api.GetNumberOfVariableDependencies)(i.c, i.vr("position_measured"), &mut n),
            "an input variable",
        );
        at(&i, 2);
        let (mut a, mut bv, mut cc, mut k) = ([0usize; 2], [0u32; 2], [0usize; 2], [0i32; 2]);
        refused(
            &i,
            (api.GetVariableDependencies)(
                i.c,
                vr[0],
                a.as_mut_ptr(),
                bv.as_mut_ptr(),
                cc.as_mut_ptr(),
                k.as_mut_ptr(),
                2,
            ),
            "nDependencies = 2",
        );

        // ---- Wrong states (the FMI 3.0 state machine).
        for state in [1u8, 2, 3] {
            at(&i, state);
            refused(
                &i,
                (api.EnterInitializationMode)(i.c, 0, 0.0, 0.0, 0, 0.0),
                "fmi3EnterInitializationMode must not be called in state",
            );
        }
        for state in [0u8, 2, 3] {
            at(&i, state);
            refused(
                &i,
                (api.ExitInitializationMode)(i.c),
                "fmi3ExitInitializationMode must not be called in state",
            );
        }
        for state in [0u8, 1, 3] {
            at(&i, state);
            let (s, _) = i.step(0.0, 1e-3);
            refused(&i, s, "fmi3DoStep must not be called in state");
        }
        for state in [0u8, 1, 3] {
            at(&i, state);
            refused(&i, (api.Terminate)(i.c), "fmi3Terminate must not be called in state");
        }
        // The allowed states are FMI 3.0's (no Error, no StepFailed: a failed call leaves
        // the instance in Terminated).
        at(&i, 0);
        let status = (api.Terminate)(i.c);
        assert!(i.log.text().ends_with("; allowed in: StepMode"), "{}", i.log.text());
        refused(&i, status, "fmi3Terminate must not be called in state Instantiated; allowed in: StepMode");
        at(&i, 3);
        refused(
            &i,
            (api.SetFloat64)(i.c, [i.vr("position_measured")].as_ptr(), 1, x.as_ptr(), 1),
            "must not be called in state Terminated",
        );
        at(&i, 2);
        refused(
            &i,
            i.set_f64(&[i.vr("sample_period")], &[2e-3]),
            "it is a fixed parameter, settable only before fmi3ExitInitializationMode",
        );
        at(&i, 2);
        refused(&i, i.set_i64(&[alg], &[1]), "cannot be set in state StepMode");
        at(&i, 2);
        refused(&i, (api.EnterEventMode)(i.c), "instantiated with eventModeUsed = false");
        at(&i, 1);
        refused(&i, (api.EnterStepMode)(i.c), "instantiated with eventModeUsed = false");
        refused(&i, (api.EnterConfigurationMode)(i.c), "no structural parameters");
        refused(&i, (api.ExitConfigurationMode)(i.c), "never in Configuration Mode");
        refused(&i, (api.EvaluateDiscreteStates)(i.c), "providesEvaluateDiscreteStates");
        // Getters serve the start values in Instantiated (FMI 3.0), setters work there.
        at(&i, 0);
        assert_eq!((api.GetInt64)(i.c, [alg].as_ptr(), 1, n64.as_mut_ptr(), 1), fmi3OK);
        assert_eq!(n64[0], 4);

        // ---- NaN, infinities and bad steps.
        at(&i, 0);
        refused(&i, i.set_f64(&[i.vr("sample_period")], &[f64::NAN]), "is not finite");
        refused(&i, i.set_f64(&[i.vr("sample_period")], &[-1.0]), "out of range");
        refused(&i, i.set_i64(&[alg], &[7]), "algorithm = 7 is out of range");
        refused(&i, i.set_i64(&[alg], &[1 << 40]), "is out of range");
        refused(&i, (api.EnterInitializationMode)(i.c, 0, 0.0, f64::NAN, 0, 0.0), "startTime = NaN");
        refused(&i, (api.EnterInitializationMode)(i.c, 1, -1.0, 0.0, 0, 0.0), "tolerance = -1");
        refused(&i, (api.EnterInitializationMode)(i.c, 0, 0.0, 1.0, 1, 0.5), "stopTime = 0.5");
        for (t, h, needle) in [
            (f64::NAN, 1e-3, "currentCommunicationPoint = NaN"),
            (0.0, f64::NAN, "communicationStepSize = NaN"),
            (0.0, 0.0, "communicationStepSize = 0"),
            (0.0, -1e-3, "communicationStepSize = -0.001"),
            (0.0, f64::INFINITY, "communicationStepSize = inf"),
            (0.5, 1e-3, "expected currentCommunicationPoint"),
        ] {
            at(&i, 2);
            let (s, _) = i.step(t, h);
            refused(&i, s, needle);
        }
        at(&i, 2);
        refused(&i, i.set_f64(&[i.vr("position_measured")], &[f64::INFINITY]), "is not finite");
        // A stop time bounds the steps.
        at(&i, 0);
        assert_eq!((api.EnterInitializationMode)(i.c, 0, 0.0, 0.0, 1, 2e-3), fmi3OK);
        assert!(matches!((api.ExitInitializationMode)(i.c), fmi3OK | fmi3Warning));
        let (s, _) = i.step(0.0, 5e-3);
        refused(&i, s, "goes past the stop time");

        // ---- fmi3Boolean: one byte per value; any non-zero byte is true.
        at(&i, 0);
        let mut buf = [0xAAu8; 3];
        assert_eq!((api.GetBoolean)(i.c, [ff].as_ptr(), 1, buf.as_mut_ptr().add(1), 1), fmi3OK);
        assert_eq!(buf, [0xAA, 0, 0xAA], "GetBoolean wrote outside its one byte");
        assert_eq!((api.SetBoolean)(i.c, [ff].as_ptr(), 1, [2u8].as_ptr(), 1), fmi3OK);
        assert_eq!((api.GetBoolean)(i.c, [ff].as_ptr(), 1, buf.as_mut_ptr().add(1), 1), fmi3OK);
        assert_eq!(buf, [0xAA, 1, 0xAA], "a non-zero byte is true and reads back as 1");
        assert_eq!((api.SetBoolean)(i.c, [ff, ff].as_ptr(), 2, [1u8, 0].as_ptr(), 2), fmi3OK);
        assert_eq!((api.GetBoolean)(i.c, [ff].as_ptr(), 1, buf.as_mut_ptr(), 1), fmi3OK);
        assert_eq!(buf[0], 0);

        // ---- Model Exchange functions are refused.
        let mut m = 0usize;
        let c = i.c;
        let (yp, mp, bp): (*mut f64, *mut usize, *mut u8) = (y.as_mut_ptr(), &mut m, bb.as_mut_ptr());
        let calls: Vec<(Box<dyn Fn() -> fmi3Status>, &str)> = vec![
            (Box::new(|| (api.EnterContinuousTimeMode)(c)), "fmi3EnterContinuousTimeMode"),
            (Box::new(|| (api.CompletedIntegratorStep)(c, 1, bp, bp.add(1))), "fmi3CompletedIntegratorStep"),
            (Box::new(|| (api.SetTime)(c, 0.0)), "fmi3SetTime"),
            (Box::new(|| (api.SetContinuousStates)(c, x.as_ptr(), 1)), "fmi3SetContinuousStates"),
            (Box::new(|| (api.GetContinuousStateDerivatives)(c, yp, 1)), "fmi3GetContinuousStateDerivatives"),
            (Box::new(|| (api.GetEventIndicators)(c, yp, 1)), "fmi3GetEventIndicators"),
            (Box::new(|| (api.GetContinuousStates)(c, yp, 1)), "fmi3GetContinuousStates"),
            (Box::new(|| (api.GetNominalsOfContinuousStates)(c, yp, 1)), "fmi3GetNominalsOfContinuousStates"),
            (Box::new(|| (api.GetNumberOfEventIndicators)(c, mp)), "fmi3GetNumberOfEventIndicators"),
            (Box::new(|| (api.GetNumberOfContinuousStates)(c, mp)), "fmi3GetNumberOfContinuousStates"),
            (Box::new(|| (api.ActivateModelPartition)(c, 0, 0.0)), "fmi3ActivateModelPartition"),
        ];
        for (call, f) in calls {
            refused(&i, call(), &format!("{f}: a "));
        }
    }
    let cases = CASES.with(|c| c.get());
    eprintln!("{cases} refused calls checked");
    assert!(cases >= 100, "{cases}");
}

#[test]
fn null_and_foreign_instances_are_refused_without_a_crash() {
    let api = api3();
    let null: fmi3Instance = ptr::null_mut();
    let mut cases = 0;
    unsafe {
        let mut y = [0.0f64];
        let (mut e, mut t, mut er, mut last) = (0u8, 0u8, 0u8, 0.0);
        for s in [
            (api.SetDebugLogging)(null, 1, 0, ptr::null()),
            (api.EnterInitializationMode)(null, 0, 0.0, 0.0, 0, 0.0),
            (api.ExitInitializationMode)(null),
            (api.EnterEventMode)(null),
            (api.Terminate)(null),
            (api.Reset)(null),
            (api.GetFloat64)(null, ptr::null(), 0, y.as_mut_ptr(), 0),
            (api.SetFloat64)(null, ptr::null(), 0, y.as_ptr(), 0),
            (api.GetInt64)(null, ptr::null(), 0, ptr::null_mut(), 0),
            (api.GetFMUState)(null, ptr::null_mut()),
            (api.DoStep)(null, 0.0, 1e-3, 1, &mut e, &mut t, &mut er, &mut last),
            (api.EnterStepMode)(null),
            (api.SetTime)(null, 0.0),
            (api.EnterConfigurationMode)(null),
        ] {
            assert_eq!(s, fmi3Error);
            cases += 1;
        }
        (api.FreeInstance)(null);

        // An FMI 2.0 instance is refused by the FMI 3.0 functions (and the reverse).
        let ctrl = meta("WaferStageController");
        let lib = libloading::Library::new(lib_path()).unwrap();
        type Inst2 = unsafe extern "C" fn(
            *const i8,
            i32,
            *const i8,
            *const i8,
            *const wafer_fmu::fmi2::types::fmi2CallbackFunctions,
            i32,
            i32,
        ) -> *mut c_void;
        let inst2: libloading::Symbol<Inst2> = lib.get(b"fmi2Instantiate\0").unwrap();
        let free2: libloading::Symbol<unsafe extern "C" fn(*mut c_void)> =
            lib.get(b"fmi2FreeInstance\0").unwrap();
        let reset2: libloading::Symbol<unsafe extern "C" fn(*mut c_void) -> i32> =
            lib.get(b"fmi2Reset\0").unwrap();
        let cb = wafer_fmu::fmi2::types::fmi2CallbackFunctions {
            logger: None,
            allocateMemory: None,
            freeMemory: None,
            stepFinished: None,
            componentEnvironment: ptr::null_mut(),
        };
        let name = CString::new("two").unwrap();
        let guid = CString::new(ctrl.guid).unwrap();
        let c2 = inst2(name.as_ptr(), 1, guid.as_ptr(), ptr::null(), &cb, 0, 0);
        assert!(!c2.is_null());
        assert_eq!((api.Reset)(c2), fmi3Error);
        let i3 = Inst3::new(ctrl, "three");
        assert_eq!(reset2(i3.c), 3, "fmi2Reset accepted an FMI 3.0 instance");
        assert!(i3.log.text().contains("created by the FMI 3.0 interface"), "{}", i3.log.text());
        free2(c2);
        cases += 2;
    }
    assert!(cases >= 16);
}

#[test]
fn instantiation_misuse_returns_null_with_a_message() {
    let api = api3();
    let ctrl = meta("WaferStageController");
    let name = CString::new("i").unwrap();
    let token = CString::new(ctrl.guid).unwrap();
    let plant = CString::new(meta("WaferStagePlant").guid).unwrap();
    let wrong = CString::new("{00000000-0000-0000-0000-000000000000}").unwrap();
    let relative = CString::new("resources/").unwrap();
    let empty = CString::new("").unwrap();
    let missing = CString::new("/nonexistent/resources/").unwrap();
    let cases: Vec<(fmi3String, fmi3String, fmi3String, u8, usize, &str)> = vec![
        (ptr::null(), token.as_ptr(), ptr::null(), 0, 0, "instanceName is NULL or empty"),
        (empty.as_ptr(), token.as_ptr(), ptr::null(), 0, 0, "instanceName is NULL or empty"),
        (name.as_ptr(), ptr::null(), ptr::null(), 0, 0, "instantiationToken is NULL"),
        (name.as_ptr(), wrong.as_ptr(), ptr::null(), 0, 0, "is not one of this binary's models"),
        (name.as_ptr(), token.as_ptr(), relative.as_ptr(), 0, 0, "is not an absolute path"),
        // The plant has no clocks, so no Event Mode (the controller has).
        (
            name.as_ptr(),
            plant.as_ptr(),
            ptr::null(),
            1,
            0,
            "eventModeUsed = true, but WaferStagePlant has no Event Mode",
        ),
        (name.as_ptr(), token.as_ptr(), ptr::null(), 0, 2, "requiredIntermediateVariables is NULL"),
    ];
    for (n, t, r, event, nreq, needle) in cases {
        let log = Box::<Log3>::default();
        let c = unsafe {
            (api.InstantiateCoSimulation)(
                n,
                t,
                r,
                0,
                0,
                event,
                0,
                ptr::null(),
                nreq,
                &*log as *const Log3 as *mut c_void,
                Some(collect_log3),
                None,
            )
        };
        assert!(c.is_null(), "{needle}");
        assert!(log.text().contains(needle), "{needle}: {}", log.text());
    }
    // A missing resource folder means the compiled start values; no logger is fine.
    let c = unsafe {
        (api.InstantiateCoSimulation)(
            name.as_ptr(),
            token.as_ptr(),
            missing.as_ptr(),
            0,
            0,
            0,
            1,
            ptr::null(),
            0,
            ptr::null_mut(),
            None,
            None,
        )
    };
    assert!(!c.is_null());
    unsafe { (api.FreeInstance)(c) };
    unsafe { (api.FreeInstance)(c) }; // a second free is a no-op
    for me in [true, false] {
        let log = Box::<Log3>::default();
        let env = &*log as *const Log3 as *mut c_void;
        let c = unsafe {
            if me {
                (api.InstantiateModelExchange)(
                    name.as_ptr(),
                    token.as_ptr(),
                    ptr::null(),
                    0,
                    0,
                    env,
                    Some(collect_log3),
                )
            } else {
                // The plant: the controller provides Scheduled Execution
                // (`c_api_fmi3_clocks.rs`), the plant does not.
                (api.InstantiateScheduledExecution)(
                    name.as_ptr(),
                    plant.as_ptr(),
                    ptr::null(),
                    0,
                    0,
                    env,
                    Some(collect_log3),
                    None,
                    None,
                    None,
                )
            }
        };
        assert!(c.is_null());
        assert!(log.text().contains("use fmi3InstantiateCoSimulation"), "{}", log.text());
        assert_eq!(log.take()[0].status, fmi3Error as i32);
    }
}
