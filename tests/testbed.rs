//! The testbed FMU (trajectory, controller and plant composed in one FMU) against the three
//! FMUs connected by the native master: the same error trace, bit for bit, and the same
//! metrics from one doStep over the whole scan.

use wafer_fmu::description::Start;
use wafer_fmu_tools::export::config::Config;
use wafer_fmu_tools::import::host::Fmu;
use wafer_fmu_tools::master::{simulate, LoopFmus, LoopSetup};

fn export(cfg: &Config) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let lib = wafer_fmu_tools::export::find_library().unwrap();
    wafer_fmu_tools::export::export(cfg, &lib, dir.path()).unwrap();
    dir
}

#[test]
fn same_trace_as_the_native_master_for_every_algorithm() {
    let dir = export(&Config::default());
    let loop_fmus = LoopFmus::open(dir.path()).unwrap();
    let testbed = Fmu::open(&dir.path().join("WaferStageTestbed.fmu")).unwrap();
    let vr = |n: &str| testbed.real(n).unwrap();
    for algorithm in 1..=4 {
        let mut setup = LoopSetup::default();
        setup.controller.insert("algorithm".into(), Start::Integer(algorithm));
        setup.plant.insert("noise_seed".into(), Start::Integer(4));
        setup.plant.insert("disturbance_amplitude".into(), Start::Real(0.03));
        let trace = simulate(&loop_fmus, &setup).unwrap();
        let n = trace.time.len() - 1;
        let stop = n as f64 * 1e-3;

        // Step by step: the error at every point equals the master's.
        let mut s = testbed.instantiate("testbed", false).unwrap();
        s.set_by_name("controller.algorithm", Start::Integer(algorithm)).unwrap();
        s.set_by_name("plant.noise_seed", Start::Integer(4)).unwrap();
        s.set_by_name("plant.disturbance_amplitude", Start::Real(0.03)).unwrap();
        s.setup_experiment(0.0, Some(stop)).unwrap();
        s.enter_initialization_mode().unwrap();
        s.exit_initialization_mode().unwrap();
        let outs =
            [vr("tracking_error"), vr("current"), vr("rms_error"), vr("peak_error"), vr("current_rms")];
        let mut v = [0.0; 5];
        for k in 0..=n {
            s.get_real(&outs, &mut v).unwrap();
            assert_eq!(v[0].to_bits(), trace.error[k].to_bits(), "algorithm {algorithm}: error at point {k}");
            assert_eq!(
                v[1].to_bits(),
                trace.current[k].to_bits(),
                "algorithm {algorithm}: current at point {k}"
            );
            if k < n {
                s.do_step(k as f64 * 1e-3, 1e-3).unwrap();
            }
        }
        let sum = trace.summary();
        assert!((v[2] / sum.rms_error - 1.0).abs() < 1e-12, "rms {} vs {}", v[2], sum.rms_error);
        assert_eq!(v[3], sum.peak_error);
        assert!((v[4] / sum.rms_current - 1.0).abs() < 1e-12);

        // One doStep over the whole scan gives the same final metrics.
        let mut w = testbed.instantiate("testbed-one-step", false).unwrap();
        w.set_by_name("controller.algorithm", Start::Integer(algorithm)).unwrap();
        w.set_by_name("plant.noise_seed", Start::Integer(4)).unwrap();
        w.set_by_name("plant.disturbance_amplitude", Start::Real(0.03)).unwrap();
        w.setup_experiment(0.0, Some(stop)).unwrap();
        w.enter_initialization_mode().unwrap();
        w.exit_initialization_mode().unwrap();
        w.do_step(0.0, stop).unwrap();
        let mut one = [0.0; 5];
        w.get_real(&outs, &mut one).unwrap();
        assert_eq!(one.map(f64::to_bits), v.map(f64::to_bits), "algorithm {algorithm}: one step vs many");
    }
}

#[test]
fn config_sections_reach_the_testbed_and_bad_steps_are_refused() {
    let cfg = Config::parse("[plant]\nmass = 12.5\n[testbed]\nstep = 0.002\n", "t").unwrap();
    let dir = export(&cfg);
    let testbed = Fmu::open(&dir.path().join("WaferStageTestbed.fmu")).unwrap();
    let mut s = testbed.instantiate("t", false).unwrap();
    s.setup_experiment(0.0, None).unwrap();
    s.enter_initialization_mode().unwrap();
    let mut v = [0.0; 2];
    s.get_real(&[testbed.real("plant.mass").unwrap(), testbed.real("step").unwrap()], &mut v).unwrap();
    assert_eq!(v, [12.5, 0.002]);
    s.exit_initialization_mode().unwrap();
    let err = s.do_step(0.0, 0.003).unwrap_err();
    assert!(err.0.contains("whole multiple"), "{err}");
    s.do_step(0.0, 0.004).unwrap();
}

#[test]
fn an_unstable_loop_is_reported_as_diverged() {
    let dir = export(&Config::default());
    let testbed = Fmu::open(&dir.path().join("WaferStageTestbed.fmu")).unwrap();
    let mut s = testbed.instantiate("t", true).unwrap();
    // A sliding-mode controller that believes the actuator's sign is reversed: positive feedback.
    s.set_by_name("controller.algorithm", Start::Integer(2)).unwrap();
    s.set_by_name("controller.B_nominal", Start::Real(-3.9124)).unwrap();
    s.setup_experiment(0.0, None).unwrap();
    s.enter_initialization_mode().unwrap();
    s.exit_initialization_mode().unwrap();
    s.do_step(0.0, 6.796).unwrap();
    let mut d = [false];
    s.get_boolean(&[testbed.variable("diverged").unwrap().1], &mut d).unwrap();
    assert!(d[0], "the loop should be marked diverged");
    assert!(s.messages().iter().any(|m| m.contains("diverged at t =")), "{:?}", s.messages());
}
