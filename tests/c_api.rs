//! The C API as a host calls it: the exported symbols, the normal life cycle of each of
//! the three FMUs (the controller with each algorithm), logging, and instances on several
//! threads.

mod common;

use common::*;
use std::ffi::{CStr, CString};
use std::os::raw::c_int;
use std::ptr;

#[test]
fn every_fmi2_cs_function_is_exported() {
    let path = lib_path();
    // SAFETY: the crate's own cdylib.
    let lib = unsafe { libloading::Library::new(&path) }.unwrap();
    let missing: Vec<&str> = FUNCTIONS
        .iter()
        .copied()
        .filter(|name| {
            let c = format!("{name}\0");
            // SAFETY: only the address is looked up, never called.
            unsafe { lib.get::<*const ()>(c.as_bytes()) }.is_err()
        })
        .collect();
    assert!(missing.is_empty(), "{} does not export {missing:?}", path.display());
    assert_eq!(FUNCTIONS.len(), 34);
    // Where binutils exist, the dynamic symbol table defines each of them (`nm -D`).
    if let Ok(out) = std::process::Command::new("nm").arg("-D").arg("--defined-only").arg(&path).output() {
        if out.status.success() {
            let text = String::from_utf8_lossy(&out.stdout);
            let defined: Vec<&str> = text.lines().filter_map(|l| l.split_whitespace().nth(2)).collect();
            for name in FUNCTIONS {
                assert!(
                    defined.contains(&name),
                    "nm -D does not list {name} as defined in {}",
                    path.display()
                );
            }
        }
    }
    // The loader opens it once per process: all tests below share one copy.
    let _ = api();
}

#[test]
fn version_and_types_platform() {
    let a = api();
    // SAFETY: both return static NUL-terminated strings.
    let (v, p) = unsafe { (CStr::from_ptr((a.GetVersion)()), CStr::from_ptr((a.GetTypesPlatform)())) };
    assert_eq!(v.to_str().unwrap(), "2.0");
    assert_eq!(p.to_str().unwrap(), "default");
}

#[test]
fn life_cycle_of_each_model() {
    for (model, alg) in variants(&Model::ALL) {
        let name = format!("{}_life", model.id());
        let i = Inst::with(model, &Args { name: Some(name.clone()), logging_on: true, ..Args::new(model) })
            .with_algorithm(alg);
        let stop = 1.0;
        // SAFETY: a live instance.
        let s = unsafe { (i.api.SetupExperiment)(i.c, FMI2_TRUE, 1e-6, 0.0, FMI2_TRUE, stop) };
        i.ok(s, "fmi2SetupExperiment");
        i.ok(i.enter(), "fmi2EnterInitializationMode");
        let outputs = model.outputs();
        let (s, _) = i.get_real(&outputs);
        i.ok(s, "fmi2GetReal(outputs) in initialization mode");
        i.exit_ok("fmi2ExitInitializationMode");
        assert_eq!(i.time(), 0.0);
        let n = 1000;
        let mut t = 0.0;
        for k in 0..n {
            drive(&i, k);
            i.ok(i.do_step(t, 1e-3), &format!("fmi2DoStep step {k}"));
            t += 1e-3;
            let (s, v) = i.get_real(&outputs);
            i.ok(s, "fmi2GetReal(outputs)");
            assert!(
                v.iter().all(|x| x.is_finite()),
                "{}: non-finite output after step {k}: {v:?}",
                variant_id(model, alg)
            );
        }
        assert_eq!(i.time().to_bits(), t.to_bits(), "LastSuccessfulTime is the end of the last step");
        let mut terminated = -1;
        // SAFETY: valid out-pointer.
        let s = unsafe { (i.api.GetBooleanStatus)(i.c, FMI2_TERMINATED, &mut terminated) };
        i.ok(s, "fmi2GetBooleanStatus(fmi2Terminated)");
        assert_eq!(terminated, FMI2_FALSE);
        i.ok(i.terminate(), "fmi2Terminate");
        let (s, _) = i.get_real(&outputs);
        i.ok(s, "fmi2GetReal in Terminated");
        let log = i.log.all();
        for m in &log {
            assert!(m.status < fmi2Error as c_int, "no error in a normal run: {m}");
            assert_eq!(m.instance, name, "the logger gets the instance name: {m}");
            assert_eq!(m.format, "%s");
        }
        for event in ["instantiated", "initialization mode", "initialized", "terminated"] {
            assert!(
                log.iter().any(|m| m.text.contains(event)),
                "{}: no event {event:?}: {}",
                variant_id(model, alg),
                describe(&log)
            );
        }
        // fmi2FreeInstance on drop (logs "freed" through the environment, still alive).
        drop(i);
    }
}

#[test]
fn life_cycle_with_a_nonzero_start_time_and_variable_steps() {
    for (model, alg) in variants(&Model::ALL) {
        let i = Inst::new(model).with_algorithm(alg);
        i.init(2.5, Some(3.0));
        assert_eq!(i.time(), 2.5);
        i.expect(fmi2Error, "currentCommunicationPoint", "doStep from 0 when the start is 2.5", |i| {
            i.do_step(0.0, 1e-3)
        });
        let mut t = 2.5;
        for h in [1e-3, 2e-3, 0.5e-3, 7e-3, 1e-4, 0.1] {
            i.ok(i.do_step(t, h), &format!("doStep({t}, {h})"));
            t += h;
        }
        assert_eq!(i.time().to_bits(), t.to_bits());
        i.ok(i.terminate(), "terminate");
    }
}

#[test]
fn initialization_mode_recomputes_after_a_parameter_change() {
    let i = Inst::new(Model::Plant);
    i.ok(i.setup(0.0, None), "setup");
    i.ok(i.enter(), "enter");
    assert_eq!(i.real(plant::vr::POSITION), 0.0);
    i.ok(
        i.set_real(&[plant::vr::INITIAL_POSITION], &[0.01]),
        "initial_position = 0.01 in initialization mode",
    );
    assert_eq!(i.real(plant::vr::POSITION), 0.01, "position follows initial_position in initialization mode");
    i.ok(i.exit(), "exit");
    assert_eq!(i.real(plant::vr::POSITION), 0.01);

    let t = Inst::new(Model::Trajectory);
    t.ok(t.setup(0.0, None), "setup");
    t.ok(t.enter(), "enter");
    let d2 = t.real(traj::vr::DURATION);
    t.ok(t.set_integer(&[traj::vr::CYCLES], &[3]), "cycles = 3");
    let d3 = t.real(traj::vr::DURATION);
    let m = t.real(traj::vr::MOVE_TIME);
    let dwell = t.real(traj::vr::DWELL_TIME);
    assert!((d3 - d2 - (2.0 * dwell + 2.0 * m)).abs() < 1e-12, "one more cycle: {d2} -> {d3}");
    t.ok(t.exit(), "exit");
    assert_eq!(t.real(traj::vr::DURATION), d3);
}

/// FMI 2.0, section 2.2.7: a variable with initial="exact" "is initialized with the start
/// value", and fmi2SetReal may set it before fmi2ExitInitializationMode. The controller's
/// outputs are initial="exact" (start 0): a start value set by the host must be the output
/// at the start time.
#[test]
fn an_exact_output_set_before_initialization_is_its_initial_value() {
    let i = Inst::new(Model::Controller).pid();
    i.expect(fmi2OK, "", "set current = 0.25 in Instantiated", |i| i.set_real(&[ctrl::vr::CURRENT], &[0.25]));
    i.ok(i.setup(0.0, None), "setup");
    i.ok(i.enter(), "enter");
    assert_eq!(
        i.real(ctrl::vr::CURRENT),
        0.25,
        "the start value set in Instantiated, read in initialization mode"
    );
    i.expect(fmi2OK, "", "set current = 0.5 in initialization mode", |i| {
        i.set_real(&[ctrl::vr::CURRENT], &[0.5])
    });
    assert_eq!(i.real(ctrl::vr::CURRENT), 0.5, "the start value set in initialization mode");
    i.ok(i.exit(), "exit");
    assert_eq!(
        i.real(ctrl::vr::CURRENT),
        0.5,
        "the output at the start time after fmi2ExitInitializationMode"
    );
}

#[test]
fn closed_loop_through_the_c_api_follows_the_scan() {
    let tr = Inst::new(Model::Trajectory);
    let c = Inst::new(Model::Controller).pid();
    let p = Inst::new(Model::Plant);
    for i in [&tr, &c, &p] {
        i.init(0.0, None);
    }
    let h = 1e-3;
    let mut worst: f64 = 0.0;
    let mut moved: f64 = 0.0;
    for k in 0..3000 {
        let t = k as f64 * h;
        let r = tr.get_real(&[traj::vr::POSITION, traj::vr::VELOCITY, traj::vr::ACCELERATION]).1;
        let y = p.real(plant::vr::POSITION_MEASURED);
        c.ok(
            c.set_real(
                &[
                    ctrl::vr::POSITION_MEASURED,
                    ctrl::vr::REFERENCE_POSITION,
                    ctrl::vr::REFERENCE_VELOCITY,
                    ctrl::vr::REFERENCE_ACCELERATION,
                ],
                &[y, r[0], r[1], r[2]],
            ),
            "controller inputs",
        );
        let u = c.real(ctrl::vr::CURRENT);
        p.ok(p.set_real(&[plant::vr::CURRENT], &[u]), "plant input");
        for i in [&tr, &c, &p] {
            i.ok(i.do_step(t, h), "doStep");
        }
        let pos = p.real(plant::vr::POSITION);
        assert!(pos.is_finite());
        moved = moved.max(pos);
        if k > 500 {
            worst = worst.max((pos - tr.real(traj::vr::POSITION)).abs());
        }
    }
    assert!(moved > 0.02, "the stage follows the scan (max position {moved})");
    // PID's known peak error over the scan is 47-49 um (README, Table 1), at the ends of the
    // accelerations; this run (3 s: the first move out and the start of the move back, the
    // compiled gains, 1 ms steps) measures 47.0 um after the first 0.5 s. 60 um is that
    // peak with about 25 % margin: a loop that tracks worse than the PID does fails.
    assert!(worst < 60e-6, "PID tracking error within 60 um (got {worst})");
}

#[test]
fn logger_gets_its_environment_and_a_copy_of_the_instance_name() {
    let a = Inst::new(Model::Plant);
    // The name buffer is overwritten and freed after fmi2Instantiate: the FMU must copy it.
    let log = Box::<Log>::default();
    let cb = callbacks(&log);
    let mut name = CString::new("second_instance").unwrap().into_bytes_with_nul();
    let guid = CString::new(Model::Plant.guid()).unwrap();
    // SAFETY: valid strings and callbacks.
    let c = unsafe {
        (api().Instantiate)(
            name.as_ptr() as *const _,
            FMI2_CO_SIMULATION,
            guid.as_ptr(),
            ptr::null(),
            &cb,
            FMI2_FALSE,
            FMI2_FALSE,
        )
    };
    assert!(!c.is_null());
    for b in name.iter_mut().take(15) {
        *b = b'X';
    }
    drop(name);
    a.log.clear();
    // SAFETY: a live instance.
    let s = unsafe { (api().DoStep)(c, 0.0, 1e-3, FMI2_TRUE) };
    assert_eq!(s, fmi2Error);
    let mine = log.take();
    assert!(!mine.is_empty(), "the refusal was logged");
    for m in &mine {
        assert_eq!(m.instance, "second_instance", "copied instance name: {m}");
    }
    assert!(a.log.all().is_empty(), "messages of one instance never reach another's environment");
    // SAFETY: a live instance, freed once.
    unsafe { (api().FreeInstance)(c) };
}

#[test]
fn errors_are_logged_with_logging_off_and_events_only_with_logging_on() {
    let quiet = Inst::new(Model::Trajectory);
    assert!(
        quiet.log.all().is_empty(),
        "loggingOn = false: no event messages: {}",
        describe(&quiet.log.all())
    );
    quiet.expect(fmi2Error, "must not be called in state Instantiated", "doStep before init", |i| {
        i.do_step(0.0, 1e-3)
    });
    let loud = Inst::logging(Model::Trajectory);
    assert!(loud.log.all().iter().any(|m| m.text.contains("instantiated")));
}

fn set_debug_logging(i: &Inst, on: bool, cats: &[&str]) -> fmi2Status {
    let owned: Vec<CString> = cats.iter().map(|c| CString::new(*c).unwrap()).collect();
    let ptrs: Vec<fmi2String> = owned.iter().map(|c| c.as_ptr()).collect();
    let p = if ptrs.is_empty() { ptr::null() } else { ptrs.as_ptr() };
    // SAFETY: `ptrs` holds cats.len() valid strings.
    unsafe { (i.api.SetDebugLogging)(i.c, fmi2Boolean::from(on), ptrs.len(), p) }
}

#[test]
fn set_debug_logging_categories() {
    let i = Inst::new(Model::Plant);
    i.init(0.0, None);
    i.expect(fmi2Error, "unknown log category", "unknown category", |i| {
        set_debug_logging(i, true, &["logEvents", "logNothing"])
    });
    i.ok(set_debug_logging(&i, true, &["logCalls"]), "logCalls");
    i.log.clear();
    i.step(1e-3);
    let m = i.log.take();
    assert!(m.iter().any(|m| m.category == "logCalls" && m.text.contains("fmi2DoStep")), "{}", describe(&m));
    i.ok(
        set_debug_logging(&i, true, &["logEvents", "logStatusWarning", "logStatusError"]),
        "three categories",
    );
    i.log.clear();
    i.step(1e-3);
    assert!(i.log.take().iter().all(|m| m.category != "logCalls"), "logCalls is off again");
    i.ok(set_debug_logging(&i, true, &[]), "all categories (nCategories = 0, categories = NULL)");
    i.log.clear();
    i.step(1e-3);
    assert!(i.log.take().iter().any(|m| m.category == "logCalls"));
    i.ok(set_debug_logging(&i, false, &[]), "logging off");
    i.log.clear();
    i.step(1e-3);
    assert!(i.log.take().is_empty(), "nothing logged with logging off");
    i.expect(fmi2Error, "fmi2DoStep", "an error with logging off", |i| i.do_step(99.0, 1e-3));
    for m in i.log.all() {
        assert_eq!(m.category, "logStatusError");
    }
}

/// A host's logger is printf-style: every '%' in a name, GUID, category or location the
/// FMU repeats must reach it as an argument of "%s", never as the format.
#[test]
fn percent_signs_in_logged_text_do_not_crash_the_host() {
    let evil = "inst%s%n%s%n%x%p%%";
    let i = Inst::with(
        Model::Plant,
        &Args { name: Some(evil.into()), logging_on: true, ..Args::new(Model::Plant) },
    );
    i.log.clear();
    assert_eq!(i.do_step(0.0, 1e-3), fmi2Error);
    let m = i.log.take();
    assert!(!m.is_empty());
    for m in &m {
        assert_eq!(m.instance, evil);
        assert_eq!(m.format, "%s");
    }
    i.expect(fmi2Error, "logNo%s%n", "category with %", |i| set_debug_logging(i, true, &["logNo%s%n"]));

    let bad_guid = "{%s%n%s%n}";
    let r = instantiate_with(
        api(),
        Model::Plant,
        &Args { guid: Some(bad_guid.into()), ..Args::new(Model::Plant) },
    );
    let msgs = r.err().expect("a wrong GUID is refused");
    assert!(msgs.iter().any(|m| m.text.contains(bad_guid) && m.format == "%s"), "{}", describe(&msgs));

    let bad_uri = "http://%s%n%s%n/x";
    let r = instantiate_with(
        api(),
        Model::Plant,
        &Args { resources: Some(bad_uri.into()), name: Some("%n%n".into()), ..Args::new(Model::Plant) },
    );
    let msgs = r.err().expect("a non-file URI is refused");
    assert!(msgs.iter().any(|m| m.text.contains(bad_uri) && m.instance == "%n%n"), "{}", describe(&msgs));
}

/// A configuration applied to a fresh instance before its run.
fn configure(i: &Inst, seed: i32) {
    match i.model {
        Model::Testbed => unreachable!("the testbed is not run on threads here"),
        Model::Plant => {
            i.ok(i.set_integer(&[plant::vr::NOISE_SEED], &[seed]), "noise_seed");
            i.ok(
                i.set_real(&[plant::vr::SENSOR_NOISE, plant::vr::MASS], &[1e-6, 10.0 + seed as f64]),
                "params",
            );
        }
        Model::Trajectory => {
            i.ok(i.set_real(&[traj::vr::DWELL_TIME], &[0.01 * seed as f64]), "dwell_time");
        }
        Model::Controller => {
            // PID's design parameter and the nominal gain of SMC, FOSTA and ANN-FSA.
            i.ok(
                i.set_real(
                    &[ctrl::vr::PID_CROSSOVER_FREQUENCY, ctrl::vr::B_NOMINAL],
                    &[20.0 + seed as f64, 3.0 + 0.1 * seed as f64],
                ),
                "crossover, B_nominal",
            );
        }
    }
}

/// One instance's run on a thread: the model, the controller's algorithm (0 for the other
/// models) and the seed of [`configure`].
type Config = (Model, i32, i32);

fn configured_run(model: Model, algorithm: i32, seed: i32, n: usize) -> Vec<Vec<u64>> {
    let i = Inst::new(model).with_algorithm(algorithm);
    configure(&i, seed);
    normal_run(&i, n)
}

fn threads_match_serial(configs: &[Config]) {
    let n = 2000;
    let serial: Vec<_> = configs.iter().map(|&(m, a, s)| configured_run(m, a, s, n)).collect();
    let barrier = std::sync::Barrier::new(configs.len());
    let parallel: Vec<_> = std::thread::scope(|scope| {
        let handles: Vec<_> = configs
            .iter()
            .map(|&(m, a, s)| {
                let b = &barrier;
                scope.spawn(move || {
                    let i = Inst::new(m).with_algorithm(a);
                    configure(&i, s);
                    b.wait();
                    normal_run(&i, n)
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for (k, ((m, a, s), (x, y))) in configs.iter().zip(serial.iter().zip(&parallel)).enumerate() {
        assert_eq!(
            first_difference(x, y),
            None,
            "thread {k} ({}, seed {s}) differs from its serial run",
            variant_id(*m, *a)
        );
    }
    // Different configurations really give different results (the comparison is not vacuous).
    if configs.len() >= 2 && configs[0].0 == configs[1].0 && configs[0].1 == configs[1].1 {
        assert_ne!(
            serial[0],
            serial[1],
            "{}: seeds 1 and 2 give the same run",
            variant_id(configs[0].0, configs[0].1)
        );
    }
}

#[test]
fn two_instances_on_two_threads_match_serial_runs() {
    threads_match_serial(&[(Model::Plant, 0, 1), (Model::Plant, 0, 2)]);
    for (a, _) in ALGORITHMS {
        threads_match_serial(&[(Model::Controller, a, 1), (Model::Controller, a, 2)]);
    }
}

/// Every algorithm of the controller among plants and trajectories.
#[test]
fn eight_instances_on_eight_threads_match_serial_runs() {
    threads_match_serial(&[
        (Model::Plant, 0, 3),
        (Model::Controller, 1, 1),
        (Model::Trajectory, 0, 1),
        (Model::Controller, 2, 2),
        (Model::Plant, 0, 4),
        (Model::Controller, 3, 3),
        (Model::Trajectory, 0, 2),
        (Model::Controller, 4, 4),
    ]);
}

#[test]
fn interleaved_instances_in_one_thread_are_independent() {
    let a = Inst::new(Model::Plant);
    let b = Inst::new(Model::Plant);
    configure(&a, 11);
    configure(&b, 12);
    for i in [&a, &b] {
        i.init(0.0, None);
    }
    let mut ra = vec![];
    let mut rb = vec![];
    for k in 0..500 {
        for (i, r) in [(&a, &mut ra), (&b, &mut rb)] {
            drive(i, k);
            i.ok(i.do_step(k as f64 * H, H), "doStep");
            r.push(i.outputs_bits());
        }
    }
    let sa = configured_run(Model::Plant, 0, 11, 500);
    let sb = configured_run(Model::Plant, 0, 12, 500);
    assert_eq!(first_difference(&ra, &sa[1..]), None);
    assert_eq!(first_difference(&rb, &sb[1..]), None);
}

#[test]
fn status_values_after_steps() {
    for (model, alg) in variants(&Model::ALL) {
        let i = Inst::new(model).with_algorithm(alg);
        i.init(0.0, None);
        let mut t = 0.0;
        for _ in 0..7 {
            i.ok(i.do_step(t, 0.25e-3), "doStep");
            t += 0.25e-3;
            let (s, v) = i.real_status(FMI2_LAST_SUCCESSFUL_TIME);
            i.ok(s, "fmi2GetRealStatus");
            assert_eq!(v.to_bits(), t.to_bits(), "{}: LastSuccessfulTime", model.id());
        }
        let mut b: c_int = 7;
        // SAFETY: valid out-pointer.
        i.ok(unsafe { (i.api.GetBooleanStatus)(i.c, FMI2_TERMINATED, &mut b) }, "fmi2GetBooleanStatus");
        assert_eq!(b, FMI2_FALSE);
    }
}

/// The default archives run in masters that stop at any status but OK: with the start
/// values (ANN_FSA, the paper's h2 = 30, outside Theorem 1) fmi2ExitInitializationMode of
/// the controller and of the testbed returns fmi2OK, and the notice reaches the logger
/// with the warning status and category, with logging off as well; a host that turns the
/// warning category off does not get it.
#[test]
fn the_theorem_notice_is_logged_while_exit_initialization_returns_ok() {
    for model in [Model::Controller, Model::Testbed] {
        for logging_on in [false, true] {
            let i = Inst::with(model, &Args { logging_on, ..Args::new(model) });
            i.ok(i.setup(0.0, None), "setup");
            i.ok(i.enter(), "enter");
            i.log.clear();
            let got = i.exit();
            let log = i.log.take();
            assert_eq!(
                got,
                fmi2OK,
                "{}: exit with the default start values; log: {}",
                model.id(),
                describe(&log)
            );
            let notice: Vec<&Message> = log.iter().filter(|m| m.text.contains("Theorem 1")).collect();
            assert_eq!(
                notice.len(),
                1,
                "{}: one notice (logging {logging_on}); log: {}",
                model.id(),
                describe(&log)
            );
            assert_eq!(notice[0].status, fmi2Warning as c_int, "{}", notice[0]);
            assert_eq!(notice[0].category, "logStatusWarning", "{}", notice[0]);
            assert_eq!(notice[0].format, "%s");
            assert_eq!(i.do_step(0.0, 1e-3), fmi2OK, "{}: the first step", model.id());
        }
        let i = Inst::new(model);
        i.ok(set_debug_logging(&i, true, &["logEvents"]), "warnings off");
        i.ok(i.setup(0.0, None), "setup");
        i.ok(i.enter(), "enter");
        i.log.clear();
        assert_eq!(i.exit(), fmi2OK);
        assert!(i.log.take().iter().all(|m| !m.text.contains("Theorem 1")), "the warning category is off");
    }
}
