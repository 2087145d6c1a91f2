//! The exported archives against their binary, and the resource locations a host may pass
//! to fmi2Instantiate.

mod common;

use common::*;
use quick_xml::events::Event;
use std::path::{Path, PathBuf};
use std::ptr;
use wafer_fmu_tools::export::config::Config;

/// A ScalarVariable of modelDescription.xml.
#[derive(Debug, Clone)]
struct XmlVar {
    name: String,
    vr: u32,
    causality: String,
    ty: String,
    start: Option<String>,
}

struct Description {
    guid: String,
    model_identifier: String,
    vars: Vec<XmlVar>,
}

fn parse(xml: &str) -> Description {
    let mut reader = quick_xml::Reader::from_str(xml);
    let (mut guid, mut id) = (None, None);
    let mut vars = Vec::new();
    let mut current: Option<XmlVar> = None;
    loop {
        match reader.read_event().expect("well-formed modelDescription.xml") {
            Event::Start(e) | Event::Empty(e) => {
                let attr = |name: &[u8]| -> Option<String> {
                    e.attributes()
                        .flatten()
                        .find(|a| a.key.as_ref() == name)
                        .and_then(|a| a.unescape_value().ok().map(|v| v.into_owned()))
                };
                match e.name().as_ref() {
                    b"fmiModelDescription" => guid = attr(b"guid"),
                    b"CoSimulation" => id = attr(b"modelIdentifier"),
                    b"ScalarVariable" => {
                        current = Some(XmlVar {
                            name: attr(b"name").expect("name"),
                            vr: attr(b"valueReference").expect("valueReference").parse().expect("a number"),
                            causality: attr(b"causality").unwrap_or_else(|| "local".into()),
                            ty: String::new(),
                            start: None,
                        })
                    }
                    t @ (b"Real" | b"Integer" | b"Enumeration" | b"Boolean" | b"String") => {
                        if let Some(mut v) = current.take() {
                            v.ty = String::from_utf8_lossy(t).into_owned();
                            v.start = attr(b"start");
                            vars.push(v);
                        }
                    }
                    _ => {}
                }
            }
            Event::Eof => break,
            _ => {}
        }
    }
    Description { guid: guid.expect("guid"), model_identifier: id.expect("modelIdentifier"), vars }
}

/// One unpacked archive, its binary loaded.
struct Unpacked {
    model: Model,
    dir: PathBuf,
    desc: Description,
    api: &'static Api,
}

fn unzip(archive: &Path, dir: &Path) {
    let f = std::fs::File::open(archive).unwrap();
    zip::ZipArchive::new(f).unwrap().extract(dir).unwrap();
}

/// Exports the three archives with `cfg` into `tmp` and unpacks each.
fn export_and_unpack(cfg: &Config, tmp: &Path) -> Vec<Unpacked> {
    let out = tmp.join("out");
    let archives = wafer_fmu_tools::export::export(cfg, &lib_path(), &out).expect("export");
    assert_eq!(archives.len(), 4);
    // The three loop components; the testbed has its own tests (tests/testbed.rs).
    archives
        .iter()
        .filter(|a| !a.ends_with("WaferStageTestbed.fmu"))
        .map(|a| {
            let id = a.file_stem().unwrap().to_string_lossy().into_owned();
            let dir = tmp.join(&id);
            unzip(a, &dir);
            let desc = parse(&std::fs::read_to_string(dir.join("modelDescription.xml")).unwrap());
            let model = Model::ALL.into_iter().find(|m| m.id() == id).expect("one of the three models");
            assert_eq!(desc.model_identifier, id);
            assert_eq!(desc.guid, model.guid(), "{id}: the XML's GUID is the binary's");
            let so = dir.join("binaries").join("linux64").join(format!("{id}.so"));
            // Each copy is a separate file, so the loader maps it anew: this is the archive's binary.
            let api: &'static Api = Box::leak(Box::new(Api::load(&so)));
            Unpacked { model, dir, desc, api }
        })
        .collect()
}

impl Unpacked {
    fn instantiate(&self) -> Inst {
        let args = Args {
            guid: Some(self.desc.guid.clone()),
            resources: Some(file_uri(&self.dir.join("resources"))),
            ..Args::new(self.model)
        };
        instantiate_with(self.api, self.model, &args)
            .unwrap_or_else(|m| panic!("{}: fmi2Instantiate: {}", self.model.id(), describe(&m)))
    }
}

/// Reads every variable with a start value through the C API right after
/// fmi2EnterInitializationMode and compares it with the XML.
fn xml_starts_equal_binary(u: &Unpacked) {
    let i = u.instantiate();
    i.ok(i.setup(0.0, None), "setup");
    i.ok(i.enter(), "enter");
    let mut checked = 0;
    let mut mismatches = Vec::new();
    for v in &u.desc.vars {
        let got = match v.ty.as_str() {
            "Real" => {
                let (s, x) = i.get_real(&[v.vr]);
                (s, x[0].to_bits() as i128, format!("{}", x[0]))
            }
            "Integer" | "Enumeration" => {
                let (s, x) = i.get_integer(&[v.vr]);
                (s, x[0] as i128, x[0].to_string())
            }
            "Boolean" => {
                let (s, x) = i.get_boolean(&[v.vr]);
                (s, x[0] as i128, x[0].to_string())
            }
            other => panic!("{}: unexpected type {other}", v.name),
        };
        if got.0 != fmi2OK {
            let f = if v.ty == "Enumeration" { "Integer" } else { v.ty.as_str() };
            mismatches.push(format!(
                "{} ({} vr {}): fmi2Get{f} = {:?}: {}",
                v.name,
                v.ty,
                v.vr,
                got.0,
                describe(&i.log.take())
            ));
            continue;
        }
        let Some(start) = &v.start else { continue };
        let want: i128 = match v.ty.as_str() {
            "Real" => {
                start.parse::<f64>().unwrap_or_else(|_| panic!("{}: start {start:?}", v.name)).to_bits()
                    as i128
            }
            "Boolean" => match start.as_str() {
                "true" => 1,
                "false" => 0,
                s => panic!("{}: Boolean start {s:?}", v.name),
            },
            _ => start.parse::<i64>().unwrap() as i128,
        };
        if got.1 != want {
            mismatches
                .push(format!("{} ({}, {}): XML start {start}, binary {}", v.name, v.ty, v.causality, got.2));
        }
        checked += 1;
    }
    let n = mismatches.len();
    mismatches.truncate(4);
    assert!(
        n == 0,
        "{}: XML and binary disagree for {n} variables, e.g.:\n  {}",
        u.model.id(),
        mismatches.join("\n  ")
    );
    assert!(checked >= 5, "{}: only {checked} start values checked", u.model.id());
    // Every value reference of the XML is one the binary knows, and no more.
    for (ty, n) in [("Real", VarType::Real), ("Integer", VarType::Integer), ("Boolean", VarType::Boolean)] {
        let count =
            u.desc.vars.iter().filter(|v| v.ty == ty || (ty == "Integer" && v.ty == "Enumeration")).count();
        assert_eq!(count, u.model.count(n), "{}: number of {ty} variables", u.model.id());
    }
    assert!(u.desc.vars.iter().all(|v| v.ty != "String"));
}

fn default_archive(model: Model) {
    let tmp = tempfile::tempdir().unwrap();
    let all = export_and_unpack(&Config::default(), tmp.path());
    let u = all.iter().find(|u| u.model == model).unwrap();
    xml_starts_equal_binary(u);
}

#[test]
fn default_trajectory_archive_xml_starts_equal_the_binary() {
    default_archive(Model::Trajectory);
}

#[test]
fn default_plant_archive_xml_starts_equal_the_binary() {
    default_archive(Model::Plant);
}

/// The controller's default algorithm is ANN_FSA: reading values in initialization mode
/// initializes it, which works once that controller exists.
#[test]
fn default_controller_archive_xml_starts_equal_the_binary() {
    default_archive(Model::Controller);
}

fn xml_start(u: &Unpacked, name: &str) -> String {
    u.desc.vars.iter().find(|v| v.name == name).and_then(|v| v.start.clone()).unwrap()
}

#[test]
fn overridden_archives_xml_and_binary_agree() {
    let cfg = Config::parse(
        "[plant]\nmass = 12.5\ndisturbance_amplitude = 0.03\nnoise_seed = 9\n\
         [trajectory]\ncycles = 3\n\
         [controller]\nalgorithm = \"PID\"\npid_feedforward = true\n",
        "t",
    )
    .expect("a valid configuration");
    let tmp = tempfile::tempdir().unwrap();
    let all = export_and_unpack(&cfg, tmp.path());
    for u in &all {
        xml_starts_equal_binary(u);
    }
    let p = all.iter().find(|u| u.model == Model::Plant).unwrap();
    assert_eq!(xml_start(p, "mass"), "12.5");
    let i = p.instantiate();
    i.ok(i.setup(0.0, None), "setup");
    i.ok(i.enter(), "enter");
    assert_eq!(i.real(plant::vr::MASS), 12.5);
    assert_eq!(i.integer(plant::vr::NOISE_SEED), 9);
    let c = all.iter().find(|u| u.model == Model::Controller).unwrap();
    assert_eq!(xml_start(c, "algorithm"), "1");
    assert_eq!(xml_start(c, "pid_feedforward"), "true");
    let t = all.iter().find(|u| u.model == Model::Trajectory).unwrap();
    assert_eq!(xml_start(t, "cycles"), "3");
}

/// The example of the exporter's documentation: a plant-only override.
#[test]
fn a_plant_only_override_exports() {
    let cfg = Config::parse("[plant]\nmass = 12.5\n", "t").expect("Config::parse of a plant-only override");
    let tmp = tempfile::tempdir().unwrap();
    let all = export_and_unpack(&cfg, tmp.path());
    let p = all.iter().find(|u| u.model == Model::Plant).unwrap();
    assert_eq!(xml_start(p, "mass"), "12.5");
    xml_starts_equal_binary(p);
}

/// A serialized state is independent of the loaded copy of the library.
#[test]
fn a_state_moves_between_two_copies_of_the_binary() {
    let tmp = tempfile::tempdir().unwrap();
    let all = export_and_unpack(&Config::default(), tmp.path());
    let copy = all.iter().find(|u| u.model == Model::Plant).unwrap();
    let a = Inst::new(Model::Plant);
    a.init(0.0, None);
    let b = instantiate_with(copy.api, Model::Plant, &Args::new(Model::Plant)).unwrap();
    assert_ne!(a.api.path, b.api.path);
    run_steps(&a, 0, 100);
    let mut s = ptr::null_mut();
    a.ok(a.get_state(&mut s), "get");
    let bytes = a.serialize(s);
    let mut t = ptr::null_mut();
    b.ok(b.deserialize(&bytes, &mut t), "deserialize in the copy");
    b.ok(b.set_state(t), "set in the copy");
    let ra = run_steps(&a, 100, 400);
    let rb = run_steps(&b, 100, 400);
    assert_eq!(first_difference(&ra, &rb), None);
    a.ok(a.free_state(&mut s), "free");
    b.ok(b.free_state(&mut t), "free");
}

// ---------------------------------------------------------------- resource locations

fn write_start_values(dir: &Path, text: &str) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("start_values.toml"), text).unwrap();
}

const PLANT_12_5: &str = "model = \"WaferStagePlant\"\n\n[start]\nmass = 12.5\n";

fn mass_with(resources: Option<String>) -> Result<f64, Vec<Message>> {
    let i = instantiate_with(
        api(),
        Model::Plant,
        &Args { resources, logging_on: true, ..Args::new(Model::Plant) },
    )?;
    i.ok(i.setup(0.0, None), "setup");
    i.ok(i.enter(), "enter");
    Ok(i.real(plant::vr::MASS))
}

#[test]
fn resource_location_forms() {
    let tmp = tempfile::tempdir().unwrap();
    let plain = tmp.path().join("plain");
    let spaced = tmp.path().join("with space");
    let odd = tmp.path().join("ü 100%#x");
    for d in [&plain, &spaced, &odd] {
        write_start_values(d, PLANT_12_5);
    }
    let abs = plain.to_str().unwrap();
    let sp = spaced.to_str().unwrap();
    let cases: Vec<(&str, Option<String>, f64)> = vec![
        ("file:///abs", Some(format!("file://{abs}")), 12.5),
        ("file:/abs", Some(format!("file:{abs}")), 12.5),
        ("file://localhost/abs", Some(format!("file://localhost{abs}")), 12.5),
        ("file:///abs/ (trailing slash)", Some(format!("file://{abs}/")), 12.5),
        ("%20 for a space", Some(format!("file://{}", sp.replace(' ', "%20"))), 12.5),
        ("file:/ with %20", Some(format!("file:{}", sp.replace(' ', "%20"))), 12.5),
        ("UTF-8, %25 and %23 escaped", Some(file_uri(&odd)), 12.5),
        (
            "lower-case escapes",
            Some(format!("file://{}/%c3%bc%20100%25%23x", tmp.path().to_str().unwrap())),
            12.5,
        ),
        ("a plain absolute path", Some(abs.to_string()), 12.5),
        ("NULL", None, 10.0),
        ("empty", Some(String::new()), 10.0),
        ("a folder without start_values.toml", Some(file_uri(&tmp.path().join("nothing-here"))), 10.0),
    ];
    for (what, uri, want) in cases {
        match mass_with(uri.clone()) {
            Ok(m) => assert_eq!(m, want, "{what} ({uri:?}): mass"),
            Err(msgs) => panic!("{what} ({uri:?}): fmi2Instantiate returned NULL: {}", describe(&msgs)),
        }
    }
}

#[test]
fn bad_resources_are_refused_with_a_message() {
    let tmp = tempfile::tempdir().unwrap();
    let cases: Vec<(&str, &str, &str)> = vec![
        (
            "another model's file",
            "model = \"ScanTrajectory\"\n[start]\ncycles = 3\n",
            "belongs to model ScanTrajectory",
        ),
        ("invalid TOML", "model = \"WaferStagePlant\"\n[start\nmass = 1\n", "not valid TOML"),
        ("no model entry", "[start]\nmass = 12.0\n", "no model"),
        ("out of range", "model = \"WaferStagePlant\"\n[start]\nmass = -1.0\n", "out of range"),
        ("unknown parameter", "model = \"WaferStagePlant\"\n[start]\nmas = 1.0\n", "no parameter mas"),
        ("an output", "model = \"WaferStagePlant\"\n[start]\nposition = 1.0\n", "not a parameter"),
        ("wrong type", "model = \"WaferStagePlant\"\n[start]\nmass = \"heavy\"\n", "mass must be a Real"),
        (
            "Integer too large",
            "model = \"WaferStagePlant\"\n[start]\nnoise_seed = 99999999999\n",
            "noise_seed",
        ),
    ];
    for (k, (what, text, needle)) in cases.iter().enumerate() {
        let dir = tmp.path().join(format!("r{k}"));
        write_start_values(&dir, text);
        match mass_with(Some(file_uri(&dir))) {
            Ok(m) => panic!("{what}: instantiated (mass {m}) from a bad start_values.toml"),
            Err(msgs) => assert!(
                msgs.iter().any(|m| m.text.contains(needle) && m.status == fmi2Error as std::os::raw::c_int),
                "{what}: no error containing {needle:?}: {}",
                describe(&msgs)
            ),
        }
    }
    // A location that exists but is a file: cannot be read as a folder.
    let file = tmp.path().join("a-file");
    std::fs::write(&file, "x").unwrap();
    assert!(mass_with(Some(file_uri(&file))).is_err(), "a resource location that is a file");
}

#[test]
fn reset_returns_to_the_start_values_of_the_resources() {
    let tmp = tempfile::tempdir().unwrap();
    write_start_values(tmp.path(), PLANT_12_5);
    let i = instantiate_with(
        api(),
        Model::Plant,
        &Args { resources: Some(file_uri(tmp.path())), ..Args::new(Model::Plant) },
    )
    .unwrap();
    i.ok(i.set_real(&[plant::vr::MASS], &[11.0]), "mass = 11");
    i.init(0.0, None);
    assert_eq!(i.real(plant::vr::MASS), 11.0);
    i.step(H);
    i.ok(i.reset(), "reset");
    i.ok(i.setup(0.0, None), "setup");
    i.ok(i.enter(), "enter");
    assert_eq!(i.real(plant::vr::MASS), 12.5, "fmi2Reset restores the start values read from the resources");
    // The resources are read at instantiation only: removing them changes nothing.
    std::fs::remove_file(tmp.path().join("start_values.toml")).unwrap();
    i.ok(i.reset(), "reset");
    i.ok(i.setup(0.0, None), "setup");
    i.ok(i.enter(), "enter");
    assert_eq!(i.real(plant::vr::MASS), 12.5);
}

/// RFC 8089: a `file:` URI names an absolute path, and `file://host/...` a host. A
/// relative path or a host other than `localhost` must be refused: accepting it makes the
/// FMU read `start_values.toml` relative to the host's working directory (or silently fall
/// back to the compiled start values).
#[test]
fn relative_paths_and_other_hosts_in_the_resource_location_are_refused() {
    let mut accepted = Vec::new();
    for uri in [
        "file:",
        "file:relative/dir",
        "file:./resources",
        "file://localhost",
        "file://localhostevil/tmp/resources",
        "resources",
    ] {
        match mass_with(Some(uri.into())) {
            Ok(m) => accepted.push(format!("{uri:?} (mass {m})")),
            Err(msgs) => assert!(
                msgs.iter().any(|m| m.status == fmi2Error as std::os::raw::c_int && m.text.contains(uri)),
                "{uri:?}: no error naming the location: {}",
                describe(&msgs)
            ),
        }
    }
    assert!(accepted.is_empty(), "fmi2Instantiate accepted the resource locations {accepted:?}");
}
