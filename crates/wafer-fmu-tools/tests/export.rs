//! The exporter: golden model descriptions, deterministic archives, configuration
//! overrides reaching the XML, and bad configurations rejected before any file is written.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use wafer_fmu::description::{ModelMeta, Start};
use wafer_fmu_tools::description::xml::{render, DefaultExperiment};
use wafer_fmu_tools::export::archive::{build, ArchiveSpec, Binary};
use wafer_fmu_tools::export::config::Config;

fn repo() -> PathBuf {
    // The repository root (this package is crates/wafer-fmu-tools).
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn default_experiment() -> DefaultExperiment {
    DefaultExperiment { start_time: 0.0, stop_time: 6.796, step_size: 1e-3 }
}

/// The committed `modelDescription/golden/*.xml` are what the default export writes.
/// Regenerate with `UPDATE_GOLDEN=1 cargo test --test export`.
#[test]
fn golden_model_descriptions_are_current() {
    for model in ModelMeta::all() {
        // The golden files do not pin the source revision (it changes with every commit).
        let xml = render(model, &BTreeMap::new(), Some(default_experiment()))
            .replace(wafer_fmu::description::REVISION, "REVISION");
        let path = repo().join("modelDescription/golden").join(format!("{}.xml", model.model_identifier));
        if std::env::var_os("UPDATE_GOLDEN").is_some() {
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, &xml).unwrap();
        }
        let golden = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            golden == xml,
            "{} differs from the generated description; run UPDATE_GOLDEN=1 cargo test --test export and review the diff",
            path.display()
        );
    }
}

/// The committed `modelDescription/golden/fmi3/*.xml` are what the FMI 3.0 export writes.
/// Regenerate with `UPDATE_GOLDEN=1 cargo test --test export`.
#[test]
fn golden_fmi3_model_descriptions_are_current() {
    for model in ModelMeta::all() {
        let xml =
            wafer_fmu_tools::description::xml3::render(model, &BTreeMap::new(), Some(default_experiment()))
                .replace(wafer_fmu::description::REVISION, "REVISION");
        let path =
            repo().join("modelDescription/golden/fmi3").join(format!("{}.xml", model.model_identifier));
        if std::env::var_os("UPDATE_GOLDEN").is_some() {
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, &xml).unwrap();
        }
        let golden = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            golden == xml,
            "{} differs from the generated description; run UPDATE_GOLDEN=1 cargo test --test export and review the diff",
            path.display()
        );
    }
}

/// FMI 3.0 value references are unique across all types, `time` is the one independent
/// variable, and every value reference of the XML resolves to its variable.
#[test]
fn fmi3_value_references_are_unique_and_resolve() {
    use wafer_fmu::description::{fmi3_vr, Fmi3Ref};
    for model in ModelMeta::all() {
        let xml = wafer_fmu_tools::description::xml3::render(model, &BTreeMap::new(), None);
        assert_eq!(xml.matches("causality=\"independent\"").count(), 1);
        assert!(xml.contains(&format!("<Float64 name=\"time\" valueReference=\"{}\"", fmi3_vr::TIME)));
        let mut seen = std::collections::BTreeSet::from([fmi3_vr::TIME]);
        for v in model.variables {
            assert!(
                seen.insert(v.fmi3_vr()),
                "{}: value reference {} twice",
                model.model_identifier,
                v.fmi3_vr()
            );
            match model.lookup_fmi3(v.fmi3_vr()) {
                Some(Fmi3Ref::Var(w)) => assert_eq!(w.name, v.name),
                other => panic!("{}: {other:?}", v.name),
            }
        }
        assert!(matches!(model.lookup_fmi3(fmi3_vr::TIME), Some(Fmi3Ref::Time)));
        assert!(model.lookup_fmi3(1).is_none() && model.lookup_fmi3(999_999).is_none());
    }
}

#[test]
fn default_experiment_stop_time_is_the_scan_duration() {
    let t = wafer_fmu_tools::export::trajectory_of(&Config::default()).unwrap();
    assert!((t.duration() - default_experiment().stop_time).abs() < 1e-12);
}

/// The plant's Model Exchange interface as a strict importer reads it: `applied_current`
/// follows the input `current` (the limit is not linear), the states carry the nominals
/// the solver gets from fmi2GetNominalsOfContinuousStates, and fmi2CompletedIntegratorStep
/// (which does nothing) is not needed; in FMI 3.0 the trajectory's outputs depend on
/// `time` (value reference 0).
#[test]
fn the_model_structure_says_what_each_unknown_depends_on() {
    let plant = ModelMeta::by_identifier("WaferStagePlant").unwrap();
    let index = |name: &str| plant.variables.iter().position(|v| v.name == name).unwrap() + 1;
    let xml = render(plant, &BTreeMap::new(), None);
    for (unknown, known, kind) in [
        ("applied_current", "current", "dependent"),
        ("position", "position", "constant"),
        ("velocity", "velocity", "constant"),
        ("position_measured", "position", "dependent"),
    ] {
        let line = format!(
            "<Unknown index=\"{}\" dependencies=\"{}\" dependenciesKind=\"{kind}\"/>",
            index(unknown),
            index(known)
        );
        assert!(xml.contains(&line), "{unknown}: expected {line}");
    }
    assert!(xml.contains("completedIntegratorStepNotNeeded=\"true\""));
    assert!(xml.contains("<Real unit=\"m\" nominal=\"0.001\"/>"));
    assert!(xml.contains("<Real unit=\"m/s\" derivative=\"4\" nominal=\"0.1\"/>"));

    let xml3 = wafer_fmu_tools::description::xml3::render(plant, &BTreeMap::new(), None);
    let vr = |name: &str| plant.by_name(name).unwrap().fmi3_vr();
    assert!(xml3.contains(&format!(
        "<Output valueReference=\"{}\" dependencies=\"{}\" dependenciesKind=\"dependent\"/>",
        vr("applied_current"),
        vr("current")
    )));
    assert!(xml3.contains("needsCompletedIntegratorStep=\"false\""));
    assert_eq!(xml3.matches(" nominal=\"").count(), 2);

    let trajectory = ModelMeta::by_identifier("ScanTrajectory").unwrap();
    let xml3 = wafer_fmu_tools::description::xml3::render(trajectory, &BTreeMap::new(), None);
    let outputs =
        trajectory.variables.iter().filter(|v| v.causality == wafer_fmu::description::Causality::Output);
    for v in outputs {
        let line = format!(
            "<Output valueReference=\"{}\" dependencies=\"0\" dependenciesKind=\"dependent\"/>",
            v.fmi3_vr()
        );
        assert!(xml3.contains(&line), "{}: expected {line}", v.name);
    }
}

#[test]
fn controller_outputs_have_no_direct_feedthrough() {
    let m = ModelMeta::by_identifier("WaferStageController").unwrap();
    let xml = render(m, &BTreeMap::new(), None);
    let outputs =
        m.variables.iter().filter(|v| v.causality == wafer_fmu::description::Causality::Output).count();
    assert_eq!(outputs, 7);
    assert_eq!(xml.matches("dependencies=\"\"").count(), outputs);
    assert!(xml.contains("guid=\"{") && xml.contains(m.guid));
}

#[test]
fn archives_are_deterministic_and_carry_the_overrides() {
    let binaries = [Binary { platform: "linux64", extension: "so", bytes: b"not a real library".to_vec() }];
    let cfg = Config::parse("[plant]\nmass = 12.5\nnoise_seed = 7\n", "t").unwrap();
    let model = ModelMeta::by_identifier("WaferStagePlant").unwrap();
    let spec = ArchiveSpec {
        model,
        version: wafer_fmu::description::FmiVersion::V2,
        overrides: cfg.of("WaferStagePlant"),
        experiment: Some(default_experiment()),
        binaries: &binaries,
        extra: vec![],
    };
    let a = build(&spec).unwrap();
    let b = build(&spec).unwrap();
    assert_eq!(a, b, "two builds of the same archive differ");
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(a)).unwrap();
    let names: Vec<String> =
        (0..zip.len()).map(|i| zip.by_index(i).unwrap().name().unwrap().to_string()).collect();
    assert_eq!(
        names,
        ["modelDescription.xml", "binaries/linux64/WaferStagePlant.so", "resources/start_values.toml"]
    );
    let mut xml = String::new();
    std::io::Read::read_to_string(&mut zip.by_name("modelDescription.xml").unwrap(), &mut xml).unwrap();
    assert!(xml.contains("name=\"mass\""));
    assert!(xml.contains("start=\"12.5\""), "override missing from the XML");
    let mut res = String::new();
    std::io::Read::read_to_string(&mut zip.by_name("resources/start_values.toml").unwrap(), &mut res)
        .unwrap();
    let parsed = wafer_fmu::fmi2::resources::StartValues::parse(model, &res).unwrap();
    assert_eq!(parsed.values["mass"], Start::Real(12.5));
    assert_eq!(parsed.values["noise_seed"], Start::Integer(7));
}

/// The repository root: the command runs where a user runs it (presets/, results/).
const REPO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

fn exporter() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_wafer-fmu"))
}

fn files_in(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .map(|r| r.flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect())
        .unwrap_or_default()
}

#[test]
fn bad_configurations_write_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    for (text, needle) in [
        ("[plant]\nmass = -1.0\n", "mass = -1 is out of range"),
        ("[plant]\nmasss = 1.0\n", "no parameter masss"),
        ("[controller]\nh1 = \"big\"\n", "h1 must be a Real"),
        ("[trajectory]\nscan_velocity = 5.0\n", "scan_velocity"),
        ("[sensor]\nx = 1\n", "unknown key or section [sensor]"),
        ("not toml at all [", "not valid TOML"),
    ] {
        let cfg = tmp.path().join("bad.toml");
        std::fs::write(&cfg, text).unwrap();
        let out = tmp.path().join("out");
        let r = Command::new(exporter())
            .current_dir(REPO)
            .args(["export", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(!r.status.success(), "{text:?} was accepted");
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(err.contains(needle), "{text:?}: message {err:?} does not mention {needle:?}");
        assert!(files_in(&out).is_empty(), "{text:?} left files: {:?}", files_in(&out));
    }
}

#[test]
fn unwritable_output_folder_is_reported() {
    let tmp = tempfile::tempdir().unwrap();
    let blocker = tmp.path().join("file");
    std::fs::write(&blocker, "x").unwrap();
    let r = Command::new(exporter())
        .current_dir(REPO)
        .args(["export", "--out"])
        .arg(blocker.join("sub"))
        .output()
        .unwrap();
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("cannot create the output folder"));
}

#[test]
fn export_writes_four_loadable_archives() {
    let tmp = tempfile::tempdir().unwrap();
    let r = Command::new(exporter())
        .current_dir(REPO)
        .args(["export", "--out"])
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let mut names = files_in(tmp.path());
    names.sort();
    assert_eq!(
        names,
        ["ScanTrajectory.fmu", "WaferStageController.fmu", "WaferStagePlant.fmu", "WaferStageTestbed.fmu"]
    );
    let first = std::fs::read(tmp.path().join("WaferStagePlant.fmu")).unwrap();
    let r = Command::new(exporter())
        .current_dir(REPO)
        .args(["export", "--out"])
        .arg(tmp.path())
        .output()
        .unwrap();
    assert!(r.status.success());
    assert_eq!(first, std::fs::read(tmp.path().join("WaferStagePlant.fmu")).unwrap(), "re-export differs");
    for name in names {
        wafer_fmu_tools::import::host::Fmu::open(&tmp.path().join(&name)).unwrap();
    }
}
