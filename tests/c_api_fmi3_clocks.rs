//! The controller's clock `sample` through the C API (FMI 3.0): Co-Simulation with Event
//! Mode and Scheduled Execution run the closed loop bit for bit as Co-Simulation without
//! it; the clock's timing answers with the constant clock's qualifier; every misuse of the
//! clock functions is refused with a message (`src/fmi2/instance/clocks.rs`).

mod common3;
use common3::*;

const PERIOD: f64 = 1e-3;

fn meta(id: &str) -> &'static ModelMeta {
    ModelMeta::by_identifier(id).unwrap()
}

#[test]
fn event_mode_and_scheduled_execution_run_the_loop_bit_for_bit_as_steps_for_every_algorithm() {
    for algorithm in 1..=4 {
        let (e0, u0) = clocked_loop(Mode::Steps, algorithm, 0.6);
        for mode in [Mode::Events, Mode::EventsUnticked, Mode::Scheduled] {
            let (e, u) = clocked_loop(mode, algorithm, 0.6);
            assert_eq!(e.len(), e0.len());
            for k in 0..e.len() {
                assert_eq!(e[k].to_bits(), e0[k].to_bits(), "{mode:?}, algorithm {algorithm}: error at {k}");
                assert_eq!(
                    u[k].to_bits(),
                    u0[k].to_bits(),
                    "{mode:?}, algorithm {algorithm}: current at {k}"
                );
            }
        }
        // The loop is not trivial: the controller acts.
        assert!(u0.iter().any(|&x| x.abs() > 1e-3), "algorithm {algorithm}");
    }
}

#[test]
fn the_constant_clock_reports_its_interval_shift_and_fraction_with_the_unchanged_qualifier() {
    let api = api3();
    for scheduled in [false, true] {
        let c = Inst3::clocked(meta("WaferStageController"), "controller", scheduled);
        let vr = [fmi3_vr::clock(0)];
        unsafe {
            // Not in Instantiated (the standard: Initialization, Event, Clock Activation Mode).
            let (mut iv, mut q) = ([0.0], [-1]);
            assert_eq!(
                (api.GetIntervalDecimal)(c.c, vr.as_ptr(), 1, iv.as_mut_ptr(), q.as_mut_ptr()),
                fmi3Error
            );
            assert!(c.log.text().contains("must not be called in state Instantiated"), "{}", c.log.text());
        }
        let c = Inst3::clocked(meta("WaferStageController"), "controller", scheduled);
        unsafe {
            assert_eq!((api.EnterInitializationMode)(c.c, 0, 0.0, 0.0, 0, 0.0), fmi3OK);
            for pass in 0..2 {
                let (mut iv, mut q) = ([0.0], [-1]);
                assert_eq!(
                    (api.GetIntervalDecimal)(c.c, vr.as_ptr(), 1, iv.as_mut_ptr(), q.as_mut_ptr()),
                    fmi3OK
                );
                assert_eq!((iv[0], q[0]), (PERIOD, 1), "fmi3IntervalUnchanged = 1");
                let (mut n, mut r, mut q) = ([0u64], [0u64], [-1]);
                assert_eq!(
                    (api.GetIntervalFraction)(
                        c.c,
                        vr.as_ptr(),
                        1,
                        n.as_mut_ptr(),
                        r.as_mut_ptr(),
                        q.as_mut_ptr()
                    ),
                    fmi3OK
                );
                assert_eq!((n[0], r[0], q[0]), (1, 1000, 1));
                let mut sh = [f64::NAN];
                assert_eq!((api.GetShiftDecimal)(c.c, vr.as_ptr(), 1, sh.as_mut_ptr()), fmi3OK);
                assert_eq!(sh[0], 0.0);
                let (mut n, mut r) = ([9u64], [0u64]);
                assert_eq!(
                    (api.GetShiftFraction)(c.c, vr.as_ptr(), 1, n.as_mut_ptr(), r.as_mut_ptr()),
                    fmi3OK
                );
                assert_eq!((n[0], r[0]), (0, 1000));
                // Again after initialization: Event Mode or Clock Activation Mode.
                if pass == 0 {
                    let s = (api.ExitInitializationMode)(c.c);
                    assert!(matches!(s, fmi3OK | fmi3Warning));
                }
            }
            // A constant clock's timing cannot be set.
            let x = [2e-3];
            assert_eq!((api.SetIntervalDecimal)(c.c, vr.as_ptr(), 1, x.as_ptr()), fmi3Error);
            assert!(c.log.text().contains("clock sample is constant"), "{}", c.log.text());
        }
        // A value reference that is no clock names what it is and the clocks there are.
        let c = Inst3::clocked(meta("WaferStageController"), "controller", scheduled);
        c.init(None);
        let current = [c.vr("current")];
        let (mut iv, mut q) = ([0.0], [-1]);
        let s =
            unsafe { (api.GetIntervalDecimal)(c.c, current.as_ptr(), 1, iv.as_mut_ptr(), q.as_mut_ptr()) };
        assert_eq!(s, fmi3Error);
        let text = c.log.text();
        assert!(text.contains("value reference 1004 is current, a Float64 variable, not a clock"), "{text}");
        assert!(text.contains("4000 (sample)"), "{text}");
        assert_eq!(iv[0], 0.0, "nothing written on a refusal");
        // NULL arrays with a count.
        let c = Inst3::clocked(meta("WaferStageController"), "controller", scheduled);
        c.init(None);
        let s =
            unsafe { (api.GetIntervalDecimal)(c.c, vr.as_ptr(), 1, std::ptr::null_mut(), q.as_mut_ptr()) };
        assert_eq!(s, fmi3Error);
        assert!(c.log.text().contains("intervals[]"), "{}", c.log.text());
    }
}

/// A controller in Event Mode at t = 0 after initialization.
fn in_event_mode() -> Inst3 {
    let c = Inst3::clocked(meta("WaferStageController"), "controller", false);
    c.init(Some(1.0));
    c
}

fn refused(c: &Inst3, s: fmi3Status, words: &str) {
    assert_eq!(s, fmi3Error, "expected a refusal mentioning {words:?}; log: {}", c.log.text());
    let text = c.log.text();
    assert!(text.contains(words), "expected {words:?} in the log: {text}");
}

#[test]
fn event_mode_misuse_is_refused_with_what_was_expected() {
    let sample = [fmi3_vr::clock(0)];
    // The clock set twice before its update.
    let c = in_event_mode();
    assert_eq!(c.set_clock(&sample, &[1]), fmi3OK);
    refused(&c, c.set_clock(&sample, &[1]), "clock sample is already active at t = 0");
    // Step Mode with the clock active and its partition not run.
    let c = in_event_mode();
    assert_eq!(c.set_clock(&sample, &[1]), fmi3OK);
    refused(&c, c.enter_step_mode(), "call fmi3UpdateDiscreteStates before fmi3EnterStepMode");
    // Deactivating an active clock (canBeDeactivated = false); an inactive one is a no-op.
    let c = in_event_mode();
    assert_eq!(c.set_clock(&sample, &[0]), fmi3OK);
    assert_eq!(c.set_clock(&sample, &[1]), fmi3OK);
    refused(&c, c.set_clock(&sample, &[0]), "cannot be deactivated");
    // The tick at 0 ran; activating again at 0 goes backwards.
    let c = in_event_mode();
    assert_eq!(c.set_clock(&sample, &[1]), fmi3OK);
    assert_eq!(c.update(), fmi3OK);
    refused(&c, c.set_clock(&sample, &[1]), "before its next tick 1 at t = 0.001");
    // A step over tick 1 runs it inside the step (with the inputs held); tick 2 comes next,
    // and a tick that went by in a step cannot be activated afterwards.
    let c = in_event_mode();
    assert_eq!(c.set_clock(&sample, &[1]), fmi3OK);
    assert_eq!(c.update(), fmi3OK);
    assert_eq!(c.enter_step_mode(), fmi3OK);
    assert_eq!(c.step(0.0, 2.0 * PERIOD).0, fmi3OK, "{}", c.log.text());
    assert_eq!(c.enter_event_mode(), fmi3OK);
    assert_eq!(c.set_clock(&sample, &[1]), fmi3OK, "tick 2 at t = 2 T: {}", c.log.text());
    assert_eq!(c.update(), fmi3OK);
    assert_eq!(c.enter_step_mode(), fmi3OK);
    assert_eq!(c.step(2.0 * PERIOD, 1.5 * PERIOD).0, fmi3OK);
    assert_eq!(c.enter_event_mode(), fmi3OK);
    refused(&c, c.set_clock(&sample, &[1]), "activated at t = 0.0035, before its next tick 4 at t = 0.004");
    // Steps shorter than T between ticks are fine; the tick then comes in Event Mode.
    let c = in_event_mode();
    assert_eq!(c.set_clock(&sample, &[1]), fmi3OK);
    assert_eq!(c.update(), fmi3OK);
    assert_eq!(c.enter_step_mode(), fmi3OK);
    assert_eq!(c.step(0.0, 0.4e-3).0, fmi3OK, "{}", c.log.text());
    assert_eq!(c.step(0.4e-3, 0.6e-3).0, fmi3OK, "{}", c.log.text());
    // A clocked input set in Step Mode is held for the next sample.
    assert_eq!(c.set_f64(&[c.vr("position_measured")], &[1e-6]), fmi3OK);
    // The clock in Step Mode, and a non-clock value reference.
    let c = in_event_mode();
    assert_eq!(c.set_clock(&sample, &[1]), fmi3OK);
    assert_eq!(c.update(), fmi3OK);
    assert_eq!(c.enter_step_mode(), fmi3OK);
    refused(
        &c,
        c.set_clock(&sample, &[1]),
        "fmi3SetClock must not be called in state StepMode; allowed in: EventMode",
    );
    let c = in_event_mode();
    refused(&c, c.set_clock(&[c.vr("current")], &[1]), "is current, a Float64 variable, not a clock");
    let c = in_event_mode();
    refused(&c, c.set_clock(&[4001], &[1]), "value reference 4001 is unknown");
    // fmi3GetClock reads the activation.
    let c = in_event_mode();
    let api = api3();
    let mut on = [7u8];
    assert_eq!(unsafe { (api.GetClock)(c.c, sample.as_ptr(), 1, on.as_mut_ptr()) }, fmi3OK);
    assert_eq!(on[0], 0);
    assert_eq!(c.set_clock(&sample, &[1]), fmi3OK);
    assert_eq!(unsafe { (api.GetClock)(c.c, sample.as_ptr(), 1, on.as_mut_ptr()) }, fmi3OK);
    assert_eq!(on[0], 1);
    // Scheduled Execution's function on a Co-Simulation instance.
    let c = in_event_mode();
    refused(
        &c,
        c.activate(sample[0], 0.0),
        "a Scheduled Execution function; this instance was instantiated for Co-Simulation",
    );
    // A sample period other than the clock's interval.
    let c = Inst3::clocked(meta("WaferStageController"), "controller", false);
    assert_eq!(c.set_f64(&[c.vr("sample_period")], &[2e-3]), fmi3OK);
    unsafe {
        assert_eq!((api.EnterInitializationMode)(c.c, 0, 0.0, 0.0, 0, 0.0), fmi3OK);
        refused(
            &c,
            (api.ExitInitializationMode)(c.c),
            "sample_period = 0.002 s, but the clock sample is constant with intervalDecimal = 0.001 s",
        );
    }
}

#[test]
fn event_mode_functions_without_event_mode_and_clocks_on_other_models_are_refused() {
    let sample = [fmi3_vr::clock(0)];
    // eventModeUsed = false: today's Co-Simulation; the clock functions say why not.
    let c = Inst3::new(meta("WaferStageController"), "controller");
    c.init(None);
    refused(&c, c.set_clock(&sample, &[1]), "instantiated with eventModeUsed = false");
    let c = Inst3::new(meta("WaferStageController"), "controller");
    c.init(None);
    refused(&c, c.enter_event_mode(), "instantiated with eventModeUsed = false");
    // Models without clocks: neither Event Mode nor Scheduled Execution.
    for id in ["WaferStagePlant", "ScanTrajectory", "WaferStageTestbed"] {
        let e = Inst3::try_clocked(meta(id), "x", true).err().expect("refused");
        assert!(e.contains("has no clocks, so it provides no ScheduledExecution interface"), "{e}");
        let e = Inst3::try_clocked(meta(id), "x", false).err().expect("refused");
        assert!(e.contains("has no Event Mode"), "{e}");
    }
}

#[test]
fn scheduled_execution_misuse_is_refused_with_what_was_expected() {
    let sample = fmi3_vr::clock(0);
    let ready = || {
        let c = Inst3::clocked(meta("WaferStageController"), "controller", true);
        c.init(Some(0.01));
        c
    };
    // Activated twice at one tick, and backwards.
    let c = ready();
    assert_eq!(c.activate(sample, 0.0), fmi3OK, "{}", c.log.text());
    refused(&c, c.activate(sample, 0.0), "activated at t = 0, before its next tick 1 at t = 0.001");
    // A tick missed.
    let c = ready();
    assert_eq!(c.activate(sample, 0.0), fmi3OK);
    refused(&c, c.activate(sample, 2e-3), "its tick 1 at t = 0.001 was not activated");
    // Not a clock, not finite, past the stop time.
    let c = ready();
    refused(&c, c.activate(c.vr("current"), 0.0), "not a clock");
    let c = ready();
    refused(&c, c.activate(sample, f64::NAN), "activationTime = NaN; expected a finite number");
    let c = ready();
    refused(&c, c.activate(sample, 0.5), "past the stop time 0.01");
    // Co-Simulation's functions in Scheduled Execution.
    let c = ready();
    refused(&c, c.step(0.0, PERIOD).0, "fmi3DoStep must not be called in state ClockActivationMode");
    let c = ready();
    refused(&c, c.set_clock(&[sample], &[1]), "fmi3SetClock");
    // Before initialization.
    let c = Inst3::clocked(meta("WaferStageController"), "controller", true);
    refused(
        &c,
        c.activate(sample, 0.0),
        "must not be called in state Instantiated; allowed in: ClockActivationMode",
    );
    // A tolerance of a nanosecond-grid importer: 1e-3 written as 0.001000000001.
    let c = ready();
    assert_eq!(c.activate(sample, 0.0), fmi3OK);
    assert_eq!(c.activate(sample, 0.001_000_000_001), fmi3OK, "{}", c.log.text());
    // Terminate, reset and run again.
    unsafe {
        assert_eq!((api3().Terminate)(c.c), fmi3OK);
        assert_eq!((api3().Reset)(c.c), fmi3OK);
    }
    c.init(Some(0.01));
    assert_eq!(c.activate(sample, 0.0), fmi3OK, "{}", c.log.text());
}

#[test]
fn an_fmu_state_taken_in_event_mode_restores_the_tick_it_was_taken_at() {
    let api = api3();
    let sample = [fmi3_vr::clock(0)];
    let c = in_event_mode();
    let c_in = ["position_measured", "reference_position"].map(|v| c.vr(v));
    let u = [c.vr("current")];
    let run = |from: usize, to: usize| -> Vec<f64> {
        let mut out = vec![];
        for k in from..to {
            let t = k as f64 * PERIOD;
            if k > 0 {
                assert_eq!(c.enter_event_mode(), fmi3OK, "{}", c.log.text());
            }
            assert_eq!(c.set_clock(&sample, &[1]), fmi3OK, "{}", c.log.text());
            assert_eq!(c.set_f64(&c_in, &[1e-6 * (k as f64).sin(), 0.0]), fmi3OK);
            assert_eq!(c.update(), fmi3OK);
            out.push(c.get_f64(&u)[0]);
            assert_eq!(c.enter_step_mode(), fmi3OK);
            assert_eq!(c.step(t, PERIOD).0, fmi3OK, "{}", c.log.text());
        }
        out
    };
    run(0, 20);
    let mut state: fmi3FMUState = std::ptr::null_mut();
    assert_eq!(unsafe { (api.GetFMUState)(c.c, &mut state) }, fmi3OK);
    let first = run(20, 40);
    assert_eq!(unsafe { (api.SetFMUState)(c.c, state) }, fmi3OK, "{}", c.log.text());
    let again = run(20, 40);
    assert_eq!(first, again);
    assert!(first.iter().any(|&x| x != 0.0));
    unsafe { (api.FreeFMUState)(c.c, &mut state) };
}
