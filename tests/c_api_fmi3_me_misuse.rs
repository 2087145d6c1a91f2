//! FMI 3.0 Model Exchange through dlopen: the plant's ME life cycle as an integrator drives
//! it, then every misuse of the ME functions: calls in the wrong state (the standard's
//! state machine), NULL for every pointer argument, wrong array sizes, NaN and infinite
//! states and times, a Co-Simulation instance called with ME functions and an ME instance
//! with Co-Simulation functions, an FMU state of one interface restored into the other, ME
//! instantiation of a model without states. Every misuse returns fmi3Error (never
//! crashes) with a logged error naming the problem, and leaves the instance in Terminated,
//! from which fmi3Reset recovers it (FMI 3.0, section 2.3.1).

mod common3;

use common3::*;
use std::cell::Cell;
use std::ffi::{c_void, CString};
use std::ptr;
use wafer_fmu::description::Causality;

fn meta(id: &str) -> &'static ModelMeta {
    ModelMeta::by_identifier(id).unwrap()
}

/// An FMI 3.0 Model Exchange instance with its log.
struct Me3 {
    c: fmi3Instance,
    log: Box<Log3>,
    meta: &'static ModelMeta,
}

fn instantiate_me(
    meta: &'static ModelMeta,
    name: Option<&str>,
    resources: Option<&str>,
) -> (fmi3Instance, Box<Log3>) {
    let log = Box::<Log3>::default();
    let n = name.map(|n| CString::new(n).unwrap());
    let token = CString::new(meta.guid).unwrap();
    let res = resources.map(|r| CString::new(r).unwrap());
    // SAFETY: valid strings or NULL; the log outlives the instance.
    let c = unsafe {
        (api3().InstantiateModelExchange)(
            n.as_ref().map_or(ptr::null(), |n| n.as_ptr()),
            token.as_ptr(),
            res.as_ref().map_or(ptr::null(), |r| r.as_ptr()),
            0,
            1,
            &*log as *const Log3 as *mut c_void,
            Some(collect_log3),
        )
    };
    (c, log)
}

impl Me3 {
    fn new() -> Me3 {
        let meta = meta("WaferStagePlant");
        let (c, log) = instantiate_me(meta, Some("me3"), None);
        assert!(!c.is_null(), "fmi3InstantiateModelExchange failed: {}", log.text());
        Me3 { c, log, meta }
    }

    fn vr(&self, name: &str) -> u32 {
        self.meta.by_name(name).unwrap().fmi3_vr()
    }

    fn get_f64(&self, names: &[&str]) -> Vec<f64> {
        let vr: Vec<u32> = names.iter().map(|n| self.vr(n)).collect();
        let mut out = vec![0.0; vr.len()];
        let s = unsafe { (api3().GetFloat64)(self.c, vr.as_ptr(), vr.len(), out.as_mut_ptr(), vr.len()) };
        assert_eq!(s, fmi3OK, "{}", self.log.text());
        out
    }

    fn states(&self) -> [f64; 2] {
        let mut x = [f64::NAN; 2];
        assert_eq!(
            unsafe { (api3().GetContinuousStates)(self.c, x.as_mut_ptr(), 2) },
            fmi3OK,
            "{}",
            self.log.text()
        );
        x
    }

    fn derivatives(&self) -> [f64; 2] {
        let mut dx = [f64::NAN; 2];
        let s = unsafe { (api3().GetContinuousStateDerivatives)(self.c, dx.as_mut_ptr(), 2) };
        assert_eq!(s, fmi3OK, "{}", self.log.text());
        dx
    }

    /// fmi3UpdateDiscreteStates: (status, [discreteStatesNeedUpdate, terminateSimulation,
    /// nominalsChanged, valuesChanged, nextEventTimeDefined], nextEventTime).
    fn update(&self) -> (fmi3Status, [u8; 5], f64) {
        let mut b = [7u8; 5];
        let mut t = f64::NAN;
        let p = b.as_mut_ptr();
        let s = unsafe {
            (api3().UpdateDiscreteStates)(self.c, p, p.add(1), p.add(2), p.add(3), p.add(4), &mut t)
        };
        (s, b, t)
    }
}

impl Drop for Me3 {
    fn drop(&mut self) {
        unsafe { (api3().FreeInstance)(self.c) };
    }
}

#[test]
fn the_plant_runs_as_an_integrator_drives_it() {
    let api = api3();
    let i = Me3::new();
    unsafe {
        let (mut nx, mut nz) = (99usize, 99usize);
        assert_eq!((api.GetNumberOfContinuousStates)(i.c, &mut nx), fmi3OK);
        assert_eq!((api.GetNumberOfEventIndicators)(i.c, &mut nz), fmi3OK);
        assert_eq!((nx, nz), (2, 0));
        let noise =
            [i.vr("sensor_noise"), i.vr("sensor_resolution"), i.vr("initial_position"), i.vr("current")];
        let v = [0.0, 0.0, 1e-3, 1.0];
        assert_eq!((api.SetFloat64)(i.c, noise.as_ptr(), 4, v.as_ptr(), 4), fmi3OK);
        assert_eq!((api.EnterInitializationMode)(i.c, 1, 1e-8, 0.0, 0, 0.0), fmi3OK);
        // States, derivatives and nominals in Initialization Mode.
        assert_eq!(i.states(), [1e-3, 0.0]);
        let dx = i.derivatives();
        assert_eq!(dx[0], 0.0);
        assert!(dx[1] > 1.0, "a current of 1 A accelerates the stage: {dx:?}");
        let mut nominal = [0.0; 2];
        assert_eq!((api.GetNominalsOfContinuousStates)(i.c, nominal.as_mut_ptr(), 2), fmi3OK);
        assert_eq!(nominal, [1e-3, 0.1]);
        assert_eq!((api.GetEventIndicators)(i.c, ptr::null_mut(), 0), fmi3OK);
        assert_eq!((api.ExitInitializationMode)(i.c), fmi3OK, "{}", i.log.text());
        // Event Mode after initialization: the first sensor sample is the next time event.
        let (s, flags, next) = i.update();
        assert_eq!(s, fmi3OK, "{}", i.log.text());
        assert_eq!((flags, next), ([0, 0, 0, 0, 1], 1e-3));
        assert_eq!(i.get_f64(&["position_measured"]), [1e-3]);
        assert_eq!((api.EnterContinuousTimeMode)(i.c), fmi3OK);
        // The integrator's calls.
        assert_eq!((api.SetTime)(i.c, 1e-3), fmi3OK);
        let mut now = [0.0];
        assert_eq!((api.GetFloat64)(i.c, [fmi3_vr::TIME].as_ptr(), 1, now.as_mut_ptr(), 1), fmi3OK);
        assert_eq!(now, [1e-3]);
        let x = [1.5e-3, 0.02];
        assert_eq!((api.SetContinuousStates)(i.c, x.as_ptr(), 2), fmi3OK);
        assert_eq!(i.states(), x);
        assert_eq!(i.get_f64(&["position", "velocity"]), x);
        let dx = i.derivatives();
        assert_eq!(dx[0], 0.02);
        assert_eq!(i.get_f64(&["acceleration"]), [dx[1]]);
        // The reading holds between samples.
        assert_eq!(i.get_f64(&["position_measured"]), [1e-3]);
        let (mut enter, mut term) = (7u8, 7u8);
        assert_eq!((api.CompletedIntegratorStep)(i.c, 1, &mut enter, &mut term), fmi3OK);
        assert_eq!((enter, term), (0, 0));
        // An input changes the derivatives in Continuous-Time Mode.
        assert_eq!((api.SetFloat64)(i.c, [i.vr("current")].as_ptr(), 1, [-1.0].as_ptr(), 1), fmi3OK);
        assert!(i.derivatives()[1] < dx[1]);
        // The time event: the reading samples the position, the next sample is announced.
        assert_eq!((api.EnterEventMode)(i.c), fmi3OK, "{}", i.log.text());
        let (s, flags, next) = i.update();
        assert_eq!(s, fmi3OK, "{}", i.log.text());
        assert_eq!((flags, next), ([0, 0, 0, 0, 1], 2e-3));
        assert_eq!(i.get_f64(&["position_measured"]), [1.5e-3]);
        // An FMU state taken in Continuous-Time Mode restores the states.
        assert_eq!((api.EnterContinuousTimeMode)(i.c), fmi3OK);
        let mut st: fmi3FMUState = ptr::null_mut();
        assert_eq!((api.GetFMUState)(i.c, &mut st), fmi3OK);
        assert_eq!((api.SetContinuousStates)(i.c, [2e-3, 0.0].as_ptr(), 2), fmi3OK);
        assert_eq!((api.SetFMUState)(i.c, st), fmi3OK, "{}", i.log.text());
        assert_eq!(i.states(), x);
        assert_eq!((api.FreeFMUState)(i.c, &mut st), fmi3OK);
        assert_eq!((api.Terminate)(i.c), fmi3OK);
        // Terminated still serves the states.
        assert_eq!(i.states(), x);
        assert_eq!((api.Reset)(i.c), fmi3OK);
    }
    assert!(
        i.log.text().contains("instantiated WaferStagePlant (FMI 3.0 Model Exchange)"),
        "{}",
        i.log.text()
    );
}

thread_local! {
    static CASES: Cell<usize> = const { Cell::new(0) };
    static STATE: Cell<u8> = const { Cell::new(0) };
}

/// Brings the instance to `state`: 0 Instantiated, 1 InitializationMode, 2 EventMode,
/// 3 ContinuousTimeMode, 4 Terminated.
fn at(i: &Me3, state: u8) {
    STATE.with(|s| s.set(state));
    let api = api3();
    unsafe {
        assert_eq!((api.Reset)(i.c), fmi3OK);
        if state >= 1 {
            assert_eq!((api.EnterInitializationMode)(i.c, 0, 0.0, 0.0, 0, 0.0), fmi3OK);
        }
        if state >= 2 {
            assert_eq!((api.ExitInitializationMode)(i.c), fmi3OK);
        }
        if state >= 3 {
            assert_eq!((api.EnterContinuousTimeMode)(i.c), fmi3OK);
        }
        if state >= 4 {
            assert_eq!((api.Terminate)(i.c), fmi3OK);
        }
    }
    i.log.take();
}

/// Asserts fmi3Error with a logged error containing `needle`, that the instance is then in
/// Terminated, and that fmi3Reset recovers it; returns it to the state of the last `at`.
#[track_caller]
fn refused(i: &Me3, status: fmi3Status, needle: &str) {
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
        "no message with status fmi3Error: {text}"
    );
    let s = unsafe { (api3().SetTime)(i.c, 0.0) };
    assert_eq!(s, fmi3Error, "after an error the instance must be in Terminated");
    assert!(i.log.text().contains("fmi3SetTime must not be called in state Terminated"), "{}", i.log.text());
    at(i, STATE.with(|s| s.get()));
}

#[test]
fn model_exchange_misuse_is_refused_with_a_message() {
    let api = api3();
    let i = Me3::new();
    let c = i.c;
    let x = [0.0f64; 3];
    let mut y = [0.0f64; 3];
    let (mut b0, mut b1) = (0u8, 0u8);
    unsafe {
        // ---- Calls in the wrong state.
        for state in [0u8, 1, 4] {
            at(&i, state);
            let name = ["Instantiated", "InitializationMode", "", "", "Terminated"][state as usize];
            refused(
                &i,
                (api.EnterContinuousTimeMode)(c),
                &format!("fmi3EnterContinuousTimeMode must not be called in state {name}"),
            );
            refused(
                &i,
                (api.EnterEventMode)(c),
                &format!("fmi3EnterEventMode must not be called in state {name}"),
            );
            refused(
                &i,
                i.update().0,
                &format!("fmi3UpdateDiscreteStates must not be called in state {name}"),
            );
            refused(&i, (api.SetTime)(c, 0.0), &format!("fmi3SetTime must not be called in state {name}"));
            refused(
                &i,
                (api.SetContinuousStates)(c, x.as_ptr(), 2),
                "fmi3SetContinuousStates must not be called",
            );
            refused(
                &i,
                (api.CompletedIntegratorStep)(c, 1, &mut b0, &mut b1),
                "fmi3CompletedIntegratorStep must not be called",
            );
        }
        at(&i, 0);
        refused(
            &i,
            (api.GetContinuousStates)(c, y.as_mut_ptr(), 2),
            "fmi3GetContinuousStates must not be called in state Instantiated",
        );
        refused(
            &i,
            (api.GetContinuousStateDerivatives)(c, y.as_mut_ptr(), 2),
            "must not be called in state Instantiated",
        );
        refused(
            &i,
            (api.GetNominalsOfContinuousStates)(c, y.as_mut_ptr(), 2),
            "must not be called in state Instantiated",
        );
        refused(
            &i,
            (api.GetEventIndicators)(c, y.as_mut_ptr(), 0),
            "must not be called in state Instantiated",
        );
        at(&i, 2);
        // FMI 3.0: Initialization Mode already ends in Event Mode.
        refused(
            &i,
            (api.EnterEventMode)(c),
            "fmi3EnterEventMode must not be called in state EventMode; allowed in: ContinuousTimeMode",
        );
        refused(
            &i,
            (api.SetContinuousStates)(c, x.as_ptr(), 2),
            "fmi3SetContinuousStates must not be called in state EventMode",
        );
        refused(
            &i,
            (api.CompletedIntegratorStep)(c, 1, &mut b0, &mut b1),
            "must not be called in state EventMode",
        );
        refused(&i, (api.ExitInitializationMode)(c), "must not be called in state EventMode");
        at(&i, 3);
        refused(
            &i,
            (api.EnterContinuousTimeMode)(c),
            "must not be called in state ContinuousTimeMode; allowed in: EventMode",
        );
        refused(&i, i.update().0, "fmi3UpdateDiscreteStates must not be called in state ContinuousTimeMode");
        refused(
            &i,
            (api.SetFloat64)(c, [i.vr("disturbance_amplitude")].as_ptr(), 1, [0.1].as_ptr(), 1),
            "a tunable parameter changes in EventMode only",
        );

        // ---- Co-Simulation functions on a Model Exchange instance.
        let (mut e, mut t, mut er, mut last) = (0u8, 0u8, 0u8, 0.0);
        for state in [2u8, 3] {
            at(&i, state);
            refused(
                &i,
                (api.DoStep)(c, 0.0, 1e-3, 1, &mut e, &mut t, &mut er, &mut last),
                "fmi3DoStep: a Co-Simulation function; this instance was instantiated for Model Exchange",
            );
            refused(&i, (api.EnterStepMode)(c), "fmi3EnterStepMode: a Co-Simulation function");
        }
        at(&i, 2);
        refused(
            &i,
            (api.GetOutputDerivatives)(c, ptr::null(), 0, ptr::null(), y.as_mut_ptr(), 0),
            "fmi3GetOutputDerivatives must not be called in state EventMode",
        );
        // The plant provides directional and adjoint derivatives: refused here are wrong
        // counts, NULL arrays and references that are no unknowns or knowns.
        let (acc, pos, mass) = (i.vr("acceleration"), i.vr("position"), i.vr("mass"));
        refused(
            &i,
            (api.GetDirectionalDerivative)(
                c,
                [acc].as_ptr(),
                1,
                [pos].as_ptr(),
                1,
                [1.0, 0.0].as_ptr(),
                2,
                y.as_mut_ptr(),
                1,
            ),
            "fmi3GetDirectionalDerivative: nSeed = 2 and nSensitivity = 1; expected nSeed = nKnowns = 1",
        );
        at(&i, 2);
        refused(
            &i,
            (api.GetAdjointDerivative)(
                c,
                [acc].as_ptr(),
                1,
                [pos].as_ptr(),
                1,
                ptr::null(),
                1,
                y.as_mut_ptr(),
                1,
            ),
            "fmi3GetAdjointDerivative: seed[] is NULL but 1 values were announced",
        );
        at(&i, 2);
        refused(
            &i,
            (api.GetDirectionalDerivative)(c, [acc].as_ptr(), 1, [mass].as_ptr(), 1, [1.0].as_ptr(), 1, y.as_mut_ptr(), 1),
            "is mass, a parameter variable, not a known; in EventMode the knowns are the continuous states, the inputs and time",
        );
        at(&i, 2);
        assert_eq!(
            (api.GetAdjointDerivative)(
                c,
                [acc].as_ptr(),
                1,
                [pos].as_ptr(),
                1,
                [1.0].as_ptr(),
                1,
                y.as_mut_ptr(),
                1
            ),
            fmi3OK
        );
        refused(&i, (api.EvaluateDiscreteStates)(c), "providesEvaluateDiscreteStates=\"false\"");

        // ---- NULL pointers.
        at(&i, 3);
        refused(
            &i,
            (api.SetContinuousStates)(c, ptr::null(), 2),
            "fmi3SetContinuousStates: continuousStates[] is NULL",
        );
        refused(&i, (api.SetContinuousStates)(c, ptr::null(), 0), "continuousStates[] is NULL");
        refused(
            &i,
            (api.GetContinuousStates)(c, ptr::null_mut(), 2),
            "fmi3GetContinuousStates: continuousStates[] is NULL",
        );
        refused(&i, (api.GetContinuousStateDerivatives)(c, ptr::null_mut(), 2), "derivatives[] is NULL");
        refused(&i, (api.GetNominalsOfContinuousStates)(c, ptr::null_mut(), 2), "nominals[] is NULL");
        refused(&i, (api.GetEventIndicators)(c, ptr::null_mut(), 1), "eventIndicators[] is NULL");
        refused(&i, (api.GetNumberOfContinuousStates)(c, ptr::null_mut()), "nContinuousStates is NULL");
        refused(&i, (api.GetNumberOfEventIndicators)(c, ptr::null_mut()), "nEventIndicators is NULL");
        refused(&i, (api.CompletedIntegratorStep)(c, 1, ptr::null_mut(), &mut b1), "enterEventMode is NULL");
        refused(
            &i,
            (api.CompletedIntegratorStep)(c, 1, &mut b0, ptr::null_mut()),
            "terminateSimulation is NULL",
        );
        at(&i, 2);
        let names = [
            "discreteStatesNeedUpdate",
            "terminateSimulation",
            "nominalsOfContinuousStatesChanged",
            "valuesOfContinuousStatesChanged",
            "nextEventTimeDefined",
            "nextEventTime",
        ];
        for (k, what) in names.iter().enumerate() {
            let mut b = [0u8; 5];
            let mut tt = 0.0;
            let mut p: [*mut u8; 5] = [
                b.as_mut_ptr(),
                b.as_mut_ptr().add(1),
                b.as_mut_ptr().add(2),
                b.as_mut_ptr().add(3),
                b.as_mut_ptr().add(4),
            ];
            let mut pt: *mut f64 = &mut tt;
            if k < 5 {
                p[k] = ptr::null_mut();
            } else {
                pt = ptr::null_mut();
            }
            refused(
                &i,
                (api.UpdateDiscreteStates)(c, p[0], p[1], p[2], p[3], p[4], pt),
                &format!("{what} is NULL"),
            );
        }

        // ---- Wrong array sizes.
        for state in [1u8, 3] {
            at(&i, state);
            for bad in [1usize, 3] {
                let needle = format!("nContinuousStates = {bad}; WaferStagePlant has 2 continuous states");
                if state == 3 {
                    refused(&i, (api.SetContinuousStates)(c, x.as_ptr(), bad), &needle);
                }
                refused(&i, (api.GetContinuousStates)(c, y.as_mut_ptr(), bad), &needle);
                refused(&i, (api.GetContinuousStateDerivatives)(c, y.as_mut_ptr(), bad), &needle);
                refused(&i, (api.GetNominalsOfContinuousStates)(c, y.as_mut_ptr(), bad), &needle);
            }
            refused(
                &i,
                (api.GetEventIndicators)(c, y.as_mut_ptr(), 2),
                "nEventIndicators = 2; WaferStagePlant has no event indicators",
            );
        }

        // ---- NaN and infinite states and times.
        at(&i, 3);
        refused(
            &i,
            (api.SetContinuousStates)(c, [f64::NAN, 0.0].as_ptr(), 2),
            "position = NaN is not finite",
        );
        refused(
            &i,
            (api.SetContinuousStates)(c, [0.0, f64::INFINITY].as_ptr(), 2),
            "velocity = inf is not finite",
        );
        refused(
            &i,
            (api.SetContinuousStates)(c, [f64::NEG_INFINITY, 0.0].as_ptr(), 2),
            "position = -inf is not finite",
        );
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            at(&i, 3);
            refused(
                &i,
                (api.SetTime)(c, bad),
                &format!("fmi3SetTime: time = {bad}; expected a finite number"),
            );
            at(&i, 2);
            refused(&i, (api.SetTime)(c, bad), "expected a finite number");
        }
        at(&i, 3);
        refused(
            &i,
            (api.SetFloat64)(c, [i.vr("current")].as_ptr(), 1, [f64::NAN].as_ptr(), 1),
            "current = NaN is not finite",
        );
        // A refused state leaves the states as they were (then the instance is Terminated).
        at(&i, 3);
        assert_eq!((api.SetContinuousStates)(c, [2e-3, 0.5].as_ptr(), 2), fmi3OK);
        assert_eq!((api.SetContinuousStates)(c, [f64::NAN, 0.0].as_ptr(), 2), fmi3Error);
        assert_eq!(i.states(), [2e-3, 0.5]);
        at(&i, 0);
    }
    let cases = CASES.with(|c| c.get());
    eprintln!("{cases} refused Model Exchange calls checked");
    assert!(cases >= 75, "{cases}");
}

#[test]
fn co_simulation_instances_refuse_every_model_exchange_function() {
    let api = api3();
    let mut cases = 0;
    for id in ["WaferStagePlant", "WaferStageController"] {
        let i = Inst3::new(meta(id), "cs");
        let c = i.c;
        let x = [0.0f64; 2];
        let mut y = [0.0f64; 2];
        let mut m = 0usize;
        let (mut b0, mut b1) = (0u8, 0u8);
        for state in 0..3u8 {
            unsafe {
                assert_eq!((api.Reset)(c), fmi3OK);
                if state >= 1 {
                    assert_eq!((api.EnterInitializationMode)(c, 0, 0.0, 0.0, 0, 0.0), fmi3OK);
                }
                if state >= 2 {
                    assert!(matches!((api.ExitInitializationMode)(c), fmi3OK | fmi3Warning));
                }
                i.log.take();
                let calls: Vec<(fmi3Status, &str)> = vec![
                    ((api.EnterContinuousTimeMode)(c), "fmi3EnterContinuousTimeMode"),
                    ((api.CompletedIntegratorStep)(c, 1, &mut b0, &mut b1), "fmi3CompletedIntegratorStep"),
                    ((api.SetTime)(c, 0.0), "fmi3SetTime"),
                    ((api.SetContinuousStates)(c, x.as_ptr(), 2), "fmi3SetContinuousStates"),
                    (
                        (api.GetContinuousStateDerivatives)(c, y.as_mut_ptr(), 2),
                        "fmi3GetContinuousStateDerivatives",
                    ),
                    ((api.GetEventIndicators)(c, y.as_mut_ptr(), 0), "fmi3GetEventIndicators"),
                    ((api.GetContinuousStates)(c, y.as_mut_ptr(), 2), "fmi3GetContinuousStates"),
                    (
                        (api.GetNominalsOfContinuousStates)(c, y.as_mut_ptr(), 2),
                        "fmi3GetNominalsOfContinuousStates",
                    ),
                    ((api.GetNumberOfEventIndicators)(c, &mut m), "fmi3GetNumberOfEventIndicators"),
                    ((api.GetNumberOfContinuousStates)(c, &mut m), "fmi3GetNumberOfContinuousStates"),
                ];
                let text = i.log.text();
                for (s, f) in calls {
                    assert_eq!(s, fmi3Error, "{id}: {f}");
                    let needle = format!(
                        "{f}: a Model Exchange function; this instance was instantiated for Co-Simulation"
                    );
                    assert!(text.contains(&needle), "{id}: {needle}: {text}");
                    cases += 1;
                }
                // Event Mode and the discrete-state update are refused as in Co-Simulation.
                assert_eq!((api.Reset)(c), fmi3OK);
                assert_eq!((api.EnterInitializationMode)(c, 0, 0.0, 0.0, 0, 0.0), fmi3OK);
                assert!(matches!((api.ExitInitializationMode)(c), fmi3OK | fmi3Warning));
                i.log.take();
                assert_eq!((api.EnterEventMode)(c), fmi3Error);
                // A model with clocks has Event Mode, but not with eventModeUsed = false.
                let why = if meta(id).clocks.is_empty() { "no Event Mode" } else { "eventModeUsed = false" };
                assert!(i.log.text().contains(why), "{}", i.log.text());
                cases += 1;
            }
        }
        // Its Co-Simulation still works after fmi3Reset.
        unsafe { assert_eq!((api.Reset)(c), fmi3OK) };
        i.init(None);
        assert_eq!(i.step(0.0, 1e-3).0, fmi3OK);
    }
    assert!(cases >= 60, "{cases}");
}

#[test]
fn fmu_states_do_not_cross_the_interfaces() {
    let api = api3();
    let cs = Inst3::new(meta("WaferStagePlant"), "cs");
    cs.init(None);
    assert_eq!(cs.step(0.0, 1e-3).0, fmi3OK);
    let me = Me3::new();
    unsafe {
        // A Co-Simulation state (StepMode) serialized and restored into a Model Exchange
        // instance, and a Model Exchange state (EventMode) into a Co-Simulation instance.
        for (from, from_log, to, to_log) in [(cs.c, &cs.log, me.c, &me.log), (me.c, &me.log, cs.c, &cs.log)] {
            if from == me.c {
                at(&me, 2);
            }
            let mut st: fmi3FMUState = ptr::null_mut();
            assert_eq!((api.GetFMUState)(from, &mut st), fmi3OK, "{}", from_log.text());
            let mut size = 0;
            assert_eq!((api.SerializedFMUStateSize)(from, st, &mut size), fmi3OK);
            let mut bytes = vec![0u8; size];
            assert_eq!((api.SerializeFMUState)(from, st, bytes.as_mut_ptr(), size), fmi3OK);
            assert_eq!((api.FreeFMUState)(from, &mut st), fmi3OK);
            let mut other: fmi3FMUState = ptr::null_mut();
            assert_eq!(
                (api.DeserializeFMUState)(to, bytes.as_ptr(), size, &mut other),
                fmi3OK,
                "{}",
                to_log.text()
            );
            to_log.take();
            assert_eq!((api.SetFMUState)(to, other), fmi3Error);
            assert!(
                to_log.text().contains("which the interface of this instance does not have"),
                "{}",
                to_log.text()
            );
            assert_eq!((api.FreeFMUState)(to, &mut other), fmi3OK);
            assert_eq!((api.Reset)(to), fmi3OK);
        }
    }
}

#[test]
fn model_exchange_instantiation_misuse_returns_null_with_a_message() {
    // A model without continuous states has no Model Exchange interface.
    for id in ["WaferStageController", "ScanTrajectory", "WaferStageTestbed"] {
        let (c, log) = instantiate_me(meta(id), Some("me"), None);
        assert!(c.is_null(), "{id}");
        let text = log.text();
        assert!(
            text.contains(&format!("fmi3InstantiateModelExchange: {id} has no continuous states")),
            "{text}"
        );
        assert!(text.contains("use fmi3InstantiateCoSimulation (Model Exchange: WaferStagePlant)"), "{text}");
        assert_eq!(log.take()[0].status, fmi3Error as i32);
    }
    let plant = meta("WaferStagePlant");
    for (name, res, needle) in [
        (None, None, "instanceName is NULL or empty"),
        (Some(""), None, "instanceName is NULL or empty"),
        (Some("me"), Some("resources/"), "is not an absolute path"),
    ] {
        let (c, log) = instantiate_me(plant, name, res);
        assert!(c.is_null(), "{needle}");
        assert!(log.text().contains(needle), "{needle}: {}", log.text());
    }
    let api = api3();
    let name = CString::new("me").unwrap();
    let wrong = CString::new("{00000000-0000-0000-0000-000000000000}").unwrap();
    for token in [ptr::null(), wrong.as_ptr()] {
        let log = Box::<Log3>::default();
        let c = unsafe {
            (api.InstantiateModelExchange)(
                name.as_ptr(),
                token,
                ptr::null(),
                0,
                0,
                &*log as *const Log3 as *mut c_void,
                Some(collect_log3),
            )
        };
        assert!(c.is_null());
        assert!(log.text().contains("instantiationToken"), "{}", log.text());
    }
    // No logger at all: still no crash, and a second free is a no-op.
    let token = CString::new(plant.guid).unwrap();
    let c = unsafe {
        (api.InstantiateModelExchange)(
            name.as_ptr(),
            token.as_ptr(),
            ptr::null(),
            0,
            0,
            ptr::null_mut(),
            None,
        )
    };
    assert!(!c.is_null());
    unsafe {
        assert_eq!((api.SetTime)(c, 0.0), fmi3Error);
        (api.FreeInstance)(c);
        (api.FreeInstance)(c);
    }
}

#[test]
fn null_and_foreign_instances_are_refused_by_the_model_exchange_functions() {
    let api = api3();
    let null: fmi3Instance = ptr::null_mut();
    let mut y = [0.0f64; 2];
    let mut m = 0usize;
    let (mut b0, mut b1) = (0u8, 0u8);
    let mut bb = [0u8; 5];
    let mut t = 0.0;
    let p = bb.as_mut_ptr();
    unsafe {
        for s in [
            (api.EnterContinuousTimeMode)(null),
            (api.EnterEventMode)(null),
            (api.UpdateDiscreteStates)(null, p, p.add(1), p.add(2), p.add(3), p.add(4), &mut t),
            (api.CompletedIntegratorStep)(null, 1, &mut b0, &mut b1),
            (api.SetTime)(null, 0.0),
            (api.SetContinuousStates)(null, y.as_ptr(), 2),
            (api.GetContinuousStates)(null, y.as_mut_ptr(), 2),
            (api.GetContinuousStateDerivatives)(null, y.as_mut_ptr(), 2),
            (api.GetNominalsOfContinuousStates)(null, y.as_mut_ptr(), 2),
            (api.GetEventIndicators)(null, y.as_mut_ptr(), 0),
            (api.GetNumberOfContinuousStates)(null, &mut m),
            (api.GetNumberOfEventIndicators)(null, &mut m),
        ] {
            assert_eq!(s, fmi3Error);
        }
        // A second fmi3FreeInstance of a Model Exchange instance is a no-op.
        let (c, _log) = instantiate_me(meta("WaferStagePlant"), Some("freed"), None);
        assert!(!c.is_null());
        (api.FreeInstance)(c);
        (api.FreeInstance)(c);
    }
}

/// fmi3GetNumberOfVariableDependencies and fmi3GetVariableDependencies of `vr`, asserting
/// OK: (independent value reference, fmi3DependencyKind) in their order.
fn dependencies(c: fmi3Instance, log: &Log3, vr: u32) -> Vec<(u32, i32)> {
    let api = api3();
    let mut n = usize::MAX;
    // SAFETY: a live instance; every array has n elements.
    unsafe {
        assert_eq!((api.GetNumberOfVariableDependencies)(c, vr, &mut n), fmi3OK, "{vr}: {}", log.text());
        let (mut e, mut ind, mut ei, mut k) =
            (vec![9usize; n], vec![9u32; n], vec![9usize; n], vec![9i32; n]);
        assert_eq!(
            (api.GetVariableDependencies)(
                c,
                vr,
                e.as_mut_ptr(),
                ind.as_mut_ptr(),
                ei.as_mut_ptr(),
                k.as_mut_ptr(),
                n
            ),
            fmi3OK,
            "{vr}: {}",
            log.text()
        );
        assert!(e.iter().chain(&ei).all(|&x| x == 0), "scalars: element index 0");
        ind.into_iter().zip(k).collect()
    }
}

/// The `dependencies`/`dependenciesKind` of every ModelStructure element `tag` of the
/// committed FMI 3.0 description of `id`, by value reference (kinds as fmi3DependencyKind).
fn declared(id: &str, tag: &str) -> Vec<(u32, Vec<(u32, i32)>)> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(format!("modelDescription/golden/fmi3/{id}.xml"));
    let xml = std::fs::read_to_string(path).unwrap();
    let attr = |line: &str, name: &str| -> Option<String> {
        let start = line.find(&format!(" {name}=\""))? + name.len() + 3;
        Some(line[start..].split('"').next()?.to_string())
    };
    let kind = |k: &str| match k {
        "constant" => 1,
        "fixed" => 2,
        "tunable" => 3,
        "discrete" => 4,
        "dependent" => 5,
        other => panic!("dependenciesKind {other}"),
    };
    xml.lines()
        .filter(|l| l.trim_start().starts_with(&format!("<{tag} ")))
        .map(|l| {
            let vr = attr(l, "valueReference").unwrap().parse().unwrap();
            let deps = attr(l, "dependencies").expect("dependencies declared");
            let kinds = attr(l, "dependenciesKind").unwrap_or_default();
            let deps =
                deps.split_whitespace().map(|d| d.parse().unwrap()).zip(kinds.split_whitespace().map(kind));
            (vr, deps.collect())
        })
        .collect()
}

#[test]
fn variable_dependencies_agree_with_the_model_structure() {
    let api = api3();
    let i = Me3::new();
    let vr = |n: &str| i.vr(n);
    // Every known of Initialization Mode, in ascending value references: time, the
    // inputs, the parameters (an InitialUnknown declares no dependencies).
    let knowns: Vec<(u32, i32)> = {
        let mut k: Vec<u32> = vec![0];
        k.extend(
            i.meta
                .variables
                .iter()
                .filter(|v| matches!(v.causality, Causality::Input | Causality::Parameter))
                .map(|v| v.fmi3_vr()),
        );
        k.sort_unstable();
        k.into_iter().map(|r| (r, 5)).collect()
    };
    assert_eq!(dependencies(i.c, &i.log, vr("position_measured")), knowns, "in Instantiated");
    unsafe {
        assert_eq!((api.EnterInitializationMode)(i.c, 0, 0.0, 0.0, 0, 0.0), fmi3OK);
    }
    for name in ["position_measured", "applied_current", "position", "acceleration"] {
        assert_eq!(dependencies(i.c, &i.log, vr(name)), knowns, "{name} in InitializationMode");
    }
    unsafe { assert_eq!((api.ExitInitializationMode)(i.c), fmi3OK) };
    // Event Mode, then Continuous-Time Mode: the description's outputs and derivatives.
    for mode in ["EventMode", "ContinuousTimeMode"] {
        for tag in ["Output", "ContinuousStateDerivative"] {
            for (r, deps) in declared("WaferStagePlant", tag) {
                assert_eq!(dependencies(i.c, &i.log, r), deps, "{tag} {r} in {mode}");
            }
        }
        if mode == "EventMode" {
            unsafe { assert_eq!((api.EnterContinuousTimeMode)(i.c), fmi3OK) };
        }
    }
    assert_eq!(dependencies(i.c, &i.log, vr("applied_current")), [(vr("current"), 5)]);
    assert_eq!(
        dependencies(i.c, &i.log, vr("acceleration")),
        [(0, 5), (vr("current"), 5), (vr("external_force"), 2), (vr("position"), 5), (vr("velocity"), 5)]
    );
    // The trajectory's outputs are functions of time (value reference 0).
    let traj = Inst3::new(meta("ScanTrajectory"), "traj");
    traj.init(None);
    for (r, deps) in declared("ScanTrajectory", "Output") {
        assert_eq!(deps, [(0, 5)]);
        assert_eq!(dependencies(traj.c, &traj.log, r), deps, "ScanTrajectory output {r}");
    }
    // A calculated parameter: every known in Initialization Mode, none afterwards.
    let ctl = Inst3::new(meta("WaferStageController"), "ctl");
    let kp = ctl.vr("pid_kp");
    assert!(dependencies(ctl.c, &ctl.log, kp).len() > 10, "pid_kp in Instantiated");
    ctl.init(None);
    assert_eq!(dependencies(ctl.c, &ctl.log, kp), []);
}

#[test]
fn a_time_event_reached_late_takes_its_sample_and_a_restored_state_announces_it() {
    let api = api3();
    let i = Me3::new();
    unsafe {
        let off = [i.vr("sensor_noise"), i.vr("sensor_resolution")];
        assert_eq!((api.SetFloat64)(i.c, off.as_ptr(), 2, [0.0, 0.0].as_ptr(), 2), fmi3OK);
        assert_eq!((api.EnterInitializationMode)(i.c, 0, 0.0, 0.0, 0, 0.0), fmi3OK);
        assert_eq!((api.ExitInitializationMode)(i.c), fmi3OK);
        assert_eq!(i.update().2, 1e-3);
        assert_eq!((api.EnterContinuousTimeMode)(i.c), fmi3OK);
        // FMI 3.0 lets the importer enter Event Mode after nextEventTime.
        assert_eq!((api.SetTime)(i.c, 1e-3 + 1e-8), fmi3OK);
        let x = [2e-4, 0.01];
        assert_eq!((api.SetContinuousStates)(i.c, x.as_ptr(), 2), fmi3OK);
        let mut st: fmi3FMUState = ptr::null_mut();
        assert_eq!((api.GetFMUState)(i.c, &mut st), fmi3OK);
        for round in ["first", "after fmi3SetFMUState"] {
            assert_eq!((api.EnterEventMode)(i.c), fmi3OK, "{round}");
            let (s, flags, next) = i.update();
            assert_eq!(s, fmi3OK, "{}", i.log.text());
            assert_eq!((flags, next), ([0, 0, 0, 0, 1], 2e-3), "{round}");
            assert_eq!(i.get_f64(&["position_measured"]), [2e-4], "{round}: the sample of t = 1 ms");
            let (s, _, next) = i.update();
            assert_eq!((s, next), (fmi3OK, 2e-3), "{round}: taken once, the next event unchanged");
            assert_eq!((api.SetFMUState)(i.c, st), fmi3OK);
            assert_eq!(i.get_f64(&["position_measured"]), [0.0], "{round}: the restored reading");
        }
        assert_eq!((api.FreeFMUState)(i.c, &mut st), fmi3OK);
    }
}
