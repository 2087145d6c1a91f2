//! FMI 2.0 Model Exchange through dlopen: the plant's ME life cycle as an integrator drives
//! it, then every misuse of the ME functions: calls in the wrong state, NULL for every
//! pointer argument, wrong array sizes, NaN and infinite states and times, a Co-Simulation
//! instance called with ME functions and an ME instance with Co-Simulation functions, and
//! FMI 2.0 and FMI 3.0 ME instances crossed. Every misuse returns fmi2Error (never
//! crashes) with a logged error naming the problem; a refused call changes nothing, so the
//! instance goes on from where it was.

#![allow(non_snake_case)]

mod common;

use common::*;
use std::ffi::{c_void, CString};
use std::os::raw::c_int;
use std::ptr;

type C = fmi2Component;

/// The ten FMI 2.0 Model Exchange functions, with the signatures of `fmi2FunctionTypes.h`.
struct Me2 {
    EnterEventMode: unsafe extern "C" fn(C) -> fmi2Status,
    NewDiscreteStates: unsafe extern "C" fn(C, *mut fmi2EventInfo) -> fmi2Status,
    EnterContinuousTimeMode: unsafe extern "C" fn(C) -> fmi2Status,
    CompletedIntegratorStep:
        unsafe extern "C" fn(C, fmi2Boolean, *mut fmi2Boolean, *mut fmi2Boolean) -> fmi2Status,
    SetTime: unsafe extern "C" fn(C, f64) -> fmi2Status,
    SetContinuousStates: unsafe extern "C" fn(C, *const f64, usize) -> fmi2Status,
    GetDerivatives: unsafe extern "C" fn(C, *mut f64, usize) -> fmi2Status,
    GetEventIndicators: unsafe extern "C" fn(C, *mut f64, usize) -> fmi2Status,
    GetContinuousStates: unsafe extern "C" fn(C, *mut f64, usize) -> fmi2Status,
    GetNominalsOfContinuousStates: unsafe extern "C" fn(C, *mut f64, usize) -> fmi2Status,
}

fn me2() -> Me2 {
    let lib = &api().lib;
    macro_rules! get {
        ($name:ident) => {
            // SAFETY: the symbol is looked up with its fmi2FunctionTypes.h signature; the
            // library stays loaded for the whole test process.
            unsafe { *lib.get(concat!("fmi2", stringify!($name), "\0").as_bytes()).unwrap() }
        };
    }
    Me2 {
        EnterEventMode: get!(EnterEventMode),
        NewDiscreteStates: get!(NewDiscreteStates),
        EnterContinuousTimeMode: get!(EnterContinuousTimeMode),
        CompletedIntegratorStep: get!(CompletedIntegratorStep),
        SetTime: get!(SetTime),
        SetContinuousStates: get!(SetContinuousStates),
        GetDerivatives: get!(GetDerivatives),
        GetEventIndicators: get!(GetEventIndicators),
        GetContinuousStates: get!(GetContinuousStates),
        GetNominalsOfContinuousStates: get!(GetNominalsOfContinuousStates),
    }
}

fn me_instance() -> Inst {
    Inst::with(
        Model::Plant,
        &Args { fmu_type: FMI2_MODEL_EXCHANGE, logging_on: true, ..Args::new(Model::Plant) },
    )
}

fn event_info() -> fmi2EventInfo {
    fmi2EventInfo {
        newDiscreteStatesNeeded: 7,
        terminateSimulation: 7,
        nominalsOfContinuousStatesChanged: 7,
        valuesOfContinuousStatesChanged: 7,
        nextEventTimeDefined: 7,
        nextEventTime: f64::NAN,
    }
}

fn states(i: &Inst, me: &Me2) -> [f64; 2] {
    let mut x = [f64::NAN; 2];
    i.ok(unsafe { (me.GetContinuousStates)(i.c, x.as_mut_ptr(), 2) }, "fmi2GetContinuousStates");
    x
}

/// Brings the instance to `state`: 0 Instantiated, 1 InitializationMode, 2 EventMode,
/// 3 ContinuousTimeMode, 4 Terminated.
fn at(i: &Inst, me: &Me2, state: u8) {
    i.ok(i.reset(), "fmi2Reset");
    if state >= 1 {
        i.ok(i.setup(0.0, None), "fmi2SetupExperiment");
        i.ok(i.enter(), "fmi2EnterInitializationMode");
    }
    if state >= 2 {
        i.ok(i.exit(), "fmi2ExitInitializationMode");
    }
    if state >= 3 {
        i.ok(unsafe { (me.EnterContinuousTimeMode)(i.c) }, "fmi2EnterContinuousTimeMode");
    }
    if state >= 4 {
        i.ok(i.terminate(), "fmi2Terminate");
    }
    i.log.clear();
}

#[test]
fn the_plant_runs_as_an_integrator_drives_it() {
    let me = me2();
    let i = me_instance();
    let vr = |n: &str| Model::Plant.var(n).vr;
    unsafe {
        let start = [vr("sensor_noise"), vr("sensor_resolution"), vr("initial_position"), vr("current")];
        i.ok(i.set_real(&start, &[0.0, 0.0, 1e-3, 1.0]), "fmi2SetReal");
        i.ok(i.setup(0.0, None), "fmi2SetupExperiment");
        i.ok(i.enter(), "fmi2EnterInitializationMode");
        assert_eq!(states(&i, &me), [1e-3, 0.0]);
        i.ok(i.exit(), "fmi2ExitInitializationMode");
        let mut info = event_info();
        i.ok((me.NewDiscreteStates)(i.c, &mut info), "fmi2NewDiscreteStates");
        assert_eq!(
            (
                info.newDiscreteStatesNeeded,
                info.terminateSimulation,
                info.nominalsOfContinuousStatesChanged,
                info.valuesOfContinuousStatesChanged,
                info.nextEventTimeDefined,
                info.nextEventTime
            ),
            (0, 0, 0, 0, 1, 1e-3)
        );
        i.ok((me.EnterContinuousTimeMode)(i.c), "fmi2EnterContinuousTimeMode");
        i.ok((me.SetTime)(i.c, 1e-3), "fmi2SetTime");
        let x = [1.5e-3, 0.02];
        i.ok((me.SetContinuousStates)(i.c, x.as_ptr(), 2), "fmi2SetContinuousStates");
        assert_eq!(states(&i, &me), x);
        let mut dx = [f64::NAN; 2];
        i.ok((me.GetDerivatives)(i.c, dx.as_mut_ptr(), 2), "fmi2GetDerivatives");
        assert_eq!(dx[0], 0.02);
        assert!(dx[1] > 1.0, "{dx:?}");
        let mut nominal = [0.0; 2];
        i.ok((me.GetNominalsOfContinuousStates)(i.c, nominal.as_mut_ptr(), 2), "nominals");
        assert_eq!(nominal, [1e-3, 0.1]);
        i.ok((me.GetEventIndicators)(i.c, ptr::null_mut(), 0), "fmi2GetEventIndicators");
        let (mut enter, mut term) = (7, 7);
        i.ok((me.CompletedIntegratorStep)(i.c, 1, &mut enter, &mut term), "fmi2CompletedIntegratorStep");
        assert_eq!((enter, term), (0, 0));
        i.ok((me.EnterEventMode)(i.c), "fmi2EnterEventMode");
        let mut info = event_info();
        i.ok((me.NewDiscreteStates)(i.c, &mut info), "fmi2NewDiscreteStates");
        assert_eq!((info.nextEventTimeDefined, info.nextEventTime), (1, 2e-3));
        assert_eq!(i.real(vr("position_measured")), 1.5e-3);
        i.ok(i.terminate(), "fmi2Terminate");
    }
}

#[test]
fn model_exchange_misuse_is_refused_with_a_message() {
    let me = me2();
    let i = me_instance();
    let c = i.c;
    let x = [0.0f64; 3];
    let mut y = [0.0f64; 3];
    let (mut b0, mut b1) = (0, 0);
    let mut info = event_info();
    let mut cases = 0;
    let mut refused = |got: fmi2Status, needle: &str, what: &str| {
        i.refused(got, fmi2Error, needle, what);
        cases += 1;
    };
    unsafe {
        // ---- Calls in the wrong state.
        for (state, name) in [(0u8, "Instantiated"), (1, "InitializationMode"), (4, "Terminated")] {
            at(&i, &me, state);
            let wrong = format!("must not be called in state {name}");
            refused((me.EnterContinuousTimeMode)(c), &wrong, "fmi2EnterContinuousTimeMode");
            refused((me.EnterEventMode)(c), &wrong, "fmi2EnterEventMode");
            refused((me.NewDiscreteStates)(c, &mut info), &wrong, "fmi2NewDiscreteStates");
            refused((me.SetTime)(c, 0.0), &wrong, "fmi2SetTime");
            refused((me.SetContinuousStates)(c, x.as_ptr(), 2), &wrong, "fmi2SetContinuousStates");
            refused(
                (me.CompletedIntegratorStep)(c, 1, &mut b0, &mut b1),
                &wrong,
                "fmi2CompletedIntegratorStep",
            );
        }
        at(&i, &me, 0);
        refused(
            (me.GetDerivatives)(c, y.as_mut_ptr(), 2),
            "must not be called in state Instantiated",
            "derivatives",
        );
        refused(
            (me.GetContinuousStates)(c, y.as_mut_ptr(), 2),
            "must not be called in state Instantiated",
            "x",
        );
        at(&i, &me, 2);
        refused(
            (me.SetContinuousStates)(c, x.as_ptr(), 2),
            "must not be called in state EventMode",
            "x in EM",
        );
        refused(
            (me.CompletedIntegratorStep)(c, 1, &mut b0, &mut b1),
            "must not be called in state EventMode",
            "cis",
        );
        refused(i.exit(), "must not be called in state EventMode", "fmi2ExitInitializationMode");
        at(&i, &me, 3);
        refused((me.EnterContinuousTimeMode)(c), "must not be called in state ContinuousTimeMode", "ectm");
        refused(
            (me.NewDiscreteStates)(c, &mut info),
            "must not be called in state ContinuousTimeMode",
            "nds",
        );
        refused(
            i.set_real(&[Model::Plant.var("disturbance_amplitude").vr], &[0.1]),
            "a tunable parameter changes in EventMode only",
            "a tunable parameter in ContinuousTimeMode",
        );

        // ---- Co-Simulation functions on a Model Exchange instance.
        for (state, name) in [(2u8, "EventMode"), (3, "ContinuousTimeMode")] {
            at(&i, &me, state);
            refused(
                i.do_step(0.0, 1e-3),
                &format!("fmi2DoStep must not be called in state {name}"),
                "doStep",
            );
            refused(i.real_status(FMI2_LAST_SUCCESSFUL_TIME).0, "must not be called", "fmi2GetRealStatus");
        }

        // ---- NULL pointers.
        at(&i, &me, 3);
        refused(
            (me.SetContinuousStates)(c, ptr::null(), 2),
            "fmi2SetContinuousStates: x[] is NULL",
            "NULL x",
        );
        refused((me.SetContinuousStates)(c, ptr::null(), 0), "x[] is NULL", "NULL x, nx = 0");
        refused((me.GetContinuousStates)(c, ptr::null_mut(), 2), "fmi2GetContinuousStates: x[] is NULL", "x");
        refused((me.GetDerivatives)(c, ptr::null_mut(), 2), "derivatives[] is NULL", "NULL derivatives");
        refused((me.GetNominalsOfContinuousStates)(c, ptr::null_mut(), 2), "x_nominal[] is NULL", "nominals");
        refused((me.GetEventIndicators)(c, ptr::null_mut(), 1), "eventIndicators[] is NULL", "indicators");
        refused(
            (me.CompletedIntegratorStep)(c, 1, ptr::null_mut(), &mut b1),
            "enterEventMode is NULL",
            "cis",
        );
        refused(
            (me.CompletedIntegratorStep)(c, 1, &mut b0, ptr::null_mut()),
            "terminateSimulation is NULL",
            "c",
        );
        at(&i, &me, 2);
        refused((me.NewDiscreteStates)(c, ptr::null_mut()), "fmi2eventInfo is NULL", "NULL eventInfo");

        // ---- Wrong array sizes.
        at(&i, &me, 3);
        for bad in [1usize, 3] {
            let needle = format!("nx = {bad}; WaferStagePlant has 2 continuous states");
            refused((me.SetContinuousStates)(c, x.as_ptr(), bad), &needle, "set x");
            refused((me.GetContinuousStates)(c, y.as_mut_ptr(), bad), &needle, "get x");
            refused((me.GetDerivatives)(c, y.as_mut_ptr(), bad), &needle, "derivatives");
            refused((me.GetNominalsOfContinuousStates)(c, y.as_mut_ptr(), bad), &needle, "nominals");
        }
        refused(
            (me.GetEventIndicators)(c, y.as_mut_ptr(), 2),
            "ni = 2; WaferStagePlant has no event indicators",
            "ni",
        );

        // ---- NaN and infinite states and times: refused, the states unchanged.
        at(&i, &me, 3);
        i.ok((me.SetContinuousStates)(c, [2e-3, 0.5].as_ptr(), 2), "fmi2SetContinuousStates");
        refused(
            (me.SetContinuousStates)(c, [f64::NAN, 0.0].as_ptr(), 2),
            "position = NaN is not finite",
            "NaN",
        );
        refused(
            (me.SetContinuousStates)(c, [0.0, f64::INFINITY].as_ptr(), 2),
            "velocity = inf is not finite",
            "inf",
        );
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            refused(
                (me.SetTime)(c, bad),
                &format!("fmi2SetTime: time = {bad}; expected a finite number"),
                "time",
            );
        }
        refused(
            i.set_real(&[Model::Plant.var("current").vr], &[f64::NAN]),
            "current = NaN is not finite",
            "input",
        );
        assert_eq!(states(&i, &me), [2e-3, 0.5]);
        // The instance goes on: a refused call changes nothing in FMI 2.0.
        let mut dx = [0.0; 2];
        i.ok((me.GetDerivatives)(c, dx.as_mut_ptr(), 2), "fmi2GetDerivatives after the refusals");
        assert_eq!(dx[0], 0.5);
    }
    assert!(cases >= 50, "{cases}");
}

#[test]
fn co_simulation_instances_refuse_the_model_exchange_functions() {
    let me = me2();
    let i = Inst::logging(Model::Plant);
    let c = i.c;
    let x = [0.0f64; 2];
    let mut y = [0.0f64; 2];
    let (mut b0, mut b1) = (0, 0);
    let mut info = event_info();
    let cs = "this instance was instantiated for Co-Simulation; Model Exchange functions need fmi2Instantiate with fmi2ModelExchange";
    unsafe {
        // In Instantiated and InitializationMode the ME getters reach the instance, which
        // names the interface.
        i.refused((me.GetNominalsOfContinuousStates)(c, y.as_mut_ptr(), 2), fmi2Error, cs, "nominals");
        i.ok(i.setup(0.0, None), "fmi2SetupExperiment");
        i.ok(i.enter(), "fmi2EnterInitializationMode");
        i.refused((me.GetContinuousStates)(c, y.as_mut_ptr(), 2), fmi2Error, cs, "x");
        i.refused((me.GetEventIndicators)(c, y.as_mut_ptr(), 0), fmi2Error, cs, "indicators");
        i.exit_ok("fmi2ExitInitializationMode");
        // In StepComplete the state machine refuses them.
        let wrong = "must not be called in state StepComplete";
        i.refused((me.EnterEventMode)(c), fmi2Error, wrong, "fmi2EnterEventMode");
        i.refused((me.NewDiscreteStates)(c, &mut info), fmi2Error, wrong, "fmi2NewDiscreteStates");
        i.refused((me.EnterContinuousTimeMode)(c), fmi2Error, wrong, "fmi2EnterContinuousTimeMode");
        i.refused((me.CompletedIntegratorStep)(c, 1, &mut b0, &mut b1), fmi2Error, wrong, "cis");
        i.refused((me.SetTime)(c, 0.0), fmi2Error, wrong, "fmi2SetTime");
        i.refused((me.SetContinuousStates)(c, x.as_ptr(), 2), fmi2Error, wrong, "fmi2SetContinuousStates");
        i.refused((me.GetDerivatives)(c, y.as_mut_ptr(), 2), fmi2Error, wrong, "fmi2GetDerivatives");
        i.refused((me.GetContinuousStates)(c, y.as_mut_ptr(), 2), fmi2Error, wrong, "x");
        // Its Co-Simulation goes on.
        i.ok(i.do_step(0.0, 1e-3), "fmi2DoStep");
    }
    // A model without states cannot be instantiated for Model Exchange.
    let args = Args { fmu_type: FMI2_MODEL_EXCHANGE, ..Args::new(Model::Trajectory) };
    let msgs = instantiate_with(api(), Model::Trajectory, &args).err().expect("ModelExchange trajectory");
    assert!(
        msgs.iter().any(|m| m.text.contains("ScanTrajectory supports only Co-Simulation")
            && m.status == fmi2Error as c_int),
        "{}",
        describe(&msgs)
    );
}

#[test]
fn fmi2_and_fmi3_model_exchange_instances_are_not_crossed() {
    let me = me2();
    let i = me_instance();
    let lib = &api().lib;
    type Inst3 = unsafe extern "C" fn(
        *const i8,
        *const i8,
        *const i8,
        u8,
        u8,
        *mut c_void,
        wafer_fmu::fmi3::types::fmi3LogMessageCallback,
    ) -> *mut c_void;
    // SAFETY: the symbols with their fmi3FunctionTypes.h signatures.
    let (inst3, set_time3, free3) = unsafe {
        (
            *lib.get::<Inst3>(b"fmi3InstantiateModelExchange\0").unwrap(),
            *lib.get::<unsafe extern "C" fn(*mut c_void, f64) -> i32>(b"fmi3SetTime\0").unwrap(),
            *lib.get::<unsafe extern "C" fn(*mut c_void)>(b"fmi3FreeInstance\0").unwrap(),
        )
    };
    let name = CString::new("three").unwrap();
    let token = CString::new(Model::Plant.guid()).unwrap();
    unsafe {
        at(&i, &me, 3);
        // An FMI 2.0 ME instance given to an FMI 3.0 ME function.
        assert_eq!(set_time3(i.c, 0.0), 3, "fmi3SetTime accepted an FMI 2.0 instance");
        let msgs = i.log.take();
        assert!(
            msgs.iter().any(|m| m.text.contains("created by the FMI 2.0 interface (fmi2Instantiate...)")),
            "{}",
            describe(&msgs)
        );
        // And the reverse.
        let c3 = inst3(name.as_ptr(), token.as_ptr(), ptr::null(), 0, 0, ptr::null_mut(), None);
        assert!(!c3.is_null());
        assert_eq!((me.SetTime)(c3, 0.0), fmi2Error);
        let mut x = [0.0; 2];
        assert_eq!((me.GetContinuousStates)(c3, x.as_mut_ptr(), 2), fmi2Error);
        free3(c3);
        // The FMI 2.0 instance is unharmed.
        i.ok((me.SetTime)(i.c, 1e-4), "fmi2SetTime");
        // NULL instances.
        let null: C = ptr::null_mut();
        let mut info = event_info();
        let (mut b0, mut b1) = (0, 0);
        for s in [
            (me.EnterEventMode)(null),
            (me.NewDiscreteStates)(null, &mut info),
            (me.EnterContinuousTimeMode)(null),
            (me.CompletedIntegratorStep)(null, 1, &mut b0, &mut b1),
            (me.SetTime)(null, 0.0),
            (me.SetContinuousStates)(null, x.as_ptr(), 2),
            (me.GetDerivatives)(null, x.as_mut_ptr(), 2),
            (me.GetEventIndicators)(null, x.as_mut_ptr(), 0),
            (me.GetContinuousStates)(null, x.as_mut_ptr(), 2),
            (me.GetNominalsOfContinuousStates)(null, x.as_mut_ptr(), 2),
        ] {
            assert_eq!(s, fmi2Error);
        }
    }
}

/// An ME instance in Continuous-Time Mode at t = 0 with the sensor's noise and quantisation
/// off (the reading is then the position of its sample).
fn ct_without_noise(me: &Me2) -> Inst {
    let i = me_instance();
    let vr = |n: &str| Model::Plant.var(n).vr;
    i.ok(i.set_real(&[vr("sensor_noise"), vr("sensor_resolution")], &[0.0, 0.0]), "fmi2SetReal");
    i.ok(i.setup(0.0, None), "fmi2SetupExperiment");
    i.ok(i.enter(), "fmi2EnterInitializationMode");
    i.ok(i.exit(), "fmi2ExitInitializationMode");
    let mut info = event_info();
    // SAFETY: a live instance and a writable event info.
    unsafe {
        i.ok((me.NewDiscreteStates)(i.c, &mut info), "fmi2NewDiscreteStates");
        i.ok((me.EnterContinuousTimeMode)(i.c), "fmi2EnterContinuousTimeMode");
    }
    i
}

#[test]
fn applied_current_follows_the_input_current_directly() {
    // Declared as such (dependencies on `current`, dependenciesKind="dependent").
    let me = me2();
    let i = ct_without_noise(&me);
    let vr = |n: &str| Model::Plant.var(n).vr;
    for (set, read) in [(2.0, 2.0), (5.0, 3.0), (-4.0, -3.0)] {
        i.ok(i.set_real(&[vr("current")], &[set]), "fmi2SetReal(current)");
        assert_eq!(i.real(vr("applied_current")), read, "current = {set} A");
    }
    let meta = Model::Plant.meta();
    let current = meta.variables.iter().position(|v| v.name == "current").unwrap();
    assert_eq!(
        Model::Plant.var("applied_current").dependencies,
        [(wafer_fmu::description::Known::Var(current), wafer_fmu::description::DependencyKind::Dependent)]
    );
}

#[test]
fn set_real_sets_a_continuous_state_in_continuous_time_mode() {
    // FMI 2.0.1, section 3.2.3: fmi2SetReal of a continuous state in Continuous-Time Mode.
    let me = me2();
    let i = ct_without_noise(&me);
    let vr = |n: &str| Model::Plant.var(n).vr;
    // SAFETY: a live instance; the arrays have the stated lengths.
    unsafe {
        i.ok((me.SetTime)(i.c, 2.5e-4), "fmi2SetTime");
        i.ok(i.set_real(&[vr("position"), vr("velocity")], &[2e-3, 0.05]), "fmi2SetReal(states)");
        assert_eq!(states(&i, &me), [2e-3, 0.05]);
        assert_eq!(i.real(vr("position")), 2e-3);
        let mut dx = [f64::NAN; 2];
        i.ok((me.GetDerivatives)(i.c, dx.as_mut_ptr(), 2), "fmi2GetDerivatives");
        assert_eq!(dx[0], 0.05, "der(position) is the velocity just set");
        // Only one state: the other keeps its value.
        i.ok(i.set_real(&[vr("velocity")], &[0.07]), "fmi2SetReal(velocity)");
        assert_eq!(states(&i, &me), [2e-3, 0.07]);
        // Still an output elsewhere: refused in Event Mode, as before.
        i.ok((me.EnterEventMode)(i.c), "fmi2EnterEventMode");
        i.refused(
            i.set_real(&[vr("position")], &[1.0]),
            fmi2Error,
            "position cannot be set in state EventMode",
            "fmi2SetReal(position) in EventMode",
        );
    }
}

#[test]
fn derivatives_and_nominals_are_served_in_initialization_mode() {
    // FMI 2.0.1, section 3.2.3 table; the nominals are the description's in every state.
    let me = me2();
    let i = me_instance();
    let vr = |n: &str| Model::Plant.var(n).vr;
    let nominals = |i: &Inst| {
        let mut n = [f64::NAN; 2];
        // SAFETY: a live instance and an array of 2.
        i.ok(unsafe { (me.GetNominalsOfContinuousStates)(i.c, n.as_mut_ptr(), 2) }, "nominals");
        n
    };
    let declared =
        [Model::Plant.var("position").nominal.unwrap(), Model::Plant.var("velocity").nominal.unwrap()];
    assert_eq!(declared, [1e-3, 0.1]);
    assert_eq!(nominals(&i), declared, "in Instantiated");
    i.ok(i.set_real(&[vr("current")], &[1.0]), "fmi2SetReal(current)");
    i.ok(i.setup(0.0, None), "fmi2SetupExperiment");
    i.ok(i.enter(), "fmi2EnterInitializationMode");
    let mut dx = [f64::NAN; 2];
    // SAFETY: a live instance and an array of 2.
    i.ok(unsafe { (me.GetDerivatives)(i.c, dx.as_mut_ptr(), 2) }, "fmi2GetDerivatives in InitializationMode");
    assert_eq!(dx[0], 0.0);
    assert!(dx[1] > 1.0, "a current of 1 A accelerates the stage: {dx:?}");
    assert_eq!(nominals(&i), declared, "in InitializationMode");
    i.ok(i.exit(), "fmi2ExitInitializationMode");
    assert_eq!(nominals(&i), declared, "in EventMode");
}

/// Drives the ME instance to `t` with the states `x` and enters Event Mode there;
/// returns the event info of fmi2NewDiscreteStates.
fn event_at(i: &Inst, me: &Me2, t: f64, x: [f64; 2]) -> fmi2EventInfo {
    let mut info = event_info();
    // SAFETY: a live instance; the arrays have the stated lengths.
    unsafe {
        i.ok((me.SetTime)(i.c, t), "fmi2SetTime");
        i.ok((me.SetContinuousStates)(i.c, x.as_ptr(), 2), "fmi2SetContinuousStates");
        i.ok((me.EnterEventMode)(i.c), "fmi2EnterEventMode");
        i.ok((me.NewDiscreteStates)(i.c, &mut info), "fmi2NewDiscreteStates");
        i.ok((me.EnterContinuousTimeMode)(i.c), "fmi2EnterContinuousTimeMode");
    }
    info
}

#[test]
fn a_time_event_reached_late_still_takes_its_sample() {
    let me = me2();
    let i = ct_without_noise(&me);
    let measured = Model::Plant.var("position_measured").vr;
    // Early (an event of the importer's own before the instant): no sample, the same event.
    let info = event_at(&i, &me, 0.9e-3, [1e-4, 0.0]);
    assert_eq!((info.nextEventTimeDefined, info.nextEventTime), (1, 1e-3));
    assert_eq!(i.real(measured), 0.0);
    // Late by 10 ns: the sample of t = 1 ms is taken from the state there.
    let info = event_at(&i, &me, 1e-3 + 1e-8, [2e-4, 0.0]);
    assert_eq!((info.nextEventTimeDefined, info.nextEventTime), (1, 2e-3));
    assert_eq!(i.real(measured), 2e-4);
    // Several instants passed without an event: the latest sample is taken, once.
    let info = event_at(&i, &me, 4.5e-3, [3e-4, 0.0]);
    assert_eq!((info.nextEventTimeDefined, info.nextEventTime), (1, 5e-3));
    assert_eq!(i.real(measured), 3e-4);
    let info = event_at(&i, &me, 4.6e-3, [4e-4, 0.0]);
    assert_eq!((info.nextEventTimeDefined, info.nextEventTime), (1, 5e-3));
    assert_eq!(i.real(measured), 3e-4, "held until the next instant");
}

#[test]
fn a_restored_state_announces_its_pending_time_event() {
    let me = me2();
    let i = ct_without_noise(&me);
    let measured = Model::Plant.var("position_measured").vr;
    // Continuous-Time Mode past the instant of 1 ms, before the importer's Event Mode.
    // SAFETY: a live instance; the arrays have the stated lengths.
    unsafe {
        i.ok((me.SetTime)(i.c, 1e-3 + 1e-8), "fmi2SetTime");
        i.ok((me.SetContinuousStates)(i.c, [2e-4, 0.0].as_ptr(), 2), "fmi2SetContinuousStates");
    }
    let mut st: fmi2FMUstate = ptr::null_mut();
    i.ok(i.get_state(&mut st), "fmi2GetFMUstate");
    let bytes = i.serialize(st);
    // Into another instance, through the serialized bytes.
    let j = ct_without_noise(&me);
    let mut st2: fmi2FMUstate = ptr::null_mut();
    j.ok(j.deserialize(&bytes, &mut st2), "fmi2DeSerializeFMUstate");
    j.ok(j.set_state(st2), "fmi2SetFMUstate");
    let mut info = event_info();
    // SAFETY: a live instance and a writable event info.
    unsafe {
        j.ok((me.EnterEventMode)(j.c), "fmi2EnterEventMode");
        j.ok((me.NewDiscreteStates)(j.c, &mut info), "fmi2NewDiscreteStates");
    }
    assert_eq!((info.nextEventTimeDefined, info.nextEventTime), (1, 2e-3));
    assert_eq!(j.real(measured), 2e-4, "the pending sample of 1 ms is taken after the restore");
    i.ok(i.free_state(&mut st), "fmi2FreeFMUstate");
    j.ok(j.free_state(&mut st2), "fmi2FreeFMUstate");
}

#[test]
fn the_next_time_event_is_logged_as_a_sentence() {
    let me = me2();
    let i = ct_without_noise(&me);
    i.log.clear();
    event_at(&i, &me, 1e-3, [2e-4, 0.0]);
    let text = describe(&i.log.all());
    assert!(
        text.contains("fmi2NewDiscreteStates at t = 0.001: the next time event is at t = 0.002"),
        "{text}"
    );
    assert!(!text.contains("Some("), "{text}");
}

#[test]
fn the_reading_is_the_held_sample_of_the_sensor_grid_in_both_interfaces() {
    // At a 0.5 ms communication step the co-simulation holds the sample of the latest
    // 1 ms instant, as Model Exchange does; with the noise of the default seed.
    let me = me2();
    let vr = |n: &str| Model::Plant.var(n).vr;
    let cs = Inst::new(Model::Plant);
    cs.ok(cs.set_real(&[vr("current")], &[3.0]), "fmi2SetReal(current)");
    cs.init(0.0, None);
    let mx = me_instance();
    mx.ok(mx.set_real(&[vr("current")], &[3.0]), "fmi2SetReal(current)");
    mx.ok(mx.setup(0.0, None), "fmi2SetupExperiment");
    mx.ok(mx.enter(), "fmi2EnterInitializationMode");
    mx.ok(mx.exit(), "fmi2ExitInitializationMode");
    let mut info = event_info();
    // SAFETY: a live instance and a writable event info.
    unsafe {
        mx.ok((me.NewDiscreteStates)(mx.c, &mut info), "fmi2NewDiscreteStates");
        mx.ok((me.EnterContinuousTimeMode)(mx.c), "fmi2EnterContinuousTimeMode");
    }
    let first = cs.real(vr("position_measured"));
    assert_eq!(first, mx.real(vr("position_measured")));
    let mut held = first;
    for n in 1..=8 {
        let t = n as f64 * 5e-4;
        cs.step(5e-4);
        let x = [cs.real(vr("position")), cs.real(vr("velocity"))];
        let on_instant = n % 2 == 0;
        let info = if on_instant {
            event_at(&mx, &me, t, x)
        } else {
            // SAFETY: a live instance; the array has the stated length.
            unsafe {
                mx.ok((me.SetTime)(mx.c, t), "fmi2SetTime");
                mx.ok((me.SetContinuousStates)(mx.c, x.as_ptr(), 2), "fmi2SetContinuousStates");
            }
            event_info()
        };
        let (y_cs, y_me) = (cs.real(vr("position_measured")), mx.real(vr("position_measured")));
        assert_eq!(y_cs.to_bits(), y_me.to_bits(), "t = {t}: co-simulation {y_cs}, Model Exchange {y_me}");
        if on_instant {
            assert_ne!(y_cs, held, "t = {t}: a fresh sample");
            assert_eq!(info.nextEventTime, t + 1e-3);
            held = y_cs;
        } else {
            assert_eq!(y_cs, held, "t = {t}: the sample of t = {} is held", t - 5e-4);
            assert_ne!(y_cs, cs.real(vr("position")), "t = {t}: not the position now");
        }
    }
}

#[test]
fn the_outputs_of_a_new_time_are_computed_when_read() {
    // fmi2SetTime stores the time; the acceleration (with the disturbance a_d sin(2 pi f_d t))
    // and the derivatives are computed by the call that reads them, at that time.
    let me = me2();
    let i = me_instance();
    let vr = |n: &str| Model::Plant.var(n).vr;
    let (a_d, f_d) = (0.25, 40.0);
    let start = [
        vr("sensor_noise"),
        vr("sensor_resolution"),
        vr("disturbance_amplitude"),
        vr("disturbance_frequency"),
    ];
    i.ok(i.set_real(&start, &[0.0, 0.0, a_d, f_d]), "fmi2SetReal");
    i.ok(i.setup(0.0, None), "fmi2SetupExperiment");
    i.ok(i.enter(), "fmi2EnterInitializationMode");
    i.ok(i.exit(), "fmi2ExitInitializationMode");
    let disturbance = |t: f64| a_d * (2.0 * std::f64::consts::PI * f_d * t).sin();
    // SAFETY: a live instance; the arrays have the stated lengths.
    unsafe {
        let mut info = event_info();
        i.ok((me.NewDiscreteStates)(i.c, &mut info), "fmi2NewDiscreteStates");
        i.ok((me.EnterContinuousTimeMode)(i.c), "fmi2EnterContinuousTimeMode");
        let x = [1e-3, 0.02];
        i.ok((me.SetTime)(i.c, 1e-3), "fmi2SetTime");
        i.ok((me.SetContinuousStates)(i.c, x.as_ptr(), 2), "fmi2SetContinuousStates");
        let a1 = i.real(vr("acceleration"));
        for t in [3.7e-3, 6.25e-3, 1e-3] {
            // The time alone: the states as they were.
            i.ok((me.SetTime)(i.c, t), "fmi2SetTime");
            let mut dx = [f64::NAN; 2];
            i.ok((me.GetDerivatives)(i.c, dx.as_mut_ptr(), 2), "fmi2GetDerivatives");
            let a = i.real(vr("acceleration"));
            assert_eq!(dx, [0.02, a], "t = {t}: der(velocity) is the acceleration output");
            let expected = disturbance(t) - disturbance(1e-3);
            assert!(((a - a1) - expected).abs() < 1e-12, "t = {t}: {a} - {a1} against {expected}");
        }
        assert_eq!(i.real(vr("acceleration")), a1, "back at t = 1 ms, the first value");
    }
}
