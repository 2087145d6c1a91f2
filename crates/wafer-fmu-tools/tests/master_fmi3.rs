//! The native master on FMI 3.0 archives: the folder written by `export --fmi-version 3`
//! runs the loop through the FMI 3.0 host with the names and value references of its own
//! descriptions, and gives the FMI 2.0 traces bit for bit for every algorithm (through the
//! library and through `wafer-fmu simulate`, whose CSV is byte-identical); a folder mixing
//! both versions does too; a refused FMI 3.0 call is reported with the function, its
//! status and the FMU's message. (FMI 3.0 plants given with `--plant`: `plant_kinds.rs`.)

mod common;

use common::export;
use std::path::{Path, PathBuf};
use std::process::Command;
use wafer_fmu::description::{fmi3_vr, FmiVersion, Start};
use wafer_fmu_tools::import::any::AnyFmu;
use wafer_fmu_tools::import::description::Description;
use wafer_fmu_tools::master::{simulate, LoopFmus, LoopSetup, Trace};

/// The repository root: the command runs where a user runs it.
const REPO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

const LOOP: [&str; 3] = ["ScanTrajectory.fmu", "WaferStageController.fmu", "WaferStagePlant.fmu"];

fn setup(algorithm: i32, stop: Option<f64>) -> LoopSetup {
    let mut s = LoopSetup { stop, ..LoopSetup::default() };
    s.controller.insert("algorithm".into(), Start::Integer(algorithm));
    s.plant.insert("noise_seed".into(), Start::Integer(4));
    s.plant.insert("disturbance_amplitude".into(), Start::Real(0.03));
    s
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn assert_same(a: &Trace, b: &Trace, what: &str) {
    for (name, x, y) in [
        ("time", &a.time, &b.time),
        ("reference", &a.reference, &b.reference),
        ("reference_velocity", &a.reference_velocity, &b.reference_velocity),
        ("measured", &a.measured, &b.measured),
        ("position", &a.position, &b.position),
        ("error", &a.error, &b.error),
        ("current", &a.current, &b.current),
    ] {
        assert_eq!(x.len(), y.len(), "{what}: {name} lengths");
        if let Some(k) = (0..x.len()).find(|&k| x[k].to_bits() != y[k].to_bits()) {
            panic!("{what}: {name}[{k}] = {:e} (FMI 2.0) but {:e}", x[k], y[k]);
        }
    }
}

#[test]
fn fmi3_descriptions_are_read_with_their_own_value_references_and_types() {
    let (d2, d3) = (export(FmiVersion::V2), export(FmiVersion::V3));
    for name in LOOP.iter().chain(&["WaferStageTestbed.fmu"]) {
        let (a, _) = Description::read_archive(&d2.path().join(name)).unwrap();
        let (b, _) = Description::read_archive(&d3.path().join(name)).unwrap();
        assert!(!a.is_fmi3() && b.is_fmi3(), "{name}");
        assert_eq!(b.co_simulation, a.co_simulation, "{name}");
        // FMI 3.0 adds the independent variable `time` and the controller's clock `sample`;
        // every other variable keeps its name and causality, with the value reference of
        // its base type, and a clocked one is discrete.
        let time = b.variable("time").unwrap();
        assert_eq!((time.value_reference, time.causality.as_str()), (fmi3_vr::TIME, "independent"));
        let clocks: Vec<_> = b.variables.iter().filter(|v| v.type_name == "Clock").collect();
        assert_eq!(b.variables.len(), a.variables.len() + 1 + clocks.len(), "{name}");
        let controller = *name == "WaferStageController.fmu";
        assert_eq!(clocks.len(), usize::from(controller), "{name}");
        assert_eq!((b.has_event_mode, b.scheduled_execution), (controller, controller), "{name}");
        if controller {
            assert_eq!((clocks[0].name.as_str(), clocks[0].value_reference), ("sample", fmi3_vr::clock(0)));
        }
        for v2 in &a.variables {
            let v3 = b.variable(&v2.name).unwrap_or_else(|| panic!("{name}: no {} in FMI 3.0", v2.name));
            let kind = v2.kind.unwrap();
            assert_eq!(v3.kind, Some(kind), "{name}.{}", v2.name);
            assert_eq!(v3.value_reference, fmi3_vr::of(kind, v2.value_reference), "{name}.{}", v2.name);
            let clocked = controller && v2.causality == "input";
            let variability = if clocked { "discrete" } else { v2.variability.as_str() };
            assert_eq!(
                (v3.causality.as_str(), v3.variability.as_str()),
                (v2.causality.as_str(), variability),
                "{name}.{}",
                v2.name
            );
            assert_eq!(v3.unit, v2.unit, "{name}.{}", v2.name);
            let type3 = match v2.type_name.as_str() {
                "Real" => "Float64",
                "Integer" => "Int32",
                t => t,
            };
            assert_eq!(v3.type_name, type3, "{name}.{}", v2.name);
        }
    }
}

#[test]
fn fmi3_archives_give_the_fmi2_traces_bit_for_bit_for_every_algorithm() {
    let (d2, d3) = (export(FmiVersion::V2), export(FmiVersion::V3));
    let (f2, f3) = (LoopFmus::open(d2.path()).unwrap(), LoopFmus::open(d3.path()).unwrap());
    for f in [&f3.trajectory, &f3.controller, &f3.plant] {
        assert!(matches!(f, AnyFmu::V3(_)), "{} is not loaded with the FMI 3.0 host", f.model_identifier());
    }
    assert!(matches!(f2.controller, AnyFmu::V2(_)));
    let mut currents = Vec::new();
    for (algorithm, label) in [(1, "PID"), (2, "SMC"), (3, "FOSTA"), (4, "ANN-FSA")] {
        let s = setup(algorithm, Some(0.4));
        let a = simulate(&f2, &s).unwrap();
        let b = simulate(&f3, &s).unwrap();
        assert_eq!(a.time.len(), 401);
        assert_same(&a, &b, label);
        assert!(a.current.iter().any(|&u| u != 0.0), "{label}: the controller never acted");
        currents.push(bits(&b.current));
    }
    // The algorithm (an Enumeration, set with fmi3SetInt64) reaches the controller.
    for i in 0..currents.len() {
        for j in i + 1..currents.len() {
            assert_ne!(currents[i], currents[j], "algorithms {} and {} give the same current", i + 1, j + 1);
        }
    }
    // Without a stop time the master reads the trajectory's duration in Initialization
    // Mode and resets the trajectory (fmi3Reset) before the run: the whole scan.
    let a = simulate(&f2, &setup(4, None)).unwrap();
    let b = simulate(&f3, &setup(4, None)).unwrap();
    assert!(a.time.len() > 5000, "{} points", a.time.len());
    assert_same(&a, &b, "whole scan");
}

#[test]
fn a_folder_mixing_fmi2_and_fmi3_archives_runs_the_same_loop() {
    let (d2, d3) = (export(FmiVersion::V2), export(FmiVersion::V3));
    let mixed = tempfile::tempdir().unwrap();
    std::fs::copy(d3.path().join(LOOP[1]), mixed.path().join(LOOP[1])).unwrap();
    for name in [LOOP[0], LOOP[2]] {
        std::fs::copy(d2.path().join(name), mixed.path().join(name)).unwrap();
    }
    let f2 = LoopFmus::open(d2.path()).unwrap();
    let fm = LoopFmus::open(mixed.path()).unwrap();
    assert!(matches!(fm.controller, AnyFmu::V3(_)) && matches!(fm.plant, AnyFmu::V2(_)));
    for algorithm in 1..=4 {
        let s = setup(algorithm, Some(0.3));
        assert_same(&simulate(&f2, &s).unwrap(), &simulate(&fm, &s).unwrap(), &format!("mixed, {algorithm}"));
    }
}

fn cli_simulate(fmus: &Path, csv: &Path, algorithm: &str) -> String {
    let out = Command::new(PathBuf::from(env!("CARGO_BIN_EXE_wafer-fmu")))
        .current_dir(REPO)
        .args(["simulate", "--stop", "0.5", "--set"])
        .arg(format!("controller.algorithm={algorithm}"))
        .args(["--set", "plant.noise_seed=3", "--fmus"])
        .arg(fmus)
        .arg("--csv")
        .arg(csv)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn the_simulate_command_writes_the_same_csv_from_fmi3_archives() {
    let (d2, d3) = (export(FmiVersion::V2), export(FmiVersion::V3));
    let tmp = tempfile::tempdir().unwrap();
    for algorithm in ["PID", "ANN_FSA"] {
        let (c2, c3) = (tmp.path().join("fmi2.csv"), tmp.path().join("fmi3.csv"));
        let s2 = cli_simulate(d2.path(), &c2, algorithm);
        let s3 = cli_simulate(d3.path(), &c3, algorithm);
        assert_eq!(s3, s2, "{algorithm}: summaries");
        let (b2, b3) = (std::fs::read(&c2).unwrap(), std::fs::read(&c3).unwrap());
        assert_eq!(String::from_utf8_lossy(&b2).lines().count(), 502, "{algorithm}");
        assert!(b3 == b2, "{algorithm}: the FMI 3.0 CSV differs from the FMI 2.0 one");
    }
}

#[test]
fn a_refused_fmi3_call_names_the_function_the_status_and_the_fmu_message() {
    let d3 = export(FmiVersion::V3);
    let f3 = LoopFmus::open(d3.path()).unwrap();
    let e = simulate(&f3, &setup(9, Some(0.1))).unwrap_err().to_string();
    for part in [
        "WaferStageController: fmi3SetInt64 returned fmi3Error",
        "algorithm = 9 is out of range; expected a value in [1.0, 4.0]",
    ] {
        assert!(e.contains(part), "{part:?} not in {e}");
    }
    let mut s = setup(1, Some(0.1));
    s.controller.insert("sample_period".into(), Start::Real(-1.0));
    let e = simulate(&f3, &s).unwrap_err().to_string();
    for part in ["WaferStageController: fmi3SetFloat64 returned fmi3Error", "sample_period"] {
        assert!(e.contains(part), "{part:?} not in {e}");
    }
    // A name the description does not declare, and a value of the wrong type.
    let mut s = setup(1, Some(0.1));
    s.plant.insert("no_such_parameter".into(), Start::Real(1.0));
    let e = simulate(&f3, &s).unwrap_err().to_string();
    assert!(e.contains("WaferStagePlant has no variable no_such_parameter"), "{e}");
    let mut s = setup(1, Some(0.1));
    s.plant.insert("noise_seed".into(), Start::Real(1.5));
    let e = simulate(&f3, &s).unwrap_err().to_string();
    assert!(e.contains("noise_seed is an Int32 variable; Real(1.5) does not fit"), "{e}");
    // Through the CLI: a communication step of more than 10^7 controller samples is
    // refused by fmi3DoStep.
    let out = Command::new(PathBuf::from(env!("CARGO_BIN_EXE_wafer-fmu")))
        .current_dir(REPO)
        .args(["simulate", "--stop", "1", "--step", "1", "--set", "controller.sample_period=1e-9", "--fmus"])
        .arg(d3.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    for part in ["WaferStageController: fmi3DoStep returned fmi3Error", "10^7 samples"] {
        assert!(stderr.contains(part), "{part:?} not in {stderr}");
    }
}

/// A copy of `archive` with `fmiVersion="from"` of its description replaced by `to`.
fn with_version(archive: &Path, out: &Path, from: &str, to: &str) {
    use std::io::{Read, Write};
    let mut src = zip::ZipArchive::new(std::fs::File::open(archive).unwrap()).unwrap();
    let mut dst = zip::ZipWriter::new(std::fs::File::create(out).unwrap());
    for i in 0..src.len() {
        let mut f = src.by_index(i).unwrap();
        let name = f.name().unwrap().into_owned();
        let mut data = Vec::new();
        f.read_to_end(&mut data).unwrap();
        if name == "modelDescription.xml" {
            let xml = String::from_utf8(data).unwrap();
            let edited = xml.replace(&format!("fmiVersion=\"{from}\""), &format!("fmiVersion=\"{to}\""));
            assert_ne!(edited, xml);
            data = edited.into_bytes();
        }
        dst.start_file(name, zip::write::SimpleFileOptions::default()).unwrap();
        dst.write_all(&data).unwrap();
    }
    dst.finish().unwrap();
}

#[test]
fn an_archive_of_another_fmi_version_is_refused_with_the_versions_expected() {
    let d3 = export(FmiVersion::V3);
    let dir = tempfile::tempdir().unwrap();
    for name in LOOP {
        std::fs::copy(d3.path().join(name), dir.path().join(name)).unwrap();
    }
    with_version(&d3.path().join(LOOP[1]), &dir.path().join(LOOP[1]), "3.0", "1.0");
    let e = LoopFmus::open(dir.path()).err().unwrap();
    for part in ["WaferStageController is an FMI \"1.0\" FMU", "expected FMI 2.0 or 3.0 Co-Simulation"] {
        assert!(e.contains(part), "{part:?} not in {e}");
    }
}
