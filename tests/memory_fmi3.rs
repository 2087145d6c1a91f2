//! The FMI 3.0 C API under valgrind's memcheck, Co-Simulation and Model Exchange: each
//! cycle takes the four models through fmi3InstantiateCoSimulation, initialization, 50
//! steps, fmi3GetFMUState, fmi3SerializedFMUStateSize + fmi3SerializeFMUState,
//! fmi3DeserializeFMUState, fmi3SetFMUState, fmi3FreeFMUState of both, fmi3Terminate,
//! fmi3Reset and a short second run; and the plant through fmi3InstantiateModelExchange,
//! the event loop at its sensor samples and 50 integrator steps (fmi3SetTime,
//! fmi3SetContinuousStates, fmi3GetContinuousStateDerivatives,
//! fmi3CompletedIntegratorStep), its FMU states the same way; and the controller through
//! its clock, with Event Mode and in Scheduled Execution (`clocked_run`). Logging is on
//! every other cycle.
//!
//! Each cycle also makes the mistakes a host makes: a refused Model Exchange instantiation
//! (a model without states), a NaN state (refused; the instance in Terminated, then
//! fmi3Reset), a copy of a freed state's pointer used again, a second fmi3FreeInstance.
//! There must be no memcheck error and no definitely or indirectly lost byte.
//!
//! Self-contained, like `tests/memory.rs`: `the_fmi3_host_runs_clean_under_valgrind` runs
//! this test binary under valgrind, restricted to `fmi3_host_cycles` with
//! `WAFER_FMU_HOST3_CYCLES` = [`CYCLES`]. Without valgrind it is skipped with a notice,
//! except under CI (`CI=true`), where it fails.

mod common3;
mod memcheck;

use common3::*;
use std::ffi::{c_void, CString};
use std::ptr;
use std::time::Instant;

/// Cycles of the valgrind run.
const CYCLES: usize = 300;
/// Cycles of the native run.
const NATIVE_CYCLES: usize = 10;
/// Steps per run.
const STEPS: usize = 50;
const H: f64 = 1e-3;
const MODELS: [&str; 4] = ["ScanTrajectory", "WaferStagePlant", "WaferStageController", "WaferStageTestbed"];

fn meta(id: &str) -> &'static ModelMeta {
    ModelMeta::by_identifier(id).unwrap()
}

/// An FMU state through serialization: get, size, serialize, deserialize, set, free both,
/// then the freed pointer once more (refused). The instance is usable afterwards.
unsafe fn state_round_trip(c: fmi3Instance, log: &Log3, what: &str) {
    let api = api3();
    unsafe {
        let mut s: fmi3FMUState = ptr::null_mut();
        assert_eq!((api.GetFMUState)(c, &mut s), fmi3OK, "{what}: {}", log.text());
        let mut size = 0usize;
        assert_eq!((api.SerializedFMUStateSize)(c, s, &mut size), fmi3OK);
        let mut bytes = vec![0u8; size];
        assert_eq!((api.SerializeFMUState)(c, s, bytes.as_mut_ptr(), size), fmi3OK);
        let mut d: fmi3FMUState = ptr::null_mut();
        assert_eq!((api.DeserializeFMUState)(c, bytes.as_ptr(), size, &mut d), fmi3OK, "{}", log.text());
        assert_eq!((api.SetFMUState)(c, d), fmi3OK, "{what}: {}", log.text());
        let dangling = s;
        assert_eq!((api.FreeFMUState)(c, &mut s), fmi3OK);
        assert_eq!((api.FreeFMUState)(c, &mut d), fmi3OK);
        // A copy of the freed pointer: refused (the instance then in Terminated).
        assert_eq!((api.SetFMUState)(c, dangling), fmi3Error, "{what}: fmi3SetFMUState of a freed state");
    }
}

/// One Co-Simulation run of `steps` steps from the instance's initialization.
unsafe fn cs_run(i: &Inst3, steps: usize) -> usize {
    let current =
        i.meta.by_name("current").filter(|v| v.causality == wafer_fmu::description::Causality::Input);
    i.init(Some(STEPS as f64 * H + 1.0));
    for k in 0..steps {
        if let Some(v) = current {
            assert_eq!(i.set_f64(&[v.fmi3_vr()], &[(k as f64 * 0.1).sin()]), fmi3OK);
        }
        let (s, last) = i.step(k as f64 * H, H);
        assert!(
            matches!(s, fmi3OK | fmi3Warning),
            "{} step {k}: {s:?}: {}",
            i.meta.model_identifier,
            i.log.text()
        );
        assert_eq!(last, k as f64 * H + H);
    }
    steps
}

fn me_instantiate(id: &str, logging: bool, log: &Log3) -> fmi3Instance {
    let name = CString::new("memcheck").unwrap();
    let token = CString::new(meta(id).guid).unwrap();
    // SAFETY: valid strings; the log outlives the instance.
    unsafe {
        (api3().InstantiateModelExchange)(
            name.as_ptr(),
            token.as_ptr(),
            ptr::null(),
            0,
            u8::from(logging),
            log as *const Log3 as *mut c_void,
            Some(collect_log3),
        )
    }
}

/// The plant through Model Exchange: explicit Euler steps of H / 4 with the sensor's
/// samples as time events; returns the integrator steps made.
unsafe fn me_run(c: fmi3Instance, log: &Log3, steps: usize) -> usize {
    let api = api3();
    let m = meta("WaferStagePlant");
    let current = m.by_name("current").unwrap().fmi3_vr();
    unsafe {
        assert_eq!((api.EnterInitializationMode)(c, 0, 0.0, 0.0, 0, 0.0), fmi3OK, "{}", log.text());
        assert_eq!((api.ExitInitializationMode)(c), fmi3OK, "{}", log.text());
        let mut b = [0u8; 5];
        let p = b.as_mut_ptr();
        let mut next = 0.0;
        assert_eq!(
            (api.UpdateDiscreteStates)(c, p, p.add(1), p.add(2), p.add(3), p.add(4), &mut next),
            fmi3OK
        );
        assert_eq!((api.EnterContinuousTimeMode)(c), fmi3OK);
        let mut x = [0.0; 2];
        assert_eq!((api.GetContinuousStates)(c, x.as_mut_ptr(), 2), fmi3OK);
        let mut t = 0.0;
        let dt = H / 4.0;
        for k in 0..steps {
            let u = [(k as f64 * 0.05).sin()];
            assert_eq!((api.SetFloat64)(c, [current].as_ptr(), 1, u.as_ptr(), 1), fmi3OK);
            let mut dx = [0.0; 2];
            assert_eq!((api.GetContinuousStateDerivatives)(c, dx.as_mut_ptr(), 2), fmi3OK);
            t = (t + dt).min(next);
            x = [x[0] + dt * dx[0], x[1] + dt * dx[1]];
            assert_eq!((api.SetTime)(c, t), fmi3OK);
            assert_eq!((api.SetContinuousStates)(c, x.as_ptr(), 2), fmi3OK, "{}", log.text());
            let (mut enter, mut term) = (0u8, 0u8);
            assert_eq!((api.CompletedIntegratorStep)(c, 1, &mut enter, &mut term), fmi3OK);
            if t >= next {
                assert_eq!((api.EnterEventMode)(c), fmi3OK);
                assert_eq!(
                    (api.UpdateDiscreteStates)(c, p, p.add(1), p.add(2), p.add(3), p.add(4), &mut next),
                    fmi3OK
                );
                assert_eq!((api.EnterContinuousTimeMode)(c), fmi3OK);
            }
        }
        let mut now = [f64::NAN];
        assert_eq!((api.GetFloat64)(c, [fmi3_vr::TIME].as_ptr(), 1, now.as_mut_ptr(), 1), fmi3OK);
        assert_eq!(now[0], t);
    }
    steps
}

/// One cycle; returns the steps made (Co-Simulation steps and integrator steps).
fn cycle(k: usize) -> usize {
    let api = api3();
    let logging = k % 2 == 0;
    let mut steps = 0;
    for id in MODELS {
        let i = Inst3::new(meta(id), "memcheck");
        // SAFETY: a live instance with its log.
        unsafe {
            if !logging {
                assert_eq!((api.SetDebugLogging)(i.c, 0, 0, ptr::null()), fmi3OK);
            }
            steps += cs_run(&i, STEPS);
            state_round_trip(i.c, &i.log, id);
            assert_eq!((api.Reset)(i.c), fmi3OK);
            steps += cs_run(&i, 5);
            assert_eq!((api.Terminate)(i.c), fmi3OK);
            // A Model Exchange instantiation of a model without states is refused.
            if id != "WaferStagePlant" {
                let log = Box::<Log3>::default();
                assert!(me_instantiate(id, logging, &log).is_null());
                assert!(log.text().contains("has no continuous states"), "{}", log.text());
            }
        }
        i.log.take();
    }
    steps += clocked_run(false) + clocked_run(true);
    let log = Box::<Log3>::default();
    let c = me_instantiate("WaferStagePlant", logging, &log);
    assert!(!c.is_null(), "{}", log.text());
    // SAFETY: a live instance with its log.
    unsafe {
        steps += me_run(c, &log, STEPS);
        state_round_trip(c, &log, "WaferStagePlant (ME)");
        assert_eq!((api.Reset)(c), fmi3OK);
        steps += me_run(c, &log, 5);
        // A NaN state: refused, the instance in Terminated; fmi3Reset recovers it.
        assert_eq!((api.SetContinuousStates)(c, [f64::NAN, 0.0].as_ptr(), 2), fmi3Error);
        assert_eq!((api.SetTime)(c, 0.0), fmi3Error);
        assert_eq!((api.Reset)(c), fmi3OK);
        (api.FreeInstance)(c);
        (api.FreeInstance)(c);
    }
    steps
}

/// The controller through its clock: Event Mode (a tick and a step per period) or
/// Scheduled Execution (a partition per period), an FMU state round trip, a tick refused
/// (the instance in Terminated, then fmi3Reset) and a short second run.
fn clocked_run(scheduled: bool) -> usize {
    let api = api3();
    let i = Inst3::clocked(meta("WaferStageController"), "memcheck-clock", scheduled);
    let sample = fmi3_vr::clock(0);
    let input = [i.vr("position_measured")];
    let run = |n: usize| {
        i.init(None);
        for k in 0..n {
            let t = k as f64 * H;
            if scheduled {
                assert_eq!(i.set_f64(&input, &[1e-6 * k as f64]), fmi3OK);
                assert_eq!(i.activate(sample, t), fmi3OK, "{}", i.log.text());
            } else {
                if k > 0 {
                    assert_eq!(i.enter_event_mode(), fmi3OK);
                }
                assert_eq!(i.set_clock(&[sample], &[1]), fmi3OK, "{}", i.log.text());
                assert_eq!(i.set_f64(&input, &[1e-6 * k as f64]), fmi3OK);
                assert_eq!(i.update(), fmi3OK);
                assert_eq!(i.enter_step_mode(), fmi3OK);
                assert_eq!(i.step(t, H).0, fmi3OK, "{}", i.log.text());
            }
        }
        n
    };
    let mut steps = run(STEPS);
    // SAFETY: a live instance with its log.
    unsafe {
        state_round_trip(i.c, &i.log, "WaferStageController (clocked)");
        assert_eq!((api.Reset)(i.c), fmi3OK);
        i.init(None);
        // A tick activated twice.
        if scheduled {
            assert_eq!(i.activate(sample, 0.0), fmi3OK);
            assert_eq!(i.activate(sample, 0.0), fmi3Error);
        } else {
            assert_eq!(i.set_clock(&[sample], &[1]), fmi3OK);
            assert_eq!(i.set_clock(&[sample], &[1]), fmi3Error);
        }
        assert_eq!((api.Reset)(i.c), fmi3OK);
    }
    steps += run(5);
    i.log.take();
    steps
}

#[test]
fn fmi3_host_cycles() {
    let cycles = std::env::var("WAFER_FMU_HOST3_CYCLES")
        .ok()
        .map(|v| v.parse().expect("WAFER_FMU_HOST3_CYCLES is a number"))
        .unwrap_or(NATIVE_CYCLES);
    let started = Instant::now();
    let steps: usize = (0..cycles).map(cycle).sum();
    println!("fmi3_host: {cycles} cycles, {steps} steps in {:.1} s", started.elapsed().as_secs_f64());
    assert_eq!(steps, cycles * ((MODELS.len() + 2) * (STEPS + 5) + STEPS + 5));
}

#[test]
fn the_fmi3_host_runs_clean_under_valgrind() {
    memcheck::run_clean("fmi3_host_cycles", "WAFER_FMU_HOST3_CYCLES", "fmi3_host", CYCLES);
}
