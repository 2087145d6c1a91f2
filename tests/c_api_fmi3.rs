//! The FMI 3.0 interface through dlopen, used as an importer does: the three-FMU loop
//! equals the native (FMI 2.0) master bit for bit for every algorithm, the FMI 3.0 testbed
//! runs a whole scan in one doStep with the FMI 2.0 metrics, FMU states round-trip and are
//! byte-identical to the FMI 2.0 ones, and every function of fmi3Functions.h is exported.

mod common3;

use common3::*;
use std::ffi::CStr;
use std::ptr;
use wafer_fmu::description::Start;
use wafer_fmu_tools::export::config::Config;
use wafer_fmu_tools::import::host::Fmu;
use wafer_fmu_tools::master::{simulate, LoopFmus, LoopSetup};

fn meta(id: &str) -> &'static ModelMeta {
    ModelMeta::by_identifier(id).unwrap()
}

#[test]
fn every_function_of_the_header_is_exported_and_the_version_is_3_0() {
    assert_eq!(FUNCTIONS3.len(), 75);
    let api = api3();
    let v = unsafe { CStr::from_ptr((api.GetVersion)()) };
    assert_eq!(v.to_str().unwrap(), "3.0");
}

/// The closed loop through the FMI 3.0 functions, without clocks
/// (`common3::clocked_loop`; `c_api_fmi3_clocks.rs` runs it with them).
fn fmi3_loop(algorithm: i64, stop: f64) -> (Vec<f64>, Vec<f64>) {
    clocked_loop(Mode::Steps, algorithm, stop)
}

#[test]
fn the_fmi3_loop_equals_the_fmi2_master_bit_for_bit_for_every_algorithm() {
    let dir = tempfile::tempdir().unwrap();
    let lib = wafer_fmu_tools::export::find_library().unwrap();
    wafer_fmu_tools::export::export(&Config::default(), &lib, dir.path()).unwrap();
    let fmus = LoopFmus::open(dir.path()).unwrap();
    for algorithm in 1..=4 {
        let mut setup = LoopSetup::default();
        setup.controller.insert("algorithm".into(), Start::Integer(algorithm));
        setup.plant.insert("noise_seed".into(), Start::Integer(4));
        setup.plant.insert("disturbance_amplitude".into(), Start::Real(0.03));
        setup.stop = Some(1.5);
        let trace = simulate(&fmus, &setup).unwrap();
        let (error, current) = fmi3_loop(i64::from(algorithm), 1.5);
        assert_eq!(error.len(), trace.error.len());
        for k in 0..error.len() {
            assert_eq!(error[k].to_bits(), trace.error[k].to_bits(), "algorithm {algorithm}: error at {k}");
            assert_eq!(
                current[k].to_bits(),
                trace.current[k].to_bits(),
                "algorithm {algorithm}: current at {k}"
            );
        }
    }
}

#[test]
fn the_fmi3_testbed_runs_a_scan_in_one_step_with_the_fmi2_metrics() {
    let dir = tempfile::tempdir().unwrap();
    let lib = wafer_fmu_tools::export::find_library().unwrap();
    wafer_fmu_tools::export::export(&Config::default(), &lib, dir.path()).unwrap();
    let testbed2 = Fmu::open(&dir.path().join("WaferStageTestbed.fmu")).unwrap();
    let m = meta("WaferStageTestbed");
    let outs = ["tracking_error", "current", "rms_error", "peak_error", "current_rms"];
    let stop = 6.796;
    for algorithm in 1..=4 {
        let mut s = testbed2.instantiate("fmi2", false).unwrap();
        s.set_by_name("controller.algorithm", Start::Integer(algorithm)).unwrap();
        s.setup_experiment(0.0, Some(stop)).unwrap();
        s.enter_initialization_mode().unwrap();
        s.exit_initialization_mode().unwrap();
        s.do_step(0.0, stop).unwrap();
        let vr2: Vec<u32> = outs.iter().map(|n| testbed2.real(n).unwrap()).collect();
        let mut v2 = vec![0.0; outs.len()];
        s.get_real(&vr2, &mut v2).unwrap();

        let t3 = Inst3::new(m, "fmi3");
        assert_eq!(t3.set_i64(&[t3.vr("controller.algorithm")], &[i64::from(algorithm)]), fmi3OK);
        t3.init(Some(stop));
        let (status, last) = t3.step(0.0, stop);
        assert_eq!(status, fmi3OK, "{}", t3.log.text());
        assert_eq!(last, stop);
        let vr3: Vec<u32> = outs.iter().map(|n| t3.vr(n)).collect();
        let v3 = t3.get_f64(&vr3);
        assert_eq!(
            v3.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            v2.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            "algorithm {algorithm}"
        );
        assert!(v3[2] > 0.0 && v3[2].is_finite());
    }
}

#[test]
fn fmu_states_round_trip_and_serialize_like_fmi2() {
    let api = api3();
    let m = meta("WaferStageController");
    let i = Inst3::new(m, "state");
    i.init(None);
    let inputs = ["position_measured", "reference_position"].map(|v| i.vr(v));
    assert_eq!(i.set_f64(&inputs, &[1e-4, 2e-4]), fmi3OK);
    for k in 0..10 {
        assert_eq!(i.step(k as f64 * 1e-3, 1e-3).0, fmi3OK);
    }
    let mut st: fmi3FMUState = ptr::null_mut();
    assert_eq!(unsafe { (api.GetFMUState)(i.c, &mut st) }, fmi3OK);
    let out = [i.vr("current"), i.vr("u_nn")];
    let at10 = i.get_f64(&out);
    for k in 10..20 {
        assert_eq!(i.step(k as f64 * 1e-3, 1e-3).0, fmi3OK);
    }
    let at20 = i.get_f64(&out);
    assert_eq!(unsafe { (api.SetFMUState)(i.c, st) }, fmi3OK);
    assert_eq!(i.get_f64(&out), at10);
    let mut size = 0usize;
    assert_eq!(unsafe { (api.SerializedFMUStateSize)(i.c, st, &mut size) }, fmi3OK);
    let mut bytes = vec![0u8; size];
    assert_eq!(unsafe { (api.SerializeFMUState)(i.c, st, bytes.as_mut_ptr(), size) }, fmi3OK);
    assert_eq!(&bytes[..8], b"WSFMUST\0");
    // A second instance continues from the deserialized state exactly as the first.
    let j = Inst3::new(m, "state-2");
    let mut st2: fmi3FMUState = ptr::null_mut();
    assert_eq!(unsafe { (api.DeserializeFMUState)(j.c, bytes.as_ptr(), size, &mut st2) }, fmi3OK);
    assert_eq!(unsafe { (api.SetFMUState)(j.c, st2) }, fmi3OK);
    for k in 10..20 {
        assert_eq!(j.step(k as f64 * 1e-3, 1e-3).0, fmi3OK);
    }
    assert_eq!(j.get_f64(&out), at20);
    assert_eq!(unsafe { (api.FreeFMUState)(i.c, &mut st) }, fmi3OK);
    assert!(st.is_null());
    assert_eq!(unsafe { (api.FreeFMUState)(j.c, &mut st2) }, fmi3OK);

    // The same state through FMI 2.0 (the Rust host) serializes to the same bytes: one
    // versioned, checksummed format.
    let dir = tempfile::tempdir().unwrap();
    let lib = wafer_fmu_tools::export::find_library().unwrap();
    wafer_fmu_tools::export::export(&Config::default(), &lib, dir.path()).unwrap();
    let fmu = Fmu::open(&dir.path().join("WaferStageController.fmu")).unwrap();
    let mut s = fmu.instantiate("fmi2", false).unwrap();
    s.setup_experiment(0.0, None).unwrap();
    s.enter_initialization_mode().unwrap();
    s.exit_initialization_mode().unwrap();
    let vr2 = ["position_measured", "reference_position"].map(|n| fmu.real(n).unwrap());
    s.set_real(&vr2, &[1e-4, 2e-4]).unwrap();
    for k in 0..10 {
        s.do_step(k as f64 * 1e-3, 1e-3).unwrap();
    }
    let saved = s.get_state().unwrap();
    let bytes2 = s.serialize_state(&saved).unwrap();
    assert_eq!(bytes2, bytes, "FMI 2.0 and FMI 3.0 serialize the same state differently");
}

/// FMI 3.0 as FMI 2.0: with the default start values (ANN_FSA, h2 = 30 outside Theorem 1)
/// fmi3ExitInitializationMode returns fmi3OK and logMessage gets the notice with the
/// warning status and category.
#[test]
fn the_theorem_notice_is_logged_while_fmi3_exit_initialization_returns_ok() {
    for id in ["WaferStageController", "WaferStageTestbed"] {
        let i = Inst3::new(meta(id), "notice");
        let api = api3();
        // SAFETY: a live instance.
        unsafe {
            assert_eq!((api.EnterInitializationMode)(i.c, 0, 0.0, 0.0, 0, 0.0), fmi3OK, "{}", i.log.text());
            i.log.take();
            assert_eq!((api.ExitInitializationMode)(i.c), fmi3OK, "{id}: {}", i.log.text());
        }
        let log = i.log.take();
        let notice: Vec<&Message3> = log.iter().filter(|m| m.text.contains("Theorem 1")).collect();
        assert_eq!(notice.len(), 1, "{id}: {log:?}");
        assert_eq!(notice[0].status, fmi3Warning as i32, "{id}");
        assert_eq!(notice[0].category, "logStatusWarning", "{id}");
        assert_eq!(i.step(0.0, 1e-3).0, fmi3OK, "{id}: the first step");
    }
}
